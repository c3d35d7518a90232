# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine's IMU batch path: many samples at once, the result of one by one.

The replay's fast path: the checks are vectorised and the engine steps only
where a sample crosses a grid point, jumps in time, or an interleaved
headerless input (:class:`~navprop_ros.core.engine.interleave.Interleaved`) arrived,
holding the sample before it, exactly as the per-sample path does.
:class:`ImuBatchPath` is a base of
:class:`~navprop_ros.core.engine.budget.BudgetEngine`.
"""

import math
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.config import EngineConfig
from navprop_ros.core.engine.grid import TimeGrid
from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.engine.inputs import (batch_all_valid, batch_plainly_valid,
                                            batch_reason_codes, BATCH_REASONS, ImuLimits,
                                            StampGuard)
from navprop_ros.core.engine.interleave import HEADING, Interleaved
from navprop_ros.core.models.model import ErrorModel
from navprop_ros.core.engine.results import FeedResult, Rejection, ResultBuilder, Tally

__all__ = ['ImuBatchPath']

Rows = NDArray[np.float64] | None


class ImuBatchPath:
    """``on_imu_batch`` and its helpers; the state and steps are the engine's."""

    config: EngineConfig
    tally: Tally
    guard: StampGuard
    limits: ImuLimits
    hold: ImuHold
    grid: TimeGrid
    _model: ErrorModel | None
    _now: float
    _rebase: bool
    _align_next: bool
    _ahead: list[tuple[float, int, Callable[[Any, ResultBuilder], None]]]
    _off_base: tuple[float, int] | None

    # -- provided by the engine ------------------------------------------------------
    def _take_heading(self, stamp: float | None, heading_rad: float,
                      out: ResultBuilder) -> None:
        raise NotImplementedError

    def _take_speed(self, stamp: float | None, speed_mps: float, out: ResultBuilder) -> None:
        raise NotImplementedError

    def _take_imu(self, stamp: float, quaternion: tuple[float, ...] | None,
                  omega: tuple[float, ...] | None, force: tuple[float, ...] | None,
                  out: ResultBuilder) -> None:
        raise NotImplementedError

    def _advance(self, stamp: float, out: ResultBuilder) -> None:
        raise NotImplementedError

    # -- the batch path --------------------------------------------------------------
    def on_imu_batch(self, stamps: NDArray[np.float64], *, quaternion: Rows = None,
                     omega: Rows = None, force: Rows = None,
                     interleaved: Interleaved | None = None) -> FeedResult:
        """Accept consecutive IMU samples at once; the same result as ``on_imu`` each.

        Parameters
        ----------
        stamps : ndarray, shape (N,)
            Times, s.
        quaternion : ndarray, shape (N, 4), optional
            Orientations ``(x, y, z, w)``, IMU frame to ENU (None: absent in all).
        omega, force : ndarray, shape (N, 3), optional
            Angular rates (rad/s) and specific forces (m/s^2), IMU frame.
        interleaved : Interleaved, optional
            Headerless headings and speeds that arrived among the samples,
            taken at the engine's clock where they arrived (inputs that do
            not move the clock; one that did would make the samples after it
            late and is not allowed here).

        Returns
        -------
        FeedResult
            The snapshots completed, in order, and the accounting of the
            samples and the interleaved inputs.
        """
        stamps = np.asarray(stamps, dtype=np.float64)
        events = Interleaved.empty() if interleaved is None else interleaved
        out = ResultBuilder()
        n, start = stamps.size, 0
        while True:
            # the inputs waiting for the IMU time are taken by the first sample that reaches
            # them, and the first IMU sample sets the time base: per sample; the samples
            # before it go as one part
            stop = start if not math.isfinite(self.guard.time_base) \
                else self._reaches_waiting(stamps, start)
            if stop > start or stop == n:
                self._imu_part(stamps[start:stop],
                               *_rows((quaternion, omega, force), start, stop),
                               events.within(start, stop, last=stop == n), out)
            if stop == n:
                break
            self._imu_one_by_one(stamps[stop:stop + 1],
                                 *_rows((quaternion, omega, force), stop, stop + 1),
                                 events.within(stop, stop + 1, last=stop + 1 == n), out)
            start = stop + 1
            if start == n:
                break
        self.hold.settle()  # the hold keeps no reference to the caller's arrays
        return self.tally.add(out.build())

    def _reaches_waiting(self, stamps: NDArray[np.float64], start: int) -> int:
        """Return the first sample from ``start`` stamped at or after the earliest waiting input.

        ``stamps.size`` if none waits or no sample reaches it.
        """
        if not self._ahead or start >= stamps.size:
            return int(stamps.size)
        with np.errstate(invalid='ignore'):
            reached = np.flatnonzero(stamps[start:] >= self._ahead[0][0])
        return start + int(reached[0]) if reached.size else int(stamps.size)

    def _imu_part(self, stamps: NDArray[np.float64], quaternion: Rows, omega: Rows,
                  force: Rows, events: Interleaved, out: ResultBuilder) -> None:
        """Feed consecutive samples no waiting input is reached by (see :meth:`on_imu_batch`)."""
        if (self._model is None and self.config.heading_from_imu) or self._rebase \
                or self._align_next or self._off_base is not None:
            # alignment or a rebase happens inside the batch, or a run of samples off the
            # time base goes on: per sample
            self._imu_one_by_one(stamps, quaternion, omega, force, events, out)
        elif self._plain(stamps, quaternion, omega, force):
            self._imu_plain(stamps, (quaternion, omega, force), events, out)
        elif self._has_future(stamps) or self._behind_base(stamps):
            # a stamp may be refused as too far ahead, or start a new time base (which the
            # vectorised checks do not judge): per sample
            self._imu_one_by_one(stamps, quaternion, omega, force, events, out)
        else:
            self._imu_vectorised(stamps, quaternion, omega, force, events, out)

    def _plain(self, stamps: NDArray[np.float64], quaternion: Rows, omega: Rows,
               force: Rows) -> bool:
        """Return True for the common batch that needs no per-sample judgement.

        Every sample passes the checks (:func:`batch_plainly_valid`), the
        first is neither late nor a time jump nor too far ahead of the
        clock, and no step between samples exceeds ``max_dt_s`` or
        ``max_future_s``. False says nothing: the general path judges.
        """
        if not stamps.size:
            return False
        config = self.config
        ahead = float(stamps[0]) - self._now
        if not (0.0 <= ahead <= config.max_dt_s and ahead <= config.max_future_s):
            return False
        largest = batch_plainly_valid(stamps, self.guard.last('imu'), quaternion, omega, force,
                                      self.limits)
        return largest is not None and largest <= config.max_dt_s \
            and largest <= config.max_future_s

    def _imu_plain(self, stamps: NDArray[np.float64], fields: tuple[Rows, Rows, Rows],
                   events: Interleaved, out: ResultBuilder) -> None:
        """Advance over a batch :meth:`_plain` found plain: all accepted, none late, no jump."""
        n = stamps.size
        out.accept('imu', n)
        self.guard.accept('imu', float(stamps[-1]))
        # with every sample accepted, an input's position among them is its index
        self._batch_advance(stamps, np.arange(n), 0, events.index.tolist(), events, fields,
                            out, [n])

    def _has_future(self, stamps: NDArray[np.float64]) -> bool:
        """Return True if a sample may lie beyond ``max_future_s`` ahead of the clock."""
        if stamps.size == 0 or not math.isfinite(self._now):
            return False
        limit = self.config.max_future_s
        with np.errstate(invalid='ignore'):
            return bool(stamps[0] - self._now > limit
                        or (stamps.size > 1 and np.any(np.diff(stamps) > limit)))

    def _behind_base(self, stamps: NDArray[np.float64]) -> bool:
        """Return True if a sample lies more than ``max_dt_s`` behind the IMU time base."""
        if stamps.size == 0:
            return False
        with np.errstate(invalid='ignore'):
            return bool(np.any(stamps < self.guard.time_base - self.config.max_dt_s))

    def _take_interleaved(self, events: Interleaved, j: int, out: ResultBuilder) -> None:
        """Apply interleaved input ``j`` at the engine's clock."""
        self._take_entry(int(events.kind[j]), float(events.value[j]), out)

    def _take_entry(self, kind: int, value: float, out: ResultBuilder) -> None:
        """Apply an interleaved heading or speed (its kind code and value) at the clock."""
        if kind == HEADING:
            self._take_heading(None, value, out)
        else:
            self._take_speed(None, value, out)

    def _imu_one_by_one(self, stamps: NDArray[np.float64], quaternion: Rows, omega: Rows,
                        force: Rows, events: Interleaved, out: ResultBuilder) -> None:
        """Feed a batch sample by sample, with its interleaved inputs in arrival order."""
        for is_sample, k in events.arrival(stamps.size):
            if not is_sample:
                self._take_interleaved(events, k, out)
                continue
            self._take_imu(float(stamps[k]),
                           None if quaternion is None else tuple(quaternion[k].tolist()),
                           None if omega is None else tuple(omega[k].tolist()),
                           None if force is None else tuple(force[k].tolist()), out)

    def _imu_vectorised(self, stamps: NDArray[np.float64], quaternion: Rows, omega: Rows,
                        force: Rows, events: Interleaved, out: ResultBuilder) -> None:
        """Check a batch at once, then advance over its accepted samples."""
        n = stamps.size
        last = self.guard.last('imu')
        limits = self.limits
        if n == 0 or batch_all_valid(stamps, last, quaternion, omega, force, limits):
            # the common case, checked at once: every sample passes
            accepted = np.arange(n)
        else:
            codes = batch_reason_codes(stamps, last, quaternion, omega, force, limits)
            _count_refused(codes, stamps, out)
            accepted = np.flatnonzero(codes == 0)
        out.accept('imu', int(accepted.size))
        if accepted.size:
            self.guard.accept('imu', float(stamps[accepted[-1]]))
        times = stamps[accepted]
        late = int(np.count_nonzero(times < self._now))
        if late:
            out.count('imu.late', late)
        # the interleaved inputs by position among the accepted samples
        positions = np.searchsorted(accepted, events.index).tolist()
        self._batch_advance(times, accepted, late, positions, events,
                            (quaternion, omega, force), out, self._jumps(times, late))

    def _hold_row(self, row: int, held: int, fields: tuple[Rows, Rows, Rows]) -> int:
        """Hold batch row ``row``; return it.

        ``held`` is the row stored last: holding it again changes nothing
        while the hold has not been read since (it is still ``dirty``), so
        that is skipped.
        """
        if row != held or not self.hold.dirty:
            self.hold.store_row(row, *fields)
        return row

    def _jumps(self, times: NDArray[np.float64], late: int) -> list[int]:
        """Return the positions of the samples that jump beyond ``max_dt_s``, and N."""
        size = times.size
        jumps: list[int] = []
        if late < size:
            before = np.concatenate([[self._now], times[late:-1]])
            jumps = (np.flatnonzero(times[late:] - before > self.config.max_dt_s)
                     + late).tolist()
        jumps.append(size)
        return jumps

    def _batch_advance(self, times: NDArray[np.float64], rows: NDArray[np.int64], late: int,
                       positions: list[int], events: Interleaved,
                       fields: tuple[Rows, Rows, Rows], out: ResultBuilder,
                       jumps: list[int]) -> None:
        """Advance over the accepted samples ``times`` (rows ``rows`` of the batch).

        Only a sample that passes a grid point or jumps beyond ``max_dt_s``,
        and an interleaved input, does anything but move the clock; each is
        taken as the per-sample path would, holding the sample before it.
        ``positions[j]``: interleaved input ``j`` comes before accepted sample
        ``positions[j]``; ``jumps``: the samples that jump, then N
        (:meth:`_jumps`).
        """
        size = times.size
        newest = float(times[-1]) if size else math.inf
        calls = positions + [size + 1]
        kinds, values = events.kind.tolist(), events.value.tolist()
        j = c = k = 0
        held = -1
        point_at, reached = math.nan, size
        while True:
            point = self.grid.next_point() if self._model is not None else math.inf
            if point != point_at:  # the first sample at or after the next grid point
                point_at, reached = point, _first_at(times, point, newest)
            while jumps[j] < k:
                j += 1
            event = min(max(k, reached), jumps[j], calls[c])
            if event > size:
                break
            # the state after samples [0, event): hold the last, clock at the last on time
            if event > 0:
                held = self._hold_row(int(rows[event - 1]), held, fields)
            if event > late:
                self._now = max(self._now, float(times[event - 1]))
            if calls[c] == event:
                self._take_entry(kinds[c], values[c], out)
                c, k = c + 1, event
            elif event < size:
                self._advance(float(times[event]), out)
                k = event + 1
            else:
                break


def _rows(fields: tuple[Rows, Rows, Rows], start: int,
          stop: int) -> tuple[Rows, Rows, Rows]:
    """Return rows ``[start, stop)`` of the quaternion, rate and force arrays (None stays)."""
    q, w, f = (None if a is None else a[start:stop] for a in fields)
    return q, w, f


def _first_at(times: NDArray[np.float64], point: float, newest: float) -> int:
    """Return the index of the first of the rising ``times`` at or after ``point``.

    ``newest`` is ``times[-1]`` (inf when empty): a point beyond it is reached
    by no sample (``times.size``) without a search.
    """
    return int(np.searchsorted(times, point)) if point <= newest else times.size


def _count_refused(codes: NDArray[np.int8], stamps: NDArray[np.float64],
                   out: ResultBuilder) -> None:
    """Count a batch's refused samples by reason; name the last one."""
    for code, name in BATCH_REASONS.items():
        count = int(np.count_nonzero(codes == code))
        if count:
            out.refuse('imu', name, 'imu samples rejected in a batch', count)
    refused = np.flatnonzero(codes)
    if refused.size:
        k = int(refused[-1])
        out.rejection = Rejection(source='imu', reason=BATCH_REASONS[int(codes[k])],
                                  detail=f'imu sample at {float(stamps[k])!r} rejected '
                                         f'in a batch')
