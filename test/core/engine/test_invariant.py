# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The invariant of issue 24, over random sequences: nothing makes the budget smaller.

Independent truth: a reference engine with the original parameters, fed only
the valid inputs, each at its time (a late fix on time). The engine under
test gets the same inputs and, at random, hostile ones (stamp 0, days old,
ahead of the IMU, NaN, implausible temperatures, fixes older than
``fix.max_age_s``), late fixes (within ``fix.max_age_s``, arriving up to
20 s after their stamp; a fix is judged once it has arrived: before, neither
it nor a real navigator has it, and a reset fix coarser than the budget
raises it), fixes stamped ahead of the IMU (they wait for it, across a
change too) and changes of its error model (tiny or large, up or down,
crossing, full and report, and of an interval's upper end), as the node
applies them; one the node refuses (an upper end below its lower end)
changes nothing. At every tick both publish, the radius, the protection
level and the position covariance (in every direction) under test are at
least the reference's, ``update_needed`` is true whenever the reference's
is, and every fix the reference applied at its time the engine applied too.
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.pipeline.params import engine_config, validate

pytestmark = pytest.mark.colcon
T0 = 1.7e9  # an epoch: stamp 0 and days-old stamps are far from it
END_S = 180.0
RTOL = 1e-9
BASE = {'fix.max_age_s': 30.0, 'temperature.plausible_c': [-40.0, 85.0],
        'sources.gyro_bias_temp_coeff_dph_per_degc': [0.01, 0.01, 0.01],
        'alert.threshold_m': 150.0,
        # an interval (issue 29): the budget is its overbound, and narrowing it is a change
        'sources.gyro_bias_dph_max': [0.03, 0.03, 0.03]}
CHANGES = (
    {'imu.mounting_rpy_deg': [0.0, 0.0, 1e-6]},
    {'sources.gyro_bias_dph': [0.1, 0.1, 0.1]},  # above the upper end: refused, named
    {'sources.gyro_bias_dph': [0.001, 0.001, 0.001]},
    {'sources.accel_bias_ug': [5.0, 5.0, 5.0]},
    {'model': 'report'},
    {'sources.gyro_bias_dph_max': [0.0, 0.0, 0.0]},  # the interval narrowed to its lower end
    {'sources.gyro_bias_dph_max': [0.3, 0.3, 0.3]},  # widened
    # larger along x, smaller along y: the new model's ellipse crosses the old one's
    {'sources.accel_bias_ug': [200.0, 5.0, 50.0]},
)


def _engine(params):
    return BudgetEngine(engine_config(validate(params)))


def _valid(engine, t):
    """Heading, speed and IMU at ``t`` s after T0 (a turn at 120 s); return the snapshots."""
    heading = 50.0 if t < 120.0 else 140.0
    yaw = math.radians(90.0 - heading) / 2.0
    stamp = T0 + t
    snaps = list(engine.on_heading(stamp, heading * DEG).snapshots)
    snaps += engine.on_speed(stamp, 20.0 * KNOT).snapshots
    snaps += engine.on_imu(stamp, quaternion=(0.0, 0.0, math.sin(yaw), math.cos(yaw)),
                           omega=(0.0, 0.0, 1e-4), force=(0.1, -0.05, 9.80665)).snapshots
    snaps += engine.on_temperature(stamp, 25.0).snapshots
    return snaps


def _hostile(engine, kind, t):
    """One input that must change nothing (refused, or waiting and harmless)."""
    stamp = T0 + t
    bad = {
        'stamp_zero_temperature': lambda: engine.on_temperature(0.0, 25.0),
        'days_old_fix': lambda: engine.on_fix(stamp - 3 * 86400.0, np.eye(3)),
        'too_old_fix': lambda: engine.on_fix(stamp - 100.0, np.eye(3)),
        'hot_temperature': lambda: engine.on_temperature(stamp, 1e6),
        'overflow_temperature': lambda: engine.on_temperature(stamp, 1e200),
        'nan_heading': lambda: engine.on_heading(stamp, math.nan),
        'nan_fix': lambda: engine.on_fix(stamp, np.full((3, 3), math.nan)),
        'imu_stamp_zero': lambda: engine.on_imu(0.0, quaternion=(0.0, 0.0, 0.0, 1.0),
                                                omega=(0.0, 0.0, 0.0),
                                                force=(0.0, 0.0, 9.80665)),
        'speed_far_ahead': lambda: engine.on_speed(stamp + 2e5, 1.0),
    }
    return bad[kind]().snapshots


_EVENT = st.one_of(
    st.tuples(st.just('hostile'), st.integers(5, int(END_S) - 1),
              st.sampled_from(['stamp_zero_temperature', 'days_old_fix', 'too_old_fix',
                               'hot_temperature', 'overflow_temperature', 'nan_heading',
                               'nan_fix', 'imu_stamp_zero', 'speed_far_ahead'])),
    st.tuples(st.just('late_fix'), st.integers(5, int(END_S) - 25), st.integers(0, 20)),
    st.tuples(st.just('change'), st.integers(5, int(END_S) - 1),
              st.integers(0, len(CHANGES) - 1)),
    # a fix stamped 0.5 s ahead of the IMU: it waits for the IMU (and across a change)
    st.tuples(st.just('ahead_fix'), st.integers(5, int(END_S) - 2), st.just(0)),
)


def _by_stamp(snaps):
    return {s.stamp_s: s for s in snaps}


def _run(events):
    """Run the reference and the engine under test.

    Returns their snapshots by stamp, the late fixes not yet arrived at a tick,
    and the stamps of the fixes each applied at their time (the priors: a fix
    that waited for the IMU is among them, whatever changed meanwhile).
    """
    ref, engine = _engine(BASE), _engine(BASE)
    params = dict(BASE)
    ref_snaps, snaps = [], []
    applied = ([], [])
    late = {}  # arrival second -> fix stamps (s after T0)
    for kind, k, what in events:
        if kind == 'late_fix':
            late.setdefault(k + what, []).append(float(k))
    ahead = [k + 0.5 for kind, k, _ in events if kind == 'ahead_fix']
    on_time = sorted(_used_fixes(late, ahead))
    backwards = 0
    for k in range(int(END_S) + 1):
        t = float(k)
        ref_snaps += _valid(ref, t)
        snaps += _valid(engine, t)
        for stamp in [s for s in on_time if s == t]:
            ref_snaps += ref.on_fix(T0 + stamp, np.eye(3) * 4.0).snapshots
        for stamp in late.get(k, []):
            result = engine.on_fix(T0 + stamp, np.eye(3) * 4.0)
            snaps += result.snapshots
            backwards += result.counts.get('fix.time_backwards', 0)
        for _ in [e for e in events if e[0] == 'ahead_fix' and e[1] == k]:
            ref_snaps += ref.on_fix(T0 + t + 0.5, np.eye(3) * 4.0).snapshots
            snaps += engine.on_fix(T0 + t + 0.5, np.eye(3) * 4.0).snapshots
        for kind, when, what in events:
            if when == k and kind == 'hostile':
                snaps += _hostile(engine, what, t)
            elif when == k and kind == 'change':
                applied[1].extend(s for s, _ in engine.take_fix_priors())  # as the node does
                engine, params = _change(engine, params, CHANGES[what])
        for taken, e in zip(applied, (ref, engine)):
            taken.extend(s for s, _ in e.take_fix_priors())
    pending = [(T0 + k, T0 + k + what) for kind, k, what in events
               if kind == 'late_fix' and float(k) in on_time]
    # the ones the reference is not given are refused, and counted: not lost
    assert backwards == sum(len(stamps) for stamps in late.values()) - len(on_time)
    return _by_stamp(ref_snaps), _by_stamp(snaps), pending, applied


def _min_excess(big, small):
    """Return the smallest eigenvalue of ``big - small`` over the largest of ``big``."""
    return np.linalg.eigvalsh(big - small)[0] / np.linalg.eigvalsh(big)[-1]


def _used_fixes(late, ahead=()):
    """Return the stamps of the late fixes a reset navigator applies, in the order they arrive.

    One that arrives after a fix with a later stamp was applied is refused
    (``fix.time_backwards``): no navigator puts an older position over a newer
    one, so the reference does not get it either. It is not a lower bound: a
    reset keeps the velocity and tilt but breaks their correlation with the
    position, so a fix more can raise the later budget (by 1e-9 relative at
    a fix 13 s before another, from 11 s). A fix stamped ahead of the IMU
    (``ahead``: stamps k + 0.5 fed at k) is applied by the IMU sample at k + 1,
    before the late fixes that arrive then.
    """
    # (when it is applied or arrives, ahead before late, feeding order, stamp)
    timeline = sorted([(arrival, 1, n, stamp) for arrival, stamps in late.items()
                       for n, stamp in enumerate(stamps)] +
                      [(math.floor(stamp) + 1, 0, 0, stamp) for stamp in ahead])
    used, newest = [], -math.inf
    for _, is_late, _, stamp in timeline:
        if not is_late or stamp >= newest:  # an equal stamp is applied again, as the engine
            used += [stamp] if is_late else []
            newest = max(newest, stamp)
    return used


def _change(engine, params, change):
    """Apply a change of the error model as the node does (refused when it must be)."""
    new_params = {**params, **change}
    try:
        validate(new_params)
    except ConfigError:  # the node refuses the set_parameters; the budget runs on
        return engine, params
    coefficients_only = all(n.startswith('sources.') for n in change) \
        and new_params.get('model', 'full') == params.get('model', 'full') == 'report'
    if engine.model_change_refusal(coefficients_only) is not None:
        return engine, params
    new = _engine(new_params)
    new.carry_over(engine, same_model=False)
    return new, new_params


@settings(max_examples=20, deadline=None)
@given(events=st.lists(_EVENT, max_size=8))
@example(events=[('late_fix', 11, 14), ('late_fix', 24, 0)])  # the one at 11 is refused
@example(events=[('change', 60, 5)])  # the interval narrowed to a point at 60 s
@example(events=[('ahead_fix', 60, 0), ('change', 60, 2)])  # a change while a fix waits
@example(events=[('change', 60, 7)])  # the ellipses cross
def test_nothing_makes_the_budget_smaller_than_the_valid_inputs_allow(events):
    """At every common tick: radius, level and covariance (every direction) >= the reference's.

    ``update_needed`` whenever the reference's; each fix that waited for the IMU is applied.
    """
    ref, under_test, pending, (ref_applied, applied) = _run(events)
    common = sorted(set(ref) & set(under_test))
    assert len(common) >= 0.9 * len(ref)  # the outputs keep their rate
    # nothing accepted is lost: each fix that waited is applied (late ones have no prior)
    ahead = {T0 + k + 0.5 for kind, k, _ in events if kind == 'ahead_fix'}
    assert sorted(s for s in applied if s in ahead) == \
        sorted(s for s in ref_applied if s in ahead), events
    for stamp in common:
        if any(fix_s <= stamp <= arrival_s for fix_s, arrival_s in pending):
            continue  # the late fix has not arrived yet (fed after this tick's inputs)
        mine, theirs = under_test[stamp], ref[stamp]
        assert mine.radius_m >= theirs.radius_m * (1.0 - RTOL), (stamp - T0, events)
        assert mine.protection_level_m >= theirs.protection_level_m * (1.0 - RTOL), \
            (stamp - T0, events)
        assert _min_excess(mine.cov_pos, theirs.cov_pos) > -RTOL, (stamp - T0, events)
        assert mine.update_needed or not theirs.update_needed, (stamp - T0, events)


def test_the_invariant_fails_when_a_late_fix_is_applied_as_if_current():
    """The check can fail: a 20-s-old fix applied as a current one shrinks the budget."""
    ref, engine = _engine(BASE), _engine(BASE)
    ref_snaps, snaps = [], []
    for k in range(121):
        ref_snaps += _valid(ref, float(k))
        snaps += _valid(engine, float(k))
        if k == 60:
            ref_snaps += ref.on_fix(T0 + 60.0, np.eye(3) * 4.0).snapshots
        if k == 80:  # what the engine did before issue 24: the fix's stamp taken as now
            snaps += engine.on_fix(T0 + 80.0, np.eye(3) * 4.0).snapshots
    ref_by, by = _by_stamp(ref_snaps), _by_stamp(snaps)
    assert any(by[s].radius_m < ref_by[s].radius_m * (1.0 - RTOL)
               for s in set(by) & set(ref_by) if s > T0 + 80.0)


def test_the_invariant_fails_when_a_narrowed_interval_drops_the_old_model():
    """The check can fail: the history re-propagated with the narrower interval alone.

    That is the budget a change would publish without the old model running
    beside it (carry_over's shadows): below the interval's at every tick after.
    """
    ref = _engine(BASE)
    narrowed = _engine({**BASE, **CHANGES[5]})
    ref_by, by = {}, {}
    for k in range(121):
        ref_by.update(_by_stamp(_valid(ref, float(k))))
        by.update(_by_stamp(_valid(narrowed, float(k))))
    after = [s for s in set(by) & set(ref_by) if s > T0 + 60.0]
    assert after and all(by[s].radius_m < ref_by[s].radius_m * (1.0 - RTOL) for s in after)
