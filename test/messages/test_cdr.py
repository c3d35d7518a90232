# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""messages.cdr: the encoders against rosbags' serialiser, round-tripped through a bag."""

import struct

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.messages.cdr import (decode_float64_value_cdr, decode_imu_cdr, encode_bool_cdr,
                                      encode_diagnostics_cdr, encode_float64_cdr,
                                      encode_float64_value_cdr, encode_imu_cdr,
                                      encode_pose_covariance_cdr)
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.messages.diagnostics import budget_status, BudgetStatus
from navprop_ros.bags.bagio import TYPESTORE

T = TYPESTORE.types
COV = (np.diag([1e-6, 1e-6, 1e-5]), np.diag([4e-10] * 3), np.diag([-1.0, 0.0, 0.0]))


def _reference(stamp_ns, q, w, a, frame_id):
    vec = T['geometry_msgs/msg/Vector3']
    msg = T['sensor_msgs/msg/Imu'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=int(stamp_ns // 10 ** 9), nanosec=int(stamp_ns % 10 ** 9)), frame_id=frame_id),
        orientation=T['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        orientation_covariance=COV[0].reshape(-1),
        angular_velocity=vec(x=w[0], y=w[1], z=w[2]),
        angular_velocity_covariance=COV[1].reshape(-1),
        linear_acceleration=vec(x=a[0], y=a[1], z=a[2]),
        linear_acceleration_covariance=COV[2].reshape(-1))
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))


@pytest.mark.parametrize('frame_id', ['', 'imu', 'imu_link', 'a_frame_of_16_ch'])
def test_imu_rows_are_the_serialisers_bytes(frame_id):
    """Every row equals rosbags' CDR of the same message, for frame ids of any padding."""
    rng = np.random.default_rng(3)
    n = 7
    stamps = 1_700_000_000 * 10 ** 9 + rng.integers(0, 10 ** 12, n)
    q, w, a = rng.standard_normal((n, 4)), rng.standard_normal((n, 3)), rng.standard_normal((n, 3))
    rows = encode_imu_cdr(stamps, q, w, a, frame_id=frame_id, covariances=COV)
    for k in range(n):
        assert rows[k].tobytes() == _reference(stamps[k], q[k], w[k], a[k], frame_id)
    batch = decode_imu_cdr([r.tobytes() for r in rows])
    assert np.array_equal(batch.quaternion, q) and np.array_equal(batch.force, a)
    assert batch.has_quaternion.all() and not batch.has_force.any()  # -1: absent (REP-145)


def test_bag_round_trip(tmp_path):
    """Encoded Imu and Float64 rows written to an MCAP bag read back with their values."""
    n = 5
    stamps = 1_700_000_000 * 10 ** 9 + np.arange(n) * 100_000_000
    q = np.tile([0.0, 0.0, 0.5 ** 0.5, 0.5 ** 0.5], (n, 1))
    w = np.arange(3 * n, dtype=float).reshape(n, 3) * 1e-5
    a = np.tile([0.1, -0.2, 9.8], (n, 1))
    values = np.array([50.0, -1.5, 1e-300, np.inf, 359.999999])
    imu = encode_imu_cdr(stamps, q, w, a, frame_id='imu_link', covariances=COV)
    head = encode_float64_cdr(values)
    writer = Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    c_imu = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=TYPESTORE)
    c_head = writer.add_connection('/heading', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    for k in range(n):
        writer.write(c_imu, int(stamps[k]), imu[k].tobytes())
        writer.write(c_head, int(stamps[k]), head[k].tobytes())
    writer.close()
    got = {'/imu': [], '/heading': []}
    with AnyReader([tmp_path / 'bag'], default_typestore=TYPESTORE) as reader:
        for conn, t_ns, raw in reader.messages():
            got[conn.topic].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    assert [m.data for _, m in got['/heading']] == values.tolist()
    for k, (t_ns, msg) in enumerate(got['/imu']):
        assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == stamps[k] == t_ns
        assert msg.header.frame_id == 'imu_link'
        assert [msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z] == \
            w[k].tolist()
        assert msg.orientation.z == q[k, 2] and msg.linear_acceleration.z == 9.8
        assert np.array_equal(msg.orientation_covariance, COV[0].reshape(-1))


def _diagnostics_reference(sec, nanosec, status, frame_id):
    msg = T['diagnostic_msgs/msg/DiagnosticArray'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nanosec), frame_id=frame_id),
        status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=status.level, name=status.name, message=status.message,
            hardware_id=status.hardware_id,
            values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in status.values])])
    return bytes(TYPESTORE.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray'))


def _budget():
    snapshot = Snapshot(stamp_s=12.5, elapsed_s=12.5, cov_pos=np.eye(3), cov_att=np.eye(3) * 1e-8,
                        radius_m=2.45, bound_m=2.45, time_to_update_s=float('inf'),
                        update_needed=False, terms={'gyro_bias_x': 1.0, 'gyro_bias_y': 0.5},
                        heading_rad=0.3, speed_mps=4.0, flags=('time_jump',))
    return budget_status(snapshot, threshold_m=100.0, quantity='bound', stale={'speed': 'WARN'},
                         counters={'imu.accepted': 12000, 'imu.non_finite': 3},
                         rates={'imu': 1000.0}, latencies_ms=[1.0, 2.5])


@pytest.mark.parametrize('text', ['', 'a', 'ab', 'abc', 'abcd', 'deg \u00b0 \u00e9'])
def test_diagnostics_are_the_serialisers_bytes(text):
    """The /diagnostics encoder writes rosbags' CDR, for strings of every padding and UTF-8."""
    statuses = [BudgetStatus(level=level, message=text, values=values) for level, values in (
        (0, ()), (1, ((text, text),)), (2, (('k', text), (text + 'x', 'v' + text), ('z', ''))))]
    statuses.append(_budget())
    for status in statuses:
        for frame_id in ('', text):
            assert encode_diagnostics_cdr(1_700_000_000, 999_999_999, status,
                                          frame_id=frame_id) == \
                _diagnostics_reference(1_700_000_000, 999_999_999, status, frame_id)


def test_diagnostics_read_back_by_rclpy():
    """The rclpy deserialiser reads the budget's status back: level, strings, every key-value."""
    status = _budget()
    msg = deserialize_message(encode_diagnostics_cdr(7, 42, status), DiagnosticArray)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 42, '')
    (got,) = msg.status
    assert got.level == bytes([status.level]) and got.message == status.message
    assert (got.name, got.hardware_id) == (status.name, status.hardware_id)
    assert [(kv.key, kv.value) for kv in got.values] == list(status.values)
    assert len(status.values) > 20 and status.level == 1


@pytest.mark.parametrize('frame_id', ['', 'a', 'map', 'odom', 'base_link', 'frame_1234'])
def test_pose_covariance_is_the_serialisers_bytes(frame_id):
    """The ~/covariance encoder writes rosbags' CDR for frame ids of every padding."""
    pose = (1.5, -2.25, 3.0, 0.0, 0.0, 0.0, 1.0)
    cov = np.arange(36, dtype=float) * 1.25 - 7.0
    msg = T['geometry_msgs/msg/PoseWithCovarianceStamped'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=1_700_000_000, nanosec=123_456_789), frame_id=frame_id),
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=pose[0], y=pose[1], z=pose[2]),
                orientation=T['geometry_msgs/msg/Quaternion'](
                    x=pose[3], y=pose[4], z=pose[5], w=pose[6])),
            covariance=cov))
    assert encode_pose_covariance_cdr(1_700_000_000, 123_456_789, frame_id, pose, cov.tolist()) \
        == bytes(TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/PoseWithCovarianceStamped'))


@pytest.mark.parametrize('value', [0.0, -1.5, 5556.0, float('inf')])
def test_float64_and_bool_are_the_serialisers_bytes(value):
    """One Float64 (the radius, bound and time to update) and one Bool (the alert)."""
    assert encode_float64_value_cdr(value) == bytes(
        TYPESTORE.serialize_cdr(T['std_msgs/msg/Float64'](data=value), 'std_msgs/msg/Float64'))
    for flag in (False, True):
        assert encode_bool_cdr(flag) == bytes(
            TYPESTORE.serialize_cdr(T['std_msgs/msg/Bool'](data=flag), 'std_msgs/msg/Bool'))


@pytest.mark.parametrize('value', [0.0, -0.0, -1.5, 5556.0, 5e-324, float('inf'),
                                   float('-inf'), float('nan')])
def test_float64_value_read_back_bit_for_bit(value):
    """Ours and rosbags' little-endian Float64 decode to the same bits; big-endian is refused.

    A big-endian (or truncated) message gives None, and rosbags'
    deserialiser, which the replay then uses, reads the value.
    """
    name = 'std_msgs/msg/Float64'
    bits = struct.pack('<d', value)
    msg = T[name](data=value)
    little = bytes(TYPESTORE.serialize_cdr(msg, name))
    for raw in (encode_float64_value_cdr(value), little):
        decoded = decode_float64_value_cdr(raw)
        assert decoded is not None and struct.pack('<d', decoded) == bits
    big = bytes(TYPESTORE.serialize_cdr(msg, name, little_endian=False))
    assert big[:4] == bytes(4) and big != little
    assert decode_float64_value_cdr(big) is None and decode_float64_value_cdr(little[:11]) is None
    assert struct.pack('<d', TYPESTORE.deserialize_cdr(big, name).data) == bits
