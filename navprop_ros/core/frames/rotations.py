# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Rotation utilities: frame conventions, attitude matrices, quaternions, headings.

Frames (pyins-style names: ``mat_ab`` takes a vector from frame b to frame a):

- ``l`` local level, ENU (REP-103): x east, y north, z up. The report's level
  axes X and Y are east and north.
- ``b`` body, REP-103: x forward, y left, z up.
- ``s`` sensor triad: the three sensor axes of the (simplex) triad.

The report's matrix ``M_SL`` has ``M_ij`` = component of sensor axis ``i`` on
level axis ``j``, that is ``M_SL = mat_ls.T`` with ``mat_ls = mat_lb @ mat_bs``.
"""

import math

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.errors import ConfigError

__all__ = [
    'rot_x', 'rot_y', 'rot_z', 'mat_lb_from_heading', 'mat_lb_from_euler',
    'tilt_matrix', 'heading_from_mat_lb', 'nearest_rotation',
    'check_rotation', 'level_tilt', 'mat_from_rpy', 'mat_from_quaternion',
]


def rot_x(angle_rad: float) -> NDArray[np.float64]:
    """Return the active rotation about x by ``angle_rad`` (shape (3, 3))."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> NDArray[np.float64]:
    """Return the active rotation about y by ``angle_rad`` (shape (3, 3))."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> NDArray[np.float64]:
    """Return the active rotation about z by ``angle_rad`` (shape (3, 3))."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mat_lb_from_heading(heading_rad: float) -> NDArray[np.float64]:
    """Return the body-to-level matrix of a level vehicle.

    Parameters
    ----------
    heading_rad : float
        True heading, rad, clockwise from north (the report's ``Az``).

    Returns
    -------
    ndarray, shape (3, 3)
        ``mat_lb``: FLU body to ENU level. The ENU yaw is ``pi/2 - heading``.
    """
    return rot_z(0.5 * math.pi - heading_rad)


def tilt_matrix(beta_rad: float, theta_rad: float) -> NDArray[np.float64]:
    """Return the off-level rotation of the triad at the start (body frame).

    The report's angles: ``beta`` about the forward axis (right side down
    positive, REP-103 roll) and ``theta`` about the lateral axis (nose up
    positive), applied as ``R_y(-theta) @ R_x(beta)``. This order and these
    signs reproduce the report's tilted run 634.

    Parameters
    ----------
    beta_rad, theta_rad : float
        Off-level angles, rad.

    Returns
    -------
    ndarray, shape (3, 3)
        Rotation from the tilted body to the level-heading body frame.
    """
    return rot_y(-theta_rad) @ rot_x(beta_rad)


def mat_lb_from_euler(heading_rad: float, beta_rad: float = 0.0,
                      theta_rad: float = 0.0) -> NDArray[np.float64]:
    """Return ``mat_lb`` for a heading and the report's off-level angles.

    Parameters
    ----------
    heading_rad : float
        True heading, rad, clockwise from north.
    beta_rad, theta_rad : float
        Off-level angles, rad (see :func:`tilt_matrix`).

    Returns
    -------
    ndarray, shape (3, 3)
        FLU body to ENU level.
    """
    return mat_lb_from_heading(heading_rad) @ tilt_matrix(beta_rad, theta_rad)


def heading_from_mat_lb(mat_lb: NDArray[np.float64]) -> float:
    """Return the true heading (rad, clockwise from north, in [0, 2 pi)).

    Parameters
    ----------
    mat_lb : ndarray, shape (3, 3)
        FLU body to ENU level.
    """
    forward_l = mat_lb[:, 0]
    return math.atan2(forward_l[0], forward_l[1]) % (2.0 * math.pi)


def level_tilt(mat_lb: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the attitude without its heading: roll and pitch only, (3, 3).

    ``mat_lb`` turned about the vertical so that its forward axis points
    east in the level projection, i.e. ``tilt`` with ``mat_lb =
    rot_z(psi) @ tilt`` for the forward axis' azimuth ``psi`` from east.

    Parameters
    ----------
    mat_lb : ndarray, shape (3, 3)
        FLU body to ENU level.
    """
    fwd = mat_lb[:, 0]
    return rot_z(-math.atan2(fwd[1], fwd[0])) @ mat_lb


def mat_from_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> NDArray[np.float64]:
    """Return ``R_z(yaw) @ R_y(pitch) @ R_x(roll)`` (REP-103 fixed-axis RPY).

    Parameters
    ----------
    roll_rad, pitch_rad, yaw_rad : float
        Angles, rad.

    Returns
    -------
    ndarray, shape (3, 3)
        Rotation from the rotated frame to the reference frame.
    """
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def mat_from_quaternion(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    """Return the rotation matrix of a unit quaternion (ROS order x, y, z, w).

    The quaternion is normalised first; a zero quaternion raises.

    Returns
    -------
    ndarray, shape (3, 3)
        Rotation from the child frame to the parent frame.
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0.0 or not math.isfinite(norm):
        raise ConfigError(f'quaternion ({x}, {y}, {z}, {w}) has no direction')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def nearest_rotation(mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the proper rotation nearest to ``mat`` in the Frobenius norm.

    Parameters
    ----------
    mat : ndarray, shape (3, 3)
        Any non-singular matrix.

    Returns
    -------
    ndarray, shape (3, 3)
        Orthonormal, determinant +1 (polar decomposition by SVD).
    """
    u, _, vt = np.linalg.svd(np.asarray(mat, dtype=float))
    d = np.sign(np.linalg.det(u @ vt))
    out: NDArray[np.float64] = u @ np.diag([1.0, 1.0, d]) @ vt
    return out


def check_rotation(mat: NDArray[np.float64], *, name: str = 'matrix',
                   tol: float = 1e-6) -> NDArray[np.float64]:
    """Validate a 3x3 rotation and return it as a float array.

    Parameters
    ----------
    mat : array_like, shape (3, 3) or (9,)
        Row-major matrix.
    name : str
        Name used in the error message (a parameter key).
    tol : float
        Largest accepted entry of ``|mat @ mat.T - I|`` and of ``|det - 1|``.

    Raises
    ------
    ConfigError
        If the matrix is not finite, not orthonormal or not right-handed.
    """
    arr = np.asarray(mat, dtype=float)
    if arr.size != 9:
        raise ConfigError(f'{name}: expected 9 numbers (3x3 row-major), got {arr.size}')
    arr = arr.reshape(3, 3)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name}: entries must be finite')
    err = float(np.max(np.abs(arr @ arr.T - np.eye(3))))
    if err > tol:
        raise ConfigError(f'{name}: not orthonormal (max |M M^T - I| = {err:.3g} > {tol:g})')
    det = float(np.linalg.det(arr))
    if abs(det - 1.0) > tol:
        raise ConfigError(f'{name}: not a proper rotation (det = {det:.6f}, expected +1)')
    return arr
