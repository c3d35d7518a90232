# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The full model's planned forecast against the stepped one (copy, propagate, read)."""

import math

import numpy as np
import pytest

from navprop_ros.core.engine.forecast import crossing_time, forecast_horizons, stepped_covariances
from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.statistics.probability import horizontal_radii
from navprop_ros.core.frames.rotations import mat_lb_from_euler, mat_lb_from_heading

G = 9.80665
REPORT = dict(misalignment_arcsec=30.0, accel_bias_ug=50.0, accel_scale_factor_ppm=60.0,
              gyro_bias_dph=0.01)
NOISE = dict(gyro_scale_factor_ppm=20.0, angle_random_walk_deg_per_sqrt_h=0.005,
             velocity_random_walk_mps_per_sqrt_h=0.01, gyro_bias_instability_dph=0.005,
             gyro_bias_correlation_time_s=1800.0, accel_bias_instability_ug=20.0,
             rate_random_walk_dph_per_sqrt_h=0.001, accel_bias_random_walk_ug_per_sqrt_h=5.0,
             accel_bias_temp_coeff_ug_per_degc=10.0, gyro_bias_temp_coeff_dph_per_degc=0.001,
             initial_position_sigma_m=2.0)


def _cruise(heading_deg, speed_mps=41.0, temperature=None):
    heading = math.radians(heading_deg)
    mat = mat_lb_from_heading(heading)
    return Kinematics(heading_rad=heading, speed_mps=speed_mps, mat_lb=mat,
                      f_ib_b=mat.T @ np.array([0.0, 0.0, G]), temperature_c=temperature)


def _turning(heading_deg, speed_mps=41.0, rate_dps=3.0, temperature=None):
    """Return a coordinated turn: banked, turning right, centripetal force (body)."""
    heading = math.radians(heading_deg)
    rate = math.radians(rate_dps)
    bank = math.atan2(speed_mps * rate, G)
    mat = mat_lb_from_euler(heading, bank, 0.0)
    return Kinematics(heading_rad=heading, speed_mps=speed_mps, mat_lb=mat,
                      omega_ib_b=mat.T @ np.array([0.0, 0.0, -rate]),
                      f_ib_b=mat.T @ np.array([speed_mps * rate * math.cos(heading),
                                               -speed_mps * rate * math.sin(heading), G]),
                      temperature_c=temperature)


def _cruise_case():
    model = FullModel(FullModelConfig(**REPORT), np.eye(3), _cruise(50.0))
    for _ in range(120):
        model.propagate(10.0, _cruise(50.0))
    model.reset_position(np.diag([9.0, 9.0, 25.0]))
    model.propagate(300.0, _cruise(50.0))
    return model, _cruise(50.0), forecast_horizons(7200.0)


def _turn_case():
    """Return a model out of a turn, forecast holding the turn (odd last step)."""
    cfg = FullModelConfig(**REPORT, **NOISE)
    model = FullModel(cfg, np.eye(3), _cruise(10.0, temperature=30.0))
    model.propagate(600.0, _cruise(10.0, temperature=30.0))
    for k in range(60):
        model.propagate(1.0, _turning(10.0 + 3.0 * k, temperature=30.0))
    return model, _turning(190.0, temperature=30.0), forecast_horizons(3000.5)


def _baro_case():
    """Return every source, baro-aided, self-aligned, after a filter fix; short look-ahead."""
    cfg = FullModelConfig(**REPORT, **NOISE, vertical_mode='baro_aided', alignment_mode='self')
    model = FullModel(cfg, np.eye(3), _cruise(0.0, 0.0, temperature=15.0))
    model.propagate(900.0, _cruise(120.0, 20.0, temperature=15.0))
    model.reset_position(np.diag([4.0, 4.0, 9.0]), mode='filter')
    model.propagate(60.0, _cruise(120.0, 20.0, temperature=15.0))
    return model, _cruise(120.0, 20.0, temperature=15.0), forecast_horizons(400.0)


CASES = {'cruise': _cruise_case, 'turn': _turn_case, 'baro_self_filter': _baro_case}


def _crossings(covs, horizons, quantity):
    """Return the crossing times of thresholds between the radii at a few horizons."""
    radii = horizontal_radii(covs, 0.95)
    picks = [len(horizons) // 5, len(horizons) // 2, len(horizons) - 2]
    return [crossing_time(radii, horizons, 0.5 * (radii[j] + radii[j + 1]), quantity)
            for j in picks]


@pytest.mark.parametrize('case', CASES)
def test_planned_forecast_is_the_stepped_one(case):
    """The same covariances to rounding and the same crossing times within 1 s.

    Twice: once building the plan, and again from a later state with the
    same kinematics (the cached plan applied to the new state).
    """
    model, kin, horizons = CASES[case]()
    for _ in range(2):
        planned = model.forecast_covariances(kin, horizons)
        stepped = stepped_covariances(model, kin, horizons)
        scale = np.abs(stepped).max(axis=(1, 2))[:, None, None]
        assert np.max(np.abs(planned - stepped) / scale) < 1e-9
        now = model.position_covariance()[:2, :2]
        quantity = float(horizontal_radii(now[None], 0.95)[0])
        times = _crossings(planned, horizons, quantity)
        assert all(math.isfinite(t) for t in times)
        assert np.allclose(times, _crossings(stepped, horizons, quantity), rtol=0, atol=1.0)
        model.propagate(30.0, kin)


def test_forecast_follows_the_kinematics():
    """Check a changed heading is a new plan (not the cached one): it forecasts another budget."""
    model, kin, horizons = _cruise_case()
    east = model.forecast_covariances(_cruise(90.0), horizons)
    north = model.forecast_covariances(kin, horizons)
    assert np.allclose(east, stepped_covariances(model, _cruise(90.0), horizons),
                       rtol=1e-9, atol=0)
    assert not np.allclose(east, north, rtol=1e-3)
