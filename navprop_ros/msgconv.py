"""Message conversion and input routing, shared by the node and the replay.

The functions read messages by attribute only, so they work on rclpy messages
and on rosbags' deserialised messages alike: live and replay feed the engine
the same numbers. Nothing here imports rclpy or rosbags.

Frames: the IMU orientation is REP-103 ENU (IMU frame to ENU); the IMU frame
is rotated into the body frame (FLU) by ``imu.mounting_rpy_deg``; there is no
tf2 here, so that parameter is the only mounting information used.
"""

import math
from typing import Any

import numpy as np

from navprop_ros.core.budget import BudgetEngine, QUATERNION_TOLERANCE, Snapshot
from navprop_ros.core.triad import heading_from_mat_lb, mat_from_quaternion
from navprop_ros.core.units import DEG

__all__ = ['stamp_seconds', 'InputRouter', 'pose_covariance36', 'ROLES', 'QUATERNION_TOLERANCE']

#: input roles and their ROS message types
ROLES = {
    'imu': 'sensor_msgs/msg/Imu',
    'heading': 'std_msgs/msg/Float64',
    'speed': 'std_msgs/msg/Float64',
    'twist': 'geometry_msgs/msg/TwistStamped',
    'odom': 'nav_msgs/msg/Odometry',
    'temperature': 'sensor_msgs/msg/Temperature',
    'fix': 'sensor_msgs/msg/NavSatFix',
}


def stamp_seconds(msg: Any) -> float:
    """Return ``msg.header.stamp`` in seconds."""
    stamp = msg.header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _quaternion(q: Any) -> tuple[float, float, float, float]:
    return float(q.x), float(q.y), float(q.z), float(q.w)


class InputRouter:
    """Route ROS messages to the engine according to the parameters.

    Parameters
    ----------
    engine : BudgetEngine
        The engine fed.
    params : dict
        Validated parameters (:func:`navprop_ros.params.validate`).
    """

    def __init__(self, engine: BudgetEngine, params: dict[str, Any]) -> None:
        self.engine = engine
        self.heading_source = params['heading.source']
        self.speed_source = params['speed.source']
        self.use_header = params['time_source'] == 'header'
        if engine.config.heading_from_imu != (self.heading_source == 'imu'):
            raise ValueError('the engine must be built with heading_from_imu for '
                             'heading.source imu (navprop_ros.params.engine_config does)')

    def roles(self) -> tuple[str, ...]:
        """Return the input roles these parameters subscribe to."""
        roles = ['imu', 'temperature', 'fix']
        if self.heading_source == 'topic':
            roles.append('heading')
        if self.speed_source == 'topic':
            roles.append('speed')
        if self.speed_source == 'twist':
            roles.append('twist')
        if 'odom' in (self.heading_source, self.speed_source):
            roles.append('odom')
        return tuple(roles)

    def _stamp(self, msg: Any, receive_s: float) -> float | None:
        """Return the input's time: header, receive time, or None for 'now'.

        With ``time_source: header`` an input without a header (Float64
        heading or speed) is taken at the engine's clock, which the stamped
        inputs (the IMU: the time base) drive; before any stamped input, at
        its receive time.
        """
        if not self.use_header:
            return receive_s
        if hasattr(msg, 'header'):
            return stamp_seconds(msg)
        return None if math.isfinite(self.engine.now) else receive_s

    def feed(self, role: str, msg: Any, receive_s: float) -> list[Snapshot]:
        """Convert one message and pass it on; return the snapshots it completed."""
        handler = getattr(self, f'_on_{role}', None)
        if handler is None:
            raise KeyError(f'unknown input role {role!r}')
        return handler(msg, self._stamp(msg, receive_s))

    # -- handlers ------------------------------------------------------------------
    def _on_imu(self, msg: Any, stamp: float) -> list[Snapshot]:
        # REP-145: a covariance whose first element is -1 marks the field as absent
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
        if q is None and self.heading_source == 'imu':
            self.engine.reject('heading', 'no_orientation',
                               'heading.source is imu but the IMU has no orientation')
        return self.engine.on_imu(stamp, quaternion=q, omega=omega, force=force)

    def _on_heading(self, msg: Any, stamp: float) -> list[Snapshot]:
        return self.engine.on_heading(stamp, float(msg.data) * DEG)

    def _on_speed(self, msg: Any, stamp: float) -> list[Snapshot]:
        return self.engine.on_speed(stamp, float(msg.data))

    def _on_twist(self, msg: Any, stamp: float) -> list[Snapshot]:
        lin = msg.twist.linear
        return self.engine.on_speed(stamp, math.hypot(float(lin.x), float(lin.y)))

    def _on_odom(self, msg: Any, stamp: float) -> list[Snapshot]:
        out: list[Snapshot] = []
        if self.speed_source == 'odom':
            lin = msg.twist.twist.linear
            out += self.engine.on_speed(stamp, math.hypot(float(lin.x), float(lin.y)))
        if self.heading_source == 'odom':
            q = _quaternion(msg.pose.pose.orientation)
            if not all(math.isfinite(v) for v in q) or \
                    abs(math.sqrt(sum(v * v for v in q)) - 1.0) > QUATERNION_TOLERANCE:
                self.engine.reject('heading', 'non_unit_quaternion',
                                   'odometry orientation is not a unit quaternion')
            else:
                out += self.engine.on_heading(stamp, heading_from_mat_lb(mat_from_quaternion(*q)))
        return out

    def _on_temperature(self, msg: Any, stamp: float) -> list[Snapshot]:
        return self.engine.on_temperature(stamp, float(msg.temperature))

    def _on_fix(self, msg: Any, stamp: float) -> list[Snapshot]:
        if int(msg.status.status) < 0:  # STATUS_NO_FIX
            return self.engine.reject('fix', 'no_fix', 'NavSatFix status is NO_FIX')
        cov = None
        if int(msg.position_covariance_type) != 0:  # not COVARIANCE_TYPE_UNKNOWN
            cov = np.array(msg.position_covariance, dtype=float).reshape(3, 3)
        return self.engine.on_fix(stamp, cov)


def pose_covariance36(snapshot: Snapshot) -> list[float]:
    """Return the 6x6 row-major pose covariance: ENU position (m^2), attitude (rad^2)."""
    cov = np.zeros((6, 6))
    cov[:3, :3] = snapshot.cov_pos
    cov[3:, 3:] = snapshot.cov_att
    return [float(x) for x in cov.reshape(-1)]
