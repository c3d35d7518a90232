# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The offline replay of bags with their outputs: what ``navprop-replay`` runs.

:func:`replay_bag` feeds one bag through the node's pipeline
(:class:`~navprop_ros.replay.replayer.Replayer`, the covariance pose moved by
:class:`~navprop_ros.pipeline.position.PositionTap`) and writes its outputs
(:mod:`navprop_ros.replay.outputs`): ``outputs/`` (an MCAP rosbag2 of the
node's output topics), ``budget.csv``, ``summary.txt`` and ``budget.png``.
:func:`replay_bags` runs several, one task each, where
:mod:`navprop_ros.replay.fleet` is told (serially, in a process pool or on a
Dask cluster), and returns each bag's result or the error that stopped it.
"""

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from navprop_ros.bags.bagio import Bag
from navprop_ros.bags.errors import NoBudgetError
from navprop_ros.bags.output_dirs import remove_bag_dir, write_output
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.pipeline.build import tool_pipeline
from navprop_ros.core.sensors.intervals import interval_sources
from navprop_ros.pipeline.monitor import ConsistencyMonitor
from navprop_ros.pipeline.params import interval_text, unbudgeted_text
from navprop_ros.pipeline.position import PositionTap, VehiclePosition
from navprop_ros.replay.fleet import Cluster, fleet_map, JobFailure
from navprop_ros.replay.outputs import (BudgetSeries, import_plotting, OutputBag, plot_budget,
                                        PlotSettings, summary_line, summary_text)
from navprop_ros.replay.replayer import Replayer, ReplayResult

__all__ = ['replay_bag', 'ReplayJob', 'replay_job', 'replay_bags', 'OUTPUT_NAMES']

#: what a replay writes in its output directory
OUTPUT_NAMES = ('outputs', 'budget.csv', 'summary.txt', 'budget.png')


def _output_bag(out_dir: Path, params: dict[str, Any], position: VehiclePosition,
                monitor: ConsistencyMonitor) -> OutputBag:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f'--out {out_dir}: cannot create the directory: '
                              f'{exc.strerror}') from None
    return OutputBag(out_dir / 'outputs', params['frame_id'],
                     threshold_m=params['alert.threshold_m'],
                     quantity=params['alert.quantity'], position=position,
                     probability=params['alert.probability'],
                     intervals=interval_sources(params), consistency=monitor)


def replay_bag(bag_path: Path, params: dict[str, Any], remaps: dict[str, str], out_dir: Path,
               *, params_name: str = 'defaults', progress: bool = False,
               progress_lines_s: float | None = None, write_outputs: bool = True,
               batch_imu: bool = True) -> ReplayResult:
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
    progress_lines_s : float, optional
        Without the bar: a progress line on stderr every this many seconds.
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
    series = BudgetSeries(params['integrity.risk'], interval_sources(params))
    with Bag(bag_path) as bag:
        # the tap stands in for the router: accepted odometry and fixes move the position
        replayer = Replayer(bag, pipeline, remaps, [series], batch_imu=batch_imu,
                            router=PositionTap(pipeline.router, position))
        outputs = _output_bag(out_dir, params, position, replayer.monitor) \
            if write_outputs else None
        if outputs is not None:
            replayer.sinks.append(outputs)
        for note in (unbudgeted_text(params), interval_text(params)):
            if note:  # as the node logs them at start
                print(f'navprop-replay: {bag_path}: {note}', file=sys.stderr, flush=True)
        try:
            finished = replayer.run(progress=progress, progress_lines_s=progress_lines_s)
        finally:
            if outputs is not None:
                outputs.close()
        try:
            if finished:
                replayer.check_budget()
        except NoBudgetError:
            if outputs is not None:
                remove_bag_dir(out_dir / 'outputs')  # empty: no budget was written
            raise
        result = replayer.result(bag_path, out_dir, len(series.rows), interrupted=not finished)
        start_s = bag.start_s
    result = replace(result, line=summary_line(result, series, start_s))
    if write_outputs:
        write_output(out_dir / 'budget.csv', series.csv())
        write_output(out_dir / 'summary.txt',
                     summary_text(result, bag_path, params_name, replayer.inputs, series,
                                  time.perf_counter() - started, start_s))
        plot_budget(out_dir / 'budget.png', series, replayer.fix_times, Path(bag_path).name,
                    PlotSettings.from_params(params, start_s))
    return result


@dataclass(frozen=True, kw_only=True)
class ReplayJob:
    """One bag to replay (picklable, for the process pool).

    Attributes
    ----------
    bag : Path
        The bag.
    params : dict
        Validated parameters.
    remaps : dict
        Name to topic.
    out_dir : Path
        Its output directory.
    params_name : str
        Shown in the summary.
    progress : bool
        Show a progress bar.
    progress_lines_s : float or None
        Without the bar: a progress line every this many seconds.
    """

    bag: Path
    params: dict[str, Any]
    remaps: dict[str, str]
    out_dir: Path
    params_name: str = 'defaults'
    progress: bool = False
    progress_lines_s: float | None = None


def replay_job(job: ReplayJob) -> ReplayResult | ToolError:
    """Replay one job's bag; return its result, or the bad input it found."""
    try:
        return replay_bag(job.bag, job.params, job.remaps, job.out_dir,
                          params_name=job.params_name, progress=job.progress,
                          progress_lines_s=job.progress_lines_s)
    except ToolError as exc:
        return exc


def replay_bags(jobs: list[ReplayJob], cluster: Cluster | None = None, *,
                say: Callable[[str], None] | None = None
                ) -> list[ReplayResult | ToolError | JobFailure]:
    """Replay every job, in order, one task per bag where ``cluster`` says (serially by default).

    Parameters
    ----------
    jobs : list of ReplayJob
        The bags, each with its output directory.
    cluster : Cluster, optional
        Where to run (:func:`navprop_ros.replay.fleet.fleet_map`).
    say : callable, optional
        Takes the progress lines of a parallel run.

    Returns
    -------
    list
        Per job, its :class:`~navprop_ros.replay.replayer.ReplayResult`, the
        :class:`~navprop_ros.errors.ToolError` that stopped it, or a
        :class:`~navprop_ros.replay.fleet.JobFailure`.
    """
    cluster = cluster or Cluster()
    if cluster.kind in ('pool', 'local'):
        import_plotting()  # once here, not once per worker: the workers are forked from here
    return fleet_map(replay_job, jobs, cluster, labels=[str(j.bag) for j in jobs], say=say)
