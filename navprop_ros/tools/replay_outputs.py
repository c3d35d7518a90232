# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The replay's output writers: the output bag, the CSV series, the summary and the plot.

- :class:`OutputBag`: an MCAP rosbag2 with the node's output topics, types and
  stamps (``/navprop/covariance``, ``/navprop/horizontal_error``,
  ``/navprop/error_bound``, ``/navprop/time_to_update``,
  ``/navprop/update_needed``, ``/diagnostics`` built by
  :func:`navprop_ros.diagnostics.budget_status`, as the node does);
- :class:`BudgetSeries`: ``budget.csv``;
- :func:`summary_text` and :func:`summary_line`: ``summary.txt`` and the line
  printed per bag;
- :func:`plot_budget`: ``budget.png``.
"""

import io
import shutil
from pathlib import Path

import numpy as np

from navprop_ros.core.results import Snapshot
from navprop_ros.diagnostics import budget_status
from navprop_ros.msgconv import pose_covariance36, seconds_to_sec_nanosec
from navprop_ros.tools.bagio import TYPESTORE
from navprop_ros.tools.errors import OutputPathError
from navprop_ros.tools.replayer import BagInputs, ReplayResult

__all__ = ['OUTPUT_TOPICS', 'OutputBag', 'BudgetSeries', 'summary_text', 'summary_line',
           'plot_budget']

#: the node's output topics and types
OUTPUT_TOPICS = {
    '/navprop/covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/navprop/horizontal_error': 'std_msgs/msg/Float64',
    '/navprop/error_bound': 'std_msgs/msg/Float64',
    '/navprop/time_to_update': 'std_msgs/msg/Float64',
    '/navprop/update_needed': 'std_msgs/msg/Bool',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
_T = TYPESTORE.types


def _time_msg(stamp_s: float):
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    return _T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


class OutputBag:
    """The node's outputs, written to an MCAP rosbag2 (valid after :meth:`close`)."""

    def __init__(self, path: Path, frame_id: str, *, threshold_m: float,
                 use_envelope: bool) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.writer import CompressionFormat, CompressionMode
        if path.exists():
            if not (path / 'metadata.yaml').is_file():
                raise OutputPathError(f'{path}: exists and is not an output bag; not replacing')
            shutil.rmtree(path)
        self.frame_id = frame_id
        self.threshold_m = threshold_m
        self.use_envelope = use_envelope
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        self.conns = {topic: self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                      for topic, msgtype in OUTPUT_TOPICS.items()}
        self.count = 0

    def _put(self, topic: str, ns: int, msg) -> None:
        self.writer.write(self.conns[topic], ns,
                          TYPESTORE.serialize_cdr(msg, OUTPUT_TOPICS[topic]))
        self.count += 1

    def write(self, snap: Snapshot) -> None:
        """Write the six outputs of one snapshot, stamped and logged at its time."""
        sec, nanosec = seconds_to_sec_nanosec(snap.stamp_s)
        ns = sec * 1_000_000_000 + nanosec
        stamp = _time_msg(snap.stamp_s)
        header = _T['std_msgs/msg/Header'](stamp=stamp, frame_id=self.frame_id)
        pose = _T['geometry_msgs/msg/Pose'](
            position=_T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
            orientation=_T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
        cov = _T['geometry_msgs/msg/PoseWithCovariance'](
            pose=pose, covariance=np.array(pose_covariance36(snap), dtype=np.float64))
        self._put('/navprop/covariance', ns,
                  _T['geometry_msgs/msg/PoseWithCovarianceStamped'](header=header, pose=cov))
        f64 = _T['std_msgs/msg/Float64']
        self._put('/navprop/horizontal_error', ns, f64(data=float(snap.radius_m)))
        self._put('/navprop/error_bound', ns, f64(data=float(snap.bound_m)))
        self._put('/navprop/time_to_update', ns, f64(data=float(snap.time_to_update_s)))
        self._put('/navprop/update_needed', ns, _T['std_msgs/msg/Bool'](data=bool(
            snap.update_needed)))
        self._put('/diagnostics', ns, _T['diagnostic_msgs/msg/DiagnosticArray'](
            header=_T['std_msgs/msg/Header'](stamp=stamp, frame_id=''),
            status=[self._status(snap)]))

    def _status(self, snap: Snapshot):
        report = budget_status(snap, threshold_m=self.threshold_m,
                               use_envelope=self.use_envelope)
        kv = _T['diagnostic_msgs/msg/KeyValue']
        return _T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=report.level, name=report.name, message=report.message,
            hardware_id=report.hardware_id,
            values=[kv(key=k, value=v) for k, v in report.values])

    def close(self) -> None:
        """Finish the bag (footer, index, metadata.yaml)."""
        self.writer.close()


def _fmt(x: float) -> str:
    return format(float(x), '.9g')


class BudgetSeries:
    """Per-snapshot rows for the CSV and the plot.

    The CSV (:meth:`csv`): time, radius, bound (the elapsed bound: the
    largest radius since the last alignment, fix or reset), forecast, alert
    and each term's 1-sigma contribution, fixed formatting (byte-identical for the
    same snapshots).
    """

    def __init__(self) -> None:
        self.term_names: tuple[str, ...] | None = None
        self.buffer = io.StringIO()
        self.rows: list[tuple] = []

    def write(self, snap: Snapshot) -> None:
        """Add one snapshot's row."""
        if self.term_names is None:
            self.term_names = tuple(snap.terms)
            self.buffer.write(','.join(['time_s', 'radius_m', 'bound_m', 'time_to_update_s',
                                        'update_needed'] + [f'{n}_m' for n in self.term_names])
                              + '\n')
        self.buffer.write(','.join([format(snap.stamp_s, '.6f'), _fmt(snap.radius_m),
                                    _fmt(snap.bound_m), _fmt(snap.time_to_update_s),
                                    '1' if snap.update_needed else '0']
                                   + [_fmt(snap.terms[n]) for n in self.term_names]) + '\n')
        self.rows.append((snap.stamp_s, snap.radius_m, snap.bound_m, snap.update_needed,
                          snap.groups))

    def csv(self) -> str:
        """Return the CSV text (empty before the first snapshot)."""
        return self.buffer.getvalue()

    def close(self) -> None:
        """Nothing to finish (a sink, as :class:`OutputBag`)."""


def summary_line(result: ReplayResult, series: BudgetSeries) -> str:
    """Return the one-line summary printed per bag."""
    radii = [r[1] for r in series.rows]
    alerts = sum(1 for r in series.rows if r[3])
    parts = [f'{result.bag}: {result.read} messages ({result.processed} processed, '
             f'{sum(result.rejected.values())} rejected), {result.snapshots} snapshots']
    if radii:
        parts.append(f'radius final {radii[-1]:.1f} m max {max(radii):.1f} m')
    parts.append(f'alert ticks {alerts}')
    if result.consistency is not None and result.consistency.epochs:
        parts.append(f'containment {100 * result.consistency.containment:.1f}% '
                     f'mean NEES {result.consistency.mean_nees:.2f}')
    if result.stopped:
        parts.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        parts.append('INTERRUPTED')
    return '; '.join(parts)


def summary_text(result: ReplayResult, bag_path: Path, params_name: str,
                 inputs: BagInputs, series: BudgetSeries, elapsed: float) -> str:
    """Return ``summary.txt``: accounting, counters, budget figures, consistency."""
    topics, by_topic = inputs.topics, inputs.by_topic
    lines = [f'bag: {bag_path}', f'parameters: {params_name}', 'inputs:']
    for role, topic in topics.items():
        lines.append(f'  {role}: {topic}' + ('' if topic in by_topic else ' (not in bag)'))
    rejected = sum(result.rejected.values())
    unfinished = result.read - result.processed - rejected
    lines.append(f'messages read: {result.read} = processed {result.processed} + rejected '
                 f'{rejected}' + (f' + cut by Ctrl-C {unfinished}' if unfinished else ''))
    for key, count in sorted(result.rejected.items()):
        lines.append(f'  rejected {key}: {count}')
    if result.reference_read:
        lines.append(f'reference (INS output) messages read: {result.reference_read}')
    lines.append('engine counters: ' + ', '.join(f'{k}={v}' for k, v in result.counters.items()))
    rows = series.rows
    lines.append(f'snapshots: {len(rows)}')
    if rows:
        radii = [r[1] for r in rows]
        bounds = [r[2] for r in rows]
        lines.append(f'time: {rows[0][0]:.3f} s to {rows[-1][0]:.3f} s '
                     f'({rows[-1][0] - rows[0][0]:.1f} s)')
        lines.append(f'radius: final {radii[-1]:.3f} m, max {max(radii):.3f} m')
        lines.append(f'bound: final {bounds[-1]:.3f} m, max {max(bounds):.3f} m')
        first = next((r[0] for r in rows if r[3]), None)
        lines.append('alert: ' + ('never raised' if first is None else
                                  f'first raised at {first:.3f} s, '
                                  f'{sum(1 for r in rows if r[3])} ticks raised'))
    if result.consistency is not None:
        lines.append(result.consistency.describe())
    if result.stopped:
        lines.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        lines.append('INTERRUPTED: the outputs cover the messages read before Ctrl-C')
    lines.append(f'replay time: {elapsed:.2f} s')
    return '\n'.join(lines) + '\n'


def plot_budget(path: Path, series: BudgetSeries, fix_times: list[float], title: str) -> None:
    """Write ``budget.png``: the radius stacked by source group, the bound, fixes, alerts."""
    # the object API with the Agg canvas: no pyplot state, and a third less import time
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(9, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    rows = series.rows
    if rows:
        t0 = rows[0][0]
        t = np.array([r[0] - t0 for r in rows]) / 60.0
        radius = np.array([r[1] for r in rows])
        bound = np.array([r[2] for r in rows])
        groups = sorted({g for r in rows for g in r[4]})
        var = np.array([[r[4].get(g, 0.0) ** 2 for g in groups] for r in rows])
        total = var.sum(axis=1)
        share = np.divide(var, total[:, None], out=np.zeros_like(var), where=total[:, None] > 0)
        ax.stackplot(t, (share * radius[:, None]).T, labels=groups, alpha=0.8)
        top = max(float(bound.max()), 1e-9) * 1.25
        ax.set_ylim(0.0, top)
        if fix_times:
            ft = (np.array(fix_times) - t0) / 60.0
            ax.plot(ft, np.full(ft.size, 0.02 * top), '|', color='tab:green', ms=8,
                    label='fix')
        alert = np.array([r[3] for r in rows])
        if alert.any():
            ax.fill_between(t, 0, top, where=alert, color='red', alpha=0.12, step='post',
                            label='update needed')
        # the elapsed bound is the largest radius since the last update: same axis
        ax.plot(t, bound, 'k--', lw=1.2, label='elapsed bound')
        ax.legend(loc='upper left', fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no budget (the engine never aligned)', ha='center',
                transform=ax.transAxes)
    ax.set_xlabel('time since first output, min')
    ax.set_ylabel('horizontal error at alert probability, m')
    ax.set_title(f'{title}: radius by source group')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
