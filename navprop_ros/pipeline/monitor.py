# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The consistency monitor: the budget judged by the fix innovations (node and replay).

The node (``navigator`` input) and the replay (the bag's INS output,
``/ins/fix``) feed the same :class:`ConsistencyMonitor`:

- every navigator message (:mod:`navprop_ros.messages.navigator`) goes into a
  :class:`NavigatorTrack`, kept by stamp for :data:`HISTORY_S` seconds;
- every fix the engine accepted while it had a budget comes with the engine's
  :attr:`~navprop_ros.core.engine.budget.BudgetEngine.fix_prior`: the fix's
  stamp and the position covariance at that stamp before the fix was
  applied. The navigator's position at that stamp is interpolated
  (linearly, in metres about the fix) between its last message at or before
  the stamp and its first after it, both within ``navigator.tolerance_s``; a
  message within 1 us of the stamp is taken alone. While no message after
  the stamp has arrived the fix waits (at most :data:`MAX_PENDING`); when
  none is close enough it is refused and counted
  (``consistency.no_navigator``);
- the innovation (navigator minus fix, east-north, m) and its predicted
  covariance (the prior's horizontal block plus the fix's) go into the
  :class:`~navprop_ros.core.statistics.consistency_window.ConsistencyWindow`,
  whose verdict the node publishes in ``/diagnostics`` and the replay prints.

With ``consistency.inflate`` the node multiplies what it publishes by
:meth:`ConsistencyMonitor.inflation` (``max(1, scale)`` once the window is
full, else 1): never smaller than the budget itself.
"""

import bisect
import math
from collections import Counter
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.config import AlertConfig
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.core.frames.geodesy import ecef_m, enu_offset, mat_ne
from navprop_ros.core.statistics.consistency import Epoch
from navprop_ros.core.statistics.consistency_window import (ConsistencyWindow, Innovation,
                                                            WindowVerdict)
from navprop_ros.messages.diagnostics import ERROR, OK, WARN
from navprop_ros.messages.navigator import GEODETIC, navigator_sample, NavigatorSample
from navprop_ros.pipeline.params import alert_config
from navprop_ros.pipeline.reference import fix_record, FixRecord

__all__ = ['ConsistencyMonitor', 'NavigatorTrack', 'HISTORY_S', 'MAX_SAMPLES', 'MAX_PENDING',
           'EXACT_S',
           'MONITOR_PARAMETERS', 'inflated', 'inflated_alert', 'judged_alert']

#: navigator messages are kept this long behind the newest one (beyond the tolerance), s:
#: a fix may be handled well after the navigator messages of its time (the node's inputs
#: wait for the reorder timer; a sim clock at 60x makes a second of delay a minute)
HISTORY_S = 600.0
#: navigator messages kept at most (100 Hz for 200 s)
MAX_SAMPLES = 20_000
#: fixes waiting for a navigator message after their stamp, at most (the oldest is refused)
MAX_PENDING = 16
#: a navigator message this close to a fix's stamp is its position alone, s
EXACT_S = 1e-6
#: the monitor's parameters (set at start: the window holds the evidence)
MONITOR_PARAMETERS = frozenset({'navigator.type', 'navigator.tolerance_s',
                                'consistency.window', 'consistency.inflate'})


class NavigatorTrack:
    """The navigator's recent positions by stamp.

    Parameters
    ----------
    tolerance_s : float
        ``navigator.tolerance_s``: how far from a fix's stamp a message may be.
    """

    def __init__(self, tolerance_s: float) -> None:
        self.tolerance_s = float(tolerance_s)
        self._stamps: list[float] = []
        self._samples: list[NavigatorSample] = []

    def __len__(self) -> int:
        """Return the messages kept."""
        return len(self._samples)

    @property
    def newest_s(self) -> float:
        """Return the newest stamp kept (-inf when empty), s."""
        return self._stamps[-1] if self._stamps else -math.inf

    def clear(self) -> None:
        """Forget every sample."""
        self._stamps.clear()
        self._samples.clear()

    def add(self, sample: NavigatorSample) -> None:
        """Keep a sample in stamp order; drop those older than :data:`HISTORY_S` behind."""
        if sample.stamp_s < self.newest_s - HISTORY_S:
            self.clear()  # the clock went back (a bag loop): the old track is of no use
        k = bisect.bisect_right(self._stamps, sample.stamp_s)
        self._stamps.insert(k, sample.stamp_s)
        self._samples.insert(k, sample)
        horizon = self._stamps[-1] - HISTORY_S - self.tolerance_s
        old = max(bisect.bisect_left(self._stamps, horizon), len(self._stamps) - MAX_SAMPLES)
        if old >= 64 or (old and 2 * old >= len(self._stamps)):
            del self._stamps[:old]
            del self._samples[:old]

    def around(self, t: float) -> tuple[NavigatorSample, ...] | None:
        """Return the samples that give the position at ``t``, () to wait, None for none.

        One sample within :data:`EXACT_S` of ``t``; else the last at or
        before ``t`` and the first after it, both within the tolerance. ``()``
        while no sample after ``t`` has arrived (one may still come).
        """
        stamps = self._stamps
        k = bisect.bisect_left(stamps, t - EXACT_S)
        if k < len(stamps) and stamps[k] <= t + EXACT_S:
            return (self._samples[k],)
        if k == len(stamps):
            return ()
        if k == 0:
            return None
        before, after = self._samples[k - 1], self._samples[k]
        tol = self.tolerance_s
        if t - before.stamp_s > tol or after.stamp_s - t > tol or before.frame != after.frame:
            return None
        return before, after


@dataclass(frozen=True)
class _Pending:
    """A fix waiting for the navigator: its record and the budget's prior."""

    fix: FixRecord
    prior_en: NDArray[np.float64]


class ConsistencyMonitor:
    """Innovations of the accepted fixes against the navigator, and their verdict.

    Parameters
    ----------
    params : dict
        Validated parameters (:func:`navprop_ros.pipeline.params.validate`).
    kind : str or None
        The navigator's message type (``navsatfix``, ``odometry``, ``pose``);
        None while it is not known (no navigator: the monitor is off).
    use_header : bool
        Navigator messages take their header stamp (``time_source: header``).
    keep_all : bool
        Keep every innovation (:meth:`epochs`; the replay's whole-bag line).
    """

    def __init__(self, params: dict[str, Any], kind: str | None, *, use_header: bool = True,
                 keep_all: bool = False) -> None:
        self.kind = kind
        self.use_header = use_header
        self.inflate = bool(params['consistency.inflate'])
        self.default_sigma_m = float(params['fix.default_sigma_m'])
        self.window = ConsistencyWindow(int(params['consistency.window']),
                                        float(params['alert.probability']))
        self.track = NavigatorTrack(params['navigator.tolerance_s'])
        self.counts: Counter[str] = Counter()
        #: the verdict after each innovation, counted (the replay's false-alarm statistics)
        self.verdicts: Counter[str] = Counter()
        self.optimistic_runs = 0
        self.all_innovations: list[Innovation] | None = [] if keep_all else None
        self._pending: list[_Pending] = []
        #: fixes the engine accepted, until their priors come (:meth:`take_priors`)
        self._unpaired: list[tuple[Any, float]] = []
        self._origin: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    # -- inputs ------------------------------------------------------------------------
    def take_navigator(self, msg: Any, receive_s: float) -> int:
        """Take a navigator message; return the innovations it completed.

        A message that is not a usable position is counted as
        ``navigator.<reason>`` and left out.
        """
        if self.kind is None:
            return 0
        try:
            sample = navigator_sample(msg, self.kind, receive_s, use_header=self.use_header)
        except (ValueError, ArithmeticError, AttributeError):
            self.counts['navigator.bad_position'] += 1
            return 0
        self.counts['navigator.accepted'] += 1
        self.track.add(sample)
        return self._resolve()

    def note_fix(self, msg: Any, receive_s: float) -> None:
        """Keep a fix the engine accepted until the engine applies it (:meth:`take_priors`)."""
        self._unpaired.append((msg, receive_s))
        del self._unpaired[:-MAX_PENDING]

    def take_priors(self, priors: list[tuple[float, NDArray[np.float64]]]) -> int:
        """Pair the engine's priors of the fixes it applied with the fixes noted.

        Parameters
        ----------
        priors : list of (float, ndarray)
            :meth:`~navprop_ros.core.engine.budget.BudgetEngine.take_fix_priors`:
            each applied fix's stamp (s) and the position covariance (3, 3),
            ENU, m^2, there before it.

        Returns
        -------
        int
            The innovations completed.
        """
        done = 0
        for prior in priors:
            noted = self._noted_at(prior[0])
            if noted is not None:
                done += self.take_fix(noted[0], noted[1], prior)
        return done

    def _noted_at(self, stamp: float) -> tuple[Any, float] | None:
        """Return (and forget) the noted fix the engine applied at ``stamp``.

        The fixes noted before it were applied without a budget (before
        alignment): counted as ``consistency.no_budget`` and forgotten.
        """
        for i, (msg, receive_s) in enumerate(self._unpaired):
            noted_s = fix_record(msg, receive_s, self.default_sigma_m).stamp_s
            if abs(noted_s - stamp) <= 1e-6 or abs(receive_s - stamp) <= 1e-6:
                self.counts['consistency.no_budget'] += i
                del self._unpaired[:i + 1]
                return msg, receive_s
        return None

    def take_fix(self, msg: Any, receive_s: float,
                 prior: tuple[float, NDArray[np.float64]] | None) -> int:
        """Take a fix the engine accepted, with the engine's prior for it.

        Parameters
        ----------
        msg : NavSatFix
            The fix.
        receive_s : float
            Its receive time, s (its stamp without a header).
        prior : (float, ndarray) or None
            :attr:`~navprop_ros.core.engine.budget.BudgetEngine.fix_prior`
            after the fix: its stamp (the one the engine used) and the
            position covariance there before the fix; None without a budget.

        Returns
        -------
        int
            The innovations completed (0 while the fix waits for the navigator).
        """
        if prior is None:
            self.counts['consistency.no_budget'] += 1
            return 0
        stamp, cov = prior
        record = fix_record(msg, receive_s, self.default_sigma_m)
        record = FixRecord(stamp_s=float(stamp), lat_deg=record.lat_deg,
                           lon_deg=record.lon_deg, cov_m2=record.cov_m2)
        if self._origin is None:
            self._origin = (ecef_m(record.lat_deg, record.lon_deg, 0.0),
                            mat_ne(record.lat_deg, record.lon_deg))
        if self.kind is None:
            return 0
        self._pending.append(_Pending(record, np.array(cov, dtype=float)[:2, :2]))
        if len(self._pending) > MAX_PENDING:
            self._pending.pop(0)
            self.counts['consistency.no_navigator'] += 1
        return self._resolve()

    def _resolve(self) -> int:
        """Turn the waiting fixes the track now covers into innovations."""
        done = 0
        waiting = []
        for pending in self._pending:
            around = self.track.around(pending.fix.stamp_s)
            if around == ():
                waiting.append(pending)
            elif around is None:
                self.counts['consistency.no_navigator'] += 1
            else:
                self._add(pending, self._error(pending.fix, around))
                done += 1
        self._pending = waiting
        return done

    def _offset(self, sample: NavigatorSample, fix: FixRecord) -> NDArray[np.float64]:
        """Return the sample minus the fix, east and north, m."""
        if sample.frame == GEODETIC:
            return enu_offset(sample.a, sample.b, fix.lat_deg, fix.lon_deg)
        assert self._origin is not None  # set by the first fix, before any is pending
        origin, rot = self._origin
        fix_en = (rot @ (ecef_m(fix.lat_deg, fix.lon_deg, 0.0) - origin))[:2]
        return np.array([sample.a, sample.b]) - fix_en

    def _error(self, fix: FixRecord, around: tuple[NavigatorSample, ...]) -> NDArray[np.float64]:
        """Return the navigator minus the fix at the fix's stamp, interpolated."""
        first = self._offset(around[0], fix)
        if len(around) == 1:
            return first
        second = self._offset(around[1], fix)
        t0, t1 = around[0].stamp_s, around[1].stamp_s
        w = (fix.stamp_s - t0) / (t1 - t0)
        return np.asarray((1.0 - w) * first + w * second, dtype=float)

    def _add(self, pending: _Pending, error: NDArray[np.float64]) -> None:
        window = self.window
        innovation = window.innovation(pending.fix.stamp_s, error, pending.prior_en,
                                       pending.fix.cov_m2[:2, :2])
        verdict = window.add(innovation)
        self.counts['consistency.accepted'] += 1
        self.verdicts[verdict.verdict] += 1
        self.optimistic_runs += int(verdict.persistent)
        if self.all_innovations is not None:
            self.all_innovations.append(innovation)

    # -- results -----------------------------------------------------------------------
    def verdict(self) -> WindowVerdict:
        """Return the current window's verdict."""
        return self.window.verdict()

    def inflation(self) -> float:
        """Return the factor on the published radius: ``max(1, scale)`` with inflate, else 1.

        1 until the window is full (verdict ``unknown``).
        """
        if not self.inflate or self.kind is None:
            return 1.0
        verdict = self.verdict()
        if verdict.verdict == 'unknown' or not math.isfinite(verdict.scale):
            return 1.0
        return max(1.0, verdict.scale)

    def epochs(self) -> list[Epoch]:
        """Return every innovation as a consistency epoch (with ``keep_all``)."""
        return [Epoch(i.stamp_s, i.error_en, i.cov_budget + i.cov_fix)
                for i in self.all_innovations or ()]

    def conditions(self) -> list[tuple[int, str]]:
        """Return the diagnostic conditions: WARN when optimistic, ERROR two windows running."""
        verdict = self.verdict()
        if self.kind is None or verdict.verdict != 'optimistic':
            return []
        text = verdict.describe()
        factor = self.inflation()
        if factor > 1.0:
            text += f'; published budget inflated {factor:.2f}x (consistency.inflate)'
        return [(ERROR if verdict.persistent else WARN, text)]

    def values(self) -> list[tuple[str, str]]:
        """Return the ``consistency.*`` and ``navigator.type`` key-values."""
        verdict = self.verdict()
        return [('navigator.type', self.kind or 'off'),
                ('consistency.verdict', verdict.verdict),
                ('consistency.nees', f'{verdict.mean_nees:.3f}'),
                ('consistency.containment', f'{verdict.containment:.3f}'),
                ('consistency.epochs', str(verdict.epochs)),
                ('consistency.scale', f'{verdict.scale:.3f}'),
                ('consistency.inflation', f'{self.inflation():.3f}')]

    def diagnostics(self, extra: Sequence[tuple[str, str]] = ()) -> tuple[
            list[tuple[int, str]], list[tuple[str, str]]]:
        """Return the ``/diagnostics`` conditions and key-values (node and output bag).

        The conditions of :meth:`conditions`, or an OK note of the inflation
        when the window is not optimistic; the key-values of :meth:`values`,
        then ``extra``, then the monitor's ``count.consistency.*``.
        """
        conditions = self.conditions()
        factor = self.inflation()
        if factor > 1.0 and not conditions:
            conditions.append((OK, f'published budget inflated {factor:.2f}x '
                                   '(consistency.inflate)'))
        values = self.values() + list(extra)
        values += [(f'count.{k}', str(v)) for k, v in sorted(self.counts.items())]
        return conditions, values


def inflated(snapshot: Snapshot, factor: float) -> Snapshot:
    """Return the snapshot with its radius, bound, level, terms and position covariance scaled.

    The radius, the bound, the protection level (a radius of the same
    covariance) and each term's 1-sigma by ``factor``, the position
    covariance by its square (``factor`` >= 1: never smaller); the forecast
    and the alert come from the engine judged at :func:`inflated_alert`.
    """
    if factor <= 1.0:
        return snapshot
    return replace(snapshot, cov_pos=snapshot.cov_pos * factor * factor,
                   radius_m=snapshot.radius_m * factor, bound_m=snapshot.bound_m * factor,
                   protection_level_m=snapshot.protection_level_m * factor,
                   terms={k: v * factor for k, v in snapshot.terms.items()})


def inflated_alert(alert: AlertConfig, factor: float) -> AlertConfig:
    """Return the alert settings under which the engine's radius reaches the threshold.

    A radius ``factor`` times the engine's reaches ``threshold_m`` when the
    engine's reaches ``threshold_m / factor``: so the forecast and
    ``update_needed`` hold the inflated budget.
    """
    if factor <= 1.0:
        return alert
    return replace(alert, threshold_m=alert.threshold_m / factor)


def judged_alert(params: dict[str, Any], factor: float) -> AlertConfig:
    """Return the engine's alert settings: the parameters' at the inflation ``factor``.

    What the node and the replay set on the engine whenever the factor or
    the alert parameters change (:func:`inflated_alert` of
    :func:`~navprop_ros.pipeline.params.alert_config`).
    """
    return inflated_alert(alert_config(params), factor)
