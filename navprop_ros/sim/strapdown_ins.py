# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The simulator's INS: sampled navigators through the nonlinear strapdown mechanisation.

The ``/ins/fix`` solution of a simulated bag is not computed from any error
model. Sampled navigators (:func:`navprop_ros.core.truth.monte_carlo.run_monte_carlo`)
integrate the WGS-84 strapdown mechanisation (:mod:`navprop_ros.core.truth.strapdown`)
along the scenario's motion (its legs and turns, inverted into exact IMU
increments at :data:`NAV_STEP_S` steps), from increments corrupted by
sampled sensor errors: the scenario's coefficients as 1-sigma random
constants on the simplex triad (misalignment, accelerometer bias and scale
factor, gyro bias) and the IMU's white noise as angle and velocity random
walk (``imu.gyro_noise_rps`` and ``imu.accel_noise_mps2`` per sample at
``rates.imu_hz``). The navigators are aligned optically at the start, with
the true velocity plus the scenario's ``initial_velocity_mps`` (a 1-sigma
random constant per ENU axis, drawn last and only when given), and do with
each fix what ``fixes.mode`` says:

- ``reset`` (the default): the navigator overwrites its position with the
  published fix (true position plus the fix's drawn error); velocity,
  attitude and the sensor errors carry on;
- ``filter``: a loosely coupled error-state Kalman filter. Its covariance is
  propagated along the trajectory with the full model's error dynamics (the
  navigator's filter, with the sensor errors as consider states); at each
  fix the innovation (computed minus fixed position) times its gain
  corrects position, velocity and attitude of the strapdown solution.

``realisation: per_segment`` runs one independent navigator per segment
between fixes, all through the whole scenario with the same fixes, and
publishes segment ``i``'s solution from navigator ``i``: the epochs of a
consistency check are then independent draws of one navigator's error,
physically carried across every earlier fix. ``constant`` publishes one
navigator throughout; ``nominal`` uses the coefficients themselves (signed)
as that navigator's errors, without white noise. The solution at a fix's
stamp is the one before the fix is applied (the one the fix checks).
"""

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.truth.monte_carlo import FixPlan, run_monte_carlo
from navprop_ros.core.truth.strapdown import (generate_trajectory, ImuErrors, Leg, rotvec_to_mat,
                                              Trajectory)
from navprop_ros.core.sensors.units import DEG
from navprop_ros.sim.scenario import Scenario
from navprop_ros.sim.trajectory import MessageTimes, route_pieces

__all__ = ['NAV_STEP_S', 'StrapdownRun', 'reference_trajectory', 'scenario_errors',
           'filter_gains', 'run_strapdown_ins', 'white_noise_walks']

#: the navigators' step, s (the mechanisation is inverted exactly at this step)
NAV_STEP_S = 1.0
#: relinearise the filter's error dynamics at the current latitude this often, steps
_RELINEARISE_STEPS = 60


@dataclass(frozen=True, kw_only=True)
class StrapdownRun:
    """The navigators' errors at the INS output and fix times.

    Attributes
    ----------
    segments : list of ndarray, shape (12,)
        Each navigator's random constants, SI, in
        :meth:`~navprop_ros.core.sensors.sources.SourceCoefficients.as_vector` order.
    ins : dict of int to ndarray, shape (2,)
        The published solution's position error (east, north), m, by INS
        message time (ns from start).
    """

    segments: list[NDArray[np.float64]]
    ins: dict[int, NDArray[np.float64]]


def reference_trajectory(sc: Scenario, step_s: float = NAV_STEP_S) -> Trajectory:
    """Return the scenario's motion with the exact IMU increments of the mechanisation.

    Each leg and turn lasts a whole number of steps (a turn's rate and a
    speed change's acceleration are scaled to end at the same heading and
    speed).
    """
    pieces = route_pieces(sc.route)
    legs = []
    for duration, _, rate, _, accel in pieces:
        n = max(1, int(round(duration / step_s)))
        scale = duration / (n * step_s)
        legs.append(Leg(n * step_s, turn_rate_dps=rate * scale / DEG, accel_mps2=accel * scale))
    start = sc.start
    return generate_trajectory(legs, dt_s=step_s, lat_deg=start.lat_deg, lon_deg=start.lon_deg,
                               alt_m=start.alt_m, heading_deg=pieces[0][1] / DEG,
                               speed_mps=pieces[0][3])


def _white_noise(sc: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the IMU's white noise as ARW (rad/sqrt(s)) and VRW (m/s/sqrt(s)), (3,) each."""
    root = math.sqrt(sc.rates.imu_hz)
    return (np.full(3, sc.imu.gyro_noise_rps / root), np.full(3, sc.imu.accel_noise_mps2 / root))


def white_noise_walks(sc: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the ARW (rad/sqrt(s)) and VRW (m/s/sqrt(s)) the navigators integrate, (3,) each.

    The IMU's white noise per sample at ``rates.imu_hz``; none with
    ``realisation: nominal`` (the coefficients themselves, nothing random).
    """
    if sc.realisation == 'nominal':
        return np.zeros(3), np.zeros(3)
    return _white_noise(sc)


def scenario_errors(sc: Scenario, n_runs: int, rng: np.random.Generator) -> ImuErrors:
    """Draw the sensor errors of ``n_runs`` navigators (``nominal``: the signed coefficients)."""
    coeff = sc.coefficients
    if sc.realisation == 'nominal':
        def draw(values: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.tile(np.asarray(values, float), (n_runs, 1))
    else:
        def draw(values: NDArray[np.float64]) -> NDArray[np.float64]:
            drawn: NDArray[np.float64] = rng.standard_normal((n_runs, 3)) * np.abs(
                np.asarray(values, float))
            return drawn
    arw, vrw = white_noise_walks(sc)
    zeros = np.zeros((n_runs, 3))
    return ImuErrors(misalignment=draw(coeff.misalignment), accel_bias=draw(coeff.accel_bias),
                     accel_scale_factor=draw(coeff.accel_scale_factor),
                     gyro_bias=draw(coeff.gyro_bias), gyro_scale_factor=zeros,
                     accel_temp_coeff=zeros, gyro_temp_coeff=zeros, arw=arw, vrw=vrw,
                     gyro_gm_sigma=np.zeros(3), gyro_gm_tau=np.full(3, 3600.0),
                     accel_gm_sigma=np.zeros(3), accel_gm_tau=np.full(3, 3600.0),
                     gyro_rw=np.zeros(3), accel_rw=np.zeros(3),
                     initial_velocity=(draw(coeff.initial_velocity)
                                       if np.any(coeff.initial_velocity) else None))


def _kinematics(traj: Trajectory, k: int) -> Kinematics:
    """Return the kinematics of step ``k``: mid-step attitude, measured rate and force."""
    return Kinematics(heading_rad=0.5 * (traj.heading_rad[k] + traj.heading_rad[k + 1]),
                      speed_mps=0.5 * (traj.speed_mps[k] + traj.speed_mps[k + 1]),
                      mat_lb=traj.mat_lb[k] @ rotvec_to_mat(0.5 * traj.dtheta_b[k]),
                      omega_ib_b=traj.dtheta_b[k] / traj.dt_s, f_ib_b=traj.dv_b[k] / traj.dt_s)


def filter_gains(sc: Scenario, traj: Trajectory,
                 fix_steps: tuple[int, ...]) -> tuple[NDArray[np.float64], ...]:
    """Return the navigator's Kalman gain at each fix, (9, 2) each.

    The filter's covariance follows the full model's error dynamics along
    the trajectory with the scenario's sensor statistics; each fix updates it
    (Joseph form, sensor errors as consider states).
    """
    assert sc.fixes is not None
    arw, vrw = _white_noise(sc)
    config = FullModelConfig.from_coefficients(
        sc.coefficients, latitude_deg=sc.start.lat_deg, altitude_m=sc.start.alt_m,
        angle_random_walk_deg_per_sqrt_h=tuple(arw / DEG * 60.0),
        velocity_random_walk_mps_per_sqrt_h=tuple(vrw * 60.0))
    model = FullModel(config, simplex_triad(), _kinematics(traj, 0))
    sigma, sigma_up = sc.fixes.sigma_m, sc.fixes.sigma_up_m
    cov = np.diag([sigma ** 2, sigma ** 2, max(sigma_up, 1e-3) ** 2])
    gains, k = [], 0
    for step in fix_steps:
        while k < step:
            if k % _RELINEARISE_STEPS == 0:
                model.set_position(float(traj.lat[k]), float(traj.alt[k]))
            model.propagate(traj.dt_s, _kinematics(traj, k))
            k += 1
        gains.append(model.fix_gain(cov[:2, :2]))
        model.reset_position(cov, mode='filter')
    return tuple(gains)


def _steps(ns: NDArray[np.int64], traj: Trajectory) -> NDArray[np.int64]:
    """Return the navigator step of each time (ns from start), clipped to the trajectory."""
    last = traj.dtheta_b.shape[0]
    return np.clip(np.round(ns * 1e-9 / traj.dt_s).astype(np.int64), 0, last)


def run_strapdown_ins(sc: Scenario, times: MessageTimes, fix_noise: NDArray[np.float64],
                      rng: np.random.Generator) -> StrapdownRun:
    """Run the navigators and return the published solution's error.

    Parameters
    ----------
    sc : Scenario
        With fixes (a bag without fixes has no INS output).
    times : MessageTimes
        The bag's message times.
    fix_noise : ndarray, shape (n_fixes, 2)
        The published fixes' errors (east, north), m.
    rng : numpy.random.Generator
        The navigators' random source.
    """
    assert sc.fixes is not None
    traj = reference_trajectory(sc)
    fix_steps = tuple(int(s) for s in _steps(times.fix, traj))
    n_runs = len(fix_steps) + 1 if sc.realisation == 'per_segment' else 1
    errors = scenario_errors(sc, n_runs, rng)
    gains = filter_gains(sc, traj, fix_steps) if sc.fixes.mode == 'filter' and fix_steps else ()
    plan = FixPlan(steps=fix_steps, mode=sc.fixes.mode, gains=gains,
                   noise_m=tuple(np.asarray(e, float) for e in fix_noise)) if fix_steps else None
    ins_steps = _steps(times.ins, traj)
    result = run_monte_carlo(traj, simplex_triad(), errors, rng,
                             output_steps=np.union1d(ins_steps, [0]), fixes=plan)
    segment = np.searchsorted(times.fix, times.ins, side='left')
    if n_runs == 1:
        segment = np.zeros_like(segment)
    column = np.searchsorted(result.steps, ins_steps)
    ins = {int(ns): result.pos_err[int(seg), int(col), :2].copy()
           for ns, seg, col in zip(times.ins, segment, column)}
    segments = [np.concatenate([errors.misalignment[i], errors.accel_bias[i],
                                errors.accel_scale_factor[i], errors.gyro_bias[i]])
                for i in range(n_runs)]
    return StrapdownRun(segments=segments, ins=ins)
