# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-demo``: print the report's Table 2 (its 80-kt calibration runs) next to the model.

Prints each run's X, Y and RSS error from the Table 1 model beside the
report's values, in feet, and writes one error-versus-time plot per run
under ``--out`` (``out/demo-table``; ``make demo-table``), each titled with
its error source and marked with the report's value at the read-out time.
"""

import csv
import sys
from importlib import resources
from pathlib import Path

from navprop_ros.bags.output_dirs import claim_output_dir
from navprop_ros.cli.common import add_overwrite, error_status, tool_parser
from navprop_ros.errors import OutputPathError
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.sensors.units import FOOT
from navprop_ros.evaluation.report_table import (plot_runs, read_runs, report_values,
                                                 TableInputError, table_rows)

__all__ = ['main', 'main_exit']


def main(argv: list[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    parser = tool_parser('navprop-demo', __doc__, examples=[
        'navprop-demo', 'navprop-demo --out out/my-table --overwrite'])
    parser.add_argument('--out', type=Path, default=Path('out/demo-table'), help='output directory')
    add_overwrite(parser)
    args = parser.parse_args(argv)
    try:  # checked here so that the message names this tool, not navprop-table
        args.out.mkdir(parents=True, exist_ok=True)
        claim_output_dir(args.out, overwrite=args.overwrite, inputs=())
    except OutputPathError as exc:
        return error_status('navprop-demo', exc)
    except OSError as exc:
        print(f'navprop-demo: error: {args.out}: cannot create the output directory: {exc}',
              file=sys.stderr)
        return 2
    runs = resources.files('navprop_ros.data').joinpath('table2_calibration.csv')
    with resources.as_file(runs) as path:
        try:
            table = read_runs(path)
        except TableInputError as exc:  # the bundled file's errors, named as before
            return error_status('navprop-table', exc)
        mat_bs = simplex_triad()
        rows = table_rows(table, mat_bs, FOOT)
        try:
            plot_runs(table, mat_bs, args.out, 'ft', FOOT, report_values(path))
        except OutputPathError as exc:
            return error_status('navprop-demo', exc)
        reference = {r['run']: r for r in csv.DictReader(path.open())}
    print('The report\'s 80-kt runs (Table 2): model versus report, ft')
    print(f'{"run":>5} {"dx":>8} {"dy":>8} {"rss":>8}   {"report dx":>9} {"dy":>7} {"rss":>7}')
    for run, dx_ft, dy_ft, rss_ft in rows:  # the table's cells (0.1 ft), rounded again
        ref = reference[run]
        print(f'{run:>5} {float(dx_ft):8.0f} {float(dy_ft):8.0f} '
              f'{float(rss_ft):8.0f}   {ref["report_dx_ft"]:>9} {ref["report_dy_ft"]:>7} '
              f'{ref["report_rss_ft"] or "-":>7}')
    print(f'plots: {args.out.resolve()}')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
