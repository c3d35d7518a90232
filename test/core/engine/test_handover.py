# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A parameter change: the new engine takes over the old one's budget through its handover."""

import dataclasses
import math

import numpy as np
import pytest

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


_Q = (0.0, 0.0, math.sin(0.35), math.cos(0.35))
_FORCE = (0.0, 0.0, 9.80665)


def _feed_imu(engine, t0, t1, rate=10.0):
    """IMU at ``rate`` from ``t0`` to ``t1`` (s), a heading and a speed each second."""
    for j in range(int(round((t1 - t0) * rate)) + 1):
        t = t0 + j / rate
        engine.on_imu(t, quaternion=_Q, omega=(0.0,) * 3, force=_FORCE)
        if abs(t - round(t)) < 1e-9:
            engine.on_heading(t, 50 * DEG)
            engine.on_speed(t, 80 * KNOT)


@pytest.mark.parametrize('same_model', [True, False])
def test_inputs_waiting_for_the_imu_are_taken_by_the_new_engine(same_model):
    """A fix stamped ahead of the IMU waits; a change hands it on; it applies at its stamp.

    The truth is an engine built with the new parameters from the start and
    fed the same inputs: the fix counted once and applied at its stamp, and
    (a re-propagated model) the same position covariance after it.
    """
    config = EngineConfig(publish_rate_hz=1.0, substeps=10)
    doubled = SourceCoefficients.from_datasheet(
        misalignment_arcsec=(60, 60, 60), accel_bias_ug=(100, 100, 100),
        accel_scale_factor_ppm=(120, 120, 120), gyro_bias_dph=(0.02, 0.02, 0.02))
    changed = dataclasses.replace(config, alert=AlertConfig(threshold_m=10.0)) if same_model \
        else dataclasses.replace(config, coefficients=doubled)
    old, truth = BudgetEngine(config), BudgetEngine(changed)
    for engine in (old, truth):
        _feed_imu(engine, 0.0, 100.0)
        assert engine.on_fix(100.537, np.eye(3) * 4.0).accepted == 1 and engine.waiting == 1
    new = BudgetEngine(changed)
    new.carry_over(old, same_model=same_model)
    assert new.waiting == 1
    for engine in (new, truth):
        _feed_imu(engine, 100.1, 130.0)
    assert new.waiting == 0 and new.fix_prior is not None and new.fix_prior[0] == 100.537
    assert new.counters == truth.counters
    np.testing.assert_allclose(new.model.position_covariance(),
                               truth.model.position_covariance(), rtol=1e-9)
