# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Little-endian plain CDR: ``Imu`` and ``Float64`` as arrays, the budget's ``DiagnosticArray``.

The encoder writes the layout the decoder reads (one packed record per
message, :func:`_imu_dtype`); both give exactly the bytes and values of a
CDR serialiser. :func:`decode_imu_cdr` reads serialised IMU messages
straight into an :class:`ImuBatch` (the replay's fast path);
:meth:`ImuBatch.from_messages` gathers deserialised ones the same way.
:func:`decode_float64_value_cdr` reads one ``Float64``'s value (the
replay's headerless inputs). :func:`encode_vector3_stamped_cdr` and
:func:`encode_marker_cdr` write ``~/budget`` and ``~/error_ellipse``.
:func:`encode_diagnostics_cdr` writes the
node's ``/diagnostics`` message from a
:class:`~navprop_ros.messages.diagnostics.BudgetStatus` without building the ~60
``KeyValue`` message objects rclpy would convert one by one.
Pure numpy: nothing here imports rclpy or rosbags.
"""

import functools
import struct
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.diagnostics import BudgetStatus
from navprop_ros.messages.msgconv import stamp_seconds

__all__ = ['ImuBatch', 'decode_imu_cdr', 'encode_imu_cdr', 'encode_float64_cdr',
           'encode_float64_value_cdr', 'encode_bool_cdr', 'encode_pose_covariance_cdr',
           'encode_diagnostics_cdr', 'decode_float64_value_cdr', 'encode_vector3_stamped_cdr',
           'encode_marker_cdr', 'MARKER_CYLINDER', 'CDR_LE']

#: the CDR encapsulation header of little-endian plain CDR
CDR_LE = b'\x00\x01\x00\x00'


@dataclass(frozen=True, kw_only=True)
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

    def rows(self, start: int, stop: int) -> 'ImuBatch':
        """Return messages ``[start, stop)`` (views of these arrays)."""
        return ImuBatch(stamps=self.stamps[start:stop], quaternion=self.quaternion[start:stop],
                        omega=self.omega[start:stop], force=self.force[start:stop],
                        has_quaternion=self.has_quaternion[start:stop],
                        has_omega=self.has_omega[start:stop],
                        has_force=self.has_force[start:stop])

    @classmethod
    def from_messages(cls, msgs: Sequence[Any]) -> 'ImuBatch':
        """Gather ``sensor_msgs/msg/Imu`` messages (read by attribute) into arrays.

        The same numbers as :func:`decode_imu_cdr` and as
        :meth:`navprop_ros.pipeline.routing.InputRouter.feed` reads, for messages that
        do not share one CDR layout.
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


@functools.lru_cache(maxsize=8)
def _imu_dtype(frame_len: int) -> np.dtype:
    """Return the packed layout of a little-endian CDR ``sensor_msgs/msg/Imu``.

    After the 4-byte encapsulation: stamp (int32 sec, uint32 nanosec), the
    frame id (uint32 length including its NUL, then the bytes), padding to an
    8-byte boundary of the CDR body, then 40 float64 fields.
    """
    body = 12 + frame_len
    pad = -body % 8
    fields: list[tuple[Any, ...]] = [('encapsulation', 'V4'), ('sec', '<i4'), ('nanosec', '<u4'),
                                     ('frame_len', '<u4'), ('frame', f'V{frame_len}')]
    if pad:
        fields.append(('pad', f'V{pad}'))
    fields += [('q', '<f8', (4,)), ('q_cov', '<f8', (9,)), ('w', '<f8', (3,)),
               ('w_cov', '<f8', (9,)), ('a', '<f8', (3,)), ('a_cov', '<f8', (9,))]
    return np.dtype(fields)


def _imu_size(frame_len: int) -> int:
    """Return the bytes of a little-endian CDR ``Imu`` whose frame id takes ``frame_len``."""
    body = 12 + frame_len
    return 4 + body + (-body % 8) + 37 * 8


@functools.lru_cache(maxsize=8)
def _imu_head_dtype(size: int) -> np.dtype:
    """Return a record of ``size`` bytes that reads only the encapsulation and frame length.

    Both as little-endian uint32 (equal bytes, equal integers), at offsets 0
    and 12 of the layout of :func:`_imu_dtype`.
    """
    return np.dtype({'names': ['encapsulation', 'frame_len'], 'formats': ['<u4', '<u4'],
                     'offsets': [0, 12], 'itemsize': size})


#: :data:`CDR_LE` read as a little-endian uint32
_CDR_LE_U32 = int.from_bytes(CDR_LE, 'little')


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
    if len(first) < 16 or first[:4] != CDR_LE:
        return None
    frame_len = int.from_bytes(first[12:16], 'little')
    if _imu_size(frame_len) != len(first):
        return None  # a length field that does not fit the message (a crafted one too)
    dtype = _imu_dtype(frame_len)
    size = dtype.itemsize
    if set(map(len, raws)) != {size}:
        return None
    blob = b''.join(raws)
    head = np.frombuffer(blob, dtype=_imu_head_dtype(size))
    if np.count_nonzero(head['frame_len'] != frame_len) or \
            np.count_nonzero(head['encapsulation'] != _CDR_LE_U32):
        return None
    rec = np.frombuffer(blob, dtype=dtype)
    # exact: int32 and uint32 to float64, then the same product and sum
    stamps = np.add(rec['sec'], np.multiply(rec['nanosec'], 1e-9, dtype=np.float64),
                    dtype=np.float64)
    return ImuBatch(stamps=stamps, quaternion=rec['q'], omega=rec['w'], force=rec['a'],
                    has_quaternion=rec['q_cov'][:, 0] != -1.0,
                    has_omega=rec['w_cov'][:, 0] != -1.0,
                    has_force=rec['a_cov'][:, 0] != -1.0)


def encode_imu_cdr(stamps_ns: NDArray[np.int64], quaternion: NDArray[np.float64],
                   omega: NDArray[np.float64], force: NDArray[np.float64], *, frame_id: str,
                   covariances: tuple[NDArray[np.float64], NDArray[np.float64],
                                      NDArray[np.float64]]) -> NDArray[np.uint8]:
    """Return serialised ``sensor_msgs/msg/Imu`` messages, one row of bytes each.

    Parameters
    ----------
    stamps_ns : ndarray of int, shape (N,)
        Header stamps, ns since the epoch.
    quaternion : ndarray, shape (N, 4)
        Orientation ``(x, y, z, w)``.
    omega, force : ndarray, shape (N, 3)
        Angular velocity (rad/s) and linear acceleration (m/s^2).
    frame_id : str
        Header frame id (ASCII), the same for every message.
    covariances : tuple of three ndarray, shape (9,) or (3, 3)
        Orientation, angular velocity and linear acceleration covariances,
        the same for every message.

    Returns
    -------
    ndarray of uint8, shape (N, size)
        Row ``k`` is message ``k``'s CDR (``bytes(row)``).
    """
    frame = frame_id.encode('ascii') + b'\x00'
    rec = np.zeros(len(stamps_ns), dtype=_imu_dtype(len(frame)))
    rec['encapsulation'] = np.frombuffer(CDR_LE, dtype='V4')[0]
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    rec['sec'] = stamps // 1_000_000_000
    rec['nanosec'] = stamps % 1_000_000_000
    rec['frame_len'] = len(frame)
    rec['frame'] = np.frombuffer(frame, dtype=f'V{len(frame)}')[0]
    rec['q'] = quaternion
    rec['w'] = omega
    rec['a'] = force
    for key, cov in zip(('q_cov', 'w_cov', 'a_cov'), covariances):
        rec[key] = np.asarray(cov, dtype=np.float64).reshape(9)
    return rec.view(np.uint8).reshape(len(rec), rec.dtype.itemsize)


def encode_float64_cdr(values: NDArray[np.float64]) -> NDArray[np.uint8]:
    """Return serialised ``std_msgs/msg/Float64`` messages, one 12-byte row each."""
    blob = np.zeros((np.size(values), 12), dtype=np.uint8)
    blob[:, :4] = np.frombuffer(CDR_LE, dtype=np.uint8)
    blob[:, 4:12] = np.ascontiguousarray(values, dtype='<f8').view(np.uint8).reshape(-1, 8)
    return blob


_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_PADS = (b'', b'\x00', b'\x00\x00', b'\x00\x00\x00')
#: a string's NUL and the padding to the next 4-byte boundary, by its length (NUL included) mod 4
_ENDS = (b'\x00', b'\x00\x00\x00\x00', b'\x00\x00\x00', b'\x00\x00')


def _string_bytes(text: str) -> bytes:
    """Return a CDR string without its alignment: length (with the NUL), UTF-8, NUL."""
    data = text.encode('utf-8')
    return _U32.pack(len(data) + 1) + data + b'\x00'


def _padded_string(text: str) -> bytes:
    """Return a CDR string that starts 4-aligned, padded to the next 4-byte boundary."""
    data = text.encode('utf-8')
    size = len(data) + 1
    return _U32.pack(size) + data + _ENDS[size % 4]


#: the keys are a fixed set and most values repeat from tick to tick: each encoded once
_string_cdr = functools.lru_cache(maxsize=4096)(_padded_string)


def _put_string(buf: bytearray, text: str) -> None:
    """Append a 4-aligned CDR string (the stream's data start after the 4-byte header)."""
    buf += _PADS[-len(buf) % 4]
    buf += _string_bytes(text)


def encode_diagnostics_cdr(sec: int, nanosec: int, status: BudgetStatus, *,
                           frame_id: str = '') -> bytes:
    """Return a serialised ``diagnostic_msgs/msg/DiagnosticArray`` holding one status.

    The bytes a CDR serialiser writes for ``DiagnosticArray(header=(stamp,
    frame_id), status=[DiagnosticStatus(level, name, message, hardware_id,
    values=[KeyValue(key, value), ...])])``. The key-values start 4-aligned,
    so each string is its own padded piece (:func:`_padded_string`, cached:
    the keys are a fixed set and most values repeat), joined at once; the
    last one's padding is not part of the message.

    Parameters
    ----------
    sec, nanosec : int
        Header stamp.
    status : BudgetStatus
        The status; its ``values`` in order.
    frame_id : str
        Header frame id.
    """
    buf = _header(sec, nanosec, frame_id)
    buf += _PADS[-len(buf) % 4]
    buf += _U32.pack(1)
    buf.append(status.level)
    for text in (status.name, status.message, status.hardware_id):
        _put_string(buf, text)
    buf += _PADS[-len(buf) % 4]
    buf += _U32.pack(len(status.values))
    if not status.values:
        return bytes(buf)
    pieces = [bytes(buf)]
    pieces += [_string_cdr(text) for pair in status.values for text in pair]
    out = b''.join(pieces)
    last = pieces[-1]
    trailing = len(last) - 4 - _U32.unpack_from(last)[0]
    return out[:len(out) - trailing]


_POSE_COV = struct.Struct('<7d36d')
_FLOAT64 = struct.Struct('<4sd')
_BOOL = struct.Struct('<4s?')


def _header(sec: int, nanosec: int, frame_id: str) -> bytearray:
    """Return the encapsulation and a ``std_msgs/msg/Header`` (no padding after it)."""
    buf = bytearray(CDR_LE)
    buf += _TIME.pack(sec, nanosec)
    _put_string(buf, frame_id)
    return buf


def _eight_aligned(buf: bytearray) -> bytearray:
    """Pad ``buf`` so that doubles that follow are 8-aligned from the data start."""
    buf += bytes((4 - len(buf)) % 8)
    return buf


def encode_pose_covariance_cdr(sec: int, nanosec: int, frame_id: str,
                               pose: Sequence[float], covariance: Sequence[float]) -> bytes:
    """Return a serialised ``geometry_msgs/msg/PoseWithCovarianceStamped``.

    Parameters
    ----------
    sec, nanosec : int
        Header stamp.
    frame_id : str
        Header frame id.
    pose : sequence of 7 float
        Position ``x, y, z`` (m) and orientation quaternion ``x, y, z, w``.
    covariance : sequence of 36 float
        Row-major 6 x 6 pose covariance (m^2, rad^2).
    """
    buf = _eight_aligned(_header(sec, nanosec, frame_id))
    buf += _POSE_COV.pack(*pose, *covariance)
    return bytes(buf)


def encode_float64_value_cdr(value: float) -> bytes:
    """Return one serialised ``std_msgs/msg/Float64``."""
    return _FLOAT64.pack(CDR_LE, value)


def decode_float64_value_cdr(raw: bytes) -> float | None:
    """Return the value of one serialised ``std_msgs/msg/Float64`` in little-endian CDR.

    Gives exactly the value a CDR deserialiser gives (NaN and infinities
    included), without building the message.

    Parameters
    ----------
    raw : bytes
        The serialised message.

    Returns
    -------
    float or None
        Its ``data`` (unit as published), when ``raw`` is 12 bytes starting
        with :data:`CDR_LE`; None otherwise (big-endian CDR or another
        layout: the caller deserialises it).
    """
    if len(raw) == 12 and raw[:4] == CDR_LE:
        value: float = _FLOAT64.unpack(raw)[1]
        return value
    return None


def encode_bool_cdr(value: bool) -> bytes:
    """Return one serialised ``std_msgs/msg/Bool``."""
    return _BOOL.pack(CDR_LE, value)


_VECTOR3 = struct.Struct('<3d')


def encode_vector3_stamped_cdr(sec: int, nanosec: int, frame_id: str,
                               vector: Sequence[float]) -> bytes:
    """Return a serialised ``geometry_msgs/msg/Vector3Stamped``.

    Parameters
    ----------
    sec, nanosec : int
        Header stamp.
    frame_id : str
        Header frame id.
    vector : sequence of 3 float
        ``x, y, z``.
    """
    buf = _eight_aligned(_header(sec, nanosec, frame_id))
    buf += _VECTOR3.pack(*vector)
    return bytes(buf)


#: ``visualization_msgs/msg/Marker.CYLINDER``
MARKER_CYLINDER = 3
_MARKER_HEAD = struct.Struct('<3i')
_MARKER_BODY = struct.Struct('<10d4f')
#: after the colour (4-aligned): lifetime 0, frame_locked false, no points, no colours, no
#: texture_resource, an empty texture (header stamp 0, frame_id, format, data), no
#: uv_coordinates, text, mesh_resource, an empty mesh_file (filename, data) and
#: mesh_use_embedded_materials false
_EMPTY = _padded_string('')
_MARKER_TAIL = (struct.pack('<iI?xxx', 0, 0, False) + _U32.pack(0) * 2 + _EMPTY
                + _TIME.pack(0, 0) + _EMPTY * 2 + _U32.pack(0) + _U32.pack(0) + _EMPTY * 3
                + _U32.pack(0) + b'\x00')


def encode_marker_cdr(sec: int, nanosec: int, frame_id: str, *, ns: str, marker_id: int,
                      marker_type: int, pose: Sequence[float], scale: Sequence[float],
                      color: Sequence[float]) -> bytes:
    """Return a serialised ``visualization_msgs/msg/Marker`` (Jazzy), action ADD.

    Everything not given is empty: no lifetime (kept until replaced), not
    frame-locked, no points, colours, texture, text or mesh.

    Parameters
    ----------
    sec, nanosec : int
        Header stamp.
    frame_id : str
        Header frame id.
    ns : str
        Marker namespace.
    marker_id : int
        Marker id (int32).
    marker_type : int
        Marker type, such as :data:`MARKER_CYLINDER`.
    pose : sequence of 7 float
        Position ``x, y, z`` (m) and orientation quaternion ``x, y, z, w``.
    scale : sequence of 3 float
        Scale ``x, y, z`` (m; a cylinder's diameters and height).
    color : sequence of 4 float
        ``r, g, b, a`` in [0, 1].
    """
    buf = _header(sec, nanosec, frame_id)
    _put_string(buf, ns)
    buf += _PADS[-len(buf) % 4]
    buf += _MARKER_HEAD.pack(marker_id, marker_type, 0)
    buf += bytes((4 - len(buf)) % 8)  # the pose's doubles are 8-aligned from the data start
    buf += _MARKER_BODY.pack(*pose, *scale, *color)
    buf += _MARKER_TAIL
    return bytes(buf)
