# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Monte Carlo of a navigator: the nonlinear strapdown mechanisation with its aids.

The independent truth of the error models: every run integrates the
mechanisation of :mod:`navprop_ros.core.truth.strapdown` from IMU increments
corrupted by sampled sensor errors, and does with its aids what a navigator
does:

- **alignment**: the velocity starts at the true one plus the sampled
  initial velocity error (:attr:`ImuErrors.initial_velocity`); ``optical``
  starts from the true attitude rotated by the sampled misalignment; ``self``
  levels on the measured specific force and
  gyrocompasses on the measured rate of the first step (TRIAD of the measured
  vectors against gravity and earth rate), then applies the misalignment as
  the residual error;
- **position fixes** (:class:`FixPlan`): ``reset`` overwrites the position
  with the fix (true position plus the fix's noise), velocity and attitude
  untouched; ``filter`` applies a loosely coupled error-state Kalman
  correction ``x_hat = K z`` with the innovation ``z`` = computed minus
  measured position, to position, velocity and attitude
  (``C_hat <- R(phi_hat) C_hat``, since ``C_hat = (I - [phi x]) C``);
- **vertical channel** (:class:`BaroLoop`): held to the reference, or a
  second-order baro-inertial loop on a baro with a Gauss-Markov error (zero at
  alignment: the altimeter is set at the known height).

The sensor model is the one of :func:`navprop_ros.core.truth.strapdown.simulate`:
random constants, temperature coefficients, white noise, Gauss-Markov and
random-walk biases, all on the sensor axes.
"""

from dataclasses import dataclass
import math
from typing import Iterable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.truth.strapdown import (FULL_MECHANISATION, ImuErrors, Mechanisation,
                                              Trajectory, earth_terms, position_error_enu,
                                              rotvec_to_mat, strapdown_step)

__all__ = ['FixPlan', 'BaroLoop', 'MonteCarloResult', 'run_monte_carlo', 'triad_attitude']

#: a float64 array (leading axis: runs)
Array = NDArray[np.float64]
_ZETA = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True, kw_only=True)
class FixPlan:
    """Position fixes of every run.

    Attributes
    ----------
    steps : tuple of int
        The fix is applied after this many steps.
    mode : str
        ``'reset'`` or ``'filter'``.
    sigma_m : tuple of float
        Fix noise 1-sigma, east and north, m.
    gains : tuple of ndarray, shape (9, 2) each
        ``filter``: the navigator's gain at each fix, ``[dr, dv, phi]`` (m,
        m/s, rad, ENU) per metre of east and north innovation.
    noise_m : tuple of ndarray, shape (2,) each
        The fixes' own errors (east, north, m), one per fix, shared by every
        run (a recorded fix); empty: each run draws its own from ``sigma_m``.
    """

    steps: tuple[int, ...]
    mode: str = 'reset'
    sigma_m: tuple[float, float] = (0.0, 0.0)
    gains: tuple[NDArray[np.float64], ...] = ()
    noise_m: tuple[NDArray[np.float64], ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in ('reset', 'filter'):
            raise ConfigError(f'fixes.mode: {self.mode!r} is not one of (reset, filter)')
        if self.mode == 'filter' and len(self.gains) != len(self.steps):
            raise ConfigError('fixes: filter mode needs one (9, 2) gain per fix')
        if self.noise_m and len(self.noise_m) != len(self.steps):
            raise ConfigError('fixes: noise_m needs one (east, north) error per fix')


@dataclass(frozen=True, kw_only=True)
class BaroLoop:
    """Second-order baro-inertial loop and its baro (the full model's ``baro_aided``).

    Attributes
    ----------
    sigma_m, correlation_time_s : float
        Baro error, Gauss-Markov.
    loop_time_constant_s : float
        ``1 / w_n`` of the loop; gains ``k1 = 2 zeta w_n``,
        ``k2 = w_n^2 + 2 g / R`` with ``zeta = 1/sqrt 2``.
    """

    sigma_m: float
    correlation_time_s: float
    loop_time_constant_s: float


@dataclass(frozen=True, kw_only=True)
class MonteCarloResult:
    """Errors of every run at the output steps.

    Attributes
    ----------
    steps : ndarray of int, shape (m,)
        Output step indices (0 = alignment).
    time_s : ndarray, shape (m,)
    pos_err : ndarray, shape (n, m, 3)
        Position error ``dr``, ENU, m.
    vel_err : ndarray, shape (n, m, 3)
        Velocity error, ENU, m/s.
    """

    steps: NDArray[np.int64]
    time_s: NDArray[np.float64]
    pos_err: NDArray[np.float64]
    vel_err: NDArray[np.float64]


def triad_attitude(f_b: NDArray[np.float64], w_b: NDArray[np.float64],
                   f_l: NDArray[np.float64], w_l: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the body-to-level attitude that maps the body vectors onto the level ones.

    Levelling on ``f`` exactly, azimuth from the component of ``w``
    perpendicular to ``f`` (gyrocompassing).

    Parameters
    ----------
    f_b, w_b : ndarray, shape (..., 3)
        Specific force and angular rate, body, as measured.
    f_l, w_l : ndarray, shape (3,)
        The same vectors in the level frame (ENU), known.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    def frame(f: Array, w: Array) -> Array:
        a = f / np.linalg.norm(f, axis=-1, keepdims=True)
        b = np.cross(a, w)
        b = b / np.linalg.norm(b, axis=-1, keepdims=True)
        out: Array = np.stack([a, b, np.cross(a, b)], axis=-1)
        return out

    return frame(np.asarray(f_l, float), np.asarray(w_l, float)) @ np.swapaxes(
        frame(np.asarray(f_b, float), np.asarray(w_b, float)), -1, -2)


class _Sensors:
    """The sensor errors of every run and their random processes."""

    def __init__(self, errors: ImuErrors, mat_bs: NDArray[np.float64], dt: float,
                 rng: np.random.Generator) -> None:
        n = errors.accel_bias.shape[0]
        self.e, self.rng, self.dt, self.n = errors, rng, dt, n
        self.mat_sb = np.asarray(mat_bs, float).T
        self.gm_g = rng.standard_normal((n, 3)) * errors.gyro_gm_sigma
        self.gm_a = rng.standard_normal((n, 3)) * errors.accel_gm_sigma
        self.rw_g = np.zeros((n, 3))
        self.rw_a = np.zeros((n, 3))
        self.dec_g = np.exp(-dt / errors.gyro_gm_tau)
        self.dec_a = np.exp(-dt / errors.accel_gm_tau)

    def biases(self, d_t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the gyro and accelerometer biases now, sensor axes, (n, 3) each."""
        e = self.e
        gyro = e.gyro_bias + self.gm_g + self.rw_g + e.gyro_temp_coeff * d_t
        acc = e.accel_bias + self.gm_a + self.rw_a + e.accel_temp_coeff * d_t
        return gyro, acc

    def measure(self, dtheta_b: Array, dv_b: Array, d_t: float, *,
                noise: bool = True) -> tuple[Array, Array]:
        """Return the measured increments of one step, body axes, (n, 3) each."""
        e, dt = self.e, self.dt
        th_s = self.mat_sb @ dtheta_b
        dv_s = self.mat_sb @ dv_b
        gyro, acc = self.biases(d_t)
        th_m = th_s * (1.0 + e.gyro_scale_factor) + gyro * dt
        dv_m = dv_s * (1.0 + e.accel_scale_factor) + acc * dt
        if noise and np.any(e.arw):
            th_m = th_m + self.rng.standard_normal((self.n, 3)) * e.arw * math.sqrt(dt)
        if noise and np.any(e.vrw):
            dv_m = dv_m + self.rng.standard_normal((self.n, 3)) * e.vrw * math.sqrt(dt)
        return th_m @ self.mat_sb, dv_m @ self.mat_sb

    def advance(self) -> None:
        """Step the Gauss-Markov and random-walk biases by one step."""
        e, rng, n, sq = self.e, self.rng, self.n, math.sqrt(self.dt)
        if np.any(e.gyro_gm_sigma):
            self.gm_g = self.dec_g * self.gm_g + e.gyro_gm_sigma * np.sqrt(
                1.0 - self.dec_g ** 2) * rng.standard_normal((n, 3))
        if np.any(e.accel_gm_sigma):
            self.gm_a = self.dec_a * self.gm_a + e.accel_gm_sigma * np.sqrt(
                1.0 - self.dec_a ** 2) * rng.standard_normal((n, 3))
        if np.any(e.gyro_rw):
            self.rw_g = self.rw_g + e.gyro_rw * sq * rng.standard_normal((n, 3))
        if np.any(e.accel_rw):
            self.rw_a = self.rw_a + e.accel_rw * sq * rng.standard_normal((n, 3))


class _Baro:
    """The baro error of every run and the loop's correction of the vertical channel."""

    def __init__(self, loop: BaroLoop, n: int, dt: float, gravity: float, radius: float,
                 rng: np.random.Generator) -> None:
        wn = 1.0 / loop.loop_time_constant_s
        self.k1 = 2.0 * _ZETA * wn
        self.k2 = wn ** 2 + 2.0 * gravity / radius
        self.dec = math.exp(-dt / loop.correlation_time_s)
        self.inn = loop.sigma_m * math.sqrt(1.0 - self.dec ** 2)
        self.err = np.zeros(n)
        self.rng, self.dt = rng, dt

    def correct(self, alt: Array, vel: Array, alt_true: float) -> None:
        """Apply half a step of the loop to ``alt`` (n,) and ``vel[:, 2]`` in place.

        Half before and half after each mechanisation step (Strang
        splitting): the loop is integrated to second order, and the height
        read out after a step is not the one just corrected by a whole step.
        """
        diff = alt - (alt_true + self.err)
        alt -= self.k1 * diff * 0.5 * self.dt
        vel[:, 2] -= self.k2 * diff * 0.5 * self.dt

    def advance(self) -> None:
        """Step the baro's Gauss-Markov error by one step."""
        self.err = self.dec * self.err + self.inn * self.rng.standard_normal(self.err.shape)


def _initial_attitude(traj: Trajectory, sensors: _Sensors, errors: ImuErrors, d_t: float,
                      alignment: str) -> NDArray[np.float64]:
    """Return each run's attitude at alignment, (n, 3, 3)."""
    residual = rotvec_to_mat(errors.misalignment)
    if alignment == 'optical':
        optical: Array = traj.mat_lb[0] @ residual
        return optical
    if alignment != 'self':
        raise ConfigError(f'alignment: {alignment!r} is not one of (optical, self)')
    th_m, dv_m = sensors.measure(traj.dtheta_b[0], traj.dv_b[0], d_t, noise=False)
    f_l = traj.mat_lb[0] @ traj.dv_b[0]
    w_l = traj.mat_lb[0] @ traj.dtheta_b[0]
    if np.linalg.norm(np.cross(f_l, w_l)) < 1e-9 * np.linalg.norm(f_l) * np.linalg.norm(w_l) \
            or not np.any(w_l):
        raise ConfigError('alignment: self-alignment needs earth rate to gyrocompass on')
    return triad_attitude(dv_m, th_m, f_l, w_l) @ residual


def _apply_fix(j: int, plan: FixPlan, state: list[Array], traj: Trajectory, k: int,
               rng: np.random.Generator) -> None:
    """Apply fix ``j`` after step ``k`` to ``state = [lat, lon, alt, vel, mat]`` in place."""
    lat, lon, alt, vel, mat = state
    n = lat.shape[0]
    if plan.noise_m:
        noise = np.broadcast_to(np.asarray(plan.noise_m[j], float), (n, 2))
    else:
        noise = rng.standard_normal((n, 2)) * np.asarray(plan.sigma_m, float)
    _, _, _, r_n, r_e = earth_terms(traj.lat[k], traj.alt[k], np.zeros(3))
    if plan.mode == 'reset':
        state[0] = traj.lat[k] + noise[:, 1] / r_n
        state[1] = traj.lon[k] + noise[:, 0] / (r_e * math.cos(traj.lat[k]))
        return
    dr = position_error_enu(lat, lon, alt, traj.lat[k], traj.lon[k], traj.alt[k])[:, :2]
    x_hat = (dr - noise) @ np.asarray(plan.gains[j], float).T
    state[0] = lat - x_hat[:, 1] / r_n
    state[1] = lon - x_hat[:, 0] / (r_e * math.cos(traj.lat[k]))
    state[3] = vel - x_hat[:, 3:6]
    state[4] = rotvec_to_mat(x_hat[:, 6:9]) @ mat


def run_monte_carlo(traj: Trajectory, mat_bs: NDArray[np.float64], errors: ImuErrors,
                    rng: np.random.Generator, *, output_steps: Iterable[int],
                    alignment: str = 'optical',
                    mech: Mechanisation = FULL_MECHANISATION,
                    temperature_c: NDArray[np.float64] | None = None,
                    fixes: FixPlan | None = None,
                    baro: BaroLoop | None = None) -> MonteCarloResult:
    """Run every sampled navigator along a reference trajectory.

    Parameters
    ----------
    traj : Trajectory
        Reference trajectory with its true increments (generated with ``mech``).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body.
    errors : ImuErrors
        Sensor errors of ``n`` runs.
    rng : numpy.random.Generator
        Noise source.
    output_steps : sequence of int
        Record the errors after these many steps (0: at alignment; at a fix's
        step, before the fix: the error the fix sees).
    alignment : str
        ``'optical'`` or ``'self'`` (module docstring).
    mech : Mechanisation
        Earth terms of the mechanisation.
    temperature_c : ndarray, shape (n_steps,), optional
        Sensor temperature during each step, degC.
    fixes : FixPlan, optional
        Position fixes.
    baro : BaroLoop, optional
        Baro-inertial vertical channel; without it height and vertical
        velocity are held to the reference.

    Returns
    -------
    MonteCarloResult
    """
    n = errors.accel_bias.shape[0]
    dt = traj.dt_s
    out_steps = np.asarray(sorted(set(int(s) for s in output_steps)), dtype=np.int64)
    temps = (np.full(traj.dtheta_b.shape[0], errors.calibration_temperature_c)
             if temperature_c is None else np.asarray(temperature_c, float))
    d_t = temps - errors.calibration_temperature_c
    sensors = _Sensors(errors, mat_bs, dt, rng)
    state = [np.full(n, traj.lat[0]), np.full(n, traj.lon[0]), np.full(n, traj.alt[0]),
             np.tile(traj.vel[0], (n, 1)) + errors.initial_velocity_or_zero(),
             _initial_attitude(traj, sensors, errors, d_t[0], alignment)]
    loop = None
    if baro is not None:
        _, _, gravity, _, r_e = earth_terms(traj.lat[0], traj.alt[0], np.zeros(3))
        loop = _Baro(baro, n, dt, -float(gravity[2]), float(r_e), rng)
    fix_at = {} if fixes is None else {int(s): j for j, s in enumerate(fixes.steps)}
    pos = np.zeros((n, out_steps.size, 3))
    vel = np.zeros((n, out_steps.size, 3))
    for k in range(int(out_steps.max()) + 1):
        if k:
            _step(state, traj, k - 1, sensors, d_t[k - 1], mech, loop)
        i = np.searchsorted(out_steps, k)
        if i < out_steps.size and out_steps[i] == k:
            pos[:, i] = position_error_enu(state[0], state[1], state[2], traj.lat[k],
                                           traj.lon[k], traj.alt[k])
            vel[:, i] = state[3] - traj.vel[k]
        if k in fix_at:
            assert fixes is not None  # fix_at is empty without a plan
            _apply_fix(fix_at[k], fixes, state, traj, k, rng)
    return MonteCarloResult(steps=out_steps, time_s=np.asarray(out_steps * dt, dtype=np.float64),
                            pos_err=pos, vel_err=vel)


def _step(state: list[Array], traj: Trajectory, k: int, sensors: _Sensors, d_t: float,
          mech: Mechanisation, loop: _Baro | None) -> None:
    """Advance every run by step ``k`` (from ``k`` to ``k + 1``) in place."""
    th_m, dv_m = sensors.measure(traj.dtheta_b[k], traj.dv_b[k], d_t)
    if loop is not None:
        loop.correct(state[2], state[3], traj.alt[k])
    lat, lon, alt, vel, mat = strapdown_step(state[0], state[1], state[2], state[3], state[4],
                                             th_m, dv_m, traj.dt_s, mech)
    if loop is None:
        alt = np.full(lat.shape, traj.alt[k + 1])
        vel[:, 2] = traj.vel[k + 1, 2]
    else:
        loop.correct(alt, vel, traj.alt[k + 1])
        loop.advance()
    sensors.advance()
    state[:] = [lat, lon, alt, vel, mat]
