# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Read a bag's IMU topic into arrays (for navprop-allan and navprop-outages).

The ``imu`` role's topic (``--remap imu:=TOPIC``) is read in log-time order
with the replay's fast CDR decoder (:func:`navprop_ros.messages.cdr.decode_imu_cdr`),
falling back to deserialising message by message; several bags are
concatenated in order. Stamps are the header stamps.
"""

import mmap
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.cdr import decode_imu_cdr
from navprop_ros.bags.bagio import Bag, check_roles, role_topics
from navprop_ros.bags.errors import NoImuError
from navprop_ros.errors import ToolError
from navprop_ros.bags.formats import MCAP_MAGIC
from navprop_ros.bags.salvage.mcap import chunk_records

__all__ = ['ImuSeries', 'read_imu', 'imu_from_bag', 'series_from_pieces', 'mcap_raws']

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


def _decode(bag: Bag, raws: Sequence[bytes] | Sequence[memoryview],
            msgtype: str) -> list[NDArray[np.float64]]:
    # the bulk read's memoryviews act as bytes for the decoder (length, slices, join)
    batch = decode_imu_cdr(cast(Sequence[bytes], raws)) if not bag.is_ros1 else None
    if batch is not None:
        return [batch.stamps[:, None], batch.omega, batch.force, batch.quaternion,
                batch.has_quaternion[:, None].astype(float)]
    rows = []
    for raw in raws:
        msg = bag.deserialize(bytes(raw), msgtype)
        w, a, q = msg.angular_velocity, msg.linear_acceleration, msg.orientation
        rows.append([msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, w.x, w.y, w.z,
                     a.x, a.y, a.z, q.x, q.y, q.z, q.w,
                     float(msg.orientation_covariance[0] != -1.0)])
    arr = np.array(rows, dtype=float).reshape(-1, 12)
    return [arr[:, :1], arr[:, 1:4], arr[:, 4:7], arr[:, 7:11], arr[:, 11:12]]


#: bytes before a message record's data: opcode, length, channel, sequence, log and publish time
_MESSAGE_HEAD = 31


class _Layout(Exception):
    """An MCAP layout the bulk read does not take (the caller reads through rosbags)."""


class _McapBulk:
    """The messages of one topic of a healthy MCAP file, cut out of each chunk with numpy."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.channels: set[int] = set()
        self.times: list[NDArray[np.uint64]] = []
        self.rows: list[NDArray[np.uint8]] = []

    def records(self, buf: memoryview, pos: int, end: int, top: bool) -> None:
        """Read the records in ``buf[pos:end]`` (a chunk's, or the file's if ``top``)."""
        while pos < end:
            op, length = struct.unpack_from('<BQ', buf, pos)
            body = pos + 9
            if body + length > end:
                raise _Layout('cut record')
            if op == 0x04:
                cid, = struct.unpack_from('<H', buf, body)
                n, = struct.unpack_from('<I', buf, body + 4)
                if bytes(buf[body + 8:body + 8 + n]).decode() == self.topic:
                    self.channels.add(cid)
            elif op == 0x05:
                if top or not self._regular(buf, pos, end, length):
                    raise _Layout('messages of several sizes or channels in a chunk')
                return
            elif op == 0x06 and top:
                data = memoryview(chunk_records(buf, body))
                self.records(data, 0, len(data), False)
            elif op in (0x02, 0x0F) and top:  # footer, data end
                return
            pos = body + length

    def _regular(self, buf: memoryview, pos: int, end: int, length: int) -> bool:
        """Take every record from ``pos`` to ``end`` at once if all are messages of one size."""
        size = 9 + length
        if (end - pos) % size:
            return False
        arr = np.frombuffer(buf, dtype=np.uint8, count=end - pos, offset=pos).reshape(-1, size)
        if np.any(arr[:, 0] != 0x05) or \
                np.any(arr[:, 1:9].copy().view('<u8')[:, 0] != length):
            return False
        keep = np.isin(arr[:, 9:11].copy().view('<u2')[:, 0], list(self.channels))
        if not np.any(keep):
            return True
        self.times.append(arr[keep, 15:23].copy().view('<u8')[:, 0])
        self.rows.append(arr[keep, _MESSAGE_HEAD:])
        return True


def mcap_raws(bag: Bag, topic: str) -> list[memoryview] | None:
    """Return a topic's raw messages of a healthy one-file MCAP bag in log-time order, or None.

    The rosbags reader costs about 10 us per message in Python; a recording
    whose chunks each hold messages of one size (an IMU alone in its bag, as
    a static recording for ``navprop-allan`` is) is cut out of each chunk at
    once here. None (read through rosbags instead) for another format, a
    damaged bag (:attr:`Bag.partial`), chunks that mix sizes or channels
    (other topics interleaved), an unknown chunk compression, any record that
    does not parse, or a message count other than the bag's own.
    """
    if bag.format != 'mcap' or bag.partial or len(bag.files) != 1 or topic not in bag.topics:
        return None
    bulk = _McapBulk(topic)
    try:
        with bag.files[0].open('rb') as f, \
                mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            view = memoryview(mm)
            try:
                if bytes(view[:8]) != MCAP_MAGIC:
                    return None
                bulk.records(view, 8, len(view), True)
                if len({r.shape[1] for r in bulk.rows}) != 1:
                    return None
                flat = np.concatenate(bulk.rows)  # one copy, out of the file's pages
                bulk.rows = []
            finally:
                view.release()
    except (_Layout, struct.error, ValueError, OSError):
        return None
    if flat.shape[0] != bag.topics[topic].count:
        return None
    times = np.concatenate(bulk.times)
    if np.any(times[1:] < times[:-1]):
        flat = flat[np.argsort(times, kind='stable')]
    size = flat.shape[1]
    whole = flat.reshape(-1).data
    return [whole[i:i + size] for i in range(0, len(whole), size)]


def imu_from_bag(bag: Bag, topic: str, *,
                 progress: bool = False) -> list[list[NDArray[np.float64]]]:
    """Return the decoded pieces of one open bag's IMU topic (see :func:`read_imu`).

    A healthy MCAP bag of fixed-size messages is read in bulk (:func:`mcap_raws`).
    """
    bulk = mcap_raws(bag, topic)
    if bulk is not None:
        msgtype = bag.topics[topic].msgtype
        return [_decode(bag, bulk[i:i + _BATCH], msgtype) for i in range(0, len(bulk), _BATCH)]
    pieces: list[list[NDArray[np.float64]]] = []
    raws: list[bytes] = []
    msgtype = bag.topics[topic].msgtype
    bar = None
    if progress:
        from tqdm import tqdm  # type: ignore[import-untyped]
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
