# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The ``/diagnostics`` status of the budget, built once for the node and the replay.

:func:`budget_status` is pure: from a snapshot and the input health it
returns a :class:`BudgetStatus` (level, message, key-values), which the node
turns into an rclpy ``diagnostic_msgs/msg/DiagnosticStatus`` and the replay
into a rosbags one. Nothing here imports rclpy or rosbags.

Levels: ERROR when the alert quantity (``alert.quantity``: the elapsed
bound or the radius) has reached the threshold, an input
is stale at ERROR or the node reports an internal error; WARN when an update
is forecast within the lookahead, before alignment, for a snapshot flag, a
stale input at WARN or an overload the node reports; OK otherwise. The
message leads with the worst condition and says "ok" only at OK.
"""

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.results import Linearisation, Snapshot

__all__ = ['BudgetStatus', 'budget_status', 'OK', 'WARN', 'ERROR', 'STATUS_NAME', 'HARDWARE_ID',
           'format_duration', 'latitude_text', 'percentiles']

#: diagnostic_msgs/msg/DiagnosticStatus levels
OK, WARN, ERROR = 0, 1, 2
#: the status name and hardware id
STATUS_NAME = 'navprop: inertial error budget'
HARDWARE_ID = 'navprop'


@dataclass(frozen=True, kw_only=True)
class BudgetStatus:
    """One diagnostic status, independent of the ROS client library.

    Attributes
    ----------
    level : int
        :data:`OK`, :data:`WARN` or :data:`ERROR`.
    message : str
        One line for an operator.
    values : tuple of (str, str)
        Key-values in order.
    name, hardware_id : str
        :data:`STATUS_NAME` and :data:`HARDWARE_ID`.
    """

    level: int
    message: str
    values: tuple[tuple[str, str], ...]
    name: str = STATUS_NAME
    hardware_id: str = HARDWARE_ID


def format_duration(seconds: float) -> str:
    """Return a duration for a message: ``42 s``, ``3.5 min``, ``1.2 h`` (inf: not within ...)."""
    if math.isinf(seconds):
        return 'not within the lookahead'
    if seconds >= 3600:
        return f'{seconds / 3600:.1f} h'
    if seconds >= 60:
        return f'{seconds / 60:.1f} min'
    return f'{seconds:.0f} s'


def _budget_level(snapshot: Snapshot, threshold_m: float, name: str) -> tuple[int, str]:
    quantity = snapshot.bound_m if name == 'bound' else snapshot.radius_m
    ttu = snapshot.time_to_update_s
    if quantity >= threshold_m:
        return ERROR, f'update needed now: {name} {quantity:.0f} m >= threshold {threshold_m:.0f} m'
    if snapshot.update_needed:
        when = 'latched' if math.isinf(ttu) else f'in {format_duration(ttu)}'
        return WARN, f'update needed {when}: {name} {quantity:.0f} m'
    forecast = ('no update needed within the lookahead' if math.isinf(ttu)
                else f'update in {format_duration(ttu)}')
    return OK, f'ok: radius {snapshot.radius_m:.0f} m, {forecast}'


def latitude_text(where: Linearisation | None) -> str:
    """Return where the model is linearised, for the log and the ``latitude`` key.

    ``45.000 deg (position.latitude_deg)`` or ``60.000 deg (first fix)``;
    ``not used (model: report)`` for a model without a position.
    """
    return 'not used (model: report)' if where is None else where.describe()


def _snapshot_values(snapshot: Snapshot) -> list[tuple[str, str]]:
    values = [('budget_stamp_s', f'{snapshot.stamp_s:.6f}'),
              ('elapsed_s', f'{snapshot.elapsed_s:.3f}'),
              ('radius_m', f'{snapshot.radius_m:.3f}'),
              ('bound_m', f'{snapshot.bound_m:.3f}'),
              ('time_to_update_s', f'{snapshot.time_to_update_s:.3f}'),
              ('update_needed', str(snapshot.update_needed).lower()),
              ('heading_deg', f'{math.degrees(snapshot.heading_rad):.3f}'),
              ('speed_mps', f'{snapshot.speed_mps:.3f}'),
              ('latitude', latitude_text(snapshot.linearisation))]
    if math.isfinite(snapshot.protection_level_m):
        values.append(('protection_level_m', f'{snapshot.protection_level_m:.3f}'))
    values += [(f'source.{k}_m', f'{v:.3f}') for k, v in snapshot.groups.items()]
    values += [(f'term.{k}_m', f'{v:.3f}') for k, v in snapshot.terms.items()]
    if snapshot.flags:
        values.append(('flags', ','.join(snapshot.flags)))
    return values


def _stale_conditions(stale: Mapping[str, str]) -> list[tuple[int, str]]:
    errors = sorted(r for r, s in stale.items() if s == 'ERROR')
    warns = sorted(r for r, s in stale.items() if s == 'WARN')
    found = []
    if errors:
        found.append((ERROR, f'{", ".join(errors)} stale: budget cannot be trusted'))
    if warns:
        found.append((WARN, f'{", ".join(warns)} stale'))
    return found


def _compose(found: Sequence[tuple[int, str]], summary: str) -> tuple[int, str]:
    """Return the worst level and the conditions, worst first; "ok" only at OK."""
    level = max(lvl for lvl, _ in found)
    ordered = sorted(found, key=lambda item: -item[0])
    texts = [text for _, text in ordered if not (level > OK and text.startswith('ok:'))]
    if level > OK and summary and not any('radius' in t for t in texts):
        texts.append('last ' + summary)
    return level, '; '.join(texts)


def _count_values(counters: Mapping[str, int]) -> list[tuple[str, str]]:
    values = []
    rejected = 0
    for key, count in sorted(counters.items()):
        values.append((f'count.{key}', str(count)))
        if not key.endswith(('.accepted', '.late', '.covariance_floored')) and '.' in key \
                and not key.startswith(('internal.', 'overload.', 'time_base.', 'clock.')) \
                and key != 'queue.waited':
            rejected += count
    values.append(('rejected_total', str(rejected)))
    return values


def percentiles(values: NDArray[np.float64], qs: Sequence[float]) -> list[float]:
    """Return ``np.percentile(values, qs)`` (its default, linear method), exactly.

    The same order statistics and the same interpolation (numpy's ``_lerp``:
    from the upper neighbour once the weight reaches 1/2) after one
    partition, without numpy's general machinery, which cost more than the
    rest of the ``/diagnostics`` status at every tick. ``values`` (finite,
    not empty) is partitioned in place.
    """
    n = values.size
    picks = []
    for q in qs:
        virtual = (n - 1) * (q / 100)
        lower = math.floor(virtual)
        picks.append((n - 1, n - 1, virtual + 1.0) if virtual >= n - 1
                     else (lower, lower + 1, virtual - lower))
    values.partition(sorted({k for lo, hi, _ in picks for k in (lo, hi)}))
    out = []
    for lo, hi, gamma in picks:
        a, b = float(values[lo]), float(values[hi])
        diff = b - a
        out.append(a + diff * gamma if gamma < 0.5 else b - diff * (1.0 - gamma))
    return out


def _latency_values(latencies_ms: Sequence[float], name: str = '') -> list[tuple[str, str]]:
    """Return ``latency.<name>p50_ms``, ``p99`` and ``max`` of ``latencies_ms`` (none if empty)."""
    if not len(latencies_ms):
        return []
    lat = np.fromiter(latencies_ms, dtype=np.float64, count=len(latencies_ms))
    top = float(lat.max())
    p50, p99 = percentiles(lat, (50, 99))  # one partition for both, at every tick
    return [(f'latency.{name}p50_ms', f'{p50:.3f}'), (f'latency.{name}p99_ms', f'{p99:.3f}'),
            (f'latency.{name}max_ms', f'{top:.3f}')]


def budget_status(snapshot: Snapshot | None, *, threshold_m: float, quantity: str,
                  stale: Mapping[str, str] | None = None,
                  counters: Mapping[str, int] | None = None,
                  rates: Mapping[str, float] | None = None,
                  latencies_ms: Sequence[float] = (),
                  latencies_cpu_ms: Sequence[float] = (),
                  conditions: Sequence[tuple[int, str]] = (),
                  extra: Sequence[tuple[str, str]] = (),
                  intervals: Sequence[str] = ()) -> BudgetStatus:
    """Return the budget's diagnostic status.

    Parameters
    ----------
    snapshot : Snapshot or None
        The latest budget (None before alignment).
    threshold_m : float
        ``alert.threshold_m``, m.
    quantity : str
        ``alert.quantity``: ``'bound'`` or ``'radius'``, the one compared.
    stale : mapping, optional
        Input role to ``'WARN'`` or ``'ERROR'`` (the node's silence checks).
    counters : mapping, optional
        Input counters (``<input>.<outcome>``): ``count.*`` keys and
        ``rejected_total``; omitted when None.
    rates : mapping, optional
        Input rates, Hz: ``rate.*_hz`` keys.
    latencies_ms : sequence of float
        Tick latencies, ms: ``latency.p50_ms``, ``p99`` and ``max`` when not empty.
    latencies_cpu_ms : sequence of float
        The node thread's CPU time over each of those spans, ms:
        ``latency.cpu_p50_ms``, ``cpu_p99`` and ``cpu_max`` when not empty (a
        tick whose latency is well above its CPU time waited: preempted).
    conditions : sequence of (int, str)
        Further ``(level, text)`` the node found (overload, internal errors).
    extra : sequence of (str, str)
        Further key-values (output rate, lag), after ``rate.*``.
    intervals : sequence of str
        The sources given as intervals (``sources.<name>``): the key
        ``intervals``, comma-separated, ``none`` when empty.

    Returns
    -------
    BudgetStatus
        Keys in order: the snapshot's and ``intervals`` (with a snapshot), ``stale.*``, ``rate.*``,
        ``count.*`` and ``rejected_total``, ``latency.*``.
    """
    stale = stale or {}
    summary = ''
    if snapshot is None:
        found, values = [(WARN, 'waiting for heading to align')], []
    else:
        found = [_budget_level(snapshot, threshold_m, quantity)]
        if snapshot.flags:
            found.append((WARN, ', '.join(snapshot.flags)))
        summary = f'radius {snapshot.radius_m:.0f} m, bound {snapshot.bound_m:.0f} m'
        values = _snapshot_values(snapshot) + [('intervals', ', '.join(intervals) or 'none')]
    values += [(f'stale.{role}', severity) for role, severity in sorted(stale.items())]
    level, message = _compose(found + _stale_conditions(stale) + list(conditions), summary)
    values += [(f'rate.{k}_hz', f'{v:.2f}') for k, v in sorted((rates or {}).items())]
    values += list(extra)
    if counters is not None:
        values += _count_values(counters)
    values += _latency_values(latencies_ms)
    values += _latency_values(latencies_cpu_ms, 'cpu_')
    return BudgetStatus(level=level, message=message, values=tuple(values))
