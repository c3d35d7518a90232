# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What an engine hands to its successor after a parameter change.

:meth:`~navprop_ros.core.engine.budget.BudgetEngine.handover` returns a
:class:`Handover`; :meth:`~navprop_ros.core.engine.budget.BudgetEngine.carry_over`
of the new engine takes it over. The old engine is not used afterwards, so the
held objects (the model, the counters, the checks) move rather than being
copied.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from navprop_ros.core.engine.bound import ElapsedBound
from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.engine.inputs import StampGuard
from navprop_ros.core.engine.results import Linearisation, Tally
from navprop_ros.core.models.model import ErrorModel

__all__ = ['Handover']


@dataclass(frozen=True, kw_only=True)
class Handover:
    """An engine's state, its model's steps checked, for the engine that replaces it.

    Attributes
    ----------
    tally : Tally
        The counters.
    guard : StampGuard
        The order checks of the stamps.
    hold : ImuHold
        The held IMU sample.
    heading_rad, speed_mps, speed_stamp_s, temperature_c : float or None
        The last heading, speed (and its stamp) and temperature accepted.
    now_s : float
        The engine's clock.
    first_fix : Linearisation or None
        The first valid fix's position before alignment.
    model : ErrorModel or None
        The error model since alignment (None before).
    linearisation : Linearisation or None
        Where ``model`` is linearised.
    model_time_s, update_time_s : float
        The time grid's model time and the time of the last update (fix,
        reset, alignment).
    alert_raised : bool
        The alert latch's state.
    hull : ElapsedBound
        The elapsed bound since the last update.
    waiting : list
        The accepted auxiliary inputs stamped ahead of the IMU time base,
        ``(stamp_s, arrival, take)`` in stamp order; ``take(engine, out)``
        takes one with the engine that holds it.
    arrivals : int
        How many inputs have waited (the order of those with one stamp).
    """

    tally: Tally
    guard: StampGuard
    hold: ImuHold
    heading_rad: float | None
    speed_mps: float | None
    speed_stamp_s: float | None
    temperature_c: float | None
    now_s: float
    first_fix: Linearisation | None
    model: ErrorModel | None
    linearisation: Linearisation | None
    model_time_s: float
    update_time_s: float
    alert_raised: bool
    hull: ElapsedBound
    waiting: list[tuple[float, int, Callable[[Any, Any], None]]]
    arrivals: int
