# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-replay``: run the budget over recorded bags, offline or live.

Offline (the default) each bag is read in log-time order and every message
of a routed input topic goes through the node's own pipeline,
:class:`~navprop_ros.pipeline.routing.InputRouter` into
:class:`~navprop_ros.core.engine.budget.BudgetEngine`, with the same parameters
file (:func:`navprop_ros.pipeline.params.load_params_file`) and the same remap syntax
(``--remap imu:=/imu/data``); the receive time is the bag's log time. Per bag
it writes into ``--out`` (one subdirectory per bag when there are several):

- ``outputs/``: an MCAP rosbag2 with the node's output topics, types and
  stamps (``/navprop/covariance``, ``/navprop/horizontal_error``,
  ``/navprop/error_bound``, ``/navprop/time_to_update``,
  ``/navprop/update_needed``, ``/diagnostics``);
- ``budget.csv``: time, radius, bound, forecast, alert and each term's 1-sigma
  contribution, fixed formatting (byte-identical for the same bag and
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

Exit status: 0 on success, 2 for a bad input (the message names it; a
truncated bag still writes the outputs of the prefix it read), 130 after
Ctrl-C (the outputs of what was done are valid).
"""

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

from navprop_ros.pipeline.position import PositionTap, VehiclePosition
from navprop_ros.bags.bagio import Bag, parse_remaps
from navprop_ros.cli.common import (add_remap, error_status, EXIT_STATUSES, parse_tool_args,
                                    split_ros_args, tool_parser)
from navprop_ros.bags.output_dirs import output_dirs, safe_output_dir
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.replay.outputs import (BudgetSeries, OUTPUT_TOPICS, OutputBag, plot_budget,
                                        PlotSettings, summary_line, summary_text)
from navprop_ros.pipeline.build import load_params, tool_pipeline
from navprop_ros.replay.replayer import Replayer, ReplayResult

__all__ = ['main', 'main_exit', 'replay_bag', 'ReplayResult', 'load_params',
           'OUTPUT_TOPICS', 'safe_output_dir', 'output_dirs']


# -- one bag -----------------------------------------------------------------------------
def _output_bag(out_dir: Path, params: dict[str, Any], position: VehiclePosition) -> OutputBag:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f'--out {out_dir}: cannot create the directory: '
                              f'{exc.strerror}') from None
    return OutputBag(out_dir / 'outputs', params['frame_id'],
                     threshold_m=params['alert.threshold_m'],
                     quantity=params['alert.quantity'], position=position)


def replay_bag(bag_path: Path, params: dict[str, Any], remaps: dict[str, str], out_dir: Path,
               *, params_name: str = 'defaults', progress: bool = False,
               write_outputs: bool = True, batch_imu: bool = True) -> ReplayResult:
    """Replay one bag through the node's pipeline and write its outputs.

    Parameters
    ----------
    bag_path : Path
        The bag.
    params : dict
        Validated parameters.
    remaps : dict
        Name to topic (:func:`navprop_ros.bags.bagio.parse_remaps`).
    out_dir : Path
        Output directory (created).
    params_name : str
        Shown in the summary.
    progress : bool
        Show a tqdm progress bar.
    write_outputs : bool
        Write the bag, CSV, summary and plot (False for benchmarks).
    batch_imu : bool
        Decode and feed runs of IMU messages as arrays (False: one by one,
        as the node does; the results are identical).

    Returns
    -------
    ReplayResult
        Accounting and figures.

    Raises
    ------
    ToolError
        For a bad bag, topic or type (before any output is written).
    """
    started = time.perf_counter()
    pipeline = tool_pipeline(params)
    position = VehiclePosition()  # the covariance pose follows odometry or fixes, as the node's
    out_dir = Path(out_dir)
    series = BudgetSeries()
    with Bag(bag_path) as bag:
        # the tap stands in for the router: accepted odometry and fixes move the position
        replayer = Replayer(bag, pipeline, remaps, [series], batch_imu=batch_imu,
                            router=PositionTap(pipeline.router, position))
        outputs = _output_bag(out_dir, params, position) if write_outputs else None
        if outputs is not None:
            replayer.sinks.append(outputs)
        try:
            finished = replayer.run(progress=progress)
        finally:
            if outputs is not None:
                outputs.close()
        result = replayer.result(bag_path, out_dir, len(series.rows), interrupted=not finished)
        start_s = bag.start_s
    result = replace(result, line=summary_line(result, series, start_s))
    if write_outputs:
        (out_dir / 'budget.csv').write_text(series.csv())
        (out_dir / 'summary.txt').write_text(
            summary_text(result, bag_path, params_name, replayer.inputs, series,
                         time.perf_counter() - started, start_s))
        plot_budget(out_dir / 'budget.png', series, replayer.fix_times, Path(bag_path).name,
                    PlotSettings.from_params(params, start_s))
    return result


# -- command line ------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-replay', __doc__, examples=[
        'navprop-replay bags/report_run --out out/demo',
        'navprop-replay bags/jackal_imu_odom.bag --params config/jackal.yaml \\',
        '    --remap imu:=/imu/data odom:=/jackal_velocity_controller/odom',
        'navprop-replay bags/report_run --live --rate 10 --ros-args -r __ns:=/sim',
    ], exits=EXIT_STATUSES + ('130 interrupted by Ctrl-C (the outputs of what was done are '
                              'valid)',))
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG', help='bags to replay')
    parser.add_argument('--params', type=Path, help='ros__parameters YAML (as the node)')
    add_remap(parser)
    parser.add_argument('--out', type=Path, default=Path('out/replay'), help='output directory')
    parser.add_argument('--jobs', type=int, default=1, help='bags replayed in parallel')
    parser.add_argument('--live', action='store_true',
                        help='publish the bag for a live node; ROS arguments (--ros-args ...) '
                             'go to rclpy')
    parser.add_argument('--rate', type=float, default=1.0, help='--live: times real time')
    return parser


def _job(args: tuple) -> ReplayResult | ToolError:
    try:
        return replay_bag(*args[:4], params_name=args[4], progress=args[5])
    except ToolError as exc:
        return exc


def main(argv: list[str] | None = None) -> int:
    """Run the replay; return the exit status."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parse_tool_args(_parser(), own)
    try:
        if ros_args and not args.live:
            raise ToolError('--ros-args: ROS arguments are for --live only (the offline '
                            'replay starts no ROS node)')
        remaps = parse_remaps(args.remap)
        params = load_params(args.params)
        if args.jobs < 1:
            raise ToolError(f'--jobs {args.jobs}: must be at least 1')
        if args.live:
            if not args.rate > 0 or not math.isfinite(args.rate):
                raise ToolError(f'--rate {args.rate}: must be positive')
            from navprop_ros.replay.live import publish_bags
            return publish_bags(args.bags, remaps, params, rate=args.rate,
                                ros_args=ros_args)
        dirs = output_dirs(args.out, args.bags)
    except ToolError as exc:
        return error_status('navprop-replay', exc)
    progress = sys.stderr.isatty()
    name = str(args.params) if args.params else 'defaults'
    jobs = [(bag, params, remaps, d, name, progress and args.jobs == 1)
            for bag, d in zip(args.bags, dirs)]
    status = 0
    try:
        if args.jobs > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs))) as pool:
                results = list(pool.map(_job, jobs))
        else:
            results = [_job(job) for job in jobs]
    except KeyboardInterrupt:
        print('navprop-replay: interrupted', file=sys.stderr)
        return 130
    for result in results:
        if isinstance(result, ToolError):
            status = max(status, error_status('navprop-replay', result))
            continue
        print(result.line)
        if result.stopped:
            print(f'navprop-replay: error: {result.bag}: truncated or corrupt bag: '
                  f'{result.stopped}; outputs cover the prefix', file=sys.stderr)
            status = max(status, 2)
        if result.interrupted:
            status = max(status, 130)
    return status


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
