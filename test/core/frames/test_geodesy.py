# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Geodetic positions to east and north: the tangent plane against the exact ECEF form."""

import math

import numpy as np
import pytest

from navprop_ros.core.frames.earth import radii_of_curvature
from navprop_ros.core.frames.geodesy import (ecef_m, enu_offset, local_east_north_m,
                                             local_lat_lon_rad, mat_ne)


@pytest.mark.parametrize('lat_deg', [-60.0, 0.0, 45.5, 80.0])
def test_tangent_plane_matches_the_exact_form_near_the_origin(lat_deg):
    """Within 1 km the local-radii offset leaves the ECEF one by the plane's curvature only."""
    lon_deg = 7.6
    # a parallel curves away from the tangent plane: x^2 tan(lat) / 2R, plus the drop x^2 / 2R
    bound_m = 1000.0 ** 2 * (1.0 + abs(math.tan(math.radians(lat_deg)))) / (2.0 * 6.3e6)
    for east_m, north_m in ((1000.0, 0.0), (0.0, -1000.0), (700.0, 700.0)):
        r_n, r_e = radii_of_curvature(math.radians(lat_deg))
        lat = lat_deg + math.degrees(north_m / r_n)
        lon = lon_deg + math.degrees(east_m / (r_e * math.cos(math.radians(lat_deg))))
        origin = ecef_m(lat_deg, lon_deg, 0.0)
        exact = mat_ne(lat_deg, lon_deg) @ (ecef_m(lat, lon, 0.0) - origin)
        local = enu_offset(lat, lon, lat_deg, lon_deg)
        assert local == pytest.approx([east_m, north_m], abs=1e-6)
        assert np.max(np.abs(local - exact[:2])) < bound_m


def test_longitude_difference_is_wrapped():
    """Across the antimeridian the offset is the short way round."""
    east = enu_offset(0.0, -179.999, 0.0, 179.999)
    _, r_e = radii_of_curvature(0.0)
    assert east[0] == pytest.approx(math.radians(0.002) * r_e, rel=1e-6)
    assert east[1] == 0.0


def test_inverse_round_trips_and_heights_scale_the_radii():
    """local_lat_lon_rad undoes local_east_north_m, with the height added to both radii."""
    lat0, lon0, alt0 = math.radians(45.5), math.radians(-73.6), 350.0
    east = np.array([-120.0, 0.0, 15.5])
    north = np.array([40.0, -3000.0, 0.25])
    lat, lon = local_lat_lon_rad(east, north, lat0, lon0, alt0)
    back = local_east_north_m(lat - lat0, lon - lon0, lat0, alt0)
    np.testing.assert_allclose(back, np.stack([east, north], axis=-1), rtol=0, atol=1e-8)
    at_sea = local_east_north_m(lat - lat0, lon - lon0, lat0)
    r_n, r_e = radii_of_curvature(lat0)
    np.testing.assert_allclose(at_sea[:, 1] * (r_n + alt0) / r_n, north, atol=1e-8)
    np.testing.assert_allclose(at_sea[:, 0] * (r_e + alt0) / r_e, east, atol=1e-8)


def test_mat_ne_is_a_rotation_with_up_along_the_normal():
    """The ECEF-to-ENU matrix is orthonormal; its up row is the ellipsoid normal."""
    mat = mat_ne(45.5, 7.6)
    np.testing.assert_allclose(mat @ mat.T, np.eye(3), atol=1e-15)
    up = ecef_m(45.5, 7.6, 10.0) - ecef_m(45.5, 7.6, 0.0)
    np.testing.assert_allclose(mat @ up, [0.0, 0.0, 10.0], atol=1e-8)
