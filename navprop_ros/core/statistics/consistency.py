# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Consistency of a predicted budget against an INS output and reference fixes.

At every reference epoch (an accepted fix while the budget runs) the INS
output's horizontal error is its position minus the fix's, in metres east
and north about the fix. The prediction for that error is the budget's
horizontal covariance at the last publish tick before the fix was applied
plus the fix's own covariance (the reference is noisy too). Two statistics:

- containment: the fraction of epochs whose error lies within the predicted
  radius at ``alert.probability`` (ideally that probability);
- NEES ``d^T P^-1 d``: for a consistent prediction each is chi-square with 2
  degrees of freedom, so the mean of ``N`` independent ones is ``chi2(2N)/N``
  with expectation 2 and the 95 % interval ``chi2.ppf([0.025, 0.975], 2N) / N``.
"""

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.statistics.probability import horizontal_radius

__all__ = ['Epoch', 'ConsistencyResult', 'ErrorStatistics', 'error_statistics', 'evaluate',
           'nees_interval', 'chi2_even_cdf']


@dataclass(frozen=True)
class Epoch:
    """One reference epoch.

    Attributes
    ----------
    stamp_s : float
        Fix time, s.
    error_en : ndarray, shape (2,)
        INS minus reference, east and north, m.
    cov_pred : ndarray, shape (2, 2)
        Budget covariance at the epoch plus the reference's, m^2.
    """

    stamp_s: float
    error_en: NDArray[np.float64]
    cov_pred: NDArray[np.float64]


@dataclass(frozen=True)
class ConsistencyResult:
    """Containment and NEES over the epochs.

    Attributes
    ----------
    epochs : int
        Number of epochs used.
    probability : float
        The radius probability.
    inside : int
        Epochs within the predicted radius.
    mean_nees : float
        Mean NEES.
    nees_interval : tuple of float
        95 % interval of the mean NEES of a consistent prediction.
    """

    epochs: int
    probability: float
    inside: int
    mean_nees: float
    nees_interval: tuple[float, float]

    @property
    def containment(self) -> float:
        """Fraction of epochs inside the radius."""
        return self.inside / self.epochs if self.epochs else math.nan

    def describe(self) -> str:
        """Return the summary line."""
        if not self.epochs:
            return 'consistency: no reference epochs'
        lo, hi = self.nees_interval
        verdict = 'consistent' if lo <= self.mean_nees <= hi else \
            ('optimistic' if self.mean_nees > hi else 'pessimistic')
        return (f'consistency: {self.epochs} epochs; containment at '
                f'{100 * self.probability:g}%: {100 * self.containment:.1f}% '
                f'({self.inside}/{self.epochs}); mean NEES {self.mean_nees:.3f} '
                f'(chi-square 2-dof expectation 2.000, 95% interval [{lo:.3f}, {hi:.3f}]: '
                f'{verdict})')


@dataclass(frozen=True, kw_only=True)
class ErrorStatistics:
    """Containment and NEES of each error against its predicted covariance.

    Attributes
    ----------
    error_m : ndarray, shape (...)
        Horizontal error, m.
    radius_m : ndarray, shape (...)
        The predicted radius at the probability, m.
    inside : ndarray of bool, shape (...)
        The error lies within the radius.
    nees : ndarray, shape (...)
        ``d^T P^-1 d``.
    """

    error_m: NDArray[np.float64]
    radius_m: NDArray[np.float64]
    inside: NDArray[np.bool_]
    nees: NDArray[np.float64]


def error_statistics(error_en: NDArray[np.float64], cov: NDArray[np.float64],
                     probability: float) -> ErrorStatistics:
    """Return the containment and NEES of each error (the one implementation of both).

    Parameters
    ----------
    error_en : ndarray, shape (..., 2)
        Errors, east and north, m.
    cov : ndarray, shape (..., 2, 2)
        Their predicted covariances, m^2.
    probability : float
        The radius probability.
    """
    shape = cov.shape[:-2]
    flat_e = error_en.reshape(-1, 2)
    flat_c = cov.reshape(-1, 2, 2)
    radius = np.array([horizontal_radius(c, probability) for c in flat_c], dtype=float)
    nees = np.array([float(e @ np.linalg.solve(c, e)) for e, c in zip(flat_e, flat_c)],
                    dtype=float)
    error = np.hypot(error_en[..., 0], error_en[..., 1])
    radius = radius.reshape(shape)
    return ErrorStatistics(error_m=error, radius_m=radius, inside=error <= radius,
                           nees=nees.reshape(shape))


def chi2_even_cdf(x: float, dof: int) -> float:
    """Return the chi-square distribution function at ``x`` for an even ``dof``.

    For ``dof = 2N`` it is the Erlang distribution,
    ``1 - exp(-x/2) sum_{k<N} (x/2)^k / k!``, summed in logarithms (any
    ``N`` up to millions, no overflow).
    """
    if dof <= 0 or dof % 2:
        raise ValueError(f'dof must be even and positive, got {dof}')
    if x <= 0.0:
        return 0.0
    half = x / 2.0
    log_half = math.log(half)
    logs = [k * log_half - half - math.lgamma(k + 1.0) for k in range(dof // 2)]
    top = max(logs)
    upper = math.exp(top) * math.fsum(math.exp(v - top) for v in logs)
    return max(0.0, 1.0 - upper)


def _chi2_even_ppf(q: float, dof: int) -> float:
    """Return the ``q`` quantile of chi-square with an even ``dof`` (bisection, 1e-13)."""
    lo, hi = 0.0, float(dof) + 20.0 * math.sqrt(2.0 * dof) + 50.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_even_cdf(mid, dof) < q:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


@lru_cache(maxsize=64)
def nees_interval(n: int) -> tuple[float, float]:
    """Return the 95 % interval of the mean NEES of ``n`` consistent 2-D errors.

    ``chi2.ppf([0.025, 0.975], 2n) / n``, from the closed form of an even
    number of degrees of freedom: no scipy import (seconds of CPU) in the live
    node's first full window.
    """
    return _chi2_even_ppf(0.025, 2 * n) / n, _chi2_even_ppf(0.975, 2 * n) / n


def evaluate(epochs: list[Epoch], probability: float) -> ConsistencyResult:
    """Return containment and NEES statistics of the epochs."""
    n = len(epochs)
    if n == 0:
        return ConsistencyResult(0, probability, 0, math.nan, (math.nan, math.nan))
    stats = error_statistics(np.stack([epoch.error_en for epoch in epochs]),
                             np.stack([epoch.cov_pred for epoch in epochs]), probability)
    inside = int(np.count_nonzero(stats.inside))
    return ConsistencyResult(n, probability, inside, float(np.mean(stats.nees)),
                             nees_interval(n))
