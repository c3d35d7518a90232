# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A parameter change: the new engine takes over the old one's budget through its handover."""

import dataclasses

import numpy as np

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import AlertConfig, EngineConfig
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.core.sensors.units import DEG, KNOT


def _drive(engine, t_end, start=0.0):
    for i in range(int(round((t_end - start) * 2)) + 1):
        t = start + 0.5 * i
        engine.on_heading(t, 50 * DEG)
        engine.on_speed(t, 80 * KNOT)


def test_handover_before_alignment_holds_no_model():
    """Before the first heading there is no model to hand over."""
    old = BudgetEngine(EngineConfig())
    old.on_speed(1.0, 3.0)
    state = old.handover()
    assert state.model is None and state.speed_mps == 3.0 and state.now_s == 1.0
    new = BudgetEngine(EngineConfig())
    assert new.carry_over(old, same_model=True) == 'not aligned yet'
    assert new.now == 1.0 and not new.started


def test_same_model_keeps_the_budget_and_the_clock():
    """An alert change keeps the model object, the clock and the counters."""
    old = BudgetEngine(EngineConfig())
    _drive(old, 60.0)
    state = old.handover()
    new = BudgetEngine(dataclasses.replace(EngineConfig(),
                                           alert=AlertConfig(threshold_m=10.0)))
    assert new.carry_over(old, same_model=True) == 'budget kept'
    assert new.model is state.model and new.now == state.now_s == 60.0
    assert new.tally is state.tally
    assert new.next_tick_s == old.next_tick_s


def test_new_coefficients_re_propagate_the_report_model():
    """The report model with only new coefficients equals one run with them from the start."""
    doubled = SourceCoefficients.from_datasheet(
        misalignment_arcsec=(60, 60, 60), accel_bias_ug=(100, 100, 100),
        accel_scale_factor_ppm=(120, 120, 120), gyro_bias_dph=(0.02, 0.02, 0.02))
    old = BudgetEngine(EngineConfig())
    _drive(old, 120.0)
    new = BudgetEngine(EngineConfig(coefficients=doubled))
    how = new.carry_over(old, same_model=False)
    assert how.startswith('re-propagated')
    fresh = BudgetEngine(EngineConfig(coefficients=doubled))
    _drive(fresh, 120.0)
    np.testing.assert_allclose(new.model.position_covariance(),
                               fresh.model.position_covariance(), rtol=1e-12)
