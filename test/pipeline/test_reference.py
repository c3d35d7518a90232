# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Reference pairing: fixes and INS outputs written to a real bag, read back and paired."""

import math

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.pipeline.reference import fix_record, InsTrack

T = TYPESTORE.types
START = 1_700_000_000 * 10 ** 9


def _navsatfix(stamp_ns, lat, lon, cov_type, sigma=0.5):
    return T['sensor_msgs/msg/NavSatFix'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9), frame_id='gnss'),
        status=T['sensor_msgs/msg/NavSatStatus'](status=0, service=1),
        latitude=lat, longitude=lon, altitude=10.0,
        position_covariance=np.diag([sigma ** 2, sigma ** 2, 4.0]).reshape(-1) if cov_type
        else np.zeros(9), position_covariance_type=cov_type)


def test_pairs_within_50_ms_by_header_stamp(tmp_path):
    """Each fix gets the INS output nearest its header stamp, within 50 ms, or none."""
    writer = Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    c_fix = writer.add_connection('/fix', 'sensor_msgs/msg/NavSatFix', typestore=TYPESTORE)
    c_ins = writer.add_connection('/ins/fix', 'sensor_msgs/msg/NavSatFix', typestore=TYPESTORE)
    for k in range(5):  # INS at 1 Hz, 1e-5 deg north of the true 45 N
        ins_ns = START + k * 10 ** 9
        writer.write(c_ins, ins_ns, TYPESTORE.serialize_cdr(
            _navsatfix(ins_ns, 45.0 + 1e-5, 7.0, 0), 'sensor_msgs/msg/NavSatFix'))
    # stamped 30 ms after the 2-s output (logged 0.5 s late), 70 ms after the 3-s one
    for offset_ns, cov_type in ((2 * 10 ** 9 + 30_000_000, 2), (3 * 10 ** 9 + 70_000_000, 0)):
        writer.write(c_fix, START + offset_ns + 500_000_000, TYPESTORE.serialize_cdr(
            _navsatfix(START + offset_ns, 45.0, 7.0, cov_type), 'sensor_msgs/msg/NavSatFix'))
    writer.close()
    ins, fixes = InsTrack(), []
    with AnyReader([tmp_path / 'bag'], default_typestore=TYPESTORE) as reader:
        for conn, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/ins/fix':
                ins.add(t_ns, msg)
            else:
                fixes.append(fix_record(msg, t_ns * 1e-9, default_sigma_m=3.0))
    assert len(ins) == 5
    first, second = fixes
    assert math.isclose(first.stamp_s, 1_700_000_002.03, abs_tol=1e-6)  # header, not log time
    assert np.allclose(np.diag(first.cov_m2), [0.25, 0.25, 4.0])
    assert np.allclose(second.cov_m2, np.eye(3) * 9.0)  # unknown covariance: the default
    error = ins.error_at(first)
    # 1e-5 deg of latitude at 45 N: the meridian radius times the angle
    e2 = 0.0066943799901413165
    r_n = 6_378_137.0 * (1 - e2) / (1 - e2 * math.sin(math.radians(45.0)) ** 2) ** 1.5
    assert abs(error[0]) < 1e-9 and math.isclose(error[1], math.radians(1e-5) * r_n, rel_tol=1e-9)
    assert ins.error_at(second) is None  # 70 ms from the nearest INS output
    assert InsTrack().error_at(first) is None
