# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine's bounded history: late fixes applied at their stamp, models re-propagated.

The engine records every propagation step it applies (its start and end,
the heading, speed and temperature it held, the raw IMU sample, whether it
ends on a publish tick; one row of floats each, :data:`ROW` of them) and
every position update (a fix or a reset) in a :class:`History`, and at
publish ticks it keeps copies of its models (checkpoints) covering
``fix.max_age_s`` behind its clock. A step's kinematics are rebuilt from
its row through an :class:`~navprop_ros.core.engine.imu_hold.ImuHold`, by
the engine's own formula, so they are the same bits as the engine's.

- A **late fix** (stamped before the model time) within ``fix.max_age_s``
  is applied at its stamp (:meth:`History.replay_fix`): the models are
  restored from the last checkpoint at or before the stamp, propagated to
  the stamp (splitting the step it falls in, with that step's kinematics),
  updated with the fix, and the recorded steps and updates after it are
  re-applied up to now. The result is the budget of an engine that got the
  fix on time (exactly, but for the kinematics of the step it splits, which
  are that step's rather than those of the sample held at the stamp). An
  older fix is refused by the engine (``fix.too_old``).
- A **parameter change** of the error model re-propagates the history since
  the last alignment with the new model (:meth:`History.replay_new`),
  rebuilding the kinematics through a hold with the new mounting, so the
  result is the budget of an engine built with the new parameters from the
  start. The history reaches back to the alignment while it holds at most
  :data:`MAX_STEPS` steps (:attr:`History.reaches_alignment`).

The ticks replayed after the last update give the elapsed bound's radii
(:class:`Replayed`).
"""

import math
from array import array
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.statistics.probability import horizontal_radius

__all__ = ['History', 'Replayed', 'Update', 'MAX_STEPS', 'RawImu', 'ROW']

#: most steps kept since the alignment (20 minutes at the default 10 steps per second,
#: 1.6 MB; re-propagating them takes about 1.6 s with the full model, 3.5 s with the report
#: model); beyond it the oldest are dropped down to the late-fix window and the alignment is
#: forgotten
MAX_STEPS = 12_000

#: the held IMU sample behind a step: quaternion, rate and force as given (IMU frame)
RawImu = tuple[tuple[float, ...] | None, tuple[float, ...] | None, tuple[float, ...] | None]

#: floats per step: start, end, dt, heading, speed, temperature, tick, quaternion (4),
#: rate (3), force (3); NaN for an absent temperature or IMU field
ROW = 17
_START, _END, _DT, _TICK = 0, 1, 2, 6
_NAN = (math.nan,) * 4


@dataclass(frozen=True)
class Update:
    """A position update (fix or reset) with covariance ``cov`` (3, 3), m^2.

    It comes after ``step`` recorded steps (before step ``step``), at ``stamp_s``.
    """

    step: int
    stamp_s: float
    cov: NDArray[np.float64]


@dataclass
class Replayed:
    """What a replay gives.

    Attributes
    ----------
    models : list of ErrorModel
        The models at the end of the history, in the order given.
    ticks : list of (ndarray (2, 2), float)
        The published east-north covariance and radius of each tick after the
        last update replayed (of the model with the largest radius).
    update_s : float or None
        The stamp of the last update replayed (None: none).
    """

    models: list[ErrorModel]
    ticks: list[tuple[NDArray[np.float64], float]] = field(default_factory=list)
    update_s: float | None = None


@dataclass
class _Checkpoint:
    """Copies of the models at ``time_s``: before step ``step``, after ``updates`` updates."""

    step: int
    updates: int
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


def _field(values: list[float], at: int, size: int) -> tuple[float, ...] | None:
    part = values[at:at + size]
    return None if math.isnan(part[0]) else tuple(part)


def _kinematics(row: list[float], hold: ImuHold) -> Kinematics:
    """Return the kinematics of a step's row through ``hold`` (the engine's formula)."""
    hold.store(_field(row, 7, 4), _field(row, 11, 3), _field(row, 14, 3))
    heading = hold.refresh()
    if heading is None:
        heading = row[3]
    temperature = None if math.isnan(row[5]) else row[5]
    return Kinematics(heading_rad=heading, speed_mps=row[4],
                      mat_lb=mat_lb_from_heading(heading) @ hold.tilt, omega_ib_b=hold.omega_b,
                      f_ib_b=hold.force_b, temperature_c=temperature)


class _Walk:
    """Apply steps and updates to models, recording the ticks after the last update."""

    def __init__(self, models: list[ErrorModel], mode: str, probability: float,
                 hold: ImuHold) -> None:
        self.models = models
        self.mode = mode
        self.probability = probability
        self.hold = hold
        self.out = Replayed(models=models)

    def propagate(self, dt_s: float, kin: Kinematics) -> None:
        if dt_s > 0:
            for model in self.models:
                model.propagate(dt_s, kin)

    def step(self, row: list[float]) -> None:
        self.propagate(row[_DT], _kinematics(row, self.hold))
        if row[_TICK]:
            self.tick()

    def tick(self) -> None:
        self.out.ticks.append(_published(self.models, self.probability))

    def update(self, event: Update) -> None:
        for model in self.models:
            model.reset_position(event.cov, mode=self.mode)
        self.out.ticks = []
        self.out.update_s = event.stamp_s

    def copies(self) -> list[ErrorModel]:
        return [m.copy() for m in self.models]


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
        self.rows = array('d')
        self.updates: list[Update] = []
        self.checkpoints: list[_Checkpoint] = []
        self._alignment: list[float] | None = None

    @property
    def steps(self) -> int:
        """Return the number of steps held."""
        return len(self.rows) // ROW

    def _row(self, k: int) -> list[float]:
        return self.rows[k * ROW:(k + 1) * ROW].tolist()

    # -- recording -------------------------------------------------------------------
    def start(self, stamp_s: float, kin: Kinematics, raw: RawImu,
              models: list[ErrorModel]) -> None:
        """Start at an alignment at ``stamp_s`` with ``kin`` (built from ``raw``)."""
        self.clear()
        self._alignment = _pack(stamp_s, stamp_s, 0.0, kin, raw)
        self.checkpoints.append(_Checkpoint(0, 0, stamp_s, [m.copy() for m in models]))

    @property
    def reaches_alignment(self) -> bool:
        """Return True if every step since the last alignment is held."""
        return self._alignment is not None

    def step(self, start_s: float, end_s: float, dt_s: float, kin: Kinematics,
             raw: RawImu) -> None:
        """Record a step applied to the models (``kin`` built from ``raw``)."""
        self.rows.extend(_pack(start_s, end_s, dt_s, kin, raw))

    def update(self, stamp_s: float, cov: NDArray[np.float64]) -> None:
        """Record a position update applied to the models at ``stamp_s``."""
        self.updates.append(Update(self.steps, stamp_s, np.array(cov, dtype=np.float64)))

    def tick(self, time_s: float, models: list[ErrorModel]) -> None:
        """Mark the last step as ending on a publish tick; keep a checkpoint if one is due."""
        n = self.steps
        if n:
            self.rows[(n - 1) * ROW + _TICK] = 1.0
        if self.checkpoints and time_s - self.checkpoints[-1].time_s < self.checkpoint_s:
            return
        self.checkpoints.append(_Checkpoint(n, len(self.updates), time_s,
                                            [m.copy() for m in models]))
        self._prune(time_s)

    def _prune(self, now_s: float) -> None:
        """Drop the checkpoints (and, past :attr:`max_steps`, the steps) no fix can need."""
        cps = self.checkpoints
        keep = 0
        for k, cp in enumerate(cps):
            if cp.time_s <= now_s - self.max_age_s:
                keep = k
        del cps[:keep]
        if self.steps <= self.max_steps and self._alignment is not None:
            return
        self._alignment = None
        steps, updates = cps[0].step, cps[0].updates
        if steps or updates:
            del self.rows[:steps * ROW]
            self.updates = [Update(u.step - steps, u.stamp_s, u.cov)
                            for u in self.updates[updates:]]
            for cp in cps:
                cp.step -= steps
                cp.updates -= updates

    # -- late fixes --------------------------------------------------------------------
    def covers(self, stamp_s: float, now_s: float) -> bool:
        """Return True if a fix at ``stamp_s`` can be applied at its stamp (clock ``now_s``)."""
        return bool(self.checkpoints) and now_s - stamp_s <= self.max_age_s \
            and stamp_s >= self.checkpoints[0].time_s

    def oldest_s(self) -> float:
        """Return the oldest stamp a late fix may have (+inf: none can be applied)."""
        if not self.checkpoints:
            return math.inf
        return self.checkpoints[0].time_s

    def replay_fix(self, stamp_s: float, cov: NDArray[np.float64], mode: str,
                   probability: float, hold: ImuHold) -> Replayed:
        """Apply a fix at ``stamp_s`` (:meth:`covers`) and re-apply what came after.

        ``hold`` is a fresh hold with the engine's mounting. The history then
        holds the fix, and the checkpoints after it the replayed models.
        Returns the models at the end (copies: the engine's own are not
        touched; it takes these).
        """
        cps = self.checkpoints
        first = max(k for k, cp in enumerate(cps) if cp.time_s <= stamp_s)
        walk = _Walk([m.copy() for m in cps[first].models], mode, probability, hold)
        splice = _Splice(self, Update(-1, stamp_s, np.array(cov, dtype=np.float64)), walk)
        splice.run(cps[first], cps[first + 1:])
        self.rows = splice.rows
        self.updates = splice.updates
        self.checkpoints = cps[:first + 1] + splice.checkpoints
        return walk.out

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
            through it.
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
        walk = _Walk([build(_kinematics(self._alignment, hold))], mode, probability, hold)
        at = {(cp.step, cp.updates): cp for cp in self.checkpoints}
        u = 0
        for k in range(self.steps + 1):
            while True:
                cp = at.pop((k, u), None)
                if cp is not None:
                    cp.models.insert(0, walk.models[0].copy())
                if u < len(self.updates) and self.updates[u].step == k:
                    walk.update(self.updates[u])
                    u += 1
                else:
                    break
            if k < self.steps:
                walk.step(self._row(k))
        return walk.out

    def add_model(self, make: Callable[[ErrorModel], ErrorModel]) -> None:
        """Put ``make(first model)`` first in every checkpoint (a model derived from it)."""
        for cp in self.checkpoints:
            cp.models.insert(0, make(cp.models[0]))


class _Splice:
    """Walk a history from a checkpoint with a late fix inserted at its stamp."""

    def __init__(self, history: History, fix: Update, walk: _Walk) -> None:
        self.history = history
        self.fix: Update | None = fix
        self.stamp = fix.stamp_s
        self.walk = walk
        self.rows = array('d')
        self.updates: list[Update] = []
        self.checkpoints: list[_Checkpoint] = []
        self.shift = 0  # steps added (a split step)

    def run(self, start: _Checkpoint, later: list[_Checkpoint]) -> None:
        history = self.history
        self.rows = history.rows[:start.step * ROW]
        self.updates = history.updates[:start.updates]
        at = {(cp.step, cp.updates): cp for cp in later}
        k, u = start.step, start.updates
        updates = history.updates
        while True:
            cp = at.pop((k, u), None)
            if cp is not None:
                self.checkpoints.append(_Checkpoint(k + self.shift, len(self.updates),
                                                    cp.time_s, self.walk.copies()))
            if u < len(updates) and updates[u].step == k:
                self._update(updates[u])
                u += 1
            elif k < history.steps:
                self._step(history._row(k))
                k += 1
            else:
                break
        if self.fix is not None:  # after the last recorded step
            self._apply_fix(k)

    def _apply_fix(self, k: int) -> None:
        fix = self.fix
        assert fix is not None
        self.fix = None
        placed = Update(k + self.shift, fix.stamp_s, fix.cov)
        self.walk.update(placed)
        self.updates.append(placed)

    def _update(self, event: Update) -> None:
        if self.fix is not None and event.stamp_s > self.stamp:
            self._apply_fix(event.step)
        self.walk.update(event)
        self.updates.append(Update(event.step + self.shift, event.stamp_s, event.cov))

    def _step(self, row: list[float]) -> None:
        k = len(self.rows) // ROW - self.shift
        if self.fix is not None and row[_END] > self.stamp:
            if row[_START] < self.stamp:
                head = list(row)
                head[_END] = self.stamp
                head[_DT] = self.stamp - row[_START]
                head[_TICK] = 0.0
                self.walk.step(head)
                self.rows.extend(head)
                self.shift += 1
                row = list(row)
                row[_START], row[_DT] = self.stamp, row[_END] - self.stamp
            self._apply_fix(k)
        self.walk.step(row)
        self.rows.extend(row)


def _pack(start_s: float, end_s: float, dt_s: float, kin: Kinematics,
          raw: RawImu) -> list[float]:
    """Return a step's row (:data:`ROW` floats)."""
    quaternion, omega, force = raw
    temperature = kin.temperature_c
    return [start_s, end_s, dt_s, kin.heading_rad, kin.speed_mps,
            math.nan if temperature is None else temperature, 0.0,
            *(quaternion or _NAN), *(omega or _NAN[:3]), *(force or _NAN[:3])]
