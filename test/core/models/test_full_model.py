# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The full error-state model against the report, closed-form physics and Monte Carlo."""

import dataclasses
import functools
import math

import numpy as np
import pytest

from navprop_ros.core.models.calibration import calibration_rows, parse_run
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.frames.earth import G0, OMEGA_IE, R0
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.full_model import FULL_TERM_NAMES, FullModel, FullModelConfig
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.truth.monte_carlo import run_monte_carlo
from navprop_ros.core.models.report_closed_form import report_position_error
from navprop_ros.core.sensors.sources import TERM_NAMES
from navprop_ros.core.models.stochastic import van_loan
from navprop_ros.core.truth.strapdown import (Leg, Mechanisation, generate_trajectory,
                                              sample_imu_errors)
from navprop_ros.core.frames.rotations import mat_lb_from_euler, mat_lb_from_heading
from navprop_ros.core.sensors.units import (ARCSEC, DEG, DEG_PER_SQRT_H, DPH, FOOT, HOUR, MICRO_G,
                                            MINUTE, MPS_PER_SQRT_H, PPM)

from mc_support import kin_at as _mc_kin, Mutant

WS = math.sqrt(G0 / R0)
OFF = dict(earth_model='sphere', earth_rate=False, coriolis=False, transport_rate=False,
           latitude_deg=0.0)


def _kin(heading=0.0, speed=0.0, mat_lb=None, gravity=G0, temperature=None, omega=None):
    mat = mat_lb_from_heading(heading) if mat_lb is None else mat_lb
    return Kinematics(heading_rad=heading, speed_mps=speed, mat_lb=mat,
                      omega_ib_b=np.zeros(3) if omega is None else omega,
                      f_ib_b=mat.T @ np.array([0.0, 0.0, gravity]), temperature_c=temperature)


def _run_model(row, **options):
    run = parse_run(row)
    mat_lb = mat_lb_from_euler(run.heading_rad, run.beta_rad, run.theta_rad)
    kin = _kin(run.heading_rad, run.speed_mps, mat_lb)
    cfg = FullModelConfig.from_coefficients(run.coefficients, **options)
    model = FullModel(cfg, simplex_triad(), kin)
    model.propagate(run.time_s, kin)
    return run, model


def _rows(*names):
    return [r for r in calibration_rows() if r['run'] in names]


# -- against the report ------------------------------------------------------------
@pytest.mark.parametrize('earth_model', ['sphere', 'wgs84'])
@pytest.mark.parametrize('row', _rows('602', '603', '605', '606', '607'), ids=lambda r: r['run'])
def test_bounded_rows_match_report(row, earth_model):
    """Level misalignment and accel bias: within 2 % of RSS of the report model at 42 min."""
    run, model = _run_model(row, **{**OFF, 'earth_model': earth_model})
    ref = report_position_error(run.time_s, run.heading_rad, run.speed_mps, run.coefficients,
                                run.mat_ls(simplex_triad())).total[0]
    assert np.hypot(*(model.position_error() - ref)) <= 0.02 * np.hypot(*ref)
    table = np.array([float(row['report_dx_ft']), float(row['report_dy_ft'])]) * FOOT
    assert np.hypot(*(model.position_error() - table)) <= 0.02 * np.hypot(*table)


@pytest.mark.parametrize('row', _rows('611', '612', '613', '634'), ids=lambda r: r['run'])
def test_gyro_rows_physical_level_term(row):
    """Gyro bias: R0 (t - sin ws t / ws) (eps_N, -eps_E) exactly; RSS within 3 % of the report.

    The report's level term has the same magnitude with the north component's
    sign reflected, plus an along-track azimuth term that a strapdown INS does
    not have with earth rate and transport rate off (docs/physics.md, full model).
    """
    run, model = _run_model(row, **OFF)
    eps_l = run.mat_ls(simplex_triad()) @ run.coefficients.gyro_bias
    t = run.time_s
    ts = t - math.sin(WS * t) / WS
    expected = R0 * ts * np.array([eps_l[1], -eps_l[0]])
    np.testing.assert_allclose(model.position_error(), expected, rtol=1e-6,
                               atol=1e-6 * np.hypot(*expected))
    report_level = R0 * ts * np.array([eps_l[1], eps_l[0]])
    assert np.hypot(*model.position_error()) == pytest.approx(np.hypot(*report_level), rel=1e-6)
    assert np.hypot(*model.position_error()) == pytest.approx(
        float(row['report_rss_ft']) * FOOT, rel=0.03)


@pytest.mark.parametrize('row', _rows('608', '609', '610'), ids=lambda r: r['run'])
def test_scale_factor_rows_act_on_gravity(row):
    """Scale factor in level cruise: 1 g on the tilted axis, a bias g k m_z m_h."""
    run, model = _run_model(row, **OFF)
    mat_ls = run.mat_ls(simplex_triad())
    k = run.coefficients.accel_scale_factor
    bias_l = mat_ls @ (k * (mat_ls.T @ np.array([0.0, 0.0, G0])))
    expected = bias_l[:2] * (1.0 - math.cos(WS * run.time_s)) / WS ** 2
    np.testing.assert_allclose(model.position_error(), expected, rtol=1e-6)


def test_azimuth_misalignment_row():
    """Azimuth misalignment: no error at constant velocity unless transport rate couples it."""
    row = _rows('604')[0]
    run, model = _run_model(row, **OFF)
    assert np.hypot(*model.position_error()) < 1e-6
    run, model = _run_model(row, **{**OFF, 'transport_rate': True})
    psi_z, v, t = run.coefficients.misalignment[2], run.speed_mps, run.time_s
    c, s = math.cos(run.heading_rad), math.sin(run.heading_rad)
    expected = psi_z * v * (t - math.sin(WS * t) / WS) * np.array([-c, s])
    np.testing.assert_allclose(model.position_error(), expected, rtol=0.03,
                               atol=0.03 * np.hypot(*expected))


def test_term_names_include_report_terms():
    """Budgets line up with the report model: its 12 names, then the rest."""
    assert FULL_TERM_NAMES[:12] == TERM_NAMES
    assert FULL_TERM_NAMES[-1] == 'position_update'
    assert len(set(FULL_TERM_NAMES)) == len(FULL_TERM_NAMES)
    assert FullModel.term_names == FULL_TERM_NAMES


# -- against physics -----------------------------------------------------------------
def test_schuler_period():
    """Velocity-error zero crossings of a tilt are 84.4 min apart (sphere, earth rate off)."""
    cfg = FullModelConfig(misalignment_arcsec=(30, 0, 0), **OFF)
    kin = _kin()
    model = FullModel(cfg, np.eye(3), kin)
    dt = 5.0
    vel = []
    for _ in range(int(3 * 84.5 * 60 / dt)):
        model.propagate(dt, kin)
        vel.append(model.sens[3:5] @ model.signed)
    v = np.array(vel)[:, 0]
    idx = np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))
    cross = (idx + 1 - v[idx + 1] / (v[idx + 1] - v[idx])) * dt + dt
    period = 2.0 * np.mean(np.diff(cross))
    assert period / MINUTE == pytest.approx(84.4, abs=0.06)


def test_wgs84_schuler_periods_at_45_deg():
    """WGS-84 at 45 deg: both channels' Schuler periods are 84.4 min within 0.2 min."""
    model = FullModel(FullModelConfig(earth_rate=False), np.eye(3), _kin())
    for ws in (model.ws_e, model.ws_n):
        assert 2 * math.pi / ws / MINUTE == pytest.approx(84.4, abs=0.2)


def test_foucault_and_earth_rate_modes():
    """Earth rate splits the Schuler frequency by the Foucault rate 2 Omega sin(lat).

    The characteristic equation of the horizontal channels is
    ``(s^2 + W^2) ((s^2 + ws^2)^2 + 4 s^2 W^2 sin^2 lat) = 0``.
    """
    kin = _kin(0.3)
    model = FullModel(FullModelConfig(latitude_deg=45.0, earth_model='sphere'), np.eye(3), kin)
    idx = [0, 1, 3, 4, 6, 7, 8]
    eig = np.linalg.eigvals(model.system_matrix(kin)[np.ix_(idx, idx)])
    freqs = np.sort(np.abs(eig.imag))
    w_u = OMEGA_IE * math.sin(45 * DEG)
    centre = math.sqrt(WS ** 2 + w_u ** 2)
    np.testing.assert_allclose(freqs[1:], [OMEGA_IE, OMEGA_IE, centre - w_u, centre - w_u,
                                           centre + w_u, centre + w_u], rtol=1e-9)
    assert abs(freqs[0]) < 1e-12


def test_accel_bias_peak_is_2b_over_ws2():
    """A level accelerometer bias b peaks at 2 b / ws^2 at the Schuler half-period."""
    b = 100 * MICRO_G
    cfg = FullModelConfig(accel_bias_ug=(100, 0, 0), **OFF)
    kin = _kin(0.5 * math.pi)         # sensor x = body forward = east
    model = FullModel(cfg, np.eye(3), kin)
    model.propagate(math.pi / WS, kin)
    np.testing.assert_allclose(model.position_error(), [2 * b / WS ** 2, 0.0], atol=1e-6)
    assert model.position_covariance()[0, 0] == pytest.approx((2 * b / WS ** 2) ** 2, rel=1e-9)


def test_north_gyro_bias_growth():
    """North gyro bias: east error R eps (t - sin ws t / ws), long term R eps cos^2(lat) t."""
    eps = 0.01 * DPH
    kin = _kin(0.0)                   # sensor x = forward = north
    model = FullModel(FullModelConfig(gyro_bias_dph=(0.01, 0, 0), **OFF), np.eye(3), kin)
    for t in (3600.0, 7200.0):
        model.propagate(3600.0, kin)
        assert model.position_error()[0] == pytest.approx(R0 * eps * (t - math.sin(WS * t) / WS),
                                                          rel=1e-6)
    cfg = FullModelConfig(gyro_bias_dph=(0.01, 0, 0), latitude_deg=45.0, earth_model='sphere')
    model = FullModel(cfg, np.eye(3), kin)
    times, east = [], []
    for i in range(30 * 24):
        model.propagate(3600.0, kin)
        times.append((i + 1) * 3600.0)
        east.append(model.position_error()[0])
    slope = np.polyfit(times, east, 1)[0]
    assert slope == pytest.approx(R0 * eps * math.cos(45 * DEG) ** 2, rel=0.02)


def _noise_variance(times, **cfg):
    model = FullModel(FullModelConfig(**cfg, **OFF), np.eye(3), _kin())
    out, t_prev = [], 0.0
    for t in times:
        model.propagate(t - t_prev, _kin())
        t_prev = t
        out.append(model.position_covariance()[0, 0])
    return np.array(out)


def test_angle_random_walk_closed_form_and_slopes():
    """ARW N: var_E = R^2 N^2 (1.5 t - 2 sin(ws t)/ws + sin(2 ws t)/(4 ws)).

    Log-log slope 2.5 for t << Schuler and 0.5 on the long-term asymptote
    (not 1.5: that is rate random walk, or VRW before the Schuler period).
    """
    n = 0.01 * DEG_PER_SQRT_H
    t = np.geomspace(10.0, 400 * HOUR, 40)
    var = _noise_variance(t, angle_random_walk_deg_per_sqrt_h=0.01)
    closed = R0 ** 2 * n ** 2 * (1.5 * t - 2 * np.sin(WS * t) / WS + np.sin(2 * WS * t) / (4 * WS))
    np.testing.assert_allclose(var, closed, rtol=1e-5)
    short = t < 60
    assert np.polyfit(np.log(t[short]), 0.5 * np.log(var[short]), 1)[0] == pytest.approx(
        2.5, abs=0.02)
    long = t > 50 * HOUR
    assert np.polyfit(np.log(t[long]), 0.5 * np.log(var[long]), 1)[0] == pytest.approx(
        0.5, abs=0.03)


def test_velocity_random_walk_closed_form_and_slope():
    """VRW N: var_E = N^2 / ws^2 (t / 2 - sin(2 ws t) / (4 ws)); slope 1.5 before Schuler."""
    n = 0.05 * MPS_PER_SQRT_H
    t = np.geomspace(10.0, 20 * HOUR, 30)
    var = _noise_variance(t, velocity_random_walk_mps_per_sqrt_h=0.05)
    closed = n ** 2 / WS ** 2 * (t / 2 - np.sin(2 * WS * t) / (4 * WS))
    np.testing.assert_allclose(var, closed, rtol=1e-5)
    short = t < 100
    assert np.polyfit(np.log(t[short]), 0.5 * np.log(var[short]), 1)[0] == pytest.approx(
        1.5, abs=0.02)


def test_rate_random_walk_slope():
    """Gyro bias random walk K: var_E -> R^2 K^2 t^3 / 3, slope 1.5 on the asymptote."""
    k = 0.01 * DPH / math.sqrt(HOUR)
    t = np.geomspace(50 * HOUR, 500 * HOUR, 12)
    var = _noise_variance(t, rate_random_walk_dph_per_sqrt_h=0.01)
    np.testing.assert_allclose(var, R0 ** 2 * k ** 2 * t ** 3 / 3, rtol=0.02)
    assert np.polyfit(np.log(t), 0.5 * np.log(var), 1)[0] == pytest.approx(1.5, abs=0.01)


def test_gauss_markov_matches_van_loan_expm():
    """One gyro Gauss-Markov step equals an independent Van Loan (scipy expm) of the same system."""
    cfg = FullModelConfig(gyro_bias_instability_dph=0.02, gyro_bias_correlation_time_s=300.0,
                          latitude_deg=30.0)
    kin = _kin(0.7, 20.0)
    model = FullModel(cfg, simplex_triad(), kin)
    a, q = model.noise_system(kin, model.system_matrix(kin))
    for dt in (10.0, 600.0, 3000.0):
        fresh = model.copy()
        fresh.propagate(dt, kin)
        phi, q_d = van_loan(a[0], q[0], dt, rate_bound=1.0 / 300.0)
        expected = phi @ model.noise_cov[0] @ phi.T + q_d
        scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
        scale[scale == 0] = 1.0
        assert np.abs((fresh.noise_cov[0] - expected) / scale).max() < 1e-6


def test_temperature_term_equals_bias():
    """A coefficient k per degC at 5 degC above calibration acts as a bias 5 k."""
    kin = _kin(0.5 * math.pi, temperature=25.0)
    temp = FullModel(FullModelConfig(accel_bias_temp_coeff_ug_per_degc=(10, 0, 0),
                                     calibration_temperature_c=20.0, **OFF), np.eye(3), kin)
    bias = FullModel(FullModelConfig(accel_bias_ug=(50, 0, 0), **OFF), np.eye(3), kin)
    temp.propagate(1800.0, kin)
    bias.propagate(1800.0, kin)
    np.testing.assert_allclose(temp.position_error(), bias.position_error(), rtol=1e-12)
    terms = temp.term_covariances()
    i = FULL_TERM_NAMES.index('accel_bias_temperature')
    np.testing.assert_allclose(terms[i], temp.position_covariance()[:2, :2], rtol=1e-12)


def test_self_alignment_cancels_accel_bias_until_a_turn():
    """Self-alignment: tilt = -bias/g cancels at the alignment heading; a turn exposes it."""
    cfg = dict(accel_bias_ug=(50, 50, 50), **OFF)
    kin = _kin(0.3, 20.0)
    self_al = FullModel(FullModelConfig(alignment_mode='self', **cfg), simplex_triad(), kin)
    optical = FullModel(FullModelConfig(alignment_mode='optical', **cfg), simplex_triad(), kin)
    for model in (self_al, optical):
        model.propagate(2400.0, kin)
    assert np.sqrt(np.trace(self_al.position_covariance())) < 1e-6
    assert np.sqrt(np.trace(optical.position_covariance())) > 500.0
    turned = _kin(0.3 + math.pi, 20.0)
    self_al.propagate(2400.0, turned)
    assert np.sqrt(np.trace(self_al.position_covariance())) > 500.0


# -- structure: exactness, budget sums, PSD, fixes -----------------------------------
FULL_CFG = dict(misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=100,
                gyro_bias_dph=0.01, gyro_scale_factor_ppm=100,
                angle_random_walk_deg_per_sqrt_h=0.005, velocity_random_walk_mps_per_sqrt_h=0.02,
                gyro_bias_instability_dph=0.005, gyro_bias_correlation_time_s=900,
                accel_bias_instability_ug=20, accel_bias_correlation_time_s=600,
                rate_random_walk_dph_per_sqrt_h=0.003, accel_bias_random_walk_ug_per_sqrt_h=5,
                accel_bias_temp_coeff_ug_per_degc=5, gyro_bias_temp_coeff_dph_per_degc=0.002,
                initial_position_sigma_m=5.0, latitude_deg=45.0)


def test_long_step_equals_many_short_steps():
    """One 600-s step equals 6000 steps of 0.1 s with the same kinematics."""
    kin = _kin(1.0, 30.0, temperature=23.0)
    one = FullModel(FullModelConfig(**FULL_CFG, vertical_mode='baro_aided'), simplex_triad(), kin)
    many = one.copy()
    one.propagate(600.0, kin)
    for _ in range(6000):
        many.propagate(0.1, kin)
    np.testing.assert_allclose(many.nav_covariance(), one.nav_covariance(), rtol=1e-7,
                               atol=1e-12 * np.abs(one.nav_covariance()).max())


def test_terms_sum_and_psd_over_24_h():
    """24 h (20 min at 100 Hz with turns, then exact long steps): parts sum, PSD, symmetric."""
    model = FullModel(FullModelConfig(**FULL_CFG, vertical_mode='baro_aided'), simplex_triad(),
                      _kin())
    for i in range(120000):
        if i % 100 == 0:
            heading = 0.3 * math.sin(i / 3000.0)
            omega = np.array([0.0, 0.0, -0.3 / 3000.0 * 100 * math.cos(i / 3000.0)])
            kin = _kin(heading, 25.0 + 5.0 * math.sin(i / 7000.0), omega=omega,
                       temperature=20.0 + i / 12000.0)
        model.propagate(0.01, kin)
    _check_budget(model)
    kin = _kin(0.4, 25.0, temperature=30.0)
    for _ in range(23 * 6):
        model.propagate(600.0, kin)
        _check_budget(model)


def _check_budget(model):
    p = model.nav_covariance()
    np.testing.assert_allclose(p, p.T, rtol=0, atol=1e-12 * np.abs(p).max())
    scale = np.sqrt(np.diag(p))
    scale[scale == 0] = 1.0
    corr = p / np.outer(scale, scale)
    assert np.linalg.eigvalsh(corr).min() > -1e-9
    np.testing.assert_allclose(model.term_covariances().sum(axis=0),
                               model.position_covariance()[:2, :2], rtol=1e-12)
    # the read-out's shortcuts: the traces themselves (same sums, same order), one nav covariance
    variances = model.term_variances()
    assert np.array_equal(variances, np.trace(model.term_covariances(), axis1=1, axis2=2))
    np.testing.assert_allclose(variances.sum(), np.trace(model.position_covariance()[:2, :2]),
                               rtol=1e-12)
    cov_pos, cov_att = model.covariances()
    assert np.array_equal(cov_pos, model.position_covariance())
    assert np.array_equal(cov_att, model.attitude_covariance())


def test_fix_is_a_joseph_update():
    """After a fix, position = P - P (P + R)^-1 P; parts still sum; velocity and tilt survive."""
    cfg = FullModelConfig(**FULL_CFG)
    kin = _kin(0.2, 40.0, temperature=25.0)
    model = FullModel(cfg, simplex_triad(), kin)
    model.propagate(3600.0, kin)
    before = model.nav_covariance()
    r = np.diag([25.0, 16.0, 100.0])
    model.reset_position(r, mode='filter')
    after = model.nav_covariance()
    pp, rr = before[:2, :2], r[:2, :2]
    np.testing.assert_allclose(after[:2, :2], pp - pp @ np.linalg.solve(pp + rr, pp), rtol=1e-6,
                               atol=1e-6 * np.abs(rr).max())
    k = before[:, :2] @ np.linalg.inv(pp + rr)
    np.testing.assert_allclose(after[3:, 3:], (before - k @ before[:2, :])[3:, 3:], rtol=1e-6,
                               atol=1e-9 * np.abs(before[3:, 3:]).max())
    assert np.all(np.diag(after)[[3, 4, 6, 7, 8]] > 0.3 * np.diag(before)[[3, 4, 6, 7, 8]])
    np.testing.assert_allclose(model.term_covariances().sum(axis=0), after[:2, :2], rtol=1e-12)
    fix = model.term_covariances()[FULL_TERM_NAMES.index('position_update')]
    assert np.trace(fix) < np.trace(rr)


def test_reset_overwrites_position_and_keeps_the_rest():
    """Reset: position = R, uncorrelated; velocity, tilt and their correlations unchanged."""
    cfg = FullModelConfig(**FULL_CFG, vertical_mode='baro_aided')
    kin = _kin(0.2, 40.0, temperature=25.0)
    model = FullModel(cfg, simplex_triad(), kin)
    model.propagate(3600.0, kin)
    before = model.nav_covariance()
    r = np.diag([25.0, 16.0, 100.0])
    model.reset_position(r)
    after = model.nav_covariance()
    np.testing.assert_allclose(after[:3, :3], r, rtol=1e-12)
    assert np.all(after[:3, 3:] == 0.0)
    np.testing.assert_allclose(after[3:, 3:], before[3:, 3:], rtol=1e-12)
    np.testing.assert_allclose(model.term_covariances().sum(axis=0), after[:2, :2], rtol=1e-12)
    with pytest.raises(ConfigError, match='fix.mode'):
        model.reset_position(r, mode='snap')


@pytest.mark.parametrize('mode', ['reset', 'filter'])
def test_error_regrows_faster_after_fix_than_after_fresh_alignment(mode):
    """Velocity and tilt errors survive a fix: regrowth beats a fresh alignment's."""
    cfg = FullModelConfig(**{**FULL_CFG, 'initial_position_sigma_m': 0.0})
    kin = _kin(0.2, 40.0)
    fixed = FullModel(cfg, simplex_triad(), kin)
    fixed.propagate(2 * 3600.0, kin)
    r = np.diag([25.0, 25.0, 25.0])
    fixed.reset_position(r, mode=mode)
    fresh = FullModel(FullModelConfig(**{**FULL_CFG, 'initial_position_sigma_m': 5.0}),
                      simplex_triad(), kin)
    for model in (fixed, fresh):
        assert np.trace(model.position_covariance()) <= 50.0 * 1.01
    for model in (fixed, fresh):
        model.propagate(900.0, kin)
    assert np.trace(fixed.position_covariance()) > 2.0 * np.trace(fresh.position_covariance())


def test_reset_regrows_faster_than_filter():
    """A reset navigator keeps all its velocity error; a filter estimates part of it."""
    kin = _kin(0.2, 40.0)
    models = {}
    for mode in ('reset', 'filter'):
        model = FullModel(FullModelConfig(**FULL_CFG), simplex_triad(), kin)
        model.propagate(1800.0, kin)
        model.reset_position(np.eye(3) * 25.0, mode=mode)
        model.propagate(300.0, kin)
        models[mode] = np.trace(model.position_covariance())
    assert models['reset'] > 1.5 * models['filter']


def test_initial_velocity_closed_form_and_its_own_term():
    """Schuler loop (OFF): a level dv at alignment gives dv sin(ws t) / ws; its own term.

    The terms still add up to the total. A reset zeroes the position
    ``p0 = dv sin(ws t0) / ws`` and leaves the velocity ``v0 = dv cos(ws t0)``
    and the tilt the loop built, ``phi = p0 / R``, which keeps pulling: ``p(t0
    + tau) = p0 (cos(ws tau) - 1) + v0 sin(ws tau) / ws``. A realign applies
    dv again.
    """
    dv = np.array([0.3, -0.2])
    kin = _kin(0.7, 0.0)
    model = FullModel(FullModelConfig(initial_velocity_mps=(0.3, -0.2, 0.0), **OFF),
                      simplex_triad(), kin)
    t = 25 * MINUTE
    model.propagate(t, kin)
    np.testing.assert_allclose(model.position_error(), dv * math.sin(WS * t) / WS, rtol=1e-6)
    terms = dict(zip(FULL_TERM_NAMES, model.term_covariances()))
    np.testing.assert_allclose(terms['initial_velocity'],
                               np.diag(dv ** 2) * (math.sin(WS * t) / WS) ** 2, rtol=1e-6)
    assert sum(np.trace(c) for n, c in terms.items() if n != 'initial_velocity') == 0.0
    _check_budget(model)
    model.reset_position(np.zeros((3, 3)))
    tau = 10 * MINUTE
    model.propagate(tau, kin)
    p0, v0 = dv * math.sin(WS * t) / WS, dv * math.cos(WS * t)
    np.testing.assert_allclose(model.position_error(), p0 * (math.cos(WS * tau) - 1.0)
                               + v0 * math.sin(WS * tau) / WS, rtol=1e-6)
    model.realign(kin)
    model.propagate(tau, kin)
    np.testing.assert_allclose(model.position_error(), dv * math.sin(WS * tau) / WS, rtol=1e-6)


def test_filter_fix_updates_the_initial_velocity_term():
    """fix.mode filter: the position fix observes the velocity error; its term shrinks."""
    kin = _kin(0.2, 40.0)
    model = FullModel(FullModelConfig(initial_velocity_mps=0.5, accel_bias_ug=50,
                                      latitude_deg=45.0), simplex_triad(), kin)
    model.propagate(300.0, kin)
    k = FULL_TERM_NAMES.index('initial_velocity')
    before = model.term_nav_covariances()[k, 3:5, 3:5]
    model.reset_position(np.eye(3) * 0.01, mode='filter')
    after = model.term_nav_covariances()[k, 3:5, 3:5]
    assert np.trace(after) < 0.5 * np.trace(before)
    total = model.position_covariance()[:2, :2]
    np.testing.assert_allclose(model.term_covariances().sum(axis=0), total, rtol=1e-12,
                               atol=1e-12 * np.trace(total))


def test_vertical_modes():
    """'ignore' reports 0 vertical variance; 'baro_aided' stays bounded near the baro sigma."""
    kin = _kin(0.2, 20.0)
    cfg = dict(FULL_CFG)
    ignore = FullModel(FullModelConfig(**cfg), simplex_triad(), kin)
    baro = FullModel(FullModelConfig(**cfg, vertical_mode='baro_aided', baro_sigma_m=3.0),
                     simplex_triad(), kin)
    var = []
    for _ in range(24):
        ignore.propagate(3600.0, kin)
        baro.propagate(3600.0, kin)
        var.append(baro.position_covariance()[2, 2])
    assert ignore.position_covariance()[2, 2] == 0.0
    assert np.all(np.sqrt(var) < 10.0)
    assert np.sqrt(var[-1]) > 2.0


def test_copy_is_independent():
    """A copy propagates without touching the original."""
    kin = _kin(0.2, 20.0)
    model = FullModel(FullModelConfig(**FULL_CFG), simplex_triad(), kin)
    before = model.nav_covariance().copy()
    other = model.copy()
    other.propagate(600.0, kin)
    other.set_position(10 * DEG, 100.0)
    other.reset_position(np.eye(3))
    np.testing.assert_array_equal(model.nav_covariance(), before)


@pytest.mark.parametrize('params,key', [
    ({'gyro_bias_dph': (1, 2)}, 'gyro_bias_dph'),
    ({'angle_random_walk_deg_per_sqrt_h': -1}, 'angle_random_walk_deg_per_sqrt_h'),
    ({'vertical_mode': 'free'}, 'vertical_mode'),
    ({'latitude_deg': 95}, 'latitude_deg'),
    ({'gyro_bias_correlation_time_s': 0}, 'gyro_bias_correlation_time_s'),
    ({'earth_rate': 'yes'}, 'earth_rate'),
    ({'no_such_key': 1}, 'no_such_key'),
])
def test_config_errors_name_the_key(params, key):
    """Bad parameters raise ConfigError naming the key."""
    with pytest.raises(ConfigError, match=key):
        FullModelConfig.from_params(params)


def test_units_of_report_values():
    """The report's test values convert as documented (arcsec, ug, ppm, deg/h, per degF)."""
    cfg = FullModelConfig(misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=60,
                          gyro_bias_dph=0.01, accel_bias_temp_coeff_ug_per_degc=10.0 * 1.8)
    si = cfg.constants_si()
    np.testing.assert_allclose(si[[0, 3, 6, 9]], [30 * ARCSEC, 50 * MICRO_G, 60 * PPM,
                                                  0.01 * DPH])
    # 1.0e-5 g/degF is 1.8e-5 g/degC
    assert si[15] == pytest.approx(1.0e-5 * G0 * 1.8)


# -- the 24-h loop against the strapdown mechanisation, every switch combination ----
SWITCHES = [dict(earth_rate=e, coriolis=c, transport_rate=t)
            for e in (True, False) for c in (True, False) for t in (True, False)]


@functools.lru_cache(maxsize=None)
def _stationary_gyro_truth(earth_rate, coriolis):
    """24 h at rest at 45 deg, one run per gyro axis (0.01 deg/h), in a matching world.

    The world and mechanisation have the model's earth-rate and Coriolis
    switches (a non-rotating earth; a navigator without Coriolis correction);
    at rest the transport rate is zero, so one world serves both of its values.
    """
    mech = Mechanisation(earth_rate=earth_rate, coriolis=coriolis)
    traj = generate_trajectory([Leg(24 * HOUR)], dt_s=60.0, lat_deg=45.0, heading_deg=0.0,
                               mech=mech)
    rng = np.random.default_rng(7)
    errors = dataclasses.replace(sample_imu_errors(FullModelConfig(), 3, rng),
                                 gyro_bias=np.eye(3) * 0.01 * DPH)
    result = run_monte_carlo(traj, np.eye(3), errors, rng, mech=mech,
                             output_steps=range(0, 1441, 60))
    return traj, result.pos_err[:, 1:, :2]


def _stationary_gyro_model(traj, switches, cls=FullModel, **mutation):
    out = np.zeros((3, 24, 2))
    kin = _mc_kin(traj, 0)
    for axis in range(3):
        bias = [0.0, 0.0, 0.0]
        bias[axis] = 0.01
        model = cls(FullModelConfig(gyro_bias_dph=bias, latitude_deg=45.0, **switches),
                    np.eye(3), kin, **mutation)
        for hour in range(24):
            model.propagate(HOUR, kin)
            out[axis, hour] = model.position_error()
    return out


def _worst_axis_error(model, truth):
    """Largest deviation over the 24 h relative to the largest error (at least 1 m), per axis."""
    dev = np.linalg.norm(model - truth, axis=2).max(axis=1)
    return dev / np.maximum(np.linalg.norm(truth, axis=2).max(axis=1), 1.0)


@pytest.mark.parametrize('switches', SWITCHES, ids=lambda s: '-'.join(
    f"{k.split('_')[0]}{int(v)}" for k, v in s.items()))
def test_stationary_24h_gyro_bias_matches_strapdown(switches):
    """Each gyro-bias axis within 1 % of the strapdown mechanisation over 24 h at 45 deg."""
    traj, truth = _stationary_gyro_truth(switches['earth_rate'], switches['coriolis'])
    rel = _worst_axis_error(_stationary_gyro_model(traj, switches), truth)
    assert np.all(rel < 0.01), rel


def test_stationary_24h_without_vertical_transport_term_fails():
    """Mutation: without dv_E tan(lat) / R in the up tilt (the old transport-rate-off rows)."""
    switches = dict(earth_rate=True, coriolis=True, transport_rate=False)
    traj, truth = _stationary_gyro_truth(True, True)
    rel = _worst_axis_error(_stationary_gyro_model(traj, switches, Mutant, drop=[(8, 3)]),
                            truth)
    assert rel.max() > 0.5, rel
