# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Replayer: a simulated bag fed to sinks, against the replay's files and the bag's counts."""

from pathlib import Path

from rosbags.highlevel import AnyReader

from navprop_ros.bags.bagio import Bag
from navprop_ros.pipeline.build import load_params, tool_pipeline
from navprop_ros.replay.replayer import Replayer
from navprop_ros.replay.run import replay_bag
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'


class _Collect:
    def __init__(self):
        self.snaps = []

    def write(self, snap):
        self.snaps.append(snap)


def test_sinks_get_every_snapshot_and_messages_are_accounted(tmp_path):
    """Two sinks see the same snapshots as the CSV rows; every routed message is read."""
    sc = load_scenario(SHORT, {'trajectory': {'legs': [
        {'heading_deg': 30.0, 'speed_kt': 80.0, 'duration_s': 200.0}]}})
    simulate(sc, tmp_path / 'bag')
    params = load_params(None)
    first, second = _Collect(), _Collect()
    with Bag(tmp_path / 'bag') as bag:
        replayer = Replayer(bag, tool_pipeline(params), {}, [first, second])
        assert replayer.run() is True
        result = replayer.result(tmp_path / 'bag', tmp_path / 'o', len(first.snaps),
                                 interrupted=False)
    assert first.snaps == second.snaps and len(first.snaps) > 100
    with AnyReader([tmp_path / 'bag']) as reader:
        routed = sum(c.msgcount for c in reader.connections if c.topic != '/ins/fix')
        ins = sum(c.msgcount for c in reader.connections if c.topic == '/ins/fix')
    assert (result.read, result.processed, result.reference_read) == (routed, routed, ins)
    assert result.consistency is not None and result.consistency.epochs == 6  # 30 s ... 180 s
    assert len(replayer.fix_times) == 6
    written = replay_bag(tmp_path / 'bag', params, {}, tmp_path / 'o')
    rows = (tmp_path / 'o' / 'budget.csv').read_text().splitlines()[1:]
    assert len(rows) == written.snapshots == len(first.snaps)
    assert [float(r.split(',')[1]) for r in rows] == \
        [float(format(s.radius_m, '.9g')) for s in first.snaps]
