# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The latest IMU sample, held raw and turned into body-frame kinematics on demand.

The engine holds the newest sample (zero-order hold); the matrices are built
only when a propagation step reads them, not per message.
"""

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.rotations import heading_from_mat_lb, level_tilt, mat_from_quaternion

__all__ = ['ImuHold']

Rows = NDArray[np.float64] | None


class ImuHold:
    """The newest IMU sample and what it says about the body.

    Parameters
    ----------
    mat_bi : ndarray, shape (3, 3)
        IMU frame to body frame (FLU): the mounting.
    heading_from_imu : bool
        The orientation gives the heading too (``heading.source: imu``).

    Attributes
    ----------
    tilt : ndarray, shape (3, 3)
        Body to level attitude without its heading (roll and pitch), ENU.
    omega_b : ndarray, shape (3,)
        Angular rate, body frame, rad/s.
    force_b : ndarray, shape (3,)
        Specific force, body frame, m/s^2.
    """

    def __init__(self, mat_bi: NDArray[np.float64], heading_from_imu: bool) -> None:
        self.mat_bi = mat_bi
        self.heading_from_imu = heading_from_imu
        self.quaternion: tuple[float, ...] | None = None
        self.omega: tuple[float, ...] | None = None
        self.force: tuple[float, ...] | None = None
        self.dirty = False
        self.tilt: NDArray[np.float64] = np.eye(3)
        self.omega_b: NDArray[np.float64] = np.zeros(3)
        self.force_b: NDArray[np.float64] = np.array([0.0, 0.0, 9.80665])

    def store(self, quaternion: tuple[float, ...] | None, omega: tuple[float, ...] | None,
              force: tuple[float, ...] | None) -> None:
        """Hold a sample (IMU frame); an absent field keeps its previous value."""
        if quaternion is not None:
            self.quaternion = quaternion
        if omega is not None:
            self.omega = omega
        if force is not None:
            self.force = force
        self.dirty = True

    def store_row(self, row: int, quaternion: Rows, omega: Rows, force: Rows) -> None:
        """Hold row ``row`` of a batch (as python floats, as :meth:`store`)."""
        self.store(None if quaternion is None else tuple(quaternion[row].tolist()),
                   None if omega is None else tuple(omega[row].tolist()),
                   None if force is None else tuple(force[row].tolist()))

    def refresh(self) -> float | None:
        """Convert the held raw sample to body-frame tilt, rate and force.

        Returns
        -------
        float or None
            The orientation's heading, rad, clockwise from north, with
            ``heading_from_imu`` once an orientation is held; else None.
        """
        self.dirty = False
        mat_bi = self.mat_bi
        heading = None
        if self.quaternion is not None:
            mat_lb = mat_from_quaternion(*self.quaternion) @ mat_bi.T
            if self.heading_from_imu:
                heading = heading_from_mat_lb(mat_lb)
            self.tilt = level_tilt(mat_lb)
        if self.omega is not None:
            self.omega_b = mat_bi @ np.array(self.omega)
        if self.force is not None:
            self.force_b = mat_bi @ np.array(self.force)
        return heading
