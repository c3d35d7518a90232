# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-table``: reproduce the report's Table 2 from the Table 1 model.

Reads a CSV of runs (the first 18 columns of ``table2_calibration.csv``, by
name), prints ``run,dx_ft,dy_ft,rss_ft`` (or ``_m``), one row per input row in
input order, and optionally writes one error-versus-time plot per run (its
error source in the title, the report's value marked at the read-out time
when the file has the ``report_*_ft`` columns).
"""

import csv
import io
import os
import sys
from pathlib import Path

import numpy as np

from navprop_ros.core.models.calibration import RUN_COLUMNS, ReportRun, parse_run
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.parameters import declaration
from navprop_ros.core.models.report_closed_form import report_position_error
from navprop_ros.core.sensors.units import FOOT, KNOT, MINUTE
from navprop_ros.cli.common import error_status, tool_parser

__all__ = ['main', 'main_exit', 'read_runs', 'TableInputError', 'run_figure', 'source_label',
           'report_values']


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


def report_values(path: Path) -> dict[str, tuple[float | None, float | None, float | None]]:
    """Return the report's dx, dy, rss (ft) per run from the optional ``report_*_ft`` columns."""
    out: dict[str, tuple[float | None, float | None, float | None]] = {}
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


def run_figure(run: ReportRun, mat_bs, unit: str, scale: float,
               report: tuple[float | None, ...] = (None, None, None)):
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


def _plot_run(run: ReportRun, mat_bs, directory: Path, unit: str, scale: float,
              report: tuple[float | None, ...]) -> Path:
    safe = ''.join(ch if ch.isalnum() or ch in '-_' else '_' for ch in run.run) or 'run'
    out = directory / f'run_{safe}.png'
    run_figure(run, mat_bs, unit, scale, report).savefig(out, dpi=100)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the tool; return the exit status (0, or 2 on bad input)."""
    parser = tool_parser('navprop-table', __doc__, examples=[
        'navprop-table --runs navprop_ros/data/table2_calibration.csv --plot out/table',
    ])
    parser.add_argument('--runs', required=True, type=Path, metavar='FILE.csv',
                        help='runs to evaluate (Table 2 columns, by name)')
    parser.add_argument('--units', choices=('ft', 'm'), default='ft',
                        help='output unit; ft as the report')
    parser.add_argument('--plot', type=Path, metavar='DIR',
                        help='write one PNG per run of error versus time, 0-120 min')
    args = parser.parse_args(argv)
    try:
        runs = read_runs(args.runs)
    except TableInputError as exc:
        return error_status('navprop-table', exc)
    mat_bs = simplex_triad()
    scale = FOOT if args.units == 'ft' else 1.0
    out = csv.writer(sys.stdout, lineterminator='\n')
    out.writerow(['run', f'dx_{args.units}', f'dy_{args.units}', f'rss_{args.units}'])
    for run in runs:
        breakdown = report_position_error(run.time_s, run.heading_rad, run.speed_mps,
                                          run.coefficients, run.mat_ls(mat_bs))
        dx, dy = breakdown.total[0] / scale
        out.writerow([run.run, f'{dx:.1f}', f'{dy:.1f}', f'{breakdown.rss[0] / scale:.1f}'])
    if args.plot is not None:
        try:
            args.plot.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f'navprop-table: error: {args.plot}: cannot create: {exc}', file=sys.stderr)
            return 2
        report = report_values(args.runs)
        for run in runs:
            _plot_run(run, mat_bs, args.plot, args.units, scale,
                      report.get(run.run, (None, None, None)))
    return 0


def main_exit() -> None:
    """Console-script entry point: exit with :func:`main`'s status."""
    try:
        sys.exit(main())
    except BrokenPipeError:  # stdout closed early (``| head``): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(0)


if __name__ == '__main__':
    main_exit()
