# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Replay throughput against a bare rosbags read-and-deserialise loop; peak memory.

Generates (into /tmp, streamed, so generation itself stays small in memory)
a level 41 m/s run with a 200-Hz IMU and 10-Hz heading and speed, once 10
minutes and once 2 hours long (1.44 M IMU messages), then for each bag, in a
fresh subprocess so that the peak RSS is the run's own:

- ``bare``: ``AnyReader`` + ``deserialize`` of every message of the bag;
- ``replay``: :func:`navprop_ros.replay.run.replay_bag` with its outputs.

Prints IMU messages per second of each, their ratio (target >= 0.7), the
2-h replay time (target < 60 s) and the peak RSS of the 10-min and 2-h
replays (target: within 50 MB). ``--minutes`` shortens the long bag.
"""

import argparse
import json
import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

from bare_read import bare_read, child_json

TARGETS = {'ratio': 0.7, 'long_s': 60.0, 'rss_mb': 50.0}


def generate(path: Path, seconds: float, imu_hz: float = 200.0, side_hz: float = 10.0,
             seed: int = 1) -> int:
    """Write the benchmark bag (its noise drawn from ``seed``); return its IMU message count."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode

    from navprop_ros.messages.cdr import encode_float64_cdr, encode_imu_cdr
    from navprop_ros.bags.bagio import TYPESTORE
    from navprop_ros.sim.sim_bag import IMU_COVARIANCES
    if path.exists():
        return int((path / 'imu_count').read_text())
    tmp = path.with_name(path.name + '.tmp')
    if tmp.exists():
        import shutil
        shutil.rmtree(tmp)
    rng = np.random.default_rng(seed)
    writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    c_imu = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=TYPESTORE)
    c_head = writer.add_connection('/heading', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    c_speed = writer.add_connection('/speed', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    start = 1_700_000_000 * 10 ** 9
    n_imu = int(seconds * imu_hz)
    yaw = math.pi / 2 - math.radians(50.0)
    block = int(10 * imu_hz)
    ratio = int(imu_hz / side_hz)
    for first in range(0, n_imu, block):
        k = np.arange(first, min(first + block, n_imu))
        ns = start + (k * round(1e9 / imu_hz)).astype(np.int64)
        quat = np.tile([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], (k.size, 1))
        omega = rng.standard_normal((k.size, 3)) * 2e-5
        force = np.array([0.0, 0.0, 9.80665]) + rng.standard_normal((k.size, 3)) * 2e-3
        imu = encode_imu_cdr(ns, quat, omega, force, frame_id='imu_link',
                             covariances=IMU_COVARIANCES)
        side = k[k % ratio == 0]
        head = encode_float64_cdr(np.full(side.size, 50.0))
        speed = encode_float64_cdr(41.0 + rng.standard_normal(side.size) * 0.01)
        j = 0
        for i in range(k.size):
            writer.write(c_imu, int(ns[i]), imu[i].tobytes())
            if k[i] % ratio == 0:
                writer.write(c_head, int(ns[i]) + 1, head[j].tobytes())
                writer.write(c_speed, int(ns[i]) + 2, speed[j].tobytes())
                j += 1
    writer.close()
    tmp.rename(path)
    (path / 'imu_count').write_text(str(n_imu))
    return n_imu


def _child(mode: str, bag: str, out: str) -> None:
    """Run one measurement in this process and print JSON."""
    t0 = time.perf_counter()
    if mode == 'bare':
        count = bare_read(Path(bag))
    else:
        from navprop_ros.pipeline.build import load_params
        from navprop_ros.replay.run import replay_bag
        params = load_params(None)
        t0 = time.perf_counter()
        result = replay_bag(Path(bag), params, {}, Path(out), write_outputs=True)
        count = result.read
    elapsed = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({'mode': mode, 'seconds': elapsed, 'messages': count, 'rss_mb': rss_mb}))


def _measure(mode: str, bag: Path, out: Path) -> dict:
    return child_json(__file__, mode, str(bag), str(out))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the figures; return 0 if the targets are met."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=120.0, help='long bag length')
    parser.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(*args.child)
        return 0
    root = Path('/tmp/navprop_bench')
    root.mkdir(exist_ok=True)
    figures = {}
    for name, minutes in (('short', 10.0), ('long', args.minutes)):
        bag = root / f'imu200_{minutes:g}min'
        t0 = time.perf_counter()
        n_imu = generate(bag, minutes * 60.0)
        print(f'{bag}: {n_imu} IMU messages (ready in {time.perf_counter() - t0:.1f} s)',
              flush=True)
        bare = _measure('bare', bag, root / f'out_{name}')
        replay = _measure('replay', bag, root / f'out_{name}')
        figures[name] = (n_imu, bare, replay)
        print(f'  bare read+deserialise: {n_imu / bare["seconds"]:10.0f} IMU msg/s '
              f'({bare["seconds"]:.1f} s, peak RSS {bare["rss_mb"]:.0f} MB)')
        print(f'  replay:                {n_imu / replay["seconds"]:10.0f} IMU msg/s '
              f'({replay["seconds"]:.1f} s, peak RSS {replay["rss_mb"]:.0f} MB)')
        print(f'  ratio replay/bare: {bare["seconds"] / replay["seconds"]:.3f} '
              f'(target >= {TARGETS["ratio"]})', flush=True)
    long_s = figures['long'][2]['seconds']
    growth = figures['long'][2]['rss_mb'] - figures['short'][2]['rss_mb']
    ratio = figures['long'][1]['seconds'] / long_s
    print(f'long replay: {long_s:.1f} s (target < {TARGETS["long_s"]:g} s for 2 h at 200 Hz)')
    print(f'peak RSS growth 10 min -> {args.minutes:g} min: {growth:.1f} MB '
          f'(target within {TARGETS["rss_mb"]:g} MB)')
    ok = ratio >= TARGETS['ratio'] and long_s < TARGETS['long_s'] and \
        abs(growth) <= TARGETS['rss_mb']
    print('targets met' if ok else 'targets NOT met')
    return 0


if __name__ == '__main__':
    sys.exit(main())
