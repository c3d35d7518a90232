# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Error sources known only within intervals, and the point model that overbounds them.

A datasheet gives a typical and a maximum value, or a range of correlation
times. A source ``sources.<name>`` may carry an upper end ``sources.<name>_max``
(:data:`~navprop_ros.core.sensors.parameters.UPPER_ENDS`); its value is then the
lower end. The budget runs one point model that overbounds every model in the
interval box (the derivation is in ``docs/physics.md``):

- a random constant, a white noise or a random walk enters the error state
  linearly with its variance as a factor, so the upper end overbounds;
- a first-order Gauss-Markov bias with stationary sigma in
  ``[sigma_lo, sigma_hi]`` and correlation time in ``[tau_lo, tau_hi]`` is
  overbounded, for every linear functional of its path (and so every error
  it drives, free or through reset and Kalman updates), by the stationary
  Gauss-Markov process with ``tau = tau_lo`` and
  ``sigma^2 = sigma_hi^2 tau_hi / tau_lo``: its power spectral density is at
  least every one in the box at every frequency, in continuous time and for
  the sampled process at any step (Langel, Garcia Crespillo and Joerger,
  NAVIGATION 68(2), 2021, doi 10.1002/navi.419, for the stationary case).
  The bound needs the model's shaping state to start at its stationary
  variance, which the full model does; a true bias that starts with a
  smaller variance is overbounded all the more.

Nothing here imports rclpy.
"""

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.parameters import UPPER_ENDS

__all__ = ['GAUSS_MARKOV_PAIRS', 'gauss_markov_overbound', 'interval_sources',
           'overbounding_values', 'check_intervals']

#: Gauss-Markov sigma -> its correlation time (both ``sources.*`` parameters)
GAUSS_MARKOV_PAIRS = {
    'sources.gyro_bias_instability_dph': 'sources.gyro_bias_correlation_time_s',
    'sources.accel_bias_instability_ug': 'sources.accel_bias_correlation_time_s',
}


def gauss_markov_overbound(sigma_hi: ArrayLike, tau_lo: ArrayLike,
                           tau_hi: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the stationary Gauss-Markov process that overbounds an interval box.

    Parameters
    ----------
    sigma_hi : array_like, shape (3,)
        Upper end of the stationary 1-sigma, per sensor axis (any unit).
    tau_lo, tau_hi : array_like, shape (3,)
        Ends of the correlation time, s, ``0 < tau_lo <= tau_hi``.

    Returns
    -------
    sigma : ndarray, shape (3,)
        ``sigma_hi sqrt(tau_hi / tau_lo)``, the unit of ``sigma_hi``.
    tau : ndarray, shape (3,)
        ``tau_lo``, s.

    Notes
    -----
    The PSD of a stationary first-order Gauss-Markov process is
    ``S(w) = 2 sigma^2 tau / (1 + w^2 tau^2)``. With ``tau_b = tau_lo`` and
    ``sigma_b^2 = sigma_hi^2 tau_hi / tau_lo``,
    ``S_b(w) / S(w) = (sigma_b^2 tau_lo / (sigma^2 tau)) (1 + w^2 tau^2) /
    (1 + w^2 tau_lo^2) >= 1`` for every ``sigma <= sigma_hi`` and
    ``tau_lo <= tau <= tau_hi``. For the process sampled at a step ``dt``
    (AR(1), ``phi = exp(-dt / tau)``) a point's spectrum over the bound's
    is largest at zero frequency, where it is
    ``(sigma^2 tau_lo / (sigma_hi^2 tau_hi)) tanh(dt / 2 tau_lo) / tanh(dt / 2 tau)
    <= tau / tau_hi <= 1`` (``tanh(x) / x`` decreases), so the same pair
    overbounds at any step.
    """
    sigma = np.asarray(sigma_hi, dtype=float)
    lo = np.asarray(tau_lo, dtype=float)
    hi = np.asarray(tau_hi, dtype=float)
    if np.any(lo <= 0) or np.any(hi < lo):
        raise ConfigError(f'correlation times: need 0 < lower <= upper, got {lo.tolist()} '
                          f'and {hi.tolist()}')
    return sigma * np.sqrt(hi / lo), lo.copy()


def _given(values: dict[str, Any], lower: str) -> bool:
    """Return whether ``lower`` has an upper end in ``values`` (non-zero on some axis)."""
    return any(float(v) != 0.0 for v in values[UPPER_ENDS[lower].name])


def interval_sources(values: dict[str, Any]) -> tuple[str, ...]:
    """Return the ``sources.*`` parameters given as intervals, in declaration order."""
    return tuple(lower for lower in UPPER_ENDS if _given(values, lower))


def check_intervals(values: dict[str, Any]) -> None:
    """Refuse an upper end below its lower end on any axis.

    Raises
    ------
    ConfigError
        ``"sources.<name>_max[i]: <v> is below the lower end sources.<name>[i] = <w>"``.
    """
    for lower in interval_sources(values):
        upper = UPPER_ENDS[lower].name
        for i, (lo, hi) in enumerate(zip(values[lower], values[upper])):
            if float(hi) < float(lo):
                raise ConfigError(f'{upper}[{i}]: {float(hi):g} is below the lower end '
                                  f'{lower}[{i}] = {float(lo):g}; give the upper end on every '
                                  'axis, or 0 on every axis for a point')


def _upper(values: dict[str, Any], lower: str) -> list[float]:
    """Return the upper end of ``lower`` (its value when it is a point)."""
    ends = values[UPPER_ENDS[lower].name] if _given(values, lower) else values[lower]
    return [float(v) for v in ends]


def overbounding_values(values: dict[str, Any]) -> dict[str, Any]:
    """Return the parameters with each interval replaced by the point that overbounds it.

    Parameters
    ----------
    values : dict
        Validated parameters by name (datasheet units).

    Returns
    -------
    dict
        A copy: each ``sources.<name>`` at its upper end, each Gauss-Markov
        pair at :func:`gauss_markov_overbound`, every ``_max`` at 0 (points).
        A set without intervals comes back equal.
    """
    out = dict(values)
    for lower in UPPER_ENDS:
        if lower not in GAUSS_MARKOV_PAIRS.values():
            out[lower] = _upper(values, lower)
    for sigma, tau in GAUSS_MARKOV_PAIRS.items():
        bound_sigma, bound_tau = gauss_markov_overbound(_upper(values, sigma),
                                                        values[tau], _upper(values, tau))
        out[sigma] = bound_sigma.tolist()
        out[tau] = bound_tau.tolist()
    for upper in UPPER_ENDS.values():
        out[upper.name] = [0.0] * 3
    return out
