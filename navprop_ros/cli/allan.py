# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-allan``: IMU noise terms from a static recording (Allan deviation).

The fit, the outputs under ``--out`` (``allan.yaml``, ``allan.csv``,
``allan.png``, ``imu_kalibr.yaml``) and the refusals:
:mod:`navprop_ros.evaluation.allan`.
"""

import argparse
import sys
from pathlib import Path

from navprop_ros.bags.bagio import parse_remaps
from navprop_ros.bags.imu_read import read_imu
from navprop_ros.bags.output_dirs import claim_output_dir
from navprop_ros.cli.common import (add_overwrite, add_remap, error_status, EXIT_STATUSES,
                                    input_paths, parse_tool_args, tool_parser)
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.evaluation.allan import (AllanResult, analyse, cut_interval, plot, table,
                                          write_csv, write_kalibr, write_params)

__all__ = ['main', 'main_exit']


def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-allan', __doc__, examples=[
        'navprop-simulate config/scenarios/static_mems.yaml --out out/static_mems',
        'navprop-allan out/static_mems --out out/allan',
        'navprop-allan BAG --remap imu:=/imu/data_raw --start 60 --fit noise',
    ], exits=EXIT_STATUSES + ('130 interrupted by Ctrl-C',))
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG', help='static recording(s)')
    add_remap(parser)
    parser.add_argument('--start', type=float, help='seconds after the first IMU sample')
    parser.add_argument('--end', type=float, help='seconds after the first IMU sample')
    parser.add_argument('--fit', choices=('all', 'instability', 'noise'), default='all',
                        help='terms needed: all (what the record supports; the rest named '
                             'as not fitted), instability (refused when too short for it), '
                             'noise')
    parser.add_argument('--out', type=Path, default=Path('out/allan'), help='output directory')
    add_overwrite(parser)
    return parser


def _write(out: Path, result: AllanResult, source: str) -> None:
    """Write the four outputs into ``out`` (created)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f'--out {out}: cannot create the directory: {exc.strerror}') \
            from None
    write_params(out / 'allan.yaml', result, source)
    write_csv(out / 'allan.csv', result)
    write_kalibr(out / 'imu_kalibr.yaml', result)
    plot(out / 'allan.png', result, f'{source}: {result.topic}, {result.duration_s:.0f} s at '
                                    f'{result.rate_hz:.4g} Hz')


def main(argv: list[str] | None = None) -> int:
    """Run the Allan analysis; return the exit status."""
    args = parse_tool_args(_parser(), argv)
    try:
        remaps = parse_remaps(args.remap)
        out = claim_output_dir(args.out, overwrite=args.overwrite, inputs=input_paths(args),
                               names=('allan.yaml', 'allan.csv', 'allan.png', 'imu_kalibr.yaml'))
        imu = cut_interval(read_imu(args.bags, remaps, progress=sys.stderr.isatty()),
                           args.start, args.end)
        result = analyse(imu, fit=args.fit)
        source = ', '.join(str(b) for b in args.bags)
        _write(out, result, source)
    except ToolError as exc:
        return error_status('navprop-allan', exc)
    except KeyboardInterrupt:
        print('navprop-allan: interrupted', file=sys.stderr)
        return 130
    print(table(result))
    print(f'{source}: {result.samples} samples at {result.rate_hz:.6g} Hz over '
          f'{result.duration_s:.0f} s; outputs in {out}')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
