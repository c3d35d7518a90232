# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-simulate``: write a realistic rosbag2 (MCAP) from a scenario file.

The scenario, the bag's topics and where the INS error comes from:
:mod:`navprop_ros.sim.simulate`.
"""

import sys
from pathlib import Path

from navprop_ros.bags.output_dirs import check_inputs, check_overwrite
from navprop_ros.cli.common import add_overwrite, error_status, input_paths, tool_parser
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.sim.simulate import load_scenario, simulate_scenario

__all__ = ['main', 'main_exit']


def main(argv: list[str] | None = None) -> int:
    """Run the simulator; return the exit status."""
    parser = tool_parser('navprop-simulate', __doc__, examples=[
        'navprop-simulate config/scenarios/report_run.yaml --out out/report_run',
        'navprop-simulate config/scenarios/survey.yaml --out out/survey --duration-scale 0.1',
    ])
    parser.add_argument('scenario', type=Path, help='scenario YAML')
    parser.add_argument('--out', type=Path, required=True, help='rosbag2 directory to create')
    parser.add_argument('--imu-rate', type=float, help='override rates.imu_hz')
    parser.add_argument('--duration-scale', type=float, help='scale every leg duration')
    add_overwrite(parser)
    args = parser.parse_args(argv)
    try:
        if '..' in args.out.parts:
            raise OutputPathError(f'--out {args.out}: a path with .. is refused')
        check_inputs([args.out], input_paths(args))
        check_overwrite(args.out, overwrite=args.overwrite)
        result = simulate_scenario(load_scenario(args.scenario), args.out,
                                   imu_rate=args.imu_rate, duration_scale=args.duration_scale,
                                   overwrite=args.overwrite)
    except ToolError as exc:
        return error_status('navprop-simulate', exc)
    total = sum(result.messages.values())
    print(f'{args.out}: {total} messages ('
          + ', '.join(f'{k} {v}' for k, v in sorted(result.messages.items()))
          + f'), {len(result.fix_times)} fixes, {len(result.segments)} error realisations')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
