# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What the node sees of its own load: batches, late or lost inputs, outputs, internal errors.

:class:`Health` turns it into the ``/diagnostics`` conditions and values of
each report (``overloaded``, ``internal error``). Pure Python: the node
feeds it its clock and counts.
"""

import math
import time

from navprop_ros.messages.diagnostics import ERROR, WARN

__all__ = ['Health', 'LATE_DELIVERY_S', 'CLOCK_RATE_SPAN_S']

#: an input taken this long after its publication counts as late delivery, s
LATE_DELIVERY_S = 1.0
#: the node clock's rate against the wall clock is measured over at least this long, s
CLOCK_RATE_SPAN_S = 0.5


class Health:
    """What the node saw of its own load: batches, late or lost inputs, outputs, errors."""

    def __init__(self, clock_s: float) -> None:
        self.batches = 0
        self.cut = 0
        self.late = 0
        self.lost = 0
        self.internal_errors = 0
        self.last_internal = ('', -math.inf)
        self._period = self._marks()
        self._outputs = 0
        self._max_lag_s = 0.0
        self._mark_wall = time.monotonic()
        # the node clock at the start: a sim clock's first /clock then reads as a fast clock
        self._clock_mark = (clock_s, self._mark_wall)
        self._clock_rate_est: float | None = None

    def _marks(self) -> tuple[int, int, int]:
        return (self.cut, self.late, self.lost)

    def taken(self, count: int, late: int, cut: bool, lag_s: float) -> None:
        """Record one callback's batch of ``count`` inputs."""
        self.batches += 1
        self.late += late
        self.cut += int(cut)
        self._max_lag_s = max(self._max_lag_s, lag_s)

    def published(self, stamp_s: float) -> None:
        """Record one published snapshot."""
        self._outputs += 1

    def internal_error(self, what: str) -> None:
        """Record an internal error."""
        self.internal_errors += 1
        self.last_internal = (what, time.monotonic())

    def counters(self) -> dict[str, int]:
        """Return the overload and internal-error counters."""
        out = {'overload.callbacks_cut': self.cut, 'overload.inputs_late': self.late,
               'overload.inputs_lost': self.lost}
        if self.internal_errors:
            out['internal.errors'] = self.internal_errors
        return {k: v for k, v in out.items() if v}

    def _clock_rate(self, clock_s: float, wall_s: float) -> float:
        """Return the node clock's seconds per wall second, at least 1 (1 if unknown).

        Measured over :data:`CLOCK_RATE_SPAN_S` of wall time or more: a report
        follows every output, and between two outputs of one batch a sim clock
        may not have moved. Until the first span is over, from the start.
        """
        mark_clock, mark_wall = self._clock_mark
        span = wall_s - mark_wall
        rate = (clock_s - mark_clock) / span if span > 0.0 else math.nan
        rate = rate if math.isfinite(rate) and rate > 1.0 else 1.0
        if span >= CLOCK_RATE_SPAN_S:
            self._clock_mark = (clock_s, wall_s)
            self._clock_rate_est = rate
        return rate if self._clock_rate_est is None else self._clock_rate_est

    def report(self, publish_rate_hz: float, lag_s: float,
               clock_s: float) -> tuple[list[tuple[int, str]], list[tuple[str, str]]]:
        """Return the diagnostic conditions and values of the period since the last call.

        ``lag_s`` is the budget's lag behind the node clock (``clock_s``, s):
        besides two output periods it may hold a second of wall-time delays
        (reorder wait, batches), which a sim clock running N times real time
        makes N seconds of its own.
        """
        now = time.monotonic()
        period = max(now - self._mark_wall, 1e-3)
        cut, late, lost = (a - b for a, b in zip(self._marks(), self._period))
        rate = self._outputs / period
        extra = [('rate.outputs_hz', f'{rate:.2f}'), ('lag.input_s', f'{self._max_lag_s:.3f}'),
                 ('lag.budget_s', f'{lag_s:.3f}')]
        conditions: list[tuple[int, str]] = []
        allowed = 2.0 / publish_rate_hz + LATE_DELIVERY_S * self._clock_rate(clock_s, now)
        behind = lag_s > allowed
        if cut or late or lost or self._max_lag_s > LATE_DELIVERY_S or behind:
            conditions.append((WARN,
                               f'overloaded: behind by {max(lag_s, self._max_lag_s):.1f} s, '
                               f'{late} inputs late, {lost} lost, {cut} callbacks cut short '
                               f'in {period:.1f} s; outputs at {rate:.2f} Hz of '
                               f'{publish_rate_hz:g} Hz'))
        what, when = self.last_internal
        if now - when < 10.0:
            conditions.append((ERROR,
                               f'internal error ({self.internal_errors} so far): {what}; '
                               'the budget is kept, update needed until a fix or ~/realign'))
        self._period = self._marks()
        self._outputs = 0
        self._max_lag_s = 0.0
        self._mark_wall = now
        return conditions, extra
