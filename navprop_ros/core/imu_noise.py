# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Stochastic IMU errors as sample sequences: the noise terms of IEEE Std 952.

Each generator returns one error sequence per axis, sampled at ``rate_hz``,
in the unit of the measured quantity (rad/s for a gyro, m/s^2 for an
accelerometer). Coefficients are SI:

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

__all__ = ['white_noise', 'flicker_noise', 'bias_random_walk', 'FLICKER_FLOOR']

#: Allan deviation floor of flicker noise per unit bias instability: sqrt(2 ln 2 / pi)
FLICKER_FLOOR = float(np.sqrt(2.0 * np.log(2.0) / np.pi))


def white_noise(rng: np.random.Generator, n_samples: int, rate_hz: float,
                density: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return white noise of the given densities.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_samples : int
    rate_hz : float
        Sample rate, Hz.
    density : ndarray, shape (3,)
        Noise density per axis, unit/sqrt(Hz) (unit of the sequence).

    Returns
    -------
    ndarray, shape (n_samples, 3)
        Per-sample standard deviation ``density * sqrt(rate_hz)``.
    """
    density = np.asarray(density, dtype=float)
    out: NDArray[np.float64] = (rng.standard_normal((n_samples, density.size)) * density
                                * np.sqrt(rate_hz))
    return out


def flicker_noise(rng: np.random.Generator, n_samples: int, rate_hz: float,
                  instability: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return flicker noise with the given bias instability (spectral synthesis).

    White Gaussian noise is shaped in the frequency domain to the one-sided
    spectrum ``S(f) = b^2 / (pi f)`` (the two-sided ``b^2 / (2 pi f)`` of
    IEEE Std 952) over the record, zero mean.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_samples : int
    rate_hz : float
        Sample rate, Hz.
    instability : ndarray, shape (3,)
        Bias instability ``b`` per axis (unit of the sequence).

    Returns
    -------
    ndarray, shape (n_samples, 3)
    """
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


def bias_random_walk(rng: np.random.Generator, n_samples: int, rate_hz: float,
                     coefficient: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return a bias random walk from zero.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_samples : int
    rate_hz : float
        Sample rate, Hz.
    coefficient : ndarray, shape (3,)
        Random-walk coefficient ``k`` per axis, unit/s/sqrt(Hz) (unit of the
        sequence per sqrt(s)).

    Returns
    -------
    ndarray, shape (n_samples, 3)
        Each step adds a normal increment of standard deviation
        ``k / sqrt(rate_hz)``.
    """
    coefficient = np.asarray(coefficient, dtype=float)
    steps = rng.standard_normal((n_samples, coefficient.size)) * coefficient / np.sqrt(rate_hz)
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)
