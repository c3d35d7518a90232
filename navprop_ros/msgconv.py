# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Message conversion and input routing, shared by the node and the replay.

The functions read messages by attribute only, so they work on rclpy messages
and on rosbags' deserialised messages alike: live and replay feed the engine
the same numbers. Nothing here imports rclpy or rosbags.

Frames: the IMU orientation is REP-103 ENU (IMU frame to ENU); the IMU frame
is rotated into the body frame (FLU) by ``imu.mounting_rpy_deg``; there is no
tf2 here, so that parameter is the only mounting information used.
"""

import functools
import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.budget import BudgetEngine
from navprop_ros.core.inputs import QUATERNION_TOLERANCE
from navprop_ros.core.interleave import HEADING, Interleaved, SPEED
from navprop_ros.core.results import combine, FeedResult, Snapshot
from navprop_ros.core.rotations import heading_from_mat_lb, mat_from_quaternion
from navprop_ros.core.units import DEG

__all__ = ['stamp_seconds', 'seconds_to_sec_nanosec', 'InputRouter', 'pose_covariance36',
           'ROLES', 'QUATERNION_TOLERANCE', 'ImuBatch', 'decode_imu_cdr', 'FIX_RANGES',
           'fix_position_problem']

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


def _quaternion(q: Any) -> tuple[float, float, float, float]:
    return float(q.x), float(q.y), float(q.z), float(q.w)


@dataclass(frozen=True)
class ImuBatch:
    """Consecutive IMU messages as arrays (the replay's fast path).

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Header stamps, s.
    quaternion : ndarray, shape (N, 4)
        Orientation ``(x, y, z, w)``, IMU frame to ENU.
    omega, force : ndarray, shape (N, 3)
        Angular rate (rad/s) and specific force (m/s^2), IMU frame.
    has_quaternion, has_omega, has_force : ndarray of bool, shape (N,)
        The field is present: its covariance does not start with -1 (REP-145).
    """

    stamps: NDArray[np.float64]
    quaternion: NDArray[np.float64]
    omega: NDArray[np.float64]
    force: NDArray[np.float64]
    has_quaternion: NDArray[np.bool_]
    has_omega: NDArray[np.bool_]
    has_force: NDArray[np.bool_]

    def __len__(self) -> int:
        """Return the number of messages."""
        return int(self.stamps.size)

    @classmethod
    def from_messages(cls, msgs: Sequence[Any]) -> 'ImuBatch':
        """Gather ``sensor_msgs/msg/Imu`` messages (read by attribute) into arrays.

        The same numbers as :func:`decode_imu_cdr` and as
        :meth:`InputRouter.feed` reads, for messages that do not share one
        CDR layout.
        """
        def rows(name: str, fields: str) -> NDArray[np.float64]:
            return np.array([[float(getattr(getattr(m, name), f)) for f in fields]
                             for m in msgs], dtype=np.float64).reshape(len(msgs), len(fields))

        def present(name: str) -> NDArray[np.bool_]:
            return np.array([getattr(m, name)[0] != -1.0 for m in msgs], dtype=bool)

        return cls(stamps=np.array([stamp_seconds(m) for m in msgs], dtype=np.float64),
                   quaternion=rows('orientation', 'xyzw'), omega=rows('angular_velocity', 'xyz'),
                   force=rows('linear_acceleration', 'xyz'),
                   has_quaternion=present('orientation_covariance'),
                   has_omega=present('angular_velocity_covariance'),
                   has_force=present('linear_acceleration_covariance'))


#: the CDR encapsulation header of little-endian plain CDR
_CDR_LE = b'\x00\x01\x00\x00'


@functools.lru_cache(maxsize=8)
def _imu_dtype(frame_len: int) -> np.dtype:
    """Return the packed layout of a little-endian CDR ``sensor_msgs/msg/Imu``.

    After the 4-byte encapsulation: stamp (int32 sec, uint32 nanosec), the
    frame id (uint32 length including its NUL, then the bytes), padding to an
    8-byte boundary of the CDR body, then 40 float64 fields.
    """
    body = 12 + frame_len
    pad = -body % 8
    fields = [('encapsulation', 'V4'), ('sec', '<i4'), ('nanosec', '<u4'),
              ('frame_len', '<u4'), ('frame', f'V{frame_len}')]
    if pad:
        fields.append(('pad', f'V{pad}'))
    fields += [('q', '<f8', (4,)), ('q_cov', '<f8', (9,)), ('w', '<f8', (3,)),
               ('w_cov', '<f8', (9,)), ('a', '<f8', (3,)), ('a_cov', '<f8', (9,))]
    return np.dtype(fields)


def decode_imu_cdr(raws: Sequence[bytes]) -> ImuBatch | None:
    """Decode serialised ``sensor_msgs/msg/Imu`` messages (CDR) into an :class:`ImuBatch`.

    Gives exactly the values a CDR deserialiser gives. Returns None when the
    messages do not share one little-endian layout (another encapsulation,
    frame ids of different lengths, or a length that does not match); the
    caller then deserialises them one by one.
    """
    if not raws:
        return None
    first = raws[0]
    if len(first) < 16 or first[:4] != _CDR_LE:
        return None
    frame_len = int.from_bytes(first[12:16], 'little')
    dtype = _imu_dtype(frame_len)
    size = dtype.itemsize
    if any(len(raw) != size for raw in raws):
        return None
    rec = np.frombuffer(b''.join(raws), dtype=dtype)
    if np.any(rec['frame_len'] != frame_len) or \
            np.any(rec['encapsulation'] != rec['encapsulation'][0]):
        return None
    stamps = rec['sec'].astype(np.float64) + 1e-9 * rec['nanosec'].astype(np.float64)
    return ImuBatch(stamps=stamps, quaternion=rec['q'], omega=rec['w'], force=rec['a'],
                    has_quaternion=rec['q_cov'][:, 0] != -1.0,
                    has_omega=rec['w_cov'][:, 0] != -1.0,
                    has_force=rec['a_cov'][:, 0] != -1.0)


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
        self.max_ahead_s = float(params['max_dt_s'])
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

    def feed(self, role: str, msg: Any, receive_s: float) -> FeedResult:
        """Convert one message and pass it on; return what the engine did with it.

        The result accounts for the message as one input: ``accepted`` is 0
        or 1 and ``rejected`` holds its one reason otherwise.
        """
        handler = getattr(self, f'_on_{role}', None)
        if handler is None:
            raise KeyError(f'unknown input role {role!r}')
        stamp = self._stamp(msg, receive_s)
        if stamp is not None and self.use_header and stamp - receive_s > self.max_ahead_s:
            return self.engine.reject(self._source(role), 'future_stamp',
                                      f'{role} header stamp {stamp!r} is '
                                      f'{stamp - receive_s:.6g} s ahead of its receive time '
                                      f'{receive_s!r} (max_dt_s = {self.max_ahead_s:g} s)')
        result: FeedResult = handler(msg, stamp)
        return result

    def _source(self, role: str) -> str:
        """Return the engine input a role feeds (its counters' prefix)."""
        if role == 'twist' or (role == 'odom' and self.speed_source == 'odom'):
            return 'speed'
        return 'heading' if role == 'odom' else role

    def interleaved_value(self, role: str, msg: Any) -> tuple[int, float]:
        """Return the ``(kind, value)`` of a headerless heading or speed message.

        For an :class:`~navprop_ros.core.interleave.Interleaved` entry: the
        value the engine takes, converted as :meth:`feed` converts it.
        """
        if role == 'heading':
            return HEADING, float(msg.data) * DEG
        if role == 'speed':
            return SPEED, float(msg.data)
        raise KeyError(f'input role {role!r} has a header: it cannot be interleaved')

    def feed_imu_batch(self, batch: ImuBatch, receive_s: NDArray[np.float64],
                       interleaved: Interleaved | None = None) -> FeedResult:
        """Feed consecutive IMU messages at once: the same result as :meth:`feed` each.

        Parameters
        ----------
        batch : ImuBatch
            The messages (:func:`decode_imu_cdr`).
        receive_s : ndarray, shape (N,)
            Their receive (log) times, s.
        interleaved : Interleaved, optional
            Headerless headings and speeds that arrived among them (see
            :meth:`BudgetEngine.on_imu_batch`), by message position.

        Returns
        -------
        FeedResult
            The snapshots completed and the accounting of every message (the
            IMU messages and the interleaved ones).
        """
        events = Interleaved.empty() if interleaved is None else interleaved
        results: list[FeedResult] = []
        if self.use_header:
            ahead = batch.stamps - receive_s > self.max_ahead_s
            if np.any(ahead):
                results.append(self.engine.reject(
                    'imu', 'future_stamp', f'imu header stamps more than max_dt_s = '
                    f'{self.max_ahead_s:g} s ahead of their receive time', int(ahead.sum())))
                batch, receive_s, events = _drop_rows(batch, receive_s, events, ~ahead)
        masks = np.stack([batch.has_quaternion, batch.has_omega, batch.has_force], axis=1)
        # runs of messages that carry the same fields
        change = np.flatnonzero(np.any(masks[1:] != masks[:-1], axis=1)) + 1
        bounds = [0, *change.tolist(), len(batch)]
        for start, stop in zip(bounds[:-1], bounds[1:]):
            has_q, has_w, has_f = masks[start].tolist() if stop > start else (True,) * 3
            if not has_q and self.heading_source == 'imu':
                results.append(self.engine.warn(
                    'heading', 'no_orientation',
                    'heading.source is imu but the IMU has no orientation', stop - start))
            stamps = batch.stamps[start:stop] if self.use_header else receive_s[start:stop]
            results.append(self.engine.on_imu_batch(
                stamps,
                quaternion=batch.quaternion[start:stop] if has_q else None,
                omega=batch.omega[start:stop] if has_w else None,
                force=batch.force[start:stop] if has_f else None,
                interleaved=events.within(start, stop, last=stop == len(batch))))
        return combine(results)

    # -- handlers ------------------------------------------------------------------
    def _on_imu(self, msg: Any, stamp: float) -> FeedResult:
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
            warning = self.engine.warn('heading', 'no_orientation',
                                       'heading.source is imu but the IMU has no orientation')
            return combine([warning, self.engine.on_imu(stamp, omega=omega, force=force)])
        return self.engine.on_imu(stamp, quaternion=q, omega=omega, force=force)

    def _on_heading(self, msg: Any, stamp: float) -> FeedResult:
        return self.engine.on_heading(stamp, float(msg.data) * DEG)

    def _on_speed(self, msg: Any, stamp: float) -> FeedResult:
        return self.engine.on_speed(stamp, float(msg.data))

    def _on_twist(self, msg: Any, stamp: float) -> FeedResult:
        lin = msg.twist.linear
        return self.engine.on_speed(stamp, math.hypot(float(lin.x), float(lin.y)))

    def _on_odom(self, msg: Any, stamp: float) -> FeedResult:
        parts: list[FeedResult] = []
        if self.speed_source == 'odom':
            lin = msg.twist.twist.linear
            parts.append(self.engine.on_speed(stamp, math.hypot(float(lin.x), float(lin.y))))
        if self.heading_source == 'odom':
            q = _quaternion(msg.pose.pose.orientation)
            if not all(math.isfinite(v) for v in q) or \
                    abs(math.sqrt(sum(v * v for v in q)) - 1.0) > QUATERNION_TOLERANCE:
                parts.append(self.engine.reject('heading', 'non_unit_quaternion',
                                                'odometry orientation is not a unit quaternion'))
            else:
                parts.append(self.engine.on_heading(
                    stamp, heading_from_mat_lb(mat_from_quaternion(*q))))
        return _one_message(parts)

    def _on_temperature(self, msg: Any, stamp: float) -> FeedResult:
        return self.engine.on_temperature(stamp, float(msg.temperature))

    def _on_fix(self, msg: Any, stamp: float) -> FeedResult:
        if int(msg.status.status) < 0:  # STATUS_NO_FIX
            return self.engine.reject('fix', 'no_fix', 'NavSatFix status is NO_FIX')
        problem = fix_position_problem(msg)
        if problem is not None:
            return self.engine.reject('fix', 'bad_position', problem)
        cov = None
        if int(msg.position_covariance_type) != 0:  # not COVARIANCE_TYPE_UNKNOWN
            cov = np.array(msg.position_covariance, dtype=float).reshape(3, 3)
        return self.engine.on_fix(stamp, cov)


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


def _drop_rows(batch: ImuBatch, receive_s: NDArray[np.float64], events: Interleaved,
               keep: NDArray[np.bool_]) -> tuple[ImuBatch, NDArray[np.float64], Interleaved]:
    """Return a batch without the rows not kept; the interleaved inputs keep their place."""
    kept_before = np.concatenate([[0], np.cumsum(keep)]).astype(np.int64)
    fields = {name: getattr(batch, name)[keep] for name in
              ('stamps', 'quaternion', 'omega', 'force', 'has_quaternion', 'has_omega',
               'has_force')}
    moved = Interleaved(index=kept_before[events.index], kind=events.kind, value=events.value)
    return ImuBatch(**fields), receive_s[keep], moved


def _one_message(parts: list[FeedResult]) -> FeedResult:
    """Return the results of one message's inputs as the message's result.

    The message counts as accepted when its first input (the primary: the
    speed when both come from odometry) is; otherwise it is refused for the
    last reason raised.
    """
    merged = combine(parts)
    if not parts:
        return merged
    ok = min(parts[0].accepted, 1)
    rejected = {} if ok or merged.rejection is None else {merged.rejection.key: 1}
    return replace(merged, accepted=ok, rejected=rejected)


def pose_covariance36(snapshot: Snapshot) -> list[float]:
    """Return the 6x6 row-major pose covariance: ENU position (m^2), attitude (rad^2)."""
    cov = np.zeros((6, 6))
    cov[:3, :3] = snapshot.cov_pos
    cov[3:, 3:] = snapshot.cov_att
    return [float(x) for x in cov.reshape(-1)]
