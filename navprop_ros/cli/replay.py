# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-replay``: run the budget over recorded bags, offline or live.

Offline (the default) each bag is read in log-time order and every message
of a routed input topic goes through the node's own pipeline,
:class:`~navprop_ros.pipeline.routing.InputRouter` into
:class:`~navprop_ros.core.engine.budget.BudgetEngine`, with the same parameters
file (:func:`navprop_ros.pipeline.build.load_params`) and the same remap syntax
(``--remap imu:=/imu/data``); the receive time is the bag's log time. Per bag
it writes into ``--out`` (one subdirectory per bag when there are several):

- ``outputs/``: an MCAP rosbag2 with the node's output topics, types and
  stamps (``/navprop/covariance``, ``/navprop/horizontal_error``,
  ``/navprop/error_bound``, ``/navprop/time_to_update``,
  ``/navprop/update_needed``, ``/diagnostics``);
- ``budget.csv``: time, radius, bound, forecast, alert and each term's 1-sigma
  contribution (``<term>_sigma_m``, beside the radius at ``alert.probability``),
  fixed formatting (byte-identical for the same bag and
  parameters);
- ``summary.txt``: message accounting (every message read is processed or
  rejected with its reason), engine counters, budget figures and, when the
  bag has reference fixes and an INS output (``--remap ins:=TOPIC``, default
  ``/ins/fix``), the consistency statistics
  (:mod:`navprop_ros.core.statistics.consistency`);
- ``budget.png``: over minutes since the bag's start, the radius stacked by
  source group with the bound and ``alert.threshold_m`` on one axis, and
  under it ``~/time_to_update`` with the warning lead; update-needed
  intervals shaded, fixes marked.

``--live`` publishes the bag instead, on its topics (after remapping) with
``/clock``, for a running node (:mod:`navprop_ros.replay.live`).

Several bags run one task each: ``--jobs N`` in a process pool, ``--cluster
local:N`` or ``--cluster tcp://HOST:PORT`` on Dask
(:mod:`navprop_ros.replay.fleet`), with the same outputs as the serial run; a
line per finished bag goes to stderr, and a bag that fails is reported while
the others finish.

An existing, non-empty output directory is refused (exit status 2) unless
``--overwrite`` is given; an output directory that is, holds or lies in an
input (the bag, ``--params``) is refused even then. Without a terminal, a
progress line goes to stderr every ``--progress-every`` seconds (on one, a
progress bar).

Exit status: 0 on success, 2 for a bad input (the message names it; a
truncated bag still writes the outputs of the prefix it read), 130 after
Ctrl-C and 143 after SIGTERM (the outputs of what was done are valid).
"""

import argparse
import math
import sys
from pathlib import Path

from navprop_ros.bags.bagio import parse_remaps
from navprop_ros.bags.output_dirs import output_dirs
from navprop_ros.cli.common import (add_node_identity, add_overwrite, add_remap, error_status,
                                    EXIT_STATUSES, input_paths, parse_tool_args,
                                    split_ros_args, TerminateAsInterrupt, tool_parser)
from navprop_ros.errors import ToolError
from navprop_ros.pipeline.build import load_params
from navprop_ros.replay.fleet import CLUSTER_HELP, cluster_from_args, JobFailure
from navprop_ros.replay.replayer import ReplayResult
from navprop_ros.replay.run import OUTPUT_NAMES, replay_bags, ReplayJob

__all__ = ['main', 'main_exit']


def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-replay', __doc__, examples=[
        'navprop-replay bags/report_run --out out/demo',
        'navprop-replay bags/jackal_imu_odom.bag --params config/jackal.yaml \\',
        '    --remap imu:=/imu/data odom:=/jackal_velocity_controller/odom',
        'navprop-replay bags/report_run --live --rate 10 --ros-args -r __ns:=/sim',
    ], exits=EXIT_STATUSES + ('130 interrupted by Ctrl-C, 143 stopped by SIGTERM (the outputs '
                              'of what was done are valid)',))
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG', help='bags to replay')
    parser.add_argument('--params', type=Path, help='ros__parameters YAML (as the node)')
    add_remap(parser)
    add_node_identity(parser)
    parser.add_argument('--out', type=Path, default=Path('out/replay'), help='output directory')
    add_overwrite(parser)
    parser.add_argument('--progress-every', type=float, default=5.0, metavar='S',
                        help='without a terminal: a progress line on stderr every S seconds')
    parser.add_argument('--jobs', type=int, default=1,
                        help='bags replayed in parallel, in a process pool')
    parser.add_argument('--cluster', metavar='SPEC', help=CLUSTER_HELP)
    parser.add_argument('--live', action='store_true',
                        help='publish the bag for a live node; ROS arguments (--ros-args ...) '
                             'go to rclpy')
    parser.add_argument('--rate', type=float, default=1.0, help='--live: times real time')
    return parser


def _say(line: str) -> None:
    print(f'navprop-replay: {line}', file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the replay; return the exit status."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parse_tool_args(_parser(), own)
    try:
        if ros_args and not args.live:
            raise ToolError('--ros-args: ROS arguments are for --live only (the offline '
                            'replay starts no ROS node)')
        remaps = parse_remaps(args.remap)
        params = load_params(args.params, node_name=args.node_name, namespace=args.namespace)
        cluster = cluster_from_args(args.cluster, args.jobs)
        if args.live:
            if not args.rate > 0 or not math.isfinite(args.rate):
                raise ToolError(f'--rate {args.rate}: must be positive')
            from navprop_ros.replay.live import publish_bags
            return publish_bags(args.bags, remaps, params, rate=args.rate,
                                ros_args=ros_args)
        if not (args.progress_every > 0 and math.isfinite(args.progress_every)):
            raise ToolError(f'--progress-every {args.progress_every:g}: must be positive')
        dirs = output_dirs(args.out, args.bags, overwrite=args.overwrite,
                           inputs=input_paths(args), names=OUTPUT_NAMES)
    except ToolError as exc:
        return error_status('navprop-replay', exc)
    progress = sys.stderr.isatty()
    name = str(args.params) if args.params else 'defaults'
    jobs = [ReplayJob(bag=bag, params=params, remaps=remaps, out_dir=d, params_name=name,
                      progress=progress and cluster.kind == 'serial',
                      progress_lines_s=None if progress else args.progress_every)
            for bag, d in zip(args.bags, dirs)]
    with TerminateAsInterrupt() as stop:
        try:
            results = replay_bags(jobs, cluster, say=_say)
        except ToolError as exc:  # no scheduler at --cluster's address
            return error_status('navprop-replay', exc)
        except KeyboardInterrupt:
            print('navprop-replay: interrupted', file=sys.stderr)
            return stop.status
    return _report(results, stop.status)


def _report(results: list[ReplayResult | ToolError | JobFailure], interrupted: int) -> int:
    """Print each bag's line or error; return the exit status (``interrupted`` after Ctrl-C)."""
    status = 0
    for result in results:
        if isinstance(result, (ToolError, JobFailure)):
            status = max(status, error_status('navprop-replay', result))
            if isinstance(result, JobFailure):
                print(result.details, end='', file=sys.stderr)
            continue
        print(result.line)
        if result.stopped:
            print(f'navprop-replay: error: {result.bag}: truncated or corrupt bag: '
                  f'{result.stopped}; outputs cover the prefix', file=sys.stderr)
            status = max(status, 2)
        if result.interrupted:
            status = max(status, interrupted)
    return status


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
