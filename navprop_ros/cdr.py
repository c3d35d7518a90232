# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Little-endian plain CDR of ``sensor_msgs/msg/Imu`` and ``std_msgs/msg/Float64`` as arrays.

The encoder writes the layout the decoder reads (one packed record per
message, :func:`imu_dtype`); both give exactly the bytes and values of a
CDR serialiser. Pure numpy: nothing here imports rclpy or rosbags.
"""

import numpy as np
from numpy.typing import NDArray

from navprop_ros.msgconv import _imu_dtype

__all__ = ['encode_imu_cdr', 'encode_float64_cdr', 'CDR_LE']

#: the CDR encapsulation header of little-endian plain CDR
CDR_LE = b'\x00\x01\x00\x00'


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
