# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's stamped outputs over DDS: ~/budget and ~/error_ellipse against ~/covariance."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped, Vector3Stamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker

from navprop_ros.core.sensors.units import KNOT

from feeder import Feeder, record_outputs, stamp_ns

QOS = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
TOPICS = {'/navprop/covariance': PoseWithCovarianceStamped, '/navprop/budget': Vector3Stamped,
          '/navprop/error_ellipse': Marker, '/navprop/horizontal_error': Float64,
          '/navprop/error_bound': Float64, '/navprop/time_to_update': Float64}


@pytest.fixture
def flown(make_harness):
    """10 min at 80 kt, heading 50 deg, through /clock; return every output by topic."""
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable', 'model': 'report',
                      'frame_id': 'odom', 'alert.probability': 0.99})
    got = record_outputs(h, TOPICS, QOS, h.node.pub_ellipse, h.node.pub_budget)
    feed = Feeder(h, lambda t: (50.0, 80 * KNOT), rate_hz=2.0)
    feed.clock(0.0)
    feed.run_until(600.0)
    ticks = len(h.node.latencies_ms)
    h.wait_for(lambda: all(len(v) >= ticks for v in got.values()), what='every output')
    return got


def test_budget_is_stamped_with_the_covariance_and_carries_the_three_values(flown):
    """Every tick: one ~/budget with ~/covariance's stamp and frame, x/y/z the Float64s."""
    cov, budget = flown['/navprop/covariance'], flown['/navprop/budget']
    assert len(cov) > 500
    assert [stamp_ns(m) for m in budget] == [stamp_ns(m) for m in cov]
    assert {m.header.frame_id for m in budget} == {'odom'}
    for axis, topic in (('x', 'horizontal_error'), ('y', 'error_bound'),
                        ('z', 'time_to_update')):
        assert [getattr(m.vector, axis) for m in budget] == \
            [m.data for m in flown[f'/navprop/{topic}']]
    radius = [m.vector.x for m in budget]
    assert radius[-1] > radius[0] > 0.0 and budget[0].vector.z > budget[-1].vector.z > 0.0


def test_error_ellipse_is_eighs_ellipse_of_the_covariance_at_the_vehicle(flown):
    """~/error_ellipse: posed, framed, stamped as ~/covariance; axes and angle from eigh."""
    cov, ellipse = flown['/navprop/covariance'], flown['/navprop/error_ellipse']
    assert [stamp_ns(m) for m in ellipse] == [stamp_ns(m) for m in cov]
    k = math.sqrt(-2.0 * math.log(1.0 - 0.99))  # alert.probability 0.99
    angles = []
    for c, m in zip(cov, ellipse):
        assert m.header.frame_id == c.header.frame_id == 'odom'
        assert (m.type, m.action, m.ns) == (Marker.CYLINDER, Marker.ADD, 'navprop_error_ellipse')
        assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == \
            (c.pose.pose.position.x, c.pose.pose.position.y, c.pose.pose.position.z)
        values, vectors = np.linalg.eigh(np.array(c.pose.covariance).reshape(6, 6)[:2, :2])
        assert m.scale.x == pytest.approx(2 * k * math.sqrt(values[1]), rel=1e-9)
        assert m.scale.y == pytest.approx(2 * k * math.sqrt(max(values[0], 0.0)),
                                          rel=1e-6, abs=1e-9 * m.scale.x)
        q = m.pose.orientation
        assert (q.x, q.y) == (0.0, 0.0) and q.w ** 2 + q.z ** 2 == pytest.approx(1.0)
        yaw = 2.0 * math.atan2(q.z, q.w)
        major = math.atan2(vectors[1, 1], vectors[0, 1])
        turn = (yaw - major) % math.pi
        if values[1] - values[0] > 1e-6 * values[1]:
            assert min(turn, math.pi - turn) < 1e-6
            angles.append(yaw)
    # at heading 50 deg the ellipse is turned away from east and north (so the angle is tested)
    assert len(angles) > 500
    assert all(0.1 < yaw % (math.pi / 2) < math.pi / 2 - 0.1 for yaw in angles)
