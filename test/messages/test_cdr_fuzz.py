# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""decode_imu_cdr on hostile bytes: never raises; what it decodes, rclpy decodes the same."""

from hypothesis import given, settings, strategies as st
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from navprop_ros.messages.cdr import decode_imu_cdr


def _raw(frame_id: str = 'imu_link') -> bytes:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1700000000, 5
    msg.header.frame_id = frame_id
    msg.orientation.w = 1.0
    msg.angular_velocity.x = 1e-3
    msg.linear_acceleration.z = 9.80665
    return bytes(serialize_message(msg))


def test_a_frame_length_of_two_gigabytes_is_declined_not_raised():
    """The crafted message of issue 24 (frame id length 2^31 + 5) is declined, not a TypeError."""
    raw = bytearray(_raw())
    raw[12:16] = (2**31 + 5).to_bytes(4, 'little')
    assert decode_imu_cdr([bytes(raw)]) is None


def _agrees_with_rclpy(raws: list[bytes]) -> None:
    """Check that a decoded batch holds what rclpy reads from each message."""
    batch = decode_imu_cdr(raws)
    if batch is None:
        return
    for k, raw in enumerate(raws):
        msg = deserialize_message(raw, Imu)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        assert batch.stamps[k] == stamp
        np.testing.assert_array_equal(batch.omega[k], [msg.angular_velocity.x,
                                                       msg.angular_velocity.y,
                                                       msg.angular_velocity.z])


@settings(max_examples=300, deadline=None)
@given(frame_len=st.integers(0, 2**32 - 1), cut=st.integers(0, 400),
       flips=st.lists(st.tuples(st.integers(0, 399), st.integers(0, 255)), max_size=4))
def test_random_lengths_cuts_and_flips_never_raise(frame_len, cut, flips):
    """Any frame-id length, truncation and byte flips: None or rclpy's own values."""
    raw = bytearray(_raw())
    raw[12:16] = frame_len.to_bytes(4, 'little')
    for position, value in flips:
        if position < len(raw):
            raw[position] = value
    raws = [bytes(raw[:cut]) if cut < len(raw) else bytes(raw), _raw()]
    batch = decode_imu_cdr(raws)
    assert batch is None or len(batch.stamps) == 2
    if batch is not None:
        _agrees_with_rclpy(raws)


def test_valid_layouts_still_decode():
    """Frame ids of every length up to 16: decoded, equal to rclpy's reading."""
    for n in range(17):
        raws = [_raw('f' * n)] * 3
        assert decode_imu_cdr(raws) is not None
        _agrees_with_rclpy(raws)
