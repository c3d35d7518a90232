# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The shipped config/jackal.yaml replays the bundled Jackal bag as the README says.

Independent truth: the azimuth-misalignment term of the report's model is,
for a run much shorter than the Schuler period, the initial azimuth error
times the vehicle's displacement since alignment. The displacement is
integrated here from the bag itself (heading from the IMU orientation, speed
from the odometry twist), so the budget's ``misalignment_z_m`` column checks
that the replay took heading and speed from where ``config/jackal.yaml`` says.
"""

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

ROOT = Path(__file__).resolve().parents[2]
JACKAL = ROOT / 'bags' / 'jackal_imu_odom.bag'
ARCSEC_RAD = math.pi / 180.0 / 3600.0


def _bag_heading_and_speed():
    """Return (imu: (n, 2) stamp, heading rad cw from north), (odom: (m, 2) stamp, speed)."""
    imu, odom = [], []
    with AnyReader([JACKAL]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if conn.topic == '/imu/data':
                q = msg.orientation
                yaw_enu = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
                imu.append((stamp, math.pi / 2 - yaw_enu))
            else:
                v = msg.twist.twist.linear
                odom.append((stamp, math.hypot(v.x, v.y)))
    return np.array(imu), np.array(odom)


def _held(series, t):
    return series[max(np.searchsorted(series[:, 0], t, side='right') - 1, 0), 1]


def _displacement(imu, odom, t_start, stamps, dt=0.01):
    """Return |displacement| (m) since ``t_start`` at each of ``stamps`` (zero-order hold)."""
    pos, t, out = np.zeros(2), t_start, []
    for stamp in stamps:
        while t < stamp - 1e-9:
            heading = _held(imu, t)
            pos += _held(odom, t) * dt * np.array([math.sin(heading), math.cos(heading)])
            t += dt
        out.append(float(np.linalg.norm(pos)))
    return np.array(out)


def test_jackal_yaml_replays_the_jackal_bag_with_heading_from_imu_and_speed_from_odom(tmp_path):
    """Every message used; alignment at the first IMU sample; the azimuth term is psi * |d|."""
    # psi * |d| is the report model's azimuth term: config/jackal.yaml with model: report
    # (the full model's term also integrates the recorded specific force)
    params = tmp_path / 'jackal.yaml'
    params.write_text((ROOT / 'config' / 'jackal.yaml').read_text() + '    model: report\n')
    proc = subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay', str(JACKAL),
                           '--params', str(params),
                           '--remap', 'imu:=/imu/data',
                           '--remap', 'odom:=/jackal_velocity_controller/odom',
                           '--out', str(tmp_path / 'j')], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = (tmp_path / 'j' / 'summary.txt').read_text()
    assert 'messages read: 6121 = processed 6121 + rejected 0' in summary
    assert 'aligned=1' in summary
    with open(tmp_path / 'j' / 'budget.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    stamps = np.array([float(r['time_s']) for r in rows])
    imu, odom = _bag_heading_and_speed()
    # heading from the IMU: aligned at its first sample, first output one period later
    assert stamps[0] == imu[0, 0] + 1.0 and len(rows) == 61
    expected = 30.0 * ARCSEC_RAD * _displacement(imu, odom, imu[0, 0], stamps)
    got = np.array([float(r['misalignment_z_sigma_m']) for r in rows])
    assert np.max(np.abs(got - expected)) <= 0.01 * np.max(expected)
    assert np.max(expected) > 1e-3  # the robot moved: 7 m or more from where it aligned
