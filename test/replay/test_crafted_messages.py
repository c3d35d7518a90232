# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A bag holding messages that are not what their topic says: counted, and the replay goes on."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.messages.cdr import encode_imu_cdr

ROOT = Path(__file__).resolve().parents[2]
IMU = 'sensor_msgs/msg/Imu'
FLOAT64 = 'std_msgs/msg/Float64'
T0_NS = 1_700_000_000 * 10**9


def _imu_rows(n: int) -> np.ndarray:
    stamps = T0_NS + np.arange(n, dtype=np.int64) * 10_000_000
    quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    force = np.tile([0.0, 0.0, 9.80665], (n, 1))
    covariances = (np.zeros(9), np.zeros(9), np.zeros(9))
    return encode_imu_cdr(stamps, quaternion, np.zeros((n, 3)), force, frame_id='imu',
                          covariances=covariances)


def _write(path: Path, *, crafted_messages: bool = True) -> None:
    """60 s of 100-Hz IMU with heading and speed; one crafted IMU and one bad heading."""
    rows = _imu_rows(6000)
    heading = bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[FLOAT64](data=50.0), FLOAT64))
    speed = bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[FLOAT64](data=0.0), FLOAT64))
    crafted = bytearray(bytes(rows[3000]))
    crafted[12:16] = (2**31 + 5).to_bytes(4, 'little')
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        imu = writer.add_connection('/imu', IMU, typestore=TYPESTORE)
        hdg = writer.add_connection('/heading', FLOAT64, typestore=TYPESTORE)
        spd = writer.add_connection('/speed', FLOAT64, typestore=TYPESTORE)
        for k in range(6000):
            t_ns = T0_NS + k * 10_000_000
            bad = crafted_messages and k == 3000
            writer.write(imu, t_ns, bytes(crafted) if bad else bytes(rows[k]))
            if k % 10 == 0:
                bad = crafted_messages and k == 4000
                writer.write(hdg, t_ns, b'\x00\x01' if bad else heading)
                writer.write(spd, t_ns, speed)


def _replay(bag: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay', str(bag),
                           '--out', str(out)], capture_output=True, text=True, timeout=300)


def _radii(out: Path) -> np.ndarray:
    with (out / 'budget.csv').open() as stream:
        return np.array([float(row['radius_m']) for row in csv.DictReader(stream)])


def test_crafted_imu_and_heading_are_counted_not_a_traceback(tmp_path):
    """The replay counts each as conversion_error, as the node does, and exits 0."""
    bag = tmp_path / 'crafted'
    _write(bag)
    proc = _replay(bag, tmp_path / 'out')
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    summary = (tmp_path / 'out' / 'summary.txt').read_text()
    assert 'imu.conversion_error=1' in summary, summary
    assert 'heading.conversion_error=1' in summary, summary
    assert 'imu.accepted=5999' in summary, summary


def test_dropping_what_cannot_be_read_never_shrinks_the_budget(tmp_path):
    """The invariant: the budget with the crafted messages is never below the clean bag's.

    The reference is the same recording with the two messages intact (the
    crafted IMU is a copy of a resting sample, the bad heading of a constant
    one), so every published radius must be at least the reference's.
    """
    for name, crafted in (('crafted', True), ('clean', False)):
        _write(tmp_path / name, crafted_messages=crafted)
        assert _replay(tmp_path / name, tmp_path / f'out_{name}').returncode == 0
    crafted, clean = _radii(tmp_path / 'out_crafted'), _radii(tmp_path / 'out_clean')
    assert crafted.shape == clean.shape and clean.size >= 59
    assert np.all(crafted >= clean), np.max(clean - crafted)
