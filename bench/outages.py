# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The navprop-outages study (10-, 30- and 60-s outages from the filter) against a bare read.

Default bag: the committed real-rover slice ``test/data/rover_slice``
(150 s); ``--bag`` takes another (the whole 362-s recording is the issue's
case: target under 60 s on 2 cores). Each measurement runs in a fresh
subprocess:

- ``bare``: ``AnyReader`` + ``deserialize`` of every message of the bag;
- ``outages``: ``navprop-outages BAG --params config/rover_datasheet.yaml
  --remap imu:=/imu/data_raw --outage 10 30 60`` with every output: the
  INS/GNSS filter's pass, every outage length's coast and budget.

Ends with one machine-readable line ``outages_s=... outages_cpu_s=...
bare_read_s=... bare_read_cpu_s=... ratio=... cpu_ratio=... load=... outages=...
target_s=... met=... met_cpu=...``; the target scales 60 s by the bag's length
over 362 s (on a shared, loaded machine the CPU time is the figure to judge).
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

from bare_read import bare_read, child_json

ROOT = Path(__file__).resolve().parents[1]
FULL_S = 362.0
TARGET_FULL_S = 60.0


def _child(mode: str, bag: str) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    if mode == 'bare':
        count = bare_read(Path(bag))
    else:
        import contextlib
        import io

        from navprop_ros.cli.outages import main
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            status = main([bag, '--params', str(ROOT / 'config' / 'rover_datasheet.yaml'),
                           '--remap', 'imu:=/imu/data_raw', '--outage', '10', '30', '60',
                           '--out', '/tmp/navprop_bench/outages_out', '--overwrite'])
        assert status == 0
        count = int(buf.getvalue().split(':', 1)[1].split()[0])
    print(json.dumps({'seconds': time.perf_counter() - t0, 'cpu': time.process_time() - c0,
                      'count': count}))


def _measure(mode: str, bag: Path) -> dict:
    return child_json(__file__, mode, str(bag))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', type=Path, default=ROOT / 'test' / 'data' / 'rover_slice')
    parser.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(*args.child)
        return 0
    from navprop_ros.bags.bagio import Bag
    with Bag(args.bag) as bag:
        imu = bag.topics['/imu/data_raw']
        length_s = imu.count / 200.0
    bare = _measure('bare', args.bag)
    run = _measure('outages', args.bag)
    target = TARGET_FULL_S * length_s / FULL_S
    ratio = run['seconds'] / bare['seconds']
    cpu_ratio = run['cpu'] / bare['cpu']
    load = os.getloadavg()[0]
    print(f'{args.bag} ({length_s:.0f} s): bare rosbags read+deserialise {bare["seconds"]:.1f} s '
          f'({bare["cpu"]:.1f} s CPU, {bare["count"]} messages); navprop-outages '
          f'{run["seconds"]:.1f} s ({run["cpu"]:.1f} s CPU) for {run["count"]} outages of 10 s '
          f'({ratio:.2f} x the bare read, {cpu_ratio:.2f} x in CPU; load average {load:.1f}; '
          f'target < {target:.0f} s)')
    print(f'outages_s={run["seconds"]:.2f} outages_cpu_s={run["cpu"]:.2f} '
          f'bare_read_s={bare["seconds"]:.2f} bare_read_cpu_s={bare["cpu"]:.2f} '
          f'ratio={ratio:.3f} cpu_ratio={cpu_ratio:.3f} load={load:.1f} outages={run["count"]} '
          f'target_s={target:.1f} met={str(run["seconds"] < target).lower()} '
          f'met_cpu={str(run["cpu"] < target).lower()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
