# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The replay's output writers: snapshots written to a real MCAP bag and CSV, read back."""

import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from navprop_ros.core.results import Snapshot
from navprop_ros.tools.bagio import TYPESTORE
from navprop_ros.tools.errors import OutputPathError
from navprop_ros.tools.replay_outputs import BudgetSeries, OUTPUT_TOPICS, OutputBag


def _snap(k):
    cov = np.diag([4.0 + k, 9.0, 16.0])
    return Snapshot(stamp_s=1_700_000_000.5 + k, elapsed_s=float(k), cov_pos=cov,
                    cov_att=np.eye(3) * 1e-8, radius_m=100.0 * (k + 1), bound_m=250.0 * (k + 1),
                    time_to_update_s=math.inf if k == 0 else 0.0, update_needed=k > 0,
                    terms={'gyro_bias_x': 1.0 / 3.0, 'misalignment_z': 2.0},
                    heading_rad=0.0, speed_mps=41.0)


def test_output_bag_round_trip(tmp_path):
    """Six topics per snapshot, stamped and logged at its time, with its numbers."""
    out = OutputBag(tmp_path / 'outputs', 'map', threshold_m=400.0, use_envelope=True)
    for k in range(3):
        out.write(_snap(k))
    out.close()
    got: dict[str, list] = {}
    with AnyReader([tmp_path / 'outputs'], default_typestore=TYPESTORE) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == OUTPUT_TOPICS
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    stamps = [1_700_000_000_500_000_000 + k * 10 ** 9 for k in range(3)]
    assert [t for t, _ in got['/navprop/covariance']] == stamps
    cov = got['/navprop/covariance'][1][1]
    assert cov.header.frame_id == 'map' and cov.header.stamp.nanosec == 500_000_000
    assert cov.pose.covariance[0] == 5.0 and cov.pose.covariance[7] == 9.0
    assert [m.data for _, m in got['/navprop/horizontal_error']] == [100.0, 200.0, 300.0]
    assert [m.data for _, m in got['/navprop/update_needed']] == [False, True, True]
    # bound 250 m < 400 m: OK; forecast, bound 500 m and 750 m >= 400 m: ERROR
    assert [m.status[0].level for _, m in got['/diagnostics']] == [0, 2, 2]
    status = got['/diagnostics'][1][1].status[0]
    assert status.name == 'navprop: inertial error budget'
    assert {kv.key: kv.value for kv in status.values}['term.misalignment_z_m'] == '2.000'


def test_output_bag_refuses_a_foreign_directory(tmp_path):
    """An existing directory that is not an output bag is not replaced."""
    (tmp_path / 'outputs').mkdir()
    (tmp_path / 'outputs' / 'keep.txt').write_text('mine')
    with pytest.raises(OutputPathError, match='exists and is not an output bag'):
        OutputBag(tmp_path / 'outputs', 'map', threshold_m=1.0, use_envelope=False)
    assert (tmp_path / 'outputs' / 'keep.txt').read_text() == 'mine'


def test_budget_series_csv(tmp_path):
    """Header from the first snapshot's terms; 6 decimals for time, 9 significant digits."""
    series = BudgetSeries()
    assert series.csv() == ''
    series.write(_snap(0))
    series.write(_snap(1))
    (tmp_path / 'budget.csv').write_text(series.csv())
    lines = (tmp_path / 'budget.csv').read_text().splitlines()
    assert lines == [
        'time_s,radius_m,bound_m,time_to_update_s,update_needed,gyro_bias_x_m,misalignment_z_m',
        '1700000000.500000,100,250,inf,0,0.333333333,2',
        '1700000001.500000,200,500,0,1,0.333333333,2']
    assert [r[1] for r in series.rows] == [100.0, 200.0]
