# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The horizontal error ellipse and its RViz marker (``~/error_ellipse``).

For a horizontal position error ``x ~ N(0, P)`` (``P`` the east-north block
of the position covariance, m^2) the ellipse ``x' P^-1 x <= k^2`` holds the
error with probability ``p`` when ``k^2 = -2 ln(1 - p)`` (the chi-square
quantile of 2 degrees of freedom). Its semi-axes are ``k sqrt(l1)`` and
``k sqrt(l2)``, ``l1 >= l2`` the eigenvalues of ``P``, the major axis at
``0.5 atan2(2 P_en, P_ee - P_nn)`` counter-clockwise from east (the frame's
x axis). This is the ellipse of the same probability as ``~/horizontal_error``
(a circle about the true position); the two differ in shape, not in
probability. Computed on plain floats: it is computed at every tick.
"""

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from navprop_ros.messages.cdr import encode_marker_cdr, MARKER_CYLINDER

__all__ = ['ErrorEllipse', 'error_ellipse', 'encode_ellipse_marker_cdr', 'ELLIPSE_NS',
           'ELLIPSE_HEIGHT_M', 'ELLIPSE_MIN_DIAMETER_M', 'ELLIPSE_COLOR']

#: the marker's namespace (its id is 0)
ELLIPSE_NS = 'navprop_error_ellipse'
#: the cylinder's height, m: a flat disc
ELLIPSE_HEIGHT_M = 0.05
#: the smallest diameter drawn, m (RViz refuses a zero scale)
ELLIPSE_MIN_DIAMETER_M = 1e-3
#: translucent orange, ``r, g, b, a``
ELLIPSE_COLOR = (1.0, 0.45, 0.0, 0.35)


@dataclass(frozen=True)
class ErrorEllipse:
    """A horizontal error ellipse.

    Attributes
    ----------
    semi_major_m, semi_minor_m : float
        Semi-axes, m (``semi_major_m >= semi_minor_m >= 0``).
    angle_rad : float
        Direction of the major axis, counter-clockwise from east (x), in
        ``(-pi/2, pi/2]``.
    """

    semi_major_m: float
    semi_minor_m: float
    angle_rad: float


def error_ellipse(cov_pos: Any, probability: float) -> ErrorEllipse:
    """Return the ellipse holding the horizontal error with ``probability``.

    Parameters
    ----------
    cov_pos : array_like, shape (2, 2) or (3, 3)
        Position covariance, ENU, m^2 (the east-north block is used; its
        off-diagonal is symmetrised).
    probability : float
        In (0, 1), e.g. ``alert.probability``.

    Returns
    -------
    ErrorEllipse
        Its semi-axes and the direction of its major axis.
    """
    (a, b_en, *_), (b_ne, c, *_) = np.asarray(cov_pos, dtype=np.float64)[:2, :2].tolist()
    b = 0.5 * (b_en + b_ne)
    mean = 0.5 * (a + c)
    half = math.hypot(0.5 * (a - c), b)
    scale = math.sqrt(-2.0 * math.log1p(-probability))
    angle = 0.5 * math.atan2(2.0 * b, a - c)
    if angle <= -0.5 * math.pi:  # atan2(-0.0, x < 0) is -pi: the same axis as +pi/2
        angle += math.pi
    return ErrorEllipse(semi_major_m=scale * math.sqrt(max(mean + half, 0.0)),
                        semi_minor_m=scale * math.sqrt(max(mean - half, 0.0)),
                        angle_rad=angle)


def encode_ellipse_marker_cdr(sec: int, nanosec: int, frame_id: str,
                              position: Sequence[float], ellipse: ErrorEllipse) -> bytes:
    """Return the serialised ``visualization_msgs/msg/Marker`` of ``ellipse``.

    A flat CYLINDER centred at ``position`` (m, in ``frame_id``), rotated
    about z to the major axis, its x and y scales the ellipse's diameters
    (at least :data:`ELLIPSE_MIN_DIAMETER_M`), :data:`ELLIPSE_HEIGHT_M` high,
    namespace :data:`ELLIPSE_NS`, id 0, no lifetime (each tick replaces it).
    """
    half = 0.5 * ellipse.angle_rad
    x, y, z = position
    return encode_marker_cdr(
        sec, nanosec, frame_id, ns=ELLIPSE_NS, marker_id=0, marker_type=MARKER_CYLINDER,
        pose=(x, y, z, 0.0, 0.0, math.sin(half), math.cos(half)),
        scale=(max(2.0 * ellipse.semi_major_m, ELLIPSE_MIN_DIAMETER_M),
               max(2.0 * ellipse.semi_minor_m, ELLIPSE_MIN_DIAMETER_M), ELLIPSE_HEIGHT_M),
        color=ELLIPSE_COLOR)
