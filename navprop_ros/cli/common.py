# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The command-line pieces every tool shares.

- :func:`tool_parser`: an ``argparse`` parser with ``--version``, the
  module docstring's first paragraph as plain text (no reST markup), the
  defaults shown, and an epilog with an example and the exit statuses;
- :func:`add_remap` and :func:`parse_tool_args`: ``--remap`` taking several
  rules after one flag (``--remap imu:=/imu/data odom:=/odom``) as well as
  one per flag;
- :func:`split_ros_args`: the tool's own arguments and the ROS arguments
  after ``--ros-args``, so ``rclpy.init`` is given the ROS arguments only;
- :func:`add_overwrite`: ``--overwrite``, the one rule for outputs
  (:mod:`navprop_ros.bags.output_dirs`);
- :func:`input_paths`: every path a tool's arguments name but its outputs,
  so no output is, holds or lies inside an input
  (:func:`~navprop_ros.bags.output_dirs.check_inputs`);
- :class:`TerminateAsInterrupt`: SIGTERM ends a tool as Ctrl-C does, with
  exit status 143 (128 + 15) instead of 130;
- :func:`error_status`: a bad input's message on stderr as
  ``PROG: error: MESSAGE`` and the exit status to return.
"""

import argparse
import re
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

from navprop_ros import __version__
from navprop_ros.bags.output_dirs import OVERWRITE_HELP
from navprop_ros.pipeline.params import NODE_NAME

__all__ = ['package_version', 'plain_text', 'tool_parser', 'add_remap', 'add_node_identity',
           'parse_tool_args',
           'split_ros_args', 'error_status', 'EXIT_STATUSES', 'add_overwrite', 'input_paths',
           'TerminateAsInterrupt']

#: the exit statuses every tool shares (a tool may add its own)
EXIT_STATUSES = ('0 success', '2 bad input or usage (the message names the file, key or topic)')

_ROLE = re.compile(r':(?:class|func|mod|meth|data|attr|exc):`~?([^`]+)`')


def package_version() -> str:
    """Return the navprop_ros version (package.xml's, as ``navprop_ros.__version__``)."""
    return __version__


def plain_text(text: str) -> str:
    """Return ``text`` without reST markup: roles keep their last name, literals their text."""
    text = _ROLE.sub(lambda m: m.group(1).rsplit('.', 1)[-1], text)
    return text.replace('``', '')


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keep the epilog's lines; show each option's default when it has one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        default = action.default
        if ('%(default)' in text or default in (None, False, argparse.SUPPRESS)
                or default == [] or not action.option_strings):
            return text
        return f'{text} (default: %(default)s)'


def tool_parser(prog: str, doc: str, *, examples: list[str],
                exits: tuple[str, ...] = EXIT_STATUSES) -> argparse.ArgumentParser:
    """Return a tool's parser.

    Parameters
    ----------
    prog : str
        The command's name.
    doc : str
        The module docstring: its first paragraph is the description.
    examples : list of str
        Command lines shown under "example" in the epilog.
    exits : tuple of str
        ``"STATUS meaning"`` lines shown under "exit status".

    Returns
    -------
    argparse.ArgumentParser
        With ``--version`` added.
    """
    description = ' '.join(plain_text(doc.split('\n\n')[0]).split())
    epilog = '\n'.join(['example:', *(f'  {line}' for line in examples), '', 'exit status:',
                        *(f'  {line}' for line in exits)])
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                     formatter_class=_Formatter)
    parser.add_argument('--version', action='version',
                        version=f'{prog} (navprop_ros) {package_version()}')
    return parser


class _RemapAction(argparse.Action):
    """Collect ``NAME:=TOPIC`` rules; values after the rules are positional (the bags)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: str | Sequence[Any] | None, option_string: str | None = None) -> None:
        words: list[str] = ([] if values is None else [values] if isinstance(values, str)
                            else list(values))  # nargs='+': a list of one or more
        count = 1  # the first value is a rule (a bad one is refused by parse_remaps)
        while count < len(words) and '=' in words[count]:
            count += 1
        setattr(namespace, self.dest, list(getattr(namespace, self.dest) or []) +
                words[:count])
        after = list(getattr(namespace, '_after_remap', None) or [])
        setattr(namespace, '_after_remap', after + words[count:])


def add_remap(parser: argparse.ArgumentParser) -> None:
    """Add ``--remap NAME:=TOPIC [NAME:=TOPIC ...]`` (repeatable) to ``parser``."""
    parser.add_argument('--remap', action=_RemapAction, nargs='+', default=[],
                        metavar='NAME:=TOPIC',
                        help='topic remapping, one or more rules per flag, e.g. '
                             '--remap imu:=/imu/data odom:=/odom')


def add_overwrite(parser: argparse.ArgumentParser) -> None:
    """Add ``--overwrite``: replace an existing, non-empty output instead of refusing it."""
    parser.add_argument('--overwrite', action='store_true', help=OVERWRITE_HELP)


def input_paths(args: argparse.Namespace, outputs: Sequence[str] = ('out',)) -> list[Path]:
    """Return every path ``args`` holds (bags, ``--params``, a scenario), but ``outputs``.

    Every ``Path`` option or positional counts, so an input a tool adds
    later is covered without naming it here.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments (paths declared with ``type=Path``).
    outputs : sequence of str
        The destinations that name outputs (``--out``, ``--plot``).
    """
    found: list[Path] = []
    for dest, value in vars(args).items():
        if dest in outputs:
            continue
        values = value if isinstance(value, (list, tuple)) else [value]
        found.extend(v for v in values if isinstance(v, Path))
    return found


class TerminateAsInterrupt:
    """Within ``with``, SIGTERM raises ``KeyboardInterrupt`` as Ctrl-C does.

    So a tool stopped by a supervisor (``kill``, ``ros2 launch``, systemd,
    ``docker stop``) ends as after Ctrl-C: what was done is written.
    :attr:`status` is the exit status to return then: 130 after Ctrl-C,
    143 (128 + SIGTERM's 15, the shell's convention for a process ended by
    that signal) after SIGTERM, so a supervisor reads it as its own stop.
    """

    def __init__(self) -> None:
        self.signum = signal.SIGINT
        self._previous: Any = None

    @property
    def status(self) -> int:
        """Return the exit status of an interrupted run: 128 + the signal's number."""
        return 128 + int(self.signum)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signal.Signals(signum)
        raise KeyboardInterrupt

    def __enter__(self) -> 'TerminateAsInterrupt':
        self._previous = signal.signal(signal.SIGTERM, self._handle)
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 trace: TracebackType | None) -> None:
        signal.signal(signal.SIGTERM, self._previous)


def add_node_identity(parser: argparse.ArgumentParser) -> None:
    """Add ``--node-name`` and ``--namespace``: which sections of a parameter file apply."""
    parser.add_argument('--node-name', default=NODE_NAME, metavar='NAME',
                        help=f'the node whose parameter-file sections apply, as the live '
                             f'node is named with -r __node:=NAME (default {NODE_NAME})')
    parser.add_argument('--namespace', default='/', metavar='NS',
                        help='its namespace, as with -r __ns:=NS (default /)')


def parse_tool_args(parser: argparse.ArgumentParser, argv: list[str] | None,
                    positional: str = 'bags') -> argparse.Namespace:
    """Parse ``argv``; the words after a ``--remap``'s rules join ``positional``.

    ``positional`` must be declared with ``nargs='*'``; at least one is
    required (a usage error, exit status 2, otherwise).
    """
    args = parser.parse_args(argv)
    extra = getattr(args, '_after_remap', None) or []
    if hasattr(args, '_after_remap'):
        delattr(args, '_after_remap')
    action = next(a for a in parser._actions if a.dest == positional)
    convert = action.type if callable(action.type) else str
    setattr(args, positional, list(getattr(args, positional)) + [convert(v) for v in extra])
    if not getattr(args, positional):
        parser.error(f'the following arguments are required: {action.metavar or positional}')
    return args


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Return ``(tool arguments, ROS arguments)``: the ROS ones follow ``--ros-args``.

    The ROS arguments are returned with ``--ros-args`` first (empty when
    there are none), ready for ``rclpy.init(args=[prog] + ros)``.
    """
    if '--ros-args' not in argv:
        return list(argv), []
    index = argv.index('--ros-args')
    return list(argv[:index]), list(argv[index:])


def error_status(prog: str, exc: Exception) -> int:
    """Print ``exc`` on stderr as tool ``prog``'s error; return the exit status.

    Parameters
    ----------
    prog : str
        The command's name, e.g. ``navprop-replay``.
    exc : Exception
        The bad input: a :class:`~navprop_ros.errors.ToolError`, or
        another error whose message names the file, key or topic.

    Returns
    -------
    int
        ``exc.exit_status`` (2 for every ``ToolError``), 2 for an error
        without one.
    """
    print(f'{prog}: error: {exc}', file=sys.stderr)
    return getattr(exc, 'exit_status', 2)
