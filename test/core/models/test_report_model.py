# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The numerically propagated report model against the closed form."""

import math

import numpy as np
import pytest

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.models.report_closed_form import report_sensitivity
from navprop_ros.core.models.report_model import ReportModel
from navprop_ros.core.sensors.sources import REPORT_TEST_VALUES, SourceCoefficients
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import DEG, KNOT, MINUTE

pytestmark = pytest.mark.colcon
V80 = 80 * KNOT


def _kin(heading_deg, speed=V80):
    az = heading_deg * DEG
    return Kinematics(heading_rad=az, speed_mps=speed, mat_lb=mat_lb_from_heading(az))


def _run(profile, t_end, dt=1.0):
    model = ReportModel(REPORT_TEST_VALUES, simplex_triad(), _kin(profile(0.0)))
    t = 0.0
    while t < t_end - 1e-9:
        model.propagate(dt, _kin(profile(t)))
        t += dt
    return model


@pytest.mark.parametrize('heading', [5.0, 50.0, 230.0])
def test_constant_heading_matches_closed_form(heading):
    """Within 0.5 % (in fact ~1e-10) of Table 1 at 42 and 95 min, every term."""
    model = ReportModel(REPORT_TEST_VALUES, simplex_triad(), _kin(heading))
    elapsed = 0.0
    for minute in (42, 95):
        while elapsed < minute * MINUTE - 1e-9:
            model.propagate(10.0, _kin(heading))
            elapsed += 10.0
        ref = report_sensitivity(elapsed, heading * DEG, V80,
                                 mat_lb_from_heading(heading * DEG) @ simplex_triad())[0]
        got = model.position_sensitivity()[:, :12]
        scale = np.abs(ref).max(axis=0)
        np.testing.assert_allclose(got / scale, ref / scale, rtol=0, atol=5e-3)
        np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-9 * scale.max())


def test_step_size_does_not_matter_for_constant_inputs():
    """One 95-min step equals 5700 one-second steps (exact discretisation)."""
    one = ReportModel(REPORT_TEST_VALUES, simplex_triad(), _kin(50.0))
    one.propagate(95 * MINUTE, _kin(50.0))
    many = _run(lambda t: 50.0, 95 * MINUTE)
    np.testing.assert_allclose(one.position_covariance(), many.position_covariance(),
                               rtol=1e-6)


def test_turn_halfway_differs_from_both_constant_headings():
    """A 90-degree turn at 47.5 min gives a budget unlike either constant heading."""
    t_end = 95 * MINUTE
    turn = _run(lambda t: 5.0 if t < t_end / 2 else 95.0, t_end)
    first = _run(lambda t: 5.0, t_end)
    second = _run(lambda t: 95.0, t_end)
    err = turn.position_error()
    for other in (first, second):
        assert np.hypot(*(err - other.position_error())) > 0.05 * np.hypot(*err)
    # the bounded terms are unaffected in RSS by heading, the gyro term is not
    gyro = slice(9, 12)
    assert not np.allclose(turn.position_sensitivity()[:, gyro],
                           first.position_sensitivity()[:, gyro], rtol=0.05)


def test_fix_resets_position_and_carries_velocity_and_tilt():
    """After reset_position the covariance is the fix's; the tilt's loop carries on.

    A level misalignment is a fixed tilt ``theta`` driving the Schuler loop
    about ``c = g theta / ws^2``; a position reset at ``t0`` leaves the
    velocity ``v0``, so ``p(t0 + tau) = c (1 - cos ws tau) + v0 sin(ws tau) / ws``.
    """
    model = _run(lambda t: 50.0, 30 * MINUTE)
    v0 = model.sens[2:4, 0].copy()
    model.reset_position(np.eye(3) * 4.0)
    np.testing.assert_allclose(model.position_covariance()[:2, :2], np.eye(2) * 4.0)
    tau = 30 * MINUTE
    model.propagate(tau, _kin(50.0))
    ws = model.ws
    c = model.gravity * model.sens[4:6, 0] / ws ** 2
    expected = c * (1 - math.cos(ws * tau)) + v0 * math.sin(ws * tau) / ws
    np.testing.assert_allclose(model.position_sensitivity()[:, 0], expected, rtol=1e-9)
    terms = dict(zip(model.term_names, model.term_covariances()))
    assert np.trace(terms['misalignment_x']) > 0.0
    assert np.trace(terms['gyro_bias_x']) > 0.0
    total = sum(terms.values())
    np.testing.assert_allclose(total, model.position_covariance()[:2, :2], rtol=1e-12)
    assert np.array_equal(model.term_variances(),
                          np.trace(model.term_covariances(), axis1=1, axis2=2))
    assert all(np.array_equal(a, b) for a, b in zip(
        model.covariances(), (model.position_covariance(), model.attitude_covariance())))


def test_initial_velocity_is_a_free_schuler_oscillation():
    """A level velocity error dv at alignment: p = dv sin(ws t) / ws, its own term.

    Through a turn (the loop does not see the heading) and after a realign
    (dv again). ``ws`` is written out: sqrt(g / R), the report's sphere.
    """
    dv = np.array([0.3, -0.2])
    coeffs = SourceCoefficients.from_datasheet(initial_velocity_mps=(0.3, -0.2, 0.5))
    model = ReportModel(coeffs, simplex_triad(), _kin(50.0))
    ws = math.sqrt(9.80665 / 6378137.0)
    t = 0.0
    while t < 30 * MINUTE - 1e-9:
        model.propagate(10.0, _kin(50.0 if t < 10 * MINUTE else 140.0))
        t += 10.0
    np.testing.assert_allclose(model.position_error(), dv * math.sin(ws * t) / ws, rtol=1e-6)
    terms = dict(zip(model.term_names, model.term_covariances()))
    np.testing.assert_allclose(terms['initial_velocity'],
                               np.diag(dv ** 2) * (math.sin(ws * t) / ws) ** 2, rtol=1e-6)
    assert sum(np.trace(c) for n, c in terms.items() if n != 'initial_velocity') == 0.0
    np.testing.assert_allclose(sum(terms.values()), model.position_covariance()[:2, :2],
                               rtol=1e-12)
    tau = 15 * MINUTE
    model.realign(_kin(140.0))
    model.propagate(tau, _kin(140.0))
    np.testing.assert_allclose(model.position_error(), dv * math.sin(ws * tau) / ws, rtol=1e-6)


def test_report_model_refuses_filter_fixes():
    """fix.mode: filter needs the full model; the report model says so."""
    model = _run(lambda t: 50.0, 60.0)
    with pytest.raises(ConfigError, match='fix.mode.*model: full'):
        model.reset_position(np.eye(3), mode='filter')


def test_forecast_equals_propagation():
    """forecast_covariances at a horizon equals propagating a copy that far."""
    model = _run(lambda t: 50.0, 10 * MINUTE)
    kin = _kin(50.0)
    horizons = (60.0, 600.0, 3600.0)
    fc = model.forecast_covariances(kin, horizons)
    for h, cov in zip(horizons, fc):
        twin = model.copy()
        twin.propagate(h, kin)
        np.testing.assert_allclose(cov, twin.position_covariance()[:2, :2], rtol=1e-9)
