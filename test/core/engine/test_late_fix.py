# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Late fixes: applied at their stamp from the engine's history, or refused (issue 24, case 3).

Independent truth: a twin engine fed the same inputs that got the fix on
time (in stamp order). The late-fix engine's covariance, elapsed bound,
elapsed time and alert must be the twin's; a fix older than
``fix.max_age_s`` is refused and leaves the budget as it was.
"""

import math

import numpy as np
import pytest

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.pipeline.params import engine_config, validate

pytestmark = pytest.mark.colcon
FIX_COV = np.diag([4.0, 9.0, 16.0])


def _engine(**params):
    return BudgetEngine(engine_config(validate(params)))


def _heading_deg(t):
    """Return the heading: turns at 20 s and 45 s (away from the fix stamps used here)."""
    return 50.0 if t < 20.0 else (140.0 if t < 45.0 else 95.0)


def _drive(engine, start, end, rate_hz=10.0):
    """Feed heading, speed and IMU at ``rate_hz`` over [start, end]; return the snapshots."""
    snaps = []
    for k in range(int(round((end - start) * rate_hz)) + 1):
        t = start + k / rate_hz
        heading = _heading_deg(t)
        yaw = math.radians(90.0 - heading) / 2.0
        snaps += engine.on_heading(t, heading * DEG).snapshots
        snaps += engine.on_speed(t, 80.0 * KNOT).snapshots
        snaps += engine.on_imu(t, quaternion=(0.0, 0.0, math.sin(yaw), math.cos(yaw)),
                               omega=(0.0, 0.0, 0.0), force=(0.1, -0.05, 9.80665)).snapshots
    return snaps


def _pair(fix_at, now, **params):
    """Return (late engine, twin) at ``now`` s: the twin got a fix at ``fix_at`` on time."""
    late, twin = _engine(**params), _engine(**params)
    for engine in (late, twin):
        _drive(engine, 0.0, fix_at)
    twin.on_fix(fix_at, FIX_COV)
    for engine in (late, twin):
        _drive(engine, fix_at + 0.1, now)
    return late, twin


@pytest.mark.parametrize('mode', ['reset', 'filter'])
@pytest.mark.parametrize('fix_at', [30.0, 31.25, 36.0])
def test_a_late_fix_gives_the_budget_of_the_fix_on_time(mode, fix_at):
    """30 s, 28.75 s (inside a grid step) and 24 s late: the twin's budget, to 1e-9."""
    late, twin = _pair(fix_at, 60.0, **{'fix.mode': mode})
    before = late.model.position_covariance()
    result = late.on_fix(fix_at, FIX_COV)
    assert result.counts['fix.applied_at_stamp'] == 1 and result.counts['fix.late'] == 1
    np.testing.assert_allclose(late.model.position_covariance(),
                               twin.model.position_covariance(), rtol=1e-9, atol=1e-12)
    # the fix of 24-30 s ago took less off than one applied as if current (main: 4.9 m)
    as_if_current = _pair(60.0, 60.0, **{'fix.mode': mode})[1]
    horizontal = np.trace(late.model.position_covariance()[:2, :2])
    assert horizontal > 1.2 * np.trace(as_if_current.model.position_covariance()[:2, :2])
    assert not np.array_equal(late.model.position_covariance(), before)
    mine, theirs = _drive(late, 60.1, 120.0), _drive(twin, 60.1, 120.0)
    assert len(mine) == len(theirs) >= 59
    for a, b in zip(mine, theirs):
        assert a.elapsed_s == pytest.approx(b.elapsed_s, abs=1e-9)
        assert a.radius_m == pytest.approx(b.radius_m, rel=1e-9)
        assert a.bound_m == pytest.approx(b.bound_m, rel=1e-9)
        assert a.time_to_update_s == pytest.approx(b.time_to_update_s, rel=1e-6)
        assert a.update_needed == b.update_needed


def test_the_elapsed_bound_after_a_late_fix_is_the_hull_since_its_stamp():
    """The first tick after the late fix has the twin's bound and elapsed time (not 0 s)."""
    late, twin = _pair(30.0, 60.0)
    late.on_fix(30.0, FIX_COV)
    a, b = _drive(late, 60.1, 61.0)[0], _drive(twin, 60.1, 61.0)[0]
    assert a.elapsed_s == pytest.approx(31.0) == b.elapsed_s
    assert a.bound_m == pytest.approx(b.bound_m, rel=1e-9)
    assert a.bound_m >= a.radius_m


def test_a_late_fix_before_a_later_update_changes_only_what_followed():
    """A fix older than a later reset, arriving last: as if both came on time, in order.

    (A fix behind an accepted fix is refused by the order rule, time_backwards;
    ``~/reset`` clears that rule.)
    """
    late, twin = _engine(**{'fix.mode': 'filter'}), _engine(**{'fix.mode': 'filter'})
    for engine in (late, twin):
        _drive(engine, 0.0, 35.0)
    twin.on_fix(35.0, FIX_COV)
    for engine in (late, twin):
        _drive(engine, 35.1, 50.0)
        engine.reset()
        _drive(engine, 50.1, 60.0)
    result = late.on_fix(35.0, FIX_COV)
    assert result.counts['fix.applied_at_stamp'] == 1
    np.testing.assert_allclose(late.model.position_covariance(),
                               twin.model.position_covariance(), rtol=1e-9, atol=1e-12)
    a, b = _drive(late, 60.1, 61.0)[0], _drive(twin, 60.1, 61.0)[0]
    assert a.elapsed_s == pytest.approx(11.0) == b.elapsed_s
    assert a.bound_m == pytest.approx(b.bound_m, rel=1e-9)


@pytest.mark.parametrize('max_age_s, age_s', [(30.0, 300.0), (10.0, 12.0), (0.0, 0.5)])
def test_a_fix_older_than_max_age_is_refused_and_the_budget_kept(max_age_s, age_s):
    """Refused (fix.too_old, a reason naming fix.max_age_s); covariance and tick unchanged."""
    now = max(60.0, age_s + 30.0)
    engine, untouched = (_engine(**{'fix.max_age_s': max_age_s}) for _ in range(2))
    for e in (engine, untouched):
        _drive(e, 0.0, now)
    cov = engine.model.position_covariance()
    result = engine.on_fix(now - age_s, FIX_COV)
    assert result.rejected == {'fix.too_old': 1}
    assert 'fix.max_age_s' in engine.last_rejection.detail
    assert engine.counters['fix.accepted'] == 0
    np.testing.assert_array_equal(engine.model.position_covariance(), cov)
    a, b = _drive(engine, now + 0.1, now + 1.0)[0], _drive(untouched, now + 0.1, now + 1.0)[0]
    assert a.radius_m == b.radius_m and a.elapsed_s == b.elapsed_s == pytest.approx(now + 1.0)


def test_the_issue_numbers_a_300_s_old_fix_after_600_s():
    """651 m stays 651 m (refused with the default 30 s) instead of falling to a few metres."""
    engine = _engine()
    snaps = _drive(engine, 0.0, 600.0, rate_hz=1.0)
    radius = snaps[-1].radius_m
    result = engine.on_fix(300.0, FIX_COV)
    assert result.counts['fix.too_old'] == 1
    after = _drive(engine, 601.0, 601.0, rate_hz=1.0)[0]
    assert after.radius_m >= radius > 600.0


def test_a_late_fix_may_clear_the_alert_as_the_twin_does():
    """With a low threshold the alert is raised; a late fix clears it only as on time."""
    params = {'alert.threshold_m': 5.0, 'alert.warn_before_s': 0.0}
    late, twin = _pair(40.0, 60.0, **params)
    assert _drive(late, 60.1, 61.0)[0].update_needed
    _drive(twin, 60.1, 61.0)
    late.on_fix(40.0, FIX_COV)
    mine, theirs = _drive(late, 61.1, 70.0), _drive(twin, 61.1, 70.0)
    assert [s.update_needed for s in mine] == [s.update_needed for s in theirs]


def test_a_late_fix_from_before_a_realign_is_refused():
    """Within fix.max_age_s but before the budget restarted: refused, naming the history."""
    engine = _engine()
    _drive(engine, 0.0, 50.0)
    engine.realign()
    _drive(engine, 50.1, 60.0)
    cov = engine.model.position_covariance()
    result = engine.on_fix(45.0, FIX_COV)
    assert result.rejected == {'fix.too_old': 1}
    assert 'before the history kept' in engine.last_rejection.detail
    np.testing.assert_array_equal(engine.model.position_covariance(), cov)
    assert engine.on_fix(55.0, FIX_COV).counts['fix.applied_at_stamp'] == 1
