# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The vectorised WGS-84 strapdown mechanisation and trajectory generator."""

import math

import numpy as np
import pytest

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.truth.strapdown import (Leg, generate_trajectory, mat_to_rotvec,
                                              rotvec_to_mat, sample_imu_errors, simulate)

pytestmark = pytest.mark.colcon


def _traj():
    legs = [Leg(300.0), Leg(30.0, turn_rate_dps=3.0), Leg(20.0, accel_mps2=0.5), Leg(250.0)]
    return generate_trajectory(legs, dt_s=1.0, lat_deg=45.0, heading_deg=30.0, speed_mps=20.0)


def test_rotvec_round_trip():
    """The rotation vector -> matrix -> rotvec is the identity; matrices are rotations."""
    scales = np.array([[1e-9], [1e-3], [1.0]] * 16 + [[0.5], [2.0]])
    rv = np.random.default_rng(0).normal(size=(50, 3)) * scales
    mat = rotvec_to_mat(rv)
    np.testing.assert_allclose(mat @ np.swapaxes(mat, 1, 2), np.broadcast_to(np.eye(3), mat.shape),
                               atol=1e-14)
    np.testing.assert_allclose(mat_to_rotvec(mat), rv, rtol=1e-9, atol=1e-15)


def test_error_free_run_reproduces_the_reference():
    """Increments from the generator integrate back to the trajectory (to rounding)."""
    traj = _traj()
    errors = sample_imu_errors(FullModelConfig(), 3, np.random.default_rng(1))
    _, pos_err = simulate(traj, np.eye(3), errors, np.random.default_rng(2), output_every=10)
    assert np.abs(pos_err).max() < 1e-5


def test_turn_appears_in_the_increments():
    """A 3 deg/s turn shows as body yaw increments of 3 deg per second (plus earth rate)."""
    traj = _traj()
    yaw = traj.dtheta_b[300:330, 2]
    np.testing.assert_allclose(yaw, -3.0 * math.pi / 180, rtol=0.0, atol=1e-4)
    along = traj.dv_b[330:350, 0]
    np.testing.assert_allclose(along, 0.5, atol=1e-3)


def test_single_bias_run_matches_linear_model():
    """An accelerometer bias alone: the mechanisation's error equals the full model's."""
    traj = _traj()
    cfg = FullModelConfig(accel_bias_ug=(100, 0, 0), latitude_deg=45.0)
    errors = sample_imu_errors(cfg, 1, np.random.default_rng(3))
    bias = errors.accel_bias[0, 0]
    times, pos_err = simulate(traj, np.eye(3), errors, np.random.default_rng(4), output_every=600)

    def kin(k):
        mat = traj.mat_lb[k] @ rotvec_to_mat(0.5 * traj.dtheta_b[k])
        return Kinematics(heading_rad=0.5 * (traj.heading_rad[k] + traj.heading_rad[k + 1]),
                          speed_mps=0.5 * (traj.speed_mps[k] + traj.speed_mps[k + 1]),
                          mat_lb=mat, omega_ib_b=traj.dtheta_b[k], f_ib_b=traj.dv_b[k])

    model = FullModel(FullModelConfig(accel_bias_ug=(bias / 9.80665e-6, 0, 0)), np.eye(3), kin(0))
    for k in range(600):
        model.propagate(1.0, kin(k))
    np.testing.assert_allclose(pos_err[0, -1, :2], model.position_error(), rtol=2e-3)


def test_bad_legs_raise():
    """Durations must be multiples of the step; speed must stay non-negative."""
    with pytest.raises(ConfigError, match='multiple'):
        generate_trajectory([Leg(1.5)], dt_s=1.0)
    with pytest.raises(ConfigError, match='negative'):
        generate_trajectory([Leg(10.0, accel_mps2=-1.0)], dt_s=1.0, speed_mps=5.0)
