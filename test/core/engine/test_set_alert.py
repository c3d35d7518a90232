# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Changing the alert settings of a running engine keeps the budget and judges it anew."""

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import AlertConfig, EngineConfig
from navprop_ros.core.sensors.units import DEG, KNOT


def _drive(engine, start, end, rate=1.0):
    snaps = []
    for i in range(int(round((end - start) * rate)) + 1):
        t = start + i / rate
        snaps += engine.on_heading(t, 50.0 * DEG).snapshots
        snaps += engine.on_speed(t, 80 * KNOT).snapshots
    return snaps


def test_set_alert_mid_run_equals_an_engine_started_with_those_settings():
    """Same radius and bound throughout; from the change on, the other engine's forecast."""
    tight = AlertConfig(threshold_m=4000.0, warn_before_s=0.0, quantity='radius')
    changed = BudgetEngine(EngineConfig())
    reference = BudgetEngine(EngineConfig(alert=tight))
    before = _drive(changed, 0.0, 1200.0)
    assert not any(s.update_needed for s in before)
    changed.set_alert(tight)
    after = _drive(changed, 1200.5, 3000.0)
    ref = _drive(reference, 0.0, 3000.0)
    ref_after = [s for s in ref if s.stamp_s > 1200.0]
    assert [s.stamp_s for s in before + after] == [s.stamp_s for s in ref]
    for got, want in zip(before + after, ref):
        assert (got.radius_m, got.bound_m, got.elapsed_s) == \
            (want.radius_m, want.bound_m, want.elapsed_s)
    for got, want in zip(after, ref_after):
        assert (got.time_to_update_s, got.update_needed) == \
            (want.time_to_update_s, want.update_needed)
    # the alert fires where its own radius first reaches the new threshold
    first = next(s for s in after if s.update_needed)
    assert first.stamp_s == next(s.stamp_s for s in after if s.radius_m >= 4000.0)
