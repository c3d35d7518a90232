# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The GNSS-outage test of a free-inertial navigator against the budget (``navprop-outages``).

For each outage start (every ``--every`` s where the reference covers the
whole outage and the second before it) a free-inertial navigator is
initialised from the reference: position from it; velocity from ``odom``'s
twist (rotated by ``odom``'s orientation) or by differencing the reference;
attitude from the IMU orientation when present, otherwise levelled from the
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
from navprop_ros.core.frames.rotations import heading_from_mat_lb, mat_from_quaternion, mat_from_rpy
from navprop_ros.core.statistics.consistency import error_statistics
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.truth.strapdown import strapdown_step
from navprop_ros.pipeline.build import tool_pipeline
from navprop_ros.pipeline.params import mounting_matrix
from navprop_ros.bags.bagio import Bag, check_roles, role_topics
from navprop_ros.errors import NoReferenceError, ToolError
from navprop_ros.bags.imu_read import ImuSeries, imu_from_bag, series_from_pieces
from navprop_ros.bags.output_dirs import save_figure, write_output

__all__ = ['Reference', 'OutageRun', 'Summary', 'read_reference', 'run_outages', 'outage_starts',
           'mechanise', 'predict', 'start_outage_engine', 'summarise', 'write_csv',
           'summary_text', 'plot', 'load_run', 'NoWindowError', 'TransitionPool', 'LEVEL_S']

#: the IMU and the reference must cover this long before an outage (levelling), s
LEVEL_S = 1.0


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
    t, pos, cov, vel, heading = [], [], [], [], []
    for m in msgs:
        q = m.pose.pose.orientation
        mat_lb = mat_from_quaternion(q.x, q.y, q.z, q.w)
        p, tw, c = m.pose.pose.position, m.twist.twist.linear, m.pose.covariance
        t.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        pos.append((p.x, p.y, p.z))
        cov.append(((c[0], c[1]), (c[6], c[7])))
        vel.append(mat_lb @ np.array([tw.x, tw.y, tw.z]))
        heading.append(heading_from_mat_lb(mat_lb))
    return Reference(t=np.array(t), pos=np.array(pos, dtype=float), cov=np.array(cov, float),
                     vel=np.array(vel), heading=np.array(heading), lat0_rad=math.radians(lat0_deg),
                     lon0_rad=0.0, alt0_m=0.0, kind='odom', topic=topic)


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


def _with_odom(ref: Reference, odom: Reference) -> Reference:
    """Take velocity and heading from odom, resampled at the reference stamps."""
    assert odom.vel is not None and odom.heading is not None  # an odom reference has both
    vel = np.stack([np.interp(ref.t, odom.t, odom.vel[:, k]) for k in range(3)], axis=-1)
    k = np.clip(np.searchsorted(odom.t, ref.t), 0, odom.t.size - 1)
    return Reference(**{**ref.__dict__, 'vel': vel, 'heading': odom.heading[k]})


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


def _initial_attitude(imu: ImuSeries, i0: int, ref: Reference,
                      mat_bi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``mat_lb`` at sample ``i0``: the IMU orientation, or levelled.

    Levelling takes the mean specific force over the previous second minus the
    reference's mean acceleration over it (its velocity change, turned into
    the body's heading frame at mid-second), so that turns and speed changes
    are not read as tilt; heading from the reference.
    """
    t0 = float(imu.t[i0])
    heading = ref.heading_at(t0)
    if imu.has_quaternion[i0]:
        mat_lb: NDArray[np.float64] = mat_from_quaternion(*imu.quaternion[i0]) @ mat_bi.T
        return mat_lb
    n = max(int(round(LEVEL_S * imu.rate_hz)), 1)
    first = max(i0 - n, 0)
    span = float(imu.t[i0] - imu.t[first]) or 1.0
    accel_l = (ref.velocity(t0) - ref.velocity(float(imu.t[first]))) / span
    yaw = 0.5 * math.pi - ref.heading_at(0.5 * (t0 + float(imu.t[first])))
    c, s = math.cos(yaw), math.sin(yaw)
    accel_h = np.array([c * accel_l[0] + s * accel_l[1], -s * accel_l[0] + c * accel_l[1],
                        accel_l[2]])
    f = mat_bi @ imu.force[first:i0].mean(axis=0) - accel_h
    roll = math.atan2(f[1], f[2])
    pitch = math.atan2(-f[0], math.hypot(f[1], f[2]))
    return mat_from_rpy(roll, pitch, 0.5 * math.pi - heading)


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
    """

    starts: NDArray[np.float64]
    seconds: NDArray[np.float64]
    error_en: NDArray[np.float64]
    cov_pred: NDArray[np.float64]
    cov_ref: NDArray[np.float64]


def mechanise(imu: ImuSeries, ref: Reference, starts: NDArray[np.float64], outage_s: float,
              mat_bi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the free-inertial horizontal error of each outage at each second, (R, S, 2)."""
    rate = imu.rate_hz
    dt = 1.0 / rate
    i0 = np.searchsorted(imu.t, starts)
    per = int(round(rate))
    seconds = int(round(outage_s))
    r_count = starts.size
    t0 = imu.t[i0]
    pos0 = ref.at(t0)
    lat, lon = local_lat_lon_rad(pos0[:, 0], pos0[:, 1], ref.lat0_rad, ref.lon0_rad, ref.alt0_m)
    alt = ref.alt0_m + pos0[:, 2]
    vel = np.stack([ref.velocity(float(t)) for t in t0])
    mat = np.stack([_initial_attitude(imu, int(i), ref, mat_bi) for i in i0])
    omega_b = imu.omega @ mat_bi.T
    force_b = imu.force @ mat_bi.T
    errors = np.zeros((r_count, seconds, 2))
    for k in range(seconds * per):
        idx = i0 + k
        lat, lon, alt, vel, mat = strapdown_step(lat, lon, alt, vel, mat, omega_b[idx] * dt,
                                                 force_b[idx] * dt, dt)
        if (k + 1) % per == 0:
            j = (k + 1) // per - 1
            en = local_east_north_m(lat - ref.lat0_rad, lon - ref.lon0_rad, ref.lat0_rad,
                                    ref.alt0_m)
            errors[:, j] = en - ref.at(imu.t[idx + 1])[:, :2]
    return errors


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
                        start: float, *, pool: TransitionPool | None = None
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
    if pool is not None:
        pool.join(engine.model)
    return engine, i0


def predict(params: dict[str, Any], imu: ImuSeries, ref: Reference, start: float,
            outage_s: float, *, pool: TransitionPool | None = None) -> NDArray[np.float64]:
    """Return the budget's horizontal covariance at each second of one outage, (S, 2, 2)."""
    engine, i0 = start_outage_engine(params, imu, ref, start, pool=pool)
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
                every_s: float) -> OutageRun:
    """Run every outage: the navigator's error and the budget's covariance."""
    starts = outage_starts(imu.t, ref, outage_s, every_s)
    if starts.size == 0:
        raise NoWindowError(
            f'no outage window fits: {outage_s:g} s outages need the reference ({ref.topic}: '
            f'{ref.t[0]:.1f}-{ref.t[-1]:.1f} s) and the IMU ({imu.t[0]:.1f}-{imu.t[-1]:.1f} '
            f's) over {LEVEL_S:g} s before and the whole outage, without reference gaps')
    mat_bi = mounting_matrix(params)
    errors = mechanise(imu, ref, starts, outage_s, mat_bi)
    pool = TransitionPool()
    cov_pred = np.stack([predict(params, imu, ref, float(s), outage_s, pool=pool)
                         for s in starts])
    seconds = np.arange(1, int(round(outage_s)) + 1, dtype=float)
    i0 = np.searchsorted(imu.t, starts)
    cov_ref = np.stack([ref.cov_at(imu.t[i] + seconds) for i in i0])
    return OutageRun(starts=starts - imu.t[0], seconds=seconds, error_en=errors,
                     cov_pred=cov_pred, cov_ref=cov_ref)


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


def write_csv(path: Path, run: OutageRun, summary: Summary) -> None:
    """Write ``outages.csv``, one row per outage and second."""
    lines = ['start_s,outage_s,error_east_m,error_north_m,error_m,radius_m,reference_radius_m,'
             'nees']
    for r, start in enumerate(run.starts):
        for s, sec in enumerate(run.seconds):
            e = run.error_en[r, s]
            lines.append(f'{start:.3f},{sec:.0f},{e[0]:.4f},{e[1]:.4f},{summary.error[r, s]:.4f},'
                         f'{summary.radius[r, s]:.4f},{summary.ref_radius[r, s]:.4f},'
                         f'{summary.nees[r, s]:.4f}')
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
