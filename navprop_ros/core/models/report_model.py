# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's model, propagated numerically along the heading and speed received.

:mod:`navprop_ros.core.models.report_closed_form` evaluates Table 1 in closed form for one
constant heading and speed. This module integrates the same terms as a linear
system, so that a turn or a speed change acts from the moment it happens.
Per unit coefficient (one column per term) the state is

``x = [p_s (2), v_s (2), theta (2), p_d (2)]`` (level east, north)

over 14 columns: the report's 12 coefficients (:data:`TERM_NAMES`) and the
initial velocity error east and north (term ``initial_velocity``)

with ``p_s`` and ``v_s`` the Schuler-loop position and velocity error,
``theta`` the equivalent level tilt, and ``p_d`` the report's direct
(non-Schuler) azimuth-misalignment position error. Dynamics::

    dp_s/dt = v_s
    dv_s/dt = -ws^2 p_s + g theta + a_in
    dtheta/dt = r_in
    dp_d/dt = d_in

where the inputs are, for the current attitude ``M = mat_ls`` and velocity
``v = V (sin Az, cos Az)``:

- level misalignment: ``theta(0) = (psi_Y s + psi_X c, psi_Y c - psi_X s)`` at
  the alignment heading (the tilt stays fixed in the level frame);
- initial velocity error (east, north): ``v_s(0) = dv``, a free Schuler
  oscillation ``p_s = dv sin(ws t) / ws`` (the up component is not modelled);
- azimuth misalignment: ``d_in = psi_Z (v_N, v_E) = psi_Z V (cos Az, sin Az)``;
- accelerometer bias on axis ``i``: ``a_in = M[:2, i] b``;
- scale factor on axis ``i``: ``r_in = -M[:2, i] (M[:2, i] . v) dK / R0``;
- gyro bias on axis ``i``: ``r_in = (M[1, i], M[0, i]) eps`` and
  ``a_in = 2 ws^2 v chi`` with ``d psi_z/dt = M[2, i] eps`` and
  ``d chi/dt = psi_z``.

For constant heading and speed this reproduces Table 1 exactly. Each step is
exact for inputs held constant over the step: ``chi`` is a quadratic in time
within a step, and the block matrix exponential of the loop with a chain of
three integrators gives the transition of each polynomial order.
"""

import functools
from copy import copy as shallow_copy

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm  # type: ignore[import-untyped]

from navprop_ros.core.frames.earth import G0, R0, schuler_frequency
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.sensors.sources import SourceCoefficients, TERM_NAMES

__all__ = ['ReportModel']

_N_STATE = 8
_N_INPUT = 6
_GYRO = slice(9, 12)
#: the initial velocity error's columns (east, north), after the report's 12
_IV = slice(12, 14)
_N_COL = 14
#: longest single exact step, s
_MAX_STEP_S = 60.0


def _generator(ws: float, gravity: float) -> NDArray[np.float64]:
    """Return the loop's generator augmented with a chain of three integrators."""
    n, m = _N_STATE, _N_INPUT
    a = np.zeros((n, n))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:2] = -ws ** 2 * np.eye(2)
    a[2:4, 4:6] = gravity * np.eye(2)
    b = np.zeros((n, m))
    b[2:4, 0:2] = np.eye(2)  # a_in
    b[4:6, 2:4] = np.eye(2)  # r_in
    b[6:8, 4:6] = np.eye(2)  # d_in
    big = np.zeros((n + 3 * m, n + 3 * m))
    big[:n, :n] = a
    big[:n, n:n + m] = b
    big[n:n + m, n + m:n + 2 * m] = np.eye(m)
    big[n + m:n + 2 * m, n + 2 * m:] = np.eye(m)
    return big


@functools.lru_cache(maxsize=64)
def _block_exponential(dt_s: float, ws: float, gravity: float) -> NDArray[np.float64]:
    """Return ``expm(G dt)`` of :func:`_generator` (read-only)."""
    e: NDArray[np.float64] = expm(_generator(ws, gravity) * dt_s)
    e.setflags(write=False)
    return e


def _split(e: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Return ``(phi, gamma0, gamma1, gamma2)`` from a block exponential."""
    n, m = _N_STATE, _N_INPUT
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:n + 2 * m], e[:n, n + 2 * m:]


def _transition(dt_s: float, ws: float, gravity: float) -> tuple[NDArray[np.float64], ...]:
    """Return ``(phi, gamma0, gamma1, gamma2)`` for a step of ``dt_s``.

    ``gamma_j`` maps an input term ``u_j tau^j / j!`` to the state at the end.
    """
    return _split(_block_exponential(float(dt_s), ws, gravity))


@functools.lru_cache(maxsize=8)
def _forecast_basis(tau: tuple[float, ...], ws: float) -> tuple[NDArray[np.float64], ...]:
    """Return the forecast's basis functions at the horizons ``tau`` (s).

    Returns ``(loop, vel, poly)``: the Schuler loop's position response
    ``[cos, S_-1, S_0, S_1, S_2, S_3]`` and velocity response ``[-ws sin,
    cos, S_-1, S_0, S_1, S_2]`` to ``[p0, v0, f0, f1, f2, f3]``, and the
    polynomial ``[1, t, t^2/2, t^3/6]``; each of shape (J, 6) or (J, 4).
    """
    t = np.asarray(tau, dtype=float)
    c, sn = np.cos(ws * t), np.sin(ws * t)
    oc = 1.0 - c
    s_m1 = sn / ws
    s0 = oc / ws ** 2
    s1 = (t - sn / ws) / ws ** 2
    s2 = (0.5 * t ** 2 - oc / ws ** 2) / ws ** 2
    s3 = (t ** 3 / 6.0 - (t - sn / ws) / ws ** 2) / ws ** 2
    loop = np.stack([c, s_m1, s0, s1, s2, s3], axis=1)
    vel = np.stack([-ws * sn, c, s_m1, s0, s1, s2], axis=1)
    poly = np.stack([np.ones_like(t), t, t ** 2 / 2, t ** 3 / 6], axis=1)
    for basis in (loop, vel, poly):
        basis.setflags(write=False)
    return loop, vel, poly


class ReportModel:
    """Table 1 as a numerically propagated covariance model.

    Each coefficient is the 1-sigma of a random constant, so term ``k`` adds
    ``sigma_k^2 s_k s_k^T`` with ``s_k`` its position sensitivity; the
    ``initial_velocity`` term is the sum of its east and north columns.

    Parameters
    ----------
    coefficients : SourceCoefficients
        Source values, SI; their magnitudes are the 1-sigma values (with the
        initial velocity error's east and north components).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body (FLU).
    kin : Kinematics
        Vehicle state at alignment.
    radius_m, gravity_mps2 : float
        Schuler-loop radius and gravity.
    """

    term_names = TERM_NAMES + ('initial_velocity', 'position_update')
    uses_position = False
    #: its forecast reads the heading, speed and attitude only, in closed form (no plan)
    forecast_holds_motion = False

    def __init__(self, coefficients: SourceCoefficients, mat_bs: NDArray[np.float64],
                 kin: Kinematics, *, radius_m: float = R0, gravity_mps2: float = G0) -> None:
        if radius_m <= 0 or gravity_mps2 <= 0:
            raise ConfigError('radius and gravity must be positive')
        self.coefficients = coefficients
        self.mat_bs = np.array(mat_bs, dtype=float)
        self.radius_m = float(radius_m)
        self.gravity = float(gravity_mps2)
        self.ws = schuler_frequency(radius_m, gravity_mps2)
        self.signed = self._signed(coefficients)
        self.sigma = np.abs(self.signed)
        self.sens = np.zeros((_N_STATE, _N_COL))
        self.psi = np.zeros(_N_COL)
        self.chi = np.zeros(_N_COL)
        self.cov_fix = np.zeros((3, 3))
        self.realign(kin)

    @staticmethod
    def _signed(coefficients: SourceCoefficients) -> NDArray[np.float64]:
        """Return the signed column values (14,): the report's 12, initial velocity E, N."""
        return np.concatenate([coefficients.as_vector(), coefficients.initial_velocity[:2]])

    # -- lifecycle -----------------------------------------------------------------
    def realign(self, kin: Kinematics) -> None:
        """Restart from alignment: zero state, misalignment tilt and velocity error again."""
        self.sens[:] = 0.0
        self.psi[:] = 0.0
        self.chi[:] = 0.0
        self.cov_fix = np.zeros((3, 3))
        c, s = np.cos(kin.heading_rad), np.sin(kin.heading_rad)
        self.sens[4:6, 0] = (c, -s)
        self.sens[4:6, 1] = (s, c)
        self.sens[2:4, _IV] = np.eye(2)

    def reset_position(self, cov_pos_m2: NDArray[np.float64], *, mode: str = 'reset') -> None:
        """Overwrite the position with a fix of covariance (3, 3) ENU, m^2.

        The navigator resets its position only: the Schuler-loop position
        ``p_s`` and the direct azimuth term ``p_d`` restart from zero, the
        loop's velocity ``v_s``, the tilt ``theta`` and the azimuth error
        ``psi_z`` carry on, so the error regrows from the velocity and tilt
        the INS has at the fix. The azimuth error's integral ``chi`` (the
        report's along-track forcing) restarts: it counts the along-track
        error built since the last position reset. The fix's covariance is
        carried as its own term.

        Raises
        ------
        ConfigError
            For ``mode='filter'``: the report's model has no Kalman filter
            (use ``model: full``).
        """
        if mode != 'reset':
            raise ConfigError(f'fix.mode: {mode!r} needs model: full; the report model only '
                              "models a navigator that resets its position (fix.mode: reset)")
        self.sens[0:2] = 0.0
        self.sens[6:8] = 0.0
        self.chi[:] = 0.0
        self.cov_fix = 0.5 * (np.asarray(cov_pos_m2, float) + np.asarray(cov_pos_m2, float).T)

    def set_coefficients(self, coefficients: SourceCoefficients) -> None:
        """Use new source values from now and for the whole history since alignment.

        The state holds the sensitivity to each coefficient per unit, so
        this is exactly the budget re-propagated with ``coefficients`` from
        the last alignment or fix.
        """
        self.coefficients = coefficients
        self.signed = self._signed(coefficients)
        self.sigma = np.abs(self.signed)

    def copy(self) -> 'ReportModel':
        """Return an independent copy: its own state arrays, the rest shared (read-only)."""
        new = shallow_copy(self)
        new.sens, new.psi, new.chi = self.sens.copy(), self.psi.copy(), self.chi.copy()
        new.cov_fix = self.cov_fix.copy()
        return new

    # -- propagation ---------------------------------------------------------------
    def inputs(self, kin: Kinematics) -> tuple[NDArray[np.float64], ...]:
        """Return the polynomial input matrices ``(u0, u1, u2)``, each (6, 14)."""
        mat_ls = kin.mat_lb @ self.mat_bs
        m_h = mat_ls[:2]
        vel = kin.velocity_l
        u0 = np.zeros((_N_INPUT, _N_COL))
        u1 = np.zeros((_N_INPUT, _N_COL))
        u2 = np.zeros((_N_INPUT, _N_COL))
        u0[4:6, 2] = (vel[1], vel[0])
        u0[0:2, 3:6] = m_h
        u0[2:4, 6:9] = -m_h * (vel @ m_h)[None, :] / self.radius_m
        u0[2:4, _GYRO] = mat_ls[[1, 0]]
        k = 2.0 * self.ws ** 2 * vel[:, None]
        u0[0:2, _GYRO] = k * self.chi[None, _GYRO]
        u1[0:2, _GYRO] = k * self.psi[None, _GYRO]
        u2[0:2, _GYRO] = k * mat_ls[2][None, :]
        return u0, u1, u2

    def propagate(self, dt_s: float, kin: Kinematics) -> None:
        """Propagate by ``dt_s`` (s, > 0) holding ``kin`` constant; exact.

        Steps longer than :data:`_MAX_STEP_S` are taken as cached sub-steps:
        the block exponential loses accuracy (about 1e-6) at hour-long
        arguments.
        """
        if not dt_s > 0.0:
            return
        while dt_s > _MAX_STEP_S * (1.0 + 1e-12):
            self._step(_MAX_STEP_S, kin)
            dt_s -= _MAX_STEP_S
        self._step(dt_s, kin)

    def _step(self, dt_s: float, kin: Kinematics) -> None:
        phi, g0, g1, g2 = _transition(float(dt_s), self.ws, self.gravity)
        u0, u1, u2 = self.inputs(kin)
        self.sens = phi @ self.sens + g0 @ u0 + g1 @ u1 + g2 @ u2
        rate = (kin.mat_lb @ self.mat_bs)[2]
        self.chi[_GYRO] += self.psi[_GYRO] * dt_s + 0.5 * rate * dt_s ** 2
        self.psi[_GYRO] += rate * dt_s

    # -- read-out -------------------------------------------------------------------
    def position_sensitivity(self) -> NDArray[np.float64]:
        """Return d(east, north)/d(column), shape (2, 14), m per SI unit.

        Columns: the report's 12 coefficients (:data:`TERM_NAMES`), then the
        initial velocity error east and north (m per m/s).
        """
        return self.sens[0:2] + self.sens[6:8]

    def position_error(self) -> NDArray[np.float64]:
        """Return the deterministic error of the signed coefficients, (2,), m."""
        return self.position_sensitivity() @ self.signed

    def term_covariances(self) -> NDArray[np.float64]:
        """Return each term's (2, 2) horizontal covariance, shape (14, 2, 2), m^2.

        In :attr:`term_names` order: the report's 12, ``initial_velocity``
        (its east and north columns together), ``position_update``.
        """
        scaled = self.position_sensitivity() * self.sigma[None, :]
        terms = np.einsum('ik,jk->kij', scaled, scaled)
        return np.concatenate([terms[:12], terms[_IV].sum(axis=0)[None],
                               self.cov_fix[None, :2, :2]])

    def term_variances(self) -> NDArray[np.float64]:
        """Return each term's horizontal variance, the trace of :meth:`term_covariances`, m^2."""
        terms = self.term_covariances()
        out: NDArray[np.float64] = terms[:, 0, 0] + terms[:, 1, 1]
        return out

    def covariances(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return :meth:`position_covariance` and :meth:`attitude_covariance`, (3, 3) each."""
        return self.position_covariance(), self.attitude_covariance()

    def position_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) ENU position covariance, m^2 (vertical not modelled)."""
        cov = self.cov_fix.copy()
        cov[:2, :2] += self.term_covariances()[:-1].sum(axis=0)
        return cov

    def attitude_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) attitude covariance about E, N, U, rad^2.

        The equivalent tilt ``theta`` drives east error as a rotation about
        north does, so ``phi_N = theta_X`` and ``phi_E = -theta_Y``.
        """
        att = np.stack([-self.sens[5], self.sens[4], self.psi]) * self.sigma[None, :]
        out: NDArray[np.float64] = att @ att.T
        return out

    def _future_state(self, kin: Kinematics, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the state (J, 8, 14) after each ``tau`` (s) with ``kin`` held.

        The tilt and direct terms are polynomials; the Schuler loop's response
        to a forcing ``f_k tau^k / k!`` is ``S_k(tau)`` with ``S_k'' + ws^2 S_k
        = tau^k / k!`` from rest, ``S_k' = S_(k-1)`` and ``S_(-1) = sin(ws
        tau) / ws``: closed forms, exact at any horizon. Each block is a fixed
        basis of functions of ``tau`` (cached per horizon set) times the
        coefficients of the current state: one matrix product per block.
        """
        u0, u1, u2 = self.inputs(kin)
        x = self.sens
        g = self.gravity
        loop_basis, vel_basis, poly_basis = _forecast_basis(tuple(tau.tolist()), self.ws)
        n_col = x.shape[1]
        loop = np.stack([x[0:2], x[2:4], g * x[4:6] + u0[0:2], g * u0[2:4] + u1[0:2],
                         g * u1[2:4] + u2[0:2], g * u2[2:4]]).reshape(6, -1)
        tilt = np.stack([x[4:6], u0[2:4], u1[2:4], u2[2:4]]).reshape(4, -1)
        direct = np.stack([x[6:8], u0[4:6], u1[4:6], u2[4:6]]).reshape(4, -1)
        out = np.empty((tau.size, _N_STATE, n_col))
        out[:, 0:2] = (loop_basis @ loop).reshape(-1, 2, n_col)
        out[:, 2:4] = (vel_basis @ loop).reshape(-1, 2, n_col)
        out[:, 4:6] = (poly_basis @ tilt).reshape(-1, 2, n_col)
        out[:, 6:8] = (poly_basis @ direct).reshape(-1, 2, n_col)
        return out

    def forecast_covariances(self, kin: Kinematics,
                             horizons_s: tuple[float, ...]) -> NDArray[np.float64]:
        """Return the horizontal covariance at each future horizon, (J, 2, 2), m^2.

        With the kinematics held constant, ``chi`` stays a quadratic in time
        and every input a polynomial, so the future state has a closed form
        (:meth:`_future_state`), evaluated for all horizons at once.

        Parameters
        ----------
        kin : Kinematics
            Held constant over the forecast.
        horizons_s : tuple of float
            Times ahead, s (positive, a fixed set so transitions are cached).
        """
        sens = self._future_state(kin, np.asarray(horizons_s, dtype=float))
        pos = sens[:, 0:2] + sens[:, 6:8]
        scaled = pos * self.sigma[None, None, :]
        out: NDArray[np.float64] = (np.einsum('jak,jbk->jab', scaled, scaled)
                                    + self.cov_fix[None, :2, :2])
        return out
