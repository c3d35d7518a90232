# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The live node judges its own budget: ``navprop-replay --live`` into ``navprop-node``.

A held-out simulated run (seed 2027, not one the window was looked at with:
30 min, fixes every 30 s, the strapdown navigators' output on ``/ins/fix``,
each segment from an independent navigator) is published with ``/clock`` at
60x into a real ``navprop-node`` process started with ``-r
navigator:=/ins/fix`` (its type taken from the graph). With the parameters
that describe the simulated IMU the node's ``/diagnostics`` end at
``consistent``; with every 1-sigma a quarter of that at ``optimistic``,
WARN or worse (ERROR: two windows running), with the errors about 4x the
predicted size. The offline replay of the same bag prints the same final
window (one implementation).
"""

import os
import re
import subprocess
import threading
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from navprop_ros.cli.replay import main as replay_main
from navprop_ros.sim.simulate import simulate

from consistency_support import held_out_scenario, parameter_file
from node_process import command, stop

ROOT = Path(__file__).resolve().parents[2]
RATE = 60.0  # 30 min of bag in 30 s


@pytest.fixture(scope='module')
def held_out_bag(tmp_path_factory):
    """Return the held-out run as a bag."""
    path = tmp_path_factory.mktemp('consistency') / 'held_out'
    simulate(held_out_scenario(), path)
    return path


class _Diagnostics:
    """Keeps the node's last /diagnostics status as ``(level, message, values)``."""

    def __init__(self, context):
        from diagnostic_msgs.msg import DiagnosticArray
        self.node = rclpy.create_node('consistency_listener', context=context)
        qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.last = None
        self.seen = []
        self.sub = self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, qos)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'consistency.verdict' in values:
                with self.lock:
                    self.last = (int.from_bytes(status.level, 'little')
                                 if isinstance(status.level, bytes) else int(status.level),
                                 status.message, values)
                    self.seen.append(self.last)

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


def _live(context, bag: Path, params: Path) -> tuple[tuple[int, str, dict], str]:
    """Publish ``bag`` into a node with ``params``; return its last diagnostics and its log."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(context.get_domain_id()))
    diagnostics = _Diagnostics(context)
    node = subprocess.Popen(command('navprop-node') + [
        '--ros-args', '--params-file', str(params), '-p', 'use_sim_time:=true',
        '-p', 'input_qos:=reliable', '-r', 'navigator:=/ins/fix'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while diagnostics.last is None:
            assert node.poll() is None, 'the node exited: ' + stop(node)
            assert time.monotonic() < deadline, 'no /diagnostics from the node'
            time.sleep(0.05)
        assert diagnostics.last[2]['navigator.type'] == 'off'  # nothing on the topic yet
        replay = subprocess.run(command('navprop-replay') + [
            str(bag), '--params', str(params), '--live', '--rate', str(RATE)],
            env=env, capture_output=True, text=True, timeout=300)
        assert replay.returncode == 0, replay.stderr
        last = _settled(diagnostics)
    finally:
        diagnostics.close()
        log = stop(node)
    return last, log


def _settled(diagnostics: _Diagnostics, quiet_s: float = 3.0, timeout_s: float = 60.0):
    """Return the last status once the node's counts have not moved for ``quiet_s``."""
    keys = ('count.navigator.accepted', 'count.fix.accepted', 'count.imu.accepted')
    deadline = time.monotonic() + timeout_s
    seen, since = None, time.monotonic()
    while time.monotonic() < deadline:
        with diagnostics.lock:
            last = diagnostics.last
        counts = tuple(last[2].get(k) for k in keys)
        if counts != seen:
            seen, since = counts, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return last
        time.sleep(0.1)
    raise AssertionError(f'the node did not settle: {seen}')


def _offline_window(bag: Path, params: Path, out: Path) -> dict[str, float | str]:
    assert replay_main([str(bag), '--params', str(params), '--out', str(out)]) == 0
    text = (out / 'summary.txt').read_text()
    m = re.search(r'consistency window: (\w+) \(mean NEES ([\d.]+), containment ([\d.]+), '
                  r'(\d+) of (\d+) fixes, scale ([\d.]+)\)', text)
    assert m, text
    return {'verdict': m.group(1), 'nees': float(m.group(2)), 'containment': float(m.group(3)),
            'epochs': int(m.group(4)), 'scale': float(m.group(6))}


def _check_same_as_offline(values: dict[str, str], offline: dict[str, float | str]) -> None:
    assert values['consistency.verdict'] == offline['verdict']
    assert int(values['consistency.epochs']) == offline['epochs'] == 20
    assert float(values['consistency.nees']) == pytest.approx(offline['nees'], abs=2e-3)
    assert float(values['consistency.containment']) == pytest.approx(offline['containment'])
    assert float(values['consistency.scale']) == pytest.approx(offline['scale'], abs=2e-3)


def test_live_node_says_consistent_with_the_right_parameters(ros_context, held_out_bag,
                                                             tmp_path):
    """The parameters of the simulated IMU: consistent, OK, the offline replay's window."""
    params = parameter_file(tmp_path / 'right.yaml', held_out_scenario(), 1.0)
    (level, message, values), log = _live(ros_context, held_out_bag, params)
    assert values['navigator.type'] == 'navsatfix', (values, log[-2000:])
    assert values['consistency.verdict'] == 'consistent', str((values, message))
    assert level == 0, message
    assert int(values['count.consistency.accepted']) >= 50, values
    assert 'consistency monitor on' in log
    _check_same_as_offline(values, _offline_window(held_out_bag, params, tmp_path / 'out'))


def test_live_node_says_optimistic_with_a_quarter_of_every_sigma(ros_context, held_out_bag,
                                                                 tmp_path):
    """Every 1-sigma a quarter: optimistic at WARN or worse, errors about 4x the prediction."""
    params = parameter_file(tmp_path / 'quarter.yaml', held_out_scenario(), 0.25)
    (level, message, values), log = _live(ros_context, held_out_bag, params)
    assert values['consistency.verdict'] == 'optimistic', (values, message)
    assert level >= 1, message
    scale = float(values['consistency.scale'])
    assert 3.0 < scale < 5.5, values
    assert re.search(r'budget optimistic( \(two windows running\))?: the errors are '
                     r'[\d.]+x the predicted size over the last 20 fixes', message), message
    assert level == 2 and 'two windows running' in message, message  # 57 of 59 fixes seen
    assert '[WARN]' in log and 'consistency: budget optimistic' in log
    _check_same_as_offline(values, _offline_window(held_out_bag, params, tmp_path / 'out'))
