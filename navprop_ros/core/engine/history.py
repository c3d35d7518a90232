# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine's bounded history: late fixes applied at their stamp, models re-propagated.

The engine records every propagation step it applies (its start and end, the
kinematics it held and the raw IMU sample behind them, whether it ends on a
publish tick) and every position update (a fix or a reset) in a
:class:`History`, and at publish ticks it keeps copies of its models
(checkpoints) covering ``fix.max_age_s`` behind its clock.

- A **late fix** (stamped before the model time) within ``fix.max_age_s``
  is applied at its stamp (:meth:`History.replay_fix`): the models are
  restored from the last checkpoint at or before the stamp, propagated to
  the stamp (splitting the step it falls in, with that step's kinematics),
  updated with the fix, and the recorded steps and updates after it are
  re-applied up to now. The result is the budget of an engine that got the
  fix on time. An older fix is refused by the engine (``fix.too_old``).
- A **parameter change** of the error model re-propagates the history since
  the last alignment with the new model (:meth:`History.replay_new`): the
  kinematics are rebuilt from the raw IMU samples with the new mounting, so
  the result is the budget of an engine built with the new parameters from
  the start. The history reaches back to the alignment while it holds at
  most :data:`MAX_STEPS` steps (:attr:`History.reaches_alignment`).

The ticks replayed after the last update give the elapsed bound's radii
(:class:`Replayed`).
"""

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.statistics.probability import horizontal_radius

__all__ = ['History', 'Replayed', 'Step', 'Update', 'MAX_STEPS', 'RawImu']

#: most steps kept since the alignment (an hour at the default 10 steps per second); beyond
#: it the oldest are dropped down to the late-fix window and the alignment is forgotten
MAX_STEPS = 36_000

#: the held IMU sample behind a step: quaternion, rate and force as given (IMU frame)
RawImu = tuple[tuple[float, ...] | None, tuple[float, ...] | None, tuple[float, ...] | None]


@dataclass(frozen=True)
class Step:
    """One propagation step: from ``start_s`` to ``end_s`` holding ``kin``.

    Attributes
    ----------
    start_s, end_s : float
        The step's bounds, s.
    dt_s : float
        The length propagated (the grid's cached step or ``end_s - start_s``), s.
    kin : Kinematics
        The kinematics held.
    raw : RawImu
        The IMU sample ``kin`` was built from.
    tick : bool
        The step ends on a publish tick.
    """

    start_s: float
    end_s: float
    dt_s: float
    kin: Kinematics
    raw: RawImu
    tick: bool = False


@dataclass(frozen=True)
class Update:
    """A position update (fix or reset) at ``stamp_s`` with covariance ``cov`` (3, 3), m^2."""

    stamp_s: float
    cov: NDArray[np.float64]


Event = Step | Update


@dataclass
class Replayed:
    """What a replay gives.

    Attributes
    ----------
    models : list of ErrorModel
        The models at the end of the history, in the order given.
    ticks : list of (ndarray (2, 2), float)
        The published east-north covariance and radius of each tick after the
        last update replayed (the largest radius of the models).
    update_s : float or None
        The stamp of the last update replayed (None: none).
    """

    models: list[ErrorModel]
    ticks: list[tuple[NDArray[np.float64], float]] = field(default_factory=list)
    update_s: float | None = None


@dataclass
class _Checkpoint:
    """Copies of the models at ``time_s``, before event ``index``."""

    index: int
    time_s: float
    models: list[ErrorModel]


def _published(models: list[ErrorModel],
               probability: float) -> tuple[NDArray[np.float64], float]:
    """Return the east-north covariance and radius of the model with the largest radius."""
    best: tuple[NDArray[np.float64], float] | None = None
    for model in models:
        cov_en = model.position_covariance()[:2, :2]
        radius = horizontal_radius(cov_en, probability)
        if best is None or radius > best[1]:
            best = (cov_en, radius)
    assert best is not None
    return best


class _Walk:
    """Apply events to models, recording the ticks after the last update."""

    def __init__(self, models: list[ErrorModel], mode: str, probability: float) -> None:
        self.models = models
        self.mode = mode
        self.probability = probability
        self.out = Replayed(models=models)

    def propagate(self, dt_s: float, kin: Kinematics) -> None:
        if dt_s > 0:
            for model in self.models:
                model.propagate(dt_s, kin)

    def step(self, step: Step, kin: Kinematics) -> None:
        self.propagate(step.dt_s, kin)
        if step.tick:
            self.tick()

    def tick(self) -> None:
        self.out.ticks.append(_published(self.models, self.probability))

    def update(self, event: Update) -> None:
        for model in self.models:
            model.reset_position(event.cov, mode=self.mode)
        self.out.ticks = []
        self.out.update_s = event.stamp_s


class History:
    """The steps and updates since the alignment, and checkpoints of the models.

    Parameters
    ----------
    max_age_s : float
        ``fix.max_age_s``: how far behind the clock a late fix is still
        applied at its stamp, s (0: none).
    checkpoint_s : float
        Least model time between two checkpoints, s.
    max_steps : int
        Most steps kept since the alignment (:data:`MAX_STEPS`).
    """

    def __init__(self, max_age_s: float, checkpoint_s: float = 1.0,
                 max_steps: int = MAX_STEPS) -> None:
        self.max_age_s = float(max_age_s)
        self.checkpoint_s = float(checkpoint_s)
        self.max_steps = int(max_steps)
        self.clear()

    def clear(self) -> None:
        """Forget everything (a clock rebase, an internal error): no replay until rebuilt."""
        self.events: list[Event] = []
        self.checkpoints: list[_Checkpoint] = []
        self._alignment: tuple[float, Kinematics, RawImu] | None = None

    # -- recording -------------------------------------------------------------------
    def start(self, stamp_s: float, kin: Kinematics, raw: RawImu,
              models: list[ErrorModel]) -> None:
        """Start at an alignment at ``stamp_s`` with ``kin`` (built from ``raw``)."""
        self.clear()
        self._alignment = (stamp_s, kin, raw)
        self.checkpoints.append(_Checkpoint(0, stamp_s, [m.copy() for m in models]))

    @property
    def reaches_alignment(self) -> bool:
        """Return True if every step since the last alignment is held."""
        return self._alignment is not None

    def step(self, start_s: float, end_s: float, dt_s: float, kin: Kinematics,
             raw: RawImu) -> None:
        """Record a step applied to the models."""
        self.events.append(Step(start_s, end_s, dt_s, kin, raw))

    def update(self, stamp_s: float, cov: NDArray[np.float64]) -> None:
        """Record a position update applied to the models at ``stamp_s``."""
        self.events.append(Update(stamp_s, np.array(cov, dtype=np.float64)))

    def tick(self, time_s: float, models: list[ErrorModel]) -> None:
        """Mark the last step as ending on a publish tick; keep a checkpoint if one is due."""
        events = self.events
        if events and isinstance(events[-1], Step) and not events[-1].tick:
            last = events[-1]
            events[-1] = Step(last.start_s, last.end_s, last.dt_s, last.kin, last.raw, True)
        if self.checkpoints and time_s - self.checkpoints[-1].time_s < self.checkpoint_s:
            return
        self.checkpoints.append(_Checkpoint(len(events), time_s, [m.copy() for m in models]))
        self._prune(time_s)

    def _prune(self, now_s: float) -> None:
        """Drop the checkpoints (and, past :attr:`max_steps`, the steps) no fix can need."""
        cps = self.checkpoints
        keep = 0
        for k, cp in enumerate(cps):
            if cp.time_s <= now_s - self.max_age_s:
                keep = k
        if keep:
            del cps[:keep]
        if len(self.events) <= self.max_steps and self._alignment is not None:
            return
        self._alignment = None
        drop = cps[0].index
        if drop:
            del self.events[:drop]
            for cp in cps:
                cp.index -= drop

    # -- late fixes --------------------------------------------------------------------
    def covers(self, stamp_s: float, now_s: float) -> bool:
        """Return True if a fix at ``stamp_s`` can be applied at its stamp (clock ``now_s``)."""
        return bool(self.checkpoints) and now_s - stamp_s <= self.max_age_s \
            and stamp_s >= self.checkpoints[0].time_s

    def oldest_s(self) -> float:
        """Return the oldest stamp a late fix may have (-inf: none can be applied)."""
        if not self.checkpoints:
            return math.inf
        return self.checkpoints[0].time_s

    def replay_fix(self, stamp_s: float, cov: NDArray[np.float64], mode: str,
                   probability: float) -> Replayed:
        """Apply a fix at ``stamp_s`` (:meth:`covers`) and re-apply what came after.

        The history then holds the fix, and the checkpoints after it hold
        the replayed models. Returns the models at the end (copies: the
        engine's own are not touched until it takes them).
        """
        cps = self.checkpoints
        first = max(k for k, cp in enumerate(cps) if cp.time_s <= stamp_s)
        start = cps[first]
        walk = _Walk([m.copy() for m in start.models], mode, probability)
        later = {cp.index: cp for cp in cps[first + 1:]}
        done = self.events[:start.index]
        new_cps = cps[:first + 1]
        fix: Update | None = Update(stamp_s, np.array(cov, dtype=np.float64))
        for index in range(start.index, len(self.events)):
            if index in later:
                new_cps.append(_Checkpoint(len(done), later[index].time_s,
                                           [m.copy() for m in walk.models]))
            event = self.events[index]
            if fix is not None and _after(event, stamp_s):
                self._insert(walk, event, fix, done)
                fix = None
                continue
            _apply(walk, event)
            done.append(event)
        if fix is not None:  # at the end of the recorded steps
            walk.update(fix)
            done.append(fix)
        self.events, self.checkpoints = done, new_cps
        return walk.out

    @staticmethod
    def _insert(walk: _Walk, event: Event, fix: Update, done: list[Event]) -> None:
        """Apply ``fix`` before ``event`` (splitting a step it falls in); then ``event``."""
        stamp = fix.stamp_s
        if isinstance(event, Step) and event.start_s < stamp:
            head = Step(event.start_s, stamp, stamp - event.start_s, event.kin, event.raw)
            walk.propagate(head.dt_s, head.kin)
            done.append(head)
            event = Step(stamp, event.end_s, event.end_s - stamp, event.kin, event.raw,
                         event.tick)
        walk.update(fix)
        done.append(fix)
        _apply(walk, event)
        done.append(event)

    # -- parameter changes -----------------------------------------------------------
    def replay_new(self, build: Callable[[Kinematics], ErrorModel], hold: ImuHold,
                   mode: str, probability: float) -> Replayed:
        """Re-propagate from the alignment with a new model (:attr:`reaches_alignment`).

        Parameters
        ----------
        build : callable
            ``build(kin)``: the new model at alignment.
        hold : ImuHold
            A fresh hold with the new mounting: the kinematics are rebuilt
            from the raw samples through it.
        mode : str
            ``fix.mode``.
        probability : float
            The alert probability (the ticks' radii).

        Returns
        -------
        Replayed
            The new model at the end; each checkpoint gets a copy of it at
            its time, first among its models.
        """
        assert self._alignment is not None
        _, kin0, raw0 = self._alignment
        walk = _Walk([build(_rebuild(kin0, raw0, hold))], mode, probability)
        at = {cp.index: cp for cp in self.checkpoints}
        for index, event in enumerate(self.events):
            if index in at:
                at.pop(index).models.insert(0, walk.models[0].copy())
            if isinstance(event, Step):
                walk.step(event, _rebuild(event.kin, event.raw, hold))
            else:
                walk.update(event)
        for cp in at.values():
            cp.models.insert(0, walk.models[0].copy())
        return walk.out

    def add_model(self, make: Callable[[ErrorModel], ErrorModel]) -> None:
        """Put ``make(first model)`` first in every checkpoint (a model derived from it)."""
        for cp in self.checkpoints:
            cp.models.insert(0, make(cp.models[0]))


def _after(event: Event, stamp_s: float) -> bool:
    """Return True if a fix at ``stamp_s`` comes before ``event`` ends (or in it)."""
    if isinstance(event, Step):
        return event.end_s > stamp_s
    return event.stamp_s > stamp_s


def _apply(walk: _Walk, event: Event) -> None:
    if isinstance(event, Step):
        walk.step(event, event.kin)
    else:
        walk.update(event)


def _rebuild(kin: Kinematics, raw: RawImu, hold: ImuHold) -> Kinematics:
    """Return ``kin`` rebuilt from its raw IMU sample through ``hold`` (a new mounting)."""
    hold.store(*raw)
    heading = hold.refresh()
    if heading is None:
        heading = kin.heading_rad
    return Kinematics(heading_rad=heading, speed_mps=kin.speed_mps,
                      mat_lb=mat_lb_from_heading(heading) @ hold.tilt, omega_ib_b=hold.omega_b,
                      f_ib_b=hold.force_b, temperature_c=kin.temperature_c)
