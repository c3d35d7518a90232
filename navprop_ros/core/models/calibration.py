# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's Table 2 rows and the simplex triad derived from them.

The report does not print its sensor-triad matrix. Its Table 2 does print, for
one heading, the error of each accelerometer bias alone and each gyro bias
alone, which is enough to rebuild it:

1. An accelerometer-bias run on sensor axis ``i`` gives
   ``(X, Y) = b (1 - cos ws t) / ws^2 * (M_i1, M_i2)``: divide by the scalar to
   get the axis' level projection, and rotate it back by the heading into the
   body frame.
2. A unit axis has ``|z| = sqrt(1 - x^2 - y^2)``.
3. The sign of ``z`` follows from the gyro-bias run of the same axis: what is
   left after its level term is the azimuth term ``(eps M_i3) v q``, whose
   sign along the velocity is the sign of ``M_i3``.
4. The three axes are made exactly orthonormal by polar decomposition
   (:func:`navprop_ros.core.frames.rotations.nearest_rotation`).

The matrix derived from the bundled rows is the literal
:data:`navprop_ros.core.sensors.triad.SIMPLEX_TRIAD` (a test checks that they
agree), which everything else uses.
"""

import csv
import io
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import SCHULER_FREQUENCY
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.report_closed_form import report_sensitivity
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.core.frames.rotations import (mat_lb_from_euler, mat_lb_from_heading,
                                               nearest_rotation)
from navprop_ros.core.sensors.units import DEG, FOOT, KNOT, MINUTE

__all__ = [
    'RUN_COLUMNS', 'ReportRun', 'parse_run', 'calibration_rows',
    'derive_triad',
]

#: the 18 input columns of Table 2, in order
RUN_COLUMNS = (
    'run', 'azimuth_deg', 'beta_deg', 'theta_deg', 'speed_kt', 't_min',
    'mis_x_arcsec', 'mis_y_arcsec', 'mis_z_arcsec',
    'acc_bias_x_ug', 'acc_bias_y_ug', 'acc_bias_z_ug',
    'acc_sf_x_ppm', 'acc_sf_y_ppm', 'acc_sf_z_ppm',
    'gyro_bias_x_dph', 'gyro_bias_y_dph', 'gyro_bias_z_dph',
)


@dataclass(frozen=True, kw_only=True)
class ReportRun:
    """One Table 2 run in SI units.

    Attributes
    ----------
    run : str
        The run label.
    heading_rad, beta_rad, theta_rad : float
        True heading (clockwise from north) and off-level angles, rad.
    speed_mps : float
        Ground speed, m/s.
    time_s : float
        Read-out time since alignment, s.
    coefficients : SourceCoefficients
        The excited sources, SI.
    """

    run: str
    heading_rad: float
    beta_rad: float
    theta_rad: float
    speed_mps: float
    time_s: float
    coefficients: SourceCoefficients

    def mat_ls(self, mat_bs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return sensor-to-level (ENU) for this run's heading and tilt."""
        return mat_lb_from_euler(self.heading_rad, self.beta_rad, self.theta_rad) @ mat_bs


def parse_run(row: dict[str, str]) -> ReportRun:
    """Convert one CSV row (by column name) to a :class:`ReportRun`.

    Raises
    ------
    ConfigError
        Naming the column, if one is missing, non-numeric or out of range.
    """
    values: dict[str, float] = {}
    for column in RUN_COLUMNS[1:]:
        if column not in row or row[column] is None:
            raise ConfigError(f'column {column!r} is missing')
        text = row[column].strip()
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f'column {column!r}: {text!r} is not a number') from None
        if not np.isfinite(value):
            raise ConfigError(f'column {column!r}: {text!r} is not finite')
        values[column] = value
    if values['t_min'] < 0:
        raise ConfigError(f"column 't_min': time {values['t_min']:g} is negative")
    if values['speed_kt'] < 0:
        raise ConfigError(f"column 'speed_kt': speed {values['speed_kt']:g} is negative")

    def triple(prefix: str, suffix: str) -> tuple[float, float, float]:
        x, y, z = (values[f'{prefix}_{axis}_{suffix}'] for axis in 'xyz')
        return x, y, z

    coefficients = SourceCoefficients.from_datasheet(
        misalignment_arcsec=triple('mis', 'arcsec'), accel_bias_ug=triple('acc_bias', 'ug'),
        accel_scale_factor_ppm=triple('acc_sf', 'ppm'),
        gyro_bias_dph=triple('gyro_bias', 'dph'))
    return ReportRun(
        run=(row.get('run') or '').strip(),
        heading_rad=values['azimuth_deg'] * DEG, beta_rad=values['beta_deg'] * DEG,
        theta_rad=values['theta_deg'] * DEG, speed_mps=values['speed_kt'] * KNOT,
        time_s=values['t_min'] * MINUTE, coefficients=coefficients)


def calibration_rows() -> list[dict[str, str]]:
    """Return the bundled Table 2 calibration rows (the report's results in ft)."""
    text = resources.files('navprop_ros.data').joinpath('table2_calibration.csv').read_text()
    return list(csv.DictReader(io.StringIO(text)))


def _single_axis(run: ReportRun, group: str) -> int | None:
    """Return the axis index if only ``group`` is excited, on one axis."""
    vec = run.coefficients.as_vector().reshape(4, 3)
    groups = ('misalignment', 'accel_bias', 'accel_scale_factor', 'gyro_bias')
    others = [g for i, g in enumerate(groups) if g != group and np.any(vec[i])]
    nonzero = np.flatnonzero(vec[groups.index(group)])
    if others or nonzero.size != 1 or run.beta_rad or run.theta_rad:
        return None
    return int(nonzero[0])


def derive_triad(rows: list[dict[str, str]]) -> NDArray[np.float64]:
    """Derive the sensor-to-body matrix from accelerometer and gyro bias runs.

    Parameters
    ----------
    rows : list of dict
        Table 2 rows with ``report_dx_ft`` and ``report_dy_ft``. It needs one
        level accelerometer-bias run and one gyro-bias run per sensor axis.

    Returns
    -------
    ndarray, shape (3, 3)
        ``mat_bs``: column ``i`` is sensor axis ``i`` in the FLU body frame.

    Raises
    ------
    ConfigError
        If an axis lacks its accelerometer or gyro run.
    """
    ws = SCHULER_FREQUENCY
    axes: list[NDArray[np.float64]] = []
    for run, observed in _first_run_per_axis(rows, 'accel_bias', 'accelerometer-bias'):
        axis = len(axes)
        bias = run.coefficients.accel_bias[axis]
        scale = bias * (1.0 - np.cos(ws * run.time_s)) / ws ** 2
        col = mat_lb_from_heading(run.heading_rad).T @ (np.append(observed, 0.0) / scale)
        col[2] = np.sqrt(max(0.0, 1.0 - col[0] ** 2 - col[1] ** 2))
        axes.append(col)

    signs: list[float] = []
    for axis, (run, observed) in enumerate(_first_run_per_axis(rows, 'gyro_bias', 'gyro-bias')):
        eps = run.coefficients.gyro_bias[axis]
        mat_ls = mat_lb_from_heading(run.heading_rad) @ np.column_stack(axes)
        sens = report_sensitivity(run.time_s, run.heading_rad, run.speed_mps, mat_ls)[0]
        level_part = sens[:, 9 + axis] - _azimuth_part(run, mat_ls[:, axis])
        residual = observed - eps * level_part
        velocity = np.array([np.sin(run.heading_rad), np.cos(run.heading_rad)])
        signs.append(1.0 if residual @ velocity * eps >= 0 else -1.0)
    for axis, sign in enumerate(signs):
        axes[axis][2] *= sign
    return nearest_rotation(np.column_stack(axes))


def _first_run_per_axis(rows: list[dict[str, str]], source: str,
                        what: str) -> list[tuple[ReportRun, NDArray[np.float64]]]:
    """Return, per sensor axis, the first run with ``source`` on that axis alone.

    Each item is the run and its observed level error ``(east, north)``, m.
    ``what`` names the run kind in the error.

    Raises
    ------
    ConfigError
        If an axis has no such run.
    """
    found: list[tuple[ReportRun, NDArray[np.float64]] | None] = [None, None, None]
    for row in rows:
        run = parse_run(row)
        axis = _single_axis(run, source)
        if axis is not None and found[axis] is None:
            observed = np.array([float(row['report_dx_ft']), float(row['report_dy_ft'])]) * FOOT
            found[axis] = (run, observed)
    runs: list[tuple[ReportRun, NDArray[np.float64]]] = []
    for axis, item in enumerate(found):
        if item is None:
            raise ConfigError(f'no {what} run for sensor axis {"xyz"[axis]}')
        runs.append(item)
    return runs


def _azimuth_part(run: ReportRun, axis_l: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the azimuth-error term of a unit gyro bias (level east, north)."""
    ws = SCHULER_FREQUENCY
    t = run.time_s
    q = t * t - 2.0 * (1.0 - np.cos(ws * t)) / ws ** 2
    vel_l = run.speed_mps * np.array([np.sin(run.heading_rad), np.cos(run.heading_rad)])
    out: NDArray[np.float64] = axis_l[2] * vel_l * q
    return out
