# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""BudgetEngine.next_tick_s: the first sample stamped at or after it completes the tick."""

import math

import pytest

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import EngineConfig
from navprop_ros.core.sensors.units import DEG, KNOT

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


def _default_engine(**overrides):
    from navprop_ros.pipeline import params as params_mod
    return BudgetEngine(params_mod.engine_config(params_mod.validate(overrides)))


def _imu(k):
    """Return a turning, vibrating IMU sample (FLU to ENU quaternion, rad/s, m/s^2)."""
    yaw = 0.35 + 0.004 * k
    return {'quaternion': (0.001 * (k % 5), 0.0, math.sin(yaw), math.cos(yaw)),
            'omega': (0.0, 0.0, 0.008), 'force': (0.3 * ((k % 3) - 1), 0.0, 9.80665)}


@pytest.mark.parametrize('heading_source', ['topic', 'imu'])
def test_prepare_forecast_changes_no_output(heading_source):
    """An engine asked to prepare after every input gives the other's snapshots exactly.

    The full model (the default), a turn with vibration, and the speed left
    to go stale for a while (speed_assumed_max): the kinematics it prepares for are
    often not the tick's, and nothing it does may show in the outputs.
    """
    from snapshot_support import assert_same_outputs
    plain = _default_engine(**{'heading.source': heading_source, 'speed.hold_s': 2.0})
    prepared = _default_engine(**{'heading.source': heading_source, 'speed.hold_s': 2.0})
    out = {id(plain): [], id(prepared): []}
    for engine in (plain, prepared):
        for k in range(800):
            t = 0.01 * k
            snaps = out[id(engine)]
            if k % 10 == 0:
                snaps += engine.on_heading(t, (20.0 + 0.23 * k) * DEG).snapshots
            # stale from 4.4 s, back just after the tick at 5 s: (5, 6] has no stale step
            if (k < 250 and k % 10 == 0) or (k > 500 and k % 10 == 1):
                snaps += engine.on_speed(t, 41.0 + 0.01 * k).snapshots
            snaps += engine.on_imu(t + 0.005, **_imu(k)).snapshots
            if engine is prepared:
                engine.prepare_forecast()
    assert len(out[id(plain)]) >= 7
    flagged = ['speed_assumed_max' in s.flags for s in out[id(plain)]]
    assert flagged[4:6] == [True, False]  # the ticks at 5 and 6 s
    assert_same_outputs(plain, prepared, out[id(plain)], out[id(prepared)])


def test_prepared_first_tick_builds_no_plan(monkeypatch):
    """Prepared before it, the first tick after alignment reuses the plan: no build in it."""
    from navprop_ros.core.models import full_forecast
    builds = []
    real = full_forecast.ForecastPlan.build.__func__

    def counted(cls, step, horizons_s):
        builds.append(horizons_s)
        return real(cls, step, horizons_s)

    monkeypatch.setattr(full_forecast.ForecastPlan, 'build', classmethod(counted))
    for prepare in (False, True):
        engine = _default_engine()
        engine.on_heading(0.0, 50.0 * DEG)
        engine.on_speed(0.0, 41.0)
        for k in range(1, 99):
            engine.on_imu(0.01 * k, **_IMU)
        if prepare:
            engine.prepare_forecast()
        before = len(builds)
        assert len(engine.on_imu(1.0, **_IMU).snapshots) == 1
        assert len(builds) - before == (0 if prepare else 1)
