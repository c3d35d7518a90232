# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fault tests on real rclpy/DDS: bad values, clock resets, late publishers."""

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from feeder import Feeder, QOS
from navprop_ros.core.sensors.units import KNOT
from navprop_ros.messages.msgconv import time_msg

V80 = 80 * KNOT


def _diag_values(store):
    def on_diag(array):
        for status in array.status:
            if status.hardware_id == 'navprop':
                store['values'] = {kv.key: kv.value for kv in status.values}
                store['level'] = status.level
                store['message'] = status.message
    return on_diag


def test_bad_values_are_rejected_counted_and_the_node_keeps_publishing(make_harness):
    """NaN, REP-145 -1 covariance, non-unit quaternion, bad speed and heading."""
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable', 'speed.max_mps': 60.0})
    store = {}
    h.helper.create_subscription(DiagnosticArray, '/diagnostics', _diag_values(store),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    feed = Feeder(h, lambda t: (50.0, V80))
    feed.clock(0.0)
    feed.run_until(10.0)
    node = h.node
    t = feed.t
    stamp = time_msg(t, Time)

    nan_imu = Imu()
    nan_imu.header.stamp = stamp
    nan_imu.orientation.w = 1.0
    nan_imu.angular_velocity.x = math.nan
    feed.pub_imu.publish(nan_imu)

    quat = Imu()
    quat.header.stamp = time_msg(t + 0.1, Time)
    quat.orientation.w = 2.0
    feed.pub_imu.publish(quat)

    unknown = Imu()  # REP-145: no orientation; accepted, tilt kept
    unknown.header.stamp = time_msg(t + 0.2, Time)
    unknown.orientation_covariance[0] = -1.0
    feed.pub_imu.publish(unknown)

    feed.pub_speed.publish(Float64(data=-3.0))
    feed.pub_speed.publish(Float64(data=1e4))
    feed.pub_speed.publish(Float64(data=math.inf))
    feed.pub_heading.publish(Float64(data=400.0))
    h.wait_for(lambda: node.received['imu'] >= 24 and node.received['speed'] >= 24
               and node.received['heading'] >= 22, what='bad messages received')
    counters = node.engine.counters
    assert counters['imu.non_finite'] == 1
    assert counters['imu.non_unit_quaternion'] == 1
    assert counters['speed.speed_out_of_range'] == 2
    assert counters['speed.non_finite'] == 1
    assert counters['heading.heading_wrapped'] == 1
    feed.t = round(t + 0.5, 9)
    feed.run_until(20.0)
    h.wait_for(lambda: store.get('values', {}).get('budget_stamp_s', '').startswith('20.'),
               what='publishing after bad input')
    values = store['values']
    assert values['count.imu.non_unit_quaternion'] == '1'
    assert int(values['rejected_total']) >= 5
    assert math.isfinite(float(values['radius_m']))


def test_bag_loop_is_a_new_time_base_not_a_restart(make_harness):
    """/clock and the IMU stamps going back (a bag loop): the budget is kept, ERROR held.

    It restarted the budget from alignment (issue 24): the radius fell to
    that of a fresh alignment and update_needed cleared.
    """
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable'})
    store = {}
    h.helper.create_subscription(DiagnosticArray, '/diagnostics', _diag_values(store),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    feed = Feeder(h, lambda t: (50.0, V80))
    feed.clock(0.0)
    feed.run_until(300.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 300.0 - 1e-6,
               what='budget at 300 s')
    before = node.last_snapshot
    feed.t = 0.0
    feed.clock(0.0)
    feed.run_until(8.0)
    assert node.engine.counters['clock_reset'] == 0
    assert node.engine.counters['time_base.discontinuity'] == 1
    h.wait_for(lambda: node.last_snapshot.stamp_s <= 8.0, what='budget on the new time base')
    assert node.last_snapshot.elapsed_s > before.elapsed_s
    assert node.last_snapshot.bound_m >= before.bound_m
    assert node.last_snapshot.update_needed
    h.wait_for(lambda: store.get('level') == b'\x02' and 'new bag' in store['message'],
               what='ERROR naming the new time base')


def test_first_clock_message_is_where_the_clock_starts_not_a_jump(make_harness):
    """A sim-time node reads 0 until /clock: the first message at 1.7e9 s restarts nothing.

    It restarted the budget with "[ERROR] clock jumped ahead from 0.000 s to
    1700000001.500 s" on every start; a later jump of the stamps beyond max_future_s
    is a new time base (issue 24), never a restart.
    """
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable'})
    feed = Feeder(h, lambda t: (50.0, V80))
    time.sleep(0.6)  # the node's 0.2-s health timer reads its clock before any /clock
    assert h.node.get_clock().now().nanoseconds == 0
    feed.t = 1700000001.5
    feed.clock(feed.t)
    feed.run_until(1700000060.0)
    engine = h.node.engine
    assert engine.counters['clock_reset'] == 0
    assert engine.counters['aligned'] == 1
    h.wait_for(lambda: h.node.last_snapshot is not None
               and h.node.last_snapshot.elapsed_s >= 50.0, what='budget since the start')
    feed.t = round(feed.t + 2 * 86400.0, 9)  # beyond max_future_s = 86400 s
    feed.clock(feed.t)
    feed.run_until(feed.t + 5.0)
    assert engine.counters['clock_reset'] == 0
    assert engine.counters['time_base.discontinuity'] == 1


def test_node_started_before_its_publishers_and_publishers_that_come_and_go(make_harness):
    """Late publishers are discovered; a publisher that leaves and returns is picked up."""
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable'})
    node = h.node
    helper = h.helper
    clock = helper.create_publisher(Clock, '/clock', QOS)
    first = helper.create_publisher(Imu, 'imu', QOS)
    h.wait_for(lambda: first.get_subscription_count() > 0, what='discovery of a late publisher')
    msg = Imu()
    msg.orientation.w = 1.0
    clock.publish(Clock(clock=time_msg(1.0, Time)))
    msg.header.stamp = time_msg(1.0, Time)
    first.publish(msg)
    h.wait_for(lambda: node.received['imu'] >= 1, what='first message')
    helper.destroy_publisher(first)
    again = helper.create_publisher(Imu, 'imu', QOS)
    h.wait_for(lambda: again.get_subscription_count() > 0, what='rediscovery')
    msg.header.stamp = time_msg(2.0, Time)
    again.publish(msg)
    h.wait_for(lambda: node.received['imu'] >= 2, what='message from the returned publisher')
    assert node.engine.counters['imu.accepted'] == 2
