# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 24, cases 5 to 8 in the engine: the IMU is the time base; errors never lower it.

The truth of each case is an engine fed only the valid inputs, in stamp
order (a twin): an input refused, or held until the IMU time reaches it,
must leave the budget as the twin's; a new time base or an internal error
must never give a budget below the one before.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navprop_ros.core.engine.budget import AHEAD_QUEUE, BudgetEngine, NEW_BASE_SAMPLES
from navprop_ros.core.engine.config import AlertConfig, EngineConfig
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.pipeline import params

from snapshot_support import assert_same_outputs

pytestmark = pytest.mark.colcon
V80 = 80 * KNOT
#: a wall-clock epoch (s): a stamp of 0 is some 55 years behind it
EPOCH = 1.7e9
_Q = (0.0, 0.0, math.sin(0.35), math.cos(0.35))
_FORCE = (0.0, 0.0, 9.80665)


def _engine(**kw):
    return BudgetEngine(EngineConfig(publish_rate_hz=1.0, substeps=10, **kw))


def _feed(engine, t0, t1, rate=10.0, *, batch=None, extra=None):
    """IMU at ``rate`` from ``t0`` to ``t1`` (s), a heading and a speed each second.

    ``extra``: {sample index: callable(engine)} fed after that sample (the
    auxiliary input under test). With ``batch``, IMU batches of that size.
    Returns the snapshots.
    """
    n = int(round((t1 - t0) * rate)) + 1
    stamps = t0 + np.arange(n) / rate
    extra = extra or {}
    snaps = []
    k = 0
    while k < n:
        stop = min(n, k + (batch or 1))
        for j in range(k, stop):  # cut the batch at the next input fed between samples
            if j in extra or j % int(rate) == 0:
                stop = j + 1
                break
        if batch:
            rows = stop - k
            snaps += engine.on_imu_batch(stamps[k:stop], quaternion=np.tile(_Q, (rows, 1)),
                                         omega=np.zeros((rows, 3)),
                                         force=np.tile(_FORCE, (rows, 1))).snapshots
        else:
            for j in range(k, stop):
                snaps += engine.on_imu(float(stamps[j]), quaternion=_Q, omega=(0.0,) * 3,
                                       force=_FORCE).snapshots
        last = stop - 1
        if last % int(rate) == 0:
            t = float(stamps[last])
            snaps += engine.on_heading(t, 50.0 * DEG).snapshots
            snaps += engine.on_speed(t, V80).snapshots
        if last in extra:
            snaps += extra[last](engine).snapshots
        k = stop
    return snaps


# -- 7: stamp 0 or days old ------------------------------------------------------------------
@pytest.mark.parametrize('bad', [0.0, EPOCH - 3 * 86400.0])
def test_stamp_zero_or_days_old_before_the_first_imu_never_holds_it_off(bad):
    """A temperature of stamp 0 before any IMU: the first IMU sets the time base (it ran at 0)."""
    twin, e = _engine(), _engine()
    e.on_temperature(bad, 20.0)
    snaps_twin = _feed(twin, EPOCH, EPOCH + 30.0)
    snaps = _feed(e, EPOCH, EPOCH + 30.0)
    assert e.counters['imu.future_stamp'] == 0
    assert e.counters['time_base.moved'] == 1
    assert [s.stamp_s for s in snaps] == [s.stamp_s for s in snaps_twin]
    assert snaps[-1].stamp_s == EPOCH + 30.0
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]


@pytest.mark.parametrize('source', ['temperature', 'fix', 'heading', 'speed'])
@pytest.mark.parametrize('after_reset', [False, True])
def test_auxiliary_stamp_far_from_the_imu_is_refused_and_never_moves_the_clock(source,
                                                                               after_reset):
    """Stamp 0 or days old once the IMU runs (or just after ~/reset): stale_stamp, counted."""
    feeds = {'temperature': lambda e, t: e.on_temperature(t, 25.0),
             'fix': lambda e, t: e.on_fix(t, np.eye(3)),
             'heading': lambda e, t: e.on_heading(t, 1.0),
             'speed': lambda e, t: e.on_speed(t, 3.0)}
    twin, e = _engine(), _engine()
    for engine in (twin, e):
        _feed(engine, EPOCH, EPOCH + 20.0)
        if after_reset:
            engine.reset()
    for bad in (0.0, EPOCH - 2 * 86400.0, EPOCH + 1e6):
        result = feeds[source](e, bad)
        assert result.accepted == 0 and result.snapshots == ()
    assert e.counters[f'{source}.stale_stamp'] == 2
    assert e.counters[f'{source}.future_stamp'] == 1
    assert e.now == twin.now
    snaps_twin = _feed(twin, EPOCH + 20.1, EPOCH + 40.0)
    snaps = _feed(e, EPOCH + 20.1, EPOCH + 40.0)
    assert e.counters['imu.future_stamp'] == e.counters['imu.time_backwards'] == 0
    assert len(snaps) == 20 and snaps[-1].stamp_s == EPOCH + 40.0
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]


# -- 8: an auxiliary stamp ahead ----------------------------------------------------------------
@pytest.mark.parametrize('batch', [None, 7])
def test_stamp_ahead_waits_for_the_imu_and_outputs_keep_their_rate(batch):
    """A temperature 600 s ahead waits; ticks go on at 1 Hz; it applies when the IMU gets there.

    The twin gets the same temperature in stamp order (at 600 s): the same
    snapshots, tick by tick.
    """
    config = dict(model_factory=None)
    twin, e = _engine(**config), _engine(**config)
    ahead = {50: lambda engine: engine.on_temperature(605.0, 60.0)}
    in_order = {6050: lambda engine: engine.on_temperature(605.0, 60.0)}
    snaps_twin = _feed(twin, 0.0, 700.0, extra=in_order)
    snaps = _feed(e, 0.0, 700.0, batch=batch, extra=ahead)
    assert [s.stamp_s for s in snaps] == [float(t) for t in range(1, 701)]
    assert e.counters['queue.waited'] == 1 and e.waiting == 0
    assert e.counters['time_jump'] == 0
    twin_counts = twin.counters
    twin_counts['queue.waited'] = 1
    assert e.counters == twin_counts
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]


@pytest.mark.parametrize('batch', [None, 25])
def test_fix_stamped_between_imu_samples_applies_at_its_stamp(batch):
    """A fix stamped 37 ms after the last IMU sample: taken at its stamp, not at the IMU's."""
    twin, e = _engine(), _engine()
    # the twin sees the fix after the sample before its stamp, as a late-arriving IMU would
    _feed(twin, 0.0, 100.0)
    _feed(e, 0.0, 100.0)
    fix = np.eye(3) * 4.0
    result = e.on_fix(100.037, fix)
    assert result.accepted == 1 and e.waiting == 1 and e.now == 100.0
    snaps = _feed(e, 100.1, 200.0, batch=batch)
    twin.on_imu(100.037 - 1e-12, quaternion=_Q, omega=(0.0,) * 3, force=_FORCE)
    twin.on_fix(100.037, fix)
    twin_snaps = _feed(twin, 100.1, 200.0)
    assert snaps[0].elapsed_s == pytest.approx(101.0 - 100.037)
    np.testing.assert_allclose([s.radius_m for s in snaps], [s.radius_m for s in twin_snaps],
                               rtol=1e-9)


def test_waiting_queue_is_bounded_and_keeps_the_earliest():
    """More than AHEAD_QUEUE inputs ahead: a later one refused, an earlier one evicts the latest."""
    e = _engine()
    _feed(e, 0.0, 10.0)
    for k in range(AHEAD_QUEUE):
        assert e.on_temperature(1000.0 + k, 20.0).accepted == 1
    assert e.on_temperature(5000.0, 20.0).accepted == 0
    assert e.counters['temperature.queue_full'] == 1
    # stamps must rise per input: an earlier one is a speed
    assert e.on_speed(900.0, 3.0).accepted == 1
    assert e.counters['queue.evicted'] == 1 and e.waiting == AHEAD_QUEUE


def test_batch_path_takes_waiting_inputs_as_one_by_one():
    """Waiting inputs of every kind inside batches: the per-sample engine's outputs exactly."""
    def inputs(engine):
        engine.on_fix(30.05, np.eye(3) * 9.0)
        engine.on_temperature(30.33, 40.0)
        engine.on_heading(31.55, 0.8)
        return engine.on_speed(32.71, 2.0)
    one, batched = _engine(), _engine()
    snaps_one = _feed(one, 0.0, 60.0, extra={295: inputs})
    snaps_batched = _feed(batched, 0.0, 60.0, batch=13, extra={295: inputs})
    assert one.counters['queue.waited'] == 4
    assert_same_outputs(one, batched, snaps_one, snaps_batched)


# -- 5: a new time base ------------------------------------------------------------------
@pytest.mark.parametrize('batch', [None, 4])
def test_new_bag_keeps_the_budget_and_holds_update_needed_until_a_fix(batch):
    """IMU stamps jump back 900 s (a new bag): the budget goes on from where it was, alerted."""
    e = _engine(alert=AlertConfig(threshold_m=1e7, warn_before_s=0.0))
    before = _feed(e, 1000.0, 1900.0, batch=batch)
    assert not before[-1].update_needed
    snaps = _feed(e, 0.0, 60.0, batch=batch)
    assert e.counters['time_base.discontinuity'] == 1
    assert e.counters['imu.time_backwards'] == NEW_BASE_SAMPLES - 1
    assert e.time_base == 60.0 and 'new bag' in e.fault
    assert snaps and all(s.update_needed for s in snaps)
    assert snaps[0].radius_m >= before[-1].radius_m
    assert snaps[0].elapsed_s > before[-1].elapsed_s
    e.on_fix(60.0, np.eye(3))
    after = _feed(e, 60.1, 70.0, batch=batch)
    assert e.fault is None and not after[-1].update_needed


def test_one_imu_sample_off_the_time_base_is_refused_and_changes_nothing():
    """A single IMU stamp 0 (or days ahead) among good ones: refused, no new time base."""
    twin, e = _engine(), _engine()
    for engine in (twin, e):
        _feed(engine, EPOCH, EPOCH + 30.0)
    e.on_imu(0.0, quaternion=_Q, omega=(0.0,) * 3, force=_FORCE)
    e.on_imu(EPOCH + 1e6, quaternion=_Q, omega=(0.0,) * 3, force=_FORCE)
    snaps = _feed(e, EPOCH + 30.1, EPOCH + 60.0)
    snaps_twin = _feed(twin, EPOCH + 30.1, EPOCH + 60.0)
    assert e.counters['time_base.discontinuity'] == 0 and e.fault is None
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]


# -- 6: temperature and internal errors -----------------------------------------------------
def _full(**values):
    values = params.validate({'sources.accel_bias_temp_coeff_ug_per_degc': [50.0] * 3,
                              'sources.gyro_bias_temp_coeff_dph_per_degc': [1.0] * 3,
                              **values})
    return BudgetEngine(params.engine_config(values))


@pytest.mark.parametrize('value', [1e6, 1e200, -274.0, 250.0])
def test_implausible_temperature_is_refused_and_counted(value):
    """Beyond temperature.plausible_c: refused (out_of_range); the budget is the twin's."""
    twin, e = _full(), _full()
    hot = {55: lambda engine: engine.on_temperature(5.55, value)}
    snaps_twin = _feed(twin, 0.0, 30.0)
    snaps = _feed(e, 0.0, 30.0, extra=hot)
    assert e.counters['temperature.out_of_range'] == 1
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]
    warm = _full()
    _feed(warm, 0.0, 30.0, extra={55: lambda engine: engine.on_temperature(5.55, 80.0)})
    assert warm.counters['temperature.accepted'] == 1  # within the range: taken


def test_temperature_range_is_a_parameter():
    """temperature.plausible_c narrows the range; an empty range is refused naming it."""
    e = _full(**{'temperature.plausible_c': [-20.0, 60.0]})
    _feed(e, 0.0, 2.0)
    assert e.on_temperature(2.0, 70.0).accepted == 0
    with pytest.raises(ConfigError, match='temperature.plausible_c'):
        _full(**{'temperature.plausible_c': [50.0, 10.0]})


def test_internal_error_keeps_the_last_good_budget_until_a_fix():
    """An overflowing covariance: the budget is kept (not restarted), update_needed held."""
    e = _full(**{'imu.max_rate_rps': 1e300, 'imu.max_force_mps2': 1e300})
    before = _feed(e, 0.0, 300.0)
    for k in range(5):
        e.on_imu(300.01 + 0.01 * k, quaternion=_Q, omega=(1e299, -1e299, 1e299),
                 force=(1e299, 1e299, 0.0))
    snaps = _feed(e, 300.1, 320.0)
    assert e.counters['internal.non_finite_covariance'] >= 1
    assert 'non-finite' in e.fault
    assert all(s.update_needed for s in snaps)
    assert min(s.radius_m for s in snaps) >= before[-1].radius_m
    assert all(s.elapsed_s == s.stamp_s for s in snaps)  # nothing restarted at the error
    e.on_fix(320.0, np.eye(3))
    after = _feed(e, 320.1, 330.0)
    assert e.fault is None
    assert after[-1].elapsed_s == pytest.approx(10.0)


# -- all of it at once ------------------------------------------------------------------
_ATTACK = st.tuples(
    st.integers(min_value=0, max_value=299),  # after which IMU sample
    st.sampled_from(['temperature', 'heading', 'speed', 'fix', 'imu']),
    st.sampled_from([0.0, -EPOCH, -3 * 86400.0, -2e5, 2e5, 1e6, 600.0, 0.05, -0.05]),
    st.sampled_from([20.0, 1e6, 1e200, -300.0, math.nan]))


@settings(max_examples=40, deadline=None)
@given(attacks=st.lists(_ATTACK, max_size=12), batch=st.sampled_from([None, 9]))
def test_hostile_stamps_never_move_the_budget_or_its_rate(attacks, batch):
    """Random hostile inputs among a good 30-s run: the budget is the twin's, tick by tick.

    The report model does not read the temperature, so every temperature
    (any stamp, any value) leaves the budget alone; a heading, speed or fix
    far from the IMU time (stamp 0, days off, beyond max_future_s) and single
    IMU samples off the time base are refused. An input ahead within
    max_future_s waits (and a temperature is then taken, changing nothing);
    nothing moves the clock past the IMU, and the outputs keep their rate.
    """
    extra = {}
    for k, source, offset, value in attacks:
        def attack(engine, k=k, source=source, offset=offset, value=value):
            stamp = EPOCH + 0.1 * k + offset if offset not in (0.0, -EPOCH) else \
                EPOCH + offset if offset == -EPOCH else 0.0
            if source == 'temperature':
                return engine.on_temperature(stamp, value)
            if abs(offset) < 1e3:  # within reach of the IMU: a legitimate input, not tested
                return engine.on_temperature(stamp, value)
            if source == 'imu':  # stamp 0, days behind, or beyond max_future_s ahead
                return engine.on_imu(stamp if offset < 0 or stamp == 0.0 else stamp + 1e6,
                                     quaternion=_Q, omega=(0.0,) * 3, force=_FORCE)
            if source == 'fix':
                return engine.on_fix(stamp, np.eye(3))
            return getattr(engine, f'on_{source}')(stamp, 1.0)
        previous = extra.get(k)
        extra[k] = attack if previous is None else (
            lambda engine, a=attack, b=previous: (b(engine), a(engine))[1])
    twin, e = _engine(), _engine()
    snaps_twin = _feed(twin, EPOCH, EPOCH + 30.0)
    snaps = _feed(e, EPOCH, EPOCH + 30.0, batch=batch, extra=extra)
    assert [s.stamp_s for s in snaps] == [s.stamp_s for s in snaps_twin]
    assert [s.radius_m for s in snaps] == [s.radius_m for s in snaps_twin]
    assert [s.update_needed for s in snaps] == [s.update_needed for s in snaps_twin]
    assert e.now <= EPOCH + 30.0 and e.time_base == EPOCH + 30.0
    assert e.fault is None
