# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The IMU batch path's fast check against the per-sample rules, and its results."""

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import EngineConfig
from navprop_ros.core.engine.inputs import (batch_all_valid, batch_plainly_valid,
                                            batch_reason_codes, ImuLimits, imu_sample_problem,
                                            QUATERNION_TOLERANCE, StampGuard)
from navprop_ros.core.engine.interleave import HEADING, Interleaved, SPEED
from navprop_ros.core.sensors.units import DEG

from snapshot_support import assert_same_outputs

LIMITS = ImuLimits(max_rate_rps=2.0, max_force_mps2=50.0)

# each sample good, near a limit or at it, and now and then one value broken
steps = st.floats(min_value=1e-4, max_value=0.5)
scales = st.one_of(st.floats(min_value=0.9895, max_value=1.0105),
                   st.sampled_from([1.0 - QUATERNION_TOLERANCE, 1.0 + QUATERNION_TOLERANCE]))
values = st.one_of(st.floats(min_value=-2.05, max_value=2.05), st.sampled_from([2.0, -2.0]))
broken = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1e-3, 60.0])
samples = st.lists(st.tuples(steps, scales, st.floats(min_value=-3.0, max_value=3.0),
                             st.lists(values, min_size=3, max_size=3),
                             st.lists(values, min_size=3, max_size=3),
                             st.integers(min_value=0, max_value=23), st.integers(0, 2), broken),
                   min_size=1, max_size=8)


def _batch(rows, quiet):
    """Return stamps and the quaternion, rate and force rows of generated samples.

    A row's ``what`` breaks one value with ``bad``: 0 the step, 1 the norm
    scale, 2 a rate, 3 a force (larger: none); forces are the values times 25.
    """
    rows = [list(r) for r in rows]
    for r in rows:
        what, axis, bad = r[5:]
        if what < 2:
            r[what] = bad
        elif what < 4:
            r[what + 1] = [bad if i == axis else v for i, v in enumerate(r[what + 1])]
    stamps = 100.0 + np.cumsum([r[0] for r in rows])
    quaternion = np.array([[0.0, 0.0, math.sin(r[2] / 2) * r[1], math.cos(r[2] / 2) * r[1]]
                           for r in rows])
    omega = np.array([r[3] for r in rows]) * (0.5 if quiet else 1.0)
    force = np.array([r[4] for r in rows]) * 25.0
    return stamps, quaternion, omega, force


def _one_by_one_all_pass(stamps, quaternion, omega, force, last):
    """Return True if every sample passes the per-sample checks (the independent rule)."""
    guard = StampGuard()
    guard.accept('imu', last)
    for k, stamp in enumerate(stamps.tolist()):
        if imu_sample_problem(tuple(quaternion[k].tolist()), tuple(omega[k].tolist()),
                              tuple(force[k].tolist()), LIMITS) is not None \
                or guard.problem('imu', stamp) is not None:
            return False
    return True


@settings(max_examples=400, deadline=None)
@given(rows=samples, quiet=st.booleans(), last=st.sampled_from([-math.inf, 99.0, 100.2]))
def test_the_fast_check_passes_exactly_the_batches_every_sample_of_which_passes(
        rows, quiet, last):
    """batch_plainly_valid: a float where each sample passes on its own, else None.

    On these values (no sum can overflow) it agrees with batch_all_valid and
    with batch_reason_codes, and gives the largest step between stamps.
    """
    stamps, quaternion, omega, force = _batch(rows, quiet)
    with np.errstate(invalid='ignore', over='ignore'):
        largest = batch_plainly_valid(stamps, last, quaternion, omega, force, LIMITS)
        slow = batch_all_valid(stamps, last, quaternion, omega, force, LIMITS)
        codes = batch_reason_codes(stamps, last, quaternion, omega, force, LIMITS)
    truth = _one_by_one_all_pass(stamps, quaternion, omega, force, last)
    assert (largest is not None) == slow == truth == (not codes.any())
    if largest is not None:
        assert largest == (float(np.max(np.diff(stamps))) if stamps.size > 1 else 0.0)


def test_fields_left_out_are_not_checked():
    """Absent fields (None) pass; one bad value in a present field is caught."""
    stamps = np.array([1.0, 2.0, 3.0])
    bad = np.zeros((3, 3))
    bad[1, 2] = math.nan
    assert batch_plainly_valid(stamps, 0.0, None, None, None) == 1.0
    assert batch_plainly_valid(stamps, 0.0, None, bad, None) is None
    assert batch_plainly_valid(stamps, 0.0, None, None, bad) is None
    assert batch_plainly_valid(stamps, 3.0, None, None, None) is None


def _live_batches(count, per_batch, seed=4):
    """Return 1-kHz batches of good samples with headerless inputs among some of them."""
    rng = np.random.default_rng(seed)
    out, t = [], 50.0
    for b in range(count):
        n = per_batch
        stamps = t + 0.001 * np.arange(1, n + 1)
        t = float(stamps[-1])
        yaw = 0.3 + 1e-3 * b
        q = np.tile([0.0, 0.01, math.sin(yaw / 2), math.cos(yaw / 2)], (n, 1))
        q /= np.linalg.norm(q[0])
        w = rng.normal(0.0, 1e-3, (n, 3))
        f = np.array([0.0, 0.0, 9.80665]) + rng.normal(0.0, 0.05, (n, 3))
        events = [(int(rng.integers(0, n + 1)), HEADING, (50.0 + 0.01 * b) * DEG)] \
            if b % 3 == 0 else []
        if b % 5 == 0:
            events.append((n, SPEED, 41.0 + 0.01 * b))
        out.append((stamps, q, w, f, sorted(events, key=lambda e: e[0])))
    return out


def test_plain_batches_give_the_results_of_one_by_one_feeding():
    """Good 1-kHz batches (the node's 30-message batches): snapshots and counters as on_imu.

    Every batch is one that the fast check passes, so this is the fast path
    against the per-sample path, with headerless inputs among the samples.
    """
    config = EngineConfig(publish_rate_hz=2.0)
    one, batched = BudgetEngine(config), BudgetEngine(config)
    for engine in (one, batched):
        engine.on_heading(50.0, 50.0 * DEG)
        engine.on_speed(50.0, 41.0)
    snaps_one, snaps_batched = [], []
    for stamps, q, w, f, events in _live_batches(400, 30):
        assert batch_plainly_valid(stamps, batched.guard.last('imu'), q, w, f,
                                   batched.limits) is not None
        pending = list(events)
        for k in range(stamps.size + 1):
            while pending and pending[0][0] == k:
                _, kind, value = pending.pop(0)
                fed = one.on_heading(None, value) if kind == HEADING else \
                    one.on_speed(None, value)
                snaps_one += fed.snapshots
            if k < stamps.size:
                snaps_one += one.on_imu(float(stamps[k]), quaternion=tuple(q[k].tolist()),
                                        omega=tuple(w[k].tolist()),
                                        force=tuple(f[k].tolist())).snapshots
        snaps_batched += batched.on_imu_batch(stamps, quaternion=q, omega=w, force=f,
                                              interleaved=Interleaved.of(events)).snapshots
    assert len(snaps_one) == 24
    assert_same_outputs(one, batched, snaps_one, snaps_batched)
