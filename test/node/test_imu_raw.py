# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's serialised IMU path: layouts the batch decoder refuses, and bytes that are no Imu."""

from builtin_interfaces.msg import Time
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from navprop_ros.messages.msgconv import time_msg

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _node_with_heading(make_harness):
    """Return the harness of a reliable-input node given one heading, an IMU publisher, now."""
    h = make_harness({'input_qos': 'reliable'})
    pub_imu = h.helper.create_publisher(Imu, 'imu', QOS)
    pub_heading = h.helper.create_publisher(Float64, 'heading', QOS)
    h.wait_for(lambda: pub_imu.get_subscription_count() > 0
               and pub_heading.get_subscription_count() > 0, what='discovery')
    pub_heading.publish(Float64(data=50.0))
    h.wait_for(lambda: h.node.engine.counters['heading.accepted'] == 1, what='heading')
    return h, pub_imu, h.node.get_clock().now().nanoseconds * 1e-9


def test_mixed_layouts_and_bad_bytes_are_handled_one_by_one(make_harness):
    """Frame ids of two lengths and a message that is not CDR Imu, in one queue.

    The CDR batch decoder refuses a batch whose layouts differ, so it is
    deserialised and handled one by one: every good sample is accepted (the
    same accounting as the batch path), the bad one is counted as
    ``imu.conversion_error`` and the node keeps running and accepts more.
    """
    h, pub_imu, start = _node_with_heading(make_harness)
    node = h.node

    def imu(k):
        msg = Imu()
        msg.header.stamp = time_msg(start + 0.01 * k, Time)
        msg.header.frame_id = 'imu' if k % 2 else 'imu_link'
        msg.orientation.w = 1.0
        msg.linear_acceleration.z = 9.80665
        return msg

    for k in range(40):
        pub_imu.publish(imu(k))
        if k == 20:
            pub_imu.publish(b'\x00\x01\x00\x00' + serialize_message(Imu())[4:40])
    h.wait_for(lambda: node.engine.counters['imu.accepted'] == 40
               and node.engine.counters['imu.conversion_error'] == 1, what='40 good, 1 bad')
    for k in range(40, 50):
        pub_imu.publish(imu(k))
    h.wait_for(lambda: node.engine.counters['imu.accepted'] == 50, what='10 more')
    assert node.received['imu'] == 51
    refused = {key: n for key, n in node.engine.counters.items()
               if key.startswith('imu.') and key not in ('imu.accepted', 'imu.conversion_error')}
    assert not refused, refused


def test_a_crafted_frame_length_is_counted_and_the_node_goes_on(make_harness):
    """An Imu whose frame-id length field says 2^31 + 5 bytes (any DDS peer can send it).

    It used to raise TypeError in the batch decoder and end the node; now it is
    declined by the decoder, refused by the deserialiser and counted as
    ``imu.conversion_error``, and the samples after it are accepted.
    """
    h, pub_imu, start = _node_with_heading(make_harness)
    node = h.node
    good = Imu()
    good.header.stamp = time_msg(start, Time)
    good.orientation.w = 1.0
    good.linear_acceleration.z = 9.80665
    crafted = bytearray(serialize_message(good))
    crafted[12:16] = (2**31 + 5).to_bytes(4, 'little')
    pub_imu.publish(bytes(crafted))
    h.wait_for(lambda: node.engine.counters['imu.conversion_error'] == 1, what='the crafted one')
    for k in range(1, 11):
        good.header.stamp = time_msg(start + 0.01 * k, Time)
        pub_imu.publish(good)
    h.wait_for(lambda: node.engine.counters['imu.accepted'] == 10, what='10 good after it')
