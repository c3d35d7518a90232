# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The forecast's held kinematics: unaccelerated motion, rounded onto fixed steps.

Truth for the held specific force and rate is the strapdown mechanisation
inverted for a straight, level, constant-speed trajectory
(:func:`~navprop_ros.core.truth.strapdown.generate_trajectory`), not the formula
of :mod:`navprop_ros.core.engine.held_motion`.
"""

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from navprop_ros.core.models import full_model
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import AlertConfig
from navprop_ros.core.engine.forecast import crossing_time, forecast_horizons, stepped_covariances
from navprop_ros.core.models.full_model import FullModel
from navprop_ros.core.engine.held_motion import (DEFAULT_HOLD_STEPS, EXACT, held_kinematics,
                                                 tilt_angles)
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.statistics.probability import horizontal_radii
from navprop_ros.core.frames.rotations import mat_lb_from_euler, mat_lb_from_heading, tilt_matrix
from navprop_ros.core.truth.strapdown import generate_trajectory, Leg
from navprop_ros.core.sensors.units import DEG
from navprop_ros.pipeline.params import defaults, engine_config, full_model_config, load_params_file

ROOT = Path(__file__).resolve().parents[3]
LAT = 45.0 * DEG
HEADING, SPEED = 50.0 * DEG, 41.0
THRESHOLD_M = 5000.0
HORIZONS = forecast_horizons(7200.0)


def _truth(heading_rad, speed_mps, *, beta=0.0, theta=0.0, lat_deg=45.0):
    """Return the kinematics of straight, level, constant-speed motion from the mechanisation.

    The trajectory's body is level; a body tilted by ``tilt_matrix(beta,
    theta)`` measures the same vectors rotated into it.
    """
    dt = 1e-3   # the increments' rate differs from the rate now by O(omega dt g)
    traj = generate_trajectory([Leg(duration_s=dt)], dt_s=dt, lat_deg=lat_deg,
                               heading_deg=math.degrees(heading_rad), speed_mps=speed_mps)
    tilt = tilt_matrix(beta, theta)
    return Kinematics(heading_rad=heading_rad, speed_mps=speed_mps,
                      mat_lb=traj.mat_lb[0] @ tilt, omega_ib_b=tilt.T @ traj.dtheta_b[0] / dt,
                      f_ib_b=tilt.T @ traj.dv_b[0] / dt)


def _sample(heading_rad, speed_mps, force_b, *, beta=0.0, theta=0.0):
    """Return the tick's kinematics with a raw IMU sample ``force_b`` (body, m/s^2)."""
    return Kinematics(heading_rad=heading_rad, speed_mps=speed_mps,
                      mat_lb=mat_lb_from_euler(heading_rad, beta, theta),
                      omega_ib_b=np.array([2e-3, -1e-3, 5e-3]), f_ib_b=np.asarray(force_b))


@pytest.mark.parametrize('heading_deg, speed, beta_deg, theta_deg, lat_deg',
                         [(50.0, 41.0, 0.0, 0.0, 45.0), (290.0, 5.0, 2.0, -3.0, 45.52),
                          (180.0, 0.0, -1.0, 1.5, -30.0)])
def test_held_motion_is_what_the_mechanisation_measures(heading_deg, speed, beta_deg,
                                                        theta_deg, lat_deg):
    """Unrounded, the held force and rate are those of the inverted mechanisation."""
    heading, beta, theta = heading_deg * DEG, beta_deg * DEG, theta_deg * DEG
    truth = _truth(heading, speed, beta=beta, theta=theta, lat_deg=lat_deg)
    got = held_kinematics(_sample(heading, speed, [0.3, 0.5, 9.0], beta=beta, theta=theta),
                          lat_rad=lat_deg * DEG, alt_m=0.0, steps=EXACT)
    assert np.allclose(got.mat_lb, truth.mat_lb, rtol=0, atol=1e-12)
    # the horizontal force is 4e-3 m/s^2 (Coriolis and transport rate): held to 1e-6
    assert np.allclose(got.omega_ib_b, truth.omega_ib_b, rtol=0, atol=1e-10)
    assert np.allclose(got.f_ib_b, truth.f_ib_b, rtol=0, atol=1e-6)
    assert (got.heading_rad, got.speed_mps) == pytest.approx((heading, speed))
    assert tilt_angles(got.mat_lb) == pytest.approx((beta, theta), abs=1e-12)


def test_rounding_is_a_pure_function_onto_fixed_steps():
    """Noise within a bin gives the bin's kinematics bit for bit; a bin edge moves them."""
    rng = np.random.default_rng(4)
    steps = DEFAULT_HOLD_STEPS
    want = held_kinematics(_sample(HEADING, SPEED, [0.0, 0.0, 9.8], beta=1.0 * DEG),
                           lat_rad=LAT, alt_m=0.0)
    for _ in range(50):
        noisy = _sample(HEADING + 0.4 * steps.heading_rad * rng.uniform(-1, 1),
                        SPEED + 0.4 * steps.speed_mps * rng.uniform(-1, 1),
                        [0.5 * rng.standard_normal(), 0.5 * rng.standard_normal(), 9.8],
                        beta=1.0 * DEG + 0.4 * steps.tilt_rad * rng.uniform(-1, 1),
                        theta=0.4 * steps.tilt_rad * rng.uniform(-1, 1))
        got = held_kinematics(noisy, lat_rad=LAT, alt_m=0.0)
        for name in ('mat_lb', 'omega_ib_b', 'f_ib_b'):
            assert getattr(got, name).tobytes() == getattr(want, name).tobytes()
        assert (got.heading_rad, got.speed_mps) == (want.heading_rad, want.speed_mps)
    beyond = held_kinematics(_sample(HEADING + 0.6 * steps.heading_rad, SPEED, [0, 0, 9.8],
                                     beta=1.0 * DEG), lat_rad=LAT, alt_m=0.0)
    assert beyond.heading_rad == pytest.approx(want.heading_rad + steps.heading_rad)


def _aged_model(values, speed):
    """Return a full model 10 min after alignment in cruise at ``speed`` (m/s)."""
    cfg = full_model_config(values)
    truth = _truth(HEADING, speed, beta=1.0 * DEG, theta=-2.0 * DEG, lat_deg=cfg.latitude_deg)
    model = FullModel(cfg, np.eye(3), truth)
    model.propagate(600.0, truth)
    return model, math.radians(cfg.latitude_deg), cfg.altitude_m


def _crossings(model, kin, thresholds, quantity):
    radii = horizontal_radii(model.forecast_covariances(kin, HORIZONS), 0.95)
    return np.array([crossing_time(radii, HORIZONS, t, quantity) for t in thresholds])


@pytest.mark.parametrize('params, speed', [(None, 41.0), ('config/rover_datasheet.yaml', 1.5)])
def test_rounding_moves_the_crossing_by_under_a_second(params, speed):
    """At every corner of a bin the crossing time is that of the bin's centre within 1 s.

    Thresholds between the forecast radii at 5 min, 1 h and 2 h; the default
    sources and the rover's datasheet file.
    """
    values = defaults() if params is None else load_params_file(ROOT / params)
    model, lat, alt = _aged_model(values, speed)
    centre = held_kinematics(_sample(HEADING, speed, [0, 0, 9.8], beta=1.0 * DEG,
                                     theta=-2.0 * DEG), lat_rad=lat, alt_m=alt)
    beta0, theta0 = tilt_angles(centre.mat_lb)
    radii = horizontal_radii(model.forecast_covariances(centre, HORIZONS), 0.95)
    now = float(horizontal_radii(model.position_covariance()[None, :2, :2], 0.95)[0])
    thresholds = [0.5 * (radii[j] + radii[j + 1]) for j in (60, 100, len(HORIZONS) - 2)]
    want = _crossings(model, centre, thresholds, now)
    assert np.all(np.isfinite(want))
    steps, edge = DEFAULT_HOLD_STEPS, 0.4999
    worst = 0.0
    for dh, dv, db, dt in itertools.product((-edge, edge), repeat=4):
        heading = centre.heading_rad + dh * steps.heading_rad
        kin = Kinematics(heading_rad=heading, speed_mps=centre.speed_mps + dv * steps.speed_mps,
                         mat_lb=mat_lb_from_euler(heading, beta0 + db * steps.tilt_rad,
                                                  theta0 + dt * steps.tilt_rad))
        rounded = held_kinematics(kin, lat_rad=lat, alt_m=alt)
        assert rounded.f_ib_b.tobytes() == centre.f_ib_b.tobytes()
        exact = held_kinematics(kin, lat_rad=lat, alt_m=alt, steps=EXACT)
        moved = _crossings(model, exact, thresholds, now) - want
        worst = max(worst, float(np.max(np.abs(moved))))
    assert worst < 1.0


def _engine(values, *, threshold_m=THRESHOLD_M):
    alert = AlertConfig(threshold_m=threshold_m, warn_before_s=0.0, quantity='radius')
    return BudgetEngine(replace(engine_config(values), alert=alert))


def _drive(engine, seconds, rng, *, lateral_mps2=0.0, rate_hz=100, speed=SPEED, start=0):
    """Feed heading 50 deg and noisy speed at 10 Hz and a noisy, vibrating IMU; return snapshots.

    Samples ``start`` (s) to ``start + seconds``; speed noise 0.01 m/s, IMU
    noise 2e-5 rad/s and 2e-3 m/s^2, lateral vibration ``lateral_mps2``.
    """
    snaps = []
    vib = lateral_mps2 * np.sin(np.arange(int(seconds * rate_hz) + 1) * 2.1)
    for i in range(int(seconds * rate_hz) + 1):
        t = start + i / rate_hz
        if i % (rate_hz // 10) == 0:
            snaps += engine.on_heading(t, HEADING).snapshots
            snaps += engine.on_speed(t, speed + 0.01 * rng.standard_normal()).snapshots
        omega = 2e-5 * rng.standard_normal(3)
        force = np.array([0.0, vib[i], 9.80665]) + 2e-3 * rng.standard_normal(3)
        snaps += engine.on_imu(t, omega=tuple(omega.tolist()),
                               force=tuple(force.tolist())).snapshots
    return snaps


@pytest.fixture
def plan_builds(monkeypatch):
    """Count the forecast plans the full model builds (the real build runs)."""
    count = [0]
    build = full_model.ForecastPlan.build

    def counting(step, horizons):
        count[0] += 1
        return build(step, horizons)
    monkeypatch.setattr(full_model.ForecastPlan, 'build', staticmethod(counting))
    return count


def test_noisy_inputs_build_one_plan_per_bin(plan_builds):
    """Two minutes of noisy IMU and speed: one plan, and the forecast of the nominal motion."""
    engine = _engine(defaults())
    snaps = _drive(engine, 120.0, np.random.default_rng(7))
    assert len(snaps) >= 119 and plan_builds[0] == 1
    nominal = held_kinematics(_truth(HEADING, SPEED), lat_rad=LAT, alt_m=0.0, steps=EXACT)
    radii = horizontal_radii(engine.model.forecast_covariances(nominal, HORIZONS), 0.95)
    last = snaps[-1]
    assert math.isfinite(last.time_to_update_s)
    assert last.time_to_update_s == pytest.approx(
        crossing_time(radii, HORIZONS, THRESHOLD_M, last.radius_m), abs=1e-6)
    # the speed in the next bin (41.2 m/s): a second plan, then no more
    more = _drive(engine, 20.0, np.random.default_rng(8), speed=SPEED + 0.15, start=121)
    assert len(more) >= 19 and plan_builds[0] == 2


def _truth_crossing(model, kin, quantity_m):
    """Return the crossing of THRESHOLD_M by the stepped propagation holding ``kin``."""
    radii = horizontal_radii(stepped_covariances(model, kin, HORIZONS), 0.95)
    return crossing_time(radii, HORIZONS, THRESHOLD_M, quantity_m)


def _held_vibrating(kin):
    """Return the old forecast's kinematics: the vibrating raw sample held (0.5 m/s^2 lateral)."""
    return replace(kin, f_ib_b=kin.f_ib_b + np.array([0.0, 0.5, 0.0]))


def _force_in_level_frame(kin):
    """Return a wrong held force: the level-frame vector used as the body-frame one (tilted)."""
    return replace(kin, f_ib_b=kin.mat_lb @ kin.f_ib_b)


@pytest.mark.parametrize('wrong', [_held_vibrating, _force_in_level_frame])
def test_engine_forecast_is_the_truth_of_held_heading_and_speed(wrong):
    """The engine's forecast is the stepped truth within 1 s; a wrong f x phi is not.

    The engine runs on a vibrating IMU (0.5 m/s^2 lateral); its forecast is
    compared with the stepped propagation of its model under the
    mechanisation's kinematics of the same straight, level, constant-speed
    motion, and with a wrong held specific force (the vibrating sample held,
    or the force in the wrong frame) the same comparison fails.
    """
    tilt = (2.0 * DEG, -3.0 * DEG)
    engine = _engine(defaults(), threshold_m=THRESHOLD_M)
    rng = np.random.default_rng(11)
    snaps = _drive(engine, 60.0, rng, lateral_mps2=0.5)
    last = snaps[-1]
    assert 600.0 < last.time_to_update_s < 7000.0
    truth = _truth(HEADING, SPEED)
    assert last.time_to_update_s == pytest.approx(
        _truth_crossing(engine.model, truth, last.radius_m), abs=1.0)
    # a tilted body: the same truth rotated into it
    model = engine.model.copy()
    tilted = _truth(HEADING, SPEED, beta=tilt[0], theta=tilt[1])
    held = held_kinematics(replace(tilted, f_ib_b=np.array([0.1, 0.5, 9.7])), lat_rad=LAT,
                           alt_m=0.0)
    quantity = float(horizontal_radii(model.position_covariance()[None, :2, :2], 0.95)[0])
    radii = horizontal_radii(model.forecast_covariances(held, HORIZONS), 0.95)
    got = crossing_time(radii, HORIZONS, THRESHOLD_M, quantity)
    assert got == pytest.approx(_truth_crossing(model, tilted, quantity), abs=1.0)
    assert abs(_truth_crossing(model, wrong(tilted), quantity)
               - _truth_crossing(model, tilted, quantity)) > 10.0


def test_level_heading_matrix_of_the_truth():
    """The mechanisation's level attitude is the heading's (the truth's frame check)."""
    assert np.allclose(_truth(HEADING, SPEED).mat_lb, mat_lb_from_heading(HEADING), atol=1e-12)
