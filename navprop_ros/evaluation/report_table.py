# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's Table 2 from the Table 1 model (``navprop-table``, ``navprop-demo``).

Reads a CSV of runs (the first 18 columns of ``table2_calibration.csv``, by
name), prints ``run,dx_ft,dy_ft,rss_ft`` (or ``_m``), one row per input row in
input order, and optionally writes one error-versus-time plot per run (its
error source in the title, the report's value marked at the read-out time
when the file has the ``report_*_ft`` columns).
"""

import csv
import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from navprop_ros.bags.output_dirs import save_figure
from navprop_ros.core.models.calibration import RUN_COLUMNS, ReportRun, parse_run
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.parameters import declaration
from navprop_ros.core.models.report_closed_form import report_position_error
from navprop_ros.core.sensors.units import FOOT, KNOT, MINUTE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ['read_runs', 'TableInputError', 'table_rows', 'run_figure', 'plot_run', 'plot_runs',
           'source_label', 'report_values', 'ReportValues']

#: the report's values of a run: dx, dy, rss (ft), None where the file has none
ReportValues = tuple[float | None, float | None, float | None]


class TableInputError(Exception):
    """A run file that cannot be used; the message names file, row and column."""


def read_runs(path: Path) -> list[ReportRun]:
    """Read and validate a runs CSV.

    Raises
    ------
    TableInputError
        With ``FILE:row N: column C: reason`` (row 1 is the header).
    """
    try:
        text = path.read_text(encoding='utf-8-sig')
    except (OSError, UnicodeDecodeError) as exc:
        raise TableInputError(f'{path}: cannot read: {exc}') from None
    if not text.strip():
        raise TableInputError(f'{path}: the file is empty (expected a header and runs)')
    reader = csv.DictReader(io.StringIO(text))
    header = [name.strip() for name in (reader.fieldnames or [])]
    reader.fieldnames = header
    missing = [name for name in RUN_COLUMNS if name not in header]
    if missing:
        raise TableInputError(f'{path}:row 1: column {missing[0]!r} is missing from the header'
                              f' (missing: {", ".join(missing)})')
    runs = []
    for index, row in enumerate(reader, start=2):
        if not any((value or '').strip() for value in row.values() if isinstance(value, str)):
            continue
        try:
            runs.append(parse_run(row))
        except ConfigError as exc:
            raise TableInputError(f'{path}:row {index}: {exc}') from None
    if not runs:
        raise TableInputError(f'{path}: no runs after the header')
    return runs


def table_rows(runs: list[ReportRun], mat_bs: NDArray[np.float64],
               scale: float) -> list[tuple[str, str, str, str]]:
    """Return each run's name and dx, dy, rss at its read-out time in ``scale`` units (0.1)."""
    rows = []
    for run in runs:
        breakdown = report_position_error(run.time_s, run.heading_rad, run.speed_mps,
                                          run.coefficients, run.mat_ls(mat_bs))
        dx, dy = breakdown.total[0] / scale
        rows.append((run.run, f'{dx:.1f}', f'{dy:.1f}', f'{breakdown.rss[0] / scale:.1f}'))
    return rows


def source_label(run: ReportRun) -> str:
    """Return the run's excited error sources in datasheet units ("misalignment x 30 arcsec")."""
    parts = []
    for key, values in run.coefficients.to_datasheet().items():
        group = key.rsplit('_', 1)[0]
        unit = declaration(f'sources.{key}').unit
        for axis, value in zip('xyz', values):
            if value != 0.0:
                parts.append(f'{group.replace("_", " ")} {axis} {value:.4g} {unit}')
    return ', '.join(parts) or 'no error source'


def report_values(path: Path) -> dict[str, ReportValues]:
    """Return the report's dx, dy, rss (ft) per run from the optional ``report_*_ft`` columns."""
    out: dict[str, ReportValues] = {}
    reader = csv.DictReader(io.StringIO(path.read_text(encoding='utf-8-sig')))
    for row in reader:
        row = {(k or '').strip(): (v or '').strip() for k, v in row.items()
               if isinstance(v, str)}
        values: list[float | None] = []
        for name in ('report_dx_ft', 'report_dy_ft', 'report_rss_ft'):
            try:
                values.append(float(row.get(name, '')))
            except ValueError:
                values.append(None)
        out[row.get('run', '')] = (values[0], values[1], values[2])
    return out


def run_figure(run: ReportRun, mat_bs: NDArray[np.float64], unit: str, scale: float,
               report: tuple[float | None, ...] = (None, None, None)) -> 'Figure':
    """Return the figure of one run: X, Y and RSS error over 0-120 min and the report's values.

    The title names the run's error source; the report's Table 2 values
    (ft, converted to ``unit``) are marked at the read-out time.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.linspace(0.0, 120.0 * MINUTE, 721)
    breakdown = report_position_error(t, run.heading_rad, run.speed_mps,
                                      run.coefficients, run.mat_ls(mat_bs))
    total = breakdown.total / scale
    fig = Figure(figsize=(8, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    minutes = t / MINUTE
    colours = ('tab:blue', 'tab:orange', 'k')
    ax.plot(minutes, total[:, 0], color=colours[0], label='X (east)')
    ax.plot(minutes, total[:, 1], color=colours[1], label='Y (north)')
    ax.plot(minutes, breakdown.rss / scale, color=colours[2], lw=2, label='RSS')
    ax.axvline(run.time_s / MINUTE, color='grey', ls=':', label='read-out time')
    label: str | None = 'report (Table 2)'
    for value, colour in zip(report, colours):
        if value is not None:
            ax.plot([run.time_s / MINUTE], [value * FOOT / scale], 'D', color=colour, mfc='none',
                    ms=8, mew=1.5, label=label)
            label = None
    ax.set_xlabel('time since alignment (min)')
    ax.set_ylabel(f'position error ({unit})')
    ax.set_title(f'run {run.run}: {source_label(run)}\nheading '
                 f'{np.degrees(run.heading_rad):g} deg, {run.speed_mps / KNOT:.0f} kt', fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_run(run: ReportRun, mat_bs: NDArray[np.float64], directory: Path, unit: str,
             scale: float, report: tuple[float | None, ...]) -> Path:
    """Write ``run_<name>.png`` of one run into ``directory``; return its path."""
    safe = ''.join(ch if ch.isalnum() or ch in '-_' else '_' for ch in run.run) or 'run'
    out = directory / f'run_{safe}.png'
    save_figure(run_figure(run, mat_bs, unit, scale, report), out, dpi=100)
    return out


def plot_runs(runs: list[ReportRun], mat_bs: NDArray[np.float64], directory: Path, unit: str,
              scale: float, report: dict[str, ReportValues]) -> list[Path]:
    """Write one plot per run into ``directory`` (it exists); return their paths."""
    return [plot_run(run, mat_bs, directory, unit, scale, report.get(run.run, (None, None, None)))
            for run in runs]
