# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The parameter file that describes a simulated bag's IMU: ``BAG/navprop.yaml``.

``navprop-simulate`` writes it beside each bag it simulates (in the bag's
directory), a ``ros__parameters`` file of the node: every error source of
the budget (``sources.*``) as the simulated navigators drew them, zeros
stated, so ``navprop-replay BAG --params BAG/navprop.yaml`` is consistent by
construction. The values go through the parameters' one declaration
(:mod:`navprop_ros.core.sensors.parameters`): a coefficient in SI divided by
its ``si_factor``. The IMU's white noise (``imu.gyro_noise_rps`` and
``imu.accel_noise_mps2`` per sample at ``rates.imu_hz``) is the angle and
velocity random walk the navigators integrate
(:func:`~navprop_ros.sim.strapdown_ins.white_noise_walks`).
"""

import math
from pathlib import Path
from typing import Any

import numpy as np

from navprop_ros.bags.output_dirs import BAG_PARAMS_NAME, write_output
from navprop_ros.core.sensors.parameters import ERROR_SOURCES, si_factor
from navprop_ros.core.sensors.sources import DATASHEET_KEYS, SOURCE_GROUPS
from navprop_ros.core.sensors.triad import simplex_triad_rows
from navprop_ros.sim.scenario import Scenario
from navprop_ros.sim.strapdown_ins import white_noise_walks

__all__ = ['PARAMS_NAME', 'sim_parameters', 'sim_params_text', 'write_sim_params']

#: the parameter file's name in the bag's directory
PARAMS_NAME = BAG_PARAMS_NAME
#: the largest latitude the parameters take, deg (position.latitude_deg's range)
_MAX_LATITUDE_DEG = 89.9


def _per_axis(values_si: Any, name: str) -> list[float]:
    """Return a (3,) SI vector in the datasheet unit of ``name``, as 1-sigma (>= 0)."""
    return [float(abs(v)) / si_factor(name) for v in np.asarray(values_si, dtype=float)]


def sim_parameters(sc: Scenario) -> dict[str, Any]:
    """Return the node's parameters, by dotted name, that describe the scenario's navigators.

    Every ``sources.*`` error source is given, zero where the simulation has
    none. With ``ins_truth: report_model`` the INS is the report model's
    (``model: report``, no white noise, no initial velocity error).
    """
    report = sc.ins_truth == 'report_model'
    coeff = sc.coefficients
    values: dict[str, Any] = {name: [0.0, 0.0, 0.0] for name in ERROR_SOURCES}
    for group, key in zip(SOURCE_GROUPS, DATASHEET_KEYS):
        values[f'sources.{key}'] = _per_axis(getattr(coeff, group), f'sources.{key}')
    if not report:
        values['sources.initial_velocity_mps'] = _per_axis(coeff.initial_velocity,
                                                           'sources.initial_velocity_mps')
        arw, vrw = white_noise_walks(sc)
        values['sources.angle_random_walk_deg_per_sqrt_h'] = _per_axis(
            arw, 'sources.angle_random_walk_deg_per_sqrt_h')
        values['sources.velocity_random_walk_mps_per_sqrt_h'] = _per_axis(
            vrw, 'sources.velocity_random_walk_mps_per_sqrt_h')
    values['model'] = 'report' if report else 'full'
    values['triad.matrix'] = simplex_triad_rows()
    values['imu.mounting_rpy_deg'] = [0.0, 0.0, 0.0]
    values['position.latitude_deg'] = max(-_MAX_LATITUDE_DEG,
                                          min(_MAX_LATITUDE_DEG, sc.start.lat_deg))
    values['position.altitude_m'] = sc.start.alt_m
    values['propagation_substeps'] = max(1, min(1000, round(1.0 / sc.model_step_s)))
    if sc.fixes is not None:
        values['fix.mode'] = sc.fixes.mode
    return values


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, int):
        return str(value)
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'{value!r} is not a finite parameter value')
    return repr(number)  # a double for rcl: 30.0, 1e-05 (never 30, an integer)


def _value_text(value: Any) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(_scalar(v) for v in value) + ']'
    return _scalar(value)


def sim_params_text(sc: Scenario, *, source: str = '') -> str:
    """Return ``navprop.yaml``: the :func:`sim_parameters` as a ``ros__parameters`` file.

    Nested by the dots of the names, as in ``config/navprop.yaml``.
    """
    lines = [f'# The IMU that navprop-simulate simulated{f" from {source}" if source else ""}'
             f' (scenario {sc.name!r}, seed {sc.seed}):',
             '# every error source of the budget, zeros stated. Replay the bag with it:',
             '#   navprop-replay BAG --params BAG/navprop.yaml',
             'navprop:', '  ros__parameters:']
    tree: dict[str, Any] = {}
    for name, value in sim_parameters(sc).items():
        *parents, leaf = name.split('.')
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    _emit(tree, 2, lines)
    return '\n'.join(lines) + '\n'


def _emit(tree: dict[str, Any], depth: int, lines: list[str]) -> None:
    """Append the YAML lines of a nested mapping at ``depth`` (2 spaces a level)."""
    for key, value in tree.items():
        if isinstance(value, dict):
            lines.append('  ' * depth + f'{key}:')
            _emit(value, depth + 1, lines)
        else:
            lines.append('  ' * depth + f'{key}: {_value_text(value)}')


def write_sim_params(sc: Scenario, bag_dir: Path, *, source: str = '') -> Path:
    """Write :data:`PARAMS_NAME` in the bag's directory; return its path."""
    path = Path(bag_dir) / PARAMS_NAME
    write_output(path, sim_params_text(sc, source=source))
    return path
