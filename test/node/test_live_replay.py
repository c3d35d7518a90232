# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-replay --live`` through the running node equals the offline replay.

Real processes on a real DDS domain of this test process (as the other node
tests): ``navprop-node`` with ``use_sim_time`` and reliable input QoS,
``navprop-replay BAG --live`` publishing a short simulated bag with
``/clock``, and an rclpy subscriber here recording the node's outputs. The
offline replay of the same bag must give the same numbers at the same stamps
within 1e-6 relative, for (nearly) every stamp it has.

The order matters: headerless Float64 heading and speed are applied at the
latest IMU time, so a node that took queued inputs in another order than they
were published (the executor serves ready subscriptions in creation order)
would differ by 1e-5 to 1e-4 relative for good. The node takes its queued
inputs by DDS source timestamp (``NavpropNode._gather``); this test holds it
to that.
"""

import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader

from navprop_ros.cli.replay import main as replay_main
from navprop_ros.sim.simulate import load_scenario, simulate

from feeder import stamp_ns
from node_process import command, stop

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
RATE = 20.0  # times real time: 180 s of bag in 9 s
RTOL = 1e-6
SCALARS = ('/navprop/horizontal_error', '/navprop/error_bound', '/navprop/time_to_update')


class NumbersDiffer(AssertionError):
    """Live and offline numbers differ at matched stamps."""


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """Three minutes of the short scenario: a leg, a 90-degree turn, a leg, fixes."""
    scenario = load_scenario(SHORT, {'trajectory': {'legs': [
        {'heading_deg': 30.0, 'speed_kt': 80.0, 'duration_s': 75.0},
        {'heading_deg': 120.0, 'speed_kt': 60.0, 'duration_s': 105.0}]}})
    path = tmp_path_factory.mktemp('live') / 'short'
    simulate(scenario, path)
    return path


def _offline(bag: Path, out: Path) -> dict[int, np.ndarray]:
    """Replay offline; return ``{stamp ns: covariance (36), pose (3), radius, bound, forecast}``."""
    assert replay_main([str(bag), '--out', str(out)]) == 0
    per_topic: dict[str, dict[int, object]] = {}
    with AnyReader([out / 'outputs']) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/navprop/covariance':
                stamp = stamp_ns(msg)
                assert stamp == t
                p = msg.pose.pose.position  # at the vehicle (the last fix), as the node's
                per_topic.setdefault(conn.topic, {})[t] = np.concatenate([
                    msg.pose.covariance, [p.x, p.y, p.z]])
            elif conn.topic in SCALARS:
                per_topic.setdefault(conn.topic, {})[t] = msg.data
    return {t: np.concatenate([cov] + [[per_topic[s][t]] for s in SCALARS])
            for t, cov in per_topic['/navprop/covariance'].items()}


class _Recorder:
    """Subscribes to the node's outputs; pairs each covariance with the next scalars."""

    def __init__(self, context):
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from std_msgs.msg import Float64
        self.node = rclpy.create_node('live_equals_offline', context=context)
        qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.cov: list[tuple[int, np.ndarray]] = []
        self.scalars: dict[str, list[float]] = {s: [] for s in SCALARS}
        self.last = time.monotonic()
        self.subs = [self.node.create_subscription(PoseWithCovarianceStamped,
                                                   '/navprop/covariance', self._on_cov, qos)]
        for topic in SCALARS:
            self.subs.append(self.node.create_subscription(
                Float64, topic, lambda m, topic=topic: self._on_scalar(topic, m), qos))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_cov(self, msg):
        with self.lock:
            p = msg.pose.pose.position
            self.cov.append((stamp_ns(msg),
                             np.array([*msg.pose.covariance, p.x, p.y, p.z], dtype=float)))
            self.last = time.monotonic()

    def _on_scalar(self, topic, msg):
        with self.lock:
            self.scalars[topic].append(float(msg.data))
            self.last = time.monotonic()

    def matched(self) -> bool:
        return all(sub.get_publisher_count() > 0 for sub in self.subs)

    def rows(self) -> dict[int, np.ndarray]:
        """Return ``{stamp ns: covariance + scalars}`` of what was received."""
        with self.lock:
            counts = [len(self.cov)] + [len(v) for v in self.scalars.values()]
            assert len(set(counts)) == 1, f'a topic lost messages: {counts}'
            return {stamp: np.concatenate([cov] + [[self.scalars[s][k]] for s in SCALARS])
                    for k, (stamp, cov) in enumerate(self.cov)}

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


def test_live_replay_equals_offline(ros_context, short_bag, tmp_path):
    """Every offline stamp is published live with the same numbers within 1e-6 relative."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_context.get_domain_id()))
    recorder = _Recorder(ros_context)
    node = subprocess.Popen(command('navprop-node') + [
        '--ros-args', '-p', 'use_sim_time:=true', '-p', 'input_qos:=reliable'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    replay = None
    try:
        deadline = time.monotonic() + 30
        while not recorder.matched():
            assert node.poll() is None, 'the node exited: ' + stop(node)
            assert time.monotonic() < deadline, 'the node outputs were never matched'
            time.sleep(0.05)
        replay = subprocess.run(command('navprop-replay') + [
            str(short_bag), '--live', '--rate', str(RATE)],
            env=env, capture_output=True, text=True, timeout=120)
        assert replay.returncode == 0, replay.stderr
        # the node has caught up when nothing has come for a second
        deadline = time.monotonic() + 30
        while time.monotonic() - recorder.last < 1.0 and time.monotonic() < deadline:
            time.sleep(0.1)
        live = recorder.rows()
    finally:
        recorder.close()
        log = stop(node)
    offline = _offline(short_bag, tmp_path / 'offline')

    assert len(offline) > 150, len(offline)
    live_stamps = np.array(sorted(live), dtype=np.int64)
    matched = 0
    mismatches = []
    for stamp, want in sorted(offline.items()):
        j = int(np.searchsorted(live_stamps, stamp))
        if j >= live_stamps.size or int(live_stamps[j]) != stamp:
            continue  # the same stamp to the nanosecond, or none
        matched += 1
        got = live[int(live_stamps[j])]
        if not np.allclose(got, want, rtol=RTOL, atol=0.0):
            with np.errstate(invalid='ignore', divide='ignore'):
                relative = np.where(got == want, 0.0, np.abs(got - want) / np.abs(want))
            mismatches.append((round(stamp * 1e-9, 3), float(np.max(relative))))
    assert matched >= 0.98 * max(len(offline), len(live)), \
        (matched, len(offline), len(live), log[-2000:])
    # the first /clock sets the clock (no jump from 0): normal use logs no ERROR or WARN
    noisy = [line for line in log.splitlines() if '[ERROR]' in line or '[WARN]' in line]
    assert not noisy, noisy
    if mismatches:
        raise NumbersDiffer(f'{len(mismatches)} of {matched} stamps differ beyond rtol {RTOL}; '
                            f'first (stamp s, worst relative): {mismatches[:5]}')
