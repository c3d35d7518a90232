# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the full model is linearised: ``position.latitude_deg`` or the first fix before alignment.

Independent truth: the same engine built with ``position.latitude_deg`` (and
``position.altitude_m``) at the fix's position; a closed comparison, the
covariances must be equal to rounding.
"""

import numpy as np
import pytest

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.results import FIRST_FIX_SOURCE, Linearisation, PARAMETER_SOURCE
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.messages.diagnostics import budget_status
from navprop_ros.pipeline.params import engine_config, validate

pytestmark = pytest.mark.colcon
FIX_COV = np.eye(3) * 4.0


def _engine(**params):
    values = validate({'publish_rate_hz': 0.1, 'alert.lookahead_s': 60.0,
                       'alert.warn_before_s': 0.0, **params})
    return BudgetEngine(engine_config(values))


def _drive(engine, t_end, start=0.0):
    """Heading 50 deg and 80 kt at 1 Hz from ``start`` to ``t_end``; return the snapshots."""
    snaps = []
    for t in np.arange(start, t_end + 0.5, 1.0):
        snaps += engine.on_heading(float(t), 50.0 * DEG).snapshots
        snaps += engine.on_speed(float(t), 80.0 * KNOT).snapshots
    return snaps


def test_a_fix_before_alignment_sets_the_latitude_as_the_parameter_would():
    """Fix at 60 deg before alignment == position.latitude_deg 60; not the default 45."""
    fixed = _engine()
    before = fixed.on_fix(0.0, FIX_COV, latitude_deg=60.0, altitude_m=250.0)
    assert before.accepted == 1 and fixed.linearisation is None  # not aligned yet
    aligned = fixed.on_heading(0.5, 50.0 * DEG)
    where = Linearisation(latitude_deg=60.0, altitude_m=250.0, source=FIRST_FIX_SOURCE)
    assert aligned.counts['aligned'] == 1 and aligned.aligned_at == where
    snaps = _drive(fixed, 1800.0, start=1.0)
    parameter = _engine(**{'position.latitude_deg': 60.0, 'position.altitude_m': 250.0})
    parameter.on_heading(0.5, 50.0 * DEG)
    reference = _drive(parameter, 1800.0, start=1.0)
    default = _engine()
    default.on_heading(0.5, 50.0 * DEG)
    at_45 = _drive(default, 1800.0, start=1.0)
    assert len(snaps) == len(reference) == len(at_45) > 100
    np.testing.assert_allclose(snaps[-1].cov_pos, reference[-1].cov_pos, rtol=1e-12, atol=1e-12)
    assert all(s.linearisation == where for s in snaps)
    assert reference[-1].linearisation == Linearisation(
        latitude_deg=60.0, altitude_m=250.0, source=PARAMETER_SOURCE)
    assert at_45[-1].linearisation == Linearisation(latitude_deg=45.0, altitude_m=0.0)
    # 30 min after alignment the two latitudes differ by far more than rounding (3e-4 in radius)
    diff = abs(snaps[-1].radius_m - at_45[-1].radius_m) / at_45[-1].radius_m
    assert diff > 1e-4, diff


def test_a_fix_after_alignment_does_not_move_the_latitude():
    """Only a fix before alignment counts: later fixes reset position, not the latitude."""
    engine = _engine()
    engine.on_heading(0.0, 50.0 * DEG)
    _drive(engine, 60.0, start=1.0)
    engine.on_fix(60.5, FIX_COV, latitude_deg=60.0, altitude_m=0.0)
    snaps = _drive(engine, 120.0, start=61.0)
    assert snaps[-1].linearisation.source == PARAMETER_SOURCE
    assert snaps[-1].linearisation.latitude_deg == 45.0


def test_the_first_of_several_fixes_before_alignment_and_out_of_range_ones():
    """The first valid fix wins; a polar latitude keeps the parameter, a wild altitude too."""
    engine = _engine()
    engine.on_fix(0.0, FIX_COV, latitude_deg=89.95, altitude_m=0.0)  # beyond +-89.9 deg
    engine.on_fix(0.1, FIX_COV, latitude_deg=-33.5, altitude_m=5e5)  # above 1e5 m
    engine.on_fix(0.2, FIX_COV, latitude_deg=10.0, altitude_m=0.0)
    assert engine.on_heading(0.5, 50.0 * DEG).aligned_at == Linearisation(
        latitude_deg=-33.5, altitude_m=0.0, source=FIRST_FIX_SOURCE)
    realigned = engine.realign()
    assert realigned.counts['realign'] == 1
    assert engine.on_heading(1.0, 50.0 * DEG).aligned_at.latitude_deg == -33.5  # kept
    engine.restart()  # a clock reset forgets it
    assert engine.on_heading(2.0, 50.0 * DEG).aligned_at.source == PARAMETER_SOURCE


def test_the_diagnostics_say_which_latitude():
    """The ``latitude`` key: the value and where it came from; the report model uses none."""
    engine = _engine()
    engine.on_fix(0.0, FIX_COV, latitude_deg=60.0, altitude_m=0.0)
    engine.on_heading(0.5, 50.0 * DEG)
    snap = _drive(engine, 20.0, start=1.0)[-1]
    values = dict(budget_status(snap, threshold_m=5556.0, quantity='bound').values)
    assert values['latitude'] == '60.000 deg (first fix)'
    default = _engine()
    default.on_heading(0.0, 50.0 * DEG)
    values = dict(budget_status(_drive(default, 20.0, start=1.0)[-1], threshold_m=5556.0,
                                quantity='bound').values)
    assert values['latitude'] == '45.000 deg (position.latitude_deg)'
    report = _engine(model='report')
    report.on_fix(0.0, FIX_COV, latitude_deg=60.0, altitude_m=0.0)
    assert report.on_heading(0.5, 50.0 * DEG).aligned_at is None
    values = dict(budget_status(_drive(report, 20.0, start=1.0)[-1], threshold_m=5556.0,
                                quantity='bound').values)
    assert values['latitude'] == 'not used (model: report)'
