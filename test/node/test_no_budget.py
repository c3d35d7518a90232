# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""No budget, no "all is well": update_needed true and the cause on /diagnostics (issue 24.1)."""

import os
import signal
import subprocess
import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64

from navprop_ros.messages.msgconv import time_msg
from navprop_ros.pipeline.routing import NO_ORIENTATION_CAUSE

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class _Listener:
    """Every ``update_needed`` and ``/diagnostics`` status the node published."""

    def __init__(self, harness):
        self.alerts = []
        self.statuses = []
        harness.helper.create_subscription(Bool, '/navprop/update_needed',
                                           lambda m: self.alerts.append(m.data), LATCHED)
        harness.helper.create_subscription(
            DiagnosticArray, '/diagnostics', lambda a: self.statuses.extend(a.status), QOS)

    def seen(self, level, text):
        """Return True once a status of ``level`` whose message holds ``text`` arrived."""
        return any(s.level == level and text in s.message for s in list(self.statuses))


def _imu(stamp_s, orientation):
    msg = Imu()
    msg.header.stamp = time_msg(stamp_s, Time)
    msg.orientation.w = 1.0
    if not orientation:
        msg.orientation_covariance[0] = -1.0  # REP-145: no orientation (a raw MEMS IMU)
    msg.linear_acceleration.z = 9.80665
    return msg


def _stream_until(h, pub_imu, done, *, orientation, what, timeout=20.0):
    """Publish IMU messages at about 50 Hz, stamped at the node's clock, until ``done()``."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        pub_imu.publish(_imu(h.node.get_clock().now().nanoseconds * 1e-9, orientation))
        time.sleep(0.02)


def _node(make_harness, values):
    h = make_harness({'input_qos': 'reliable', 'speed_timeout_s': 0.2, **values})
    listen = _Listener(h)
    pub_imu = h.helper.create_publisher(Imu, 'imu', QOS)
    h.wait_for(lambda: pub_imu.get_subscription_count() > 0
               and h.node.pub_diag.get_subscription_count() > 0
               and h.node.pub_alert.get_subscription_count() > 0, what='discovery')
    return h, listen, pub_imu


def test_imu_without_orientation_is_an_error_and_update_needed(make_harness):
    """heading.source imu, an IMU with orientation_covariance[0] = -1 (the rover's data_raw).

    The engine can never align: after heading_timeout_s the diagnostics are
    ERROR naming the cause and the fix, and update_needed is true, latched,
    and was never false (it used to be latched false, with WARN "waiting for
    heading to align" only, once the speed went stale).
    """
    h, listen, pub_imu = _node(make_harness, {'heading.source': 'imu',
                                              'heading_timeout_s': 0.5})
    _stream_until(h, pub_imu, lambda: listen.seen(DiagnosticStatus.ERROR, NO_ORIENTATION_CAUSE)
                  and listen.seen(DiagnosticStatus.WARN, 'speed stale'),
                  orientation=False, what='the no-orientation ERROR after the speed went stale')
    assert h.node.engine.counters['heading.no_orientation'] > 0
    assert h.node.last_snapshot is None
    assert listen.alerts and all(listen.alerts), listen.alerts
    late = []
    h.helper.create_subscription(Bool, '/navprop/update_needed',
                                 lambda m: late.append(m.data), LATCHED)
    h.wait_for(lambda: late, what='the latched update_needed')
    assert late == [True]
    error = next(s for s in listen.statuses if NO_ORIENTATION_CAUSE in s.message)
    assert error.message.startswith('no budget: the IMU has no orientation'), error.message
    assert 'set heading.source: odom or topic' in error.message


def test_update_needed_is_never_false_before_the_first_budget(make_harness):
    """heading.source topic and no heading: stale inputs used to publish update_needed false.

    Then a heading arrives, the budget aligns and its first snapshot is the
    first update_needed false.
    """
    h, listen, pub_imu = _node(make_harness, {'heading_timeout_s': 0.2})
    _stream_until(h, pub_imu, lambda: listen.seen(DiagnosticStatus.WARN, 'heading, speed stale'),
                  orientation=True, what='heading stale')
    assert listen.alerts and all(listen.alerts), listen.alerts
    assert not listen.seen(DiagnosticStatus.ERROR, 'no budget')  # the IMU has an orientation
    pub_heading = h.helper.create_publisher(Float64, 'heading', QOS)
    h.wait_for(lambda: pub_heading.get_subscription_count() > 0, what='heading discovery')
    pub_heading.publish(Float64(data=50.0))
    _stream_until(h, pub_imu, lambda: h.node.last_snapshot is not None and listen.alerts
                  and not listen.alerts[-1], orientation=True, what='the first budget')
    first_false = listen.alerts.index(False)
    assert all(listen.alerts[:first_false])


class _Process:
    """The node as a process on the test's domain, with a helper node spinning beside it."""

    def __init__(self, ros_context, *args):
        env = dict(os.environ, ROS_DOMAIN_ID=str(ros_context.get_domain_id()))
        self.proc = subprocess.Popen([sys.executable, '-m', 'navprop_ros.node', '--ros-args',
                                      *args], env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
        self.helper = rclpy.create_node('navprop_no_budget_watch', context=ros_context)
        self.executor = SingleThreadedExecutor(context=ros_context)
        self.executor.add_node(self.helper)
        threading.Thread(target=self.executor.spin, daemon=True).start()

    def close(self):
        """Stop the node (SIGINT); return its output."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.executor.shutdown()
        self.helper.destroy_node()
        return self.proc.stdout.read()


def test_node_process_without_orientation_says_no_budget(ros_context):
    """The node as a process, over DDS: the same ERROR and update_needed true, never false."""
    node = _Process(ros_context, '-p', 'heading.source:=imu', '-p', 'heading_timeout_s:=0.5',
                    '-p', 'speed_timeout_s:=0.2', '-p', 'input_qos:=reliable')
    try:
        helper = node.helper
        alerts, statuses = [], []
        helper.create_subscription(Bool, '/navprop/update_needed',
                                   lambda m: alerts.append(m.data), LATCHED)
        helper.create_subscription(DiagnosticArray, '/diagnostics',
                                   lambda a: statuses.extend(a.status), QOS)
        pub_imu = helper.create_publisher(Imu, 'imu', QOS)
        deadline = time.monotonic() + 30.0
        while not any(s.level == DiagnosticStatus.ERROR and NO_ORIENTATION_CAUSE in s.message
                      for s in list(statuses)):
            assert node.proc.poll() is None, 'the node exited'
            assert time.monotonic() < deadline, 'no ERROR naming the cause'
            if pub_imu.get_subscription_count():
                pub_imu.publish(_imu(helper.get_clock().now().nanoseconds * 1e-9, False))
            time.sleep(0.02)
        while not alerts and time.monotonic() < deadline:
            time.sleep(0.02)
        assert alerts and all(alerts), alerts
    finally:
        log = node.close()
    assert 'no budget after heading_timeout_s = 0.5 s: the IMU has no orientation' in log, log
    assert 'update_needed -> false' not in log, log
