# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Earth constants (WGS-84), the Schuler frequency, normal gravity and radii.

The one home of the earth formulas: the error models, the strapdown
mechanisation and the tools all use these (element-wise over arrays).

The report's propagator uses a spherical earth of radius ``R0`` and the
standard gravity ``G0``; with WGS-84's semi-major axis this gives the
84.4-minute Schuler period the report quotes.
"""

import math
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'R0', 'G0', 'OMEGA_IE', 'FLATTENING', 'E2', 'SCHULER_FREQUENCY',
    'SCHULER_PERIOD', 'schuler_frequency', 'gravity_wgs84',
    'radii_of_curvature',
]

#: a scalar, or an array of any shape (element-wise)
FloatOrArray = TypeVar('FloatOrArray', float, NDArray[np.float64])

#: WGS-84 semi-major axis, m
R0 = 6378137.0
#: WGS-84 flattening
FLATTENING = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared
E2 = FLATTENING * (2.0 - FLATTENING)
#: standard gravity, m/s^2
G0 = 9.80665
#: earth rotation rate, rad/s (WGS-84)
OMEGA_IE = 7.292115e-5


def schuler_frequency(radius_m: float = R0, gravity_mps2: float = G0) -> float:
    """Return the Schuler angular frequency ``sqrt(g / R)``.

    Parameters
    ----------
    radius_m : float
        Earth radius, m.
    gravity_mps2 : float
        Gravity magnitude, m/s^2.

    Returns
    -------
    float
        Angular frequency, rad/s.
    """
    return math.sqrt(gravity_mps2 / radius_m)


#: Schuler angular frequency, rad/s
SCHULER_FREQUENCY = schuler_frequency()
#: Schuler period, s (84.45 min)
SCHULER_PERIOD = 2.0 * math.pi / SCHULER_FREQUENCY


def gravity_wgs84(lat_rad: FloatOrArray, alt_m: float | NDArray[np.float64] = 0.0
                  ) -> FloatOrArray:
    """Return normal gravity on the WGS-84 ellipsoid (Somigliana, free-air).

    Parameters
    ----------
    lat_rad : float or ndarray, shape (...)
        Geodetic latitude, rad.
    alt_m : float or ndarray, shape (...)
        Height above the ellipsoid, m.

    Returns
    -------
    float or ndarray, shape (...)
        Gravity magnitude, m/s^2.
    """
    sin = np.sin(lat_rad)
    sin2 = sin * sin
    g_surface = 9.7803253359 * (1.0 + 0.00193185265241 * sin2) / np.sqrt(1.0 - E2 * sin2)
    out: FloatOrArray = g_surface * (1.0 - 2.0 * alt_m / R0)
    return out


def radii_of_curvature(lat_rad: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """Return the meridian and transverse radii of curvature of WGS-84.

    Parameters
    ----------
    lat_rad : float or ndarray, shape (...)
        Geodetic latitude, rad.

    Returns
    -------
    tuple of float or ndarray, shape (...)
        ``(r_meridian_m, r_transverse_m)``, m.
    """
    sin = np.sin(lat_rad)
    denom = 1.0 - E2 * sin * sin
    r_meridian: FloatOrArray = R0 * (1.0 - E2) / denom ** 1.5
    r_transverse: FloatOrArray = R0 / np.sqrt(denom)
    return r_meridian, r_transverse
