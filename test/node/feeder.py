# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Publish a simulated constant- or piecewise-heading run to the node, with /clock.

And read its outputs back: :func:`record_outputs`, :func:`stamp_ns`.
"""

import math

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

from navprop_ros.messages.msgconv import time_msg

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def stamp_ns(msg):
    """Return a stamped message's header stamp, ns."""
    return msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec


def record_outputs(h, topics, qos, *publishers):
    """Subscribe the harness's helper to ``topics`` ({name: type}); return the lists they fill.

    Waits until every topic has a publisher and each of the node's ``publishers``
    (``h.node.pub_*``) has matched a subscriber, so that no tick is missed.
    """
    got = {topic: [] for topic in topics}
    for topic, kind in topics.items():
        h.helper.create_subscription(kind, topic, got[topic].append, qos)
    h.wait_for(lambda: all(h.helper.count_publishers(t) for t in topics) and
               all(p.get_subscription_count() > 0 for p in publishers), what='output discovery')
    return got


class Feeder:
    """Drive the harness' node through simulated time.

    ``profile(t) -> (heading_deg, speed_mps)`` gives the trajectory.
    """

    def __init__(self, harness, profile, rate_hz=2.0):
        self.h = harness
        self.profile = profile
        self.rate_hz = rate_hz
        helper = harness.helper
        self.pub_clock = helper.create_publisher(Clock, '/clock', QOS)
        self.pub_imu = helper.create_publisher(Imu, 'imu', QOS)
        self.pub_heading = helper.create_publisher(Float64, 'heading', QOS)
        self.pub_speed = helper.create_publisher(Float64, 'speed', QOS)
        self.pub_fix = helper.create_publisher(NavSatFix, 'fix', QOS)
        self.t = 0.0
        self.sent = 0
        node = harness.node
        harness.wait_for(lambda: all(node.count_publishers(t) for t in
                                     ('/clock', 'imu', 'heading', 'speed')) and
                         self.pub_imu.get_subscription_count() > 0 and
                         self.pub_clock.get_subscription_count() > 0,
                         what='discovery')

    def _imu(self, stamp, heading_deg):
        msg = Imu()
        msg.header.stamp = stamp
        msg.header.frame_id = 'base_link'
        yaw = math.radians(90.0 - heading_deg)  # ENU yaw of a true heading
        msg.orientation.z = math.sin(yaw / 2)
        msg.orientation.w = math.cos(yaw / 2)
        msg.linear_acceleration.z = 9.80665
        return msg

    def clock(self, t):
        """Publish /clock at ``t`` and wait until the node's clock shows it."""
        self.pub_clock.publish(Clock(clock=time_msg(t, Time)))
        self.h.wait_for(lambda: self.h.node.get_clock().now().nanoseconds >= int(t * 1e9) - 1000,
                        what=f'/clock {t}')

    def run_until(self, t_end, *, batch=20, imu=True):
        """Publish samples at ``rate_hz`` up to ``t_end`` (s of simulated time)."""
        node = self.h.node
        step = 1.0 / self.rate_hz
        count = 0
        while self.t <= t_end + 1e-9:
            t = self.t
            heading, speed = self.profile(t)
            self.pub_clock.publish(Clock(clock=time_msg(t, Time)))
            stamp = time_msg(t, Time)
            if imu:
                self.pub_imu.publish(self._imu(stamp, heading))
            self.pub_heading.publish(Float64(data=heading))
            self.pub_speed.publish(Float64(data=speed))
            self.sent += 1
            count += 1
            self.t = round(t + step, 9)
            if count % batch == 0:
                target = self.sent
                self.h.wait_for(lambda: node.received['speed'] >= target, what='catch-up')
        target = self.sent
        self.h.wait_for(lambda: node.received['speed'] >= target, what='catch-up')

    def fix(self, sigma_m=None, latitude_deg=45.0):
        """Publish a fix at the current time (covariance sigma^2 I, or unknown)."""
        msg = NavSatFix()
        msg.header.stamp = time_msg(self.t, Time)
        msg.status.status = 0
        msg.latitude = latitude_deg
        if sigma_m is not None:
            msg.position_covariance = [sigma_m ** 2, 0.0, 0.0, 0.0, sigma_m ** 2, 0.0,
                                       0.0, 0.0, sigma_m ** 2]
            msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        before = self.h.node.engine.counters['fix.accepted']
        self.pub_fix.publish(msg)
        self.h.wait_for(lambda: self.h.node.engine.counters['fix.accepted'] > before,
                        what='fix')
