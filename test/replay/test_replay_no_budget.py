# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-replay on an IMU without orientation: exit 2 with the node's cause (issue 24.2).

The rover slice's ``/imu/data_raw`` is a raw MEMS IMU: every message has
``orientation_covariance[0] = -1`` (REP-145: no orientation).
"""

import subprocess
import sys
from pathlib import Path

from navprop_ros.pipeline.routing import NO_ORIENTATION_CAUSE

ROOT = Path(__file__).resolve().parents[2]
ROVER = ROOT / 'test' / 'data' / 'rover_slice'
RAW = ['--remap', 'imu:=/imu/data_raw']


def _replay(*args):
    return subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay', *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_heading_from_an_imu_without_orientation_exits_2(tmp_path):
    """It used to exit 0 with "0 snapshots", a 0-byte budget.csv and an empty plot."""
    params = tmp_path / 'imu.yaml'
    params.write_text('navprop:\n  ros__parameters:\n    heading: {source: imu}\n'
                      '    speed: {source: odom}\n')
    out = tmp_path / 'out'
    proc = _replay(ROVER, '--params', params, *RAW, '--out', out)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr
    error = proc.stderr.strip().splitlines()[-1]
    assert error.startswith(f'navprop-replay: error: {ROVER}: no budget: '), error
    assert NO_ORIENTATION_CAUSE in error and 'on /imu/data_raw without orientation' in error
    # nothing that looks like a result: no budget.csv, plot, summary or (empty) output bag
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())
    # the directory is free for the corrected run, without --overwrite
    params.write_text('navprop:\n  ros__parameters:\n    heading: {source: odom}\n'
                      '    speed: {source: odom}\n')
    proc = _replay(ROVER, '--params', params, *RAW, '--out', out)
    assert proc.returncode == 0, proc.stderr
    assert (out / 'budget.csv').read_text().count('\n') > 100


def test_no_heading_topic_does_not_suggest_an_imu_without_orientation(tmp_path):
    """heading.source topic and no /heading: the fix offered is not heading.source imu."""
    proc = _replay(ROVER, *RAW, '--out', tmp_path / 'out')
    assert proc.returncode == 2, proc.stderr
    assert 'no heading: heading.source is topic but topic /heading is not in the bag' \
        in proc.stderr
    assert 'set heading.source: imu' not in proc.stderr
    assert 'set heading.source: odom' in proc.stderr
    assert 'the IMU on /imu/data_raw has no orientation' in proc.stderr
