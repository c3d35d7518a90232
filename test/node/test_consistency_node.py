# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's monitor in process: navigator types, ``consistency.inflate``, runtime refusals.

Two nodes take the same inputs on one DDS domain: one with
``navigator.type: odometry`` and ``consistency.inflate: true``, one with the
type from the graph and no inflation. Each fix is followed by an odometry
navigator message whose innovation has NEES 40 against the budget the node
held at the fix (a 4.5x optimistic budget): both say optimistic, then ERROR;
the inflated node publishes the other's radius and bound times its scale,
with a forecast no longer than the other's.
"""

import math

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter

from navprop_ros.messages.msgconv import time_msg

from feeder import Feeder, QOS

WINDOW = 3
NEES = 40.0


def _navigator_message(t: float, east_north) -> Odometry:
    msg = Odometry()
    msg.header.stamp = time_msg(t, Time)
    msg.pose.pose.position.x, msg.pose.pose.position.y = (float(v) for v in east_north)
    return msg


def test_inflated_node_publishes_the_scaled_budget(make_harness):
    """Six fixes 4.5x outside the budget: optimistic, ERROR, outputs inflated by the scale."""
    common = {'use_sim_time': True, 'input_qos': 'reliable', 'model': 'report',
              'consistency.window': WINDOW}
    inflating = make_harness({**common, 'consistency.inflate': True,
                              'navigator.type': 'odometry'})
    plain = make_harness({**common})
    assert inflating.node.navigator.subscription is not None  # typed: subscribed at start
    assert plain.node.navigator.subscription is None and \
        dict(plain.node.navigator.monitor.values())['navigator.type'] == 'off'
    nav_pub = inflating.helper.create_publisher(Odometry, 'navigator', QOS)
    plain.wait_for(lambda: plain.node.navigator.subscription is not None, what='graph type')
    assert plain.node.navigator.monitor.kind == 'odometry'
    inflating.wait_for(lambda: nav_pub.get_subscription_count() == 2, what='both subscribed')
    feed = Feeder(inflating, lambda t: (30.0, 40.0), rate_hz=2.0)
    feed.clock(0.0)
    nodes = (inflating.node, plain.node)
    for k in range(1, 2 * WINDOW + 1):
        feed.run_until(30.0 * k)
        plain.wait_for(lambda: plain.node.received['speed'] >= feed.sent, what='catch-up')
        feed.fix(sigma_m=1.0)
        fix_t = feed.t
        feed.run_until(fix_t + 0.5)  # a fix ahead of the IMU taken waits for the next sample
        for node in nodes:
            inflating.wait_for(lambda: node.engine.fix_prior is not None
                               and node.engine.fix_prior[0] == fix_t, what='fix applied')
        stamp, cov = inflating.node.engine.fix_prior
        assert stamp == fix_t and plain.node.engine.fix_prior[0] == stamp
        np.testing.assert_allclose(plain.node.engine.fix_prior[1], cov, rtol=1e-12)
        predicted = cov[:2, :2] + np.eye(2)
        error = np.linalg.cholesky(predicted) @ np.full(2, math.sqrt(NEES / 2.0))
        nav_pub.publish(_navigator_message(stamp, error))  # all fixes at one place: origin
        for node in nodes:
            inflating.wait_for(lambda: node.navigator.monitor.counts['consistency.accepted'] >= k,
                               what='innovation')
        verdict = inflating.node.navigator.monitor.verdict()
        assert verdict.verdict == ('unknown' if k < WINDOW else 'optimistic')
        assert verdict.mean_nees == np.float64(NEES) or abs(verdict.mean_nees - NEES) < 1e-6
    verdict = inflating.node.navigator.monitor.verdict()
    assert verdict.persistent and verdict.scale > 4.0
    assert plain.node.navigator.monitor.verdict() == verdict
    for node in nodes:
        ((level, text),) = node.navigator.monitor.conditions()
        assert level == 2 and 'two windows running' in text
    assert 'published budget inflated' in inflating.node.navigator.diagnostics()[0][0][1]

    feed.run_until(30.0 * 2 * WINDOW + 10.0)
    plain.wait_for(lambda: plain.node.received['speed'] >= feed.sent, what='catch-up')
    inflating.wait_for(lambda: all(n.last_snapshot is not None and
                                   n.last_snapshot.stamp_s == feed.t - 0.5 for n in nodes),
                       what='the same tick on both')
    big, small = (n.last_snapshot for n in nodes)
    factor = inflating.node.navigator.factor
    assert factor == verdict.scale
    assert big.radius_m == small.radius_m * factor
    assert big.bound_m == small.bound_m * factor
    np.testing.assert_allclose(big.cov_pos, small.cov_pos * factor ** 2, rtol=1e-12)
    assert big.time_to_update_s <= small.time_to_update_s
    assert inflating.node.engine.config.alert.threshold_m == \
        plain.node.engine.config.alert.threshold_m / factor

    # the monitor's settings are for the start only: turning inflate off would shrink it
    (result,) = inflating.node.set_parameters([Parameter('consistency.inflate', value=False)])
    assert not result.successful and 'set at start only' in result.reason
    assert inflating.node.get_parameter('consistency.inflate').value is True
    # an alert change re-judges at the inflated threshold
    (result,) = inflating.node.set_parameters([Parameter('alert.threshold_m', value=2000.0)])
    assert result.successful, result.reason
    assert inflating.node.engine.config.alert.threshold_m == 2000.0 / factor
