# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Eight bags replayed serially, in the process pool and on a local Dask cluster, in one run.

Generates (into /tmp, once) eight level runs of a 200-Hz IMU with 10-Hz
heading and speed (``replay_throughput``'s generator, a seed each), then in
a fresh interpreter each, with the outputs written as ``navprop-replay``
writes them:

- ``serial``: :func:`navprop_ros.replay.run.replay_bags` one bag after the
  other (the baseline);
- ``pool``: ``--jobs 2``, the process pool;
- ``local``: ``--cluster local:2``, a :class:`distributed.LocalCluster` of 2
  single-threaded worker processes, its start-up and shut-down timed too.

Prints each time, the speed-ups against the serial run (target: ``local``
>= 1.7x on the machine's 2 cores), whether every ``budget.csv`` is
byte-identical to the serial one, the largest process's peak RSS of each
(the serial process, the largest pool or cluster process) and the load
average and CPU steal over the run. Ends with one line
``fleet_speedup=... pool_speedup=... identical=... ...``; exits 1 when the
target is missed or a CSV differs.
"""

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

from bare_read import child_json
from replay_throughput import generate

TARGET = 1.7
BAGS = 8
ROOT = Path('/tmp/navprop_bench/fleet')


def _child(mode: str, minutes: str) -> None:
    """Replay the bags one way in this process; print JSON."""
    from navprop_ros.pipeline.build import load_params
    from navprop_ros.replay.fleet import Cluster, failure_status
    from navprop_ros.replay.run import replay_bags, ReplayJob
    cluster = {'serial': Cluster(), 'pool': Cluster('pool', 2),
               'local': Cluster('local', 2)}[mode]
    params = load_params(None)
    bags = _bags(float(minutes))
    out = ROOT / f'out_{mode}'
    jobs = [ReplayJob(bag=bag, params=params, remaps={}, out_dir=out / bag.name)
            for bag in bags]
    started = time.perf_counter()
    results = replay_bags(jobs, cluster, say=lambda line: print(line, file=sys.stderr))
    seconds = time.perf_counter() - started
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    print(json.dumps({'mode': mode, 'seconds': seconds, 'rss_mb': own,
                      'worker_rss_mb': children,
                      'failed': sum(failure_status(r) != 0 for r in results)}))


def _bags(minutes: float) -> list[Path]:
    return [ROOT / f'bag{k}_{minutes:g}min' for k in range(BAGS)]


def _steal() -> tuple[int, int]:
    """Return (steal, total) jiffies of all CPUs from /proc/stat."""
    fields = [int(v) for v in Path('/proc/stat').read_text().split('\n')[0].split()[1:]]
    return fields[7], sum(fields)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the figures; return 0 if the target is met."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=60.0, help='length of each bag')
    parser.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(*args.child)
        return 0
    ROOT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    count = sum(generate(bag, args.minutes * 60.0, seed=k + 1)
                for k, bag in enumerate(_bags(args.minutes)))
    print(f'{BAGS} bags of {args.minutes:g} min, {count} IMU messages '
          f'(ready in {time.perf_counter() - t0:.1f} s)', flush=True)
    load = os.getloadavg()[0]
    steal0 = _steal()
    figures = {}
    for mode in ('serial', 'pool', 'local'):
        figures[mode] = child_json(__file__, mode, str(args.minutes))
        f = figures[mode]
        print(f'  {mode:6s} {f["seconds"]:6.1f} s, peak RSS {f["rss_mb"]:.0f} MB (largest '
              f'child process {f["worker_rss_mb"]:.0f} MB), {f["failed"]} failed', flush=True)
    steal1 = _steal()
    steal = (steal1[0] - steal0[0]) / max(1, steal1[1] - steal0[1])
    identical = all((ROOT / f'out_{mode}' / bag.name / 'budget.csv').read_bytes() ==
                    (ROOT / 'out_serial' / bag.name / 'budget.csv').read_bytes()
                    for mode in ('pool', 'local') for bag in _bags(args.minutes))
    serial = figures['serial']['seconds']
    local, pool = serial / figures['local']['seconds'], serial / figures['pool']['seconds']
    print(f'local:2 {local:.2f}x, --jobs 2 (pool) {pool:.2f}x the serial run (target local:2 '
          f'>= {TARGET}x); budget.csv identical: {identical}; load {load:.2f} at the start, '
          f'steal {steal:.1%}')
    print(f'fleet_speedup={local:.3f} pool_speedup={pool:.3f} identical={int(identical)} '
          f'serial_s={serial:.2f} local_s={figures["local"]["seconds"]:.2f} '
          f'pool_s={figures["pool"]["seconds"]:.2f} '
          f'serial_rss_mb={figures["serial"]["rss_mb"]:.0f} '
          f'worker_rss_mb={figures["local"]["worker_rss_mb"]:.0f} load={load:.2f} '
          f'steal={steal:.3f}')
    failed = sum(f['failed'] for f in figures.values())
    return 0 if local >= TARGET and identical and not failed else 1


if __name__ == '__main__':
    sys.exit(main())
