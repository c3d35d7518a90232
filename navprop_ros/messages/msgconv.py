# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Message conversion, shared by the node and the replay.

The functions read messages by attribute only, so they work on rclpy messages
and on rosbags' deserialised messages alike: live and replay feed the engine
the same numbers. Nothing here imports rclpy or rosbags; which message goes
where is :mod:`navprop_ros.pipeline.routing`'s business.

Frames: the IMU orientation is REP-103 ENU (IMU frame to ENU); the IMU frame
is rotated into the body frame (FLU) by ``imu.mounting_rpy_deg``; there is no
tf2 here, so that parameter is the only mounting information used.
"""

import math
from typing import Any, Callable, TypeVar

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.inputs import QUATERNION_TOLERANCE
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.core.frames.rotations import heading_from_mat_lb, mat_from_quaternion
from navprop_ros.core.sensors.units import DEG

__all__ = ['stamp_seconds', 'seconds_to_sec_nanosec', 'time_msg', 'pose_covariance36',
           'imu_fields', 'float_heading_rad', 'float_speed_mps', 'twist_speed_mps',
           'odom_speed_mps', 'odom_heading_rad', 'fix_usable', 'fix_covariance_m2',
           'FIX_RANGES', 'fix_position_problem']

T = TypeVar('T')
Triple = tuple[float, float, float]


def stamp_seconds(msg: Any) -> float:
    """Return ``msg.header.stamp`` in seconds."""
    stamp = msg.header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def seconds_to_sec_nanosec(stamp_s: float) -> tuple[int, int]:
    """Return ``(sec, nanosec)`` of a time in seconds, to the nearest nanosecond.

    The fraction is rounded apart from the whole seconds: ``stamp_s * 1e9``
    itself has only about 256-ns resolution at today's epoch. The node and
    the replay both stamp their outputs with this, so their stamps agree
    exactly.
    """
    sec = math.floor(stamp_s)
    nanosec = int(round((stamp_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), nanosec


def time_msg(stamp_s: float, time_type: Callable[..., T]) -> T:
    """Return a ``builtin_interfaces/msg/Time`` of ``time_type`` (rclpy's or rosbags')."""
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    return time_type(sec=sec, nanosec=nanosec)


def pose_covariance36(snapshot: Snapshot) -> list[float]:
    """Return the 6x6 row-major pose covariance: ENU position (m^2), attitude (rad^2)."""
    cov = np.zeros((6, 6))
    cov[:3, :3] = snapshot.cov_pos
    cov[3:, 3:] = snapshot.cov_att
    return [float(x) for x in cov.reshape(-1)]


def imu_fields(msg: Any) -> tuple[tuple[float, float, float, float] | None,
                                  Triple | None, Triple | None]:
    """Return an ``Imu``'s orientation ``(x, y, z, w)``, rate and force (None if absent).

    REP-145: a covariance whose first element is -1 marks the field absent.
    """
    q = None
    if msg.orientation_covariance[0] != -1.0:
        o = msg.orientation
        q = (o.x, o.y, o.z, o.w)
    omega = None
    if msg.angular_velocity_covariance[0] != -1.0:
        w = msg.angular_velocity
        omega = (w.x, w.y, w.z)
    force = None
    if msg.linear_acceleration_covariance[0] != -1.0:
        a = msg.linear_acceleration
        force = (a.x, a.y, a.z)
    return q, omega, force


def float_heading_rad(msg: Any) -> float:
    """Return a ``Float64`` heading (deg, clockwise from north) in rad."""
    return float(msg.data) * DEG


def float_speed_mps(msg: Any) -> float:
    """Return a ``Float64`` ground speed, m/s."""
    return float(msg.data)


def twist_speed_mps(msg: Any) -> float:
    """Return a ``TwistStamped``'s horizontal speed, m/s."""
    lin = msg.twist.linear
    return math.hypot(float(lin.x), float(lin.y))


def odom_speed_mps(msg: Any) -> float:
    """Return an ``Odometry``'s horizontal speed, m/s."""
    lin = msg.twist.twist.linear
    return math.hypot(float(lin.x), float(lin.y))


def odom_heading_rad(msg: Any) -> float | None:
    """Return an ``Odometry``'s heading, rad; None if its orientation is not a unit quaternion."""
    o = msg.pose.pose.orientation
    q = float(o.x), float(o.y), float(o.z), float(o.w)
    if not all(math.isfinite(v) for v in q) or \
            abs(math.sqrt(sum(v * v for v in q)) - 1.0) > QUATERNION_TOLERANCE:
        return None
    return heading_from_mat_lb(mat_from_quaternion(*q))


def fix_usable(msg: Any) -> bool:
    """Return False for a ``NavSatFix`` whose status is NO_FIX."""
    return int(msg.status.status) >= 0


#: the plausible range of a fix: latitude and longitude (deg), altitude (m, ellipsoid)
FIX_RANGES = {'latitude': (-90.0, 90.0), 'longitude': (-180.0, 180.0),
              'altitude': (-12000.0, 1e6)}


def fix_position_problem(msg: Any) -> str | None:
    """Return why a ``NavSatFix`` position is unusable, or None.

    Latitude, longitude and altitude must be finite and within
    :data:`FIX_RANGES`.
    """
    for name, (low, high) in FIX_RANGES.items():
        value = float(getattr(msg, name))
        if not math.isfinite(value):
            return f'NavSatFix {name} is {value}'
        if not low <= value <= high:
            return f'NavSatFix {name} {value:g} outside [{low:g}, {high:g}]'
    return None


def fix_covariance_m2(msg: Any) -> NDArray[np.float64] | None:
    """Return a ``NavSatFix``'s (3, 3) ENU covariance, m^2; None if of unknown type."""
    if int(msg.position_covariance_type) == 0:  # COVARIANCE_TYPE_UNKNOWN
        return None
    return np.array(msg.position_covariance, dtype=float).reshape(3, 3)
