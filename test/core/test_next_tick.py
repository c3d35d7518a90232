# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""BudgetEngine.next_tick_s: the first sample stamped at or after it completes the tick."""

import math

import pytest

from navprop_ros.core.budget import BudgetEngine
from navprop_ros.core.config import EngineConfig
from navprop_ros.core.units import DEG, KNOT

pytestmark = pytest.mark.colcon

_IMU = {'quaternion': (0.0, 0.0, math.sin(0.35), math.cos(0.35)), 'omega': (0.0, 0.0, 0.0),
        'force': (0.0, 0.0, 9.80665)}


def test_the_sample_at_or_after_next_tick_completes_it():
    """Samples before next_tick_s complete no tick; the first at or after it does, there."""
    engine = BudgetEngine(EngineConfig(publish_rate_hz=2.0, substeps=5))
    assert engine.next_tick_s == math.inf
    engine.on_heading(0.013, 50.0 * DEG)
    engine.on_speed(0.013, 80 * KNOT)
    ticks = 0
    stamp = 0.013
    for k in range(700):
        stamp += 0.003 + 0.004 * (k % 3)  # uneven spacing, sometimes on a grid point
        tick = engine.next_tick_s
        snapshots = engine.on_imu(stamp, **_IMU).snapshots
        if stamp < tick:
            assert not snapshots
        else:
            assert [s.stamp_s for s in snapshots] == [tick]
            ticks += 1
    assert ticks == int((stamp - 0.013) / 0.5)


def test_a_gap_is_completed_by_the_sample_after_it():
    """Across a gap beyond max_dt_s the sample after it still completes a tick."""
    engine = BudgetEngine(EngineConfig(publish_rate_hz=1.0, substeps=10, max_dt_s=0.5))
    engine.on_heading(0.0, 10.0 * DEG)
    engine.on_imu(0.25, **_IMU)
    tick = engine.next_tick_s
    assert tick == pytest.approx(1.0, abs=1e-12)
    snapshots = engine.on_imu(7.3, **_IMU).snapshots
    assert snapshots and snapshots[-1].stamp_s >= tick
    assert engine.next_tick_s == pytest.approx(8.0, abs=1e-12)
