# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The consistency verdict over a sliding window of fix innovations (node and replay).

Each accepted fix gives an *innovation* ``d``: the navigator's position at
the fix's stamp minus the fix, east and north (m); its predicted covariance
``S = P + R`` is the budget's horizontal covariance ``P`` at that stamp,
before the fix is applied, plus the fix's own ``R``. Its NEES ``d^T S^-1 d``
and whether ``|d|`` lies inside the ``alert.probability`` radius of ``S``
come from :func:`navprop_ros.core.statistics.consistency.error_statistics`
(the one implementation, shared with the replay's consistency line and the
outage test).

The *window* is the last ``N`` (``consistency.window``) innovations. Its mean
NEES, for a budget that describes the errors, is ``chi2(2N) / N`` (2 degrees
of freedom per fix; its interval, ``scipy.stats.chi2.ppf`` to 1e-12, from the
closed form of :func:`~navprop_ros.core.statistics.consistency.nees_interval`),
so the verdict is:

- ``unknown``: fewer than ``N`` innovations so far (or no navigator);
- ``optimistic``: the mean NEES above ``chi2.ppf(0.975, 2N) / N`` (the errors
  are larger than the budget says);
- ``pessimistic``: below ``chi2.ppf(0.025, 2N) / N``;
- ``consistent``: within that 95 % interval.

*Two windows running* are the window and the ``N`` innovations before it
(two disjoint, consecutive windows, ``2N`` innovations): the monitor's ERROR
(:attr:`WindowVerdict.persistent`) needs both optimistic, so one unlucky
window (2.5 % of them for a right budget) is a WARN only.

The *scale* is the factor ``s`` on the budget's radius (``s^2 P + R``) that
brings the window's mean NEES to its expectation 2 (bisection on the
monotone mean NEES): ``s > 1`` says by how much the errors exceed the
predicted size.
"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.statistics.consistency import error_statistics, nees_interval

__all__ = ['Innovation', 'WindowVerdict', 'ConsistencyWindow', 'nees_interval', 'radius_scale',
           'VERDICTS', 'SCALE_MAX']

#: the verdicts, in the order of the module's list
VERDICTS = ('consistent', 'optimistic', 'pessimistic', 'unknown')
#: the largest scale reported (a window of errors a million times the budget)
SCALE_MAX = 1e6


@dataclass(frozen=True)
class Innovation:
    """One fix's innovation with its predicted covariance split in budget and fix.

    Attributes
    ----------
    stamp_s : float
        The fix's stamp, s.
    error_en : ndarray, shape (2,)
        Navigator minus fix, east and north, m.
    cov_budget : ndarray, shape (2, 2)
        The budget's horizontal covariance at the stamp before the fix, m^2.
    cov_fix : ndarray, shape (2, 2)
        The fix's horizontal covariance, m^2.
    nees : float
        ``d^T (P + R)^-1 d``.
    inside : bool
        ``|d|`` within the radius of ``P + R`` at the probability.
    """

    stamp_s: float
    error_en: NDArray[np.float64]
    cov_budget: NDArray[np.float64]
    cov_fix: NDArray[np.float64]
    nees: float
    inside: bool


@dataclass(frozen=True)
class WindowVerdict:
    """The verdict of the current window.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    epochs : int
        Innovations in the window (``window`` once full).
    window : int
        The window's length ``N``.
    mean_nees : float
        Mean NEES over the window (NaN without innovations).
    containment : float
        Fraction of the window inside the radius (NaN without innovations).
    interval : tuple of float
        The 95 % interval of the mean NEES of ``N`` consistent innovations.
    scale : float
        Radius factor that makes the window's mean NEES 2 (NaN without innovations).
    persistent : bool
        This window and the ``N`` innovations before it are both optimistic.
    """

    verdict: str
    epochs: int
    window: int
    mean_nees: float
    containment: float
    interval: tuple[float, float]
    scale: float
    persistent: bool = False

    def describe(self) -> str:
        """Return one line a crew reads (the replay's summary and the node's message)."""
        if self.verdict == 'unknown':
            return (f'consistency unknown: {self.epochs} of {self.window} fixes compared '
                    'with the navigator')
        size = f'the errors are {self.scale:.1f}x the predicted size over the last ' \
               f'{self.epochs} fixes'
        if self.verdict == 'optimistic':
            again = ' (two windows running)' if self.persistent else ''
            return f'budget optimistic{again}: {size}'
        if self.verdict == 'pessimistic':
            return f'budget pessimistic: {size}'
        return (f'budget consistent: mean NEES {self.mean_nees:.2f} within '
                f'[{self.interval[0]:.2f}, {self.interval[1]:.2f}] over the last '
                f'{self.epochs} fixes')


def _mean_nees(errors: NDArray[np.float64], p: NDArray[np.float64], r: NDArray[np.float64],
               s: float) -> float:
    cov = s * s * p + r
    return float(np.mean(np.einsum('ni,nij,nj->n', errors, np.linalg.inv(cov), errors)))


def radius_scale(innovations: list[Innovation]) -> float:
    """Return the factor ``s`` on the budget's radius that makes the mean NEES 2.

    The mean NEES of ``s^2 P + R`` falls as ``s`` grows, so ``s`` is found by
    bisection in ``[0, SCALE_MAX]`` (in the logarithm, to 1e-6 relative).
    0 when the fixes' own covariance alone gives a mean NEES below 2;
    :data:`SCALE_MAX` when even that leaves it above.
    """
    if not innovations:
        return math.nan
    errors = np.stack([i.error_en for i in innovations])
    p = np.stack([i.cov_budget for i in innovations])
    r = np.stack([i.cov_fix for i in innovations])
    if not np.any(p):
        return 1.0
    # R may be singular (a fix without horizontal noise): the smallest s is above 0
    lo, hi = 1e-6, SCALE_MAX
    if _mean_nees(errors, p, r, lo) <= 2.0:
        return 0.0
    if _mean_nees(errors, p, r, hi) >= 2.0:
        return SCALE_MAX
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if _mean_nees(errors, p, r, mid) > 2.0:
            lo = mid
        else:
            hi = mid
        if hi / lo - 1.0 < 1e-6:
            break
    return math.sqrt(lo * hi)


class ConsistencyWindow:
    """The last ``window`` innovations and their verdict.

    Parameters
    ----------
    window : int
        ``N``, the innovations of one window (at least 1).
    probability : float
        The radius probability (``alert.probability``).
    """

    def __init__(self, window: int, probability: float) -> None:
        if window < 1:
            raise ValueError(f'window must hold at least one innovation, got {window}')
        self.window = int(window)
        self.probability = float(probability)
        #: the innovations of this window and the one before it, oldest first
        self.innovations: deque[Innovation] = deque(maxlen=2 * self.window)
        self._verdict: WindowVerdict | None = None

    def __len__(self) -> int:
        """Return the innovations kept (at most two windows)."""
        return len(self.innovations)

    def clear(self) -> None:
        """Forget every innovation (the verdict is unknown again)."""
        self.innovations.clear()
        self._verdict = None

    def innovation(self, stamp_s: float, error_en: NDArray[np.float64],
                   cov_budget: NDArray[np.float64], cov_fix: NDArray[np.float64]) -> Innovation:
        """Return the innovation of a fix (its NEES and containment), not added."""
        error = np.asarray(error_en, dtype=float).reshape(2)
        p = np.asarray(cov_budget, dtype=float).reshape(2, 2)
        r = np.asarray(cov_fix, dtype=float).reshape(2, 2)
        stats = error_statistics(error[None, :], (p + r)[None, :, :], self.probability)
        return Innovation(float(stamp_s), error, p, r, float(stats.nees[0]),
                          bool(stats.inside[0]))

    def add(self, innovation: Innovation) -> WindowVerdict:
        """Add an innovation; return the verdict of the window it completes."""
        self.innovations.append(innovation)
        self._verdict = None
        return self.verdict()

    def verdict(self) -> WindowVerdict:
        """Return the verdict of the last ``window`` innovations."""
        if self._verdict is None:
            self._verdict = self._judge()
        return self._verdict

    def _judge(self) -> WindowVerdict:
        kept = list(self.innovations)
        current = kept[-self.window:]
        n = len(current)
        if not n:
            return WindowVerdict('unknown', 0, self.window, math.nan, math.nan,
                                 (math.nan, math.nan), math.nan)
        mean = float(np.mean([i.nees for i in current]))
        containment = sum(i.inside for i in current) / n
        scale = radius_scale(current)
        if n < self.window:
            return WindowVerdict('unknown', n, self.window, mean, containment,
                                 (math.nan, math.nan), scale)
        lo, hi = nees_interval(self.window)
        verdict = 'optimistic' if mean > hi else ('pessimistic' if mean < lo else 'consistent')
        before = kept[:-self.window]
        persistent = verdict == 'optimistic' and len(before) == self.window and \
            float(np.mean([i.nees for i in before])) > hi
        return WindowVerdict(verdict, n, self.window, mean, containment, (lo, hi), scale,
                             persistent)
