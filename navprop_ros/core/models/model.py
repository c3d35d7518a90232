# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The interface every error model offers to the budget engine.

An error model holds the position-error state of one navigation solution
since its last alignment or fix, split into named terms (sources). The engine
(:mod:`navprop_ros.core.engine.budget`) drives it with :class:`Kinematics` samples,
zero-order held over each step, and reads covariances back.
"""

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ['Kinematics', 'ErrorModel']


@dataclass(frozen=True, kw_only=True)
class Kinematics:
    """What the vehicle is doing, held constant over one propagation step.

    Attributes
    ----------
    heading_rad : float
        True heading, rad, clockwise from north.
    speed_mps : float
        Ground speed along the heading, m/s (non-negative).
    mat_lb : ndarray, shape (3, 3)
        Body (FLU) to level (ENU) attitude; its heading agrees with
        ``heading_rad``.
    omega_ib_b : ndarray, shape (3,)
        Measured angular rate in the body frame, rad/s (zeros if unknown).
    f_ib_b : ndarray, shape (3,)
        Measured specific force in the body frame, m/s^2 (``[0, 0, g]`` if
        unknown).
    temperature_c : float or None
        Sensor temperature, degC, if a temperature topic is present.
    """

    heading_rad: float
    speed_mps: float
    mat_lb: NDArray[np.float64]
    omega_ib_b: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    f_ib_b: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 9.80665]))
    temperature_c: float | None = None

    @property
    def velocity_l(self) -> NDArray[np.float64]:
        """Horizontal velocity (east, north), m/s, shape (2,)."""
        return self.speed_mps * np.array([np.sin(self.heading_rad), np.cos(self.heading_rad)])


class ErrorModel(Protocol):
    """A position-error model the budget engine can drive.

    All covariances are in the level frame (ENU), SI units (m^2, rad^2).
    """

    #: names of the budget terms, in a fixed order
    term_names: tuple[str, ...]
    #: the model is linearised at a latitude and altitude (the factory's ``where``)
    uses_position: bool
    #: the dynamics read the measured specific force and rate: the forecast holds the
    #: unaccelerated motion (:func:`~navprop_ros.core.engine.held_motion.held_kinematics`) instead
    forecast_holds_motion: bool

    def realign(self, kin: Kinematics) -> None:
        """Restart from alignment now: misalignment terms apply again."""

    def reset_position(self, cov_pos_m2: NDArray[np.float64], *, mode: str = 'reset') -> None:
        """Apply a position update with covariance (3, 3) ENU, m^2 (``fix.mode``)."""

    def propagate(self, dt_s: float, kin: Kinematics) -> None:
        """Propagate by ``dt_s`` seconds holding ``kin`` constant (exact)."""

    def copy(self) -> 'ErrorModel':
        """Return an independent copy (used for forecasts)."""

    def position_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) position-error covariance, ENU, m^2."""

    def attitude_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) attitude-error covariance about E, N, U, rad^2."""

    def term_covariances(self) -> NDArray[np.float64]:
        """Return each term's (2, 2) horizontal covariance, shape (n_terms, 2, 2).

        The terms add up to the horizontal block of
        :meth:`position_covariance`.
        """

    def term_variances(self) -> NDArray[np.float64]:
        """Return each term's horizontal variance (the trace of its covariance), (n_terms,).

        Equal to the traces of :meth:`term_covariances`, cheaper.
        """

    def covariances(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return :meth:`position_covariance` and :meth:`attitude_covariance` at once."""
