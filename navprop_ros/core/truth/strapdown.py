# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Nonlinear strapdown mechanisation on WGS-84, vectorised over many runs.

Used to verify :mod:`navprop_ros.core.models.full_model` by Monte Carlo and to
simulate IMU data. Frames as in the rest of the core: level ``l`` = ENU,
body ``b`` = FLU, sensor triad ``s`` (``mat_bs``). Arrays carry a leading run
axis where noted; every function broadcasts.

One step of ``dt`` with IMU increments ``dtheta_b`` (rad) and ``dv_b`` (m/s)::

    C+ = R(-omega_in dt) C R(dtheta)                               (attitude)
    v+ = v + R(-omega_in dt) C R(dtheta / 2) dv + (g - (2 W + rho) x v) dt
                                                                   (velocity)
    lat+ = lat + dt (v_N + v_N+) / 2 / (R_N + h)            (position, trapezoid)
    lon+ = lon + dt (v_E + v_E+) / 2 / ((R_E + h) cos lat)
    h+ = h + dt (v_U + v_U+) / 2

with ``R(x)`` the rotation of the rotation vector ``x``, earth rate ``W``,
transport rate ``rho`` and normal gravity ``g`` evaluated at the start of the
step. The velocity increment is resolved in the level frame at the end of
the step (the attitude after the level frame's rotation): with the tilt
already updated, the Schuler loop of an injected error is integrated
symplectically and keeps its amplitude (resolved at the start of the step it
would gain about 1 % per 6 h at a 5-s step, 4 % at 20 s).
:func:`generate_trajectory` inverts exactly this step: from a reference
trajectory made of legs (heading, speed, constant-rate turns, constant
accelerations) it computes the increments that reproduce it, so an error-free
run returns the reference to rounding, and the only errors of a simulated run
are the injected ones (no coning, sculling or integration error to separate
out, even with a 1-s step).
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import gravity_wgs84, OMEGA_IE, radii_of_curvature
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import DEG

if TYPE_CHECKING:
    from navprop_ros.core.models.full_model import FullModelConfig

__all__ = [
    'rotvec_to_mat', 'mat_to_rotvec', 'earth_terms', 'Mechanisation', 'FULL_MECHANISATION',
    'Leg', 'Trajectory',
    'generate_trajectory', 'strapdown_step', 'ImuErrors', 'sample_imu_errors',
    'simulate', 'position_error_enu',
]

#: a float64 array (any shape; the leading axes are runs)
Array = NDArray[np.float64]


def rotvec_to_mat(rv: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the rotation matrices of rotation vectors (Rodrigues).

    Parameters
    ----------
    rv : ndarray, shape (..., 3)
        Rotation vectors, rad.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    rv = np.asarray(rv, dtype=float)
    theta2 = np.sum(rv * rv, axis=-1)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    # I + a K + b K^2 with K^2 = v v^T - theta^2 I, written out (no stacked matmul)
    out: Array = b[..., None, None] * (rv[..., :, None] * rv[..., None, :])
    diag = 1.0 - b * theta2
    x, y, z = a * rv[..., 0], a * rv[..., 1], a * rv[..., 2]
    out[..., 0, 0] += diag
    out[..., 1, 1] += diag
    out[..., 2, 2] += diag
    out[..., 0, 1] -= z
    out[..., 0, 2] += y
    out[..., 1, 0] += z
    out[..., 1, 2] -= x
    out[..., 2, 0] -= y
    out[..., 2, 1] += x
    return out


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``np.cross(a, b)`` of shapes (..., 3), bit for bit, without its overhead.

    ``np.cross`` costs tens of microseconds per call in argument handling; the
    mechanisation calls it five times per step.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _rotate(rv: NDArray[np.float64], vec: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``rotvec_to_mat(rv) @ vec`` (shapes (..., 3)) without forming the matrix."""
    theta2 = np.sum(rv * rv, axis=-1)
    small = theta2 < 1e-12
    safe = np.sqrt(np.where(small, 1.0, theta2))
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    cross = _cross(rv, vec)
    out: Array = vec + a[..., None] * cross + b[..., None] * _cross(rv, cross)
    return out


def mat_to_rotvec(mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the rotation vectors of rotation matrices (angles below pi).

    Parameters
    ----------
    mat : ndarray, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3), rad
    """
    mat = np.asarray(mat, dtype=float)
    cos = np.clip(0.5 * (np.trace(mat, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    axis = np.stack([mat[..., 2, 1] - mat[..., 1, 2], mat[..., 0, 2] - mat[..., 2, 0],
                     mat[..., 1, 0] - mat[..., 0, 1]], axis=-1)
    sin = np.sin(theta)
    small = theta < 1e-6
    factor = np.where(small, 0.5 + theta ** 2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    out: NDArray[np.float64] = axis * factor[..., None]
    return out


def earth_terms(lat: NDArray[np.float64], alt: NDArray[np.float64],
                vel: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Return WGS-84 quantities at a position and velocity.

    Parameters
    ----------
    lat, alt : ndarray, shape (...)
        Geodetic latitude (rad) and height (m).
    vel : ndarray, shape (..., 3)
        Velocity, ENU, m/s.

    Returns
    -------
    omega_ie, omega_el, gravity : ndarray, shape (..., 3)
        Earth rate, transport rate (rad/s) and gravity (m/s^2), ENU.
    r_n, r_e : ndarray, shape (...)
        Meridian and transverse radii of curvature plus height, m.
    """
    lat = np.asarray(lat, float)
    alt = np.asarray(alt, float)
    sin, cos = np.sin(lat), np.cos(lat)
    r_meridian, r_transverse = radii_of_curvature(lat)
    r_n = r_meridian + alt
    r_e = r_transverse + alt
    omega_ie = OMEGA_IE * np.stack([np.zeros_like(lat), cos, sin], axis=-1)
    omega_el = np.stack([-vel[..., 1] / r_n, vel[..., 0] / r_e, vel[..., 0] * sin / cos / r_e],
                        axis=-1)
    g = gravity_wgs84(lat, alt)
    gravity = np.stack([np.zeros_like(lat), np.zeros_like(lat), -g], axis=-1)
    return omega_ie, omega_el, gravity, r_n, r_e


@dataclass(frozen=True, kw_only=True)
class Mechanisation:
    """Which earth terms the mechanisation (and its world) has.

    Attributes
    ----------
    earth_rate : bool
        The earth rotates (``W = Omega (0, cos lat, sin lat)``); off, a
        non-rotating earth with the same gravity.
    coriolis : bool
        The velocity equation has ``-(2 W + rho) x v``; off, a navigator
        without Coriolis compensation (in a world whose truth has none).
    """

    earth_rate: bool = True
    coriolis: bool = True


#: the WGS-84 mechanisation with every term
FULL_MECHANISATION = Mechanisation()


def _step_terms(lat: Array, alt: Array, vel: Array, dt: float,
                mech: Mechanisation = FULL_MECHANISATION
                ) -> tuple[Array, Array, Array, Array, Array]:
    omega_ie, omega_el, gravity, r_n, r_e = earth_terms(lat, alt, vel)
    if not mech.earth_rate:
        omega_ie = np.zeros_like(omega_ie)
    rv_in = -(omega_ie + omega_el) * dt
    accel = gravity - _cross(2.0 * omega_ie + omega_el, vel) if mech.coriolis else gravity
    return rotvec_to_mat(rv_in), rv_in, accel, r_n, r_e


def strapdown_step(lat: Array, lon: Array, alt: Array, vel: Array, mat_lb: Array,
                   dtheta_b: Array, dv_b: Array, dt: float,
                   mech: Mechanisation = FULL_MECHANISATION
                   ) -> tuple[Array, Array, Array, Array, Array]:
    """Integrate one step of the mechanisation (module docstring); vectorised.

    Parameters
    ----------
    lat, lon, alt : ndarray, shape (...)
        Geodetic latitude, longitude (rad) and height (m).
    vel : ndarray, shape (..., 3)
        Velocity, ENU, m/s.
    mat_lb : ndarray, shape (..., 3, 3)
        Body (FLU) to level (ENU).
    dtheta_b, dv_b : ndarray, shape (..., 3)
        Angular and velocity increments over the step, body frame, rad and m/s.
    dt : float
        Step, s.
    mech : Mechanisation
        Earth terms of the mechanisation (all by default).

    Returns
    -------
    tuple
        ``(lat, lon, alt, vel, mat_lb)`` at the end of the step.
    """
    rot_in, rv_in, accel, r_n, r_e = _step_terms(lat, alt, vel, dt, mech)
    rot_b = rotvec_to_mat(dtheta_b)
    dv_half = _rotate(0.5 * np.asarray(dtheta_b, float), np.asarray(dv_b, float))
    dv_l = _rotate(rv_in, np.einsum('...ij,...j->...i', mat_lb, dv_half))
    vel_new = vel + dv_l + accel * dt
    mat_new = rot_in @ mat_lb @ rot_b
    v_mid = 0.5 * (vel + vel_new)
    lat_new = lat + dt * v_mid[..., 1] / r_n
    lon_new = lon + dt * v_mid[..., 0] / (r_e * np.cos(lat))
    alt_new = alt + dt * v_mid[..., 2]
    return lat_new, lon_new, alt_new, vel_new, mat_new


@dataclass(frozen=True)
class Leg:
    """One leg of a reference trajectory.

    Attributes
    ----------
    duration_s : float
        Length, s (a multiple of the step).
    turn_rate_dps : float
        Constant heading rate, deg/s, clockwise positive.
    accel_mps2 : float
        Constant along-track acceleration, m/s^2.
    """

    duration_s: float
    turn_rate_dps: float = 0.0
    accel_mps2: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory and the exact IMU increments that reproduce it.

    Attributes
    ----------
    dt_s : float
        Step, s.
    time_s : ndarray, shape (n + 1,)
    heading_rad, speed_mps : ndarray, shape (n + 1,)
        True heading (clockwise from north) and ground speed.
    lat, lon, alt : ndarray, shape (n + 1,)
        Position (rad, rad, m).
    vel : ndarray, shape (n + 1, 3)
        Velocity, ENU, m/s.
    mat_lb : ndarray, shape (n + 1, 3, 3)
        Attitude, body (FLU) to ENU (level, no bank).
    dtheta_b, dv_b : ndarray, shape (n, 3)
        True IMU increments of each step, body frame, rad and m/s.
    """

    dt_s: float
    time_s: NDArray[np.float64]
    heading_rad: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    alt: NDArray[np.float64]
    vel: NDArray[np.float64]
    mat_lb: NDArray[np.float64]
    dtheta_b: NDArray[np.float64]
    dv_b: NDArray[np.float64]


def generate_trajectory(legs: list[Leg], *, dt_s: float = 1.0, lat_deg: float = 45.0,
                        lon_deg: float = 0.0, alt_m: float = 0.0, heading_deg: float = 0.0,
                        speed_mps: float = 0.0,
                        mech: Mechanisation = FULL_MECHANISATION) -> Trajectory:
    """Build a level trajectory from legs and invert the mechanisation for its IMU.

    Parameters
    ----------
    legs : list of Leg
        Consecutive legs.
    dt_s : float
        Step, s.
    lat_deg, lon_deg, alt_m : float
        Start position.
    heading_deg, speed_mps : float
        Start heading (clockwise from north) and speed.
    mech : Mechanisation
        The world and mechanisation whose step is inverted.

    Returns
    -------
    Trajectory
    """
    if dt_s <= 0 or not legs:
        raise ConfigError('trajectory: need a positive step and at least one leg')
    rates, accels = [], []
    for leg in legs:
        n = int(round(leg.duration_s / dt_s))
        if n <= 0 or abs(n * dt_s - leg.duration_s) > 1e-9 * max(1.0, leg.duration_s):
            raise ConfigError(f'trajectory: leg duration {leg.duration_s} is not a multiple '
                              f'of the step {dt_s}')
        rates.append(np.full(n, leg.turn_rate_dps * DEG))
        accels.append(np.full(n, leg.accel_mps2))
    rate = np.concatenate(rates)
    accel = np.concatenate(accels)
    n = rate.size
    heading = heading_deg * DEG + np.concatenate([[0.0], np.cumsum(rate * dt_s)])
    speed = speed_mps + np.concatenate([[0.0], np.cumsum(accel * dt_s)])
    if np.any(speed < -1e-9):
        raise ConfigError('trajectory: speed goes negative')
    vel = np.stack([speed * np.sin(heading), speed * np.cos(heading), np.zeros(n + 1)], axis=1)
    mat_lb = np.array([mat_lb_from_heading(h) for h in heading.tolist()])
    lat = np.empty(n + 1)
    lon = np.empty(n + 1)
    alt = np.full(n + 1, float(alt_m))
    lat[0], lon[0] = lat_deg * DEG, lon_deg * DEG
    dtheta = np.empty((n, 3))
    dv = np.empty((n, 3))
    for k in range(n):
        rot_in, rv_in, acc, r_n, r_e = _step_terms(lat[k], alt[k], vel[k], dt_s, mech)
        v_mid = 0.5 * (vel[k] + vel[k + 1])
        lat[k + 1] = lat[k] + dt_s * v_mid[1] / r_n
        lon[k + 1] = lon[k] + dt_s * v_mid[0] / (r_e * np.cos(lat[k]))
        dtheta[k] = mat_to_rotvec(mat_lb[k].T @ rot_in.T @ mat_lb[k + 1])
        half = rotvec_to_mat(0.5 * dtheta[k])
        dv[k] = half.T @ mat_lb[k].T @ rot_in.T @ (
            vel[k + 1] - vel[k] - acc * dt_s)
    return Trajectory(dt_s=dt_s, time_s=np.arange(n + 1, dtype=np.float64) * dt_s,
                      heading_rad=heading, speed_mps=speed, lat=lat, lon=lon, alt=alt, vel=vel,
                      mat_lb=mat_lb,
                      dtheta_b=dtheta, dv_b=dv)


@dataclass(frozen=True)
class ImuErrors:
    """Sampled errors of ``n`` runs, SI, sensor axes (misalignment: body axes).

    Attributes
    ----------
    misalignment : ndarray, shape (n, 3)
        Initial attitude error ``psi`` with ``C_hat = C R(psi)``, rad.
    accel_bias, accel_scale_factor, gyro_bias, gyro_scale_factor : ndarray, shape (n, 3)
        Random constants (m/s^2, -, rad/s, -).
    accel_temp_coeff, gyro_temp_coeff : ndarray, shape (n, 3)
        Bias per degC (m/s^2/degC, rad/s/degC).
    arw, vrw : ndarray, shape (3,)
        White-noise densities, rad/sqrt(s) and m/s/sqrt(s).
    gyro_gm_sigma, gyro_gm_tau, accel_gm_sigma, accel_gm_tau : ndarray, shape (3,)
        Gauss-Markov biases (rad/s, s, m/s^2, s).
    gyro_rw, accel_rw : ndarray, shape (3,)
        Bias random-walk densities (rad/s/sqrt(s), m/s^2/sqrt(s)).
    calibration_temperature_c : float
    initial_velocity : ndarray, shape (n, 3), or None
        The navigator's velocity error at alignment, ENU, m/s (None: zero).
    """

    misalignment: NDArray[np.float64]
    accel_bias: NDArray[np.float64]
    accel_scale_factor: NDArray[np.float64]
    gyro_bias: NDArray[np.float64]
    gyro_scale_factor: NDArray[np.float64]
    accel_temp_coeff: NDArray[np.float64]
    gyro_temp_coeff: NDArray[np.float64]
    arw: NDArray[np.float64]
    vrw: NDArray[np.float64]
    gyro_gm_sigma: NDArray[np.float64]
    gyro_gm_tau: NDArray[np.float64]
    accel_gm_sigma: NDArray[np.float64]
    accel_gm_tau: NDArray[np.float64]
    gyro_rw: NDArray[np.float64]
    accel_rw: NDArray[np.float64]
    calibration_temperature_c: float = 20.0
    initial_velocity: NDArray[np.float64] | None = None

    def initial_velocity_or_zero(self) -> NDArray[np.float64]:
        """Return :attr:`initial_velocity`, zeros (n, 3) when it is None."""
        if self.initial_velocity is None:
            return np.zeros_like(self.accel_bias)
        return np.asarray(self.initial_velocity, dtype=float)


def sample_imu_errors(config: 'FullModelConfig', n_runs: int,
                      rng: np.random.Generator) -> ImuErrors:
    """Draw ``n_runs`` error sets from a full-model configuration.

    ``config`` is a :class:`~navprop_ros.core.models.full_model.FullModelConfig`.

    Each random constant is Gaussian with the configured magnitude as sigma.
    The initial velocity error is drawn last and only when configured, so a
    configuration without it draws the same numbers as before it existed.

    Parameters
    ----------
    config : FullModelConfig
        Datasheet values.
    n_runs : int
        Number of runs.
    rng : numpy.random.Generator
        Random source.

    Returns
    -------
    ImuErrors
    """
    def draw(key: str) -> Array:
        out: Array = rng.standard_normal((n_runs, 3)) * np.abs(config.si(key))
        return out

    return ImuErrors(
        misalignment=draw('misalignment_arcsec'),
        accel_bias=draw('accel_bias_ug'),
        accel_scale_factor=draw('accel_scale_factor_ppm'),
        gyro_bias=draw('gyro_bias_dph'),
        gyro_scale_factor=draw('gyro_scale_factor_ppm'),
        accel_temp_coeff=draw('accel_bias_temp_coeff_ug_per_degc'),
        gyro_temp_coeff=draw('gyro_bias_temp_coeff_dph_per_degc'),
        arw=config.si('angle_random_walk_deg_per_sqrt_h'),
        vrw=config.si('velocity_random_walk_mps_per_sqrt_h'),
        gyro_gm_sigma=config.si('gyro_bias_instability_dph'),
        gyro_gm_tau=np.array(config.gyro_bias_correlation_time_s),
        accel_gm_sigma=config.si('accel_bias_instability_ug'),
        accel_gm_tau=np.array(config.accel_bias_correlation_time_s),
        gyro_rw=config.si('rate_random_walk_dph_per_sqrt_h'),
        accel_rw=config.si('accel_bias_random_walk_ug_per_sqrt_h'),
        calibration_temperature_c=config.calibration_temperature_c,
        initial_velocity=(draw('initial_velocity_mps')
                          if np.any(config.si('initial_velocity_mps')) else None))


def position_error_enu(lat_hat: Array, lon_hat: Array, alt_hat: Array, lat: Array, lon: Array,
                       alt: Array) -> Array:
    """Return the position error in metres along E, N, U (the full model's ``dr``).

    ``dr_E = (R_E + h) cos(lat) dlon``, ``dr_N = (R_N + h) dlat``, ``dr_U = dh``.

    Returns
    -------
    ndarray, shape (..., 3), m
    """
    _, _, _, r_n, r_e = earth_terms(lat, alt, np.zeros(np.shape(lat) + (3,)))
    return np.stack([r_e * np.cos(lat) * (lon_hat - lon), r_n * (lat_hat - lat),
                     alt_hat - alt], axis=-1)


def simulate(traj: Trajectory, mat_bs: NDArray[np.float64], errors: ImuErrors,
             rng: np.random.Generator, *, output_every: int = 60,
             temperature_c: NDArray[np.float64] | None = None,
             hold_vertical: bool = True) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Run the mechanisation for every run with the errors injected.

    Parameters
    ----------
    traj : Trajectory
        Reference trajectory with its true increments.
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body.
    errors : ImuErrors
        Errors of ``n`` runs.
    rng : numpy.random.Generator
        Noise source.
    output_every : int
        Record the error every this many steps (and at the start).
    temperature_c : ndarray, shape (n_steps,), optional
        Sensor temperature during each step, degC.
    hold_vertical : bool
        Reset height and vertical velocity to the reference each step (the full
        model's ``vertical_mode='ignore'``).

    Returns
    -------
    time_s : ndarray, shape (m,)
        Output times.
    pos_err : ndarray, shape (n, m, 3)
        Position error ``dr``, ENU, m.
    """
    n_runs = errors.accel_bias.shape[0]
    n_steps = traj.dtheta_b.shape[0]
    dt = traj.dt_s
    mat_sb = np.asarray(mat_bs, float).T
    lat = np.full(n_runs, traj.lat[0])
    lon = np.full(n_runs, traj.lon[0])
    alt = np.full(n_runs, traj.alt[0])
    vel = np.tile(traj.vel[0], (n_runs, 1)) + errors.initial_velocity_or_zero()
    mat = traj.mat_lb[0] @ rotvec_to_mat(errors.misalignment)
    gm_g = rng.standard_normal((n_runs, 3)) * errors.gyro_gm_sigma
    gm_a = rng.standard_normal((n_runs, 3)) * errors.accel_gm_sigma
    rw_g = np.zeros((n_runs, 3))
    rw_a = np.zeros((n_runs, 3))
    dec_g = np.exp(-dt / errors.gyro_gm_tau)
    dec_a = np.exp(-dt / errors.accel_gm_tau)
    inn_g = errors.gyro_gm_sigma * np.sqrt(1.0 - dec_g ** 2)
    inn_a = errors.accel_gm_sigma * np.sqrt(1.0 - dec_a ** 2)
    sqdt = np.sqrt(dt)
    times = [0.0]
    out = [np.zeros((n_runs, 3))]
    for k in range(n_steps):
        d_t = 0.0 if temperature_c is None else temperature_c[k] - errors.calibration_temperature_c
        th_s = mat_sb @ traj.dtheta_b[k]
        dv_s = mat_sb @ traj.dv_b[k]
        gyro = (errors.gyro_bias + gm_g + rw_g + errors.gyro_temp_coeff * d_t)
        acc = (errors.accel_bias + gm_a + rw_a + errors.accel_temp_coeff * d_t)
        th_m = th_s * (1.0 + errors.gyro_scale_factor) + gyro * dt
        dv_m = dv_s * (1.0 + errors.accel_scale_factor) + acc * dt
        if np.any(errors.arw):
            th_m = th_m + rng.standard_normal((n_runs, 3)) * errors.arw * sqdt
        if np.any(errors.vrw):
            dv_m = dv_m + rng.standard_normal((n_runs, 3)) * errors.vrw * sqdt
        lat, lon, alt, vel, mat = strapdown_step(lat, lon, alt, vel, mat, th_m @ mat_sb,
                                                 dv_m @ mat_sb, dt)
        if hold_vertical:
            alt = np.full(n_runs, traj.alt[k + 1])
            vel[:, 2] = traj.vel[k + 1, 2]
        if np.any(errors.gyro_gm_sigma):
            gm_g = dec_g * gm_g + inn_g * rng.standard_normal((n_runs, 3))
        if np.any(errors.accel_gm_sigma):
            gm_a = dec_a * gm_a + inn_a * rng.standard_normal((n_runs, 3))
        if np.any(errors.gyro_rw):
            rw_g = rw_g + errors.gyro_rw * sqdt * rng.standard_normal((n_runs, 3))
        if np.any(errors.accel_rw):
            rw_a = rw_a + errors.accel_rw * sqdt * rng.standard_normal((n_runs, 3))
        if (k + 1) % output_every == 0:
            times.append((k + 1) * dt)
            out.append(position_error_enu(lat, lon, alt, traj.lat[k + 1], traj.lon[k + 1],
                                          traj.alt[k + 1]))
    return np.array(times), np.stack(out, axis=1)
