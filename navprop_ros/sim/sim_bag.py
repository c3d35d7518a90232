# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The simulator's bag writer: the messages of a run, in log-time order, into MCAP."""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.cdr import encode_float64_cdr, encode_imu_cdr
from navprop_ros.core.frames.earth import radii_of_curvature
from navprop_ros.core.sensors.units import DEG
from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.sim.scenario import Scenario
from navprop_ros.sim.sensor_errors import ImuSamples, InsErrors
from navprop_ros.sim.trajectory import MessageTimes, Trajectory

if TYPE_CHECKING:
    from rosbags.typesys.store import MsgType

__all__ = ['SimMessages', 'SimResult', 'write_bag', 'ROLE_TYPES', 'IMU_COVARIANCES']

_T = TYPESTORE.types
#: message type of each role, in the order of equal log times
ROLE_TYPES = {
    'imu': 'sensor_msgs/msg/Imu',
    'heading': 'std_msgs/msg/Float64',
    'speed': 'std_msgs/msg/Float64',
    'temperature': 'sensor_msgs/msg/Temperature',
    'ins': 'sensor_msgs/msg/NavSatFix',
    'fix': 'sensor_msgs/msg/NavSatFix',
}
#: the IMU messages' orientation, angular velocity and acceleration covariances
IMU_COVARIANCES = (np.diag([1e-6, 1e-6, 1e-5]), np.diag([4e-10] * 3), np.diag([4e-6] * 3))
_CONNECTION_ORDER = ('imu', 'heading', 'speed', 'temperature', 'fix', 'ins')


@dataclass(frozen=True, kw_only=True)
class SimMessages:
    """What a run publishes, before serialisation.

    Attributes
    ----------
    times : MessageTimes
        Message times, ns from the start.
    imu : ImuSamples
        IMU content at ``times.imu``.
    heading_deg, speed_mps : ndarray
        Heading and speed message values at their times.
    ins : InsErrors
        INS error and fix noise, m.
    fix_up_m : ndarray
        Altitude error of each fix, m.
    """

    times: MessageTimes
    imu: ImuSamples
    heading_deg: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    ins: InsErrors
    fix_up_m: NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class SimResult:
    """What the simulation drew (for tests and tuning).

    Attributes
    ----------
    segments : list of ndarray
        Each navigator's random constants (12,), SI.
    fix_times : list of float
        Stamps of the published fixes, s.
    messages : dict
        Messages per role.
    """

    segments: list[NDArray[np.float64]]
    fix_times: list[float]
    messages: dict[str, int]


def _time(stamp_ns: int) -> 'MsgType':
    return _T['builtin_interfaces/msg/Time'](sec=stamp_ns // 1_000_000_000,
                                             nanosec=stamp_ns % 1_000_000_000)


def _navsatfix(stamp_ns: int, lat_deg: float, lon_deg: float, alt: float,
               cov: NDArray[np.float64], frame: str) -> 'MsgType':
    return _T['sensor_msgs/msg/NavSatFix'](
        header=_T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=frame),
        status=_T['sensor_msgs/msg/NavSatStatus'](status=0, service=1),
        latitude=lat_deg, longitude=lon_deg, altitude=alt,
        position_covariance=np.asarray(cov, dtype=np.float64).reshape(-1),
        position_covariance_type=2 if np.any(cov) else 0)


class _Serialiser:
    """CDR bytes of the k-th message of each role."""

    def __init__(self, sc: Scenario, traj: Trajectory, msgs: SimMessages) -> None:
        self.sc = sc
        self.traj = traj
        self.msgs = msgs
        self.start_ns = int(round(sc.start.time_s * 1e9))
        self.rows = {
            'imu': encode_imu_cdr(self.start_ns + msgs.times.imu, msgs.imu.quaternion,
                                  msgs.imu.omega_rps, msgs.imu.force_mps2,
                                  frame_id=sc.imu.frame_id, covariances=IMU_COVARIANCES),
            'heading': encode_float64_cdr(msgs.heading_deg),
            'speed': encode_float64_cdr(msgs.speed_mps),
        }
        self.lat_deg = traj.lat_rad / DEG
        self.lon_deg = traj.lon_rad / DEG
        self.calls: dict[str, Callable[[int], memoryview]] = {
            'temperature': self._temperature, 'ins': self._ins, 'fix': self._fix}

    def data(self, role: str, k: int) -> bytes:
        """Return the CDR of message ``k`` of ``role``."""
        if role in self.rows:
            row: bytes = self.rows[role][k].tobytes()
            return row
        return bytes(self.calls[role](k))

    def _temperature(self, k: int) -> memoryview:
        spec = self.sc.temperature
        ns = int(self.msgs.times.temperature[k])
        tc = spec.mean_c + spec.amplitude_c * math.sin(2 * math.pi * ns * 1e-9 / spec.period_s)
        msg = _T['sensor_msgs/msg/Temperature'](
            header=_T['std_msgs/msg/Header'](stamp=_time(self.start_ns + ns),
                                             frame_id=self.sc.imu.frame_id),
            temperature=round(tc, 3), variance=0.01)
        return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/Temperature')

    def _position_deg(self, ns: int, err: NDArray[np.float64]) -> tuple[float, float]:
        """Return the true position at ``ns`` plus ``err`` (east, north, m), deg."""
        t, alt = self.traj.t_s, self.traj.alt_m
        la = float(np.interp(ns * 1e-9, t, self.lat_deg))
        lo = float(np.interp(ns * 1e-9, t, self.lon_deg))
        r_n, r_e = radii_of_curvature(la * DEG)
        la += err[1] / (r_n + alt) / DEG
        lo += err[0] / ((r_e + alt) * math.cos(la * DEG)) / DEG
        return la, lo

    def _ins(self, k: int) -> memoryview:
        ns = int(self.msgs.times.ins[k])
        la, lo = self._position_deg(ns, self.msgs.ins.ins[ns])
        msg = _navsatfix(self.start_ns + ns, la, lo, self.traj.alt_m, np.zeros(9), 'ins')
        return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/NavSatFix')

    def _fix(self, k: int) -> memoryview:
        assert self.sc.fixes is not None
        ns = int(self.msgs.times.fix[k])
        la, lo = self._position_deg(ns, self.msgs.ins.fix[ns])
        sigma, up = self.sc.fixes.sigma_m, self.sc.fixes.sigma_up_m
        msg = _navsatfix(self.start_ns + ns, la, lo,
                         self.traj.alt_m + float(self.msgs.fix_up_m[k]),
                         np.diag([sigma ** 2, sigma ** 2, up ** 2]), 'gnss')
        return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/NavSatFix')


def _stream(times: MessageTimes) -> list[tuple[int, int, str, int]]:
    """Return ``(ns, order, role, k)`` of every message, in log-time order."""
    stream = []
    for order, role in enumerate(ROLE_TYPES):
        stream += [(int(ns), order, role, k) for k, ns in enumerate(getattr(times, role))]
    stream.sort()
    return stream


def write_bag(out: Path, sc: Scenario, traj: Trajectory, msgs: SimMessages) -> dict[str, int]:
    """Write the run's messages to a new MCAP rosbag2 ``out``; return the count per role."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    serialiser = _Serialiser(sc, traj, msgs)
    roles = [r for r in ROLE_TYPES if sc.fixes is not None or r not in ('ins', 'fix')]
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conn = {role: writer.add_connection(getattr(sc.topics, role), ROLE_TYPES[role],
                                        typestore=TYPESTORE) for role in _CONNECTION_ORDER
            if role in roles}
    counts: dict[str, int] = {}
    try:
        for ns, _, role, k in _stream(msgs.times):
            counts[role] = counts.get(role, 0) + 1
            writer.write(conn[role], serialiser.start_ns + ns, serialiser.data(role, k))
    finally:
        writer.close()
    return counts
