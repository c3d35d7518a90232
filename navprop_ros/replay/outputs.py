# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The replay's output writers: the output bag, the CSV series, the summary and the plot.

- :class:`OutputBag`: an MCAP rosbag2 with the node's output topics, types and
  stamps (``/navprop/covariance``, ``/navprop/budget``, ``/navprop/horizontal_error``,
  ``/navprop/error_bound``, ``/navprop/time_to_update``,
  ``/navprop/protection_level``, ``/navprop/error_ellipse``,
  ``/navprop/update_needed``, ``/diagnostics`` built by
  :func:`navprop_ros.messages.diagnostics.budget_status`, as the node does);
- :class:`BudgetSeries`: ``budget.csv``;
- :func:`summary_text` and :func:`summary_line`: ``summary.txt`` and the line
  printed per bag;
- :func:`plot_budget`: ``budget.png``, over minutes since the bag's start:
  the radius split into each source group's share (of the variance) with the
  bound and ``alert.threshold_m`` on the same axis (an arrow at the edge when
  the threshold is off scale), the fixes as ticks on a strip of their own,
  and ``~/time_to_update`` (capped at the lookahead) with the warning lead;
  update-needed intervals shaded behind them.
"""

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.cdr import (encode_bool_cdr, encode_diagnostics_cdr,
                                      encode_float64_value_cdr, encode_pose_covariance_cdr,
                                      encode_vector3_stamped_cdr)
from navprop_ros.messages.ellipse import encode_ellipse_marker_cdr, error_ellipse
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.core.sensors.parameters import default_of
from navprop_ros.core.statistics.consistency_window import VERDICTS, WindowVerdict
from navprop_ros.messages.diagnostics import budget_status
from navprop_ros.messages.msgconv import pose_covariance36, seconds_to_sec_nanosec
from navprop_ros.pipeline.monitor import ConsistencyMonitor
from navprop_ros.pipeline.position import VehiclePosition
from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.bags.output_dirs import remove_bag_dir, save_figure
from navprop_ros.replay.replayer import BagInputs, ReplayResult

if TYPE_CHECKING:  # matplotlib is imported when a plot is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ['OUTPUT_TOPICS', 'OutputBag', 'BudgetSeries', 'SeriesRow', 'summary_text',
           'window_line', 'summary_line', 'alert_intervals', 'plot_budget', 'PlotSettings',
           'import_plotting']

#: one row of :class:`BudgetSeries`: ``(stamp_s, radius_m, bound_m, update_needed, groups,
#: time_to_update_s)``
SeriesRow = tuple[float, float, float, bool, dict[str, float], float]

#: the node's output topics and types
OUTPUT_TOPICS = {
    '/navprop/covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/navprop/budget': 'geometry_msgs/msg/Vector3Stamped',
    '/navprop/horizontal_error': 'std_msgs/msg/Float64',
    '/navprop/error_bound': 'std_msgs/msg/Float64',
    '/navprop/time_to_update': 'std_msgs/msg/Float64',
    '/navprop/protection_level': 'std_msgs/msg/Float64',
    '/navprop/error_ellipse': 'visualization_msgs/msg/Marker',
    '/navprop/update_needed': 'std_msgs/msg/Bool',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


class OutputBag:
    """The node's outputs, written to an MCAP rosbag2 (valid after :meth:`close`).

    ``probability`` is ``alert.probability``: that of the error ellipse;
    ``/navprop/protection_level`` gets no messages when the snapshots have
    none (``integrity.risk`` 0), as the node publishes none; ``intervals``
    names the sources given as intervals (the ``intervals`` diagnostic);
    ``consistency``, the replay's monitor, gives the node's ``consistency.*``
    key-values and conditions at each snapshot.
    """

    def __init__(self, path: Path, frame_id: str, *, threshold_m: float,
                 quantity: str, position: VehiclePosition | None = None,
                 probability: float = 0.95, intervals: Sequence[str] = (),
                 consistency: ConsistencyMonitor | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2 import CompressionFormat, CompressionMode
        remove_bag_dir(path)  # an earlier output bag; never a link, never anything else
        self.frame_id = frame_id
        #: where the covariance pose is put (the origin without one), as the node does
        self.position = position
        self.threshold_m = threshold_m
        self.quantity = quantity
        self.probability = probability
        self.intervals = tuple(intervals)
        self.consistency = consistency
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        self.conns = {topic: self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                      for topic, msgtype in OUTPUT_TOPICS.items()}
        self.count = 0

    def _put(self, topic: str, ns: int, raw: bytes) -> None:
        self.writer.write(self.conns[topic], ns, raw)
        self.count += 1

    def write(self, snap: Snapshot) -> None:
        """Write the nine outputs of one snapshot, stamped and logged at its time.

        The messages are written straight as CDR bytes by the node's encoders
        (:mod:`navprop_ros.messages.cdr`), the bytes rosbags' serialiser gives
        (test_replay_outputs checks each against it).
        """
        sec, nanosec = seconds_to_sec_nanosec(snap.stamp_s)
        ns = sec * 1_000_000_000 + nanosec
        x, y, z = self.position.xyz() if self.position is not None else (0.0, 0.0, 0.0)
        self._put('/navprop/covariance', ns,
                  encode_pose_covariance_cdr(sec, nanosec, self.frame_id,
                                             (x, y, z, 0.0, 0.0, 0.0, 1.0),
                                             pose_covariance36(snap)))
        self._put('/navprop/budget', ns, encode_vector3_stamped_cdr(
            sec, nanosec, self.frame_id, (snap.radius_m, snap.bound_m, snap.time_to_update_s)))
        self._put('/navprop/horizontal_error', ns, encode_float64_value_cdr(snap.radius_m))
        self._put('/navprop/error_bound', ns, encode_float64_value_cdr(snap.bound_m))
        self._put('/navprop/time_to_update', ns,
                  encode_float64_value_cdr(snap.time_to_update_s))
        if math.isfinite(snap.protection_level_m):  # NaN: integrity.risk 0, no message
            self._put('/navprop/protection_level', ns,
                      encode_float64_value_cdr(snap.protection_level_m))
        self._put('/navprop/error_ellipse', ns, encode_ellipse_marker_cdr(
            sec, nanosec, self.frame_id, (x, y, z), error_ellipse(snap.cov_pos, self.probability)))
        self._put('/navprop/update_needed', ns, encode_bool_cdr(bool(snap.update_needed)))
        conditions, extra = ([], []) if self.consistency is None else \
            self.consistency.diagnostics()
        self._put('/diagnostics', ns, encode_diagnostics_cdr(
            sec, nanosec, budget_status(snap, threshold_m=self.threshold_m,
                                        quantity=self.quantity, intervals=self.intervals,
                                        conditions=conditions, extra=extra)))

    def close(self) -> None:
        """Finish the bag (footer, index, metadata.yaml)."""
        self.writer.close()


def _fmt(x: float) -> str:
    return format(float(x), '.9g')


class BudgetSeries:
    """Per-snapshot rows for the CSV and the plot.

    The CSV (:meth:`csv`): time, radius, bound (the elapsed bound: the
    largest radius since the last alignment, fix or reset), forecast, alert
    and each term's 1-sigma contribution (``<term>_sigma_m``: 1-sigma, beside a
    ``radius_m`` at ``alert.probability``), fixed formatting (byte-identical
    for the same snapshots). ``protection_level_m`` is the radius at
    ``integrity.risk`` (``risk``; empty when 0: off); the last column,
    ``intervals``, names the sources given as intervals (``;``-separated,
    the same on every row; empty when none). :attr:`rows` holds per
    snapshot ``(stamp_s, radius_m, bound_m, update_needed, groups,
    time_to_update_s)``, :attr:`protection_levels` the protection levels (m).
    """

    def __init__(self, risk: float = default_of('integrity.risk'),
                 intervals: Sequence[str] = ()) -> None:
        self.risk = risk
        self.intervals = ';'.join(intervals)
        self.protection_levels: list[float] = []
        self.term_names: tuple[str, ...] | None = None
        self.buffer = io.StringIO()
        self.rows: list[SeriesRow] = []

    def write(self, snap: Snapshot) -> None:
        """Add one snapshot's row."""
        if self.term_names is None:
            self.term_names = tuple(snap.terms)
            # the terms are 1-sigma, the radius is at alert.probability: the names say so
            sigmas = [f'{n}_sigma_m' for n in self.term_names]
            self.buffer.write(','.join(['time_s', 'radius_m', 'bound_m', 'time_to_update_s',
                                        'update_needed', 'protection_level_m'] + sigmas
                                       + ['intervals']) + '\n')
        level = snap.protection_level_m
        self.protection_levels.append(level)
        self.buffer.write(','.join([format(snap.stamp_s, '.6f'), _fmt(snap.radius_m),
                                    _fmt(snap.bound_m), _fmt(snap.time_to_update_s),
                                    '1' if snap.update_needed else '0',
                                    _fmt(level) if math.isfinite(level) else '']
                                   + [_fmt(snap.terms[n]) for n in self.term_names]
                                   + [self.intervals]) + '\n')
        self.rows.append((snap.stamp_s, snap.radius_m, snap.bound_m, snap.update_needed,
                          snap.groups, snap.time_to_update_s))

    def csv(self) -> str:
        """Return the CSV text (empty before the first snapshot)."""
        return self.buffer.getvalue()

    def close(self) -> None:
        """Nothing to finish (a sink, as :class:`OutputBag`)."""


def summary_line(result: ReplayResult, series: BudgetSeries,
                 start_s: float | None = None) -> str:
    """Return the one-line summary printed per bag (times in minutes since ``start_s``)."""
    radii = [r[1] for r in series.rows]
    parts = [f'{result.bag}: {result.read} messages ({result.processed} processed, '
             f'{sum(result.rejected.values())} rejected), {result.snapshots} snapshots']
    if result.latitude:
        parts.append(f'model {result.model}, latitude {result.latitude}')
    if radii:
        parts.append(f'radius final {radii[-1]:.1f} m max {max(radii):.1f} m')
        t0 = series.rows[0][0] if start_s is None else start_s
        alerts = _alert_lines(series.rows, t0)
        parts.append(alerts[0].removeprefix('alert: ') + (
            f' (+{len(alert_intervals(series.rows)) - 1} more)' if len(alerts) > 1 else ''))
    if result.consistency is not None and result.consistency.epochs:
        parts.append(f'containment {100 * result.consistency.containment:.1f}% '
                     f'mean NEES {result.consistency.mean_nees:.2f}')
    if result.window is not None:
        parts.append(f'window {result.window.verdict}')
    if result.stopped:
        parts.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        parts.append('INTERRUPTED')
    return '; '.join(parts)


def alert_intervals(rows: list[SeriesRow]) -> list[tuple[float, float | None]]:
    """Return the update-needed intervals as ``(start_s, end_s)``, stamps of the rows.

    An interval starts at the first row with ``update_needed`` and ends at
    the next row without it; ``end_s`` is None when it lasts to the last row.
    """
    out: list[tuple[float, float | None]] = []
    start: float | None = None
    for row in rows:
        if row[3] and start is None:
            start = row[0]
        elif not row[3] and start is not None:
            out.append((start, row[0]))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def _alert_lines(rows: list[SeriesRow], start_s: float) -> list[str]:
    """Return the summary's alert lines: each interval in minutes since the bag's start."""
    intervals = alert_intervals(rows)
    if not intervals:
        return ['alert: update never needed']
    lines = []
    for begin, end in intervals[:20]:
        if end is None:
            lines.append(f'alert: update needed from {(begin - start_s) / 60:.1f} min to the '
                         f'end ({(rows[-1][0] - begin) / 60:.1f} min)')
        else:
            lines.append(f'alert: update needed from {(begin - start_s) / 60:.1f} min for '
                         f'{(end - begin) / 60:.1f} min')
    if len(intervals) > 20:
        lines.append(f'alert: and {len(intervals) - 20} more intervals')
    return lines


def summary_text(result: ReplayResult, bag_path: Path, params_name: str,
                 inputs: BagInputs, series: BudgetSeries, elapsed: float,
                 start_s: float | None = None) -> str:
    """Return ``summary.txt``: accounting, counters, budget figures, consistency.

    Times are given in minutes since ``start_s``, the bag's start (its first
    log time; the first output's time when None).
    """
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
    if result.latitude:
        lines.append(f'model: {result.model}; latitude: {result.latitude}')
    rows = series.rows
    lines.append(f'snapshots: {len(rows)}')
    if rows:
        radii = [r[1] for r in rows]
        bounds = [r[2] for r in rows]
        t0 = rows[0][0] if start_s is None else start_s
        lines.append(f'time: outputs from {(rows[0][0] - t0) / 60:.1f} to '
                     f'{(rows[-1][0] - t0) / 60:.1f} min since the bag\'s start '
                     f'(stamps {rows[0][0]:.3f} s to {rows[-1][0]:.3f} s)')
        lines.append(f'radius: final {radii[-1]:.3f} m, max {max(radii):.3f} m')
        lines.append(f'bound: final {bounds[-1]:.3f} m, max {max(bounds):.3f} m')
        if series.risk > 0.0:
            levels = series.protection_levels
            lines.append(f'protection level at integrity risk {series.risk:g}: final '
                         f'{levels[-1]:.3f} m, max {max(levels):.3f} m')
        lines.extend(_alert_lines(rows, t0))
    if result.consistency is not None:
        lines.append(result.consistency.describe())
    if result.window is not None:
        lines.append(window_line(result.window, result.verdicts, result.inflation))
    if result.stopped:
        lines.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        lines.append('INTERRUPTED: the outputs cover the messages read before Ctrl-C or '
                     'SIGTERM')
    lines.append(f'replay time: {elapsed:.2f} s')
    return '\n'.join(lines) + '\n'


#: colours of the source groups, none red (alerts and the threshold), cyan (fixes) or black (the
#: bound); at least one per group the full model has (16), so none shares another's colour
_GROUP_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:purple', 'tab:brown', 'tab:pink',
                  'tab:olive', 'tab:gray', 'navy', 'gold', 'teal', 'salmon', 'slateblue', 'lime',
                  'indigo', 'khaki', 'orchid', 'peru', 'lightsteelblue', 'darkseagreen')
_FIX_COLOUR = 'tab:cyan'


@dataclass(frozen=True, kw_only=True)
class PlotSettings:
    """What ``budget.png`` draws beside the series: the alert set-up and the time origin.

    Parameters
    ----------
    threshold_m : float
        ``alert.threshold_m``, m.
    probability : float
        ``alert.probability`` (0.95: the radius holds 95 % of the error).
    lookahead_s, warn_before_s : float
        ``alert.lookahead_s`` (the forecast's cap) and ``alert.warn_before_s``
        (the warning lead), s.
    quantity : str
        ``alert.quantity``: the alert watches the elapsed bound (``'bound'``)
        or the radius (``'radius'``).
    start_s : float or None
        The bag's start (its first log time), s; None: the first output.
    """

    threshold_m: float
    probability: float
    lookahead_s: float
    warn_before_s: float
    quantity: str
    start_s: float | None = None

    @classmethod
    def from_params(cls, params: dict[str, Any], start_s: float | None) -> 'PlotSettings':
        """Return the settings of validated parameters."""
        return cls(threshold_m=params['alert.threshold_m'],
                   probability=params['alert.probability'],
                   lookahead_s=params['alert.lookahead_s'],
                   warn_before_s=params['alert.warn_before_s'],
                   quantity=params['alert.quantity'], start_s=start_s)


def _minutes(stamps: Sequence[float], t0: float) -> NDArray[np.float64]:
    return (np.asarray(stamps, dtype=float) - t0) / 60.0


def _stack(rows: list[SeriesRow], radius: NDArray[np.float64],
           top: float) -> tuple[list[str], NDArray[np.float64], list[str]]:
    """Return the visible groups, their layers (rows x groups, m) and colours.

    A layer is the group's share of the variance times the radius; a group
    whose layer never reaches 0.2 % of ``top`` is left out (it could not be
    seen, so it gets no legend entry). The colours follow the sorted group
    names, so a group keeps its colour whichever others are visible; with
    more groups than colours they go by the visible ones' order instead, so
    no two visible groups share one while the palette lasts.
    """
    groups = sorted({g for r in rows for g in r[4]})
    var = np.array([[r[4].get(g, 0.0) ** 2 for g in groups] for r in rows])
    total = var.sum(axis=1)
    share = np.divide(var, total[:, None], out=np.zeros_like(var), where=total[:, None] > 0)
    layers = share * radius[:, None]
    keep = [k for k in range(len(groups)) if layers[:, k].max() >= 0.002 * top]
    order = keep if len(groups) <= len(_GROUP_COLOURS) else range(len(keep))
    colours = [_GROUP_COLOURS[k % len(_GROUP_COLOURS)] for k in order]
    return [groups[k] for k in keep], layers[:, keep], colours


def _draw_radius(ax: 'Axes', rows: list[SeriesRow], t: NDArray[np.float64],
                 settings: PlotSettings) -> float:
    """Draw the stack by group, the bound and the threshold on one axis; return its top.

    Each band is its group's share of the variance times the radius, so the
    bands add up to the radius (a group's own radius would not). A threshold
    above the axis is drawn as an arrow at the top edge, and said so in the
    legend.
    """
    radius = np.array([r[1] for r in rows])
    bound = np.array([r[2] for r in rows])
    watched = bound if settings.quantity == 'bound' else radius
    top = max(float(radius.max()), float(bound.max()), 1e-9)
    if settings.threshold_m <= 4.0 * top or watched.max() >= 0.25 * settings.threshold_m:
        top = max(top, settings.threshold_m)
    top *= 1.08
    groups, layers, colours = _stack(rows, radius, top)
    percent = f'{100 * settings.probability:g} %'
    if groups:
        ax.stackplot(t, layers.T, labels=[f'{g}: share of the {percent} radius' for g in groups],
                     colors=colours, alpha=0.85, zorder=2)
    # the elapsed bound is the largest radius since the last update: same axis
    ax.plot(t, bound, 'k--', lw=1.4, label='elapsed bound', zorder=3)
    if settings.threshold_m <= top:
        ax.axhline(settings.threshold_m, color='red', lw=1.2, zorder=3,
                   label=f'alert.threshold_m {settings.threshold_m:g} m')
    else:
        ax.annotate('', xy=(0.985, 1.0), xycoords='axes fraction', xytext=(0.985, 0.86),
                    zorder=5, arrowprops={'arrowstyle': '->', 'color': 'red', 'lw': 1.5})
        ax.text(0.975, 0.93, f'threshold {settings.threshold_m:g} m above', ha='right',
                va='center', color='red', fontsize=8, zorder=5, transform=ax.transAxes,
                bbox={'facecolor': 'white', 'edgecolor': 'none', 'alpha': 0.8, 'pad': 1.5})
        ax.plot([], [], color='red', lw=1.2, marker='^', ms=5,
                label=f'alert.threshold_m {settings.threshold_m:g} m:\noff scale above (arrow)')
    ax.set_ylim(0.0, top)
    return top


def _draw_alerts(axes: tuple['Axes', ...], rows: list[SeriesRow], t0: float) -> None:
    """Shade each update-needed interval behind everything on every panel."""
    end = rows[-1][0]
    for k, (begin, stop) in enumerate(alert_intervals(rows)):
        lo, hi = _minutes([begin, end if stop is None else stop], t0)
        for ax in axes:
            ax.axvspan(lo, hi, color='red', alpha=0.12, lw=0, zorder=0,
                       label='update needed' if k == 0 and ax is axes[0] else None)


def _draw_forecast(ax: 'Axes', rows: list[SeriesRow], t: NDArray[np.float64],
                   settings: PlotSettings) -> None:
    """Draw ~/time_to_update in minutes, capped at the lookahead, and the warning lead."""
    cap = settings.lookahead_s / 60.0
    ttu = np.minimum(np.array([r[5] for r in rows], dtype=float) / 60.0, cap)
    ax.plot(t, ttu, color='tab:blue', lw=1.4, label='time to update', zorder=2)
    ax.axhline(settings.warn_before_s / 60.0, color='red', ls=':', lw=1.2, zorder=3,
               label=f'warning lead {settings.warn_before_s / 60:g} min')
    ax.set_ylim(0.0, cap * 1.05)
    ax.set_ylabel(f'time to update, min\n(capped at {cap:g})')


def _draw_fixes(ax: 'Axes', strip: 'Axes', minutes: NDArray[np.float64], top: float) -> None:
    """Mark the fixes in their own colour: a thin tick each on their strip.

    Few fixes (20 at most) are also drawn as dotted lines across the radius
    panel; more would hide it.
    """
    strip.set_yticks([])
    strip.set_ylim(0.0, 1.0)
    strip.set_ylabel('fixes', rotation=0, ha='right', va='center')
    if minutes.size == 0:
        strip.text(0.5, 0.5, 'no fix', ha='center', va='center', fontsize=8,
                   transform=strip.transAxes)
        return
    strip.vlines(minutes, 0.0, 1.0, colors=_FIX_COLOUR, lw=0.8, label=f'fix ({minutes.size})')
    if minutes.size <= 20:
        ax.vlines(minutes, 0.0, top, colors=_FIX_COLOUR, linestyles=':', lw=1.4, label='fix',
                  zorder=4)


def import_plotting() -> None:
    """Import what :func:`plot_budget` draws with (a worker forked afterwards has it)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401


def plot_budget(path: Path, series: BudgetSeries, fix_times: list[float], title: str,
                settings: PlotSettings) -> 'Figure':
    """Write ``budget.png`` and return its matplotlib Figure.

    The radius split by source group with the bound and the threshold, the
    fixes' strip under it, and under that the forecast time to update; alerts
    shaded, time in minutes since the bag's start.
    """
    # the object API with the Agg canvas: no pyplot state, and a third less import time
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 6.4), dpi=100)
    FigureCanvasAgg(fig)
    ax, strip, low = fig.subplots(3, 1, sharex=True,
                                  gridspec_kw={'height_ratios': (3, 0.22, 1.3)})
    rows = series.rows
    percent = f'{100 * settings.probability:g} %'
    if rows:
        t0 = rows[0][0] if settings.start_s is None else settings.start_s
        t = _minutes([r[0] for r in rows], t0)
        _draw_alerts((ax, strip, low), rows, t0)
        top = _draw_radius(ax, rows, t, settings)
        _draw_fixes(ax, strip, _minutes(fix_times, t0), top)
        _draw_forecast(low, rows, t, settings)
        ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
        low.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
        if fix_times:
            strip.legend(loc='center left', bbox_to_anchor=(1.01, 0.5), fontsize=8,
                         frameon=False)
    else:
        ax.text(0.5, 0.5, 'no budget (the engine never aligned)', ha='center',
                transform=ax.transAxes)
    low.set_xlabel("time since the bag's start, min")
    ax.set_ylabel(f'horizontal error, m\n({percent} probability)')
    ax.set_title(f'{title}: the {percent} radius split into the source groups\' shares, '
                 'bound and alert threshold', fontsize=10)
    for axis in (ax, low):
        axis.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def window_line(window: WindowVerdict, verdicts: dict[str, int], inflation: float = 1.0) -> str:
    """Return the summary's line of the consistency window at the end (the node's verdict).

    ``consistency window: <verdict> (...)``: the verdict, mean NEES,
    containment, fixes and scale the node's ``/diagnostics`` would show after
    the bag, its crew message, the ``consistency.inflate`` factor on the
    budget written at the end (when above 1), and how often each verdict was
    given.
    """
    counts = ', '.join(f'{name} {verdicts.get(name, 0)}' for name in VERDICTS)
    inflated = f'; published budget inflated {inflation:.2f}x (consistency.inflate)' \
        if inflation > 1.0 else ''
    return (f'consistency window: {window.verdict} (mean NEES {window.mean_nees:.3f}, '
            f'containment {window.containment:.3f}, {window.epochs} of {window.window} fixes, '
            f'scale {window.scale:.3f}): {window.describe()}{inflated}; verdicts after each '
            f'fix: {counts}')
