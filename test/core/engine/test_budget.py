# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The budget engine: input rules, speed policy, fixes, alerts and forecasts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import AlertConfig, EngineConfig
from navprop_ros.core.engine.interleave import HEADING, Interleaved, SPEED
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.sensors.units import DEG, KNOT

from snapshot_support import assert_same_outputs

pytestmark = pytest.mark.colcon
V80 = 80 * KNOT


def _drive(engine, t_end, rate=2.0, heading=50.0, speed=V80, start=0.0):
    snaps = []
    n = int(round((t_end - start) * rate))
    for i in range(n + 1):
        t = start + i / rate
        snaps += engine.on_heading(t, heading * DEG).snapshots
        snaps += engine.on_speed(t, speed).snapshots
    return snaps


def test_input_rules_are_counted_per_reason():
    """NaN, repeats, backwards stamps and absurd speeds are rejected and counted."""
    e = BudgetEngine(EngineConfig())
    _drive(e, 10.0)
    assert e.on_heading(5.0, 0.1).snapshots == () and e.counters['heading.time_backwards'] == 1
    e.on_heading(10.0, 0.1)
    assert e.counters['heading.time_repeat'] == 1
    e.on_heading(11.0, math.nan)
    assert e.counters['heading.non_finite'] == 1
    e.on_speed(11.0, -1.0)
    e.on_speed(11.5, 1e6)
    assert e.counters['speed.speed_out_of_range'] == 2
    e.on_heading(12.0, 7.0)  # beyond 2 pi: wrapped, not rejected
    assert e.counters['heading.heading_wrapped'] == 1
    assert e.last_rejection.source == 'speed'


def test_stale_speed_assumes_max_not_zero():
    """Speed silent beyond speed_hold_s: the budget uses speed_max_mps and flags it."""
    e = BudgetEngine(EngineConfig(speed_hold_s=2.0, speed_max_mps=50.0))
    _drive(e, 10.0)
    snaps = []
    for i in range(1, 21):
        snaps += e.on_heading(10.0 + i * 0.5, 50 * DEG).snapshots
    assert snaps[-1].speed_mps == 50.0
    assert 'speed_assumed_max' in snaps[-1].flags
    assert all(s.speed_mps == pytest.approx(V80) for s in snaps[:1])


def test_time_jump_is_flagged():
    """A gap beyond max_dt_s is propagated across and flagged."""
    e = BudgetEngine(EngineConfig(max_dt_s=1.0))
    _drive(e, 10.0)
    snaps = e.on_heading(30.0, 50 * DEG).snapshots
    assert e.counters['time_jump'] == 1
    assert 'time_jump' in snaps[0].flags
    assert snaps[-1].stamp_s == 30.0


def test_alert_latches_until_fix_and_clears_with_hysteresis():
    """update_needed stays true until a fix; a fix near the threshold does not clear it."""
    cfg = EngineConfig(alert=AlertConfig(threshold_m=5000.0, warn_before_s=0.0,
                                         quantity='radius'))
    e = BudgetEngine(cfg)
    snaps = _drive(e, 3000.0)
    fired = [s for s in snaps if s.update_needed]
    assert fired, 'the radius should pass 5 km within 50 min'
    first = fired[0]
    assert first.radius_m >= 5000.0
    assert all(s.update_needed for s in snaps if s.stamp_s >= first.stamp_s)
    # a fix whose own radius is near the threshold keeps the alert (hysteresis)
    sigma = 4900.0 / 2.4477  # 95 % circular radius about 4.9 km
    e.on_fix(3000.2, np.eye(3) * sigma ** 2)
    assert all(s.update_needed for s in _drive(e, 3002.0, start=3000.5))
    # a tight fix clears it
    e.on_fix(3002.2, np.eye(3) * 1.0)
    after = _drive(e, 3010.0, start=3002.5)
    assert not after[-1].update_needed
    assert after[-1].elapsed_s == pytest.approx(3010.0 - 3002.2)


def test_forecast_matches_brute_force_crossing():
    """time_to_update predicts when the radius reaches the threshold (within 5 s)."""
    cfg = EngineConfig(alert=AlertConfig(threshold_m=4000.0, warn_before_s=0.0,
                                         quantity='radius'))
    e = BudgetEngine(cfg)
    snaps = _drive(e, 3000.0)
    early = next(s for s in snaps if s.stamp_s == 600.0)
    crossing = next(s.stamp_s for s in snaps if s.radius_m >= 4000.0)
    assert early.stamp_s + early.time_to_update_s == pytest.approx(crossing, abs=5.0)
    assert snaps[-1].time_to_update_s == 0.0


def test_bound_is_the_hull_of_the_radius_since_the_last_update():
    """The bound is the running maximum of the radius; a fix restarts it at the radius.

    After its peak near 42 min the radius comes back down as the Schuler cycle comes
    round (so the hull is not the radius itself); the bound never falls back and never
    leads. With another alert probability the hull is the old peak's radius at it. A
    tick every 10 s keeps the forecasts cheap.
    """
    e = BudgetEngine(EngineConfig(publish_rate_hz=0.1))
    snaps = _drive(e, 6000.0, rate=0.5)
    radii = np.array([s.radius_m for s in snaps])
    bounds = np.array([s.bound_m for s in snaps])
    np.testing.assert_array_equal(bounds, np.maximum.accumulate(radii))
    assert bounds[-1] > radii[-1] * 1.05, 'the radius should have fallen back by 100 min'
    peak = snaps[int(np.argmax(radii))]
    e.set_alert(AlertConfig(probability=0.5))
    later = _drive(e, 6020.0, rate=0.5, start=6002.0)
    assert later[-1].bound_m == pytest.approx(
        max(horizontal_radius(peak.cov_pos[:2, :2], 0.5), later[-1].radius_m), rel=1e-12)
    e.on_fix(6020.2, np.eye(3) * 4.0)
    after = _drive(e, 6600.0, rate=0.5, start=6022.0)
    assert after[0].bound_m == after[0].radius_m < bounds[-1] / 10
    np.testing.assert_array_equal([s.bound_m for s in after],
                                  np.maximum.accumulate([s.radius_m for s in after]))


def test_bad_configuration_is_refused_with_the_key():
    """Out-of-range settings raise ConfigError naming the key."""
    with pytest.raises(ConfigError, match='alert.threshold_m'):
        AlertConfig(threshold_m=0.0)
    with pytest.raises(ConfigError, match='alert.warn_before_s'):
        AlertConfig(lookahead_s=100.0, warn_before_s=200.0)
    with pytest.raises(ConfigError, match='publish_rate_hz'):
        EngineConfig(publish_rate_hz=0.0)


floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
events = st.lists(st.tuples(st.sampled_from(['heading', 'speed', 'imu', 'fix', 'temperature']),
                            st.one_of(st.floats(min_value=-10, max_value=500),
                                      st.just(math.nan), st.just(math.inf)), floats),
                  max_size=60)


@settings(max_examples=60, deadline=None)
@given(events)
def test_arbitrary_inputs_never_raise_and_keep_covariance_psd(seq):
    """Any floats, stamps and orderings: no exception, finite PSD, counts add up."""
    e = BudgetEngine(EngineConfig(publish_rate_hz=1.0, substeps=2))
    fed = 0
    for kind, stamp, value in seq:
        fed += 1
        if kind == 'heading':
            snaps = e.on_heading(stamp, value).snapshots
        elif kind == 'speed':
            snaps = e.on_speed(stamp, value).snapshots
        elif kind == 'temperature':
            snaps = e.on_temperature(stamp, value).snapshots
        elif kind == 'imu':
            snaps = e.on_imu(stamp, omega=(value, 0.0, 0.0)).snapshots
        else:
            snaps = e.on_fix(stamp, np.eye(3) * value).snapshots
        for s in snaps:
            assert np.all(np.isfinite(s.cov_pos))
            assert np.allclose(s.cov_pos, s.cov_pos.T)
            assert np.min(np.linalg.eigvalsh(s.cov_pos)) >= -1e-6 * max(1.0, s.cov_pos.max())
            assert math.isfinite(s.radius_m) and s.radius_m >= 0
    outcomes = sum(v for k, v in e.counters.items()
                   if k.split('.', 1)[0] in ('heading', 'speed', 'imu', 'fix', 'temperature')
                   and not k.endswith(('.late', '.heading_wrapped', '.covariance_floored')))
    assert outcomes == fed


def _imu_values(kind, k):
    """Return an IMU sample of a given kind: good, NaN rate, or a bad quaternion."""
    yaw = 0.1 * k
    q = [0.0, 0.01, math.sin(yaw / 2), math.cos(yaw / 2)]
    w = [1e-4 * k, 0.0, 0.02]
    if kind == 'nan':
        w[1] = math.nan
    if kind == 'norm':
        q[3] *= 1.5
    return q, w, [0.1, 0.0, 9.8]


batch_events = st.lists(st.tuples(
    st.sampled_from(['imu'] * 6 + ['heading', 'speed', 'fix', 'heading_now', 'speed_now']),
    st.one_of(st.floats(min_value=-0.4, max_value=1.6), st.just(math.nan),
              st.sampled_from([0.0, 0.05, 0.1, 0.35, 0.45])),
    st.sampled_from(['good'] * 8 + ['nan', 'norm'])), max_size=80)


@pytest.mark.parametrize('heading_from_imu', [False, True])
@settings(max_examples=60, deadline=None)
@given(seq=batch_events, cuts=st.lists(st.integers(min_value=1, max_value=7), min_size=1))
def test_imu_batch_equals_per_sample_feeding(heading_from_imu, seq, cuts):
    """on_imu_batch gives the same snapshots and counters as on_imu sample by sample.

    Inputs without a stamp (taken at the engine's clock) go inside the batch
    as interleaved calls; the others end it.
    """
    # max_dt_s below the step: some jumps cross no grid point
    config = EngineConfig(publish_rate_hz=1.0, substeps=2, max_dt_s=0.3,
                          heading_from_imu=heading_from_imu)
    one, batched = BudgetEngine(config), BudgetEngine(config)
    snaps_one, snaps_batched = [], []
    t = 10.0
    pending = []
    cut = iter(cuts * 100)

    interleave = []

    def flush():
        if pending or interleave:
            stamps = np.array([p[0] for p in pending])
            out = batched.on_imu_batch(
                stamps, quaternion=np.array([p[1] for p in pending]).reshape(-1, 4),
                omega=np.array([p[2] for p in pending]).reshape(-1, 3),
                force=np.array([p[3] for p in pending]).reshape(-1, 3),
                interleaved=Interleaved.of(interleave))
            snaps_batched.extend(out.snapshots)
            pending.clear()
            interleave.clear()

    for k, (kind, delta, quality) in enumerate(seq):
        stamp = t + delta if math.isfinite(delta) else math.nan
        # only the IMU moves the base time, so other inputs run ahead and IMU
        # samples arrive late
        if kind == 'imu' and math.isfinite(delta) and delta > 0:
            t = stamp
        if kind.endswith('_now'):
            snaps_one += _side_one(one, kind, k)
            interleave.append((len(pending), *_side(kind, k)))
            continue
        if kind == 'imu':
            q, w, a = _imu_values(quality, k)
            snaps_one += one.on_imu(stamp, quaternion=tuple(q), omega=tuple(w),
                                    force=tuple(a)).snapshots
            pending.append((stamp, q, w, a))
            if len(pending) >= next(cut):
                flush()
            continue
        flush()
        for engine, snaps in ((one, snaps_one), (batched, snaps_batched)):
            snaps += _feed_stamped(engine, kind, stamp)
    flush()
    assert_same_outputs(one, batched, snaps_one, snaps_batched)


def _side(kind, k):
    """Return the (input code, value) of a headerless heading or speed."""
    if kind == 'heading_now':
        return HEADING, (40.0 + 3 * k) * DEG
    return SPEED, V80 + (200.0 if k % 7 == 0 else 0.1 * k)


def _side_one(engine, kind, k):
    """Feed a headerless heading or speed on its own; return its snapshots."""
    code, value = _side(kind, k)
    if code == HEADING:
        return engine.on_heading(None, value).snapshots
    return engine.on_speed(None, value).snapshots


def _feed_stamped(engine, kind, stamp):
    """Feed one stamped heading, speed or fix; return its snapshots."""
    if kind == 'heading':
        return engine.on_heading(stamp, 50.0 * DEG).snapshots
    if kind == 'speed':
        return engine.on_speed(stamp, V80).snapshots
    return engine.on_fix(stamp, None).snapshots


def test_fix_mode_filter_needs_the_full_model():
    """fix.mode: filter with the report model is refused with a message naming both."""
    with pytest.raises(ConfigError, match='fix.mode: filter needs model: full'):
        EngineConfig(fix_mode='filter')
    with pytest.raises(ConfigError, match='fix.mode'):
        EngineConfig(fix_mode='snap')


def test_only_a_fix_covariance_below_the_floor_is_counted_floored():
    """0.5 m fixes are used as given (not counted); a 1-cm one is raised to fix.min_sigma_m.

    (The check compared a symmetrised copy with itself by identity, so every fix
    counted as floored: ``fix.covariance_floored=120`` of 120 on ``bags/fixes``.)
    """
    e = BudgetEngine(EngineConfig(fix_min_sigma_m=0.1))
    _drive(e, 10.0)
    e.on_fix(10.2, np.diag([0.25, 0.25, 1.0]))
    assert e.counters['fix.accepted'] == 1 and e.counters['fix.covariance_floored'] == 0
    np.testing.assert_allclose(e.model.position_covariance()[:2, :2], np.eye(2) * 0.25)
    e.on_fix(10.4, np.eye(3) * 1e-4)
    assert e.counters['fix.covariance_floored'] == 1
    np.testing.assert_allclose(e.model.position_covariance()[:2, :2], np.eye(2) * 0.01)
