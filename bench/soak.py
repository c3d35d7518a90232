# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Soak: 1 kHz IMU plus 50 Hz heading and speed through the live node.

Feeds ``--minutes`` of simulated time (default 30) through ``/clock`` into a
``navprop-node`` process on reliable QoS, paced by the wall clock at
``--speedup`` times real time (default 1: a live 1 kHz IMU), and reports:

- resident memory (RSS) of the node after 1 simulated minute and at the end;
- publish latency: inside the node, from taking the message that completes an
  output tick to having published that tick's budget outputs (covariance,
  radius, bound, time to update, update needed; its ``/diagnostics`` health
  report follows in the same callback, outside the figure), p50/p99 over the
  last 1000 ticks, from the node's diagnostics, with the node thread's CPU
  time over the same spans (``latency.cpu_*``: what of the latency was work,
  what was waiting for a core); and end to end (send of that
  IMU sample to receipt of ``~/covariance``), which adds DDS transport and
  any queue in front of the node;
- drops: IMU messages sent minus IMU messages the node accepted.

The node runs with its default parameters (the threshold too): at this
cruise the radius reaches ``alert.threshold_m`` about 6600 s after alignment,
inside the look-ahead and after the soak, so every tick computes the whole
forecast up to its crossing (a threshold out of reach would let the forecast
stop early, and one already reached would skip it: neither is the default's
cost).

Run: ``.venv/bin/python bench/soak.py [--minutes 30] [--speedup 1] [--model full]``.
Targets: RSS growth within 10 MB, p99 under 5 ms and max under 20 ms, no drops. The last
line is machine-readable: ``p99_ms=P max_ms=X rss_growth_mb=R drops=N model=M``.
"""

import argparse
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return math.nan


def _wait_for_node(node, pub_imu, pub_clock) -> None:
    """Wait until the node under test has matched the publishers and the output."""
    deadline = time.monotonic() + 30
    while (pub_imu.get_subscription_count() == 0 or pub_clock.get_subscription_count() == 0
           or not node.count_subscribers('/navprop/covariance')):
        if time.monotonic() > deadline:
            raise RuntimeError('the node did not come up')
        time.sleep(0.05)
    time.sleep(1.0)


def _latencies_ms(received: dict[int, float], sent_at: np.ndarray, step_ns: int) -> np.ndarray:
    """Return each tick's latency from sending the IMU sample that completes it to receipt."""
    n = sent_at.size - 1
    ticks = np.array(sorted(received), dtype=np.int64)
    completing = -(-ticks // step_ns)
    keep = (completing > 0) & (completing <= n)
    return np.array([(received[int(k)] - sent_at[int(i)]) * 1e3
                     for k, i in zip(ticks[keep], completing[keep])])


def run(minutes: float, *, imu_hz: float = 1000.0, speedup: float = 1.0,
        model: str | None = None) -> dict:
    """Run the soak with the error model ``model`` (None: the default); return the figures."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = env.get('ROS_DOMAIN_ID') or str(180 + os.getpid() % 40)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    proc = subprocess.Popen([sys.executable, '-m', 'navprop_ros.node', '--ros-args',
                             '-p', 'use_sim_time:=true', '-p', 'input_qos:=reliable',
                             *(['-p', f'model:={model}'] if model else []),
                             '--log-level', 'navprop:=error'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node('navprop_soak')
    pub_clock = node.create_publisher(Clock, '/clock', QOS)
    pub_imu = node.create_publisher(Imu, 'imu', QOS)
    pub_heading = node.create_publisher(Float64, 'heading', QOS)
    pub_speed = node.create_publisher(Float64, 'speed', QOS)
    received: dict[int, float] = {}
    accepted = [0]
    latency = {}

    def on_cov(msg):
        received[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = \
            time.perf_counter()

    def on_diag(array):
        for status in array.status:
            for kv in status.values:
                if kv.key == 'count.imu.accepted':
                    accepted[0] = int(kv.value)
                if kv.key.startswith('latency.'):
                    latency[kv.key] = float(kv.value)

    node.create_subscription(PoseWithCovarianceStamped, '/navprop/covariance', on_cov, QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    _wait_for_node(node, pub_imu, pub_clock)
    imu = Imu()
    imu.orientation.z, imu.orientation.w = math.sin(0.35), math.cos(0.35)
    imu.linear_acceleration.z = 9.80665
    n = int(minutes * 60 * imu_hz)
    # send time of every IMU sample: a tick at stamp T is completed by the first sample at or
    # after T (the grid starts where the first heading aligns, not necessarily on a sample)
    sent_at = np.full(n + 1, np.nan)
    rss_1min = math.nan
    step_ns = int(round(1e9 / imu_hz))
    # memory reference after 1 simulated minute (or a quarter of a shorter run)
    reference_ns = int(min(60.0, minutes * 15.0)) * 1_000_000_000
    period = 1.0 / (imu_hz * speedup)
    start = time.perf_counter()
    for i in range(n + 1):
        stamp_ns = i * step_ns
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if i % int(imu_hz / 50) == 0:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = sec, nanosec
            pub_clock.publish(clock)
            pub_heading.publish(Float64(data=50.0))
            pub_speed.publish(Float64(data=41.0))
        imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
        # paced by the wall clock, as a live IMU: a node that falls behind drops
        delay = start + i * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        sent_at[i] = time.perf_counter()
        pub_imu.publish(imu)
        if stamp_ns == reference_ns:
            rss_1min = _rss_mb(proc.pid)
    settle = time.monotonic() + 20
    last = -1
    while time.monotonic() < settle and accepted[0] != last:
        last = accepted[0]
        time.sleep(1.5)  # the node's diagnostics come at 1 Hz
    rss_end = _rss_mb(proc.pid)
    latencies = _latencies_ms(received, sent_at, step_ns)
    result = {'messages': n + 1, 'accepted': accepted[0], 'rss_1min_mb': rss_1min,
              'wall_s': time.perf_counter() - start,
              'rss_end_mb': rss_end, 'latency_p50_ms': float(np.percentile(latencies, 50)),
              'latency_p99_ms': float(np.percentile(latencies, 99)), 'ticks': latencies.size,
              'node_p50_ms': latency.get('latency.p50_ms', math.nan),
              'node_p99_ms': latency.get('latency.p99_ms', math.nan),
              'node_max_ms': latency.get('latency.max_ms', math.nan),
              'cpu_p50_ms': latency.get('latency.cpu_p50_ms', math.nan),
              'cpu_p99_ms': latency.get('latency.cpu_p99_ms', math.nan),
              'cpu_max_ms': latency.get('latency.cpu_max_ms', math.nan)}
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    # stop and join the spin thread before the context goes: a thread still in
    # rclpy's wait at interpreter exit aborts the process (std::terminate)
    executor.shutdown()
    spinner.join(timeout=5.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return result


def main() -> int:
    """Run and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=30.0, help='simulated minutes')
    parser.add_argument('--speedup', type=float, default=1.0, help='times real time')
    parser.add_argument('--model', choices=('report', 'full'), default=None,
                        help="error model (default: the parameters' default)")
    args = parser.parse_args()
    r = run(args.minutes, speedup=args.speedup, model=args.model)
    from navprop_ros.core.sensors.parameters import default_of
    print(f'soak: model {args.model or default_of("model")}, load average '
          f'{" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    print(f'soak: {args.minutes:g} simulated min at {args.speedup:g}x real time, '
          f'{r["wall_s"]:.0f} s wall, {r["messages"]} IMU messages, '
          f'{r["accepted"]} accepted, drops {r["messages"] - r["accepted"]}')
    print(f'RSS after 1 min {r["rss_1min_mb"]:.1f} MB, at the end {r["rss_end_mb"]:.1f} MB '
          f'(growth {r["rss_end_mb"] - r["rss_1min_mb"]:+.1f} MB, target within 10 MB)')
    print(f'publish latency in the node: p50 {r["node_p50_ms"]:.2f} ms, p99 '
          f'{r["node_p99_ms"]:.2f} ms, max {r["node_max_ms"]:.2f} ms (target p99 < 5 ms)')
    print(f'  the node thread\'s CPU time in the same spans: p50 {r["cpu_p50_ms"]:.2f} ms, p99 '
          f'{r["cpu_p99_ms"]:.2f} ms, max {r["cpu_max_ms"]:.2f} ms (latency well above it: '
          'the node waited for a core)')
    print(f'end to end over {r["ticks"]} ticks: p50 '
          f'{r["latency_p50_ms"]:.2f} ms, p99 {r["latency_p99_ms"]:.2f} ms')
    print(f'p99_ms={r["node_p99_ms"]:.3f} max_ms={r["node_max_ms"]:.3f} '
          f'rss_growth_mb={r["rss_end_mb"] - r["rss_1min_mb"]:.1f} '
          f'drops={r["messages"] - r["accepted"]} model={args.model or default_of("model")}',
          flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
