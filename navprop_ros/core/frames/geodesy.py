# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Geodetic positions to local east and north: the one home of the conversion.

Two ways, each used where its accuracy is needed:

- the tangent plane with local radii (:func:`local_east_north_m` and its
  inverse :func:`local_lat_lon_rad`): small latitude and longitude
  differences times the meridian and transverse radii of curvature at the
  origin (plus a height), the form the strapdown mechanisation and the error
  models use; :func:`enu_offset` is it on degrees with the longitude
  difference wrapped into [-180, 180);
- the exact one (:func:`ecef_m`, :func:`mat_ne`): the WGS-84 earth-centred,
  earth-fixed difference rotated into the east, north, up frame at the
  origin, exact at any distance.
"""

import math

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import E2, R0, radii_of_curvature

__all__ = ['local_east_north_m', 'local_lat_lon_rad', 'enu_offset', 'ecef_m', 'mat_ne']


def local_east_north_m(dlat_rad: float | NDArray[np.float64],
                       dlon_rad: float | NDArray[np.float64], lat0_rad: float,
                       alt0_m: float = 0.0) -> NDArray[np.float64]:
    """Return east and north of latitude and longitude differences from an origin, m.

    Parameters
    ----------
    dlat_rad, dlon_rad : float or ndarray, shape (...)
        Latitude and longitude minus the origin's, rad.
    lat0_rad : float
        The origin's geodetic latitude, rad: the radii of curvature are taken there.
    alt0_m : float
        The height added to both radii, m.

    Returns
    -------
    ndarray, shape (..., 2)
        East, north, m.
    """
    r_meridian, r_transverse = radii_of_curvature(lat0_rad)
    east: NDArray[np.float64] = np.stack(
        [dlon_rad * (r_transverse + alt0_m) * math.cos(lat0_rad),
         dlat_rad * (r_meridian + alt0_m)], axis=-1)
    return east


def local_lat_lon_rad(east_m: NDArray[np.float64], north_m: NDArray[np.float64],
                      lat0_rad: float, lon0_rad: float, alt0_m: float = 0.0
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the latitude and longitude of east and north from an origin (the inverse).

    Parameters
    ----------
    east_m, north_m : ndarray, shape (...)
        East and north of the origin, m.
    lat0_rad, lon0_rad : float
        The origin, rad.
    alt0_m : float
        The height added to both radii, m.

    Returns
    -------
    tuple of ndarray, shape (...)
        ``(lat_rad, lon_rad)``.
    """
    r_meridian, r_transverse = radii_of_curvature(lat0_rad)
    lat: NDArray[np.float64] = lat0_rad + north_m / (r_meridian + alt0_m)
    lon: NDArray[np.float64] = lon0_rad + east_m / ((r_transverse + alt0_m) * math.cos(lat0_rad))
    return lat, lon


def enu_offset(lat_deg: float, lon_deg: float, ref_lat_deg: float,
               ref_lon_deg: float) -> NDArray[np.float64]:
    """Return east and north of a point from a reference point, m (local radii), shape (2,)."""
    dlon = (lon_deg - ref_lon_deg + 180.0) % 360.0 - 180.0
    return local_east_north_m(math.radians(lat_deg - ref_lat_deg), math.radians(dlon),
                              math.radians(ref_lat_deg))


def ecef_m(lat_deg: float, lon_deg: float, alt_m: float) -> NDArray[np.float64]:
    """Return the WGS-84 earth-centred, earth-fixed position, shape (3,), m."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    r_transverse = R0 / math.sqrt(1.0 - E2 * math.sin(lat) ** 2)
    return np.array([(r_transverse + alt_m) * math.cos(lat) * math.cos(lon),
                     (r_transverse + alt_m) * math.cos(lat) * math.sin(lon),
                     (r_transverse * (1.0 - E2) + alt_m) * math.sin(lat)])


def mat_ne(lat_deg: float, lon_deg: float) -> NDArray[np.float64]:
    """Return the rotation from ECEF to east, north, up at a point, shape (3, 3)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    return np.array([
        [-math.sin(lon), math.cos(lon), 0.0],
        [-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)],
        [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]])
