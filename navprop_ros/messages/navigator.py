# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The navigator input (the navigation stack's own position) to plain values.

The consistency monitor (:mod:`navprop_ros.pipeline.monitor`) compares the
navigator's position with each fix. Three message types carry it
(:data:`~navprop_ros.messages.roles.NAVIGATOR_TYPES`):

- ``sensor_msgs/msg/NavSatFix`` (an INS's geodetic output, ``/ins/fix``):
  latitude and longitude, deg (``geodetic``);
- ``nav_msgs/msg/Odometry`` and ``geometry_msgs/msg/PoseWithCovarianceStamped``:
  ``pose.pose.position`` x (east) and y (north), m, in the REP-105 tangent
  plane whose origin is the first accepted fix (``local``; the convention of
  ``~/covariance``'s pose, :mod:`navprop_ros.pipeline.position`).
"""

import math
from dataclasses import dataclass
from typing import Any

from navprop_ros.messages.msgconv import fix_position_problem, fix_usable, stamp_seconds
from navprop_ros.messages.roles import NAVIGATOR_TYPES

__all__ = ['NavigatorSample', 'navigator_sample', 'navigator_kind', 'GEODETIC', 'LOCAL']

#: a position in latitude and longitude, deg
GEODETIC = 'geodetic'
#: a position in metres east and north of the first fix
LOCAL = 'local'


@dataclass(frozen=True)
class NavigatorSample:
    """One navigator position.

    Attributes
    ----------
    stamp_s : float
        Header stamp (or receive time, see :func:`navigator_sample`), s.
    frame : str
        :data:`GEODETIC` (``a``, ``b`` = latitude, longitude, deg) or
        :data:`LOCAL` (``a``, ``b`` = east, north, m).
    a, b : float
        The position.
    """

    stamp_s: float
    frame: str
    a: float
    b: float


def navigator_kind(msgtype: str) -> str | None:
    """Return the ``navigator.type`` of a ROS type name (``pkg/msg/Name``), or None."""
    for kind, name in NAVIGATOR_TYPES.items():
        if name == msgtype:
            return kind
    return None


def navigator_sample(msg: Any, kind: str, receive_s: float, *,
                     use_header: bool = True) -> NavigatorSample:
    """Return the position a navigator message of ``kind`` carries.

    Raises
    ------
    ValueError
        A NavSatFix without a fix or outside the plausible range, a non-finite
        position, or an unknown ``kind`` (the reason in the message).
    """
    stamp = stamp_seconds(msg) if use_header else receive_s
    if kind == 'navsatfix':
        if not fix_usable(msg):
            raise ValueError('navigator NavSatFix status is NO_FIX')
        problem = fix_position_problem(msg)
        if problem is not None:
            raise ValueError(f'navigator {problem}')
        return NavigatorSample(stamp, GEODETIC, float(msg.latitude), float(msg.longitude))
    if kind not in NAVIGATOR_TYPES:
        raise ValueError(f'navigator type {kind!r} is not one of {", ".join(NAVIGATOR_TYPES)}')
    p = msg.pose.pose.position
    east, north = float(p.x), float(p.y)
    if not (math.isfinite(east) and math.isfinite(north)):
        raise ValueError(f'navigator position ({east}, {north}) is not finite')
    return NavigatorSample(stamp, LOCAL, east, north)
