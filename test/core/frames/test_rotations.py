# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The derived simplex triad and the rotation utilities."""

import numpy as np
import pytest

from navprop_ros.core.models.calibration import calibration_rows, derive_triad
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.frames.rotations import (check_rotation, heading_from_mat_lb,
                                               mat_from_quaternion, mat_from_rpy,
                                               mat_lb_from_heading, nearest_rotation)

pytestmark = pytest.mark.colcon


def test_simplex_triad_is_orthonormal_and_right_handed():
    """The derived triad is a proper rotation."""
    mat = simplex_triad()
    np.testing.assert_allclose(mat.T @ mat, np.eye(3), atol=1e-12)
    assert np.linalg.det(mat) == pytest.approx(1.0, abs=1e-12)


def test_simplex_triad_axes_equally_inclined_to_vertical():
    """A simplex triad has each axis about 54.7 deg from vertical (z = 1/sqrt 3)."""
    np.testing.assert_allclose(simplex_triad()[2], 1 / np.sqrt(3), atol=0.02)


def test_derivation_is_reproducible_and_from_rows():
    """Deriving twice gives the same matrix; dropping an axis' row fails loudly."""
    rows = calibration_rows()
    np.testing.assert_array_equal(derive_triad(rows), derive_triad(rows))
    without_z_accel = [r for r in rows if r['run'] != '607']
    with pytest.raises(ConfigError, match='accelerometer-bias run for sensor axis z'):
        derive_triad(without_z_accel)


def test_heading_matrix_points_forward_along_heading():
    """Body x (forward) maps to (sin Az, cos Az) east/north."""
    for az in np.radians([0, 5, 90, 200, 359]):
        fwd = mat_lb_from_heading(az)[:, 0]
        np.testing.assert_allclose(fwd, [np.sin(az), np.cos(az), 0], atol=1e-12)
        assert heading_from_mat_lb(mat_lb_from_heading(az)) == pytest.approx(az % (2 * np.pi))


def test_quaternion_matches_rpy():
    """A quaternion of yaw only equals R_z(yaw)."""
    yaw = 0.7
    q = (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))
    np.testing.assert_allclose(mat_from_quaternion(*q), mat_from_rpy(0, 0, yaw), atol=1e-12)


def test_check_rotation_rejects_bad_matrices():
    """Non-orthonormal, reflected and wrongly sized matrices are refused with a reason."""
    with pytest.raises(ConfigError, match='not orthonormal'):
        check_rotation(np.eye(3) * 1.01, name='triad.matrix')
    with pytest.raises(ConfigError, match='proper rotation'):
        check_rotation(np.diag([1.0, 1.0, -1.0]), name='triad.matrix')
    with pytest.raises(ConfigError, match='expected 9'):
        check_rotation(np.eye(2), name='triad.matrix')
    rot = nearest_rotation(np.eye(3) + 1e-3 * np.arange(9).reshape(3, 3))
    np.testing.assert_allclose(check_rotation(rot.reshape(-1)), rot)
