# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine checks its model when it reads it, not after every grid step.

The truth is the engine as it was: a subclass that reads the position
covariance after each grid step and, at a non-finite one, puts back the
model before that step (the last good budget, kept; issue 24).
The state is driven non-finite by real inputs: IMU samples of 1e299 (the
limits raised out of the way), the full model's specific-force coupling
overflowing.
"""

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from navprop_ros.pipeline import params
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.models.full_model import FullModel
from navprop_ros.core.sensors.units import DEG, KNOT

pytestmark = pytest.mark.colcon

_RAISED = {'imu.max_rate_rps': 1e300, 'imu.max_force_mps2': 1e300}
_QUATERNION = (0.0, 0.0, math.sin(0.35), math.cos(0.35))
_READS: Counter[str] = Counter()


class _CheckEveryStep(BudgetEngine):
    """The reference: the model is read after every grid step (the engine before)."""

    def _propagate(self, step_s, kin):
        model = self._model
        good = model.copy()
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                model.propagate(step_s, kin)
                ok = bool(np.all(np.isfinite(model.position_covariance())))
        except (ArithmeticError, ValueError, np.linalg.LinAlgError):
            ok = False
        if not ok:
            self._model = good
            self._internal_error(kin, self.grid.model_time)


class _RestartAtCheck(BudgetEngine):
    """A wrong fallback: go back to the last check (dropping good steps), not the failing step."""

    def _redo(self):
        kin = self._unchecked[-1][1]
        self._model = self._model_before
        self._unchecked, self._model_before = [], None
        self._internal_error(kin, self.grid.model_time)


class _CountingModel(FullModel):
    """The full model counting the reads of its position covariance."""

    def position_covariance(self):
        _READS['position_covariance'] += 1
        return super().position_covariance()


def _engine(kind, counting=False):
    """Return an engine of class ``kind`` with the full model and the IMU limits raised."""
    values = params.validate(dict(_RAISED))
    config = params.full_model_config(values)
    mat_bs = np.array(values['triad.matrix'], dtype=float).reshape(3, 3).T
    model = _CountingModel if counting else FullModel

    def factory(kin, where):
        at = replace(config, latitude_deg=where.latitude_deg, altitude_m=where.altitude_m)
        return model(at, mat_bs, kin)
    return kind(params.engine_config(values, model_factory=factory))


def _samples(huge, n):
    """Return ``n`` 100-Hz IMU samples (stamps from 0.01 s); those in ``huge`` are 1e299."""
    stamps = 0.01 * np.arange(1, n + 1)
    omega = np.zeros((n, 3))
    force = np.tile([0.0, 0.0, 9.80665], (n, 1))
    for k in huge:
        omega[k - 1] = (1e299, -1e299, 1e299)
        force[k - 1] = (1e299, 1e299, 0.0)
    return stamps, np.tile(_QUATERNION, (n, 1)), omega, force


def _run(engine, huge=(), fix_at=None, chunk=None, n=1000):
    """Feed 10 s (``n`` samples): one by one, or IMU batches of ``chunk``; return snapshots.

    A heading at 0, a speed every 0.5 s (at 0.25 s past), a fix at sample
    ``fix_at`` (after it).
    """
    stamps, quaternion, omega, force = _samples(huge, n)
    snaps = list(engine.on_heading(0.0, 50.0 * DEG).snapshots)
    snaps += engine.on_speed(0.0, 80 * KNOT).snapshots
    events = {k: 'speed' for k in range(25, n + 1, 50)}
    if fix_at is not None:
        events[fix_at] = 'fix'
    cuts = sorted(set(events) | set(range(0, n + 1, chunk or 1)) | {n})
    for a, b in zip(cuts, cuts[1:]):
        if chunk is None:
            for k in range(a, b):
                snaps += engine.on_imu(float(stamps[k]), quaternion=_QUATERNION,
                                       omega=tuple(omega[k]), force=tuple(force[k])).snapshots
        else:
            snaps += engine.on_imu_batch(stamps[a:b], quaternion=quaternion[a:b],
                                         omega=omega[a:b], force=force[a:b]).snapshots
        t = float(stamps[b - 1])
        if events.get(b) == 'speed':
            snaps += engine.on_speed(t, 80 * KNOT).snapshots
        elif events.get(b) == 'fix':
            snaps += engine.on_fix(t, np.eye(3) * 4.0).snapshots
    return snaps


#: the full model applies its steps when read: read after every step (the reference) or
#: at the ticks, the same sums grouped differently (rounding, ~1e-15 relative)
RTOL = 1e-11


def _assert_same(reference, engine, snaps_reference, snaps):
    """Counters, snapshots (with their flags and elapsed times) and the model agree.

    What the engine decides (counts, flags, stamps, when an update is
    needed, restarts) exactly; the numbers to rounding.
    """
    assert reference.counters == engine.counters
    assert len(snaps) == len(snaps_reference)
    for a, b in zip(snaps_reference, snaps):
        assert (a.stamp_s, a.elapsed_s, a.flags, a.heading_rad, a.speed_mps, a.update_needed) \
            == (b.stamp_s, b.elapsed_s, b.flags, b.heading_rad, b.speed_mps, b.update_needed)
        np.testing.assert_allclose([b.radius_m, b.bound_m, b.time_to_update_s],
                                   [a.radius_m, a.bound_m, a.time_to_update_s], rtol=RTOL)
        np.testing.assert_allclose(b.cov_pos, a.cov_pos, rtol=RTOL,
                                   atol=RTOL * np.abs(a.cov_pos).max())
        assert a.terms.keys() == b.terms.keys()
        np.testing.assert_allclose(list(b.terms.values()), list(a.terms.values()), rtol=RTOL,
                                   atol=RTOL * max(a.terms.values()))
    want = reference.model.nav_covariance()
    np.testing.assert_allclose(engine.model.nav_covariance(), want, rtol=RTOL,
                               atol=RTOL * np.abs(want).max())


@pytest.mark.parametrize('huge, fix_at, chunk, errors', [
    (range(335, 345), None, None, 1),   # one failing step, 3.3 to 3.4 s
    (range(385, 425), None, None, 4),   # 3.8 to 4.2 s: across the tick at 4 s
    (range(335, 345), 355, None, 1),    # a fix after the failing step, before the tick
    (range(335, 375), None, 37, 4),     # IMU batches of 37 (and cut at the speeds)
])
def test_keep_the_budget_before_the_failing_step_as_a_check_after_every_step(
        huge, fix_at, chunk, errors):
    """A non-finite step between ticks is undone there, as when every step was read.

    Nothing restarts from alignment (issue 24): the elapsed time runs on
    from the alignment at 0, the radius never drops below the last tick's
    before the error, and update_needed is held from the error to the end.
    """
    reference, engine = _engine(_CheckEveryStep), _engine(BudgetEngine)
    snaps_reference = _run(reference, huge, fix_at)
    snaps = _run(engine, huge, fix_at, chunk)
    assert reference.counters['internal.non_finite_covariance'] == errors
    first = next(i for i, s in enumerate(snaps_reference) if 'internal_error' in s.flags)
    assert all(math.isfinite(s.radius_m) for s in snaps_reference)
    if fix_at is None:
        assert all(s.update_needed for s in snaps_reference[first:])
        assert [s.elapsed_s for s in snaps_reference] == [s.stamp_s for s in snaps_reference]
        radii = [s.radius_m for s in snaps_reference]
        assert min(radii[first:]) >= radii[first - 1]
        assert engine.fault is not None and 'non-finite' in engine.fault
    else:  # the fix after the error, before the tick, ends the hold
        assert engine.fault is None
    _assert_same(reference, engine, snaps_reference, snaps)


def test_a_restart_at_the_check_instead_is_caught():
    """The comparison sees a fallback that restarts at the tick rather than at the step."""
    reference, wrong = _engine(_CheckEveryStep), _engine(_RestartAtCheck)
    snaps_reference = _run(reference, range(335, 345))
    snaps = _run(wrong, range(335, 345))
    assert wrong.counters == reference.counters  # counted alike: only the place differs
    with pytest.raises(AssertionError):
        _assert_same(reference, wrong, snaps_reference, snaps)


def test_finite_run_with_fixes_is_the_reference_bit_for_bit():
    """Without an internal error the outputs are those of a read after every step."""
    reference, engine = _engine(_CheckEveryStep), _engine(BudgetEngine)
    snaps_reference = _run(reference, fix_at=455)
    snaps = _run(engine, fix_at=455, chunk=64)
    assert reference.counters['internal.non_finite_covariance'] == 0
    _assert_same(reference, engine, snaps_reference, snaps)


@pytest.mark.parametrize('chunk', [None, 100])
def test_the_model_is_read_once_per_tick_not_per_step(chunk):
    """10 s of 100-Hz input: 100 grid steps, 10 ticks, 20 reads of the position covariance.

    One read at the step before each tick (the nine steps since the last
    tick at once), one at the tick (its own step). The reference (a read
    after every step) reads it 100 times; the snapshot itself reads the
    covariances another way (``covariances``).
    """
    reads = {}
    for kind in (_CheckEveryStep, BudgetEngine):
        _READS.clear()
        engine = _engine(kind, counting=True)
        snaps = _run(engine, chunk=chunk)
        reads[kind] = _READS['position_covariance'], len(snaps)
    assert reads[_CheckEveryStep] == (100, 10)
    assert reads[BudgetEngine] == (20, 10)
