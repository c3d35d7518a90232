# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The latest IMU sample, held raw and turned into body-frame kinematics on demand.

The engine holds the newest sample (zero-order hold); the matrices are built
only when a propagation step reads them, not per message. A batch row is
held by reference and turned into floats only when read (the batch path
holds several rows between two reads), and a field whose bits have not
changed since the last :meth:`ImuHold.refresh` is not converted again (the
same bits give the same matrices).
"""

import struct

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.rotations import heading_from_mat_lb, level_tilt, mat_from_quaternion

__all__ = ['ImuHold']

Rows = NDArray[np.float64] | None
_pack3 = struct.Struct('<3d').pack
_pack4 = struct.Struct('<4d').pack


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
        self._quaternion: tuple[float, ...] | None = None
        self._omega: tuple[float, ...] | None = None
        self._force: tuple[float, ...] | None = None
        self.dirty = False
        self.tilt: NDArray[np.float64] = np.eye(3)
        self.omega_b: NDArray[np.float64] = np.zeros(3)
        self.force_b: NDArray[np.float64] = np.array([0.0, 0.0, 9.80665])
        #: a batch row held but not yet turned into floats: (row, quaternion, omega, force)
        self._row: tuple[int, Rows, Rows, Rows] | None = None
        #: the bits tilt (and the heading), omega_b and force_b were last computed from
        #: (immutable values: a shallow copy of the hold refreshes without touching these)
        self._seen_quaternion = self._seen_omega = self._seen_force = b''
        self._heading: float | None = None

    @property
    def quaternion(self) -> tuple[float, ...] | None:
        """Return the held orientation ``(x, y, z, w)``, IMU frame to ENU (None: none yet)."""
        self._take_row()
        return self._quaternion

    @property
    def omega(self) -> tuple[float, ...] | None:
        """Return the held angular rate, IMU frame, rad/s (None: none yet)."""
        self._take_row()
        return self._omega

    @property
    def force(self) -> tuple[float, ...] | None:
        """Return the held specific force, IMU frame, m/s^2 (None: none yet)."""
        self._take_row()
        return self._force

    def store(self, quaternion: tuple[float, ...] | None, omega: tuple[float, ...] | None,
              force: tuple[float, ...] | None) -> None:
        """Hold a sample (IMU frame); an absent field keeps its previous value."""
        self._take_row()
        self._set(quaternion, omega, force)

    def _set(self, quaternion: tuple[float, ...] | None, omega: tuple[float, ...] | None,
             force: tuple[float, ...] | None) -> None:
        if quaternion is not None:
            self._quaternion = quaternion
        if omega is not None:
            self._omega = omega
        if force is not None:
            self._force = force
        self.dirty = True

    def store_row(self, row: int, quaternion: Rows, omega: Rows, force: Rows) -> None:
        """Hold row ``row`` of a batch (read as python floats, as :meth:`store`).

        The arrays must not change while the row is held.
        """
        pending = self._row
        if pending is not None and (pending[1] is not quaternion or pending[2] is not omega
                                    or pending[3] is not force):
            self._take_row()  # another batch's row: its fields count first
        self._row = (row, quaternion, omega, force)
        self.dirty = True

    def settle(self) -> None:
        """Read the held batch row now (before its arrays may change or go)."""
        self._take_row()

    def _take_row(self) -> None:
        """Turn the held batch row, if any, into the held sample."""
        pending = self._row
        if pending is None:
            return
        self._row = None
        row, quaternion, omega, force = pending
        self._set(None if quaternion is None else tuple(quaternion[row].tolist()),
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
        self._take_row()
        self.dirty = False
        mat_bi = self.mat_bi
        quaternion = self._quaternion
        heading = None
        if quaternion is not None:
            bits = _pack4(*quaternion)
            if bits != self._seen_quaternion:
                mat_lb = mat_from_quaternion(*quaternion) @ mat_bi.T
                self._heading = heading_from_mat_lb(mat_lb) if self.heading_from_imu else None
                self.tilt = level_tilt(mat_lb)
                self._seen_quaternion = bits
            heading = self._heading
        if self._omega is not None:
            bits = _pack3(*self._omega)
            if bits != self._seen_omega:
                self.omega_b = mat_bi @ np.array(self._omega)
                self._seen_omega = bits
        if self._force is not None:
            bits = _pack3(*self._force)
            if bits != self._seen_force:
                self.force_b = mat_bi @ np.array(self._force)
                self._seen_force = bits
        return heading
