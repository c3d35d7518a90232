# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's Table 1 closed-form position-error propagator.

Constant heading and speed, level triad at the start (or off level by the
report's beta and theta), sources as constants. Level axes X and Y are east and
north (ENU, REP-103); heading ``Az`` is true, clockwise from north, so the
velocity is ``V (sin Az, cos Az)``.

With ``M = mat_ls.T`` (row ``i`` is sensor axis ``i`` in the level frame),
``oc = 1 - cos(ws t)``, ``ts = t - sin(ws t)/ws`` and
``q = t^2 - 2 (1 - cos ws t)/ws^2``, Table 1 reads:

=====================  ========================================================
level misalignment     ``(X, Y) = R0 (psi_Y s + psi_X c, psi_Y c - psi_X s) oc``
azimuth misalignment   ``(X, Y) = psi_Z V t (c, s)``
accelerometer bias     ``(X, Y) = M[:, :2]^T b oc / ws^2``
scale factor           ``(X, Y) = -M[:, :2]^T diag(dK) M[:, :2] v ts``
gyro bias, level       ``(X, Y) = R0 (eps . M[:, 1], eps . M[:, 0]) ts``
gyro bias, azimuth     ``(X, Y) = (eps . M[:, 2]) v q``
=====================  ========================================================

with ``c, s = cos Az, sin Az``. These are the report's terms as printed,
including the ones that are not strictly physical (see docs/physics.md).
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navprop_ros.core.frames.earth import G0, R0, schuler_frequency
from navprop_ros.core.sensors.sources import SourceCoefficients, TERM_NAMES

__all__ = ['ReportBreakdown', 'report_sensitivity', 'report_position_error']


@dataclass(frozen=True)
class ReportBreakdown:
    """Per-term closed-form position error.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Time since alignment, s.
    per_term : ndarray, shape (12, n, 2)
        Error of each term of :data:`TERM_NAMES`, level (east, north), m.
    """

    time_s: NDArray[np.float64]
    per_term: NDArray[np.float64]

    @property
    def total(self) -> NDArray[np.float64]:
        """Component-wise sum of all terms, shape (n, 2), m."""
        out: NDArray[np.float64] = self.per_term.sum(axis=0)
        return out

    @property
    def rss(self) -> NDArray[np.float64]:
        """Horizontal magnitude of the total, shape (n,), m."""
        return np.hypot(self.total[:, 0], self.total[:, 1])

    def term(self, name: str) -> NDArray[np.float64]:
        """Return one term's (n, 2) error by name."""
        out: NDArray[np.float64] = self.per_term[TERM_NAMES.index(name)]
        return out


def report_sensitivity(time_s: ArrayLike, heading_rad: float, speed_mps: float,
                       mat_ls: NDArray[np.float64], *, radius_m: float = R0,
                       gravity_mps2: float = G0) -> NDArray[np.float64]:
    """Return the position error per unit coefficient (Table 1).

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Time since alignment, s (non-negative).
    heading_rad : float
        True heading, rad, clockwise from north.
    speed_mps : float
        Ground speed, m/s.
    mat_ls : ndarray, shape (3, 3)
        Sensor triad to level (ENU) at the start.
    radius_m, gravity_mps2 : float
        Earth radius and gravity of the Schuler loop.

    Returns
    -------
    ndarray, shape (n, 2, 12)
        d(east, north)/d(coefficient) in m per SI unit, columns in
        :data:`TERM_NAMES` order.
    """
    t = np.atleast_1d(np.asarray(time_s, dtype=float))
    ws = schuler_frequency(radius_m, gravity_mps2)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    vel_l = speed_mps * np.array([s, c])
    m_sl = np.asarray(mat_ls, dtype=float).T
    m_h = m_sl[:, :2]
    oc = 1.0 - np.cos(ws * t)
    ts = t - np.sin(ws * t) / ws
    q = t * t - 2.0 * oc / ws ** 2

    sens = np.zeros((t.size, 2, 12))
    # misalignment x, y, z
    sens[:, :, 0] = radius_m * np.outer(oc, [c, -s])
    sens[:, :, 1] = radius_m * np.outer(oc, [s, c])
    sens[:, :, 2] = np.outer(speed_mps * t, [c, s])
    # accelerometer bias: the sensor axis' level projection through the loop
    sens[:, :, 3:6] = (oc / ws ** 2)[:, None, None] * m_h.T[None]
    # scale factor, acting on the velocity as the report writes it
    sf_gain = -(m_h.T * (m_h @ vel_l)[None, :])
    sens[:, :, 6:9] = ts[:, None, None] * sf_gain[None]
    # gyro bias: level tilt growth (X from level-Y projection) plus azimuth error
    level = radius_m * np.stack([m_sl[:, 1], m_sl[:, 0]])
    sens[:, :, 9:12] = (ts[:, None, None] * level[None]
                        + q[:, None, None] * np.outer(vel_l, m_sl[:, 2])[None])
    return sens


def report_position_error(time_s: ArrayLike, heading_rad: float, speed_mps: float,
                          coefficients: SourceCoefficients,
                          mat_ls: NDArray[np.float64], **loop: float) -> ReportBreakdown:
    """Return the closed-form error of every term for the given coefficients.

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Time since alignment, s.
    heading_rad, speed_mps : float
        True heading (rad, clockwise from north) and ground speed (m/s).
    coefficients : SourceCoefficients
        Source values, SI.
    mat_ls : ndarray, shape (3, 3)
        Sensor triad to level (ENU).
    **loop
        ``radius_m`` and ``gravity_mps2`` of :func:`report_sensitivity`.

    Returns
    -------
    ReportBreakdown
        Per-term error, m, level east/north.
    """
    t = np.atleast_1d(np.asarray(time_s, dtype=float))
    sens = report_sensitivity(t, heading_rad, speed_mps, mat_ls, **loop)
    per_term = np.moveaxis(sens * coefficients.as_vector()[None, None, :], 2, 0)
    return ReportBreakdown(time_s=t, per_term=per_term)
