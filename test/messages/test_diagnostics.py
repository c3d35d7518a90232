# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop_ros.messages.diagnostics: one status for node and replay, levels from the threshold."""

import math

import numpy as np
import pytest

from navprop_ros.core.engine.budget import Snapshot
from navprop_ros.messages.diagnostics import (budget_status, ERROR, format_duration, OK,
                                              percentiles, WARN)


def _snap(radius=100.0, bound=300.0, ttu=math.inf, alert=False, flags=()):
    return Snapshot(stamp_s=12.5, elapsed_s=2.5, cov_pos=np.eye(3), cov_att=np.eye(3) * 1e-8,
                    radius_m=radius, bound_m=bound, time_to_update_s=ttu, update_needed=alert,
                    terms={'gyro_bias_x': 3.0, 'gyro_bias_y': 4.0, 'position_update': 1.0},
                    heading_rad=math.pi / 2, speed_mps=41.0, flags=flags)


@pytest.mark.parametrize('snap, quantity, level, start', [
    (_snap(), 'radius', OK, 'ok: radius 100 m, no update needed within the lookahead'),
    (_snap(ttu=150.0, alert=True), 'radius', WARN, 'update needed in 2.5 min'),
    (_snap(radius=500.0, ttu=0.0, alert=True), 'radius', ERROR,
     'update needed now: radius 500 m >= threshold 500 m'),
    (_snap(), 'bound', WARN, 'time_jump; last radius 100 m'),  # bound 300 < 500, flagged below
    (_snap(bound=600.0, ttu=0.0, alert=True), 'bound', ERROR, 'update needed now: bound 600 m'),
    (_snap(radius=499.9, ttu=1.0, alert=True), 'radius', WARN, 'update needed in 1 s'),
])
def test_levels_past_the_threshold(snap, quantity, level, start):
    """ERROR once the alert quantity reaches the threshold, WARN for a forecast, else OK."""
    if quantity == 'bound' and level == WARN:
        snap = _snap(flags=('time_jump',))
    status = budget_status(snap, threshold_m=500.0, quantity=quantity)
    assert status.level == level
    assert status.message.startswith(start), status.message
    assert status.name == 'navprop: inertial error budget' and status.hardware_id == 'navprop'


def test_keys_and_values():
    """The snapshot's figures, groups (root-sum-square) and terms, then health keys in order."""
    status = budget_status(_snap(flags=('speed_assumed_max',)), threshold_m=500.0,
                           quantity='radius', stale={'speed': 'WARN'},
                           counters={'imu.accepted': 10, 'imu.non_finite': 2, 'fix.late': 1,
                                     'aligned': 1, 'speed.time_repeat': 3},
                           rates={'imu': 10.0}, latencies_ms=[1.0, 2.0, 3.0])
    values = dict(status.values)
    assert values['budget_stamp_s'] == '12.500000' and values['heading_deg'] == '90.000'
    assert values['source.gyro_bias_m'] == '5.000'  # sqrt(3^2 + 4^2)
    assert values['term.position_update_m'] == '1.000'
    assert values['flags'] == 'speed_assumed_max' and values['stale.speed'] == 'WARN'
    assert values['rejected_total'] == '5'  # non_finite 2 + time_repeat 3
    assert values['latency.p50_ms'] == '2.000' and values['rate.imu_hz'] == '10.00'
    keys = [k for k, _ in status.values]
    assert keys.index('stale.speed') < keys.index('rate.imu_hz') < keys.index('count.aligned') \
        < keys.index('rejected_total') < keys.index('latency.p50_ms')
    # WARN: the conditions, then the budget; no "ok" once the level is not OK
    assert status.level == WARN and status.message == \
        'speed_assumed_max; speed stale; last radius 100 m, bound 300 m'
    quiet = budget_status(_snap(), threshold_m=500.0, quantity='radius',
                          stale={'speed': 'WARN'})
    assert quiet.level == WARN and quiet.message == 'speed stale; last radius 100 m, bound 300 m'


def test_stale_imu_and_no_snapshot():
    """An IMU stale at ERROR overrides OK; before alignment WARN without budget keys."""
    status = budget_status(_snap(), threshold_m=500.0, quantity='radius',
                           stale={'imu': 'ERROR', 'heading': 'WARN'})
    assert status.level == ERROR
    assert status.message == ('imu stale: budget cannot be trusted; heading stale; '
                              'last radius 100 m, bound 300 m')
    waiting = budget_status(None, threshold_m=500.0, quantity='radius')
    assert (waiting.level, waiting.message, waiting.values) == \
        (WARN, 'waiting for heading to align', ())


def test_format_duration():
    """Seconds, minutes, hours and not within the lookahead."""
    assert [format_duration(x) for x in (42.0, 90.0, 7200.0, math.inf)] == \
        ['42 s', '1.5 min', '2.0 h', 'not within the lookahead']


def test_latency_percentiles_are_numpys():
    """The tick latencies' p50 and p99 equal np.percentile's, bit for bit, ties and sizes alike."""
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 99, 100, 101, 999, 1000):
        for values in (rng.uniform(0.5, 9.0, n), np.round(rng.lognormal(0.0, 1.0, n), 1)):
            qs = (50, 99) + tuple(rng.uniform(0.0, 100.0, 2))
            expected = np.percentile(values, qs).tolist()
            assert percentiles(values.copy(), qs) == expected
            keys = dict(budget_status(None, threshold_m=1.0, quantity='bound',
                                      latencies_ms=list(values)).values)
            assert keys['latency.p50_ms'] == f'{expected[0]:.3f}'
            assert keys['latency.p99_ms'] == f'{expected[1]:.3f}'
            assert keys['latency.max_ms'] == f'{values.max():.3f}'


def test_latency_cpu_keys_follow_the_latency_keys():
    """The tick spans' CPU times get their own p50/p99/max keys, after the latencies'."""
    wall = np.array([2.0, 2.5, 9.0, 2.2])
    cpu = np.array([1.9, 2.4, 2.6, 2.1])  # the 9-ms tick waited: its CPU time is typical
    status = budget_status(None, threshold_m=1.0, quantity='bound', latencies_ms=list(wall),
                           latencies_cpu_ms=list(cpu))
    keys = [k for k, _ in status.values]
    values = dict(status.values)
    assert keys[-6:] == ['latency.p50_ms', 'latency.p99_ms', 'latency.max_ms',
                         'latency.cpu_p50_ms', 'latency.cpu_p99_ms', 'latency.cpu_max_ms']
    p50, p99 = np.percentile(cpu, (50, 99))
    assert values['latency.cpu_p50_ms'] == f'{p50:.3f}'
    assert values['latency.cpu_p99_ms'] == f'{p99:.3f}'
    assert values['latency.cpu_max_ms'] == '2.600' and values['latency.max_ms'] == '9.000'
    assert 'latency.cpu_p50_ms' not in dict(budget_status(
        None, threshold_m=1.0, quantity='bound', latencies_ms=list(wall)).values)
