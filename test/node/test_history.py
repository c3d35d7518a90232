# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Late fixes and parameter changes on the real node over DDS (issue 24, cases 3 and 4).

Independent truth: in-process twin engines fed the same inputs (heading 50
deg, 80 kt, a level IMU at 2 Hz): one that got the fix on time, one
untouched by the parameter change and one built with the new parameters.
The node's outputs are read from ``/navprop/covariance`` as a client sees
them.
"""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseWithCovarianceStamped
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import NavSatFix

from feeder import Feeder
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.messages.msgconv import time_msg
from navprop_ros.pipeline.params import engine_config, validate

V80 = 80 * KNOT
_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
_SIM = {'use_sim_time': True, 'input_qos': 'reliable'}


class Outputs:
    """The published radius by stamp (from ~/covariance) and the node's log lines."""

    def __init__(self, harness):
        self.radius = {}
        self.log = []
        harness.helper.create_subscription(PoseWithCovarianceStamped, '/navprop/covariance',
                                           self._on_cov, _QOS)
        harness.helper.create_subscription(Log, '/rosout', self._on_log, _QOS)
        harness.wait_for(lambda: harness.node.pub_cov.get_subscription_count() > 0,
                         what='output discovery')

    def _on_cov(self, msg):
        t = round(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, 3)
        cov = np.array(msg.pose.covariance).reshape(6, 6)
        self.radius[t] = horizontal_radius(cov[:2, :2], 0.95)

    def _on_log(self, msg):
        if msg.name == 'navprop':
            self.log.append(msg.msg)


def _twin(values, end_s, fix_at=None, start=0.0, engine=None):
    """Feed an engine the Feeder's inputs from ``start`` to ``end_s``; radius by tick stamp."""
    engine = engine or BudgetEngine(engine_config(validate({k: v for k, v in values.items()
                                                            if k != 'use_sim_time'})))
    yaw = math.radians(90.0 - 50.0) / 2.0
    radius = {}
    for k in range(int(round((end_s - start) * 2)) + 1):
        t = start + 0.5 * k
        if fix_at is not None and fix_at <= t:
            engine.on_fix(fix_at, np.eye(3) * 4.0)
            fix_at = None
        results = [engine.on_imu(t, quaternion=(0.0, 0.0, math.sin(yaw), math.cos(yaw)),
                                 omega=(0.0, 0.0, 0.0), force=(0.0, 0.0, 9.80665)),
                   engine.on_heading(t, 50.0 * DEG), engine.on_speed(t, V80)]
        for result in results:
            radius.update({round(s.stamp_s, 3): s.radius_m for s in result.snapshots})
    return engine, radius


def _late_fix(feed, stamp_s, sigma_m=2.0):
    msg = NavSatFix()
    msg.header.stamp = time_msg(stamp_s, Time)
    msg.status.status = 0
    msg.latitude, msg.longitude, msg.altitude = 45.0, 10.0, 100.0
    msg.position_covariance = [sigma_m ** 2, 0.0, 0.0, 0.0, sigma_m ** 2, 0.0,
                               0.0, 0.0, sigma_m ** 2]
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    feed.pub_fix.publish(msg)


def _start(make, values):
    h = make({**_SIM, **values})
    out = Outputs(h)
    feed = Feeder(h, lambda t: (50.0, V80))
    feed.clock(0.0)
    return h, out, feed


def test_a_late_fix_is_applied_at_its_stamp_not_as_if_current(make_harness):
    """A fix stamped 30 s back: the radius of a twin that got it on time, not a collapse."""
    h, out, feed = _start(make_harness, {})
    feed.run_until(60.0)
    node = h.node
    h.wait_for(lambda: 60.0 in out.radius, what='radius at 60 s')
    _late_fix(feed, 30.0)
    h.wait_for(lambda: node.engine.counters['fix.applied_at_stamp'] == 1, what='late fix')
    feed.run_until(70.0)
    h.wait_for(lambda: 70.0 in out.radius, what='radius at 70 s')
    _, on_time = _twin(_SIM, 70.0, fix_at=30.0)
    _, as_if_current = _twin(_SIM, 70.0, fix_at=60.5)
    for t in np.arange(61.0, 70.5, 1.0):
        assert out.radius[t] == pytest.approx(on_time[t], rel=1e-6), t
    assert out.radius[61.0] > 1.3 * as_if_current[61.0]
    # 30 s later a 300-s-old fix is refused: the budget is not touched
    feed.run_until(100.0)
    _late_fix(feed, 40.0)
    h.wait_for(lambda: node.engine.counters['fix.too_old'] == 1, what='refused fix')
    feed.run_until(102.0)
    h.wait_for(lambda: 102.0 in out.radius, what='radius at 102 s')
    # the on-time twin's radius: the refused fix changes nothing
    assert out.radius[102.0] == pytest.approx(_twin(_SIM, 102.0, fix_at=30.0)[1][102.0],
                                              rel=1e-6)


def _set(h, **values):
    setter = h.helper.create_client(SetParameters, '/navprop/set_parameters')
    assert setter.wait_for_service(timeout_sec=5.0)
    params = [Parameter(k.replace('__', '.'), value=v).to_parameter_msg()
              for k, v in values.items()]
    return setter.call(SetParameters.Request(parameters=params), timeout_sec=20.0).results[0]


@pytest.mark.parametrize('bias_dph', [0.1, 0.001])
def test_a_parameter_change_over_dds_publishes_at_least_both_twins(make_harness, bias_dph):
    """sources.gyro_bias_dph x10 or /10 at 40 s: radius >= untouched and new twins to 300 s."""
    h, out, feed = _start(make_harness, {})
    feed.run_until(40.0)
    result = _set(h, sources__gyro_bias_dph=[bias_dph] * 3)
    assert result.successful, result.reason
    feed.run_until(300.0)
    h.wait_for(lambda: 300.0 in out.radius, what='radius at 300 s')
    h.wait_for(lambda: any('re-propagated from the alignment' in m for m in out.log),
               what='the log line of the change')
    _, untouched = _twin(_SIM, 300.0)
    _, fresh = _twin({**_SIM, 'sources.gyro_bias_dph': [bias_dph] * 3}, 300.0)
    ticks = [t for t in out.radius if 40.0 < t <= 300.0]
    assert len(ticks) >= 255
    for t in ticks:
        assert out.radius[t] >= max(untouched[t], fresh[t]) * (1 - 1e-6), t
    assert out.radius[300.0] == pytest.approx(max(untouched[300.0], fresh[300.0]), rel=1e-6)


def test_a_change_the_engine_cannot_take_is_refused_and_counted(make_harness):
    """Without the history since the alignment a model change is refused with the reason."""
    h, out, feed = _start(make_harness, {})
    feed.run_until(30.0)
    engine = h.node.engine
    engine.history.max_steps = 50  # injected: the history forgets the alignment sooner
    feed.run_until(40.0)
    result = _set(h, sources__gyro_bias_dph=[0.1] * 3)
    assert not result.successful
    assert 'history since the alignment' in result.reason and '~/realign' in result.reason
    assert h.node.engine is engine
    assert engine.counters['parameters.model_change_refused'] == 1
    assert h.node.get_parameter('sources.gyro_bias_dph').value == [0.01] * 3
