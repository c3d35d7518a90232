# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Message conversion and routing under arbitrary message contents (hypothesis)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from rclpy.serialization import serialize_message
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

from navprop_ros.pipeline import params as params_mod
from navprop_ros.messages.cdr import decode_imu_cdr
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.messages.msgconv import seconds_to_sec_nanosec
from navprop_ros.pipeline.routing import InputRouter

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.tuples(st.integers(min_value=0, max_value=2 ** 31 - 1),
                   st.integers(min_value=0, max_value=999_999_999))


def _router(**overrides):
    values = params_mod.validate(overrides)
    engine = BudgetEngine(params_mod.engine_config(values))
    return InputRouter(engine, values), engine


def _imu(stamp, q, w, a, cov0):
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = w
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = a
    msg.orientation_covariance[0] = cov0
    return msg


@settings(max_examples=80, deadline=None)
@given(st.lists(st.one_of(
    st.tuples(st.just('imu'), stamps, st.tuples(floats, floats, floats, floats),
              st.tuples(floats, floats, floats), st.tuples(floats, floats, floats),
              st.sampled_from([0.0, -1.0, math.nan])),
    st.tuples(st.just('odom'), stamps, st.tuples(floats, floats, floats, floats), floats),
    st.tuples(st.just('fix'), stamps, st.integers(min_value=-2, max_value=2),
              st.integers(min_value=0, max_value=3), floats)), max_size=40))
def test_router_never_raises_and_accounts_for_every_message(events):
    """Any message contents: no exception, finite PSD budget, every message counted."""
    router, engine = _router(**{'heading.source': 'imu', 'speed.source': 'odom'})
    seen = {'imu': 0, 'heading': 0, 'speed': 0, 'fix': 0}
    for event in events:
        kind = event[0]
        if kind == 'imu':
            _, stamp, q, w, a, cov0 = event
            snaps = router.feed('imu', _imu(stamp, q, w, a, cov0), 0.0).snapshots
            seen['imu'] += 1
        elif kind == 'odom':
            _, stamp, q, vx = event
            msg = Odometry()
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
            (msg.pose.pose.orientation.x, msg.pose.pose.orientation.y,
             msg.pose.pose.orientation.z, msg.pose.pose.orientation.w) = q
            msg.twist.twist.linear.x = vx
            snaps = router.feed('odom', msg, 0.0).snapshots
            seen['speed'] += 1
        else:
            _, stamp, status, cov_type, var = event
            msg = NavSatFix()
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
            msg.status.status = status
            msg.position_covariance_type = cov_type
            msg.position_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
            snaps = router.feed('fix', msg, 0.0).snapshots
            seen['fix'] += 1
        for s in snaps:
            assert np.all(np.isfinite(s.cov_pos))
            assert np.min(np.linalg.eigvalsh(s.cov_pos)) >= -1e-6 * max(1.0, s.cov_pos.max())
    counted = {k: sum(v for key, v in engine.counters.items()
                      if key.startswith(k + '.') and not key.endswith(('.late', '_wrapped')))
               for k in seen}
    assert counted['imu'] == seen['imu']
    assert counted['fix'] == seen['fix']
    assert counted['speed'] == seen['speed']


def test_a_navsatfix_before_alignment_gives_the_full_model_its_latitude():
    """The router passes the fix's latitude and altitude: the model aligns there, and says so."""
    router, engine = _router()
    fix = NavSatFix()
    fix.header.stamp.sec = 1
    fix.latitude, fix.longitude, fix.altitude = 10.0, 10.0, 0.0
    fix.status.status = -1  # NO_FIX: refused, its position not used
    assert router.feed('fix', fix, 1.0).accepted == 0
    fix.latitude, fix.altitude, fix.status.status = 60.0, 120.0, 0
    assert router.feed('fix', fix, 1.0).accepted == 1
    aligned = router.feed('imu', _imu((2, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), 0.0), 2.0)
    aligned = router.feed('heading', Float64(data=50.0), 2.0)
    assert aligned.counts.get('aligned') == 1
    assert (aligned.aligned_at.latitude_deg, aligned.aligned_at.altitude_m) == (60.0, 120.0)
    assert aligned.aligned_at.describe() == '60.000 deg (first fix)'
    assert (engine.model.lat, engine.model.alt) == (pytest.approx(math.radians(60.0)), 120.0)


def test_float_heading_and_speed_take_the_imu_clock():
    """Headerless inputs are applied at the engine clock that the IMU stamps drive."""
    router, engine = _router()
    for i in range(25):
        router.feed('imu', _imu((i, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), 0.0), 1e9)
        router.feed('heading', Float64(data=50.0), 1e9)
        router.feed('speed', Float64(data=41.0), 1e9)
    assert engine.started and engine.now == 24.0
    assert engine.counters['heading.accepted'] == 25
    assert engine.counters['heading.time_repeat'] == 0


@pytest.mark.parametrize('rpy,expected_heading', [((0, 0, 0), 50.0), ((0, 0, 90), 140.0)])
def test_imu_mounting_rotates_heading(rpy, expected_heading):
    """heading.source imu: the mounting rotation applies before the yaw is taken.

    A +90 deg mounting yaw puts the IMU's x axis along the body's left, so the
    body's forward axis is the IMU's -y: 90 deg clockwise of the IMU's x.
    """
    router, engine = _router(**{'heading.source': 'imu', 'imu.mounting_rpy_deg': list(rpy)})
    yaw = math.radians(90.0 - 50.0)
    router.feed('imu', _imu((1, 0), (0, 0, math.sin(yaw / 2), math.cos(yaw / 2)), (0, 0, 0),
                            (0, 0, 9.8), 0.0), 0.0)
    assert math.degrees(engine._heading) == pytest.approx(expected_heading)


def _imu_full(stamp, q, w, a, covs, frame_id='imu_link'):
    msg = _imu(stamp, q, w, a, covs[0])
    msg.header.frame_id = frame_id
    msg.angular_velocity_covariance[0] = covs[1]
    msg.linear_acceleration_covariance[0] = covs[2]
    return msg


@settings(max_examples=40, deadline=None)
@given(frame_id=st.text(alphabet='abcdefgh_/', max_size=11),
       values=st.lists(st.tuples(stamps, st.tuples(floats, floats, floats, floats),
                                 st.tuples(floats, floats, floats),
                                 st.tuples(floats, floats, floats)), min_size=1, max_size=5))
def test_decode_imu_cdr_equals_the_rmw_serialisation(frame_id, values):
    """The array decoder reads rclpy's own CDR bytes back to the same values."""
    msgs = [_imu_full(stamp, q, w, a, (0.0, -1.0, 0.5), frame_id) for stamp, q, w, a in values]
    batch = decode_imu_cdr([serialize_message(m) for m in msgs])
    assert batch is not None and len(batch) == len(msgs)
    for k, m in enumerate(msgs):
        assert batch.stamps[k] == m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
        np.testing.assert_array_equal(batch.quaternion[k], [o.x, o.y, o.z, o.w])
        np.testing.assert_array_equal(batch.omega[k], [w.x, w.y, w.z])
        np.testing.assert_array_equal(batch.force[k], [a.x, a.y, a.z])
    assert batch.has_quaternion.all() and not batch.has_omega.any() and batch.has_force.all()


def test_decode_imu_cdr_declines_what_it_cannot_read():
    """Mixed frame-id lengths, big-endian CDR or a short buffer give None (decode one by one)."""
    a = serialize_message(_imu_full((1, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), (0, 0, 0), 'a'))
    b = serialize_message(_imu_full((1, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), (0, 0, 0),
                                    'imu_link_long'))
    assert decode_imu_cdr([a, b]) is None
    assert decode_imu_cdr([b'\x00\x00\x00\x00' + a[4:]]) is None
    # a later message's encapsulation or frame length differs, at the same total length
    assert decode_imu_cdr([a, a, b'\x00\x00\x00\x00' + a[4:]]) is None
    c = serialize_message(_imu_full((1, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), (0, 0, 0),
                                    'abc'))
    assert len(c) == len(a) and decode_imu_cdr([a, c]) is None and decode_imu_cdr([c, a]) is None
    assert decode_imu_cdr([a, a]) is not None and decode_imu_cdr([c, c]) is not None
    assert decode_imu_cdr([a[:20]]) is None
    assert decode_imu_cdr([]) is None


@pytest.mark.parametrize('overrides', [{}, {'heading.source': 'imu', 'time_source': 'receive'}])
def test_imu_batch_routing_equals_per_message_routing(overrides):
    """feed_imu_batch gives the counters and snapshots of feed, message by message."""
    rng = np.random.default_rng(3)
    msgs, receive = [], []
    for k in range(400):
        yaw = 0.7 + 1e-3 * k
        stamp = (100 + k // 20, (k % 20) * 50_000_000)
        covs = (-1.0 if 150 <= k < 160 else 0.0, -1.0 if k % 97 == 0 else 0.0, 0.0)
        w = tuple(rng.standard_normal(3) * 1e-3)
        if k == 222:
            w = (math.nan, 0.0, 0.0)
        msgs.append(_imu_full(stamp if k != 300 else (100 + 14, 0), (0, 0, math.sin(yaw / 2),
                                                                     math.cos(yaw / 2)),
                              w, (0.0, 0.0, 9.8), covs))
        receive.append(100.0 + 0.05 * k + 0.001)
    results = []
    for batched in (False, True):
        router, engine = _router(**overrides)
        snaps = []
        for first in range(0, len(msgs), 40):
            if 'heading.source' not in overrides:
                snaps += router.feed('heading', Float64(data=50.0), receive[first]).snapshots
                snaps += router.feed('speed', Float64(data=41.0), receive[first]).snapshots
            chunk = msgs[first:first + 40]
            if batched:
                batch = decode_imu_cdr([serialize_message(m) for m in chunk])
                snaps += router.feed_imu_batch(
                    batch, np.array(receive[first:first + 40])).snapshots
            else:
                for m, t in zip(chunk, receive[first:first + 40]):
                    snaps += router.feed('imu', m, t).snapshots
        results.append((engine.counters, [(s.stamp_s, s.radius_m, s.bound_m, s.flags)
                                          for s in snaps]))
    assert results[0] == results[1]
    counters, snaps = results[1]
    assert len(snaps) >= 15 and counters['imu.non_finite'] == 1


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=0.0, max_value=4e9, allow_nan=False))
def test_seconds_to_sec_nanosec_is_the_nearest_nanosecond(stamp_s):
    """(sec, nanosec) is normalised and within half a nanosecond (plus float error) of the time."""
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    assert 0 <= nanosec < 1_000_000_000
    assert abs((sec - math.floor(stamp_s)) + (nanosec * 1e-9 - (stamp_s - math.floor(stamp_s)))) \
        <= 0.5e-9 + 1e-15
