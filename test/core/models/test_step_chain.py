# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Many steps at once (core/step_chain.py) and the full model's lazy propagation.

The truth: scipy's matrix exponential (Van Loan) for one step, the
sequential update for a chain, and the full model applying each step as it
is taken (a read after every step) for the lazy model.
"""

import math

import numpy as np
import pytest

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.models.full_model import FullModel, FullModelConfig, FullPhysics
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.models.step_chain import compose, discretise
from navprop_ros.core.models.stochastic import phi_and_integral, taylor_terms, van_loan

#: rounding over a few hundred steps of 9- and 12-state products (measured ~3e-14)
RTOL_CHAIN = 1e-11


def _psd(rng, n, count):
    """Return ``count`` random PSD matrices (n, n) side by side, (n, count n)."""
    blocks = []
    for _ in range(count):
        g = rng.standard_normal((n, n))
        blocks.append(g @ g.T)
    return np.concatenate(blocks, axis=1)


@pytest.mark.parametrize('x', [1e-4, 0.05, 0.5])
def test_discretise_matches_van_loan(x):
    """Phi, Psi and every Q_d of each step equal scipy's expm (Van Loan) to rounding."""
    rng = np.random.default_rng(7)
    m, n = 5, 9
    a = rng.standard_normal((m, n, n))
    dt = rng.uniform(0.05, 0.2, m)
    # scale each system so that ||A dt||_inf is at most x, the largest the caller allows
    norms = np.abs(a).sum(axis=-1).max(axis=-1)
    a *= (x / (norms * dt))[:, None, None]
    q = np.stack([_psd(rng, n, 2) for _ in range(m)])
    phi, psi, q_d = discretise(a, q, dt, taylor_terms(x))
    for k in range(m):
        want_phi, want_psi = phi_and_integral(a[k], float(dt[k]))
        np.testing.assert_allclose(phi[k], want_phi, rtol=0, atol=1e-14)
        np.testing.assert_allclose(psi[k], want_psi, rtol=0, atol=1e-14 * dt[k])
        for j in range(2):
            block = q[k][:, j * n:(j + 1) * n]
            _, want_q = van_loan(a[k], block, float(dt[k]))
            got = q_d[k][:, j * n:(j + 1) * n]
            np.testing.assert_allclose(got, want_q, rtol=0, atol=1e-13 * np.abs(want_q).max())
            assert np.array_equal(got, got.T)


def _sequential(rows, n, n_cov):
    """Apply the step rows (after the state row) one by one: the truth for compose."""
    width = rows.shape[-1]
    start = width - n * n_cov
    gain = rows[0][:, n:start].copy()
    covs = [rows[0][:, start + j * n:start + (j + 1) * n].copy() for j in range(n_cov)]
    for row in rows[1:]:
        phi = row[:, :n]
        gain = phi @ gain + row[:, n:start]
        covs = [phi @ c @ phi.T + row[:, start + j * n:start + (j + 1) * n]
                for j, c in enumerate(covs)]
    return gain, covs


@pytest.mark.parametrize('m', [1, 2, 3, 7, 16, 17])
def test_compose_equals_the_sequential_update(m):
    """A state row and m steps composed by the tree give the state after every step in turn."""
    rng = np.random.default_rng(m)
    n, g, n_cov = 9, 24, 2
    rows = np.zeros((m + 1, n, n + g + n * n_cov))
    rows[0, :, n:n + g] = rng.standard_normal((n, g))
    rows[0, :, n + g:] = _psd(rng, n, n_cov)
    for k in range(1, m + 1):
        rows[k, :, :n] = np.eye(n) + 0.05 * rng.standard_normal((n, n))
        rows[k, :, n:n + g] = 0.1 * rng.standard_normal((n, g))
        rows[k, :, n + g:] = 0.01 * _psd(rng, n, n_cov)
    want_gain, want_covs = _sequential(rows, n, n_cov)
    out = compose(rows.copy(), n, n_cov)
    np.testing.assert_allclose(out[:, n:n + g], want_gain, rtol=RTOL_CHAIN,
                               atol=RTOL_CHAIN * np.abs(want_gain).max())
    for j, want in enumerate(want_covs):
        got = out[:, n + g + j * n:n + g + (j + 1) * n]
        np.testing.assert_allclose(got, want, rtol=RTOL_CHAIN, atol=RTOL_CHAIN * np.abs(want).max())
        assert np.array_equal(got, got.T)


def test_compose_refuses_an_empty_chain():
    """No steps is an error, not a state."""
    with pytest.raises(ValueError, match='empty chain'):
        compose(np.zeros((0, 9, 18)), 9, 1)


# -- the full model ------------------------------------------------------------------
#: every source of the model on, the shaped ones and the baro loop included
ALL_SOURCES = dict(
    misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=60, gyro_bias_dph=0.01,
    gyro_scale_factor_ppm=50, accel_bias_temp_coeff_ug_per_degc=5,
    gyro_bias_temp_coeff_dph_per_degc=0.001, initial_velocity_mps=0.05,
    angle_random_walk_deg_per_sqrt_h=0.005, velocity_random_walk_mps_per_sqrt_h=0.02,
    gyro_bias_instability_dph=0.005, accel_bias_instability_ug=20,
    rate_random_walk_dph_per_sqrt_h=0.01, accel_bias_random_walk_ug_per_sqrt_h=1.0,
    initial_position_sigma_m=(5.0, 4.0, 2.0))


def _kinematics(n, seed=3):
    """Return n kinematics that change every step: a turn, rate, force and temperature."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        heading = 0.3 + 0.01 * i
        tilt = mat_lb_from_heading(0.0)
        mat = mat_lb_from_heading(heading) @ tilt
        out.append(Kinematics(
            heading_rad=heading, speed_mps=20.0 + i % 4, mat_lb=mat,
            omega_ib_b=np.array([1e-3, -2e-3, 0.1]) + 1e-3 * rng.standard_normal(3),
            f_ib_b=mat.T @ np.array([0.2, -0.1, 9.81]) + 0.05 * rng.standard_normal(3),
            temperature_c=None if i % 7 == 0 else 25.0 + 0.01 * i))
    return out


def _steps(n):
    """Return each step's length, s: 0.1 s, with a 600-s step (a jump) in the middle."""
    dt = [0.1 + 0.002 * (i % 5) for i in range(n)]
    dt[n // 2] = 600.0
    return dt


def _state(model):
    return (model.term_variances(), model.nav_covariance(), model.position_error())


def _assert_same_state(a, b):
    for got, want in zip(_state(a), _state(b)):
        np.testing.assert_allclose(got, want, rtol=RTOL_CHAIN, atol=RTOL_CHAIN * np.abs(want).max())


def _drive(model, kins, dts, read_every):
    for k, (dt, kin) in enumerate(zip(dts, kins), start=1):
        model.propagate(dt, kin)
        if k % read_every == 0:
            model.position_covariance()
        if k == len(kins) * 3 // 4:
            model.reset_position(np.diag([9.0, 9.0, 4.0]), mode='filter')


@pytest.mark.parametrize('vertical', ['ignore', 'baro_aided'])
@pytest.mark.parametrize('read_every', [3, 50, 10_000])
def test_lazy_model_equals_one_step_at_a_time(vertical, read_every):
    """Steps applied when read (several at once) give the state of one step at a time."""
    cfg = FullModelConfig(**ALL_SOURCES, latitude_deg=52.0, vertical_mode=vertical)
    kins, dts = _kinematics(300), _steps(300)
    one = FullModel(cfg, simplex_triad(), kins[0])
    lazy = FullModel(cfg, simplex_triad(), kins[0])
    _drive(one, kins, dts, 1)
    _drive(lazy, kins, dts, read_every)
    _assert_same_state(lazy, one)
    # the terms still add up to the total
    total = np.trace(lazy.position_covariance()[:2, :2])
    np.testing.assert_allclose(lazy.term_variances().sum(), total, rtol=1e-12)


def test_lazy_model_with_the_attitude_held():
    """Steps that share one attitude matrix (held heading and tilt) take the held path."""
    cfg = FullModelConfig(**ALL_SOURCES, latitude_deg=-33.0)
    mat = mat_lb_from_heading(1.1)
    rng = np.random.default_rng(11)
    kins = [Kinematics(heading_rad=1.1, speed_mps=12.0, mat_lb=mat,
                       omega_ib_b=1e-3 * rng.standard_normal(3),
                       f_ib_b=mat.T @ np.array([0.0, 0.0, 9.81]) + 0.02 * rng.standard_normal(3),
                       temperature_c=30.0) for _ in range(200)]
    one = FullModel(cfg, simplex_triad(), kins[0])
    lazy = FullModel(cfg, simplex_triad(), kins[0])
    _drive(one, kins, [0.1] * 200, 1)
    _drive(lazy, kins, [0.1] * 200, 64)
    _assert_same_state(lazy, one)


class _NoScaleFactor(FullPhysics):
    """A mutant whose batched matrices lack the scale-factor columns (a physical term)."""

    def batch_matrices(self, model, kins):
        f_nav, b, mat_ls = model.batch_matrices(kins)
        b = b.copy()
        b[:, :, 6:9] = 0.0
        b[:, :, 12:15] = 0.0
        return f_nav, b, mat_ls


class _NoForceCoupling(FullPhysics):
    """A mutant whose batched F lacks f x phi (the Schuler loop's coupling)."""

    def batch_matrices(self, model, kins):
        f_nav, b, mat_ls = model.batch_matrices(kins)
        f_nav = f_nav.copy()
        f_nav[:, 3:6, 6:9] = 0.0
        return f_nav, b, mat_ls


@pytest.mark.parametrize('mutant', [_NoScaleFactor, _NoForceCoupling])
def test_the_equality_fails_without_a_physical_term(mutant):
    """The comparison above catches a batched path that drops a term."""
    cfg = FullModelConfig(**ALL_SOURCES, latitude_deg=52.0)
    kins, dts = _kinematics(120), [0.1] * 120
    one = FullModel(cfg, simplex_triad(), kins[0])
    bad = FullModel(cfg, simplex_triad(), kins[0], physics=mutant())
    _drive(one, kins, dts, 1)
    _drive(bad, kins, dts, 40)
    with pytest.raises(AssertionError):
        _assert_same_state(bad, one)


def test_copy_keeps_the_steps_and_reads_nothing():
    """A copy takes the steps not yet applied with it and applies none of them."""
    cfg = FullModelConfig(**ALL_SOURCES, latitude_deg=10.0)
    kins = _kinematics(20)
    model = FullModel(cfg, simplex_triad(), kins[0])
    for kin in kins:
        model.propagate(0.1, kin)
    twin = model.copy()
    assert model.pending_steps == twin.pending_steps == 20   # nothing was applied
    twin.propagate(0.1, kins[0])
    _assert_same_state(twin.copy(), twin)
    model.propagate(0.1, kins[0])
    _assert_same_state(twin, model)


def test_set_position_applies_the_steps_at_the_old_linearisation():
    """Steps taken before a new latitude are propagated at the latitude they were taken at."""
    cfg = FullModelConfig(**ALL_SOURCES, latitude_deg=10.0)
    kins = _kinematics(40)
    read = FullModel(cfg, simplex_triad(), kins[0])
    lazy = FullModel(cfg, simplex_triad(), kins[0])
    for model, every in ((read, 1), (lazy, 10_000)):
        _drive(model, kins, [0.1] * 40, every)
        model.set_position(math.radians(60.0), 0.0)
        _drive(model, kins, [0.1] * 40, every)
    _assert_same_state(lazy, read)
