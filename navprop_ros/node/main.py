# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-node``: the command line, the checks before rclpy, and spinning the node.

The parameter files named on the command line are judged with the replay's
reader before rclpy sees them (:func:`check_arguments`); the node then spins
until SIGINT, SIGTERM or SIGHUP (exit status 0), or stops on a bad parameter
(exit status 2).
"""

import gc
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Callable

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.utilities import ok, try_shutdown

from navprop_ros import __version__
from navprop_ros.core.errors import ConfigError
from navprop_ros.node.navprop_node import NavpropNode
from navprop_ros.node.rclpy_private import RCLError, UnknownROSArgsError
from navprop_ros.pipeline import params as params_mod

__all__ = ['USAGE', 'check_arguments', 'main', 'main_exit', 'node_identity']

USAGE = """\
usage: navprop-node [-h] [--version] [--ros-args [--params-file FILE] [-p NAME:=VALUE]
                    [-r FROM:=TO] ...]

The navprop node: a live inertial-navigation error budget. Parameters (see the
README's table) come from a ros__parameters file (--params-file) or -p; an
unknown key, a wrong type, a negative 1-sigma or a value out of range is
refused at start, as navprop-replay refuses it.

example:
  navprop-node --ros-args --params-file config/jackal.yaml -r imu:=/imu/data

exit status: 0 after SIGINT or SIGTERM; 2 on a bad parameter or argument.
"""


def _ros_args(argv: list[str]) -> list[str]:
    """Return the arguments inside ``--ros-args ... [--]`` sections."""
    out: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside:
            out.append(arg)
    return out


def _params_files(ros_args: list[str]) -> list[str]:
    return [ros_args[i + 1] for i, arg in enumerate(ros_args[:-1]) if arg == '--params-file']


def node_identity(ros_args: list[str]) -> tuple[str, str]:
    """Return the node's ``(name, namespace)`` after ``-r __node:=`` and ``-r __ns:=`` rules.

    A rule may be prefixed with the node's name (``-r navprop:__ns:=/robot1``);
    the last rule of each kind wins, as in rcl.
    """
    name, namespace = params_mod.NODE_NAME, '/'
    for flag, rule in zip(ros_args, ros_args[1:]):
        if flag not in ('-r', '--remap') or ':=' not in rule:
            continue
        left, value = rule.split(':=', 1)
        prefix, _, key = left.rpartition(':')
        if prefix not in ('', params_mod.NODE_NAME, name):
            continue
        if key in ('__node', '__name'):
            name = value
        elif key == '__ns':
            namespace = value if value.startswith('/') else '/' + value
    return name, namespace


def check_arguments(argv: list[str]) -> None:
    """Judge the command line before rclpy sees it.

    Each ``--params-file`` is read with :func:`navprop_ros.pipeline.params.load_params_file`,
    the replay's reader, so a file is refused by the node with the replay's
    message (the file, the key, the reason). Its sections are matched to the
    node's name and namespace after the ``__node`` and ``__ns`` remaps. ``-p``
    values are judged with the file's values when the node declares its
    parameters.

    Raises
    ------
    ConfigError
        ``"parameters: <file>: <key>: <reason>"``.
    """
    ros_args = _ros_args(argv)
    name, namespace = node_identity(ros_args)
    for path in _params_files(ros_args):
        try:
            params_mod.load_params_file(Path(path), node_name=name, namespace=namespace)
        except ConfigError as exc:
            raise ConfigError(f'parameters: {exc}') from None


def main(args: list[str] | None = None, *,
         make_node: Callable[[], NavpropNode] = NavpropNode) -> int:
    """Run the node until SIGINT or SIGTERM; exit status 2 on a bad parameter.

    ``make_node`` builds the node once rclpy is initialised (the benchmark
    passes one with ``imu_batches=False``).
    """
    argv = list(sys.argv if args is None else args)
    plain = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if {'-h', '--help'} & set(plain):
        print(USAGE, end='')
        return 0
    if '--version' in plain:
        print(f'navprop-node (navprop_ros) {__version__}')
        return 0
    if {'-h', '--help'} & set(_ros_args(argv)):
        print(USAGE, end='', file=sys.stderr)
        return 2
    try:
        check_arguments(argv)
    except ConfigError as exc:
        print(f'navprop-node: error: {exc}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=argv)
    except (RCLError, UnknownROSArgsError) as exc:
        print(f'navprop-node: error: bad command-line arguments: {exc}\n{USAGE}',
              file=sys.stderr)
        return 2
    return _spin(make_node)


def _spin(make_node: Callable[[], NavpropNode]) -> int:
    """Spin the node on an initialised rclpy; return the exit status."""
    node = None
    status = 0
    previous = signal.signal(signal.SIGHUP, _on_hangup)
    try:
        executor = SingleThreadedExecutor()
        node = make_node()
        executor.add_node(node)
        # the ~60 k objects of start-up (modules, rclpy, numpy) move out of the collector's
        # reach: a full collection scanning them took about 25 ms, inside a tick's latency
        gc.collect()
        gc.freeze()
        executor.spin()
    except (ConfigError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f'navprop-node: error: parameters: {exc}', file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM between start-up steps shuts the context down under the
        # executor or the node: that is a requested stop, not a failure
        if ok():
            raise
    finally:
        signal.signal(signal.SIGHUP, previous)
        if node is not None:
            node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return status


def _on_hangup(signum: int, frame: FrameType | None) -> None:
    """SIGHUP (a closed terminal): shut down as on SIGTERM."""
    raise KeyboardInterrupt('SIGHUP')


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
