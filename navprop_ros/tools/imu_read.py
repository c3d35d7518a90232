# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Read a bag's IMU topic into arrays (for navprop-allan and navprop-outages).

The ``imu`` role's topic (``--remap imu:=TOPIC``) is read in log-time order
with the replay's fast CDR decoder (:func:`navprop_ros.cdr.decode_imu_cdr`),
falling back to deserialising message by message; several bags are
concatenated in order. Stamps are the header stamps.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from navprop_ros.cdr import decode_imu_cdr
from navprop_ros.tools.bagio import Bag, check_roles, role_topics
from navprop_ros.tools.errors import NoImuError, ToolError

__all__ = ['ImuSeries', 'read_imu', 'imu_from_bag', 'series_from_pieces']

_BATCH = 8192


@dataclass(frozen=True, kw_only=True)
class ImuSeries:
    """IMU samples of a recording.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Header stamps, s.
    omega : ndarray, shape (N, 3)
        Angular rate, rad/s, IMU frame.
    force : ndarray, shape (N, 3)
        Specific force, m/s^2, IMU frame.
    quaternion : ndarray, shape (N, 4)
        Orientation ``(x, y, z, w)``, IMU frame to ENU.
    has_quaternion : ndarray of bool, shape (N,)
        The orientation is present (covariance[0] != -1).
    topic : str
        The topic read.
    """

    t: NDArray[np.float64]
    omega: NDArray[np.float64]
    force: NDArray[np.float64]
    quaternion: NDArray[np.float64]
    has_quaternion: NDArray[np.bool_]
    topic: str

    @property
    def rate_hz(self) -> float:
        """Median sample rate, Hz."""
        return float(1.0 / np.median(np.diff(self.t)))


def _decode(bag: Bag, raws: list[bytes], msgtype: str) -> list[NDArray[np.float64]]:
    batch = decode_imu_cdr(raws) if not bag.is_ros1 else None
    if batch is not None:
        return [batch.stamps[:, None], batch.omega, batch.force, batch.quaternion,
                batch.has_quaternion[:, None].astype(float)]
    rows = []
    for raw in raws:
        msg = bag.deserialize(raw, msgtype)
        w, a, q = msg.angular_velocity, msg.linear_acceleration, msg.orientation
        rows.append([msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, w.x, w.y, w.z,
                     a.x, a.y, a.z, q.x, q.y, q.z, q.w,
                     float(msg.orientation_covariance[0] != -1.0)])
    arr = np.array(rows, dtype=float).reshape(-1, 12)
    return [arr[:, :1], arr[:, 1:4], arr[:, 4:7], arr[:, 7:11], arr[:, 11:12]]


def imu_from_bag(bag: Bag, topic: str, *,
                 progress: bool = False) -> list[list[NDArray[np.float64]]]:
    """Return the decoded pieces of one open bag's IMU topic (see :func:`read_imu`)."""
    pieces: list[list[NDArray[np.float64]]] = []
    raws: list[bytes] = []
    msgtype = bag.topics[topic].msgtype
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=bag.topics[topic].count, unit='msg', desc=bag.path.name, leave=False)
    for _, _, _, raw in bag.raw_messages({topic}):
        raws.append(raw)
        if len(raws) == _BATCH:
            pieces.append(_decode(bag, raws, msgtype))
            if bar is not None:
                bar.update(len(raws))
            raws = []
    if raws:
        pieces.append(_decode(bag, raws, msgtype))
    if bar is not None:
        bar.close()
    if bag.stopped is not None:
        raise ToolError(f'{bag.path}: truncated or corrupt bag: {bag.stopped.describe()}')
    return pieces


def series_from_pieces(pieces: list[list[NDArray[np.float64]]], topic: str) -> ImuSeries:
    """Return the decoded pieces of :func:`imu_from_bag` joined in order as one series."""
    cols = [np.concatenate([p[i] for p in pieces]) for i in range(5)]
    return ImuSeries(t=cols[0][:, 0], omega=cols[1], force=cols[2], quaternion=cols[3],
                     has_quaternion=cols[4][:, 0] > 0.5, topic=topic)


def read_imu(paths: Sequence[Path], remaps: dict[str, str], *,
             progress: bool = False) -> ImuSeries:
    """Read the ``imu`` role of the bags, in order, into one :class:`ImuSeries`.

    Raises
    ------
    ToolError
        A bad bag, a missing or wrong IMU topic, stamps that go backwards.
    """
    topic = role_topics(('imu',), remaps)['imu']
    pieces: list[list[NDArray[np.float64]]] = []
    for path in paths:
        with Bag(Path(path)) as bag:
            check_roles(bag, {'imu': topic}, remapped=set(remaps) & {'imu'},
                        expected={'imu': 'sensor_msgs/msg/Imu'})
            pieces += imu_from_bag(bag, topic, progress=progress)
    if not pieces:
        raise NoImuError(f'{", ".join(map(str, paths))}: no IMU: topic {topic} has no messages')
    series = series_from_pieces(pieces, topic)
    t = series.t
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0])
        raise ToolError(f'{topic}: stamps do not increase at message {k + 1} '
                        f'({t[k]:.6f} s then {t[k + 1]:.6f} s)')
    return series
