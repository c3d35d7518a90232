# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's Table 1 propagator against Table 2 and the report's claims."""

import numpy as np
import pytest

from navprop_ros.core.models.calibration import calibration_rows, parse_run
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.frames.earth import SCHULER_FREQUENCY, SCHULER_PERIOD
from navprop_ros.core.models.report_closed_form import report_position_error
from navprop_ros.core.sensors.sources import SourceCoefficients, TERM_NAMES
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import DEG, FOOT, KNOT, MINUTE

pytestmark = pytest.mark.colcon

V80 = 80 * KNOT


def _model(run):
    mat_ls = run.mat_ls(simplex_triad())
    return report_position_error(run.time_s, run.heading_rad, run.speed_mps,
                                 run.coefficients, mat_ls)


@pytest.mark.parametrize('row', calibration_rows(), ids=lambda r: r['run'])
def test_calibration_row_within_tolerance(row):
    """Each row is within max(15 ft, 1 % of RSS) of the report."""
    run = parse_run(row)
    breakdown = _model(run)
    dx, dy = breakdown.total[0] / FOOT
    rss = breakdown.rss[0] / FOOT
    ref_dx, ref_dy = float(row['report_dx_ft']), float(row['report_dy_ft'])
    ref_rss = float(row['report_rss_ft']) if row['report_rss_ft'] else np.hypot(ref_dx, ref_dy)
    tol = max(15.0, 0.01 * ref_rss)
    assert abs(dx - ref_dx) <= tol
    assert abs(dy - ref_dy) <= tol
    assert abs(rss - ref_rss) <= tol


def test_schuler_period_is_84_4_min():
    """2 pi / ws is 84.4 min."""
    assert SCHULER_PERIOD / MINUTE == pytest.approx(84.4, abs=0.06)


def _single(group, axis, value):
    vec = {g: np.zeros(3) for g in ('misalignment', 'accel_bias', 'accel_scale_factor',
                                    'gyro_bias')}
    vec[group][axis] = value
    return SourceCoefficients(**vec)


@pytest.mark.parametrize('group,value', [
    ('misalignment', 30 / 206264.8), ('accel_bias', 50e-6 * 9.80665)])
def test_bounded_terms_peak_at_42_min(group, value):
    """Misalignment and accelerometer-bias error peak at the Schuler half-period."""
    t = np.linspace(0, 84 * MINUTE, 8401)
    for axis in range(2 if group == 'misalignment' else 3):
        rss = report_position_error(t, 50 * DEG, V80, _single(group, axis, value),
                                    mat_lb_from_heading(50 * DEG) @ simplex_triad()).rss
        t_peak = t[np.argmax(rss)]
        assert t_peak / MINUTE == pytest.approx(SCHULER_PERIOD / 2 / MINUTE, abs=0.05)
        assert t_peak / MINUTE == pytest.approx(42.2, abs=0.3)


@pytest.mark.parametrize('term', TERM_NAMES)
def test_heading_reversal_flips_sign(term):
    """A 180-degree heading change flips the sign of every term's error."""
    group, axis = term.rsplit('_', 1)
    coeffs = _single(group, 'xyz'.index(axis), 1e-5)
    t = np.array([42 * MINUTE, 95 * MINUTE])
    for heading in (5, 50, 140, 230):
        a = report_position_error(t, heading * DEG, V80, coeffs,
                                  mat_lb_from_heading(heading * DEG) @ simplex_triad()).total
        b = report_position_error(t, (heading + 180) * DEG, V80, coeffs,
                                  mat_lb_from_heading((heading + 180) * DEG)
                                  @ simplex_triad()).total
        np.testing.assert_allclose(b, -a, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('group,axis', [('misalignment', 0), ('misalignment', 1),
                                        ('accel_bias', 0), ('accel_bias', 1),
                                        ('accel_bias', 2)])
def test_bounded_rss_independent_of_heading(group, axis):
    """RSS of misalignment and accelerometer bias does not depend on heading."""
    coeffs = _single(group, axis, 1e-4)
    rss = [report_position_error(42 * MINUTE, h * DEG, V80, coeffs,
                                 mat_lb_from_heading(h * DEG) @ simplex_triad()).rss[0]
           for h in (5, 50, 95, 140, 185, 230, 300)]
    np.testing.assert_allclose(rss, rss[0], rtol=1e-12)


def _gyro_rss(signs, heading_deg=5.0):
    coeffs = SourceCoefficients.from_datasheet(gyro_bias_dph=0.01 * np.asarray(signs))
    return report_position_error(95 * MINUTE, heading_deg * DEG, V80, coeffs,
                                 mat_lb_from_heading(heading_deg * DEG)
                                 @ simplex_triad()).rss[0] / FOOT


def _accel_rss(signs, heading_deg=5.0):
    coeffs = SourceCoefficients.from_datasheet(accel_bias_ug=50.0 * np.asarray(signs))
    return report_position_error(42 * MINUTE, heading_deg * DEG, V80, coeffs,
                                 mat_lb_from_heading(heading_deg * DEG)
                                 @ simplex_triad()).rss[0] / FOOT


def test_summary_one_gyro_about_4200_ft():
    """One gyro at 0.01 deg/h gives about 4200 ft average RSS at 95 min."""
    mean = np.mean([_gyro_rss(s, h) for s in np.eye(3) for h in (5, 95, 185, 275)])
    assert mean == pytest.approx(4200, rel=0.05)


def test_summary_three_equal_gyros():
    """Three equal gyro biases: about 400 ft; one of opposite sign: about 8500 ft."""
    assert _gyro_rss([1, 1, 1]) == pytest.approx(400, rel=0.15)
    for signs in ([1, 1, -1], [1, -1, 1], [-1, 1, 1]):
        assert _gyro_rss(signs) == pytest.approx(8500, rel=0.05)


def test_summary_three_equal_accelerometers():
    """Three equal accelerometer biases: about 3 % of one; one opposite: double."""
    single = np.mean([_accel_rss(s) for s in np.eye(3)])
    assert _accel_rss([1, 1, 1]) / single == pytest.approx(0.03, abs=0.015)
    for signs in ([1, 1, -1], [1, -1, 1], [-1, 1, 1]):
        assert _accel_rss(signs) / single == pytest.approx(2.0, rel=0.03)


def test_accel_bias_peak_is_2b_over_ws2():
    """A level-axis bias b peaks at 2 b / ws^2 (here along the level projection)."""
    coeffs = _single('accel_bias', 0, 1e-3)
    mat_ls = np.eye(3)
    peak = report_position_error(SCHULER_PERIOD / 2, 0.0, 0.0, coeffs, mat_ls).rss[0]
    assert peak == pytest.approx(2e-3 / SCHULER_FREQUENCY ** 2, rel=1e-12)


def test_vectorised_over_time_matches_scalar_calls():
    """An array of times gives the same numbers as one call per time."""
    coeffs = SourceCoefficients.from_datasheet(misalignment_arcsec=(30, 30, 30),
                                               accel_bias_ug=(50, -50, 50),
                                               gyro_bias_dph=(0.01, 0, -0.01))
    mat_ls = mat_lb_from_heading(1.0) @ simplex_triad()
    t = np.linspace(0, 7200, 13)
    many = report_position_error(t, 1.0, V80, coeffs, mat_ls).total
    one = np.array([report_position_error(x, 1.0, V80, coeffs, mat_ls).total[0] for x in t])
    np.testing.assert_allclose(many, one, rtol=1e-12)
