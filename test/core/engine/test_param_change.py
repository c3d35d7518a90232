# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A change of the error model never lowers the budget (issue 24, case 4).

Independent truth: two twin engines on the same inputs, one untouched (the
old parameters throughout) and one built with the new parameters from the
start. After the change, at every tick for 20 simulated minutes (a fix
included), the published radius is at least both twins' and the time to
update no later than either's.
"""

import math

import numpy as np
import pytest

from navprop_ros.core.engine.budget import BudgetEngine, MAX_SHADOWS
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.pipeline.params import engine_config, validate

pytestmark = pytest.mark.colcon
RTOL = 1e-9
CHANGE_S = 40.0


def _engine(params):
    return BudgetEngine(engine_config(validate(params)))


def _changed(old, params, *, same_model=False):
    """Return the engine that replaces ``old`` after a change to ``params`` (as the node)."""
    new = _engine(params)
    how = new.carry_over(old, same_model=same_model)
    return new, how


def _feed(engine, t):
    """Heading, speed and IMU at ``t`` s (turns at 300 s and 700 s); return the snapshots."""
    heading = 50.0 if t < 300.0 else (140.0 if t < 700.0 else 95.0)
    yaw = math.radians(90.0 - heading) / 2.0
    snaps = list(engine.on_heading(t, heading * DEG).snapshots)
    snaps += engine.on_speed(t, 80.0 * KNOT).snapshots
    snaps += engine.on_imu(t, quaternion=(0.0, 0.0, math.sin(yaw), math.cos(yaw)),
                           omega=(0.0, 0.0, 1e-4), force=(0.1, -0.05, 9.80665)).snapshots
    return snaps


def _run(old, new, end_s=1200.0):
    """Change ``old`` -> ``new`` parameters at 40 s; return (how, snapshots of the 3 engines)."""
    engine, untouched, fresh = _engine(old), _engine(old), _engine({**old, **new})
    out = ([], [], [])
    how = None
    for k in range(int(end_s) + 1):
        t = float(k)
        if t == CHANGE_S:
            engine, how = _changed(engine, {**old, **new})
        for e, snaps in zip((engine, untouched, fresh), out):
            snaps += _feed(e, t)
            if t == 600.0:
                e.on_fix(t, np.eye(3) * 4.0)
    return how, out


CASES = {
    'mounting by 1e-6 deg': ({}, {'imu.mounting_rpy_deg': [0.0, 0.0, 1e-6]}),
    'gyro bias x10': ({}, {'sources.gyro_bias_dph': [0.1, 0.1, 0.1]}),
    'gyro bias /10': ({}, {'sources.gyro_bias_dph': [0.001, 0.001, 0.001]}),
    'full to report': ({}, {'model': 'report'}),
    'report to full': ({'model': 'report'}, {'model': 'full'}),
    # the ellipses cross: the old model is wider along one axis, the new along the other
    'gyro bias x to y': ({'sources.gyro_bias_dph': [0.05, 0.001, 0.01]},
                         {'sources.gyro_bias_dph': [0.001, 0.05, 0.01]}),
}


def _excess(big, small):
    """Return the smallest eigenvalue of ``big - small`` over the largest of ``big``."""
    return np.linalg.eigvalsh(big - small)[0] / np.linalg.eigvalsh(big)[-1]


@pytest.mark.parametrize('name', sorted(CASES))
def test_after_a_change_the_budget_is_at_least_both_twins(name):
    """Radius >= the untouched twin's and the new-from-start twin's; time to update <= both."""
    old, new = CASES[name]
    how, (changed, untouched, fresh) = _run(old, new)
    assert how.startswith('re-propagated from the alignment with the new parameters')
    assert 'the old model runs beside it' in how
    after = [k for k, s in enumerate(changed) if s.stamp_s > CHANGE_S]
    assert len(after) >= 1150 and len(changed) == len(untouched) == len(fresh)
    for k in after:
        mine, a, b = changed[k], untouched[k], fresh[k]
        assert mine.stamp_s == a.stamp_s == b.stamp_s
        assert mine.radius_m >= max(a.radius_m, b.radius_m) * (1 - RTOL), (name, mine.stamp_s)
        assert mine.bound_m >= max(a.bound_m, b.bound_m) * (1 - RTOL), (name, mine.stamp_s)
        assert mine.time_to_update_s <= min(a.time_to_update_s, b.time_to_update_s) \
            * (1 + RTOL), (name, mine.stamp_s)
        assert mine.update_needed >= (a.update_needed or b.update_needed)
        assert mine.elapsed_s == a.elapsed_s
        # the covariance holds both twins' in every direction, not only in its radius
        assert min(_excess(mine.cov_pos, a.cov_pos), _excess(mine.cov_pos, b.cov_pos)) > -RTOL
        assert min(_excess(mine.cov_att, a.cov_att), _excess(mine.cov_att, b.cov_att)) > -RTOL
    # nothing is invented: the larger twin's when one holds the other, else at most the sum
    a, b, mine = untouched[-1], fresh[-1], changed[-1]
    if max(_excess(a.cov_pos, b.cov_pos), _excess(b.cov_pos, a.cov_pos)) > -RTOL:
        assert mine.radius_m == pytest.approx(max(a.radius_m, b.radius_m), rel=1e-6)
    else:
        assert name == 'gyro bias x to y'  # the one case whose ellipses cross
        assert mine.radius_m > max(a.radius_m, b.radius_m) * (1 + 1e-3)
        assert np.trace(mine.cov_pos) <= np.trace(a.cov_pos) + np.trace(b.cov_pos)


def _to_change(params, end_s=120.0):
    engine = _engine(params)
    for k in range(int(end_s) + 1):
        _feed(engine, float(k))
    return engine


def test_without_the_history_a_change_is_refused_beforehand():
    """Past the steps kept since the alignment the engine says why it cannot take a change."""
    engine = _to_change({})
    assert engine.model_change_refusal(False) is None
    engine.history.max_steps = 200  # injected: the history forgets the alignment sooner
    for k in range(121, 160):
        _feed(engine, float(k))
    assert not engine.history.reaches_alignment
    reason = engine.model_change_refusal(False)
    assert 'history since the alignment' in reason and '~/realign' in reason
    engine.realign()
    for k in range(160, 165):
        _feed(engine, float(k))
    assert engine.model_change_refusal(False) is None


def test_report_coefficients_without_the_history_are_rescaled_exactly():
    """Only report coefficients: taken without the history, equal to the new-from-start twin."""
    new = {'model': 'report', 'sources.gyro_bias_dph': [0.1, 0.1, 0.1]}
    engine = _to_change({'model': 'report'})
    engine.history.max_steps = 200
    for k in range(121, 300):
        _feed(engine, float(k))
    assert engine.model_change_refusal(True) is None
    engine, how = _changed(engine, new)
    assert how.startswith('re-propagated from the last alignment or fix with the new coeff')
    fresh = _to_change(new, end_s=299.0)
    np.testing.assert_allclose(engine.model.position_covariance(),
                               fresh.model.position_covariance(), rtol=1e-12)


def test_older_models_run_until_the_next_alignment_and_are_bounded():
    """Each change adds the old model beside; MAX_SHADOWS of them, then refused; realign drops."""
    engine = _to_change({})
    for n in range(1, MAX_SHADOWS + 1):
        engine, how = _changed(engine, {'sources.gyro_bias_dph': [0.01 * n] * 3})
        assert len(engine.shadows) == n
        assert ('models run beside' in how) == (n > 1)
    assert 'call ~/realign first' in engine.model_change_refusal(False)
    kept, _ = _changed(engine, {'alert.threshold_m': 100.0}, same_model=True)
    assert len(kept.shadows) == MAX_SHADOWS  # a change that keeps the model keeps them
    kept.realign()
    _feed(kept, 121.0)
    assert kept.shadows == [] and kept.model_change_refusal(False) is None


def test_the_monitor_prior_is_the_published_covariance_while_shadows_run():
    """A fix after the crossing change: its prior holds both models' (what was published)."""
    old, new = CASES['gyro bias x to y']
    engine, untouched, fresh = _engine(old), _engine(old), _engine({**old, **new})
    for k in range(301):
        if k == CHANGE_S:
            engine, _ = _changed(engine, {**old, **new})
        for e in (engine, untouched, fresh):
            _feed(e, float(k))
    for e in (engine, untouched, fresh):
        e.on_fix(300.0, np.eye(3) * 4.0)
    stamp, prior = engine.fix_prior
    assert stamp == 300.0
    for twin in (untouched, fresh):
        assert _excess(prior, twin.fix_prior[1]) > -RTOL
    # the crossing: the prior is above each twin's in some direction (not one of them)
    assert min(np.abs(prior - t.fix_prior[1]).max() / np.abs(prior).max()
               for t in (untouched, fresh)) > 1e-3
