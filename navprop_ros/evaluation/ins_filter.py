# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A loosely coupled INS/GNSS Kalman filter through a recording (``--start filter``).

One pass through the recording, as a navigator runs: the recorded IMU is
mechanised with the project's WGS-84 strapdown step
(:func:`navprop_ros.core.truth.strapdown.strapdown_step`) on the filter's
bias-corrected increments, and a 15-state error-state extended Kalman filter
(position, velocity and phi-angle attitude errors in ENU, the residual
accelerometer and gyro biases on the body axes, random walks) takes the
reference's positions (the bag's fixes, 5 Hz on the rover) and, where the
bag has ``odom``, its body-frame velocity (the twist, resolved by the
filter's own attitude, so that it sees the heading) as measurements; each
correction is fed back into the navigator (a feedback filter) and the error
state reset. Several passes (one per outage length, each withholding its own
outage windows' measurements) run at once, vectorised on a leading axis.

The IMU is pre-integrated between consecutive events (a measurement, an
outage start, or every ``STEP_S``): the rotation is composed sample by
sample and the velocity increment resolved in the frame at the step's start,
so that coning and sculling within a step are kept; the covariance is
propagated once per step with the first-order transition of the error
equations. Duplicate or reversed stamps get no time (their samples add
nothing); a step's bias correction is first order (bias times duration).

At each outage start the filter's navigation state, bias estimates and
covariance are taken: the free-inertial coast through the outage starts from
there (:mod:`navprop_ros.evaluation.outages`), and so does the budget
(:meth:`navprop_ros.core.models.full_model.FullModel.start_from_navigator`).
Why this filter and not pyins: ``docs/tools.md`` (navprop-outages).
"""

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.geodesy import local_east_north_m
from navprop_ros.core.sensors.parameters import to_si
from navprop_ros.core.truth.strapdown import (earth_terms, mat_to_rotvec, rotvec_to_mat,
                                              strapdown_step)
from navprop_ros.bags.imu_read import ImuSeries

__all__ = ['NavState', 'FilterTuning', 'Measurements', 'run_filter', 'preintegrate',
           'preintegrate_many', 'STEP_S',
           'N_STATES', 'VRW_FLOOR', 'ARW_FLOOR']

#: longest step between covariance propagations, s
STEP_S = 0.2
#: error states: dr, dv, phi (ENU), accel bias, gyro bias (body)
N_STATES = 15
#: the filter's least velocity random walk, m/s/sqrt(s), and angle random walk, rad/sqrt(s)
VRW_FLOOR, ARW_FLOOR = 0.01, 1e-3
_POS, _VEL, _ATT, _BA, _BG = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12),
                              slice(12, 15))


@dataclass(frozen=True, kw_only=True)
class NavState:
    """Navigators' states at some instants (a leading axis R).

    Attributes
    ----------
    index : ndarray of int, shape (R,)
        IMU sample each state is at (before that sample is integrated).
    lat, lon, alt : ndarray, shape (R,)
        Geodetic latitude, longitude (rad) and height (m).
    vel : ndarray, shape (R, 3)
        ENU velocity, m/s.
    mat_lb : ndarray, shape (R, 3, 3)
        Body (FLU) to ENU.
    accel_bias, gyro_bias : ndarray, shape (R, 3)
        Bias estimates on the body axes (subtracted from the IMU), m/s^2, rad/s.
    cov : ndarray or None, shape (R, 15, 15)
        Error covariance of ``[dr, dv, phi, accel bias, gyro bias]`` (SI, ENU
        and body axes), or None for a state without one.
    """

    index: NDArray[np.int64]
    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    alt: NDArray[np.float64]
    vel: NDArray[np.float64]
    mat_lb: NDArray[np.float64]
    accel_bias: NDArray[np.float64]
    gyro_bias: NDArray[np.float64]
    cov: NDArray[np.float64] | None = None


@dataclass(frozen=True, kw_only=True)
class FilterTuning:
    """The filter's noise and initial uncertainty (SI), a filter design, not the budget.

    Attributes
    ----------
    vrw, arw : float
        Velocity (m/s/sqrt(s)) and angle (rad/sqrt(s)) random walk.
    accel_bias_rw, gyro_bias_rw : float
        Bias random walks, m/s^2/sqrt(s) and rad/s/sqrt(s).
    accel_bias0, gyro_bias0 : float
        Initial bias 1-sigma, m/s^2 and rad/s.
    tilt0, heading0 : float
        Initial level and heading 1-sigma, rad.
    vel0 : float
        Initial velocity 1-sigma, m/s.
    min_position_sigma : float
        Floor of a position measurement's 1-sigma per axis, m.
    velocity_sigma : float
        Velocity measurement 1-sigma per axis, m/s.
    """

    vrw: float
    arw: float
    accel_bias_rw: float
    gyro_bias_rw: float
    accel_bias0: float
    gyro_bias0: float
    tilt0: float = math.radians(1.0)
    heading0: float = math.radians(2.0)
    vel0: float = 0.1
    min_position_sigma: float = 0.1
    velocity_sigma: float = 0.05

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> 'FilterTuning':
        """Return the tuning from the parameter file's datasheet values.

        Initial biases are the file's (the largest axis). The process noise
        is the filter's own, at least the file's random walks: velocity
        random walk 0.01 m/s/sqrt(s) and angle random walk 1e-3 rad/sqrt(s)
        (a vehicle on rough terrain: vibration, not the datasheet's bench
        noise), bias random walks 1e-4 m/s^2 and 1e-5 rad/s per sqrt(s); the
        measurement floors ``fix.min_sigma_m`` and 0.05 m/s.
        """
        def largest(key: str) -> float:
            return float(np.max(to_si(key, params[key])))
        return cls(vrw=max(largest('sources.velocity_random_walk_mps_per_sqrt_h'), VRW_FLOOR),
                   arw=max(largest('sources.angle_random_walk_deg_per_sqrt_h'), ARW_FLOOR),
                   accel_bias_rw=1e-4, gyro_bias_rw=1e-5,
                   accel_bias0=max(largest('sources.accel_bias_ug'), 1e-3),
                   gyro_bias0=max(largest('sources.gyro_bias_dph'), 1e-4),
                   min_position_sigma=float(params['fix.min_sigma_m']))


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the cross-product matrices of vectors (..., 3) -> (..., 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def preintegrate(imu: ImuSeries, bounds: NDArray[np.int64], mat_bi: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Return each step's rotation vector, velocity increment and duration.

    Step ``j`` integrates samples ``bounds[j] .. bounds[j + 1] - 1`` (sample
    ``i`` over ``t[i + 1] - t[i]``, none for a duplicate or reversed stamp).
    The velocity increment is given as :func:`strapdown_step` takes it (in
    the body frame at mid-step), so one strapdown step applies the whole.

    Returns
    -------
    dtheta, dv : ndarray, shape (J, 3)
        Body rotation vector and velocity increment, rad and m/s.
    duration : ndarray, shape (J,)
        s.
    """
    dtheta, dv, duration = preintegrate_many(imu, np.asarray(bounds)[None, :], mat_bi)
    return dtheta[0], dv[0], duration[0]


def preintegrate_many(imu: ImuSeries, bounds: NDArray[np.int64], mat_bi: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Return :func:`preintegrate` of every row of ``bounds`` (R, J + 1): (R, J, 3), (R, J)."""
    dt = np.append(np.maximum(np.diff(imu.t), 0.0), 0.0)
    omega = imu.omega @ mat_bi.T * dt[:, None]
    force = imu.force @ mat_bi.T * dt[:, None]
    starts, ends = bounds[:, :-1].ravel(), bounds[:, 1:].ravel()
    lengths = ends - starts
    rot = np.tile(np.eye(3), (starts.size, 1, 1))
    dv = np.zeros((starts.size, 3))
    for k in range(int(lengths.max(initial=0))):
        live = (k < lengths)[:, None]
        idx = np.minimum(starts + k, imu.t.size - 1)
        w = np.where(live, omega[idx], 0.0)
        f = np.where(live, force[idx], 0.0)
        half = f + 0.5 * np.cross(w, f)
        dv += np.einsum('jab,jb->ja', rot, half)
        rot = rot @ rotvec_to_mat(w)
    dtheta = mat_to_rotvec(rot)
    # strapdown_step turns dv by half of dtheta: hand it the mid-step frame's increment
    back = rotvec_to_mat(-0.5 * dtheta)
    dv_mid = np.einsum('jab,jb->ja', back, dv)
    csum = np.concatenate([[0.0], np.cumsum(dt)])
    duration = csum[ends] - csum[starts]
    shape = bounds[:, :-1].shape
    return dtheta.reshape(shape + (3,)), dv_mid.reshape(shape + (3,)), duration.reshape(shape)


def _transition(mat_lb: NDArray[np.float64], f_l: NDArray[np.float64],
                omega_ie: NDArray[np.float64], g_over_r: NDArray[np.float64], dt: float
                ) -> NDArray[np.float64]:
    """Return the error state's first-order transitions over ``dt``, (K, 15, 15)."""
    k = mat_lb.shape[0]
    f = np.zeros((k, N_STATES, N_STATES))
    f[:, _POS, _VEL] = np.eye(3)
    f[:, _VEL, _VEL] = -_skew(2.0 * omega_ie)
    f[:, 5, 2] = 2.0 * g_over_r
    f[:, _VEL, _ATT] = _skew(f_l)
    f[:, _VEL, _BA] = mat_lb
    f[:, _ATT, _ATT] = -_skew(omega_ie)
    f[:, _ATT, _BG] = -mat_lb
    fd = f * dt
    out: NDArray[np.float64] = np.eye(N_STATES) + fd + 0.5 * fd @ fd
    return out


@dataclass
class _Bank:
    """The K navigators and their covariances, as the pass goes."""

    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    alt: NDArray[np.float64]
    vel: NDArray[np.float64]
    mat: NDArray[np.float64]
    ba: NDArray[np.float64]
    bg: NDArray[np.float64]
    cov: NDArray[np.float64]

    def update(self, live: NDArray[np.bool_], h: NDArray[np.float64],
               innovation: NDArray[np.float64], r: NDArray[np.float64],
               r_n: NDArray[np.float64], r_e: NDArray[np.float64]) -> None:
        """Apply one measurement to the navigators marked ``live`` and feed it back.

        ``h`` (K, m, 15) per navigator, ``innovation`` (K, m) predicted minus
        measured, ``r`` (m, m).
        """
        p = self.cov[live]
        h = h[live]
        s = h @ p @ h.transpose(0, 2, 1) + r
        gain = np.linalg.solve(s, h @ p).transpose(0, 2, 1)
        x = np.einsum('kij,kj->ki', gain, innovation[live])
        a = np.eye(N_STATES) - gain @ h
        new = a @ p @ a.transpose(0, 2, 1) + gain @ r @ gain.transpose(0, 2, 1)
        self.cov[live] = 0.5 * (new + new.transpose(0, 2, 1))
        self.lat[live] -= x[:, 1] / r_n[live]
        self.lon[live] -= x[:, 0] / (r_e[live] * np.cos(self.lat[live]))
        self.alt[live] -= x[:, 2]
        self.vel[live] -= x[:, _VEL]
        self.mat[live] = rotvec_to_mat(x[:, _ATT]) @ self.mat[live]
        self.ba[live] += x[:, _BA]
        self.bg[live] += x[:, _BG]


def _initial_bank(k: int, pos0: tuple[float, float, float], vel0: NDArray[np.float64],
                  mat0: NDArray[np.float64], pos_var: float, tuning: FilterTuning) -> _Bank:
    p0 = np.diag(np.concatenate([np.full(3, pos_var), np.full(3, tuning.vel0 ** 2),
                                 [tuning.tilt0 ** 2, tuning.tilt0 ** 2, tuning.heading0 ** 2],
                                 np.full(3, tuning.accel_bias0 ** 2),
                                 np.full(3, tuning.gyro_bias0 ** 2)]))
    return _Bank(lat=np.full(k, pos0[0]), lon=np.full(k, pos0[1]), alt=np.full(k, pos0[2]),
                 vel=np.tile(vel0, (k, 1)), mat=np.tile(mat0, (k, 1, 1)),
                 ba=np.zeros((k, 3)), bg=np.zeros((k, 3)), cov=np.tile(p0, (k, 1, 1)))


def _process_noise(tuning: FilterTuning) -> NDArray[np.float64]:
    return np.diag(np.concatenate([np.zeros(3), np.full(3, tuning.vrw ** 2),
                                   np.full(3, tuning.arw ** 2),
                                   np.full(3, tuning.accel_bias_rw ** 2),
                                   np.full(3, tuning.gyro_bias_rw ** 2)]))


@dataclass(frozen=True, kw_only=True)
class Measurements:
    """Position (and velocity) measurements in the reference's tangent plane.

    Attributes
    ----------
    index : ndarray of int, shape (M,)
        IMU sample each is applied at (the first at or after its stamp).
    pos : ndarray, shape (M, 3)
        ENU from the origin, m.
    pos_var : ndarray, shape (M,)
        Variance per axis, m^2.
    vel : ndarray or None, shape (M, 3)
        Body-frame velocity (odometry's twist), m/s.
    lat0, lon0, alt0 : float
        The tangent plane's origin (rad, rad, m).
    """

    index: NDArray[np.int64]
    pos: NDArray[np.float64]
    pos_var: NDArray[np.float64]
    vel: NDArray[np.float64] | None
    lat0: float
    lon0: float
    alt0: float


def _grid(imu_size: int, first: int, last: int, step: int,
          events: list[NDArray[np.int64]]) -> NDArray[np.int64]:
    """Return the step bounds: every ``step`` samples and at every event, unique."""
    parts = [np.arange(first, last, step), np.array([last])] + \
        [e[(e >= first) & (e <= last)] for e in events]
    return np.unique(np.concatenate(parts).astype(np.int64))


def run_filter(imu: ImuSeries, meas: Measurements, start: NavState, tuning: FilterTuning,
               mat_bi: NDArray[np.float64], takes: list[NDArray[np.int64]],
               withheld: list[NDArray[np.bool_]]) -> list[NavState]:
    """Run K passes of the filter at once; return each pass's states at its ``takes``.

    Parameters
    ----------
    imu : ImuSeries
        The recording's IMU.
    meas : Measurements
        Position (and velocity) measurements.
    start : NavState
        The initial state (one, R = 1) at ``start.index[0]``.
    tuning : FilterTuning
        Noise and initial uncertainty.
    mat_bi : ndarray, shape (3, 3)
        IMU to body.
    takes : list of K ndarrays of int
        Per pass, the IMU samples whose state (and covariance) to return.
    withheld : list of K ndarrays of bool, shape (M,)
        Per pass, the measurements it does not take (its outages).

    Returns
    -------
    list of NavState
        Per pass, the states at its ``takes`` (in the given order).
    """
    k_count = len(takes)
    first = int(start.index[0])
    last = int(max([first + 1] + [int(t.max(initial=first)) for t in takes]))
    last = min(max(last, int(meas.index.max(initial=first))), imu.t.size - 1)
    step = max(int(round(STEP_S * imu.rate_hz)), 1)
    bounds = _grid(imu.t.size, first, last, step, [meas.index] + takes)
    dtheta, dv, duration = preintegrate(imu, bounds, mat_bi)
    pos_var0 = max(float(meas.pos_var[0]), tuning.min_position_sigma ** 2)
    bank = _initial_bank(k_count, (float(start.lat[0]), float(start.lon[0]),
                                   float(start.alt[0])), start.vel[0], start.mat_lb[0],
                         pos_var0, tuning)
    q = _process_noise(tuning)
    meas_at = {int(i): m for m, i in enumerate(meas.index)}
    take_at: dict[int, list[tuple[int, int]]] = {}
    for k, t in enumerate(takes):
        for r, i in enumerate(t):
            take_at.setdefault(int(i), []).append((k, r))
    kept: list[dict[str, NDArray[np.float64]]] = [
        {name: np.zeros((t.size,) + shape) for name, shape in (
            ('lat', ()), ('lon', ()), ('alt', ()), ('vel', (3,)), ('mat', (3, 3)),
            ('ba', (3,)), ('bg', (3,)), ('cov', (N_STATES, N_STATES)))} for t in takes]
    withheld_arr = np.stack(withheld) if withheld else np.zeros((0, meas.index.size), bool)
    for j, here in enumerate(bounds.tolist()):
        m = meas_at.get(here)
        if m is not None:
            _measure(bank, meas, m, ~withheld_arr[:, m], tuning)
        for k, r in take_at.get(here, ()):
            for name in kept[k]:
                kept[k][name][r] = getattr(bank, name)[k]
        if j == bounds.size - 1:
            break
        _propagate(bank, dtheta[j], dv[j], float(duration[j]), q)
    return [NavState(index=t.astype(np.int64), lat=kp['lat'], lon=kp['lon'], alt=kp['alt'],
                     vel=kp['vel'], mat_lb=kp['mat'], accel_bias=kp['ba'],
                     gyro_bias=kp['bg'], cov=kp['cov']) for t, kp in zip(takes, kept)]


def _measure(bank: _Bank, meas: Measurements, m: int, live: NDArray[np.bool_],
             tuning: FilterTuning) -> None:
    if not np.any(live):
        return
    _, _, _, r_n, r_e = earth_terms(bank.lat, bank.alt, bank.vel)
    en = local_east_north_m(bank.lat - meas.lat0, bank.lon - meas.lon0, meas.lat0, meas.alt0)
    pos = np.column_stack([en, bank.alt - meas.alt0])
    innovation = pos - meas.pos[m]
    var = max(float(meas.pos_var[m]), tuning.min_position_sigma ** 2)
    h = np.zeros((bank.lat.size, 3, N_STATES))
    h[:, :, _POS] = np.eye(3)
    r_diag = [var] * 3
    if meas.vel is not None:
        # v - C v_odom = dv - (C v_odom) x phi: the odometry's body velocity sees the attitude
        u = np.einsum('kab,b->ka', bank.mat, meas.vel[m])
        innovation = np.column_stack([innovation, bank.vel - u])
        hv = np.zeros((bank.lat.size, 3, N_STATES))
        hv[:, :, _VEL] = np.eye(3)
        hv[:, :, _ATT] = -_skew(u)
        h = np.concatenate([h, hv], axis=1)
        r_diag += [tuning.velocity_sigma ** 2] * 3
    bank.update(live, h, innovation, np.diag(r_diag), r_n, r_e)


def _propagate(bank: _Bank, dtheta: NDArray[np.float64], dv: NDArray[np.float64],
               duration: float, q: NDArray[np.float64]) -> None:
    if duration <= 0.0:
        return
    omega_ie, _, gravity, _, r_e = earth_terms(bank.lat, bank.alt, bank.vel)
    f_l = np.einsum('kab,b->ka', bank.mat, dv / duration)
    phi = _transition(bank.mat, f_l, omega_ie, -gravity[:, 2] / r_e, duration)
    bank.cov = phi @ bank.cov @ phi.transpose(0, 2, 1) + q * duration
    bank.lat, bank.lon, bank.alt, bank.vel, bank.mat = strapdown_step(
        bank.lat, bank.lon, bank.alt, bank.vel, bank.mat,
        dtheta[None, :] - bank.bg * duration, dv[None, :] - bank.ba * duration, duration)
