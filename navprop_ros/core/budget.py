"""The budget engine: inputs in, position-error budget and alerts out.

One engine serves the live node and the bag replay, so both give the same
numbers from the same inputs. Inputs are samples with a time stamp (s); the
engine validates them, holds them, and propagates its error model on a fixed
time grid that starts at alignment (the first heading): ``substeps`` exact
steps per publish period, each holding the latest inputs (zero-order hold).
At every publish tick it returns a :class:`Snapshot`.

Input rules (each rejection is counted under ``<input>.<reason>``):

- a non-finite value or stamp: ``non_finite``;
- a stamp older than or equal to the input's previous one: ``time_backwards``
  or ``time_repeat``;
- a negative speed or one above ``speed_max_mps``: ``speed_out_of_range``;
- a heading outside [0, 2 pi) is wrapped (counted as ``heading_wrapped``);
- a stamp behind the engine's clock (another topic ran ahead) is applied now
  and counted as ``late``.

Without speed for ``speed_hold_s`` the engine assumes ``speed_max_mps``
(conservative) and flags ``speed_assumed_max`` rather than assuming zero.
"""

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.calibration import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.model import ErrorModel, Kinematics
from navprop_ros.core.probability import check_probability, horizontal_radii, \
    horizontal_radius
from navprop_ros.core.report_propagator import ReportModel
from navprop_ros.core.sources import REPORT_TEST_VALUES, SourceCoefficients, group_of
from navprop_ros.core.triad import heading_from_mat_lb, mat_from_quaternion, \
    mat_lb_from_heading, rot_z

__all__ = ['AlertConfig', 'EngineConfig', 'Snapshot', 'BudgetEngine', 'forecast_horizons',
           'QUATERNION_TOLERANCE', 'Interleaved']

#: a quaternion whose norm differs from 1 by more than this is rejected
QUATERNION_TOLERANCE = 1e-2


@dataclass(frozen=True, kw_only=True)
class AlertConfig:
    """When to say *update needed*.

    Attributes
    ----------
    threshold_m : float
        Horizontal error at ``probability`` that needs an update, m (> 0).
    probability : float
        Probability of the horizontal radius, in (0, 1).
    lookahead_s : float
        Forecast horizon, s; beyond it the forecast is +inf.
    warn_before_s : float
        Alert when the forecast falls below this, s.
    use_envelope : bool
        Alert on the Schuler envelope bound instead of the current radius.
    hysteresis : float
        After a fix, the alert clears only below ``(1 - hysteresis)`` of the
        threshold and above ``(1 + hysteresis)`` of ``warn_before_s``.
    """

    threshold_m: float = 1852.0
    probability: float = 0.95
    lookahead_s: float = 7200.0
    warn_before_s: float = 600.0
    use_envelope: bool = True
    hysteresis: float = 0.05

    def __post_init__(self) -> None:
        if not self.threshold_m > 0 or not math.isfinite(self.threshold_m):
            raise ConfigError(f'alert.threshold_m: {self.threshold_m} must be positive')
        check_probability(self.probability, name='alert.probability')
        if not self.lookahead_s > 0:
            raise ConfigError(f'alert.lookahead_s: {self.lookahead_s} must be positive')
        if not 0 <= self.warn_before_s <= self.lookahead_s:
            raise ConfigError(f'alert.warn_before_s: {self.warn_before_s} must lie in '
                              f'[0, alert.lookahead_s = {self.lookahead_s}]')
        if not 0 <= self.hysteresis < 1:
            raise ConfigError(f'alert.hysteresis: {self.hysteresis} must lie in [0, 1)')


#: on_imu_batch's rejection codes
_REASONS = {1: 'non_finite', 2: 'non_unit_quaternion', 3: 'time_repeat', 4: 'time_backwards'}

#: a fix variance beyond this (a 1e6 m sigma) is not a position update
_MAX_FIX_VARIANCE_M2 = 1e12

ModelFactory = Callable[[Kinematics], ErrorModel]
#: an input taken inside an IMU batch (:meth:`BudgetEngine.on_imu_batch`)
Interleaved = Callable[[], list]


@dataclass(frozen=True, kw_only=True)
class EngineConfig:
    """Everything the engine needs, SI units.

    Attributes
    ----------
    coefficients : SourceCoefficients
        The report's sources (used by ``model='report'``).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body (FLU).
    model_factory : callable or None
        ``factory(kin) -> ErrorModel``; None builds the report model.
    alert : AlertConfig
        Alert settings.
    publish_rate_hz : float
        Snapshots per second of input time.
    substeps : int
        Propagation steps per publish period.
    fix_default_sigma_m : float
        1-sigma per axis of a fix (or reset) without covariance, m.
    max_dt_s : float
        A gap in the inputs longer than this is flagged ``time_jump``.
    speed_hold_s : float
        Keep the last speed this long, then assume ``speed_max_mps``.
    speed_max_mps : float
        Largest plausible speed, m/s; also the conservative fallback.
    mat_bi : ndarray, shape (3, 3)
        IMU frame to body frame (the mounting).
    heading_from_imu : bool
        Take the heading from the IMU orientation (``heading.source: imu``).
    """

    coefficients: SourceCoefficients = REPORT_TEST_VALUES
    mat_bs: NDArray[np.float64] = field(default_factory=simplex_triad)
    model_factory: ModelFactory | None = None
    alert: AlertConfig = field(default_factory=AlertConfig)
    publish_rate_hz: float = 1.0
    substeps: int = 10
    fix_default_sigma_m: float = 5.0
    max_dt_s: float = 1.0
    speed_hold_s: float = 2.0
    speed_max_mps: float = 100.0
    mat_bi: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    heading_from_imu: bool = False

    def __post_init__(self) -> None:
        if not 0 < self.publish_rate_hz <= 1000:
            raise ConfigError(f'publish_rate_hz: {self.publish_rate_hz} must lie in (0, 1000]')
        if not 1 <= int(self.substeps) <= 1000:
            raise ConfigError(f'substeps: {self.substeps} must lie in [1, 1000]')
        for name in ('fix_default_sigma_m', 'max_dt_s', 'speed_max_mps'):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise ConfigError(f'{name}: {value} must be positive and finite')
        if not self.speed_hold_s >= 0:
            raise ConfigError(f'speed_hold_s: {self.speed_hold_s} must not be negative')

    @property
    def step_s(self) -> float:
        """Propagation step, s."""
        return 1.0 / (self.publish_rate_hz * self.substeps)

    def make_model(self, kin: Kinematics) -> ErrorModel:
        """Build the error model at alignment."""
        if self.model_factory is not None:
            return self.model_factory(kin)
        return ReportModel(self.coefficients, self.mat_bs, kin)


@dataclass(frozen=True)
class Snapshot:
    """The budget at one publish tick.

    Attributes
    ----------
    stamp_s : float
        Input time of the tick, s.
    elapsed_s : float
        Time since the last alignment, fix or reset, s.
    cov_pos : ndarray, shape (3, 3)
        Position-error covariance, ENU, m^2.
    cov_att : ndarray, shape (3, 3)
        Attitude-error covariance about E, N, U, rad^2.
    radius_m : float
        Horizontal radius at the alert probability, m.
    bound_m : float
        The Schuler envelope bound at the same probability, m.
    time_to_update_s : float
        Forecast time until the alert quantity reaches the threshold, s
        (0 once exceeded, +inf beyond the lookahead).
    update_needed : bool
        The latched alert.
    terms : dict of str to float
        Each term's 1-sigma horizontal contribution ``sqrt(trace)``, m.
    heading_rad, speed_mps : float
        Kinematics used for the step that ended here.
    flags : tuple of str
        Conditions such as ``speed_assumed_max`` or ``time_jump``.
    """

    stamp_s: float
    elapsed_s: float
    cov_pos: NDArray[np.float64]
    cov_att: NDArray[np.float64]
    radius_m: float
    bound_m: float
    time_to_update_s: float
    update_needed: bool
    terms: dict[str, float]
    heading_rad: float
    speed_mps: float
    flags: tuple[str, ...] = ()

    @property
    def groups(self) -> dict[str, float]:
        """Per source group 1-sigma contribution (root of summed variances), m."""
        out: dict[str, float] = {}
        for name, value in self.terms.items():
            group = group_of(name)
            out[group] = out.get(group, 0.0) + value ** 2
        return {k: math.sqrt(v) for k, v in out.items()}


def forecast_horizons(lookahead_s: float) -> tuple[float, ...]:
    """Return the forecast's sample times: 5 s to 10 min, then 60 s steps."""
    fine = np.arange(5.0, min(600.0, lookahead_s) + 1e-9, 5.0)
    coarse = np.arange(660.0, lookahead_s + 1e-9, 60.0)
    out = np.concatenate([fine, coarse])
    if out.size == 0 or out[-1] < lookahead_s:
        out = np.append(out, lookahead_s)
    return tuple(float(x) for x in out)


class BudgetEngine:
    """Validate inputs, propagate the model on a grid and emit snapshots.

    Parameters
    ----------
    config : EngineConfig
        Settings, SI.
    """

    def __init__(self, config: EngineConfig) -> None:
        self.config = config
        self.counters: Counter[str] = Counter()
        self.last_rejection: tuple[str, str, str] | None = None
        self._last_stamp: dict[str, float] = {}
        self._heading: float | None = None
        self._speed: float | None = None
        self._speed_t: float | None = None
        # the latest IMU sample, raw (IMU frame); matrices are built only at grid steps
        self._imu_q: tuple[float, float, float, float] | None = None
        self._imu_w: tuple[float, float, float] | None = None
        self._imu_f: tuple[float, float, float] | None = None
        self._imu_dirty = False
        self._tilt = np.eye(3)
        self._omega = np.zeros(3)
        self._force = np.array([0.0, 0.0, 9.80665])
        self._temperature: float | None = None
        self._horizons = forecast_horizons(config.alert.lookahead_s)
        # build the radius table now (tens of ms, once per process and probability),
        # not inside the first published tick
        horizontal_radius(np.eye(2), config.alert.probability)
        self.model: ErrorModel | None = None
        self._t0 = 0.0
        self._index = 0
        self._model_time = 0.0
        self._update_time = 0.0
        self._now = -math.inf
        self._alert = False
        self._clear_pending = False
        self._flags: set[str] = set()
        self._kin: Kinematics | None = None

    # -- state ---------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Return True once the budget runs (heading known)."""
        return self.model is not None

    @property
    def now(self) -> float:
        """Return the engine's clock: the newest accepted stamp, s."""
        return self._now

    def reject(self, source: str, reason: str, detail: str) -> list[Snapshot]:
        """Count a rejected input under ``<source>.<reason>``; return no snapshots."""
        self.counters[f'{source}.{reason}'] += 1
        self.last_rejection = (source, reason, detail)
        return []

    def _accept(self, source: str, stamp: float) -> str | None:
        """Check a stamp; return a rejection reason or None."""
        if not math.isfinite(stamp):
            return 'non_finite'
        last = self._last_stamp.get(source)
        if last is not None and stamp <= last:
            return 'time_repeat' if stamp == last else 'time_backwards'
        self._last_stamp[source] = stamp
        return None

    def _begin(self, source: str, stamp: float | None,
               values) -> tuple[list[Snapshot], bool]:
        """Validate stamp and values, advance the clock; return (snapshots, ok).

        A ``stamp`` of None (an input without a header) is taken at the
        engine's clock and skips the order check.
        """
        if not all(math.isfinite(v) for v in values):
            self.reject(source, 'non_finite', f'{source} value is NaN or Inf')
            return [], False
        if stamp is None:
            self.counters[f'{source}.accepted'] += 1
            return [], True
        reason = self._accept(source, stamp)
        if reason is not None:
            self.reject(source, reason,
                        f'{source} stamp {stamp!r} after {self._last_stamp.get(source)!r}')
            return [], False
        self.counters[f'{source}.accepted'] += 1
        if stamp < self._now:
            self.counters[f'{source}.late'] += 1
            return [], True
        return self._advance(stamp), True

    # -- inputs --------------------------------------------------------------------
    def on_heading(self, stamp: float | None, heading_rad: float) -> list[Snapshot]:
        """Accept a true heading (rad, clockwise from north); None stamps it now."""
        out, ok = self._begin('heading', stamp, [heading_rad])
        if not ok:
            return out
        if not 0.0 <= heading_rad < 2.0 * math.pi:
            self.counters['heading.heading_wrapped'] += 1
            heading_rad = heading_rad % (2.0 * math.pi)
        self._heading = float(heading_rad)
        if self.model is None and math.isfinite(self._now if stamp is None else stamp):
            self._start(self._now if stamp is None else stamp)
        return out

    def on_speed(self, stamp: float | None, speed_mps: float) -> list[Snapshot]:
        """Accept a ground speed (m/s); None stamps it now."""
        if math.isfinite(speed_mps) and not 0.0 <= speed_mps <= self.config.speed_max_mps:
            return self.reject('speed', 'speed_out_of_range',
                               f'speed {speed_mps:g} m/s outside [0, '
                               f'{self.config.speed_max_mps:g}]')
        out, ok = self._begin('speed', stamp, [speed_mps])
        if ok:
            self._speed = float(speed_mps)
            self._speed_t = self._now if stamp is None else max(stamp, self._now)
        return out

    def on_imu(self, stamp: float, *, quaternion: tuple[float, ...] | None = None,
               omega: tuple[float, ...] | None = None,
               force: tuple[float, ...] | None = None) -> list[Snapshot]:
        """Accept an IMU sample in the IMU frame (the hot path: scalars only).

        Parameters
        ----------
        stamp : float
            Time, s.
        quaternion : tuple of 4 float, optional
            Orientation ``(x, y, z, w)``, IMU frame to ENU; only roll and pitch
            are kept unless ``heading_from_imu``. A norm off 1 by more than
            :data:`QUATERNION_TOLERANCE` is rejected (``non_unit_quaternion``).
        omega, force : tuple of 3 float, optional
            Angular rate (rad/s) and specific force (m/s^2), IMU frame.
        """
        isfinite = math.isfinite
        for group in (quaternion, omega, force):
            if group is not None and not all(isfinite(v) for v in group):
                return self.reject('imu', 'non_finite', 'IMU value is NaN or Inf')
        if quaternion is not None:
            norm = math.sqrt(sum(v * v for v in quaternion))
            if abs(norm - 1.0) > QUATERNION_TOLERANCE:
                return self.reject('imu', 'non_unit_quaternion',
                                   f'IMU quaternion norm {norm:.4f} is not 1')
        if not isfinite(stamp):
            return self.reject('imu', 'non_finite', 'IMU stamp is NaN or Inf')
        reason = self._accept('imu', stamp)
        if reason is not None:
            return self.reject('imu', reason, f'imu stamp {stamp!r} not after '
                               f'{self._last_stamp.get("imu")!r}')
        self.counters['imu.accepted'] += 1
        if stamp < self._now:
            self.counters['imu.late'] += 1
            out: list[Snapshot] = []
        else:
            out = self._advance(stamp)
        if quaternion is not None:
            self._imu_q = quaternion
        if omega is not None:
            self._imu_w = omega
        if force is not None:
            self._imu_f = force
        self._imu_dirty = True
        if self.config.heading_from_imu and self._imu_q is not None and self.model is None:
            self._refresh_imu()
            self._start(max(stamp, self._now))
        return out

    def on_imu_batch(self, stamps: NDArray[np.float64], *,
                     quaternion: NDArray[np.float64] | None = None,
                     omega: NDArray[np.float64] | None = None,
                     force: NDArray[np.float64] | None = None,
                     interleave: Sequence[tuple[int, Interleaved]] = ()
                     ) -> tuple[list[Snapshot], Counter]:
        """Accept consecutive IMU samples at once; the same result as :meth:`on_imu` each.

        The replay's fast path: the checks are vectorised and the engine steps
        only where a sample crosses a grid point or jumps in time, holding the
        sample before it, exactly as the per-sample path does.

        Parameters
        ----------
        stamps : ndarray, shape (N,)
            Times, s.
        quaternion : ndarray, shape (N, 4), optional
            Orientations ``(x, y, z, w)``, IMU frame to ENU (None: absent in all).
        omega, force : ndarray, shape (N, 3), optional
            Angular rates (rad/s) and specific forces (m/s^2), IMU frame.
        interleave : sequence of (int, callable)
            ``(i, call)``, ``i`` rising in [0, N]: ``call()`` runs where it
            arrived, after sample ``i - 1`` and before sample ``i``, and returns
            its snapshots. For inputs that do not move the clock (an input
            without a header taken at the engine's clock); one that does would
            make the samples after it late and is not allowed here.

        Returns
        -------
        snapshots : list of Snapshot
            The snapshots completed, in order.
        rejected : Counter
            Rejected samples by reason (also counted under ``imu.<reason>``).
        """
        stamps = np.asarray(stamps, dtype=np.float64)
        n = stamps.size
        rejected: Counter = Counter()
        if self.model is None and self.config.heading_from_imu:
            # alignment happens inside the batch: take the per-sample path
            out = self._imu_one_by_one(stamps, quaternion, omega, force, interleave, rejected)
            return out, rejected
        last = self._last_stamp.get('imu', -math.inf)
        if n == 0 or self._all_valid(stamps, last, quaternion, omega, force):
            # the common case, checked at once: every sample passes
            accepted = np.arange(n)
        else:
            accepted = self._reject_batch(stamps, last, quaternion, omega, force, rejected)
        self.counters['imu.accepted'] += int(accepted.size)
        if accepted.size:
            self._last_stamp['imu'] = float(stamps[accepted[-1]])
        times = stamps[accepted]
        late = int(np.count_nonzero(times < self._now))
        if late:
            self.counters['imu.late'] += late
        # interleaved calls by position among the accepted samples
        calls = [(int(np.searchsorted(accepted, i)), call) for i, call in interleave]
        out = self._batch_advance(times, accepted, late, calls, quaternion, omega, force)
        return out, rejected

    def _imu_one_by_one(self, stamps, quaternion, omega, force, interleave,
                        rejected: Counter) -> list[Snapshot]:
        """Feed a batch to :meth:`on_imu` sample by sample (and the interleaved calls)."""
        out: list[Snapshot] = []
        calls = list(interleave)[::-1]
        for k in range(stamps.size + 1):
            while calls and calls[-1][0] <= k:
                out += calls.pop()[1]()
            if k == stamps.size:
                break
            accepted = self.counters['imu.accepted']
            out += self.on_imu(
                float(stamps[k]),
                quaternion=None if quaternion is None else tuple(quaternion[k].tolist()),
                omega=None if omega is None else tuple(omega[k].tolist()),
                force=None if force is None else tuple(force[k].tolist()))
            if self.counters['imu.accepted'] == accepted:
                rejected[self.last_rejection[1]] += 1
        return out

    def _reject_batch(self, stamps, last: float, quaternion, omega, force,
                      rejected: Counter) -> NDArray[np.int64]:
        """Apply the per-sample rejection rules to a batch; return the accepted indices."""
        n = stamps.size
        # in the per-sample order: values, quaternion norm, stamp, stamp order
        reason = np.zeros(n, dtype=np.int8)
        finite = np.ones(n, dtype=bool)
        for group in (quaternion, omega, force):
            if group is not None:
                finite &= np.isfinite(group).all(axis=1)
        reason[~finite] = 1
        if quaternion is not None:
            with np.errstate(invalid='ignore'):
                norm = np.sqrt(np.sum(quaternion * quaternion, axis=1))
            reason[(reason == 0) & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE)] = 2
        reason[(reason == 0) & ~np.isfinite(stamps)] = 1
        # accepted stamps rise strictly, so "after the last accepted" is "after the
        # running maximum" of every earlier sample that passed the value checks
        valid = reason == 0
        running = np.maximum.accumulate(np.where(valid, stamps, -math.inf))
        previous = np.concatenate([[last], np.maximum(running[:-1], last)])
        reason[valid & (stamps == previous)] = 3
        reason[valid & (stamps < previous)] = 4
        for code, name in _REASONS.items():
            count = int(np.count_nonzero(reason == code))
            if count:
                rejected[name] += count
                self.counters[f'imu.{name}'] += count
        if rejected:
            k = int(np.flatnonzero(reason)[-1])
            self.last_rejection = ('imu', _REASONS[int(reason[k])],
                                   f'imu sample at {float(stamps[k])!r} rejected in a batch')
        return np.flatnonzero(reason == 0)

    @staticmethod
    def _all_valid(stamps, last: float, quaternion, omega, force) -> bool:
        """Return True if every sample of a batch passes the per-sample checks."""
        if not stamps[0] > last or (stamps.size > 1 and not np.all(stamps[1:] > stamps[:-1])):
            return False
        # a sum is finite only if every term is (an overflow just takes the slow path)
        for group in (quaternion, omega, force):
            if group is not None and not math.isfinite(float(np.add.reduce(group, None))):
                return False
        if quaternion is not None:
            norm = np.sqrt(np.einsum('ij,ij->i', quaternion, quaternion))
            if not np.all(np.abs(norm - 1.0) <= QUATERNION_TOLERANCE):
                return False
        return bool(math.isfinite(stamps[-1]))

    def _batch_advance(self, times: NDArray[np.float64], rows: NDArray[np.int64], late: int,
                       calls: list[tuple[int, Interleaved]], quaternion, omega,
                       force) -> list[Snapshot]:
        """Advance over the accepted samples ``times`` (rows ``rows`` of the batch).

        Only a sample that passes a grid point or jumps beyond ``max_dt_s``,
        and an interleaved call, does anything but move the clock; each is
        taken as the per-sample path would, holding the sample before it.
        ``calls`` are ``(k, call)``: before accepted sample ``k``.
        """
        out: list[Snapshot] = []
        size = times.size
        if late < size:
            before = np.concatenate([[self._now], times[late:-1]])
            jumps = (np.flatnonzero(times[late:] - before > self.config.max_dt_s)
                     + late).tolist()
        else:
            jumps = []
        jumps.append(size)
        calls.append((size + 1, None))
        j = c = 0
        k = 0
        while True:
            crossing = size
            if self.model is not None:
                crossing = max(k, int(np.searchsorted(times, self._grid(self._index + 1))))
            while jumps[j] < k:
                j += 1
            event = min(crossing, jumps[j], calls[c][0])
            if event > size:
                break
            # the state after samples [0, event): hold the last, clock at the last on time
            if event > 0:
                self._store_imu(int(rows[event - 1]), quaternion, omega, force)
            if event > late:
                self._now = max(self._now, float(times[event - 1]))
            if calls[c][0] == event:
                out += calls[c][1]()
                c += 1
                k = event
                continue
            if event >= size:
                break
            out += self._advance(float(times[event]))
            k = event + 1
        return out

    def _store_imu(self, row: int, quaternion, omega, force) -> None:
        """Hold row ``row`` of a batch as the latest IMU sample (python floats, as on_imu)."""
        if quaternion is not None:
            self._imu_q = tuple(quaternion[row].tolist())
        if omega is not None:
            self._imu_w = tuple(omega[row].tolist())
        if force is not None:
            self._imu_f = tuple(force[row].tolist())
        self._imu_dirty = True

    def _refresh_imu(self) -> None:
        """Convert the latest raw IMU sample to body-frame tilt, rate and force."""
        self._imu_dirty = False
        mat_bi = self.config.mat_bi
        if self._imu_q is not None:
            mat_lb = mat_from_quaternion(*self._imu_q) @ mat_bi.T
            if self.config.heading_from_imu:
                self._heading = heading_from_mat_lb(mat_lb)
            fwd = mat_lb[:, 0]
            self._tilt = rot_z(-math.atan2(fwd[1], fwd[0])) @ mat_lb
        if self._imu_w is not None:
            self._omega = mat_bi @ np.array(self._imu_w)
        if self._imu_f is not None:
            self._force = mat_bi @ np.array(self._imu_f)

    def on_temperature(self, stamp: float | None, temperature_c: float) -> list[Snapshot]:
        """Accept a sensor temperature (degC)."""
        out, ok = self._begin('temperature', stamp, [temperature_c])
        if ok:
            self._temperature = float(temperature_c)
        return out

    def on_fix(self, stamp: float, cov_pos_m2: NDArray[np.float64] | None) -> list[Snapshot]:
        """Accept a position fix with covariance (3, 3) ENU, or None for the default."""
        cov = self._fix_covariance(cov_pos_m2)
        if cov is None:
            return self.reject('fix', 'bad_covariance', 'fix covariance is not a finite PSD')
        out, ok = self._begin('fix', stamp, cov.ravel())
        if not ok or self.model is None:
            return out
        self._step_to(stamp)
        self.model.reset_position(cov)
        self._update_time = stamp
        self._clear_pending = True
        return out

    def reset(self) -> None:
        """Record a position update made now (default fix covariance)."""
        if self.model is not None:
            self.model.reset_position(self._fix_covariance(None))
            self._update_time = self._model_time
            self._clear_pending = True
            self.counters['reset'] += 1

    def realign(self) -> None:
        """Restart from alignment now: misalignment terms apply again."""
        if self.model is not None:
            self.model.realign(self._kinematics())
            self._update_time = self._model_time
            self._clear_pending = True
            self.counters['realign'] += 1

    def restart(self) -> None:
        """Forget everything (a clock reset): the next heading aligns again."""
        counters = self.counters
        self.__init__(self.config)
        self.counters = counters
        self.counters['clock_reset'] += 1

    def _fix_covariance(self, cov) -> NDArray[np.float64] | None:
        """Return a usable fix covariance, or None if it is not finite, PSD and sane."""
        if cov is None:
            return np.eye(3) * self.config.fix_default_sigma_m ** 2
        cov = np.asarray(cov, dtype=float)
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)) \
                or np.max(np.abs(cov)) > _MAX_FIX_VARIANCE_M2:
            return None
        cov = 0.5 * (cov + cov.T)
        try:
            smallest = float(np.min(np.linalg.eigvalsh(cov)))
        except np.linalg.LinAlgError:
            return None
        if smallest < -1e-9 * max(1.0, float(np.max(np.abs(cov)))):
            return None
        return cov

    # -- propagation ---------------------------------------------------------------
    def _kinematics(self) -> Kinematics:
        if self._imu_dirty:
            self._refresh_imu()
        speed = self._speed
        flags = self._flags
        if self._speed_t is None or self._model_time - self._speed_t > self.config.speed_hold_s:
            speed = self.config.speed_max_mps
            flags.add('speed_assumed_max')
        assert self._heading is not None
        mat_lb = mat_lb_from_heading(self._heading) @ self._tilt
        return Kinematics(heading_rad=self._heading, speed_mps=float(speed), mat_lb=mat_lb,
                          omega_ib_b=self._omega, f_ib_b=self._force,
                          temperature_c=self._temperature)

    def _start(self, stamp: float) -> None:
        self._t0 = stamp
        self._index = 0
        self._model_time = stamp
        self._update_time = stamp
        self._now = max(self._now, stamp)
        self.model = self.config.make_model(self._kinematics())
        self.counters['aligned'] += 1

    def _grid(self, index: int) -> float:
        return self._t0 + index * self.config.step_s

    def _step_to(self, stamp: float) -> None:
        """Propagate from the model time to ``stamp`` (not past the next grid point)."""
        dt = stamp - self._model_time
        if dt > 0 and self.model is not None:
            self.model.propagate(dt, self._kinematics())
            self._model_time = stamp

    def _advance(self, stamp: float) -> list[Snapshot]:
        """Move the clock to ``stamp``, propagating over every grid point passed."""
        out: list[Snapshot] = []
        if self.model is not None and stamp - self._now > self.config.max_dt_s \
                and math.isfinite(self._now):
            self.counters['time_jump'] += 1
            self._flags.add('time_jump')
        self._now = max(self._now, stamp)
        if self.model is None:
            return out
        step = self.config.step_s
        substeps = int(self.config.substeps)
        while self._grid(self._index + 1) <= stamp:
            self._index += 1
            target = self._grid(self._index)
            dt = target - self._model_time
            kin = self._kinematics()
            # one cached exact step on the grid; a fix may have split it
            self.model.propagate(step if abs(dt - step) < 1e-9 else dt, kin)
            self._model_time = target
            if self._index % substeps == 0:
                out.append(self._snapshot(kin))
        return out

    # -- read-out ------------------------------------------------------------------
    def _quantity_covs(self, kin: Kinematics, envelope: bool) -> NDArray[np.float64]:
        model = self.model
        forecast = getattr(model, 'forecast_covariances', None)
        if forecast is not None:
            return forecast(kin, self._horizons, envelope=envelope)
        covs = []
        twin = model.copy()
        previous = 0.0
        for horizon in self._horizons:
            twin.propagate(horizon - previous, kin)
            previous = horizon
            covs.append(twin.envelope_covariance(kin) if envelope
                        else twin.position_covariance()[:2, :2])
        return np.array(covs)

    def _forecast(self, kin: Kinematics, quantity: float) -> float:
        """Return the time (s) until the alert quantity reaches the threshold.

        The radius at each forecast horizon comes from the interpolated table
        (relative error below 1e-5), and the crossing is interpolated linearly
        between the horizons that bracket it.
        """
        alert = self.config.alert
        if quantity >= alert.threshold_m:
            return 0.0
        covs = self._quantity_covs(kin, alert.use_envelope)
        radii = horizontal_radii(covs, alert.probability)
        above = np.flatnonzero(radii >= alert.threshold_m)
        if above.size == 0:
            return math.inf
        j = int(above[0])
        t_hi, r_hi = self._horizons[j], float(radii[j])
        t_lo, r_lo = (0.0, quantity) if j == 0 else (self._horizons[j - 1], float(radii[j - 1]))
        if r_hi <= r_lo:
            return t_hi
        return t_lo + (t_hi - t_lo) * (alert.threshold_m - r_lo) / (r_hi - r_lo)

    def _snapshot(self, kin: Kinematics) -> Snapshot:
        alert = self.config.alert
        model = self.model
        cov_pos = model.position_covariance()
        cov_env = model.envelope_covariance(kin)
        radius = horizontal_radius(cov_pos, alert.probability)
        bound = max(horizontal_radius(cov_env, alert.probability), radius)
        quantity = bound if alert.use_envelope else radius
        ttu = self._forecast(kin, quantity)
        hot = quantity >= alert.threshold_m or ttu <= alert.warn_before_s
        if self._clear_pending:
            cool = (quantity < (1 - alert.hysteresis) * alert.threshold_m
                    and ttu > (1 + alert.hysteresis) * alert.warn_before_s)
            if cool:
                self._alert = False
            self._clear_pending = False
        if hot:
            self._alert = True
        terms = model.term_covariances()
        names = model.term_names
        contributions = {name: math.sqrt(max(0.0, float(np.trace(block))))
                         for name, block in zip(names, terms)}
        flags = tuple(sorted(self._flags))
        self._flags = set()
        return Snapshot(stamp_s=self._model_time, elapsed_s=self._model_time - self._update_time,
                        cov_pos=cov_pos, cov_att=model.attitude_covariance(), radius_m=radius,
                        bound_m=bound, time_to_update_s=ttu, update_needed=self._alert,
                        terms=contributions, heading_rad=kin.heading_rad,
                        speed_mps=kin.speed_mps, flags=flags)
