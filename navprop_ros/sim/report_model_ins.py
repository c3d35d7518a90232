# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The INS error of the report's model, for the tuner's self-test only (circular).

``ins_truth: report_model`` in a scenario: the INS drift is the report
model's sensitivities times drawn coefficients, restarted at every fix. It
checks the report model against itself, so no bundled bag uses it; the
default (:mod:`navprop_ros.sim.strapdown_ins`) is a strapdown navigator.
"""

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.models.report_model import ReportModel
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.sim.scenario import Scenario
from navprop_ros.sim.sensor_errors import AidingInputs, InsErrors
from navprop_ros.sim.trajectory import MessageTimes, Trajectory

__all__ = ['draw_report_model_ins_errors']


def _kinematics(heading_rad: float, speed_mps: float) -> Kinematics:
    return Kinematics(heading_rad=heading_rad, speed_mps=speed_mps,
                      mat_lb=mat_lb_from_heading(heading_rad))


class _Drift:
    """The report's model along the grid, with the drawn coefficients of the segment."""

    def __init__(self, sc: Scenario, traj: Trajectory, inputs: AidingInputs,
                 rng: np.random.Generator) -> None:
        self.sc = sc
        self.rng = rng
        self.sigma = sc.coefficients.as_vector()
        self.grid_ns = np.round(traj.t_s * 1e9).astype(np.int64)
        self.inputs = inputs
        self.model = ReportModel(SourceCoefficients.from_vector(np.abs(self.sigma) + 1e-30),
                                 simplex_triad(), _kinematics(float(inputs.heading_held_rad[0]),
                                                              float(inputs.speed_held_mps[0])))
        self.j = 0
        self.coeff = self.draw()
        self.segments = [self.coeff.copy()]
        self.e_prev = np.zeros(2)

    def draw(self) -> NDArray[np.float64]:
        if self.sc.realisation == 'nominal':
            return self.sigma.copy()
        return self.rng.standard_normal(12) * np.abs(self.sigma)

    def error_at(self, ev_ns: int) -> NDArray[np.float64]:
        """Propagate to the last grid point at or before ``ev_ns``; return the INS error."""
        step = self.sc.model_step_s
        held_h, held_v = self.inputs.heading_held_rad, self.inputs.speed_held_mps
        while self.j + 1 < self.grid_ns.size and self.grid_ns[self.j + 1] <= ev_ns:
            self.model.propagate(step, _kinematics(float(held_h[self.j]), float(held_v[self.j])))
            self.j += 1
        return self.model.position_sensitivity()[:, :12] @ self.coeff + self.e_prev

    def fix(self, sigma_m: float, sigma_up_m: float) -> NDArray[np.float64]:
        """Draw a fix's noise; the INS restarts from it (a new segment if per_segment)."""
        noise = self.rng.standard_normal(2) * sigma_m
        self.model.reset_position(np.diag([sigma_m ** 2, sigma_m ** 2, sigma_up_m ** 2]))
        self.e_prev = noise
        if self.sc.realisation == 'per_segment':
            self.coeff = self.draw()
            self.segments.append(self.coeff.copy())
        return noise


def draw_report_model_ins_errors(sc: Scenario, traj: Trajectory, times: MessageTimes,
                                 inputs: AidingInputs, rng: np.random.Generator) -> InsErrors:
    """Return an INS error from the report's model (``ins_truth: report_model``).

    Circular: a budget with the report model checks only its own bookkeeping
    against it. Kept for :mod:`navprop_ros.evaluation.tune`'s self-test, whose
    tuner fits the report model; no bundled bag uses it. The coefficients
    are drawn per segment (``per_segment``) and the INS restarts from each
    fix's error.
    """
    drift = _Drift(sc, traj, inputs, rng)
    fixes = sc.fixes
    ins_set = set(int(x) for x in times.ins)
    fix_set = set(int(x) for x in times.fix)
    ins_err: dict[int, NDArray[np.float64]] = {}
    fix_err: dict[int, NDArray[np.float64]] = {}
    for ev in sorted(ins_set | fix_set):
        err = drift.error_at(ev)
        if ev in ins_set:
            ins_err[ev] = err
        if ev in fix_set and fixes is not None:
            fix_err[ev] = drift.fix(fixes.sigma_m, fixes.sigma_up_m)
    return InsErrors(segments=drift.segments, ins=ins_err, fix=fix_err)
