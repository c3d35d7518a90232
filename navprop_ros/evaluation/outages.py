# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The GNSS-outage test of a free-inertial navigator against the budget (``navprop-outages``).

For each outage start (every ``--every`` s where the reference covers the
whole outage and the second before it) a free-inertial navigator is
initialised from the reference: position from it; velocity from ``odom``'s
twist (rotated by ``odom``'s orientation, its frame turned onto the fixes')
or by differencing the reference; attitude from the IMU orientation's tilt
with the reference heading when present, otherwise levelled from the
mean specific force over the previous second with the heading of ``odom``
(or the reference's course). The recorded IMU is then mechanised through
the outage with the WGS-84 strapdown mechanisation of
:mod:`navprop_ros.core.truth.strapdown` (all outages at once, one sample step at a
time), and its horizontal error against the reference taken each second.

The prediction is the node's own: a :class:`~navprop_ros.core.engine.budget.BudgetEngine`
built from ``--params`` by the node's pipeline (:mod:`navprop_ros.pipeline.build`) is started
at the outage start with the reference heading and speed, position-reset
with the reference covariance there, and fed the same IMU samples and the
reference heading and speed through the outage. The reference's covariance
at each comparison time (the fix's ``position_covariance`` or ``odom``'s
pose covariance) is added to the predicted one; the summary says how much
of the radius it is.

Outputs under ``--out`` (default ``out/outages``): ``outages.csv`` (start,
outage time, actual error, predicted radius, reference radius, NEES),
``summary.txt`` (containment at ``alert.probability`` and mean NEES per
outage time; printed too) and ``outages.png`` (the drift cone). Exit status
2 for a bag without a reference, without an IMU, or without an outage window
that fits.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.models.full_model import FullModel
from navprop_ros.core.frames.geodesy import local_east_north_m, local_lat_lon_rad
from navprop_ros.core.frames.rotations import (heading_from_mat_lb, level_tilt, mat_from_quaternion,
                                               mat_from_rpy, mat_lb_from_heading, rot_z)
from navprop_ros.core.statistics.consistency import error_statistics
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.truth.strapdown import rotvec_to_mat, strapdown_step
from navprop_ros.pipeline.build import tool_pipeline
from navprop_ros.pipeline.params import mounting_matrix
from navprop_ros.bags.bagio import Bag, check_roles, role_topics
from navprop_ros.errors import NoReferenceError, ToolError
from navprop_ros.bags.imu_read import ImuSeries, imu_from_bag, series_from_pieces
from navprop_ros.bags.output_dirs import save_figure, write_output
from navprop_ros.evaluation.ins_filter import (FilterTuning, Measurements, NavState,
                                               preintegrate_many, run_filter)

__all__ = ['Reference', 'OutageRun', 'Summary', 'read_reference', 'run_outages', 'outage_starts',
           'mechanise', 'predict', 'start_outage_engine', 'summarise', 'write_csv',
           'summary_text', 'plot', 'load_run', 'NoWindowError', 'TransitionPool', 'LEVEL_S',
           'levelled_attitude', 'reference_state', 'coast', 'filter_states', 'run_study',
           'START_MODES', 'FIXED_TIMES_S', 'clopper_pearson', 'nees_interval', 'FixedTime',
           'fixed_times', 'fixed_time_text', 'check_spacing', 'COAST_STEP_S', 'odom_frame_yaw']

#: the IMU and the reference must cover this long before an outage (levelling), s
LEVEL_S = 1.0
#: the coast's longest step (the samples in it composed), s
COAST_STEP_S = 0.05
#: how an outage starts: from the INS/GNSS filter, or from the reference (levelled)
START_MODES = ('filter', 'reference')
#: the outage times the summary reports containment at (those the outage reaches), s
FIXED_TIMES_S = (10.0, 30.0, 60.0)


class NoWindowError(ToolError):
    """No outage window fits the reference and IMU coverage."""


@dataclass(frozen=True, kw_only=True)
class Reference:
    """A reference trajectory in a local tangent plane.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Stamps, s.
    pos : ndarray, shape (M, 3)
        East, north, up from the origin, m.
    cov : ndarray, shape (M, 2, 2)
        Horizontal position covariance (east, north), m^2.
    vel : ndarray or None, shape (M, 3)
        ENU velocity from ``odom`` (twist rotated by the pose), m/s.
    heading : ndarray or None, shape (M,)
        True heading from ``odom``'s orientation, rad clockwise from north.
    lat0_rad, lon0_rad, alt0_m : float
        The origin (the first fix, or ``position.latitude_deg`` for odom).
    kind, topic : str
    vel_body : ndarray or None, shape (M, 3)
        ``odom``'s twist as it is, in its body frame, m/s.
    """

    t: NDArray[np.float64]
    pos: NDArray[np.float64]
    cov: NDArray[np.float64]
    vel: NDArray[np.float64] | None
    heading: NDArray[np.float64] | None
    lat0_rad: float
    lon0_rad: float
    alt0_m: float
    kind: str
    topic: str
    vel_body: NDArray[np.float64] | None = None

    def at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the position at times ``t`` (linear interpolation), shape (..., 3)."""
        return np.stack([np.interp(t, self.t, self.pos[:, k]) for k in range(3)], axis=-1)

    def velocity(self, t: float) -> NDArray[np.float64]:
        """Return the ENU velocity at ``t``: odom's twist or a 1-s central difference."""
        if self.vel is not None:
            return np.array([np.interp(t, self.t, self.vel[:, k]) for k in range(3)])
        return (self.at(np.array(t + 0.5)) - self.at(np.array(t - 0.5))) / 1.0

    def heading_at(self, t: float) -> float:
        """Return the true heading at ``t``: odom's, or the course over ground."""
        if self.heading is not None:
            k = int(np.clip(np.searchsorted(self.t, t), 0, self.t.size - 1))
            return float(self.heading[k])
        vel = self.velocity(t)
        return math.atan2(vel[0], vel[1]) % (2.0 * math.pi)

    def cov_at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the horizontal covariance of the nearest reference sample, (..., 2, 2)."""
        k = np.clip(np.searchsorted(self.t, t), 0, self.t.size - 1)
        return self.cov[k]


def _fix_reference(msgs: Sequence[Any], topic: str) -> Reference:
    rows = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, math.radians(m.latitude),
             math.radians(m.longitude), m.altitude, m.position_covariance[0],
             m.position_covariance[1], m.position_covariance[4]) for m in msgs
            if m.status.status >= 0 and math.isfinite(m.latitude)]
    arr = np.array(rows, dtype=float)
    en = local_east_north_m(arr[:, 1] - arr[0, 1], arr[:, 2] - arr[0, 2], float(arr[0, 1]))
    pos = np.column_stack([en, arr[:, 3] - arr[0, 3]])
    cov = np.stack([np.stack([arr[:, 4], arr[:, 5]], -1), np.stack([arr[:, 5], arr[:, 6]], -1)],
                   axis=-2)
    return Reference(t=arr[:, 0], pos=pos, cov=cov, vel=None, heading=None,
                     lat0_rad=float(arr[0, 1]), lon0_rad=float(arr[0, 2]),
                     alt0_m=float(arr[0, 3]), kind='fix', topic=topic)


def _odom_reference(msgs: Sequence[Any], topic: str, lat0_deg: float) -> Reference:
    t, pos, cov, vel, heading, body = [], [], [], [], [], []
    for m in msgs:
        q = m.pose.pose.orientation
        mat_lb = mat_from_quaternion(q.x, q.y, q.z, q.w)
        p, tw, c = m.pose.pose.position, m.twist.twist.linear, m.pose.covariance
        t.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        pos.append((p.x, p.y, p.z))
        cov.append(((c[0], c[1]), (c[6], c[7])))
        body.append((tw.x, tw.y, tw.z))
        vel.append(mat_lb @ np.array(body[-1]))
        heading.append(heading_from_mat_lb(mat_lb))
    return Reference(t=np.array(t), pos=np.array(pos, dtype=float), cov=np.array(cov, float),
                     vel=np.array(vel), heading=np.array(heading), lat0_rad=math.radians(lat0_deg),
                     lon0_rad=0.0, alt0_m=0.0, kind='odom', topic=topic,
                     vel_body=np.array(body, dtype=float).reshape(-1, 3))


def read_reference(bag: Bag, topics: dict[str, str], kind: str | None,
                   lat0_deg: float) -> tuple[Reference, Reference | None]:
    """Return ``(position reference, odom or None)`` of an open bag.

    Raises
    ------
    NoReferenceError
        Neither the fix nor the odom topic is in the bag (or the one asked for).
    """
    present = {role: topics[role] in bag.topics for role in ('fix', 'odom')}
    wanted_kinds = (kind,) if kind else ('fix', 'odom')
    if not any(present[k] for k in wanted_kinds):
        listing = ', '.join(sorted(bag.topics))
        missing = ' nor '.join(f'{topics[k]} ({k})' for k in wanted_kinds)
        what = f'neither {missing} is' if len(wanted_kinds) > 1 else f'{missing} is not'
        raise NoReferenceError(f'{bag.path}: no reference: {what} in the bag; topics: '
                               f'{listing}; use --remap fix:=TOPIC or odom:=TOPIC')
    kind = kind or ('fix' if present['fix'] else 'odom')
    msgs: dict[str, list[Any]] = {'fix': [], 'odom': []}
    wanted = {topics[r]: r for r in ('fix', 'odom') if present[r]}
    for topic, _, msg in bag.messages(set(wanted)):
        msgs[wanted[topic]].append(msg)
    odom = _odom_reference(msgs['odom'], topics['odom'], lat0_deg) if msgs['odom'] else None
    if kind == 'fix':
        if not msgs['fix']:
            raise NoReferenceError(f'{bag.path}: no reference: {topics["fix"]} has no fixes')
        ref = _fix_reference(msgs['fix'], topics['fix'])
        if odom is not None:
            ref = _with_odom(ref, odom)
        return ref, odom
    if odom is None:
        raise NoReferenceError(f'{bag.path}: no reference: {topics["odom"]} has no messages')
    return odom, odom


def odom_frame_yaw(fix_t: NDArray[np.float64], fix_pos: NDArray[np.float64],
                   odom_t: NDArray[np.float64], odom_vel: NDArray[np.float64]) -> float:
    """Return the yaw that turns odom's frame into the fixes' east-north-up, rad (CCW).

    REP-105's ``odom`` frame has an arbitrary heading (wheel odometry starts at
    yaw 0), so odom's velocity, integrated over each interval between fixes,
    is turned onto the fixes' displacement over it: the least-squares angle
    ``atan2(sum of cross products, sum of dot products)``. The fixes' noise
    is independent of odom's velocity and enters both sums unbiased.
    """
    mid = 0.5 * (fix_t[1:] + fix_t[:-1])
    dt = np.diff(fix_t)
    step = np.stack([np.interp(mid, odom_t, odom_vel[:, k]) * dt for k in range(2)], axis=-1)
    moved = np.diff(fix_pos[:, :2], axis=0)
    cross = float(np.sum(step[:, 0] * moved[:, 1] - step[:, 1] * moved[:, 0]))
    dot = float(np.sum(step[:, 0] * moved[:, 0] + step[:, 1] * moved[:, 1]))
    return math.atan2(cross, dot) if (cross or dot) else 0.0


def _with_odom(ref: Reference, odom: Reference) -> Reference:
    """Take velocity and heading from odom, turned into the fixes' frame, at the fix stamps.

    Odom's frame is turned by :func:`odom_frame_yaw` (about zero for an odom
    already in east-north-up); its body-frame twist is taken as it is.
    """
    assert odom.vel is not None and odom.heading is not None  # an odom reference has both
    assert odom.vel_body is not None
    yaw = odom_frame_yaw(ref.t, ref.pos, odom.t, odom.vel)
    turned = odom.vel @ rot_z(yaw).T
    vel = np.stack([np.interp(ref.t, odom.t, turned[:, k]) for k in range(3)], axis=-1)
    body = np.stack([np.interp(ref.t, odom.t, odom.vel_body[:, k]) for k in range(3)], axis=-1)
    k = np.clip(np.searchsorted(odom.t, ref.t), 0, odom.t.size - 1)
    return Reference(**{**ref.__dict__, 'vel': vel, 'heading': (odom.heading[k] - yaw)
                        % (2.0 * math.pi), 'vel_body': body})


def outage_starts(imu_t: NDArray[np.float64], ref: Reference, outage_s: float,
                  every_s: float) -> NDArray[np.float64]:
    """Return the outage starts, s.

    Every ``every_s`` where the IMU and the reference cover the previous
    second and the whole outage, with no reference gap over 1 s.
    """
    first = max(imu_t[0], ref.t[0]) + LEVEL_S
    last = min(imu_t[-1], ref.t[-1]) - outage_s
    if last < first:
        return np.zeros(0)
    starts = np.arange(first, last + 1e-9, every_s)
    gaps = np.flatnonzero(np.diff(ref.t) > 1.0)
    keep = np.ones(starts.size, dtype=bool)
    for g in gaps:
        keep &= ~((starts - LEVEL_S < ref.t[g + 1]) & (starts + outage_s > ref.t[g]))
    return starts[keep]


def levelled_attitude(imu: ImuSeries, i0: int, ref: Reference,
                      mat_bi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``mat_lb`` at sample ``i0``: the IMU orientation's tilt, or levelled and carried.

    Levelling takes the mean specific force over the previous second minus the
    reference's mean acceleration over it (its velocity change, turned into
    the body's heading frame at mid-second), so that turns and speed changes
    are not read as tilt. That mean is the attitude at the window's centre,
    not at its end: the attitude is levelled there, with the reference heading
    there, and carried forward to ``i0`` with the gyros (the body rotation of
    the samples in between; earth rate over half a second is left out, 4 urad).
    """
    t0 = float(imu.t[i0])
    if imu.has_quaternion[i0]:
        # the IMU's own filter levels it, but its yaw is often magnetic or from where it
        # started: the tilt is kept and the heading is the reference's
        tilt = level_tilt(mat_from_quaternion(*imu.quaternion[i0]) @ mat_bi.T)
        return mat_lb_from_heading(ref.heading_at(t0)) @ tilt
    n = max(int(round(LEVEL_S * imu.rate_hz)), 1)
    first = max(i0 - n, 0)
    mid = (first + i0) // 2
    t_mid = float(imu.t[mid])
    span = float(imu.t[i0] - imu.t[first]) or 1.0
    accel_l = (ref.velocity(t0) - ref.velocity(float(imu.t[first]))) / span
    yaw = 0.5 * math.pi - ref.heading_at(t_mid)
    c, s = math.cos(yaw), math.sin(yaw)
    accel_h = np.array([c * accel_l[0] + s * accel_l[1], -s * accel_l[0] + c * accel_l[1],
                        accel_l[2]])
    f = mat_bi @ imu.force[first:i0].mean(axis=0) - accel_h
    roll = math.atan2(f[1], f[2])
    pitch = math.atan2(-f[0], math.hypot(f[1], f[2]))
    mat_lb = mat_from_rpy(roll, pitch, yaw)
    dt = np.diff(imu.t[mid:i0 + 1])
    for rv in (imu.omega[mid:i0] @ mat_bi.T) * dt[:, None]:
        mat_lb = mat_lb @ rotvec_to_mat(rv)
    return mat_lb


@dataclass(frozen=True, kw_only=True)
class OutageRun:
    """Actual and predicted errors of every outage.

    Attributes
    ----------
    starts : ndarray, shape (R,)
        Outage starts, s after the first IMU sample.
    seconds : ndarray, shape (S,)
        Outage times 1 .. S, s.
    error_en : ndarray, shape (R, S, 2)
        Navigator minus reference (east, north), m.
    cov_pred : ndarray, shape (R, S, 2, 2)
        The budget's horizontal covariance, m^2.
    cov_ref : ndarray, shape (R, S, 2, 2)
        The reference's covariance at the same times, m^2.
    start_mode : str
        How the outages started: ``'filter'`` or ``'reference'``.
    """

    starts: NDArray[np.float64]
    seconds: NDArray[np.float64]
    error_en: NDArray[np.float64]
    cov_pred: NDArray[np.float64]
    cov_ref: NDArray[np.float64]
    start_mode: str = 'reference'


def reference_state(imu: ImuSeries, ref: Reference, starts: NDArray[np.float64],
                    mat_bi: NDArray[np.float64]) -> NavState:
    """Return the navigator's state at each outage start as the reference gives it.

    Position from the reference, velocity from it (:meth:`Reference.velocity`),
    attitude from :func:`levelled_attitude`, no bias estimate: the
    ``--start reference`` harness.
    """
    i0 = np.searchsorted(imu.t, starts)
    t0 = imu.t[i0]
    pos0 = ref.at(t0)
    lat, lon = local_lat_lon_rad(pos0[:, 0], pos0[:, 1], ref.lat0_rad, ref.lon0_rad, ref.alt0_m)
    vel = np.stack([ref.velocity(float(t)) for t in t0])
    mat = np.stack([levelled_attitude(imu, int(i), ref, mat_bi) for i in i0])
    zero = np.zeros((i0.size, 3))
    return NavState(index=i0.astype(np.int64), lat=np.asarray(lat, float),
                    lon=np.asarray(lon, float), alt=ref.alt0_m + pos0[:, 2], vel=vel,
                    mat_lb=mat, accel_bias=zero, gyro_bias=zero)


def coast(imu: ImuSeries, ref: Reference, state: NavState, outage_s: float,
          mat_bi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the free-inertial horizontal error from ``state`` at each second, (R, S, 2).

    Every navigator is mechanised from its state (bias estimates subtracted
    from the IMU) with :func:`strapdown_step`, all at once, in steps of
    :data:`COAST_STEP_S` or less that divide the second: each step's
    increments are the samples' composed
    (:func:`~navprop_ros.evaluation.ins_filter.preintegrate`, coning and
    sculling within the step kept), as the filter mechanises. The earth
    terms of a step (gravity, Coriolis, the position) take the steps' median
    duration across the navigators (they differ only at a dropped or
    duplicate stamp).
    """
    per = int(round(imu.rate_hz))
    seconds = int(round(outage_s))
    sub = max(d for d in range(1, per + 1)
              if per % d == 0 and d <= max(COAST_STEP_S * imu.rate_hz, 1.0))
    steps = seconds * per // sub
    offsets = np.arange(steps + 1) * sub
    bounds = np.minimum(state.index[:, None] + offsets[None, :], imu.t.size - 1)
    dtheta, dv, duration = preintegrate_many(imu, bounds, mat_bi)
    lat, lon, alt, vel, mat = state.lat, state.lon, state.alt, state.vel, state.mat_lb
    errors = np.zeros((state.index.size, seconds, 2))
    for k in range(steps):
        dt = duration[:, k]
        lat, lon, alt, vel, mat = strapdown_step(
            lat, lon, alt, vel, mat, dtheta[:, k] - state.gyro_bias * dt[:, None],
            dv[:, k] - state.accel_bias * dt[:, None], float(np.median(dt)))
        if ((k + 1) * sub) % per == 0:
            j = (k + 1) * sub // per - 1
            en = local_east_north_m(lat - ref.lat0_rad, lon - ref.lon0_rad, ref.lat0_rad,
                                    ref.alt0_m)
            errors[:, j] = en - ref.at(imu.t[bounds[:, k + 1]])[:, :2]
    return errors


def mechanise(imu: ImuSeries, ref: Reference, starts: NDArray[np.float64], outage_s: float,
              mat_bi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the free-inertial horizontal error of each outage at each second, (R, S, 2).

    Started from the reference (:func:`reference_state`), coasted by :func:`coast`.
    """
    return coast(imu, ref, reference_state(imu, ref, starts, mat_bi), outage_s, mat_bi)


def filter_states(imu: ImuSeries, ref: Reference, params: dict[str, Any],
                  starts: list[NDArray[np.float64]], lengths: list[float]) -> list[NavState]:
    """Return the INS/GNSS filter's state at each outage start, one pass per outage length.

    Each pass withholds the measurements inside its own outages (after the
    start, up to its end), so the filter reconverges after each as a
    navigator does (:mod:`navprop_ros.evaluation.ins_filter`).
    """
    mat_bi = mounting_matrix(params)
    keep = ref.t <= imu.t[-1]
    index = np.searchsorted(imu.t, ref.t[keep]).astype(np.int64)
    var = np.maximum(ref.cov[keep, 0, 0], ref.cov[keep, 1, 1])
    meas = Measurements(index=index, pos=ref.pos[keep], pos_var=var,
                        vel=None if ref.vel_body is None else ref.vel_body[keep],
                        lat0=ref.lat0_rad, lon0=ref.lon0_rad, alt0=ref.alt0_m)
    t_first = max(imu.t[0], ref.t[0]) + LEVEL_S
    start = reference_state(imu, ref, np.array([t_first]), mat_bi)
    takes = [np.searchsorted(imu.t, s).astype(np.int64) for s in starts]
    t_meas = ref.t[keep]
    withheld = []
    for s, length in zip(starts, lengths):
        hold = np.zeros(t_meas.size, dtype=bool)
        for t0 in imu.t[np.searchsorted(imu.t, s)]:
            hold |= (t_meas > t0) & (t_meas <= t0 + length)
        withheld.append(hold)
    return run_filter(imu, meas, start, FilterTuning.from_params(params), mat_bi, takes,
                      withheld)


class TransitionPool:
    """One transition cache for the error models of every outage of a run.

    Overlapping outages step through the same kinematics: a full model joining
    the pool reuses the transitions the earlier outages computed
    (:meth:`~navprop_ros.core.models.full_model.FullModel.share_transitions`, only for
    the same configuration, triad and position), so the predictions are the
    same numbers at a fraction of the cost.
    """

    def __init__(self) -> None:
        self.donor: FullModel | None = None
        #: how many models joined the donor's cache
        self.shared = 0

    def join(self, model: object) -> None:
        """Share the pool's cache with ``model`` (a full model), or make it the donor."""
        if not isinstance(model, FullModel):
            return
        if self.donor is not None and model.share_transitions(self.donor):
            self.shared += 1
        else:
            self.donor = model


def start_outage_engine(params: dict[str, Any], imu: ImuSeries, ref: Reference,
                        start: float, *, pool: TransitionPool | None = None,
                        navigator: NDArray[np.float64] | None = None
                        ) -> tuple[BudgetEngine, int]:
    """Return an engine aligned at the outage start from the reference, and the IMU index.

    Heading and speed come from the reference, and a fix with the reference's own
    covariance sets the initial position error. The forecast (time_to_update) is
    not compared in an outage: a 1-s lookahead keeps it cheap. With a ``pool``
    the engine's error model shares the transitions of the pool's earlier
    outages.
    """
    quick = {**params, 'alert.lookahead_s': 1.0, 'alert.warn_before_s': 0.0}
    engine = tool_pipeline(quick).engine
    i0 = int(np.searchsorted(imu.t, start))
    t0 = float(imu.t[i0])
    engine.on_heading(t0, ref.heading_at(t0))
    engine.on_speed(t0, float(np.hypot(*ref.velocity(t0)[:2])))
    cov0 = np.zeros((3, 3))
    cov0[:2, :2] = ref.cov_at(np.array(t0))
    cov0[2, 2] = max(cov0[0, 0], cov0[1, 1])
    engine.on_fix(t0, cov0)
    if navigator is not None:
        model = engine.model
        if not isinstance(model, FullModel):
            raise ToolError('--start filter needs model: full (the report model cannot start '
                            "from a navigator's covariance); use --start reference")
        to_sensor = np.eye(15)
        to_sensor[9:12, 9:12] = to_sensor[12:15, 12:15] = model.mat_bs.T
        model.start_from_navigator(to_sensor @ navigator @ to_sensor.T)
    if pool is not None:
        pool.join(engine.model)
    return engine, i0


def predict(params: dict[str, Any], imu: ImuSeries, ref: Reference, start: float,
            outage_s: float, *, pool: TransitionPool | None = None,
            navigator: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Return the budget's horizontal covariance at each second of one outage, (S, 2, 2).

    ``navigator``: the filter's covariance to start from (:func:`start_outage_engine`).
    """
    engine, i0 = start_outage_engine(params, imu, ref, start, pool=pool, navigator=navigator)
    seconds = int(round(outage_s))
    per = int(round(imu.rate_hz))
    out = np.zeros((seconds, 2, 2))
    quat = imu.quaternion if imu.has_quaternion[i0] else None
    got = 0
    chunk = max(per // 5, 1)
    for a in range(i0 + 1, i0 + seconds * per + 2, chunk):
        b = min(a + chunk, i0 + seconds * per + 2)
        fed = engine.on_imu_batch(imu.t[a:b], omega=imu.omega[a:b], force=imu.force[a:b],
                                  quaternion=None if quat is None else quat[a:b])
        tb = float(imu.t[b - 1])
        snaps = list(fed.snapshots) + list(engine.on_heading(tb, ref.heading_at(tb)).snapshots)
        snaps += engine.on_speed(tb, float(np.hypot(*ref.velocity(tb)[:2]))).snapshots
        for snap in snaps:
            if got < seconds:
                out[got] = snap.cov_pos[:2, :2]
                got += 1
    if got < seconds:
        raise ToolError(f'the budget gave {got} of {seconds} outputs in the outage at '
                        f'{start:.1f} s')
    return out


def run_outages(imu: ImuSeries, ref: Reference, params: dict[str, Any], *, outage_s: float,
                every_s: float, start: str = 'reference') -> OutageRun:
    """Run every outage of one length: the navigator's error and the budget's covariance."""
    return run_study(imu, ref, params, lengths=[outage_s], every_s=[every_s], start=start)[0]


def _starts(imu: ImuSeries, ref: Reference, outage_s: float, every_s: float,
            settle_s: float) -> NDArray[np.float64]:
    starts = outage_starts(imu.t, ref, outage_s, every_s)
    first = max(imu.t[0], ref.t[0]) + LEVEL_S + settle_s
    starts = np.asarray(starts[starts >= first - 1e-9], dtype=np.float64)
    if starts.size == 0:
        settle = f', {settle_s:g} s for the filter to converge' if settle_s else ''
        raise NoWindowError(
            f'no outage window fits: {outage_s:g} s outages need the reference ({ref.topic}: '
            f'{ref.t[0]:.1f}-{ref.t[-1]:.1f} s) and the IMU ({imu.t[0]:.1f}-{imu.t[-1]:.1f} '
            f's) over {LEVEL_S:g} s before{settle} and the whole outage, without reference '
            f'gaps')
    return starts


def check_spacing(lengths: list[float], every_s: float | None, reconverge_s: float,
                  start: str) -> list[float]:
    """Return the start spacing of each outage length; refuse overlapping outages.

    The default spacing is the length plus ``reconverge_s``. Outages never
    overlap (each is one unit of the statistics), and from the filter each
    is followed by ``reconverge_s`` of measurements before the next.

    Raises
    ------
    ToolError
        A length under 1 s or not finite, a spacing that overlaps, or a
        negative ``reconverge_s``.
    """
    if not (math.isfinite(reconverge_s) and reconverge_s >= 0.0):
        raise ToolError(f'--reconverge {reconverge_s:g}: expected a finite value >= 0 s')
    out = []
    for length in lengths:
        if not (math.isfinite(length) and length >= 1.0):
            raise ToolError(f'--outage {length:g}: expected a finite length >= 1 s')
        least = length + (reconverge_s if start == 'filter' else 0.0)
        every = least if every_s is None else every_s
        if not (math.isfinite(every) and every >= least - 1e-9):
            why = f' plus --reconverge {reconverge_s:g} s' if start == 'filter' else ''
            raise ToolError(f'--every {every:g}: {length:g}-s outages would overlap (or leave '
                            f'the filter no time to reconverge): at least the outage{why}, '
                            f'{least:g} s')
        out.append(every)
    return out


def run_study(imu: ImuSeries, ref: Reference, params: dict[str, Any], *, lengths: list[float],
              every_s: list[float], start: str = 'filter',
              settle_s: float = 0.0) -> list[OutageRun]:
    """Run the outages of every length from one start mode; one :class:`OutageRun` each.

    ``start``: ``'filter'`` (the INS/GNSS filter's state and covariance at
    each start, :func:`filter_states`) or ``'reference'``
    (:func:`reference_state`, the budget from an alignment). The first
    outage starts ``settle_s`` after the filter would start (the same
    starts for both modes with the same ``settle_s``).
    """
    if start not in START_MODES:
        raise ToolError(f'--start {start!r}: expected one of {", ".join(START_MODES)}')
    if start == 'filter' and params['model'] != 'full':
        raise ToolError(f"--start filter needs model: full (the {params['model']} model cannot "
                        "start from a navigator's covariance); use --start reference")
    starts_all = [_starts(imu, ref, length, every, settle_s)
                  for length, every in zip(lengths, every_s)]
    mat_bi = mounting_matrix(params)
    if start == 'filter':
        states = filter_states(imu, ref, params, starts_all, lengths)
    else:
        states = [reference_state(imu, ref, s, mat_bi) for s in starts_all]
    runs = []
    for length, starts, state in zip(lengths, starts_all, states):
        errors = coast(imu, ref, state, length, mat_bi)
        pool = TransitionPool()
        cov_pred = np.stack([predict(params, imu, ref, float(s), length, pool=pool,
                                     navigator=None if state.cov is None else state.cov[r])
                             for r, s in enumerate(starts)])
        seconds = np.arange(1, int(round(length)) + 1, dtype=float)
        cov_ref = np.stack([ref.cov_at(imu.t[i] + seconds) for i in state.index])
        runs.append(OutageRun(starts=starts - imu.t[0], seconds=seconds, error_en=errors,
                              cov_pred=cov_pred, cov_ref=cov_ref, start_mode=start))
    return runs


@dataclass(frozen=True, kw_only=True)
class Summary:
    """Containment and NEES per outage time.

    Attributes
    ----------
    radius, ref_radius, error, nees : ndarray, shape (R, S)
    inside : ndarray of bool, shape (R, S)
    probability : float
    """

    radius: NDArray[np.float64]
    ref_radius: NDArray[np.float64]
    error: NDArray[np.float64]
    nees: NDArray[np.float64]
    inside: NDArray[np.bool_]
    probability: float


def summarise(run: OutageRun, probability: float) -> Summary:
    """Compare every actual error with the predicted radius (reference covariance added)."""
    total = run.cov_pred + run.cov_ref
    stats = error_statistics(run.error_en, total, probability)
    ref_radius = np.array([horizontal_radius(c, probability) if np.any(c) else 0.0
                           for c in run.cov_ref.reshape(-1, 2, 2)]).reshape(total.shape[:2])
    return Summary(radius=stats.radius_m, ref_radius=ref_radius, error=stats.error_m,
                   nees=stats.nees, inside=stats.inside, probability=probability)


def write_csv(path: Path, run: OutageRun | list[OutageRun],
              summary: Summary | list[Summary]) -> None:
    """Write ``outages.csv``, one row per outage length, outage and second."""
    runs = run if isinstance(run, list) else [run]
    summaries = summary if isinstance(summary, list) else [summary]
    lines = ['length_s,start_s,outage_s,error_east_m,error_north_m,error_m,radius_m,'
             'reference_radius_m,nees']
    for one, summ in zip(runs, summaries):
        length = f'{one.seconds[-1]:.0f}'
        for r, start in enumerate(one.starts):
            for s, sec in enumerate(one.seconds):
                e = one.error_en[r, s]
                lines.append(f'{length},{start:.3f},{sec:.0f},{e[0]:.4f},{e[1]:.4f},'
                             f'{summ.error[r, s]:.4f},{summ.radius[r, s]:.4f},'
                             f'{summ.ref_radius[r, s]:.4f},{summ.nees[r, s]:.4f}')
    write_output(path, '\n'.join(lines) + '\n')


def summary_text(run: OutageRun, summary: Summary, *, source: str, reference: str) -> str:
    """Return the summary: containment and mean NEES per outage time."""
    p = summary.probability
    lines = [f'{source}: {run.starts.size} outages of {run.seconds[-1]:.0f} s against {reference}',
             f'{"outage_s":>8} {"contained":>10} {"mean_nees":>10} {"mean_error_m":>13} '
             f'{"mean_radius_m":>14} {"reference_share":>16}']
    for s, sec in enumerate(run.seconds):
        share = float(np.mean(summary.ref_radius[:, s] / summary.radius[:, s]))
        lines.append(f'{sec:>8.0f} {summary.inside[:, s].mean():>10.3f} '
                     f'{summary.nees[:, s].mean():>10.3f} {summary.error[:, s].mean():>13.3f} '
                     f'{summary.radius[:, s].mean():>14.3f} {share:>16.3f}')
    lines.append(f'containment at {p:g} over all outage times: {summary.inside.mean():.3f} '
                 f'({int(summary.inside.sum())} of {summary.inside.size}); at the end: '
                 f'{summary.inside[:, -1].mean():.3f}; mean NEES {summary.nees.mean():.3f} '
                 f'(2 expected)')
    end = float(np.mean(summary.ref_radius[:, -1] / summary.radius[:, -1]))
    first = float(np.mean(summary.ref_radius[:, 0] / summary.radius[:, 0]))
    lines.append(f'the reference covariance is {end:.1%} of the radius at the end of the '
                 f'outage ({first:.1%} after 1 s)')
    return '\n'.join(lines) + '\n'


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Return the Clopper-Pearson interval of a proportion ``k`` of ``n`` (exact, two-sided)."""
    from scipy.stats import beta  # type: ignore[import-untyped]
    alpha = 1.0 - level
    low = 0.0 if k == 0 else float(beta.ppf(0.5 * alpha, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1.0 - 0.5 * alpha, k + 1, n - k))
    return low, high


def nees_interval(n: int, dof: int = 2, level: float = 0.95) -> tuple[float, float]:
    """Return where the mean of ``n`` consistent NEES values (``dof`` each) falls with ``level``.

    ``n`` times the mean is chi-square with ``n dof`` degrees of freedom.
    """
    from scipy.stats import chi2
    alpha = 1.0 - level
    return (float(chi2.ppf(0.5 * alpha, n * dof)) / n,
            float(chi2.ppf(1.0 - 0.5 * alpha, n * dof)) / n)


@dataclass(frozen=True, kw_only=True)
class FixedTime:
    """One row of the study: the outages of one length at one outage time, each one unit.

    Attributes
    ----------
    start_mode : str
    length_s, at_s : float
        Outage length and the outage time of the row, s.
    outages, contained : int
        Outages, and how many had the error inside the radius at ``at_s``.
    interval : tuple of float
        Clopper-Pearson 95 % interval of the containment.
    mean_nees : float
    nees_interval : tuple of float
        Where a consistent mean NEES falls (95 %, chi-square).
    drift_rms_m, mean_radius_m : float
    """

    start_mode: str
    length_s: float
    at_s: float
    outages: int
    contained: int
    interval: tuple[float, float]
    mean_nees: float
    nees_interval: tuple[float, float]
    drift_rms_m: float
    mean_radius_m: float


def fixed_times(run: OutageRun, summary: Summary) -> list[FixedTime]:
    """Return the rows at :data:`FIXED_TIMES_S` the outages reach (else at their end)."""
    length = float(run.seconds[-1])
    times = [t for t in FIXED_TIMES_S if t <= length + 1e-9] or [length]
    rows = []
    n = int(run.starts.size)
    for t in times:
        s = int(round(t)) - 1
        k = int(summary.inside[:, s].sum())
        rows.append(FixedTime(
            start_mode=run.start_mode, length_s=length, at_s=t, outages=n, contained=k,
            interval=clopper_pearson(k, n), mean_nees=float(summary.nees[:, s].mean()),
            nees_interval=nees_interval(n),
            drift_rms_m=float(np.sqrt(np.mean(summary.error[:, s] ** 2))),
            mean_radius_m=float(summary.radius[:, s].mean())))
    return rows


def fixed_time_text(rows: list[FixedTime], probability: float) -> str:
    """Return the table of :func:`fixed_times` rows (containment at ``probability``)."""
    lines = [f'containment at {probability:g} at fixed outage times, each outage one unit '
             f'(Clopper-Pearson 95 % interval); mean NEES (2 expected) with where a '
             f'consistent one falls (chi-square 95 %)',
             f'{"start":<9} {"length_s":>8} {"at_s":>5} {"outages":>7} {"contained":>9} '
             f'{"interval":>15} {"mean_nees":>9} {"consistent_nees":>15} {"drift_rms_m":>11} '
             f'{"mean_radius_m":>13}']
    for r in rows:
        lines.append(f'{r.start_mode:<9} {r.length_s:>8.0f} {r.at_s:>5.0f} {r.outages:>7d} '
                     f'{r.contained / r.outages:>9.3f} '
                     f'{f"[{r.interval[0]:.3f}, {r.interval[1]:.3f}]":>15} '
                     f'{r.mean_nees:>9.2f} '
                     f'{f"[{r.nees_interval[0]:.2f}, {r.nees_interval[1]:.2f}]":>15} '
                     f'{r.drift_rms_m:>11.2f} {r.mean_radius_m:>13.2f}')
    return '\n'.join(lines) + '\n'


def plot(path: Path, run: OutageRun, summary: Summary, title: str) -> None:
    """Write ``outages.png``: the drift cone (actual errors, predicted radius)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8, 5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    sec = np.concatenate([[0.0], run.seconds])
    for r in range(run.starts.size):
        ax.plot(sec, np.concatenate([[0.0], summary.error[r]]), color='tab:blue', lw=0.6,
                alpha=0.35)
    median = np.concatenate([[0.0], np.median(summary.radius, axis=0)])
    low = np.concatenate([[0.0], summary.radius.min(axis=0)])
    high = np.concatenate([[0.0], summary.radius.max(axis=0)])
    ax.fill_between(sec, low, high, color='tab:red', alpha=0.15, label='predicted radius, range')
    ax.plot(sec, median, color='tab:red', lw=2.0,
            label=f'predicted {summary.probability:.0%} radius (median)')
    ax.plot([], [], color='tab:blue', lw=1.0,
            label=f'actual error, {run.starts.size} outages: {summary.inside.mean():.1%} '
                  f'contained')
    ax.set_xlabel('time since outage start, s')
    ax.set_ylabel('horizontal error, m')
    ax.set_title(title, fontsize=10)
    ax.set_ylim(0.0, max(float(summary.error.max()), float(high.max())) * 1.1)
    ax.grid(alpha=0.3)
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def load_run(bags: list[Path], remaps: dict[str, str], params: dict[str, Any], *,
             reference: str | None, progress: bool = False) -> tuple[ImuSeries, Reference]:
    """Read the IMU and the reference of one bag (several bags: not supported)."""
    if len(bags) != 1:
        raise ToolError(f'{len(bags)} bags given: navprop-outages takes one recording')
    topics = role_topics(('imu', 'fix', 'odom'), remaps)
    with Bag(bags[0]) as bag:
        check_roles(bag, topics, remapped=set(remaps) & set(topics),
                    expected={'imu': 'sensor_msgs/msg/Imu', 'fix': 'sensor_msgs/msg/NavSatFix',
                              'odom': 'nav_msgs/msg/Odometry'})
        ref, _ = read_reference(bag, topics, reference, params['position.latitude_deg'])
        pieces = imu_from_bag(bag, topics['imu'], progress=progress)
    return series_from_pieces(pieces, topics['imu']), ref
