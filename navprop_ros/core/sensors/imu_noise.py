# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Stochastic IMU errors as sample sequences: the noise terms of IEEE Std 952.

:func:`sensor_errors` returns one error sequence per axis, sampled at
``rate_hz``, in the unit of the measured quantity (rad/s for a gyro, m/s^2
for an accelerometer): a constant bias plus three noise terms. Coefficients
are SI:

- white noise of density ``n`` (angle or velocity random walk, unit/sqrt(Hz),
  i.e. rad/sqrt(s) or m/s/sqrt(s)): Allan variance ``n^2 / tau``;
- flicker (1/f) noise of bias instability ``b`` (rad/s or m/s^2): two-sided
  power spectral density ``b^2 / (2 pi f)``, Allan deviation flat at
  ``sqrt(2 ln 2 / pi) b = 0.664 b``;
- random walk of the bias, ``k`` (rate random walk, unit/s/sqrt(Hz), i.e.
  rad/s^2/sqrt(Hz) or m/s^3/sqrt(Hz)): Allan variance ``k^2 tau / 3``.

Pure numpy; the caller passes its own ``numpy.random.Generator``.
"""

import numpy as np
from numpy.typing import NDArray

__all__ = ['sensor_errors', 'FLICKER_FLOOR']

#: Allan deviation floor of flicker noise per unit bias instability: sqrt(2 ln 2 / pi)
FLICKER_FLOOR = float(np.sqrt(2.0 * np.log(2.0) / np.pi))


def sensor_errors(rng: np.random.Generator, n_samples: int, rate_hz: float, *,
                  bias: NDArray[np.float64], density: NDArray[np.float64],
                  instability: NDArray[np.float64],
                  walk: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return a constant bias plus white, flicker and random-walk noise.

    The noise terms are drawn from ``rng`` in that order.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_samples : int
    rate_hz : float
        Sample rate, Hz.
    bias : ndarray, shape (3,)
        Constant bias per axis (unit of the sequence).
    density : ndarray, shape (3,)
        White-noise density ``n`` per axis, unit/sqrt(Hz); per-sample
        standard deviation ``n sqrt(rate_hz)``.
    instability : ndarray, shape (3,)
        Bias instability ``b`` per axis (unit of the sequence): flicker noise
        by spectral synthesis of the one-sided spectrum ``S(f) = b^2 / (pi f)``
        (the two-sided ``b^2 / (2 pi f)`` of IEEE Std 952) over the record,
        zero mean.
    walk : ndarray, shape (3,)
        Bias random-walk coefficient ``k`` per axis, unit/s/sqrt(Hz): a walk
        from zero, each step a normal increment of standard deviation
        ``k / sqrt(rate_hz)``.

    Returns
    -------
    ndarray, shape (n_samples, 3)
    """
    err: NDArray[np.float64] = np.tile(bias, (n_samples, 1))
    err += _white_noise(rng, n_samples, rate_hz, density)
    err += _flicker_noise(rng, n_samples, rate_hz, instability)
    err += _bias_random_walk(rng, n_samples, rate_hz, walk)
    return err


def _white_noise(rng: np.random.Generator, n_samples: int, rate_hz: float,
                 density: NDArray[np.float64]) -> NDArray[np.float64]:
    density = np.asarray(density, dtype=float)
    out: NDArray[np.float64] = (rng.standard_normal((n_samples, density.size)) * density
                                * np.sqrt(rate_hz))
    return out


def _flicker_noise(rng: np.random.Generator, n_samples: int, rate_hz: float,
                   instability: NDArray[np.float64]) -> NDArray[np.float64]:
    instability = np.asarray(instability, dtype=float)
    freq = np.fft.rfftfreq(n_samples, d=1.0 / rate_hz)
    shape = np.zeros_like(freq)
    # one-sided PSD S(f) = b^2 / (pi f); a unit white sequence has S = 2 / rate_hz
    shape[1:] = np.sqrt(rate_hz / (2.0 * np.pi * freq[1:]))
    out = np.empty((n_samples, instability.size))
    for axis, b in enumerate(instability):
        spectrum = np.fft.rfft(rng.standard_normal(n_samples)) * shape
        out[:, axis] = np.fft.irfft(spectrum, n=n_samples) * b
    return out


def _bias_random_walk(rng: np.random.Generator, n_samples: int, rate_hz: float,
                      coefficient: NDArray[np.float64]) -> NDArray[np.float64]:
    coefficient = np.asarray(coefficient, dtype=float)
    steps = rng.standard_normal((n_samples, coefficient.size)) * coefficient / np.sqrt(rate_hz)
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)
