# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The simulator's sensor errors: INS drift, IMU measurements and the aiding inputs.

Every draw comes from the one generator passed in, in the order
:func:`navprop_ros.sim.simulate.simulate` calls these functions, so that a
seed gives one bag.
"""

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.frames.earth import G0, OMEGA_IE, radii_of_curvature
from navprop_ros.core.sensors.units import DEG
from navprop_ros.sim.scenario import Scenario
from navprop_ros.sim.strapdown_ins import run_strapdown_ins, scenario_errors
from navprop_ros.sim.trajectory import MessageTimes, Trajectory

__all__ = ['AidingInputs', 'InsErrors', 'ImuSamples', 'aiding_inputs', 'draw_ins_errors',
           'imu_samples', 'noisy_speed', 'fix_altitude_noise']

#: the navigators' random stream (with the scenario's seed)
_NAV_STREAM = 12


@dataclass(frozen=True, kw_only=True)
class AidingInputs:
    """The heading and speed messages' values, and their hold on the model grid.

    Attributes
    ----------
    heading_rad, speed_mps : ndarray
        At the heading and speed message times (rad clockwise from north, m/s).
    heading_held_rad, speed_held_mps : ndarray, shape (N,)
        The last message at or before each grid time, as the engine holds them.
    """

    heading_rad: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    heading_held_rad: NDArray[np.float64]
    speed_held_mps: NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class InsErrors:
    """The drawn INS drift.

    Attributes
    ----------
    segments : list of ndarray, shape (12,)
        Each navigator's random constants (one per segment between fixes
        with ``realisation: per_segment``), SI.
    ins : dict
        INS position error (east, north), m, by INS message time (ns from start).
    fix : dict
        Fix noise (east, north), m, by fix time (ns from start).
    """

    segments: list[NDArray[np.float64]]
    ins: dict[int, NDArray[np.float64]]
    fix: dict[int, NDArray[np.float64]]


@dataclass(frozen=True, kw_only=True)
class ImuSamples:
    """IMU messages' content, body frame (FLU), quantised.

    Attributes
    ----------
    quaternion : ndarray, shape (M, 4)
        Orientation ``(x, y, z, w)``, body to ENU.
    omega_rps : ndarray, shape (M, 3)
        Angular rate, rad/s.
    force_mps2 : ndarray, shape (M, 3)
        Specific force, m/s^2.
    """

    quaternion: NDArray[np.float64]
    omega_rps: NDArray[np.float64]
    force_mps2: NDArray[np.float64]


def aiding_inputs(traj: Trajectory, times: MessageTimes) -> AidingInputs:
    """Return the heading and speed message values and their hold on the grid."""
    t = traj.t_s
    grid_ns = np.round(t * 1e9).astype(np.int64)
    heading = np.interp(times.heading * 1e-9, t, np.unwrap(traj.heading_rad)) % (2 * math.pi)
    speed = np.interp(times.speed * 1e-9, t, traj.speed_mps)

    def held(sample_ns: NDArray[np.int64], values: NDArray[np.float64]) -> NDArray[np.float64]:
        idx = np.searchsorted(sample_ns, grid_ns, side='right') - 1
        return values[np.clip(idx, 0, None)]

    return AidingInputs(heading_rad=heading, speed_mps=speed,
                        heading_held_rad=held(times.heading, heading),
                        speed_held_mps=held(times.speed, speed))


def draw_ins_errors(sc: Scenario, times: MessageTimes, rng: np.random.Generator) -> InsErrors:
    """Draw the fixes' errors; return them and the strapdown navigators' INS error.

    The fix errors come from ``rng`` (east, north per fix, ``fixes.sigma_m``);
    the navigators (:mod:`navprop_ros.sim.strapdown_ins`) draw their sensor
    errors from a generator of their own, seeded from ``sc.seed``.
    """
    fixes = sc.fixes
    nav_rng = np.random.default_rng([sc.seed, _NAV_STREAM])
    if fixes is None:  # no INS output: one navigator's constants for the IMU messages
        errors = scenario_errors(sc, 1, nav_rng)
        return InsErrors(segments=[np.concatenate([
            errors.misalignment[0], errors.accel_bias[0], errors.accel_scale_factor[0],
            errors.gyro_bias[0]])], ins={}, fix={})
    noise = rng.standard_normal((times.fix.size, 2)) * fixes.sigma_m
    run = run_strapdown_ins(sc, times, noise, nav_rng)
    return InsErrors(segments=run.segments, ins=run.ins,
                     fix={int(ns): e for ns, e in zip(times.fix, noise)})


def _true_imu(sc: Scenario, traj: Trajectory, imu_ns: NDArray[np.int64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Return the error-free ``(quaternion, omega_body, force_body)`` at the IMU times."""
    t, alt = traj.t_s, traj.alt_m
    ti = imu_ns * 1e-9
    unwrapped = np.unwrap(traj.heading_rad)
    h_imu = np.interp(ti, t, unwrapped)
    v_imu = np.interp(ti, t, traj.speed_mps)
    lat_imu = np.interp(ti, t, traj.lat_rad)
    yaw = math.pi / 2 - h_imu
    yaw_rate_i = np.interp(ti, t, -np.gradient(unwrapped, t))
    accel_i = np.interp(ti, t, np.gradient(traj.speed_mps, t))
    quat = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], 1)
    # angular rate in ENU: earth rate + transport rate + turn
    r_n, r_e = radii_of_curvature(sc.start.lat_deg * DEG)
    ve, vn = v_imu * np.sin(h_imu), v_imu * np.cos(h_imu)
    w_enu = np.stack([-vn / (r_n + alt), OMEGA_IE * np.cos(lat_imu) + ve / (r_e + alt),
                      OMEGA_IE * np.sin(lat_imu) + ve * np.tan(lat_imu) / (r_e + alt)
                      + yaw_rate_i], 1)
    c, s = np.cos(yaw), np.sin(yaw)
    # ENU to body (FLU) for a level vehicle: rotate by -yaw about up
    w_body = np.stack([c * w_enu[:, 0] + s * w_enu[:, 1], -s * w_enu[:, 0] + c * w_enu[:, 1],
                       w_enu[:, 2]], 1)
    f_body = np.stack([accel_i, v_imu * yaw_rate_i, np.full_like(ti, G0)], 1)
    return quat, w_body, f_body


def imu_samples(sc: Scenario, traj: Trajectory, imu_ns: NDArray[np.int64],
                coeff: NDArray[np.float64], rng: np.random.Generator) -> ImuSamples:
    """Return the IMU messages' content: truth plus the biases of ``coeff``, noise, LSB.

    The biases (``coeff``'s accelerometer and gyro entries, sensor triad axes)
    are projected to the body frame.
    """
    quat, w_body, f_body = _true_imu(sc, traj, imu_ns)
    imu = sc.imu
    mat_bs = simplex_triad()
    w_body += (mat_bs @ coeff[9:12])[None, :] + rng.standard_normal(w_body.shape) \
        * imu.gyro_noise_rps
    f_body += (mat_bs @ coeff[3:6])[None, :] + rng.standard_normal(f_body.shape) \
        * imu.accel_noise_mps2
    return ImuSamples(
        quaternion=np.round(quat * 2.0 ** 30) / 2.0 ** 30,
        omega_rps=np.round(w_body / imu.gyro_lsb_rps) * imu.gyro_lsb_rps,
        force_mps2=np.round(f_body / imu.accel_lsb_mps2) * imu.accel_lsb_mps2)


def noisy_speed(speed_mps: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    """Return the speed messages: 1-cm/s white noise, rounded to mm/s, as a magnitude.

    A speed sensor (an odometer, a log, the norm of a velocity) reports a
    magnitude: the noisy value at rest is folded to its absolute value,
    never negative, as a real sensor gives it (away from rest nothing changes).
    """
    noisy = speed_mps + rng.standard_normal(speed_mps.size) * 0.01
    return np.abs(np.round(noisy * 1e3) / 1e3)


def fix_altitude_noise(sc: Scenario, count: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Return the fixes' altitude errors, m (``fixes.sigma_up_m``)."""
    if sc.fixes is None:
        return np.zeros(0)
    return rng.standard_normal(count) * sc.fixes.sigma_up_m
