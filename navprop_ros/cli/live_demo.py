# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-live-demo``: the node fed the report's 80-kt run through ``/clock``.

Starts ``navprop-node`` with ``use_sim_time``, publishes ``/clock``, IMU,
heading (50 deg) and speed (80 kt) for 95 simulated minutes at ``--speedup``
times real time, and prints the radius, the forecast and the alert timeline
from the node's ``/diagnostics`` (:mod:`navprop_ros.replay.live_demo`).
"""

import argparse
import sys

from navprop_ros.cli.common import tool_parser
from navprop_ros.replay.live_demo import run_demo

__all__ = ['main', 'main_exit']


def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-live-demo', __doc__, examples=[
        'navprop-live-demo', 'navprop-live-demo --minutes 20 --speedup 120'],
        exits=('0 success', '1 the node did not start', '2 bad usage'))
    parser.add_argument('--speedup', type=float, default=60.0, help='times real time')
    parser.add_argument('--minutes', type=float, default=95.0, help='simulated duration')
    parser.add_argument('--rate', type=float, default=2.0, help='input rate, Hz of sim time')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the live demo; return the exit status."""
    args = _parser().parse_args(argv)
    return run_demo(minutes=args.minutes, speedup=args.speedup, rate_hz=args.rate)


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
