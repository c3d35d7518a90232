# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Attacks on the real node over DDS (issue 15), shared by the tests and bench/attack.py.

Each attack takes ``make(values) -> Harness`` (test/node/conftest.py: the node
spinning on a private ROS domain) or starts the node as a process, plays a
hostile or broken publisher, and raises AssertionError if the node is
silenced or fooled. :data:`ATTACKS` lists them by name.
"""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped, Vector3Stamped
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, NavSatFix, Temperature
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from feeder import Feeder
from navprop_ros.core.sensors.units import KNOT
from navprop_ros.messages.msgconv import time_msg

V80 = 80 * KNOT
_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Watch:
    """Record the node's diagnostics, covariance outputs and its ERROR log lines."""

    def __init__(self, harness):
        helper = harness.helper
        self.diag = []
        self.cov_stamps = []
        self.errors = []
        helper.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, _QOS)
        helper.create_subscription(PoseWithCovarianceStamped, '/navprop/covariance',
                                   self._on_cov, _QOS)
        helper.create_subscription(Log, '/rosout', self._on_log, _QOS)
        harness.wait_for(lambda: harness.node.pub_cov.get_subscription_count() > 0,
                         what='output discovery')

    def _on_diag(self, array):
        for status in array.status:
            if status.hardware_id == 'navprop':
                self.diag.append((time.monotonic(), status.level[0], status.message,
                                  {kv.key: kv.value for kv in status.values}))

    def _on_cov(self, msg):
        self.cov_stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)

    def _on_log(self, msg):
        if msg.name == 'navprop' and msg.level >= 40:
            self.errors.append(msg.msg)

    def last(self):
        """Return the latest (level, message, values) of the diagnostics."""
        return self.diag[-1][1:]


def _imu(stamp, *, omega=(0.0, 0.0, 0.0), force=(0.0, 0.0, 9.80665), heading_deg=50.0):
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = 'imu'
    yaw = math.radians(90.0 - heading_deg)
    msg.orientation.z, msg.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = omega
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = force
    return msg


def _trigger(harness, name):
    client = harness.helper.create_client(Trigger, f'/navprop/{name}')
    assert client.wait_for_service(timeout_sec=5.0)
    return client.call(Trigger.Request(), timeout_sec=5.0)


def _set(harness, **values):
    setter = harness.helper.create_client(SetParameters, '/navprop/set_parameters')
    assert setter.wait_for_service(timeout_sec=5.0)
    params = [Parameter(k.replace('__', '.'), value=v).to_parameter_msg()
              for k, v in values.items()]
    return setter.call(SetParameters.Request(parameters=params), timeout_sec=10.0).results


def _sim(make, **values):
    h = make({'use_sim_time': True, 'input_qos': 'reliable', **values})
    watch = Watch(h)
    feed = Feeder(h, lambda t: (50.0, V80))
    feed.clock(0.0)
    return h, watch, feed


# -- 1: time attacks ----------------------------------------------------------------------
def future_stamp_wall_clock(make):
    """One IMU message 1e6 s ahead of the wall clock: refused, counted, no stall."""
    h = make({'input_qos': 'reliable'})
    watch = Watch(h)
    node = h.node
    pubs = {role: h.helper.create_publisher(kind, role, _QOS)
            for role, kind in (('imu', Imu), ('heading', Float64), ('speed', Float64))}
    h.wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()),
               what='discovery')

    def burst(seconds, bad=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            pubs['heading'].publish(Float64(data=50.0))
            pubs['speed'].publish(Float64(data=V80))
            pubs['imu'].publish(_imu(node.get_clock().now().to_msg()))
            if bad is not None:
                pubs['imu'].publish(bad)
                bad = None
            time.sleep(0.05)
    now = node.get_clock().now().nanoseconds * 1e-9
    burst(1.5)
    h.wait_for(lambda: node.engine.started, what='alignment')
    burst(3.0, bad=_imu(time_msg(now + 1e6, Time)))
    counters = node.engine.counters
    assert counters['imu.future_stamp'] == 1, counters
    assert counters['imu.time_backwards'] == 0, counters
    assert counters['imu.accepted'] >= 40, counters
    h.wait_for(lambda: watch.cov_stamps and abs(watch.cov_stamps[-1] - time.time()) < 3.0,
               what='outputs near the wall clock after the attack')


def gap_bounded_and_clock_jump(make):
    """/clock and stamps jump together: +3000 s is propagated; +1e6 s is a new time base.

    The new time base (issue 24) keeps the budget and holds update_needed
    with ERROR until a fix; it does not restart the budget.
    """
    h, watch, feed = _sim(make)
    feed.run_until(60.0)
    h.wait_for(lambda: 60.0 in [round(s, 3) for s in watch.cov_stamps], what='tick at 60 s')
    before = len(watch.cov_stamps)
    feed.t = 3060.0
    started = time.monotonic()
    feed.run_until(3062.0)
    h.wait_for(lambda: watch.cov_stamps and watch.cov_stamps[-1] >= 3062.0 - 1e-6,
               what='tick after the gap')
    took = time.monotonic() - started
    # the step-by-step propagation published 3000 ticks and took tens of seconds
    assert len(watch.cov_stamps) - before <= 5, len(watch.cov_stamps) - before
    assert took < 8.0, took
    assert h.node.engine.counters['time_jump'] >= 1
    snap = h.node.last_snapshot
    assert snap.elapsed_s == pytest_approx(3062.0, 1.0)
    # a jump beyond max_future_s (86400 s by default): after NEW_BASE_SAMPLES samples a new
    # time base, said as ERROR; the budget goes on from where it was
    feed.t = 3062.0 + 1e6
    feed.run_until(3062.0 + 1e6 + 8.0)
    h.wait_for(lambda: h.node.last_snapshot is not None
               and h.node.last_snapshot.stamp_s > 1e6, what='budget at the new time')
    h.wait_for(lambda: any('IMU stamps jumped' in e for e in watch.errors),
               what='ERROR log of the new time base')
    assert h.node.last_snapshot.elapsed_s > 3062.0
    assert h.node.last_snapshot.bound_m >= snap.bound_m
    assert h.node.last_snapshot.update_needed


def pytest_approx(expected, tol):
    """Return an object equal to numbers within ``tol`` of ``expected``."""
    class _Near:
        def __eq__(self, other):
            return abs(other - expected) <= tol

        def __repr__(self):
            return f'{expected} +- {tol}'
    return _Near()


def realign_after_clock_ran_ahead(make):
    """One IMU 30 s ahead (a plausible gap) pushes the clock ahead; ~/realign recovers."""
    h, watch, feed = _sim(make)
    feed.run_until(30.0)
    node = h.node
    feed.pub_imu.publish(_imu(time_msg(feed.t + 30.0, Time)))
    h.wait_for(lambda: node.engine.now >= feed.t + 29.0, what='clock ahead')
    feed.run_until(35.0)
    assert node.engine.counters['imu.time_backwards'] > 0
    assert _trigger(h, 'realign').success
    backwards = node.engine.counters['imu.time_backwards']
    feed.run_until(45.0)
    assert node.engine.counters['imu.time_backwards'] == backwards
    h.wait_for(lambda: node.last_snapshot is not None and node.last_snapshot.stamp_s <= 46.0,
               what='budget restarted at the live time')
    assert node.last_snapshot.elapsed_s < 11.0
    assert _trigger(h, 'reset').success
    reset_at = node.engine.grid.model_time
    feed.run_until(49.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 48.0, what='after reset')
    assert node.last_snapshot.elapsed_s == pytest_approx(
        node.last_snapshot.stamp_s - reset_at, 1e-6)


# -- 2: huge but finite IMU values ---------------------------------------------------------
def huge_imu_values_full_model(make):
    """1e308 rates and forces with model: full: refused as out_of_range; no exit, no "ok"."""
    h, watch, feed = _sim(make, model='full')
    feed.run_until(10.0)
    node = h.node
    for k in range(30):
        t = time_msg(feed.t + 0.01 * k, Time)
        feed.pub_imu.publish(_imu(t, omega=(1e308, -1e308, 1e308), force=(1e308, 1e308, 0)))
    h.wait_for(lambda: node.engine.counters['imu.out_of_range'] == 30, what='refusals')
    feed.t = round(feed.t + 0.5, 9)
    feed.run_until(20.0)
    h.wait_for(lambda: watch.cov_stamps and watch.cov_stamps[-1] >= 20.0 - 1e-6,
               what='outputs after the attack')
    assert math.isfinite(node.last_snapshot.radius_m)
    assert node.engine.counters['internal.non_finite_covariance'] == 0


def non_finite_covariance_recovers(make):
    """Limits raised out of the way: the overflow is an internal error, ERROR, then recovery."""
    h, watch, feed = _sim(make, model='full', **{'imu.max_rate_rps': 1e300,
                                                 'imu.max_force_mps2': 1e300})
    feed.run_until(10.0)
    node = h.node
    for k in range(30):
        t = time_msg(feed.t + 0.01 * k, Time)
        feed.pub_imu.publish(_imu(t, omega=(1e299, -1e299, 1e299), force=(1e299, 1e299, 0)))
    h.wait_for(lambda: node.engine.counters['imu.accepted'] >= 51, what='huge samples taken')
    feed.t = round(feed.t + 0.5, 9)
    feed.run_until(14.0)
    assert node.engine.counters['internal.non_finite_covariance'] >= 1
    h.wait_for(lambda: any(d[1] == 2 and 'internal error' in d[2] for d in watch.diag),
               what='internal error as ERROR')
    # /rosout is a topic of its own: the log may arrive after the diagnostics
    h.wait_for(lambda: any('internal error' in e for e in watch.errors),
               what='internal error logged')
    assert not any(d[2].startswith('ok') and 'inf' in d[3].get('time_to_update_s', '')
                   and d[1] == 0 for d in watch.diag[-3:])
    feed.run_until(20.0)
    h.wait_for(lambda: node.last_snapshot is not None and node.last_snapshot.stamp_s >= 20.0
               - 1e-6, what='budget after recovery')
    assert math.isfinite(node.last_snapshot.radius_m)


# -- 4: invalid fixes ---------------------------------------------------------------------
def invalid_fixes(make):
    """Refuse NaN or out-of-range positions; floor a zero covariance at 0.1 m."""
    h, watch, feed = _sim(make)
    feed.run_until(300.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 300.0 - 1e-6,
               what='budget at 300 s')
    radius = node.last_snapshot.radius_m
    assert radius > 100.0

    def fix(lat, cov):
        msg = NavSatFix()
        msg.header.stamp = time_msg(feed.t, Time)
        msg.status.status = 0  # STATUS_FIX
        msg.latitude, msg.longitude, msg.altitude = lat, 10.0, 100.0
        msg.position_covariance = [float(v) for v in cov]
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_KNOWN
        feed.pub_fix.publish(msg)
    eye = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    fix(math.nan, eye)
    fix(91.0, eye)
    h.wait_for(lambda: node.engine.counters['fix.bad_position'] == 2, what='refused fixes')
    feed.run_until(302.0)
    assert node.last_snapshot.radius_m >= radius
    assert node.engine.counters['fix.accepted'] == 0
    fix(45.0, [0.0] * 9)  # stamped at the next IMU sample: it waits for it (issue 24)
    feed.run_until(304.0)
    h.wait_for(lambda: node.engine.counters['fix.covariance_floored'] == 1, what='floored')
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 304.0 - 1e-6, what='after the fix')
    # the fix's own term: 0.1 m per axis, sqrt(0.1^2 + 0.1^2) horizontally
    fix_term = node.last_snapshot.terms['position_update']
    assert abs(fix_term - math.sqrt(0.02)) < 1e-6, fix_term
    assert node.last_snapshot.radius_m < radius / 10.0


# -- 5: the budget is not reset without a fix ----------------------------------------------
def parameter_change_keeps_budget(make):
    """alert.* keeps the budget; a coefficient re-propagates it; a /clock reset says ERROR."""
    # the re-propagation with new coefficients is the report model's (carry_over)
    h, watch, feed = _sim(make, model='report')
    feed.run_until(300.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 300.0 - 1e-6, what='budget at 300 s')
    before = node.last_snapshot
    assert all(r.successful for r in _set(h, alert__threshold_m=9000.0))
    feed.run_until(302.0)
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 302.0 - 1e-6,
               what='budget after alert change')
    after = node.last_snapshot
    assert after.elapsed_s == pytest_approx(before.elapsed_s + 2.0, 1e-6)
    assert after.radius_m >= before.radius_m
    assert all(r.successful for r in _set(h, **{'sources.gyro_bias_dph': [0.1, 0.1, 0.1]}))
    feed.run_until(304.0)
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 304.0 - 1e-6,
               what='budget after a coefficient change')
    bigger = node.last_snapshot
    assert bigger.elapsed_s == pytest_approx(before.elapsed_s + 4.0, 1e-6)
    assert bigger.terms['gyro_bias_z'] > 5.0 * after.terms['gyro_bias_z']
    # a bag loop (/clock and stamps back to 0) is a new time base: the budget is kept,
    # ERROR and update_needed until a fix (issue 24)
    feed.t = 0.0
    feed.clock(0.0)
    feed.run_until(8.0)
    h.wait_for(lambda: any('IMU stamps jumped' in e for e in watch.errors),
               what='ERROR of the new time base')
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 7.5 - 1e-6, what='budget on the new base')
    assert node.last_snapshot.bound_m >= bigger.bound_m
    assert node.last_snapshot.update_needed


# -- 6: overload seen -------------------------------------------------------------------
def overload_refused_and_reported(make):
    """100 Hz x 1000 substeps is refused saying why; diagnostics carry output rate and lag."""
    h, watch, feed = _sim(make)
    results = _set(h, publish_rate_hz=100.0, propagation_substeps=1000)
    refused = [r for r in results if not r.successful]
    assert refused and 'steps/s' in refused[0].reason, results
    values = h.node.values
    assert values['publish_rate_hz'] * values['propagation_substeps'] <= 1000
    feed.run_until(5.0)
    h.wait_for(lambda: watch.diag and 'rate.outputs_hz' in watch.diag[-1][3]
               and 'lag.input_s' in watch.diag[-1][3], what='rate and lag in diagnostics')


# -- 7: smaller ---------------------------------------------------------------------------
def messages_and_frame_id(make):
    """No "ok" inside an ERROR, no "in beyond"; empty or 100-kB frame_id refused."""
    h, watch, feed = _sim(make, **{'alert.threshold_m': 1e7, 'imu_timeout_s': 0.3})
    feed.run_until(20.0)
    h.wait_for(lambda: watch.diag and 'radius_m' in watch.diag[-1][3], what='budget diag')
    assert not any('in beyond' in d[2] for d in watch.diag)
    feed.run_until(25.0, imu=False)
    h.wait_for(lambda: any(d[1] == 2 and 'imu stale' in d[2] for d in watch.diag),
               what='stale ERROR')
    errors = [d[2] for d in watch.diag if d[1] == 2]
    assert not any('ok' in m.split(';')[-1].split(':')[0] for m in errors), errors
    for bad in ('', 'x' * 100_000):
        result = _set(h, frame_id=bad)[0]
        assert not result.successful and 'frame_id' in result.reason
    assert h.node.values['frame_id'] == 'map'


# -- issue 24: clock steps, implausible temperature, stamps far from or ahead of the IMU ------
def _temperature(h, stamp_s, value):
    """Publish one Temperature stamped ``stamp_s`` (s) and wait for the node to take it."""
    pub = getattr(h, 'pub_temperature', None)
    if pub is None:
        pub = h.pub_temperature = h.helper.create_publisher(Temperature, 'temperature', _QOS)
        h.wait_for(lambda: pub.get_subscription_count() > 0, what='temperature discovery')
    before = h.node.received['temperature']
    msg = Temperature()
    msg.header.stamp = time_msg(stamp_s, Time)
    msg.temperature = float(value)
    pub.publish(msg)
    h.wait_for(lambda: h.node.received['temperature'] > before, what='temperature taken')


def _alerted(make, **values):
    """Sim time, alert at 50 m: the budget passes it within 300 s of free inertial."""
    h, watch, feed = _sim(make, **{'alert.threshold_m': 50.0, **values})
    feed.run_until(300.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 300.0 - 1e-6,
               what='budget at 300 s')
    assert node.last_snapshot.update_needed and node.last_snapshot.radius_m > 50.0
    return h, watch, feed


def clock_step_back_keeps_budget(make):
    """One /clock 5 s in the past (a second clock source): budget and alert are kept."""
    h, watch, feed = _alerted(make)
    node = h.node
    before = node.last_snapshot
    feed.pub_clock.publish(Clock(clock=time_msg(feed.t - 5.0, Time)))
    # seen by the node (its 0.2-s health timer reads the clock) before /clock goes on
    h.wait_for(lambda: node._last_clock < feed.t - 4.0, what='node clock stepped back')
    feed.run_until(310.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 310.0 - 1e-6, what='budget at 310 s')
    after = node.last_snapshot
    assert after.radius_m >= before.radius_m, (before.radius_m, after.radius_m)
    assert after.elapsed_s == pytest_approx(before.elapsed_s + 10.0, 1e-6)
    assert after.update_needed and node._alert_value is True
    assert node.engine.counters['clock_reset'] == 0
    h.wait_for(lambda: watch.diag and watch.diag[-1][3].get('count.clock.steps_back') == '1',
               what='the step counted in diagnostics')


def use_sim_time_refused_at_run_time(make):
    """use_sim_time true -> false at run time is refused with a reason; the budget runs on."""
    h, watch, feed = _alerted(make)
    node = h.node
    before = node.last_snapshot
    result = _set(h, use_sim_time=False)[0]
    assert not result.successful and 'use_sim_time' in result.reason, result
    assert node.get_parameter('use_sim_time').value is True
    assert node.get_clock().now().nanoseconds * 1e-9 == pytest_approx(feed.t - 0.5, 1.0)
    feed.run_until(305.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 305.0 - 1e-6, what='budget at 305 s')
    assert node.last_snapshot.radius_m >= before.radius_m
    assert node.last_snapshot.update_needed


def new_bag_is_error_until_a_fix(make):
    """IMU stamps and /clock back 290 s (a new bag): budget kept, ERROR until a fix."""
    h, watch, feed = _alerted(make)
    node = h.node
    before = node.last_snapshot
    feed.t = 10.0
    feed.clock(10.0)
    feed.run_until(20.0)
    # the grid moved with the budget: its ticks are where they were since alignment
    h.wait_for(lambda: node.last_snapshot.stamp_s == pytest_approx(19.5, 1e-6),
               what='budget on the new time base')
    assert node.engine.counters['time_base.discontinuity'] == 1
    assert node.last_snapshot.radius_m >= before.radius_m
    h.wait_for(lambda: watch.diag and watch.diag[-1][1] == 2 and 'new bag' in watch.diag[-1][2],
               what='ERROR naming the new time base')
    assert node._alert_value is True
    # a parameter change does not end it: only a fix does
    assert all(r.successful for r in _set(h, **{'sources.gyro_bias_dph': [0.02, 0.02, 0.02]}))
    assert 'new bag' in node.engine.fault
    feed.fix(sigma_m=1.0)
    feed.run_until(25.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 24.5 - 1e-6, what='after the fix')
    # the alert itself may stay: 50 m is reached within alert.warn_before_s of the fix
    assert node.engine.fault is None
    assert node.last_snapshot.elapsed_s < 6.0
    h.wait_for(lambda: watch.diag[-1][1] < 2, what='ERROR cleared by the fix')


def implausible_temperature_refused(make):
    """1e6 and 1e200 degC with temperature terms set: refused, counted; the budget unchanged."""
    coefficients = {'sources.accel_bias_temp_coeff_ug_per_degc': [50.0, 50.0, 50.0],
                    'sources.gyro_bias_temp_coeff_dph_per_degc': [1.0, 1.0, 1.0]}
    h, watch, feed = _sim(make, model='full', **coefficients)
    feed.run_until(120.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 120.0 - 1e-6, what='budget at 120 s')
    before = node.last_snapshot.radius_m
    _temperature(h, feed.t - 0.5, 1e6)
    _temperature(h, feed.t - 0.4, 1e200)
    feed.run_until(124.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 124.0 - 1e-6, what='budget at 124 s')
    counters = node.engine.counters
    assert counters['temperature.out_of_range'] == 2 and counters['temperature.accepted'] == 0
    assert counters['internal.non_finite_covariance'] == 0
    assert before <= node.last_snapshot.radius_m < 1.2 * before, (before, node.last_snapshot)


def stamp_zero_never_silences(make):
    """Temperature stamped 0 before the first IMU, and one after ~/reset: outputs go on."""
    h = make({'use_sim_time': True, 'input_qos': 'reliable', 'max_future_s': 100.0})
    watch = Watch(h)
    feed = Feeder(h, lambda t: (50.0, V80))
    feed.t = 1000.0
    feed.clock(1000.0)
    _temperature(h, 0.0, 20.0)
    feed.run_until(1030.0)
    node = h.node
    h.wait_for(lambda: node.last_snapshot and node.last_snapshot.stamp_s >= 1030.0 - 1e-6,
               what='budget after a stamp-0 temperature before the IMU')
    assert node.engine.counters['imu.future_stamp'] == 0
    assert _trigger(h, 'reset').success
    _temperature(h, 0.0, 21.0)
    assert node.engine.counters['temperature.stale_stamp'] == 1, node.engine.counters
    feed.run_until(1040.0)
    h.wait_for(lambda: node.last_snapshot.stamp_s >= 1040.0 - 1e-6, what='budget after reset')
    assert node.engine.counters['imu.future_stamp'] == 0
    h.wait_for(lambda: watch.cov_stamps[-1] >= 1040.0 - 1e-6, what='outputs at 1040 s')


def stamp_ahead_waits_outputs_keep_rate(make):
    """Temperature 600 s ahead of /clock: it waits; outputs keep their 1-Hz rate."""
    h, watch, feed = _sim(make)
    feed.run_until(30.0)
    node = h.node
    _temperature(h, feed.t + 600.0, 25.0)
    feed.run_until(60.0)
    h.wait_for(lambda: watch.cov_stamps and watch.cov_stamps[-1] >= 60.0 - 1e-6,
               what='outputs at 60 s')
    ticks = sorted({round(s, 6) for s in watch.cov_stamps if 30.0 < s <= 60.0})
    assert ticks == [float(t) for t in range(31, 61)], ticks
    assert node.engine.counters['time_jump'] == 0
    assert node.last_snapshot.elapsed_s == pytest_approx(60.0, 1e-6)
    assert node.engine.counters['queue.waited'] == 1 and node.engine.waiting == 1


# -- process attacks: flood and signals ---------------------------------------------------
REPO = Path(__file__).resolve().parents[2]


def _env(offset):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(offset + os.getpid() % 30)  # offset + 29 <= 232
    return env


def _node_process(env, *args):
    return subprocess.Popen([sys.executable, '-m', 'navprop_ros.node', '--ros-args', *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _wait_line(proc, needle, timeout=30.0):
    os.set_blocking(proc.stdout.fileno(), False)
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line:
            seen.append(line)
            if needle in line:
                return seen
        elif proc.poll() is not None:
            break
        else:
            time.sleep(0.05)
    raise AssertionError(f'{needle!r} not seen: {"".join(seen)}')


def sighup_is_a_clean_shutdown(make=None):
    """SIGHUP ends the node like SIGTERM: status 0 and its shutdown, within 1 s (+margin)."""
    proc = _node_process(_env(200))
    try:
        _wait_line(proc, 'model full')
        time.sleep(0.5)
        sent = time.monotonic()
        proc.send_signal(signal.SIGHUP)
        status = proc.wait(timeout=10)
        took = time.monotonic() - sent
        assert status == 0, status
        assert took < 3.0, took
    finally:
        if proc.poll() is None:
            proc.kill()


FLOOD = r'''
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
rclpy.init()
node = rclpy.create_node('flood')
pub = node.create_publisher(Imu, 'imu', QoSProfile(depth=1000,
                            reliability=ReliabilityPolicy.RELIABLE))
end = time.monotonic() + 30
while pub.get_subscription_count() == 0 and time.monotonic() < end:
    time.sleep(0.05)
msg = Imu()
msg.orientation.w = 1.0
msg.linear_acceleration.z = 9.80665
clock = node.get_clock()
stop = time.monotonic() + float(sys.argv[1])
n = 0
while time.monotonic() < stop:
    msg.header.stamp = clock.now().to_msg()
    pub.publish(msg)
    n += 1
print(n, flush=True)
'''


def _rss_mb(pid):
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return math.nan


def reliable_flood(make):
    """Flood reliable IMU: diagnostics keep coming, say overloaded; SIGTERM acts fast."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    env = _env(170)
    proc = _node_process(env, '-p', 'input_qos:=reliable', '-p', 'heading.source:=imu')
    flood = None
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    helper = rclpy.create_node('attack_watch', context=context)
    diag = []
    helper.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda a: diag.extend((time.monotonic(), s.level[0], s.message) for s in a.status
                              if s.hardware_id == 'navprop'), _QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(helper)
    import threading
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        _wait_line(proc, 'model full')
        deadline = time.monotonic() + 20
        while not diag and time.monotonic() < deadline:
            time.sleep(0.1)
        rss0 = _rss_mb(proc.pid)
        seconds = 8.0
        flood = subprocess.Popen([sys.executable, '-c', FLOOD, str(seconds)], env=env,
                                 stdout=subprocess.PIPE, text=True)
        start = time.monotonic()
        peak = rss0
        while flood.poll() is None and time.monotonic() - start < seconds + 30:
            peak = max(peak, _rss_mb(proc.pid))
            time.sleep(0.25)
        sent = int(flood.stdout.read().strip() or 0)
        during = [d for d in diag if start + 2.0 <= d[0] <= start + seconds]
        stamps = [d[0] for d in during]
        gaps = [b - a for a, b in zip([start + 2.0] + stamps, stamps + [start + seconds])]
        assert sent > 5000, sent
        assert max(gaps) < 3.0, (max(gaps), len(during))
        assert any('overloaded' in d[2] for d in during), [d[2] for d in during[-3:]]
        assert peak - rss0 < 120.0, (rss0, peak)
        sent_at = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        took = time.monotonic() - sent_at
        assert took < 3.0, took
    finally:
        for p in (flood, proc):
            if p is not None and p.poll() is None:
                p.kill()
        executor.shutdown()
        spinner.join(timeout=5.0)
        helper.destroy_node()
        rclpy.try_shutdown(context=context)


class _Peer:
    """A DDS peer of a node process: sim-time inputs in, budget, alert and diagnostics out."""

    def __init__(self, env):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy
        import threading
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(env['ROS_DOMAIN_ID']))
        node = self.node = rclpy.create_node('clock_peer', context=self.context)
        self.pubs = {name: node.create_publisher(kind, name, _QOS) for name, kind in (
            ('/clock', Clock), ('imu', Imu), ('heading', Float64), ('speed', Float64),
            ('temperature', Temperature))}
        self.budget, self.alert, self.diag = [], [], []
        node.create_subscription(Vector3Stamped, '/navprop/budget', lambda m: self.budget.append(
            (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.vector.x, m.vector.y)), _QOS)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(Bool, '/navprop/update_needed',
                                 lambda m: self.alert.append(m.data), latched)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda a: self.diag.extend(
            (s.level[0], s.message, {kv.key: kv.value for kv in s.values})
            for s in a.status if s.hardware_id == 'navprop'), _QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.t = 0.0

    def wait(self, predicate, what, timeout=30.0):
        """Poll ``predicate`` until true; fail naming ``what``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.01)
        raise AssertionError(f'timed out waiting for {what}')

    def run_until(self, t_end):
        """Publish /clock, IMU, heading and speed at 2 Hz up to ``t_end`` (s), paced."""
        first = self.t
        while self.t <= t_end + 1e-9:
            stamp = time_msg(self.t, Time)
            self.pubs['/clock'].publish(Clock(clock=stamp))
            self.pubs['imu'].publish(_imu(stamp))
            self.pubs['heading'].publish(Float64(data=50.0))
            self.pubs['speed'].publish(Float64(data=V80))
            if round(self.t * 2) % 20 == 0:
                target = math.floor(self.t) - 1.0
                self.wait(lambda: target < first + 2.0 or (self.budget and
                                                           self.budget[-1][0] >= target),
                          f'budget at {target} s')
            self.t = round(self.t + 0.5, 9)
        target = math.floor(t_end)
        self.wait(lambda: self.budget and self.budget[-1][0] >= target, f'budget at {target} s')

    def temperature(self, stamp_s, value):
        """Publish one Temperature stamped ``stamp_s`` (s)."""
        msg = Temperature()
        msg.header.stamp = time_msg(stamp_s, Time)
        msg.temperature = float(value)
        self.pubs['temperature'].publish(msg)

    def count(self, key):
        """Return the newest diagnostics' count of ``key`` (0 if absent)."""
        return int(self.diag[-1][2].get(f'count.{key}', '0')) if self.diag else 0

    def close(self):
        """Stop spinning and shut the context down."""
        import rclpy
        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def clock_attacks_on_a_node_process(make=None):
    """Issue 24 on the node as a process: clock step, use_sim_time, stamps, temperature.

    A /clock 5 s back keeps the budget and the alert; use_sim_time false is
    refused; a temperature 600 s ahead waits while the budget keeps its
    1-Hz rate; 1e6 degC and a stamp-0 temperature are refused and counted.
    """
    env = _env(140)
    proc = _node_process(env, '-p', 'use_sim_time:=true', '-p', 'input_qos:=reliable',
                         '-p', 'model:=report', '-p', 'alert.threshold_m:=50.0',
                         '-p', 'max_future_s:=1000.0')
    peer = _Peer(env)
    try:
        _wait_line(proc, 'model report')
        peer.wait(lambda: all(p.get_subscription_count() for p in peer.pubs.values()),
                  'discovery')
        t0 = peer.t = 2000.0  # a stamp of 0 is then 2000 s > max_future_s behind
        peer.pubs['/clock'].publish(Clock(clock=time_msg(t0, Time)))
        peer.run_until(t0 + 300.0)
        radius, bound = peer.budget[-1][1:]
        peer.wait(lambda: peer.alert and peer.alert[-1], 'update_needed true at 300 s')
        # 5: one /clock 5 s in the past (a second clock source)
        peer.pubs['/clock'].publish(Clock(clock=time_msg(peer.t - 5.0, Time)))
        # seen by the node: counted as a step (or, before issue 24, as a clock reset)
        peer.wait(lambda: peer.count('clock.steps_back') + peer.count('clock_reset') >= 1,
                  'the step seen by the node')
        assert peer.count('clock_reset') == 0
        peer.run_until(t0 + 310.0)
        assert peer.budget[-1][1] >= radius and peer.budget[-1][2] >= bound, peer.budget[-1]
        assert all(peer.alert[-12:]), peer.alert[-12:]
        # 5: use_sim_time is refused at run time
        setter = peer.node.create_client(SetParameters, '/navprop/set_parameters')
        assert setter.wait_for_service(timeout_sec=10.0)
        request = SetParameters.Request(
            parameters=[Parameter('use_sim_time', value=False).to_parameter_msg()])
        result = setter.call(request, timeout_sec=10.0).results[0]
        assert not result.successful and 'use_sim_time' in result.reason, result
        # 8: a temperature 600 s ahead waits; the outputs keep their rate
        peer.temperature(peer.t + 600.0, 25.0)
        # 6 and 7: implausible and stamp 0, refused and counted
        peer.temperature(peer.t - 0.5, 1e6)
        peer.temperature(0.0, 20.0)
        peer.run_until(t0 + 330.0)
        stamps = [round(b[0] - t0, 6) for b in peer.budget if t0 + 310.0 < b[0] <= t0 + 330.0]
        assert stamps == [float(t) for t in range(311, 331)], stamps
        peer.wait(lambda: peer.count('temperature.out_of_range') == 1
                  and peer.count('temperature.stale_stamp') == 1
                  and peer.count('queue.waited') == 1,
                  f'the temperatures counted: {peer.diag and peer.diag[-1][2]}')
        assert peer.budget[-1][1] >= radius and all(peer.alert[-12:])
    finally:
        peer.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()


#: the attacks by name
ATTACKS = {
    'future_stamp_wall_clock': future_stamp_wall_clock,
    'gap_bounded_and_clock_jump': gap_bounded_and_clock_jump,
    'realign_after_clock_ran_ahead': realign_after_clock_ran_ahead,
    'huge_imu_values_full_model': huge_imu_values_full_model,
    'non_finite_covariance_recovers': non_finite_covariance_recovers,
    'reliable_flood': reliable_flood,
    'invalid_fixes': invalid_fixes,
    'parameter_change_keeps_budget': parameter_change_keeps_budget,
    'overload_refused_and_reported': overload_refused_and_reported,
    'messages_and_frame_id': messages_and_frame_id,
    'sighup_is_a_clean_shutdown': sighup_is_a_clean_shutdown,
    'clock_step_back_keeps_budget': clock_step_back_keeps_budget,
    'use_sim_time_refused_at_run_time': use_sim_time_refused_at_run_time,
    'new_bag_is_error_until_a_fix': new_bag_is_error_until_a_fix,
    'implausible_temperature_refused': implausible_temperature_refused,
    'stamp_zero_never_silences': stamp_zero_never_silences,
    'stamp_ahead_waits_outputs_keep_rate': stamp_ahead_waits_outputs_keep_rate,
    'clock_attacks_on_a_node_process': clock_attacks_on_a_node_process,
}
