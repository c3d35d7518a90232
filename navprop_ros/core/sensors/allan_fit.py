# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""IEEE Std 952 noise terms from an Allan deviation curve, with confidence intervals.

The Allan variance of a sensor whose errors are white noise (angle or
velocity random walk ``N``), flicker noise (bias instability ``B``) and a
random walk of the bias (rate random walk ``K``) is the sum of the three
asymptotes (IEEE Std 952-1997, Annex C)::

    AVAR(tau) = N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3

so ``N`` is the -1/2 slope line read at ``tau = 1 s``, ``0.664 B`` the flat
floor and ``K`` the +1/2 slope line read at ``tau = 3 s``. Reading each line
off the curve alone biases it by the other terms where they overlap (the
floor sits above ``0.664 B`` by ``2 N K / sqrt(3)`` in variance), so the
three asymptotes are fitted together: weighted non-negative least squares on
the Allan variance, each point weighted by the chi-square spread of its
estimate, ``var(AVAR) = 2 AVAR^2 / (M - 1)`` with ``M`` the number of
independent clusters (record length over tau), re-weighted with the fitted
curve. The 95 % confidence intervals come from the fit's covariance.

The bias-instability tau is where the measured deviation is smallest (the
correlation time given to the Gauss-Markov source that stands for it).
Units: whatever the deviations are in (rad/s or m/s^2); tau in s. Pure
numpy and scipy.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls  # type: ignore[import-untyped]

from navprop_ros.core.sensors.imu_noise import FLICKER_FLOOR

__all__ = ['NoiseTerms', 'fit_noise_terms', 'independent_clusters', 'Z95']

#: two-sided 95 % normal quantile
Z95 = 1.959963984540054
_ITERATIONS = 4


@dataclass(frozen=True, kw_only=True)
class NoiseTerms:
    """The fitted noise terms of one axis, with 95 % confidence intervals.

    Attributes
    ----------
    white, white_ci : float, (float, float)
        ``N``: the white-noise density (the -1/2 line at tau = 1 s), unit*sqrt(s).
    instability, instability_ci : float, (float, float)
        ``B``: bias instability, the floor over 0.664, unit.
    random_walk, random_walk_ci : float, (float, float)
        ``K``: the +1/2 line at tau = 3 s, unit/sqrt(s).
    tau_min_s : float
        Tau of the smallest measured deviation, s.
    dev_min : float
        That deviation, unit.
    clusters_at_min : int
        Independent clusters at ``tau_min_s``.
    """

    white: float
    white_ci: tuple[float, float]
    instability: float
    instability_ci: tuple[float, float]
    random_walk: float
    random_walk_ci: tuple[float, float]
    tau_min_s: float
    dev_min: float
    clusters_at_min: int

    def curve(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the fitted Allan deviation at ``tau`` (s), shape of ``tau``."""
        tau = np.asarray(tau, dtype=float)
        return np.sqrt(self.white ** 2 / tau + (FLICKER_FLOOR * self.instability) ** 2
                       + self.random_walk ** 2 * tau / 3.0)


def independent_clusters(tau: NDArray[np.float64], duration_s: float) -> NDArray[np.int64]:
    """Return the number of non-overlapping clusters of length ``tau`` in the record.

    Parameters
    ----------
    tau : ndarray, shape (K,)
        Cluster times, s.
    duration_s : float
        Record length, s.

    Returns
    -------
    ndarray of int, shape (K,)
    """
    return np.floor(duration_s / np.asarray(tau, dtype=float) + 1e-9).astype(np.int64)


def _design(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([1.0 / tau, np.full_like(tau, FLICKER_FLOOR ** 2), tau / 3.0], axis=1)


def _interval(theta: float, sd: float) -> tuple[float, float]:
    """Return the interval of ``sqrt(theta)`` from theta's 95 % interval."""
    low = max(theta - Z95 * sd, 0.0)
    return float(np.sqrt(low)), float(np.sqrt(theta + Z95 * sd))


def _sandwich(design: NDArray[np.float64], sd: NDArray[np.float64],
              tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the weighted fit's parameter covariance with correlated points.

    The Allan variances at neighbouring taus come from the same samples;
    their correlation is taken as ``sqrt(tau_short / tau_long)``.
    """
    weight = 1.0 / sd ** 2
    ratio = np.sqrt(np.minimum.outer(tau, tau) / np.maximum.outer(tau, tau))
    cov_y = ratio * np.outer(sd, sd)
    normal_inv = np.linalg.pinv(design.T @ (design * weight[:, None]))
    middle = (design * weight[:, None]).T @ cov_y @ (design * weight[:, None])
    return normal_inv @ middle @ normal_inv


def fit_noise_terms(tau: NDArray[np.float64], adev: NDArray[np.float64],
                    clusters: NDArray[np.int64]) -> NoiseTerms:
    """Fit ``N``, ``B`` and ``K`` to one axis' Allan deviation (module docstring).

    Parameters
    ----------
    tau : ndarray, shape (K,)
        Cluster times, s, increasing.
    adev : ndarray, shape (K,)
        Overlapping Allan deviation at ``tau``, unit.
    clusters : ndarray of int, shape (K,)
        Independent clusters at each tau; points with fewer than 3 are not
        used.

    Returns
    -------
    NoiseTerms
    """
    tau = np.asarray(tau, dtype=float)
    avar = np.asarray(adev, dtype=float) ** 2
    dof = np.asarray(clusters, dtype=float) - 1.0
    use = (dof >= 2.0) & (avar > 0.0)
    tau, avar, dof = tau[use], avar[use], dof[use]
    design = _design(tau)
    scale = 1.0 / np.abs(design).max(axis=0)
    model = avar.copy()
    theta = np.zeros(3)
    for _ in range(_ITERATIONS):
        sqrt_w = np.sqrt(dof / 2.0) / model
        scaled, _ = nnls(design * scale * sqrt_w[:, None], avar * sqrt_w)
        theta = scaled * scale
        model = np.maximum(design @ theta, 1e-3 * avar)
    cov = _sandwich(design * scale, model * np.sqrt(2.0 / dof), tau) * np.outer(scale, scale)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    i_min = int(np.argmin(avar))
    return NoiseTerms(white=float(np.sqrt(theta[0])), white_ci=_interval(theta[0], sd[0]),
                      instability=float(np.sqrt(theta[1])),
                      instability_ci=_interval(theta[1], sd[1]),
                      random_walk=float(np.sqrt(theta[2])),
                      random_walk_ci=_interval(theta[2], sd[2]),
                      tau_min_s=float(tau[i_min]), dev_min=float(np.sqrt(avar[i_min])),
                      clusters_at_min=int(dof[i_min] + 1))
