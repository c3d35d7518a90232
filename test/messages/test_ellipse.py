# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""messages.ellipse and the ~/budget, ~/error_ellipse encoders: rosbags' bytes, numpy's axes."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.messages.cdr import (encode_marker_cdr, encode_vector3_stamped_cdr,
                                      MARKER_CYLINDER)
from navprop_ros.messages.ellipse import encode_ellipse_marker_cdr, error_ellipse, ErrorEllipse

T = TYPESTORE.types
FRAMES = ['', 'm', 'ab', 'map', 'odom', 'base_lnk', 'navprop_map']


def _header(frame_id, sec=1_700_000_000, nanosec=123_456_789, t=T):
    return t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame_id)


@pytest.mark.parametrize('frame_id', FRAMES)
def test_budget_vector_is_the_serialisers_bytes(frame_id):
    """~/budget (Vector3Stamped: radius, bound, time to update) is rosbags' CDR."""
    vector = (5318.25, 5400.0, math.inf)
    msg = T['geometry_msgs/msg/Vector3Stamped'](
        header=_header(frame_id),
        vector=T['geometry_msgs/msg/Vector3'](x=vector[0], y=vector[1], z=vector[2]))
    assert encode_vector3_stamped_cdr(1_700_000_000, 123_456_789, frame_id, vector) == bytes(
        TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/Vector3Stamped'))


@pytest.mark.parametrize('ns', ['', 'n', 'nav', 'navprop', 'navprop_error_ellipse'])
@pytest.mark.parametrize('frame_id', FRAMES)
def test_marker_is_the_serialisers_bytes(frame_id, ns):
    """A Marker (Jazzy layout, every field) is rosbags' CDR and reads back in rclpy."""
    pose = (1.5, -2.25, 0.25, 0.0, 0.0, 0.6, 0.8)
    empty = np.zeros(0, dtype=np.uint8)
    msg = T['visualization_msgs/msg/Marker'](
        header=_header(frame_id), ns=ns, id=7, type=3, action=0,
        pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=pose[0], y=pose[1], z=pose[2]),
            orientation=T['geometry_msgs/msg/Quaternion'](x=pose[3], y=pose[4], z=pose[5],
                                                          w=pose[6])),
        scale=T['geometry_msgs/msg/Vector3'](x=10.0, y=4.0, z=0.05),
        color=T['std_msgs/msg/ColorRGBA'](r=1.0, g=0.5, b=0.0, a=0.25),
        lifetime=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource='',
        texture=T['sensor_msgs/msg/CompressedImage'](header=_header('', 0, 0), format='',
                                                     data=empty),
        uv_coordinates=[], text='', mesh_resource='',
        mesh_file=T['visualization_msgs/msg/MeshFile'](filename='', data=empty),
        mesh_use_embedded_materials=False)
    raw = encode_marker_cdr(1_700_000_000, 123_456_789, frame_id, ns=ns, marker_id=7,
                            marker_type=MARKER_CYLINDER, pose=pose, scale=(10.0, 4.0, 0.05),
                            color=(1.0, 0.5, 0.0, 0.25))
    assert raw == bytes(TYPESTORE.serialize_cdr(msg, 'visualization_msgs/msg/Marker'))
    back = deserialize_message(raw, Marker)
    assert (back.ns, back.header.frame_id, back.type, back.scale.x) == (ns, frame_id, 3, 10.0)


def _eigh_ellipse(cov, p):
    """Return the ellipse from numpy's eigh and the chi-square(2) quantile, independently."""
    values, vectors = np.linalg.eigh(np.asarray(cov)[:2, :2])
    k = math.sqrt(-2.0 * math.log(1.0 - p))
    major = vectors[:, 1]
    return k * math.sqrt(values[1]), k * math.sqrt(max(values[0], 0.0)), \
        math.atan2(major[1], major[0])


def _same_axis(a, b):
    """Return the angle between two undirected axes, rad."""
    d = (a - b) % math.pi
    return min(d, math.pi - d)


@pytest.mark.parametrize('p', [0.5, 0.95, 0.999])
def test_ellipse_matches_eigh_and_holds_its_probability(p):
    """Axes and angle equal numpy's eigh; a Monte Carlo puts p of the errors inside."""
    rng = np.random.default_rng(26)
    for _ in range(200):
        m = rng.standard_normal((3, 3)) * rng.uniform(1.0, 1e3)
        cov = m @ m.T
        ellipse = error_ellipse(cov, p)
        major, minor, angle = _eigh_ellipse(cov, p)
        assert ellipse.semi_major_m == pytest.approx(major, rel=1e-9)
        assert ellipse.semi_minor_m == pytest.approx(minor, rel=1e-6, abs=1e-9 * major)
        assert -math.pi / 2 < ellipse.angle_rad <= math.pi / 2
        if major - minor > 1e-6 * major:
            assert _same_axis(ellipse.angle_rad, angle) < 1e-7
    x = rng.multivariate_normal([0.0, 0.0], cov[:2, :2], size=200_000)
    c, s = math.cos(ellipse.angle_rad), math.sin(ellipse.angle_rad)
    u, v = x @ [c, s], x @ [-s, c]
    inside = (u / ellipse.semi_major_m) ** 2 + (v / ellipse.semi_minor_m) ** 2 <= 1.0
    assert inside.mean() == pytest.approx(p, abs=4e-3)


def test_ellipse_of_a_round_or_degenerate_covariance():
    """A circle has equal axes; a zero covariance is drawn 1 mm across, not zero."""
    circle = error_ellipse(np.eye(2) * 4.0, 0.95)
    assert circle.semi_major_m == circle.semi_minor_m == pytest.approx(2 * math.sqrt(
        -2 * math.log(0.05)))
    north = error_ellipse([[1.0, -0.0], [-0.0, 9.0]], 0.95)
    assert north.angle_rad == pytest.approx(math.pi / 2)
    zero = error_ellipse(np.zeros((3, 3)), 0.95)
    assert zero == ErrorEllipse(0.0, 0.0, 0.0)
    marker = deserialize_message(encode_ellipse_marker_cdr(1, 2, 'map', (0.0, 0.0, 0.0), zero),
                                 Marker)
    assert marker.scale.x == marker.scale.y == 1e-3
