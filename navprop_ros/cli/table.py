# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-table``: reproduce the report's Table 2 from the Table 1 model.

Reads a CSV of runs (the first 18 columns of ``table2_calibration.csv``, by
name), prints ``run,dx_ft,dy_ft,rss_ft`` (or ``_m``), one row per input row in
input order, and optionally writes one error-versus-time plot per run (its
error source in the title, the report's value marked at the read-out time
when the file has the ``report_*_ft`` columns); the library:
:mod:`navprop_ros.evaluation.report_table`.
"""

import csv
import os
import sys
from pathlib import Path

from navprop_ros.bags.output_dirs import check_inputs
from navprop_ros.cli.common import error_status, input_paths, tool_parser
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.sensors.units import FOOT
from navprop_ros.errors import OutputPathError
from navprop_ros.evaluation.report_table import (plot_runs, read_runs, report_values,
                                                 TableInputError, table_rows)

__all__ = ['main', 'main_exit']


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
        if args.plot is not None:
            check_inputs([args.plot], input_paths(args, outputs=('plot',)), option='--plot')
        runs = read_runs(args.runs)
    except (TableInputError, OutputPathError) as exc:
        return error_status('navprop-table', exc)
    mat_bs = simplex_triad()
    scale = FOOT if args.units == 'ft' else 1.0
    out = csv.writer(sys.stdout, lineterminator='\n')
    out.writerow(['run', f'dx_{args.units}', f'dy_{args.units}', f'rss_{args.units}'])
    out.writerows(table_rows(runs, mat_bs, scale))
    if args.plot is not None:
        try:
            args.plot.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f'navprop-table: error: {args.plot}: cannot create: {exc}', file=sys.stderr)
            return 2
        try:
            plot_runs(runs, mat_bs, args.plot, args.units, scale, report_values(args.runs))
        except OutputPathError as exc:
            return error_status('navprop-table', exc)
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
