# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The routing policy: which messages feed which engine input, and at what time.

:class:`InputRouter` decides from the parameters which input roles are
subscribed, which stamp an input takes (header, receive time, or the engine's
clock for a headerless one), where the heading and the speed come from, and
how one message's inputs count; :mod:`navprop_ros.messages.msgconv` reads the values.
The node and the replay route through the same router.
"""

import math
from dataclasses import replace
from typing import Any, Callable, Protocol

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.cdr import ImuBatch
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.interleave import HEADING, Interleaved, SPEED
from navprop_ros.core.engine.results import combine, FeedResult
from navprop_ros.messages.msgconv import (fix_covariance_m2, fix_position_problem, fix_usable,
                                          float_heading_rad, float_speed_mps, imu_fields,
                                          odom_heading_rad, odom_speed_mps, stamp_seconds,
                                          twist_speed_mps)
from navprop_ros.messages.roles import ROLES

__all__ = ['ROLES', 'Router', 'InputRouter', 'NO_ORIENTATION_CAUSE', 'no_budget_cause']

#: why ``heading.source: imu`` gives no budget from an IMU without orientation (REP-145)
NO_ORIENTATION_CAUSE = ('the IMU has no orientation (orientation_covariance[0] = -1): '
                        'heading.source imu cannot work; set heading.source: odom or topic')


def no_budget_cause(heading_source: str, engine: BudgetEngine) -> str | None:
    """Return why the inputs fed so far cannot give a budget; None if one may still come.

    The one judgement of the node (after ``heading_timeout_s`` without a
    budget: diagnostics ERROR, ``update_needed`` true) and of the replay (a
    bag that ends without a budget: exit status 2): with ``heading.source:
    imu`` an engine that never aligned while the IMU came without
    orientation (``heading.no_orientation`` counted) never will.
    """
    if heading_source == 'imu' and not engine.started \
            and engine.counters['heading.no_orientation']:
        return NO_ORIENTATION_CAUSE
    return None


class Router(Protocol):
    """What the node, the replay and the tools call on a router.

    :class:`InputRouter` is one; :class:`navprop_ros.pipeline.position.PositionTap`
    wraps one.
    """

    @property
    def use_header(self) -> bool:
        """Return whether inputs with a header take its stamp (``time_source: header``)."""

    def roles(self) -> tuple[str, ...]:
        """Return the input roles subscribed to."""

    def feed(self, role: str, msg: Any, receive_s: float) -> FeedResult:
        """Feed one message of ``role`` received at ``receive_s`` (s)."""

    def interleaved_value(self, role: str, msg: Any) -> tuple[int, float]:
        """Return the ``(kind, value)`` of a headerless heading or speed message."""

    def feed_imu_batch(self, batch: ImuBatch, receive_s: NDArray[np.float64],
                       interleaved: Interleaved | None = None) -> FeedResult:
        """Feed consecutive IMU messages at once, with the headerless inputs among them."""


class InputRouter:
    """Route ROS messages to the engine according to the parameters.

    Parameters
    ----------
    engine : BudgetEngine
        The engine fed.
    params : dict
        Validated parameters (:func:`navprop_ros.pipeline.params.validate`).
    """

    def __init__(self, engine: BudgetEngine, params: dict[str, Any]) -> None:
        self.engine = engine
        self.heading_source = params['heading.source']
        self.speed_source = params['speed.source']
        self.use_header = params['time_source'] == 'header'
        self.max_ahead_s = float(params['max_dt_s'])
        if engine.config.heading_from_imu != (self.heading_source == 'imu'):
            raise ValueError('the engine must be built with heading_from_imu for '
                             'heading.source imu (navprop_ros.pipeline.params.engine_config does)')
        #: each role's handler: the converted message fed to the engine at its stamp
        self._handlers: dict[str, Callable[[Any, float | None], FeedResult]] = {
            'imu': self._on_imu, 'heading': self._on_heading, 'speed': self._on_speed,
            'twist': self._on_twist, 'odom': self._on_odom,
            'temperature': self._on_temperature, 'fix': self._on_fix}

    def roles(self) -> tuple[str, ...]:
        """Return the input roles these parameters subscribe to."""
        roles = ['imu', 'temperature', 'fix']
        if self.heading_source == 'topic':
            roles.append('heading')
        if self.speed_source == 'topic':
            roles.append('speed')
        if self.speed_source == 'twist':
            roles.append('twist')
        if 'odom' in (self.heading_source, self.speed_source):
            roles.append('odom')
        return tuple(roles)

    def _stamp(self, msg: Any, receive_s: float) -> float | None:
        """Return the input's time: header, receive time, or None for 'now'.

        With ``time_source: header`` an input without a header (Float64
        heading or speed) is taken at the engine's clock, which the stamped
        inputs (the IMU: the time base) drive; before any stamped input, at
        its receive time.
        """
        if not self.use_header:
            return receive_s
        if hasattr(msg, 'header'):
            return stamp_seconds(msg)
        return None if math.isfinite(self.engine.now) else receive_s

    def feed(self, role: str, msg: Any, receive_s: float) -> FeedResult:
        """Convert one message and pass it on; return what the engine did with it.

        The result accounts for the message as one input: ``accepted`` is 0
        or 1 and ``rejected`` holds its one reason otherwise.
        """
        handler = self._handlers.get(role)
        if handler is None:
            raise KeyError(f'unknown input role {role!r}')
        stamp = self._stamp(msg, receive_s)
        if stamp is not None and self.use_header and stamp - receive_s > self.max_ahead_s:
            return self.engine.reject(self._source(role), 'future_stamp',
                                      f'{role} header stamp {stamp!r} is '
                                      f'{stamp - receive_s:.6g} s ahead of its receive time '
                                      f'{receive_s!r} (max_dt_s = {self.max_ahead_s:g} s)')
        return handler(msg, stamp)

    def _source(self, role: str) -> str:
        """Return the engine input a role feeds (its counters' prefix)."""
        if role == 'twist' or (role == 'odom' and self.speed_source == 'odom'):
            return 'speed'
        return 'heading' if role == 'odom' else role

    def interleaved_value(self, role: str, msg: Any) -> tuple[int, float]:
        """Return the ``(kind, value)`` of a headerless heading or speed message.

        For an :class:`~navprop_ros.core.engine.interleave.Interleaved` entry: the
        value the engine takes, converted as :meth:`feed` converts it.
        """
        if role == 'heading':
            return HEADING, float_heading_rad(msg)
        if role == 'speed':
            return SPEED, float_speed_mps(msg)
        raise KeyError(f'input role {role!r} has a header: it cannot be interleaved')

    def feed_imu_batch(self, batch: ImuBatch, receive_s: NDArray[np.float64],
                       interleaved: Interleaved | None = None) -> FeedResult:
        """Feed consecutive IMU messages at once: the same result as :meth:`feed` each.

        Parameters
        ----------
        batch : ImuBatch
            The messages (:func:`navprop_ros.messages.cdr.decode_imu_cdr`).
        receive_s : ndarray, shape (N,)
            Their receive (log) times, s.
        interleaved : Interleaved, optional
            Headerless headings and speeds that arrived among them (see
            :meth:`BudgetEngine.on_imu_batch`), by message position.

        Returns
        -------
        FeedResult
            The snapshots completed and the accounting of every message (the
            IMU messages and the interleaved ones).
        """
        events = Interleaved.empty() if interleaved is None else interleaved
        results: list[FeedResult] = []
        if self.use_header:
            ahead = batch.stamps - receive_s > self.max_ahead_s
            if ahead.any():
                results.append(self.engine.reject(
                    'imu', 'future_stamp', f'imu header stamps more than max_dt_s = '
                    f'{self.max_ahead_s:g} s ahead of their receive time', int(ahead.sum())))
                batch, receive_s, events = _drop_rows(batch, receive_s, events, ~ahead)
        if not results and _all_fields(batch):
            # the common case: one run of messages that carry every field
            return self.engine.on_imu_batch(
                batch.stamps if self.use_header else receive_s, quaternion=batch.quaternion,
                omega=batch.omega, force=batch.force, interleaved=events)
        self._feed_runs(batch, receive_s, events, results)
        return combine(results)

    def _feed_runs(self, batch: ImuBatch, receive_s: NDArray[np.float64], events: Interleaved,
                   results: list[FeedResult]) -> None:
        """Feed a batch as runs of messages that carry the same fields; append the results."""
        masks = np.stack([batch.has_quaternion, batch.has_omega, batch.has_force], axis=1)
        change = np.flatnonzero(np.any(masks[1:] != masks[:-1], axis=1)) + 1
        bounds = [0, *change.tolist(), len(batch)]
        for start, stop in zip(bounds[:-1], bounds[1:]):
            has_q, has_w, has_f = masks[start].tolist() if stop > start else (True,) * 3
            if not has_q and self.heading_source == 'imu':
                results.append(self.engine.warn(
                    'heading', 'no_orientation',
                    'heading.source is imu but the IMU has no orientation', stop - start))
            stamps = batch.stamps[start:stop] if self.use_header else receive_s[start:stop]
            results.append(self.engine.on_imu_batch(
                stamps,
                quaternion=batch.quaternion[start:stop] if has_q else None,
                omega=batch.omega[start:stop] if has_w else None,
                force=batch.force[start:stop] if has_f else None,
                interleaved=events.within(start, stop, last=stop == len(batch))))

    # -- handlers ------------------------------------------------------------------
    def _on_imu(self, msg: Any, stamp: float | None) -> FeedResult:
        q, omega, force = imu_fields(msg)
        if q is None and self.heading_source == 'imu':
            warning = self.engine.warn('heading', 'no_orientation',
                                       'heading.source is imu but the IMU has no orientation')
            return combine([warning, self.engine.on_imu(_stamped(stamp), omega=omega,
                                                        force=force)])
        return self.engine.on_imu(_stamped(stamp), quaternion=q, omega=omega, force=force)

    def _on_heading(self, msg: Any, stamp: float | None) -> FeedResult:
        return self.engine.on_heading(stamp, float_heading_rad(msg))

    def _on_speed(self, msg: Any, stamp: float | None) -> FeedResult:
        return self.engine.on_speed(stamp, float_speed_mps(msg))

    def _on_twist(self, msg: Any, stamp: float | None) -> FeedResult:
        return self.engine.on_speed(stamp, twist_speed_mps(msg))

    def _on_odom(self, msg: Any, stamp: float | None) -> FeedResult:
        parts: list[FeedResult] = []
        if self.speed_source == 'odom':
            parts.append(self.engine.on_speed(stamp, odom_speed_mps(msg)))
        if self.heading_source == 'odom':
            heading = odom_heading_rad(msg)
            if heading is None:
                parts.append(self.engine.reject('heading', 'non_unit_quaternion',
                                                'odometry orientation is not a unit quaternion'))
            else:
                parts.append(self.engine.on_heading(stamp, heading))
        return _one_message(parts)

    def _on_temperature(self, msg: Any, stamp: float | None) -> FeedResult:
        return self.engine.on_temperature(stamp, float(msg.temperature))

    def _on_fix(self, msg: Any, stamp: float | None) -> FeedResult:
        if not fix_usable(msg):
            return self.engine.reject('fix', 'no_fix', 'NavSatFix status is NO_FIX')
        problem = fix_position_problem(msg)
        if problem is not None:
            return self.engine.reject('fix', 'bad_position', problem)
        return self.engine.on_fix(_stamped(stamp), fix_covariance_m2(msg),
                                  latitude_deg=float(msg.latitude),
                                  altitude_m=float(msg.altitude))


def _stamped(stamp: float | None) -> float:
    """Return the stamp of an input with a header (only headerless ones go at the clock)."""
    if stamp is None:
        raise TypeError('an input with a header has no stamp')
    return stamp


def _all_fields(batch: ImuBatch) -> bool:
    """Return True if a non-empty batch's every message carries all three fields."""
    n = len(batch)
    count = np.count_nonzero
    return bool(n and count(batch.has_quaternion) == n and count(batch.has_omega) == n
                and count(batch.has_force) == n)


def _drop_rows(batch: ImuBatch, receive_s: NDArray[np.float64], events: Interleaved,
               keep: NDArray[np.bool_]) -> tuple[ImuBatch, NDArray[np.float64], Interleaved]:
    """Return a batch without the rows not kept; the interleaved inputs keep their place."""
    kept_before = np.concatenate([[0], np.cumsum(keep)]).astype(np.int64)
    kept = ImuBatch(stamps=batch.stamps[keep], quaternion=batch.quaternion[keep],
                    omega=batch.omega[keep], force=batch.force[keep],
                    has_quaternion=batch.has_quaternion[keep], has_omega=batch.has_omega[keep],
                    has_force=batch.has_force[keep])
    moved = Interleaved(index=kept_before[events.index], kind=events.kind, value=events.value)
    return kept, receive_s[keep], moved


def _one_message(parts: list[FeedResult]) -> FeedResult:
    """Return the results of one message's inputs as the message's result.

    The message counts as accepted when its first input (the primary: the
    speed when both come from odometry) is; otherwise it is refused for the
    last reason raised.
    """
    merged = combine(parts)
    if not parts:
        return merged
    ok = min(parts[0].accepted, 1)
    rejected = {} if ok or merged.rejection is None else {merged.rejection.key: 1}
    return replace(merged, accepted=ok, rejected=rejected)
