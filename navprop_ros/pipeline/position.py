# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where ``~/covariance`` is drawn: at the vehicle, so RViz and Foxglove show the ellipse there.

The budget is an error about the vehicle, so the pose of ``~/covariance``
(and of the replay's ``/navprop/covariance``) is placed at the best known
vehicle position, in this order:

1. the latest accepted ``odom`` message's ``pose.pose.position`` (taken as
   it is: set ``frame_id`` to the odometry's frame, e.g. ``odom``);
2. otherwise the latest accepted ``fix``, as east, north, up (m) from the
   first accepted fix (the WGS-84 ECEF difference rotated into the ENU
   frame at the first fix: exact at any distance);
3. otherwise the origin of ``frame_id``.

Only messages the router accepted move the pose, so a refused odometry or
fix does not.
"""

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.cdr import ImuBatch
from navprop_ros.core.frames.geodesy import ecef_m, mat_ne
from navprop_ros.core.engine.interleave import Interleaved
from navprop_ros.core.engine.results import FeedResult
from navprop_ros.pipeline.routing import Router

#: ``ecef_m`` and ``mat_ne`` live in :mod:`navprop_ros.core.frames.geodesy` (kept here by name)
__all__ = ['VehiclePosition', 'PositionTap', 'ecef_m', 'mat_ne']


class VehiclePosition:
    """The vehicle's position for the covariance pose: odometry, else fixes, else the origin."""

    def __init__(self) -> None:
        self._odom: tuple[float, float, float] | None = None
        self._fix: tuple[float, float, float] | None = None
        self._origin: NDArray[np.float64] | None = None
        self._mat_ne: NDArray[np.float64] | None = None

    def take(self, role: str, msg: Any) -> None:
        """Take an accepted input: ``odom`` and ``fix`` carry a position, others are ignored."""
        if role == 'odom':
            p = msg.pose.pose.position
            xyz = (float(p.x), float(p.y), float(p.z))
            if all(math.isfinite(v) for v in xyz):
                self._odom = xyz
        elif role == 'fix':
            self._take_fix(float(msg.latitude), float(msg.longitude), float(msg.altitude))

    def _take_fix(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        if not all(math.isfinite(v) for v in (lat_deg, lon_deg)):
            return
        alt_m = alt_m if math.isfinite(alt_m) else 0.0
        ecef = ecef_m(lat_deg, lon_deg, alt_m)
        if self._origin is None or self._mat_ne is None:
            self._origin = ecef
            self._mat_ne = mat_ne(lat_deg, lon_deg)
        enu = self._mat_ne @ (ecef - self._origin)
        self._fix = (float(enu[0]), float(enu[1]), float(enu[2]))

    @property
    def source(self) -> str:
        """Return what the position comes from: ``odom``, ``fix`` or ``origin``."""
        return 'odom' if self._odom is not None else ('fix' if self._fix is not None
                                                      else 'origin')

    def xyz(self) -> tuple[float, float, float]:
        """Return the position for the pose, m, in ``frame_id`` (see the module)."""
        return self._odom or self._fix or (0.0, 0.0, 0.0)


class PositionTap:
    """A :class:`~navprop_ros.pipeline.routing.Router` that also moves a :class:`VehiclePosition`.

    Every accepted message is given to the position; everything else is the
    wrapped router's, so the replay uses it in the router's place.

    Parameters
    ----------
    router : Router
        The router wrapped.
    position : VehiclePosition
        The position moved.
    """

    def __init__(self, router: Router, position: VehiclePosition) -> None:
        self._router = router
        self.position = position

    @property
    def use_header(self) -> bool:
        """Return the wrapped router's ``use_header``."""
        return self._router.use_header

    def roles(self) -> tuple[str, ...]:
        """Return the wrapped router's roles."""
        return self._router.roles()

    def feed(self, role: str, msg: Any, receive_s: float) -> FeedResult:
        """Feed the router; an accepted message with a position moves the pose."""
        result = self._router.feed(role, msg, receive_s)
        if result.accepted:
            self.position.take(role, msg)
        return result

    def interleaved_value(self, role: str, msg: Any) -> tuple[int, float]:
        """Return the wrapped router's ``interleaved_value``."""
        return self._router.interleaved_value(role, msg)

    def feed_imu_batch(self, batch: ImuBatch, receive_s: NDArray[np.float64],
                       interleaved: Interleaved | None = None) -> FeedResult:
        """Feed the router (IMU messages carry no position)."""
        return self._router.feed_imu_batch(batch, receive_s, interleaved)
