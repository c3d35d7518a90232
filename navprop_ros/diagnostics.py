"""The ``/diagnostics`` status of the budget, built once for the node and the replay.

:func:`budget_status` is pure: from a snapshot and the input health it
returns a :class:`BudgetStatus` (level, message, key-values), which the node
turns into an rclpy ``diagnostic_msgs/msg/DiagnosticStatus`` and the replay
into a rosbags one. Nothing here imports rclpy or rosbags.

Levels: ERROR when the alert quantity (the bound with
``alert.use_envelope``, else the radius) has reached the threshold or an
input is stale at ERROR; WARN when an update is forecast within the
lookahead, before alignment, for a snapshot flag or a stale input at WARN;
OK otherwise.
"""

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from navprop_ros.core.budget import Snapshot

__all__ = ['BudgetStatus', 'budget_status', 'OK', 'WARN', 'ERROR', 'STATUS_NAME', 'HARDWARE_ID',
           'format_duration']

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
    """Return a duration for a message: ``42 s``, ``3.5 min``, ``1.2 h`` or beyond the lookahead."""
    if math.isinf(seconds):
        return 'beyond the lookahead'
    if seconds >= 3600:
        return f'{seconds / 3600:.1f} h'
    if seconds >= 60:
        return f'{seconds / 60:.1f} min'
    return f'{seconds:.0f} s'


def _budget_level(snapshot: Snapshot, threshold_m: float,
                  use_envelope: bool) -> tuple[int, str]:
    quantity = snapshot.bound_m if use_envelope else snapshot.radius_m
    name = 'bound' if use_envelope else 'radius'
    if quantity >= threshold_m:
        return ERROR, f'update needed now: {name} {quantity:.0f} m >= threshold {threshold_m:.0f} m'
    if snapshot.update_needed:
        return WARN, f'update needed in {format_duration(snapshot.time_to_update_s)}'
    message = (f'ok: radius {snapshot.radius_m:.0f} m, update in '
               f'{format_duration(snapshot.time_to_update_s)}')
    if snapshot.flags:
        return WARN, message + ' (' + ', '.join(snapshot.flags) + ')'
    return OK, message


def _snapshot_values(snapshot: Snapshot) -> list[tuple[str, str]]:
    values = [('budget_stamp_s', f'{snapshot.stamp_s:.6f}'),
              ('elapsed_s', f'{snapshot.elapsed_s:.3f}'),
              ('radius_m', f'{snapshot.radius_m:.3f}'),
              ('bound_m', f'{snapshot.bound_m:.3f}'),
              ('time_to_update_s', f'{snapshot.time_to_update_s:.3f}'),
              ('update_needed', str(snapshot.update_needed).lower()),
              ('heading_deg', f'{math.degrees(snapshot.heading_rad):.3f}'),
              ('speed_mps', f'{snapshot.speed_mps:.3f}')]
    values += [(f'source.{k}_m', f'{v:.3f}') for k, v in snapshot.groups.items()]
    values += [(f'term.{k}_m', f'{v:.3f}') for k, v in snapshot.terms.items()]
    if snapshot.flags:
        values.append(('flags', ','.join(snapshot.flags)))
    return values


def _with_stale(level: int, message: str, stale: Mapping[str, str]) -> tuple[int, str]:
    errors = sorted(r for r, s in stale.items() if s == 'ERROR')
    warns = sorted(r for r, s in stale.items() if s == 'WARN')
    if errors:
        return ERROR, f'{", ".join(errors)} stale: budget cannot be trusted; ' + message
    if warns and level == OK:
        return WARN, f'{", ".join(warns)} stale; ' + message
    return level, message


def _count_values(counters: Mapping[str, int]) -> list[tuple[str, str]]:
    values = []
    rejected = 0
    for key, count in sorted(counters.items()):
        values.append((f'count.{key}', str(count)))
        if not key.endswith(('.accepted', '.late')) and '.' in key:
            rejected += count
    values.append(('rejected_total', str(rejected)))
    return values


def _latency_values(latencies_ms: Sequence[float]) -> list[tuple[str, str]]:
    if not len(latencies_ms):
        return []
    lat = np.asarray(latencies_ms, dtype=float)
    return [('latency.p50_ms', f'{np.percentile(lat, 50):.3f}'),
            ('latency.p99_ms', f'{np.percentile(lat, 99):.3f}'),
            ('latency.max_ms', f'{lat.max():.3f}')]


def budget_status(snapshot: Snapshot | None, *, threshold_m: float, use_envelope: bool,
                  stale: Mapping[str, str] | None = None,
                  counters: Mapping[str, int] | None = None,
                  rates: Mapping[str, float] | None = None,
                  latencies_ms: Sequence[float] = ()) -> BudgetStatus:
    """Return the budget's diagnostic status.

    Parameters
    ----------
    snapshot : Snapshot or None
        The latest budget (None before alignment).
    threshold_m : float
        ``alert.threshold_m``, m.
    use_envelope : bool
        ``alert.use_envelope``: the bound, not the radius, is compared.
    stale : mapping, optional
        Input role to ``'WARN'`` or ``'ERROR'`` (the node's silence checks).
    counters : mapping, optional
        Input counters (``<input>.<outcome>``): ``count.*`` keys and
        ``rejected_total``; omitted when None.
    rates : mapping, optional
        Input rates, Hz: ``rate.*_hz`` keys.
    latencies_ms : sequence of float
        Tick latencies, ms: ``latency.*`` keys when not empty.

    Returns
    -------
    BudgetStatus
        Keys in order: the snapshot's, ``stale.*``, ``rate.*``, ``count.*``
        and ``rejected_total``, ``latency.*``.
    """
    stale = stale or {}
    if snapshot is None:
        level, message, values = WARN, 'waiting for heading to align', []
    else:
        level, message = _budget_level(snapshot, threshold_m, use_envelope)
        values = _snapshot_values(snapshot)
    values += [(f'stale.{role}', severity) for role, severity in sorted(stale.items())]
    level, message = _with_stale(level, message, stale)
    values += [(f'rate.{k}_hz', f'{v:.2f}') for k, v in sorted((rates or {}).items())]
    if counters is not None:
        values += _count_values(counters)
    values += _latency_values(latencies_ms)
    return BudgetStatus(level=level, message=message, values=tuple(values))
