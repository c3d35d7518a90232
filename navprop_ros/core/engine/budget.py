# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The budget engine: inputs in, position-error budget and alerts out.

One engine serves the live node and the bag replay, so both give the same
numbers from the same inputs. Inputs are samples with a time stamp (s); the
engine checks them (:mod:`navprop_ros.core.engine.inputs`), holds them
(:mod:`navprop_ros.core.engine.imu_hold`), and propagates its error model on a fixed
time grid (:mod:`navprop_ros.core.engine.grid`) that starts at alignment (the first
heading): ``substeps`` exact steps per publish period, each holding the latest
inputs (zero-order hold). At every publish tick it makes a
:class:`~navprop_ros.core.engine.results.Snapshot` with the forecast
(:mod:`navprop_ros.core.engine.forecast`) and the latched alert
(:mod:`navprop_ros.core.engine.alert`).

Every input method returns a :class:`~navprop_ros.core.engine.results.FeedResult`;
the engine's :class:`~navprop_ros.core.engine.results.Tally` reads them into the
counters (``<input>.<reason>`` for each rejection). Beyond the checks of
:mod:`navprop_ros.core.engine.inputs`:

- a negative speed or one above ``speed_max_mps``: ``speed_out_of_range``;
- a heading outside [0, 2 pi) is wrapped (counted as ``heading_wrapped``);
- a stamp behind the engine's clock (another topic ran ahead) is applied now
  and counted as ``late``; but a fix behind the model time is applied at its
  stamp from the :attr:`BudgetEngine.history`
  (:mod:`navprop_ros.core.engine.history`) if at most ``fix_max_age_s`` old
  (``fix.applied_at_stamp``), else refused (``fix.too_old``);
- a stamp more than ``max_future_s`` ahead of the engine's clock is refused
  (``future_stamp``) and never propagated across;
- a temperature outside ``temperature_range_c`` is refused (``out_of_range``);
- a fix covariance below ``fix_min_sigma_m`` on some axis is raised to it
  (counted as ``fix.covariance_floored``).

The time base is the IMU's (issue 24): once an IMU sample is accepted
(:attr:`BudgetEngine.time_base`), an auxiliary input (heading, speed,
temperature, fix) never moves the clock past it. One stamped more than
``max_future_s`` ahead of or behind the IMU time is refused
(``future_stamp``, ``stale_stamp``); one stamped ahead of the clock within
that waits, at most :data:`AHEAD_QUEUE` of them, until an IMU sample reaches
its stamp, and is taken there as if it had come in order (counted
``queue.waited``). Before any IMU sample, auxiliary stamps set the clock (the
evaluation tools align from a reference); the first IMU sample more than
``max_dt_s`` from it moves the clock to the IMU's time, keeping the budget
(``time_base.moved``). A reset keeps the IMU time base. IMU samples that
leave the time base (more than ``max_dt_s`` behind it or ``max_future_s``
ahead), :data:`NEW_BASE_SAMPLES` in a row, are a new time base (a new bag):
the budget is kept and moved to it, and ``update_needed`` is held with
:attr:`BudgetEngine.fault` until a fix, reset or realign
(``time_base.discontinuity``). A single sample off the base is refused.

A gap beyond ``max_dt_s`` (``time_jump``) is propagated in bounded work: a
few large exact steps to the last publish tick inside it (one snapshot
there), not one step per grid point. A covariance that turns non-finite is an
internal error: counted (``internal.non_finite_covariance``), flagged
``internal_error`` on the next snapshot; the first grid step whose position
covariance is not finite is undone (the last good budget is kept: it stops
growing, it never drops) and ``update_needed`` is held raised, with
:attr:`BudgetEngine.fault`, until a fix, reset or realign. A read-out that is
not finite publishes the last good snapshot, update needed.

The grid steps are propagated without reading the model (a lazy model only
records them); the state is checked at the engine's next read or change of
the model (a tick's snapshot, a fix, a reset, a realign, a parameter change,
:attr:`BudgetEngine.model`). A non-finite state there sends the budget back
to the model before the unchecked steps, which are redone one by one, each
checked, so the undone step is where a check after every step puts it (a NaN or
an infinity stays in every later product: a finite state at the check means
every step was finite). The check points are the data's, never the way the
input was split into calls; :attr:`BudgetEngine.started`,
:attr:`BudgetEngine.next_tick_s` and :meth:`BudgetEngine.prepare_forecast`
do not check. The internal-error counter moves at the check.

Without speed for ``speed_hold_s`` the engine assumes ``speed_max_mps``
(conservative) and flags ``speed_assumed_max`` rather than assuming zero.

A model that uses a position (the full model) is linearised at alignment at
the latitude and altitude of the first valid fix accepted before alignment,
else at ``position.latitude_deg`` and ``position.altitude_m`` (a fix latitude
outside the parameter's range keeps the parameters'; a fix altitude outside
``position.altitude_m``'s range keeps that parameter). A fix after alignment
does not move it; a realign keeps the first fix, a clock reset forgets it.
:attr:`BudgetEngine.linearisation`, every snapshot and the
:class:`~navprop_ros.core.engine.results.FeedResult` of the alignment say which.
"""

import bisect
import copy
import math
from collections import Counter
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.alert import AlertLatch
from navprop_ros.core.engine.batch import ImuBatchPath
from navprop_ros.core.engine.bound import ElapsedBound
from navprop_ros.core.engine.config import AlertConfig, EngineConfig
from navprop_ros.core.engine.forecast import forecast_horizons, time_to_threshold
from navprop_ros.core.engine.grid import TimeGrid
from navprop_ros.core.engine.handover import Handover
from navprop_ros.core.engine.held_motion import held_kinematics
from navprop_ros.core.engine.history import History, MAX_STEPS, RawImu
from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.engine.inputs import (fix_covariance, floor_covariance, ImuLimits,
                                            imu_sample_problem, StampGuard)
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.sensors.parameters import declaration
from navprop_ros.core.statistics.dominance import dominating_covariance
from navprop_ros.core.statistics.probability import horizontal_radius, protection_level
from navprop_ros.core.models.report_model import ReportModel
from navprop_ros.core.engine.results import (FeedResult, FIRST_FIX_SOURCE, Linearisation, Rejection,
                                             ResultBuilder, Snapshot, Tally)
from navprop_ros.core.frames.rotations import mat_lb_from_heading

__all__ = ['BudgetEngine', 'AHEAD_QUEUE', 'MAX_SHADOWS', 'NEW_BASE_SAMPLES']

#: the fix priors kept for :meth:`BudgetEngine.take_fix_priors` (the monitor drains them)
_MAX_FIX_PRIORS = 64

#: what a model step may raise (besides a non-finite result): an internal error
_MODEL_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)

#: most older models run beside the budget after parameter changes (until the next alignment)
MAX_SHADOWS = 3

#: a grid step propagated but not checked yet: (step_s, kinematics, model time at its start)
_Step = tuple[float, Kinematics, float]

#: an auxiliary input stamped ahead of the IMU time base, waiting: (stamp, arrival, take it
#: with an engine: the one that holds it then, which after a parameter change is the new one)
_Later = Callable[['BudgetEngine', ResultBuilder], None]
_Waiting = tuple[float, int, _Later]

#: at most this many auxiliary inputs wait for the IMU time to reach their stamps
AHEAD_QUEUE = 64

#: this many consecutive IMU samples off the time base, rising, make a new time base
NEW_BASE_SAMPLES = 10


def _build_radius_tables(alert: AlertConfig) -> None:
    """Build the radius tables of the alert's probability and risk (cached per process).

    Tens of ms each, once per probability: here, not inside the first
    published tick (an elliptical covariance: a circular level is closed-form).
    """
    horizontal_radius(np.eye(2), alert.probability)
    if alert.risk > 0.0:
        protection_level(np.diag([1.0, 0.5]), alert.risk)


def _declared_range_holds(name: str, value: float) -> bool:
    """Return True if ``value`` is within the declared range of parameter ``name``."""
    spec = declaration(name)
    return (spec.low is None or value >= spec.low) and (spec.high is None or value <= spec.high)


def _finite_state(model: ErrorModel) -> bool:
    """Return True if the model's position covariance is finite (NaN, inf or a raise: False)."""
    try:
        with np.errstate(over='ignore', invalid='ignore'):
            cov = model.position_covariance()
            # a finite sum has finite terms (one that overflows is looked at in full)
            return math.isfinite(float(np.add.reduce(cov, None))) \
                or bool(np.all(np.isfinite(cov)))
    except _MODEL_ERRORS:
        return False


def _alert_quantity(alert: AlertConfig, cov_en: NDArray[np.float64], radius: float,
                    bound: float) -> float:
    """Return what the alert compares with its threshold at one tick (m)."""
    if alert.quantity == 'bound':
        return bound
    if alert.quantity == 'protection_level':
        return protection_level(cov_en, alert.risk)
    return radius


class BudgetEngine(ImuBatchPath):
    """Check inputs, propagate the model on a grid and emit snapshots.

    Parameters
    ----------
    config : EngineConfig
        Settings, SI.

    Attributes
    ----------
    tally : Tally
        The counters, kept across :meth:`restart`.
    history : History
        The steps and updates since the alignment and the checkpoints of the
        models (:mod:`navprop_ros.core.engine.history`): late fixes are
        applied at their stamp from it, a model change re-propagates it.
    shadows : list of ErrorModel
        The models before changes of the error model (:meth:`carry_over`),
        fed the same steps and updates until the next alignment; each tick
        publishes the model (of these and :attr:`model`) with the largest
        radius and the earliest time to update of all.
    """

    def __init__(self, config: EngineConfig) -> None:
        self.config = config
        self.tally = Tally()
        self._horizons = forecast_horizons(config.alert.lookahead_s)
        _build_radius_tables(config.alert)
        self.limits = ImuLimits(max_rate_rps=config.imu_max_rate_rps,
                                max_force_mps2=config.imu_max_force_mps2)
        #: the last accepted fix's stamp and the published position covariance (ENU, m^2)
        #: at that stamp before the fix was applied (the consistency monitor's prediction;
        #: with older models beside, the one that holds them all, as published); None
        #: when that fix found no budget (before alignment)
        self.fix_prior: tuple[float, NDArray[np.float64]] | None = None
        #: the (stamp, prior) of every fix applied since :meth:`take_fix_priors`
        self.fix_priors: list[tuple[float, NDArray[np.float64]]] = []
        self._clear()

    def _clear(self) -> None:
        """Set the state of an engine that has seen no input."""
        config = self.config
        self.guard = StampGuard()
        self.hold = ImuHold(config.mat_bi, config.heading_from_imu)
        self.grid = TimeGrid(config.step_s, int(config.substeps))
        self.latch = AlertLatch(config.alert)
        self.hull = ElapsedBound()
        self._model: ErrorModel | None = None
        #: the steps propagated since the last check, and the model before them
        self._unchecked: list[_Step] = []
        self._model_before: ErrorModel | None = None
        self._heading: float | None = None
        #: the last mat_lb built, with the heading and tilt it was built from
        self._kept_mat_lb: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self._speed: float | None = None
        self._speed_t: float | None = None
        self._temperature: float | None = None
        self._now = -math.inf
        self._flags: set[str] = set()
        self._rebase = False
        self._align_next = False
        self._first_fix: Linearisation | None = None
        self._linearisation: Linearisation | None = None
        #: auxiliary inputs stamped ahead of the IMU time base, by stamp (bounded)
        self._ahead: list[_Waiting] = []
        self._arrivals = 0
        #: a waiting input is being taken: its stamp was checked when it came
        self._replaying = False
        #: IMU samples off the time base so far: (the last one's stamp, how many)
        self._off_base: tuple[float, int] | None = None
        #: the last snapshot read out from a finite model
        self._last_good: Snapshot | None = None
        #: the steps and updates since alignment, checkpoints for late fixes (history.py)
        self.history = History(config.fix_max_age_s,
                               checkpoint_s=max(1.0, config.fix_max_age_s / 100.0))
        #: the models before parameter changes, run beside the model until the next alignment
        self.shadows: list[ErrorModel] = []

    # -- state ---------------------------------------------------------------------
    @property
    def model(self) -> ErrorModel | None:
        """Return the error model since alignment (None before), its steps checked.

        Reading it is a read of the model: the steps since the last check are
        checked first (see the module).
        """
        self._check()
        return self._model

    @property
    def started(self) -> bool:
        """Return True once the budget runs (heading known); the model is not read."""
        return self._model is not None

    @property
    def linearisation(self) -> Linearisation | None:
        """Return where the model is linearised since alignment (None: no position used)."""
        return self._linearisation

    @property
    def now(self) -> float:
        """Return the engine's clock: the newest accepted stamp, s."""
        return self._now

    @property
    def time_base(self) -> float:
        """Return the newest accepted IMU stamp, s (-inf before the first): the time base."""
        return self.guard.time_base

    @property
    def fault(self) -> str | None:
        """Return why the alert is held raised until a fix, reset or realign (None: it is not)."""
        return self.latch.fault

    @property
    def waiting(self) -> int:
        """Return how many auxiliary inputs wait for the IMU time to reach their stamps."""
        return len(self._ahead)

    @property
    def next_tick_s(self) -> float:
        """Return the time of the next publish tick: a sample stamped at or after it completes it.

        +inf before alignment. The live node feeds a batch up to the sample
        that completes the tick, publishes, then feeds the rest (the numbers
        are the same whatever the split).
        """
        if self._model is None:
            return math.inf
        grid = self.grid
        return grid.point((grid.index // grid.substeps + 1) * grid.substeps)

    @property
    def counters(self) -> Counter[str]:
        """Return a copy of the counters (:attr:`Tally.counters`)."""
        return self.tally.counters

    @property
    def last_rejection(self) -> Rejection | None:
        """Return the latest rejection or warning counted."""
        return self.tally.last_rejection

    # -- inputs --------------------------------------------------------------------
    def reject(self, source: str, reason: str, detail: str, count: int = 1) -> FeedResult:
        """Count ``count`` inputs refused before they reached the engine (by the router)."""
        out = ResultBuilder()
        out.refuse(source, reason, detail, count)
        return self.tally.add(out.build())

    def warn(self, source: str, reason: str, detail: str, count: int = 1) -> FeedResult:
        """Count a warning about ``count`` inputs used anyway (nothing refused)."""
        out = ResultBuilder()
        out.warn(source, reason, detail, count)
        return self.tally.add(out.build())

    def hold_alert(self, cause: str) -> FeedResult:
        """Hold ``update_needed`` raised until a fix, reset or realign; the budget is kept.

        For an error outside the engine's own checks (the node's catch of an
        exception): nothing is restarted, nothing lowered.
        """
        self.latch.hold(cause)
        return self.tally.add(FeedResult(counts={'alert_held': 1}))

    def on_heading(self, stamp: float | None, heading_rad: float) -> FeedResult:
        """Accept a true heading (rad, clockwise from north); None stamps it now."""
        out = ResultBuilder()
        self._take_heading(stamp, heading_rad, out)
        return self.tally.add(out.build())

    def on_speed(self, stamp: float | None, speed_mps: float) -> FeedResult:
        """Accept a ground speed (m/s); None stamps it now."""
        out = ResultBuilder()
        self._take_speed(stamp, speed_mps, out)
        return self.tally.add(out.build())

    def on_imu(self, stamp: float, *, quaternion: tuple[float, ...] | None = None,
               omega: tuple[float, ...] | None = None,
               force: tuple[float, ...] | None = None) -> FeedResult:
        """Accept an IMU sample in the IMU frame (the hot path: scalars only).

        Parameters
        ----------
        stamp : float
            Time, s.
        quaternion : tuple of 4 float, optional
            Orientation ``(x, y, z, w)``, IMU frame to ENU; only roll and pitch
            are kept unless ``heading_from_imu``. A norm off 1 by more than
            :data:`~navprop_ros.core.engine.inputs.QUATERNION_TOLERANCE` is rejected
            (``non_unit_quaternion``).
        omega, force : tuple of 3 float, optional
            Angular rate (rad/s) and specific force (m/s^2), IMU frame.
        """
        out = ResultBuilder()
        self._take_imu(stamp, quaternion, omega, force, out)
        return self.tally.add(out.build())

    def on_temperature(self, stamp: float | None, temperature_c: float) -> FeedResult:
        """Accept a sensor temperature (degC) within ``temperature_range_c``."""
        out = ResultBuilder()
        self._take_temperature(stamp, temperature_c, out)
        return self.tally.add(out.build())

    def _take_temperature(self, stamp: float | None, temperature_c: float,
                          out: ResultBuilder) -> None:
        low, high = self.config.temperature_range_c
        if math.isfinite(temperature_c) and not low <= temperature_c <= high:
            out.refuse('temperature', 'out_of_range',
                       f'temperature {temperature_c:g} degC outside the plausible [{low:g}, '
                       f'{high:g}] degC (temperature.plausible_c)')
        elif self._begin('temperature', stamp, [temperature_c], out,
                         lambda engine, later: engine._take_temperature(stamp, temperature_c,
                                                                        later)):
            self._temperature = float(temperature_c)

    def on_fix(self, stamp: float, cov_pos_m2: NDArray[np.float64] | None, *,
               latitude_deg: float | None = None,
               altitude_m: float | None = None) -> FeedResult:
        """Accept a position fix with covariance (3, 3) ENU, or None for the default.

        ``latitude_deg`` (deg) and ``altitude_m`` (m, ellipsoid) are the
        fix's position: the first valid one before alignment is where the
        model is linearised (see the module).
        """
        out = ResultBuilder()
        self._take_fix(stamp, cov_pos_m2, latitude_deg, altitude_m, out)
        return self.tally.add(out.build())

    def _take_fix(self, stamp: float, cov_pos_m2: NDArray[np.float64] | None,
                  latitude_deg: float | None, altitude_m: float | None,
                  out: ResultBuilder) -> None:
        config = self.config
        self.fix_prior = None
        cov = fix_covariance(cov_pos_m2, config.fix_default_sigma_m)
        if cov is None:
            out.refuse('fix', 'bad_covariance', 'fix covariance is not a finite PSD')
        elif self._fix_too_old(stamp, out):
            pass
        elif not self._begin('fix', stamp, cov.ravel().tolist(), out,
                             lambda engine, later: engine._take_fix(
                                 stamp, cov_pos_m2, latitude_deg, altitude_m, later)):
            pass
        elif self._model is None:
            self._remember_fix_position(latitude_deg, altitude_m)
        else:
            # the same array unless an eigenvalue is below the floor (counted then only)
            floored = floor_covariance(cov, config.fix_min_sigma_m)
            if floored is not cov:
                out.warn('fix', 'covariance_floored',
                         f'fix covariance below fix.min_sigma_m = {config.fix_min_sigma_m:g} m '
                         'on some axis: raised to it')
                cov = floored
            if stamp < self.grid.model_time:
                self._late_fix(stamp, cov, out)
                return
            self._step_to(stamp)  # checks the steps before
            assert self._model is not None
            # the published budget's (it holds every model's while older ones run beside)
            prior = dominating_covariance([m.position_covariance() for m in self._models()])
            self.fix_prior = (stamp, np.array(prior, dtype=np.float64, copy=True))
            self.fix_priors.append(self.fix_prior)
            del self.fix_priors[:-_MAX_FIX_PRIORS]
            self._model.reset_position(cov, mode=self.config.fix_mode)
            self._update_shadows(stamp, cov)
            self.grid.update_time = stamp
            self.latch.updated()
            self.hull.restart()

    # -- late fixes (history.py) ---------------------------------------------------
    def _fix_too_old(self, stamp: float, out: ResultBuilder) -> bool:
        """Refuse a fix behind the model time that the history cannot apply at its stamp."""
        if self._model is None or not math.isfinite(stamp) or stamp >= self.grid.model_time \
                or self.history.covers(stamp, self._now):
            return False
        if self.guard.time_base - stamp > self.config.max_future_s:
            return False  # far from the IMU time: refused by the stamp rule (stale_stamp)
        age = self._now - stamp
        if age > self.config.fix_max_age_s:
            why = f'older than fix.max_age_s = {self.config.fix_max_age_s:g} s'
        else:
            why = (f'before the history kept (from {self.history.oldest_s()!r}: the last '
                   'alignment, time-base reset or internal error)')
        out.refuse('fix', 'too_old',
                   f'fix stamp {stamp!r} is {age:.6g} s behind the clock {self._now!r}, {why}: '
                   'refused, never applied as if current')
        return True

    def _late_fix(self, stamp: float, cov: NDArray[np.float64], out: ResultBuilder) -> None:
        """Apply a fix at its past ``stamp`` and re-propagate the history to the model time.

        The last update replayed (this fix, or a later fix or reset) is the
        last update: the elapsed bound restarts there and takes the replayed
        ticks since; the alert may clear at the next tick only if no replayed
        tick since that update was over the threshold (else it is raised).
        """
        self._check()
        alert = self.config.alert
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                replayed = self.history.replay_fix(
                    stamp, cov, self.config.fix_mode, alert.probability,
                    ImuHold(self.config.mat_bi, self.config.heading_from_imu))
            ok = all(_finite_state(m) for m in replayed.models)
        except _MODEL_ERRORS:
            ok = False
        if not ok:
            self.history.clear()
            out.refuse('fix', 'replay_failed', f'fix at {stamp!r}: re-propagating the history '
                       'gave no finite budget: refused, the budget kept')
            return
        self._model, self.shadows = replayed.models[0], replayed.models[1:]
        out.count('fix.applied_at_stamp')
        assert replayed.update_s is not None
        self.grid.update_time = replayed.update_s
        self.hull.restart()
        hot = False
        for cov_en, radius in replayed.ticks:
            bound = self.hull.take(cov_en, radius)
            hot = hot or _alert_quantity(alert, cov_en, radius, bound) >= alert.threshold_m
        if hot:
            self.latch.raised = True
        else:
            self.latch.updated()

    def _update_shadows(self, stamp: float, cov: NDArray[np.float64]) -> None:
        """Apply a position update to the shadow models and record it in the history."""
        for shadow in self.shadows:
            shadow.reset_position(cov, mode=self.config.fix_mode)
        self.history.update(stamp, cov)

    def _raw(self) -> RawImu:
        """Return the held raw IMU sample (for the history)."""
        hold = self.hold
        return hold.quaternion, hold.omega, hold.force

    def _models(self) -> list[ErrorModel]:
        """Return the model and the shadow models."""
        assert self._model is not None
        return [self._model, *self.shadows]

    def take_fix_priors(self) -> list[tuple[float, NDArray[np.float64]]]:
        """Return and forget the (stamp, prior) of the fixes applied since the last call.

        A fix stamped ahead of the IMU time waits and is applied by a later
        IMU sample, so its prior comes with that feed, not with the fix's
        own; :attr:`fix_prior` is only the last. At most the last 64 are kept.
        """
        taken, self.fix_priors = self.fix_priors, []
        return taken

    def _remember_fix_position(self, latitude_deg: float | None,
                               altitude_m: float | None) -> None:
        """Keep the first valid fix's position before alignment (the linearisation point)."""
        if self._first_fix is not None or latitude_deg is None \
                or not math.isfinite(latitude_deg):
            return
        if not _declared_range_holds('position.latitude_deg', latitude_deg):
            return
        if altitude_m is None or not (math.isfinite(altitude_m) and _declared_range_holds(
                'position.altitude_m', altitude_m)):
            altitude_m = self.config.altitude_m
        self._first_fix = Linearisation(latitude_deg=float(latitude_deg),
                                        altitude_m=float(altitude_m), source=FIRST_FIX_SOURCE)

    def _where(self) -> Linearisation:
        """Return where the next model is linearised: the first fix, else the parameters."""
        return self._first_fix or self.config.parameter_position

    def _build_model(self, kin: Kinematics) -> ErrorModel:
        """Build the model at alignment where :meth:`_where` says; keep where it is."""
        where = self._where()
        model = self.config.make_model(kin, where)
        self._linearisation = where if model.uses_position else None
        return model

    def reset(self) -> FeedResult:
        """Record a position update made now (default fix covariance).

        The clock restarts from the next input: the order checks forget the
        stamps seen, and an input behind the engine's clock (a clock that ran
        ahead) moves the budget's time base back to it, keeping the budget.
        """
        out = ResultBuilder()
        model = self.model
        if model is not None:
            cov = np.eye(3) * self.config.fix_default_sigma_m ** 2
            model.reset_position(cov, mode=self.config.fix_mode)
            self._update_shadows(self.grid.model_time, cov)
            self._updated_now()
            self.guard = self.guard.forget()
            self._rebase = True
            out.count('reset')
        return self.tally.add(out.build())

    def realign(self) -> FeedResult:
        """Restart from alignment at the next input: misalignment terms apply again.

        Everything but the last heading, speed, temperature and IMU sample,
        the IMU time base and the inputs waiting for it is forgotten (the
        clock and the order checks too), so the budget restarts at the stamp
        of the next good input, whatever the clock did.
        """
        out = ResultBuilder()
        if self.model is not None or self._heading is not None:  # counts an internal error
            kept = (self._heading, self._speed, self._speed_t, self._temperature, self.hold,
                    self._first_fix, self.guard, self._ahead, self._arrivals)
            self._clear()
            (self._heading, self._speed, self._speed_t, self._temperature, self.hold,
             self._first_fix, guard, self._ahead, self._arrivals) = kept
            # the IMU time base stays, and the inputs that wait for it
            self.guard = guard.forget()
            self._align_next = self._heading is not None
            out.count('realign')
        return self.tally.add(out.build())

    @property
    def restart_pending(self) -> bool:
        """Return True when a realign waits for the next input to restart the budget."""
        return self._align_next

    def restart(self) -> FeedResult:
        """Forget everything but the counters (a clock reset): the next heading aligns."""
        self._check()  # the counters keep an internal error of the steps before
        self._clear()
        out = ResultBuilder()
        out.count('clock_reset')
        return self.tally.add(out.build())

    def set_alert(self, alert: AlertConfig) -> None:
        """Judge with new alert settings from the next tick on; the budget runs on.

        The error model, the time grid and the latch's state are kept: a
        raised alert stays raised until the next fix, reset or realign, as
        with the old settings.
        """
        self._check()  # an internal error before restarts the latch with the old settings
        self.config = replace(self.config, alert=alert)
        self._horizons = forecast_horizons(alert.lookahead_s)
        _build_radius_tables(alert)
        self.latch.config = alert
        self.hull.at_probability(alert.probability)

    def handover(self) -> Handover:
        """Return what :meth:`carry_over` of the engine that replaces this one takes.

        A read of the model: the steps since the last check are checked first.
        The objects are this engine's own (not copies): it is not used after.
        """
        self._check()
        grid = self.grid
        return Handover(tally=self.tally, guard=self.guard, hold=self.hold,
                        heading_rad=self._heading, speed_mps=self._speed,
                        speed_stamp_s=self._speed_t, temperature_c=self._temperature,
                        now_s=self._now, first_fix=self._first_fix, model=self._model,
                        linearisation=self._linearisation, model_time_s=grid.model_time,
                        update_time_s=grid.update_time, alert_raised=self.latch.raised,
                        hull=self.hull, waiting=self._ahead, arrivals=self._arrivals)

    def carry_over(self, old: 'BudgetEngine', *, same_model: bool) -> str:
        """Take over the budget of ``old`` (the engine before a parameter change).

        Parameters
        ----------
        old : BudgetEngine
            The engine built from the previous parameters (through its
            :meth:`handover`; it is not used afterwards).
        same_model : bool
            The change did not touch the error model (alert, publishing,
            timeouts, frame, input rules, fixes): the model itself is kept.

        Returns
        -------
        str
            What happened to the budget, for the log. With a changed model,
            the old model (and those before it) keeps running beside the new
            one, fed the same steps and fixes, until the next alignment; each
            tick publishes the one with the largest radius and the earliest
            time to update of all. The new model is the history since the
            alignment re-propagated with the new parameters (the engine's
            :attr:`history`), or, for a report model with only new
            coefficients, the old one rescaled (exact from the last alignment
            or fix); without either (:meth:`model_change_refusal` says so
            beforehand) it starts from the old position covariance and the
            message says the new model's own budget is not known.
        """
        state = old.handover()
        self.tally = state.tally
        self.guard = state.guard
        # the held sample through this engine's mounting (and heading source)
        self.hold.store(state.hold.quaternion, state.hold.omega, state.hold.force)
        self._heading, self._speed = state.heading_rad, state.speed_mps
        self._speed_t = state.speed_stamp_s
        self._temperature, self._now = state.temperature_c, state.now_s
        self._first_fix = state.first_fix
        # accepted inputs stamped ahead of the IMU: this engine takes them when the IMU gets
        # there, as the old one would have (dropping them would lose an accepted fix)
        self._ahead, self._arrivals = state.waiting, state.arrivals
        old_model = state.model
        if old_model is None:
            return 'not aligned yet'
        self._take_grid(old.grid, state.model_time_s)
        self.grid.update_time = state.update_time_s
        self.latch.raised = state.alert_raised
        self.hull = state.hull
        self.hull.at_probability(self.config.alert.probability)
        self.history = old.history
        self.history.max_age_s = self.config.fix_max_age_s
        self.history.checkpoint_s = max(1.0, self.config.fix_max_age_s / 100.0)
        if same_model:
            self._model, self._linearisation = old_model, state.linearisation
            self.shadows = old.shadows
            return 'budget kept'
        self.shadows = [old_model, *old.shadows]
        runs = 'models run' if len(self.shadows) > 1 else 'model runs'
        beside = (f'; the old {runs} beside it until the next alignment and the larger '
                  'budget is published')
        if self.history.reaches_alignment and self._replay_new():
            return 're-propagated from the alignment with the new parameters' + beside
        if self._take_coefficients(old_model, old.config):
            return ('re-propagated from the last alignment or fix with the new coefficients'
                    + beside)
        self.history.clear()
        self._model = self._build_model(self._kinematics())
        self._model.reset_position(old_model.position_covariance())
        return ('the history since the alignment is not held: new error model from now on, '
                'starting from the old position covariance (its own budget since the '
                'alignment is not known)' + beside)

    def _take_grid(self, grid: TimeGrid, model_time_s: float) -> None:
        """Continue ``grid`` (same steps), else start the grid at ``model_time_s``."""
        if grid.step_s == self.grid.step_s and grid.substeps == self.grid.substeps:
            self.grid.t0, self.grid.index = grid.t0, grid.index
            self.grid.model_time = grid.model_time
        else:
            self.grid.start(model_time_s)

    def _replay_new(self) -> bool:
        """Re-propagate the history since the alignment with the new model; False if it fails."""
        alert = self.config.alert
        hold = ImuHold(self.config.mat_bi, self.config.heading_from_imu)
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                replayed = self.history.replay_new(self._build_model, hold,
                                                   self.config.fix_mode, alert.probability)
            ok = _finite_state(replayed.models[0])
        except _MODEL_ERRORS:
            ok = False
        if not ok:
            return False
        self._model = replayed.models[0]
        for cov_en, radius in replayed.ticks:
            bound = self.hull.take(cov_en, radius)
            if _alert_quantity(alert, cov_en, radius, bound) >= alert.threshold_m:
                self.latch.raised = True
        return True

    def _take_coefficients(self, old_model: ErrorModel, old_config: EngineConfig) -> bool:
        """Give a copy of the old report model the new coefficients if only they changed."""
        new = self.config.make_model(self._kinematics())
        if not (isinstance(new, ReportModel) and isinstance(old_model, ReportModel)
                and np.array_equal(new.mat_bs, old_model.mat_bs)
                and np.array_equal(self.config.mat_bi, old_config.mat_bi)):
            return False
        coefficients = new.coefficients

        def rescaled(model: ErrorModel) -> ErrorModel:
            copy_ = model.copy()
            assert isinstance(copy_, ReportModel)
            copy_.set_coefficients(coefficients)
            return copy_
        self._model = rescaled(old_model)
        self._linearisation = None
        self.history.add_model(rescaled)
        return True

    def model_change_refusal(self, coefficients_only: bool) -> str | None:
        """Return why a change of the error model cannot be taken now (None: it can).

        ``coefficients_only``: only report-model source coefficients change
        (rescaled exactly without the history). Otherwise the history since
        the alignment must be held (:attr:`History.reaches_alignment`), and
        at most :data:`MAX_SHADOWS` older models may run beside.
        """
        if self._model is None:
            return None
        if len(self.shadows) >= MAX_SHADOWS:
            return (f'{len(self.shadows)} changes of the error model since the alignment: the '
                    'older models run beside the budget until the next alignment; call '
                    '~/realign first')
        if coefficients_only or self.history.reaches_alignment:
            return None
        return (f'the history since the alignment is longer than the {MAX_STEPS} steps kept: '
                'the new model\'s budget from the alignment is not known; call ~/realign '
                '(or change the model at the next alignment)')

    # -- what the input methods do -------------------------------------------------
    def _updated_now(self) -> None:
        self.grid.update_time = self.grid.model_time
        self.latch.updated()
        self.hull.restart()

    def _begin(self, source: str, stamp: float | None, values: Sequence[float],
               out: ResultBuilder, later: _Later) -> bool:
        """Check stamp and values of an auxiliary input; return True to take it now.

        A ``stamp`` of None (an input without a header) is taken at the
        engine's clock and skips the order check. Once there is an IMU time
        base, an auxiliary input never moves the clock past it: one stamped
        ahead of the clock waits (:meth:`_wait`), and ``later(engine, out)``
        takes it when an IMU sample reaches its stamp, with the engine that
        holds it then (a parameter change hands the waiting inputs on) (this call then returns True
        without checking again).
        """
        if self._replaying:  # a waiting input whose time has come, checked when it came
            self._replaying = False
            assert stamp is not None
            self._clock_to(source, stamp, out)
            return True
        if not all(math.isfinite(v) for v in values):
            out.refuse(source, 'non_finite', f'{source} value is NaN or Inf')
            return False
        if stamp is None:
            out.accept(source)
            return True
        reason = self._stamp_problem(source, stamp)
        if reason is not None:
            out.refuse(source, *reason)
            return False
        if math.isfinite(self.guard.time_base) and stamp > max(self._now, self.guard.time_base):
            return self._wait(source, stamp, out, later)
        out.accept(source)
        self._clock_to(source, stamp, out)
        return True

    def _wait(self, source: str, stamp: float, out: ResultBuilder,
              later: _Later) -> bool:
        """Keep an input stamped ahead of the IMU time base until the IMU reaches it.

        At most :data:`AHEAD_QUEUE` wait, the earliest: a later one is
        refused (``queue_full``), an earlier one takes the place of the
        latest (counted ``queue.evicted``). Returns False (not taken now).
        """
        ahead = self._ahead
        if len(ahead) >= AHEAD_QUEUE:
            if stamp >= ahead[-1][0]:
                out.refuse(source, 'queue_full',
                           f'{source} stamp {stamp!r} ahead of the IMU time '
                           f'{self.guard.time_base!r}: {AHEAD_QUEUE} inputs wait already')
                return False
            ahead.pop()
            out.count('queue.evicted')
        out.accept(source)
        out.count('queue.waited')
        self._arrivals += 1
        bisect.insort(ahead, (stamp, self._arrivals, later), key=lambda w: (w[0], w[1]))
        return False

    def _take_waiting(self, stamp: float, out: ResultBuilder) -> None:
        """Take the waiting inputs stamped at or before ``stamp`` (an IMU sample's), in order."""
        ahead = self._ahead
        while ahead and ahead[0][0] <= stamp:
            later = ahead.pop(0)[2]
            self._replaying = True
            later(self, out)
            self._replaying = False

    def _stamp_problem(self, source: str, stamp: float) -> tuple[str, str] | None:
        """Check a stamp: too far from the clock or the IMU, then the order rule.

        The order rule remembers an accepted stamp.
        """
        limit = self.config.max_future_s
        if math.isfinite(stamp) and math.isfinite(self._now) and stamp - self._now > limit:
            return 'future_stamp', (f'{source} stamp {stamp!r} is {stamp - self._now:.6g} s '
                                    f'ahead of the clock {self._now!r} (max_future_s = '
                                    f'{limit:g} s)')
        base = self.guard.time_base
        if source != 'imu' and math.isfinite(base) and math.isfinite(stamp):
            if stamp - base > limit:
                return 'future_stamp', (f'{source} stamp {stamp!r} is {stamp - base:.6g} s '
                                        f'ahead of the IMU time {base!r} (max_future_s = '
                                        f'{limit:g} s)')
            if base - stamp > limit:
                return 'stale_stamp', (f'{source} stamp {stamp!r} is {base - stamp:.6g} s '
                                       f'behind the IMU time {base!r} (max_future_s = '
                                       f'{limit:g} s)')
        reason = self.guard.problem(source, stamp)
        if reason is not None:
            return reason, self.guard.describe(source, stamp)
        return None

    def _clock_to(self, source: str, stamp: float, out: ResultBuilder) -> None:
        """Move the clock to an accepted stamp, or count it late.

        After a reset, the first IMU sample (or any input before one) moves
        the time base back if the clock ran ahead.
        """
        if self._rebase and (source == 'imu' or not math.isfinite(self.guard.time_base)):
            self._rebase_to(stamp)
        if self._align_next and self._heading is not None:
            self._align_next = False
            if self._speed_t is not None:
                self._speed_t = min(self._speed_t, stamp)
            self._start(stamp, out)
        if stamp < self._now:
            out.count(f'{source}.late')
        else:
            self._advance(stamp, out)

    def _rebase_to(self, stamp: float) -> None:
        """After a reset: move the time base back to ``stamp`` if the clock ran ahead."""
        self._check()  # the unchecked steps keep their model times (none after a reset)
        self._rebase = False
        shift = stamp - self.grid.model_time
        if shift >= 0:
            return
        self.history.clear()  # its stamps are on the old time base
        grid = self.grid
        grid.t0 += shift
        grid.model_time = stamp
        grid.update_time = stamp
        self._now = stamp
        if self._speed_t is not None:
            self._speed_t = min(self._speed_t, stamp)

    def _take_heading(self, stamp: float | None, heading_rad: float,
                      out: ResultBuilder) -> None:
        if not self._begin('heading', stamp, [heading_rad], out,
                           lambda engine, later: engine._take_heading(stamp, heading_rad, later)):
            return
        if not 0.0 <= heading_rad < 2.0 * math.pi:
            out.count('heading.heading_wrapped')
            heading_rad = heading_rad % (2.0 * math.pi)
        self._heading = float(heading_rad)
        at = self._now if stamp is None else stamp
        if self._model is None and math.isfinite(at):
            self._start(at, out)

    def _take_speed(self, stamp: float | None, speed_mps: float, out: ResultBuilder) -> None:
        if math.isfinite(speed_mps) and not 0.0 <= speed_mps <= self.config.speed_max_mps:
            out.refuse('speed', 'speed_out_of_range',
                       f'speed {speed_mps:g} m/s outside [0, {self.config.speed_max_mps:g}]')
        elif self._begin('speed', stamp, [speed_mps], out,
                         lambda engine, later: engine._take_speed(stamp, speed_mps, later)):
            self._speed = float(speed_mps)
            self._speed_t = self._now if stamp is None else max(stamp, self._now)

    def _take_imu(self, stamp: float, quaternion: tuple[float, ...] | None,
                  omega: tuple[float, ...] | None, force: tuple[float, ...] | None,
                  out: ResultBuilder) -> None:
        problem = imu_sample_problem(quaternion, omega, force, self.limits)
        if problem is None and not math.isfinite(stamp):
            problem = 'non_finite', 'IMU stamp is NaN or Inf'
        if problem is None:
            self._first_imu_base(stamp, out)
            problem = self._stamp_problem('imu', stamp)
            if problem is None:
                self._off_base = None
            elif self._new_time_base(stamp, out):
                problem = None
        if problem is not None:
            out.refuse('imu', *problem)
            return
        out.accept('imu')
        self._take_waiting(stamp, out)
        self._clock_to('imu', stamp, out)
        self.hold.store(quaternion, omega, force)
        if self.config.heading_from_imu and self.hold.quaternion is not None \
                and self._model is None:
            self._refresh_imu()
            self._start(max(stamp, self._now), out)

    def _first_imu_base(self, stamp: float, out: ResultBuilder) -> None:
        """Make the first IMU sample the time base of a clock other inputs set before.

        Without an IMU before (the evaluation tools align from a reference),
        auxiliary stamps set the clock; the first IMU sample more than
        ``max_dt_s`` from it moves the clock (and the budget, kept) to the
        IMU's time (counted ``time_base.moved``), so that an auxiliary stamp
        of 0 or of days ago never holds the IMU off.
        """
        if math.isfinite(self.guard.time_base) or not math.isfinite(self._now) \
                or abs(stamp - self._now) <= self.config.max_dt_s:
            return
        self._shift_time_base(stamp)
        self.guard = self.guard.forget()
        out.count('time_base.moved')

    def _new_time_base(self, stamp: float, out: ResultBuilder) -> bool:
        """Judge whether an IMU sample the stamp checks refused starts a new time base.

        A sample more than ``max_dt_s`` behind the IMU time base or more
        than ``max_future_s`` ahead of the clock starts a run; after
        :data:`NEW_BASE_SAMPLES` such samples, each within ``max_dt_s`` after
        the one before, the last is the new time base: the budget is kept,
        the clock moves to it, the other inputs' order checks restart, the
        waiting inputs are dropped, and ``update_needed`` is held with ERROR
        until a fix, reset or realign (counted ``time_base.discontinuity``).
        Returns True if ``stamp`` became the time base (the sample is taken).
        """
        config, base = self.config, self.guard.time_base
        off = base - stamp > config.max_dt_s or stamp - self._now > config.max_future_s
        if not (off and math.isfinite(base) and math.isfinite(self._now)):
            self._off_base = None
            return False
        run = self._off_base
        count = 1
        if run is not None and 0.0 < stamp - run[0] <= config.max_dt_s:
            count = run[1] + 1
        if count < NEW_BASE_SAMPLES:
            self._off_base = (stamp, count)
            return False
        self._off_base = None
        self._shift_time_base(stamp)
        self.guard = StampGuard()
        self.guard.accept('imu', stamp)
        if self._ahead:
            out.count('queue.dropped', len(self._ahead))
            self._ahead = []
        out.count('time_base.discontinuity')
        self.latch.hold(f'IMU stamps jumped from {base!r} s to {stamp!r} s (a new bag or a '
                        'restarted driver): the budget is kept on the new time base; '
                        'update needed until a fix or ~/realign')
        return True

    def _shift_time_base(self, stamp: float) -> None:
        """Move the clock, the grid and the held speed's stamp so that the clock is ``stamp``."""
        self._check()  # the unchecked steps keep their model times (none after this)
        shift = stamp - self._now
        grid = self.grid
        grid.t0 += shift
        grid.model_time += shift
        grid.update_time += shift
        self._now = stamp
        if self._speed_t is not None:
            self._speed_t += shift

    # -- propagation ---------------------------------------------------------------
    def _refresh_imu(self) -> None:
        heading = self.hold.refresh()
        if heading is not None:
            self._heading = heading

    def _kinematics(self) -> Kinematics:
        if self.hold.dirty:
            self._refresh_imu()
        kin, speed_assumed = self._kinematics_of(self.hold, self._heading)
        if speed_assumed:
            self._flags.add('speed_assumed_max')
        return kin

    def _kinematics_of(self, hold: ImuHold,
                       heading: float | None) -> tuple[Kinematics, bool]:
        """Return the kinematics of ``hold`` (refreshed) and ``heading`` at the model time.

        Also whether the speed is the assumed ``speed.max_mps`` (none within
        ``speed.hold_s``).
        """
        speed, speed_assumed = self._speed, False
        if self._speed_t is None or \
                self.grid.model_time - self._speed_t > self.config.speed_hold_s:
            speed, speed_assumed = self.config.speed_max_mps, True
        assert heading is not None and speed is not None
        return Kinematics(heading_rad=heading, speed_mps=float(speed),
                          mat_lb=self._mat_lb(heading, hold.tilt), omega_ib_b=hold.omega_b,
                          f_ib_b=hold.force_b, temperature_c=self._temperature), speed_assumed

    def _mat_lb(self, heading_rad: float,
                tilt: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return ``mat_lb`` of the heading and the hold's tilt, kept while neither changes.

        The kept matrix is read-only: every :class:`Kinematics` built from
        the same inputs shares it.
        """
        kept = self._kept_mat_lb
        if kept is not None and kept[0] == heading_rad and kept[1] is tilt:
            return kept[2]
        mat_lb = mat_lb_from_heading(heading_rad) @ tilt
        mat_lb.flags.writeable = False
        self._kept_mat_lb = (heading_rad, tilt, mat_lb)
        return mat_lb

    def _start(self, stamp: float, out: ResultBuilder) -> None:
        self.grid.start(stamp)
        self._now = max(self._now, stamp)
        if self.hold.dirty:
            self._refresh_imu()
        # built at the alignment instant: no time is propagated on an assumed speed, so the
        # speed that comes with the heading at that instant is not flagged as missing
        kin, _ = self._kinematics_of(self.hold, self._heading)
        self._model = self._build_model(kin)
        self.shadows = []
        self.history.start(stamp, kin, self._raw(), [self._model])
        out.count('aligned')
        out.aligned_at = self._linearisation

    def _step_to(self, stamp: float) -> None:
        """Propagate from the model time to ``stamp`` (not past the next grid point).

        The grid steps before are checked first; this partial step is not
        (the next grid step's check sees it).
        """
        dt = stamp - self.grid.model_time
        model = self.model
        if dt > 0 and model is not None:
            kin = self._kinematics()
            model.propagate(dt, kin)
            for shadow in self.shadows:
                shadow.propagate(dt, kin)
            self.history.step(self.grid.model_time, stamp, dt, kin, self._raw())
            self.grid.model_time = stamp

    def _advance(self, stamp: float, out: ResultBuilder) -> None:
        """Move the clock to ``stamp``, propagating over every grid point passed."""
        model = self._model
        if model is not None and stamp - self._now > self.config.max_dt_s \
                and math.isfinite(self._now):
            out.count('time_jump')
            self._flags.add('time_jump')
        self._now = max(self._now, stamp)
        if model is None:
            return
        grid = self.grid
        if stamp - grid.model_time > self.config.max_dt_s:
            self._jump(stamp, out)
        while grid.next_point() <= stamp:
            target, step, tick = grid.next_step()
            kin = self._kinematics()
            self._propagate(step, kin)
            self._record(step, kin, target)
            grid.model_time = target
            if tick:
                out.snapshots.append(self._snapshot(kin))
                self.history.tick(target, self._models())
            elif grid.index % grid.substeps == grid.substeps - 1:
                # the steps since the last tick are applied here, at once, so that the
                # tick's own read-out (its latency in the node) applies one step only
                self._check()

    def _jump(self, stamp: float, out: ResultBuilder) -> None:
        """Propagate across a gap to its last publish tick in a few large exact steps.

        The held inputs do not change inside a gap; only the speed hold may
        expire, so there are at most two steps (held speed, then
        ``speed_max_mps``), each exact for its constant kinematics, and one
        snapshot at the tick.
        """
        grid = self.grid
        index = int(math.floor((stamp - grid.t0) / grid.step_s))
        while index > grid.index and grid.point(index) > stamp:  # rounding
            index -= 1
        tick = index - index % grid.substeps
        if tick <= grid.index + grid.substeps:
            return  # a short gap: the grid steps cost no more than a jump
        kin = self._kinematics()
        while grid.index < tick:
            end = tick
            expiry = self._speed_expiry_index()
            if grid.index < expiry < end:
                end = expiry
            target = grid.point(end)
            self._propagate(target - grid.model_time, kin)
            self._record(target - grid.model_time, kin, target)
            grid.index, grid.model_time = end, target
            kin = self._kinematics()
        out.snapshots.append(self._snapshot(kin))
        self.history.tick(grid.model_time, self._models())

    def _speed_expiry_index(self) -> int:
        """Return the first grid index at which the held speed is no longer used."""
        if self._speed_t is None:
            return -1
        grid = self.grid
        expiry = self._speed_t + self.config.speed_hold_s
        return int(math.floor((expiry - grid.t0) / grid.step_s)) + 1

    def _record(self, step_s: float, kin: Kinematics, end_s: float) -> None:
        """Give a grid step (model time to ``end_s``) to the shadow models and the history."""
        with np.errstate(over='ignore', invalid='ignore'):
            for shadow in self.shadows:
                shadow.propagate(step_s, kin)
        self.history.step(self.grid.model_time, end_s, step_s, kin, self._raw())

    def _propagate(self, step_s: float, kin: Kinematics) -> None:
        """Propagate the model by ``step_s`` without reading it; :meth:`_check` reads it.

        A step that raises is checked at once (redone with the steps before it).
        """
        model = self._model
        assert model is not None
        if not self._unchecked:
            self._model_before = model.copy()
        self._unchecked.append((step_s, kin, self.grid.model_time))
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                model.propagate(step_s, kin)
        except _MODEL_ERRORS:
            self._redo()

    def _check(self) -> None:
        """Check the steps propagated since the last check: one read if all went well.

        A non-finite position covariance (or a read that raises) sends the
        budget back to the model before them (:meth:`_redo`).
        """
        if not self._unchecked:
            return
        assert self._model is not None
        if _finite_state(self._model):
            self._unchecked, self._model_before = [], None
        else:
            self._redo()

    def _redo(self) -> None:
        """Redo the unchecked steps one by one from the model before them, each checked."""
        steps, before = self._unchecked, self._model_before
        self._unchecked, self._model_before = [], None
        assert before is not None
        self._model = before
        for step_s, kin, model_time in steps:
            self._propagate_checked(step_s, kin, model_time)

    def _propagate_checked(self, step_s: float, kin: Kinematics, model_time: float) -> None:
        """Propagate by ``step_s`` from ``model_time`` (s) and check; an internal error restarts.

        The restart is at ``model_time`` (the step's start) with ``kin``.
        """
        model = self._model
        assert model is not None
        good = model.copy()
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                model.propagate(step_s, kin)
        except _MODEL_ERRORS:
            ok = False
        else:
            ok = _finite_state(model)
        if not ok:
            self._model = good
            self._internal_error(kin, model_time)

    def _internal_error(self, kin: Kinematics, model_time: float) -> None:
        """Count a non-finite state at ``model_time`` (s); the last good budget is kept.

        The caller has put back the model before the failing step (the
        step is not applied: the budget does not shrink, it stops growing),
        so ``update_needed`` is held raised, with ERROR, until a fix, reset
        or realign; nothing restarts from alignment.
        """
        self.latch.hold(f'internal error at {model_time!r} s: the error-model covariance '
                        'became non-finite; the last good budget is kept; update needed '
                        'until a fix or ~/realign')
        self.history.clear()
        self.shadows = [shadow for shadow in self.shadows if _finite_state(shadow)]
        self._flags.add('internal_error')
        self.tally.add(FeedResult(counts={'internal.non_finite_covariance': 1}))

    # -- read-out ------------------------------------------------------------------
    def _snapshot(self, kin: Kinematics) -> Snapshot:
        """Return the snapshot at the model time; a non-finite read-out is an internal error."""
        self._check()
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                snapshot = self._read_out(kin)
            if math.isfinite(snapshot.radius_m) and math.isfinite(snapshot.bound_m) \
                    and not math.isnan(snapshot.time_to_update_s):
                self._last_good = snapshot
                return snapshot
        except (ArithmeticError, ValueError, np.linalg.LinAlgError):
            pass
        grid, good = self.grid, self._last_good
        self._internal_error(kin, grid.model_time)
        if good is None:  # nothing published since alignment: restart it here
            self._model = self._build_model(kin)
            self._updated_now()
            return self._read_out(kin)
        # the last good budget, at this time, update needed
        flags = tuple(sorted(self._flags | set(good.flags)))
        self._flags = set()
        return replace(good, stamp_s=grid.model_time,
                       elapsed_s=grid.model_time - grid.update_time, update_needed=True,
                       flags=flags)

    def _forecast_kinematics(self, model: ErrorModel, kin: Kinematics) -> Kinematics:
        """Return the kinematics the forecast holds: the unaccelerated motion, rounded.

        For a model whose dynamics read the specific force and rate, the tick's
        raw IMU sample (vibration included) is not held for the look-ahead:
        :func:`~navprop_ros.core.engine.held_motion.held_kinematics` at the
        linearisation point; other models get ``kin``.
        """
        if not model.forecast_holds_motion:
            return kin
        where = self._linearisation or self._where()
        return held_kinematics(kin, lat_rad=math.radians(where.latitude_deg),
                               alt_m=where.altitude_m)

    def prepare_forecast(self) -> None:
        """Do the forecast's once-per-kinematics work now, before a tick needs it.

        The full model builds its forecast plan
        (:class:`~navprop_ros.core.models.full_forecast.ForecastPlan`, some
        milliseconds) at the first tick that holds new kinematics: after
        alignment, the first tick. The live node calls this just before that
        tick, outside its latency. Nothing the budget reads changes: the
        kinematics are those the next step would take (:meth:`_kinematics_now`,
        on a copy of the hold, no flag raised), and the plan is a cache keyed
        by them, so the numbers are the same with or without this call (a plan
        for kinematics that change before the tick is merely not used). Only
        the plan is built (``forecast_plan``): the error state is not read.
        """
        model = self._model  # not read: no check
        build = getattr(model, 'forecast_plan', None)
        if model is None or not model.forecast_holds_motion or build is None:
            return
        build(self._forecast_kinematics(model, self._kinematics_now()), self._horizons)

    def _kinematics_now(self) -> Kinematics:
        """Return what :meth:`_kinematics` would at the model time, raising no flag.

        The hold is refreshed on a copy, so the engine's stays as it is (only
        the ``mat_lb`` cache may take the copy's matrix: the same bits).
        """
        hold, heading = self.hold, self._heading
        if hold.dirty:
            hold = copy.copy(hold)  # refresh() assigns new arrays: the engine's hold stays
            from_imu = hold.refresh()
            heading = heading if from_imu is None else from_imu
        return self._kinematics_of(hold, heading)[0]

    def _published(self) -> tuple[ErrorModel, NDArray[np.float64], NDArray[np.float64], float,
                                  float]:
        """Return the published covariances, radius and level, and the model of the terms.

        Without shadows, the model's. With shadows (the models before a
        change of the error model), position and attitude covariances that
        hold each model's in every direction
        (:func:`~navprop_ros.core.statistics.dominance.dominating_covariance`),
        so the radius and the protection level (NaN when ``integrity.risk``
        is 0) hold each model's too; the terms are those of the model with the
        largest radius. A model whose covariance is not finite is returned
        alone (the engine's check reports it). One covariance per model per tick.
        """
        probability, risk = self.config.alert.probability, self.config.alert.risk
        models = self._models()
        covariances = [model.covariances() for model in models]
        radii = [horizontal_radius(cov_pos, probability) for cov_pos, _ in covariances]
        broken = [k for k, radius in enumerate(radii) if not math.isfinite(radius)]
        largest = broken[0] if broken else int(np.argmax(radii))
        if broken or len(models) == 1:
            cov_pos, cov_att = covariances[largest]
            radius = radii[largest]
        else:
            cov_pos = dominating_covariance([c[0] for c in covariances])
            cov_att = dominating_covariance([c[1] for c in covariances])
            radius = horizontal_radius(cov_pos, probability)
        level = protection_level(cov_pos, risk) if risk > 0.0 and math.isfinite(radius) \
            else math.nan
        return models[largest], cov_pos, cov_att, radius, level

    def _time_to_update(self, kin: Kinematics, quantity: float) -> float:
        """Return the earliest forecast time to the threshold of the model and the shadows."""
        alert = self.config.alert
        return min(time_to_threshold(model, self._forecast_kinematics(model, kin),
                                     self._horizons, alert, quantity)
                   for model in self._models())

    def _read_out(self, kin: Kinematics) -> Snapshot:
        alert = self.config.alert
        model, cov_pos, cov_att, radius, level = self._published()
        bound = self.hull.take(cov_pos[:2, :2], radius)
        quantity = {'bound': bound, 'radius': radius, 'protection_level': level}[alert.quantity]
        ttu = self._time_to_update(kin, quantity)
        raised = self.latch.judge(quantity, ttu)
        variances = model.term_variances()
        # sqrt(max(0, v)) of each at once (NaN and -0 to 0, as max would)
        sigmas = np.sqrt(np.where(variances > 0.0, variances, 0.0)).tolist()
        contributions = dict(zip(model.term_names, sigmas))
        flags = tuple(sorted(self._flags))
        self._flags = set()
        grid = self.grid
        return Snapshot(stamp_s=grid.model_time, elapsed_s=grid.model_time - grid.update_time,
                        cov_pos=cov_pos, cov_att=cov_att, radius_m=radius,
                        bound_m=bound, time_to_update_s=ttu, update_needed=raised,
                        terms=contributions, heading_rad=kin.heading_rad,
                        speed_mps=kin.speed_mps, flags=flags,
                        linearisation=self._linearisation, protection_level_m=level)
