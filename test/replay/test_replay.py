# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-replay: real bags round-tripped through the CLI in tmp_path."""

import csv
import io
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.replay.outputs import OUTPUT_TOPICS
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
JACKAL = ROOT / 'bags' / 'jackal_imu_odom.bag'
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
T = TYPESTORE.types
JACKAL_PARAMS = 'navprop:\n  ros__parameters:\n    heading: {source: imu}\n' \
    '    speed: {source: odom}\n'
JACKAL_REMAP = ['--remap', 'imu:=/imu/data', '--remap', 'odom:=/jackal_velocity_controller/odom']


def _run(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    """Simulate the short scenario once."""
    out = tmp_path_factory.mktemp('sim') / 'short'
    simulate(load_scenario(SHORT), out)
    return out


@pytest.fixture(scope='module')
def replayed(sim_bag, tmp_path_factory):
    """Replay the short bag once with the default parameters."""
    out = tmp_path_factory.mktemp('replay')
    proc = _run(sim_bag, '--out', out)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def _summary_counts(text):
    m = re.search(r'messages read: (\d+) = processed (\d+) \+ rejected (\d+)', text)
    return tuple(int(x) for x in m.groups())


def test_outputs_written_and_accounted(sim_bag, replayed):
    """CSV, summary, plot and bag exist; every routed message is accounted for."""
    out, proc = replayed
    for name in ('budget.csv', 'summary.txt', 'budget.png'):
        assert (out / name).stat().st_size > 0
    with AnyReader([sim_bag]) as reader:
        routed = sum(c.msgcount for c in reader.connections
                     if c.topic in ('/imu', '/heading', '/speed', '/temperature', '/fix'))
    read, processed, rejected = _summary_counts((out / 'summary.txt').read_text())
    assert read == routed and processed + rejected == read and rejected == 0
    assert len(proc.stdout.strip().splitlines()) == 1
    assert f'{routed} messages' in proc.stdout
    # times in minutes since the bag's first log time (the CSV keeps the stamps)
    with AnyReader([sim_bag]) as reader:
        start_s = reader.start_time * 1e-9
    stamps = [float(line.split(',')[0])
              for line in (out / 'budget.csv').read_text().splitlines()[1:]]
    assert (f'time: outputs from {(stamps[0] - start_s) / 60:.1f} to '
            f'{(stamps[-1] - start_s) / 60:.1f} min since the bag\'s start'
            in (out / 'summary.txt').read_text())


def test_output_bag_types_and_stamps(replayed):
    """The output bag has the node's topics and types, stamped at the CSV times."""
    out, _ = replayed
    rows = list(csv.DictReader(io.StringIO((out / 'budget.csv').read_text())))
    csv_ns = [int(round(float(r['time_s']) * 1e9)) for r in rows]
    with AnyReader([out / 'outputs']) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == OUTPUT_TOPICS
        stamps, logs, radii = [], [], []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/navprop/covariance':
                stamps.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
                logs.append(t)
                assert msg.header.frame_id == 'map'
                assert msg.pose.covariance.shape == (36,)
            if conn.topic == '/navprop/horizontal_error':
                radii.append(msg.data)
    assert stamps == logs
    assert [abs(a - b) <= 1000 for a, b in zip(stamps, csv_ns)] == [True] * len(rows)
    assert len(stamps) == len(rows)
    assert np.allclose(radii, [float(r['radius_m']) for r in rows], rtol=1e-8)


def test_csv_deterministic_and_jobs_identical(tmp_path):
    """Two bags with --jobs 2 give byte-identical CSVs to two serial runs."""
    legs = {'trajectory': {'legs': [{'heading_deg': 30.0, 'speed_kt': 80.0,
                                     'duration_s': 120.0}]}}
    simulate(load_scenario(SHORT, legs), tmp_path / 'a')
    simulate(load_scenario(SHORT, dict(legs, seed=4)), tmp_path / 'b')
    proc = _run(tmp_path / 'a', tmp_path / 'b', '--jobs', '2', '--out', tmp_path / 'par')
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.strip().splitlines()) == 2
    from navprop_ros.cli.replay import main
    assert main([str(tmp_path / 'a'), str(tmp_path / 'b'), '--out', str(tmp_path / 'ser')]) == 0
    for name in ('a', 'b'):
        assert (tmp_path / 'par' / name / 'budget.csv').read_bytes() == \
            (tmp_path / 'ser' / name / 'budget.csv').read_bytes()
    assert (tmp_path / 'par' / 'a' / 'budget.csv').read_bytes() != \
        (tmp_path / 'par' / 'b' / 'budget.csv').read_bytes()


def test_csv_byte_identical_rerun(sim_bag, replayed, tmp_path):
    """The same bag and parameters give a byte-identical CSV, in-process too."""
    from navprop_ros.cli.replay import main
    assert main([str(sim_bag), '--out', str(tmp_path / 'again')]) == 0
    assert (tmp_path / 'again' / 'budget.csv').read_bytes() == \
        (replayed[0] / 'budget.csv').read_bytes()


def test_consistency_in_summary(replayed):
    """The bag has fixes and an INS output: containment and NEES are reported."""
    out, _ = replayed
    text = (out / 'summary.txt').read_text()
    m = re.search(r'consistency: (\d+) epochs; containment at 95%: ([\d.]+)%', text)
    assert m, text
    # fixes at 30 s, 60 s, ... 690 s (23), minus the 4 inside the 200-320 s outage
    assert int(m.group(1)) == 23 - 4
    assert 'mean NEES' in text and 'chi-square 2-dof expectation 2.000' in text


def test_jackal_ros1_with_remaps(tmp_path):
    """The real ROS 1 bag works with heading from the IMU and speed from odometry."""
    params = tmp_path / 'jackal.yaml'
    params.write_text(JACKAL_PARAMS)
    proc = _run(JACKAL, '--params', params, *JACKAL_REMAP, '--out', tmp_path / 'j')
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / 'j' / 'summary.txt').read_text()
    assert _summary_counts(text) == (6121, 6121, 0)
    # the heading is the IMU's own (counted with the IMU); without it nothing aligns
    assert 'imu.accepted=3061' in text and 'speed.accepted=3060' in text
    assert 'aligned=1' in text
    rows = (tmp_path / 'j' / 'budget.csv').read_text().splitlines()
    assert len(rows) - 1 == 61  # 60 s of data at 1 Hz from alignment, both ends
    # the covariance pose sits at the vehicle: the last odometry position read before it
    with AnyReader([JACKAL]) as reader:
        conns = [c for c in reader.connections if c.topic == JACKAL_REMAP[3].split(':=')[1]]
        odom = [(t, reader.deserialize(raw, c.msgtype).pose.pose.position)
                for c, t, raw in reader.messages(connections=conns)]
    poses = _covariance_poses(tmp_path / 'j' / 'outputs')
    assert len(poses) == 61
    moved = 0
    for stamp, xyz in poses:
        # the odometry read just before the snapshot was written: within 0.1 s of its stamp
        near = [(p.x, p.y, p.z) for t, p in odom if abs(t - stamp) <= 100_000_000]
        assert xyz in near, (stamp, xyz)
        moved += math.hypot(xyz[0], xyz[1]) > 1.0
    assert moved > 30  # the Jackal drives off: the pose is not the origin


def _covariance_poses(outputs):
    """Return ``[(stamp ns, (x, y, z))]`` of /navprop/covariance in an output bag."""
    with AnyReader([outputs]) as reader:
        conns = [c for c in reader.connections if c.topic == '/navprop/covariance']
        out = []
        for c, t, raw in reader.messages(connections=conns):
            p = reader.deserialize(raw, c.msgtype).pose.pose.position
            out.append((t, (p.x, p.y, p.z)))
    return out


def _enu_exact(lat0, lon0, alt0, lat, lon, alt):
    """Return east, north, up: the WGS-84 ECEF difference rotated at the origin."""
    a, e2 = 6378137.0, 6.69437999014e-3

    def ecef(la, lo, h):
        la, lo = math.radians(la), math.radians(lo)
        n = a / math.sqrt(1 - e2 * math.sin(la) ** 2)
        return np.array([(n + h) * math.cos(la) * math.cos(lo),
                         (n + h) * math.cos(la) * math.sin(lo), (n * (1 - e2) + h) * math.sin(la)])
    d = ecef(lat, lon, alt) - ecef(lat0, lon0, alt0)
    la, lo = math.radians(lat0), math.radians(lon0)
    rot = np.array([[-math.sin(lo), math.cos(lo), 0.0],
                    [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
                    [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)]])
    return rot @ d


def test_covariance_pose_at_the_last_fix(sim_bag, replayed):
    """Without odometry the pose is the last fix in the tangent plane at the first fix.

    The truth here is the ECEF difference rotated into ENU at the first fix,
    written out again; before the first fix the pose is the origin.
    """
    out, _ = replayed
    with AnyReader([sim_bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/fix']
        fixes = [(t, reader.deserialize(raw, c.msgtype))
                 for c, t, raw in reader.messages(connections=conns)]
    fix_t = np.array([t for t, _ in fixes])
    first = fixes[0][1]
    checked = 0
    for stamp, xyz in _covariance_poses(out / 'outputs'):
        k = int(np.searchsorted(fix_t, stamp, side='right')) - 1
        if k < 0:
            assert xyz == (0.0, 0.0, 0.0)
            continue
        f = fixes[k][1]
        want = _enu_exact(first.latitude, first.longitude, first.altitude,
                          f.latitude, f.longitude, f.altitude)
        got = np.array(xyz)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-6)
        checked += 1
    assert checked > 100 and np.linalg.norm(got[:2]) > 1000.0  # it moved kilometres


def _bad_imu_bag(path, frame_ids=('imu',), big_endian_headings=False):
    """Write IMU + heading with one NaN IMU sample and one repeated IMU stamp.

    ``big_endian_headings``: the headings in big-endian CDR (NaN at one of them),
    which the replay's direct little-endian ``Float64`` read does not take.
    """
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    c_imu = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=TYPESTORE)
    c_head = writer.add_connection('/heading', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    stamps = [k * 0.1 for k in range(50)]
    stamps[20] = stamps[19]  # a repeat
    for k, st in enumerate(stamps):
        ns = int(round((100 + st) * 1e9))
        time = T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
        vec = T['geometry_msgs/msg/Vector3']
        imu = T['sensor_msgs/msg/Imu'](
            header=T['std_msgs/msg/Header'](stamp=time,
                                            frame_id=frame_ids[k % len(frame_ids)]),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9),
            angular_velocity=vec(x=math.nan if k == 30 else 0.0, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vec(x=0.0, y=0.0, z=9.8),
            linear_acceleration_covariance=np.zeros(9))
        log = int(round((100 + k * 0.1) * 1e9))
        writer.write(c_imu, log, TYPESTORE.serialize_cdr(imu, 'sensor_msgs/msg/Imu'))
        if big_endian_headings:
            heading = b'\x00\x00\x00\x00' + struct.pack('>d', math.nan if k == 40 else 45.0 + k)
        else:
            heading = TYPESTORE.serialize_cdr(T['std_msgs/msg/Float64'](data=45.0 + k),
                                              'std_msgs/msg/Float64')
        writer.write(c_head, log + 1, heading)
    writer.close()


def test_rejections_counted(tmp_path):
    """A NaN and a repeated stamp are rejected with their reasons; totals add up."""
    _bad_imu_bag(tmp_path / 'bad')
    params = tmp_path / 'p.yaml'
    params.write_text('navprop:\n  ros__parameters:\n    time_source: receive\n')
    from navprop_ros.cli.replay import main
    assert main([str(tmp_path / 'bad'), '--params', str(params), '--out', str(tmp_path / 'o')]) == 0
    text = (tmp_path / 'o' / 'summary.txt').read_text()
    assert _summary_counts(text) == (100, 99, 1)
    assert 'rejected imu.non_finite: 1' in text
    assert main([str(tmp_path / 'bad'), '--out', str(tmp_path / 'h')]) == 0  # header stamps
    text = (tmp_path / 'h' / 'summary.txt').read_text()
    assert _summary_counts(text) == (100, 98, 2)
    assert 'rejected imu.time_repeat: 1' in text and 'rejected imu.non_finite: 1' in text


@pytest.mark.parametrize('case', ['sim', 'bad', 'jackal', 'mixed', 'big_endian'])
def test_batched_imu_path_equals_message_by_message(case, sim_bag, tmp_path):
    """The replay's array path for IMU runs gives the node's one-by-one numbers, byte for byte."""
    from navprop_ros.pipeline.build import load_params
    from navprop_ros.replay.run import replay_bag
    params, remaps = load_params(None), {}
    if case == 'sim':
        bag = sim_bag
    elif case in ('bad', 'mixed', 'big_endian'):
        # 'mixed': frame ids of two lengths, so that runs fall back to one-by-one decoding
        bag = tmp_path / case
        _bad_imu_bag(bag, ('imu', 'imu', 'imu_link') if case == 'mixed' else ('imu',),
                     big_endian_headings=case == 'big_endian')
    else:
        # a ROS 1 bag (no CDR), converted to rosbag2 so that the array path runs on it
        bag = tmp_path / 'jackal'
        with AnyReader([JACKAL], default_typestore=TYPESTORE) as reader:
            writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.open()
            conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                     for c in reader.connections}
            for conn, t_ns, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                writer.write(conns[conn.topic], t_ns, TYPESTORE.serialize_cdr(msg, conn.msgtype))
            writer.close()
        (tmp_path / 'p.yaml').write_text(JACKAL_PARAMS)
        params = load_params(tmp_path / 'p.yaml')
        remaps = {'imu': '/imu/data', 'odom': '/jackal_velocity_controller/odom'}
    texts = []
    for batch_imu in (True, False):
        out = tmp_path / f'out_{batch_imu}'
        result = replay_bag(bag, params, remaps, out, batch_imu=batch_imu)
        summary = (out / 'summary.txt').read_text()
        texts.append(((out / 'budget.csv').read_bytes(), result.read, result.processed,
                      dict(result.rejected), result.counters,
                      re.sub(r'replay time: .*', '', summary)))
    assert texts[0] == texts[1]
    assert texts[0][0].count(b'\n') > 3
    if case in ('bad', 'mixed'):
        assert texts[0][3] == {'imu.non_finite': 1, 'imu.time_repeat': 1}
    if case == 'big_endian':
        assert texts[0][3] == {'imu.non_finite': 1, 'imu.time_repeat': 1,
                               'heading.non_finite': 1}


def test_full_model_replays_like_the_node(tmp_path):
    """model: full replays (built by params.engine_config, as in the node), batched or not.

    On a 2-min cut of the short scenario (a turn, fixes and an outage): the full
    model's forecast costs ~0.1 s per tick, so the 12-min bag took 145 s here.
    """
    from navprop_ros.core.models.full_model import FULL_TERM_NAMES
    from navprop_ros.pipeline.build import load_params
    from navprop_ros.replay.run import replay_bag
    legs = [{'heading_deg': 30.0, 'speed_kt': 80.0, 'duration_s': 60.0},
            {'heading_deg': 120.0, 'speed_kt': 60.0, 'duration_s': 50.0}]
    bag = tmp_path / 'short4'
    simulate(load_scenario(SHORT, {'trajectory': {'legs': legs},
                                   'fixes': {'outages': [[40.0, 100.0]]}}), bag)
    (tmp_path / 'p.yaml').write_text('navprop:\n  ros__parameters:\n    model: full\n')
    params = load_params(tmp_path / 'p.yaml')
    csvs = []
    for batch_imu in (True, False):
        out = tmp_path / f'full_{batch_imu}'
        result = replay_bag(bag, params, {}, out, batch_imu=batch_imu)
        assert result.snapshots > 10 and not result.rejected
        csvs.append((out / 'budget.csv').read_text())
    assert csvs[0] == csvs[1]
    header = csvs[0].splitlines()[0].split(',')
    # the full model's terms, 1-sigma (beside the 95 % radius_m)
    assert header[5] == 'protection_level_m' and header[-1] == 'intervals'
    assert header[6:-1] == [name + '_sigma_m' for name in FULL_TERM_NAMES]


def _cases(tmp, sim_bag):
    shutil.copy(JACKAL, tmp / 'ros1.mcap')
    (tmp / 'zero.mcap').write_bytes(b'')
    shutil.copy(next(sim_bag.glob('*.mcap')), tmp / 'plugin.db3')
    (tmp / 'unknown.yaml').write_text('navprop:\n  ros__parameters:\n    gyro_drift: 1.0\n')
    (tmp / 'range.yaml').write_text('navprop:\n  ros__parameters:\n    alert:\n'
                                    '      probability: 1.5\n')
    only_heading = tmp / 'noimu'
    writer = Writer(only_heading, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/heading', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    writer.write(conn, 10, TYPESTORE.serialize_cdr(T['std_msgs/msg/Float64'](data=1.0),
                                                   'std_msgs/msg/Float64'))
    writer.close()
    return [
        ([tmp / 'missing'], 'no such bag'),
        ([tmp / 'zero.mcap'], 'empty (0 bytes)'),
        ([tmp / 'ros1.mcap'], 'ROS 1 bag'),
        ([tmp / 'plugin.db3'], 'wrong storage plugin'),
        ([only_heading], 'no IMU'),
        ([sim_bag, '--remap', 'imu:=/heading'], '/heading (role imu) has type'),
        ([sim_bag, '--remap', 'fix:=/gps/fix'], 'topic /gps/fix'),
        ([sim_bag, '--remap', 'imu=/imu'], 'NAME:=TOPIC'),
        ([sim_bag, '--params', tmp / 'unknown.yaml'], 'gyro_drift: unknown parameter'),
        ([sim_bag, '--params', tmp / 'range.yaml'], 'alert.probability'),
        ([JACKAL, *JACKAL_REMAP], 'no heading'),
        ([sim_bag, '--out', 'out/../../escape'], 'with .. is refused'),
        ([sim_bag, '--out', tmp / 'unknown.yaml'], 'exists and is not a directory'),
        ([sim_bag, sim_bag, '--out', tmp / 'unknown.yaml'], 'exists and is not a directory'),
        ([sim_bag, '--out', tmp / 'unknown.yaml' / 'sub'], 'unknown.yaml is not a directory'),
        # several rules after one flag, the bag after them: the second rule applies
        (['--remap', 'imu:=/imu', 'fix:=/gps/fix', sim_bag], 'topic /gps/fix'),
        ([sim_bag, '--remap', 'imu:=/imu', 'fix=/gps/fix'], 'NAME:=TOPIC'),
        ([sim_bag, '--ros-args', '-r', '/imu:=/x'], '--ros-args: ROS arguments are for --live'),
    ]


def test_bad_inputs_exit_2(sim_bag, tmp_path, capsys):
    """Every bad input exits 2 with a message naming the thing (no traceback)."""
    from navprop_ros.cli.replay import main
    for k, (args, message) in enumerate(_cases(tmp_path, sim_bag)):
        if '--out' not in args:
            args = [*args, '--out', tmp_path / 'o']
        args = [str(a) for a in args]
        if k < 2 or 'not a directory' in message:  # the real command line for a few
            proc = _run(*args)
            status, err = proc.returncode, proc.stderr
            assert 'Traceback' not in err
        else:
            status = main(args)
            err = capsys.readouterr().err
        assert status == 2, (args, err)
        assert message in err, (message, err)
        assert err.startswith('navprop-replay: error: ')


def test_truncated_bag_prefix(sim_bag, replayed, tmp_path, capsys):
    """A bag cut mid-way: outputs for the prefix, a note where it stopped, exit 2."""
    from navprop_ros.cli.replay import main
    data = next(sim_bag.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * 0.6)])
    assert main([str(cut), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'truncated or corrupt bag' in err and 'stopped at log time' in err
    text = (tmp_path / 'o' / 'summary.txt').read_text()
    assert 'TRUNCATED: stopped at log time' in text
    rows = (tmp_path / 'o' / 'budget.csv').read_text().splitlines()
    full = (replayed[0] / 'budget.csv').read_text().splitlines()
    assert 1 < len(rows) < len(full)
    assert rows == full[:len(rows)]  # the prefix gives the same numbers
    with AnyReader([tmp_path / 'o' / 'outputs']) as reader:
        assert sum(c.msgcount for c in reader.connections) == len(OUTPUT_TOPICS) * (len(rows) - 1)


def test_live_publishes_with_clock(sim_bag, tmp_path):
    """--live publishes the bag's topics and /clock; rclpy gets the ROS arguments only."""
    import rclpy  # real rclpy: a missing ROS is a failure here, never a skip
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    # a domain of this test run's own, so that parallel runs do not hear each other
    domain = 170 + os.getpid() % 50
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    rclpy.init(domain_id=domain)
    try:
        node = rclpy.create_node('live_probe')
        got = {'imu': [], 'clock': []}
        qos = rclpy.qos.QoSProfile(depth=1000, reliability=rclpy.qos.ReliabilityPolicy.RELIABLE)
        node.create_subscription(Imu, '/imu_moved', lambda m: got['imu'].append(m), qos)
        node.create_subscription(Clock, '/clock', lambda m: got['clock'].append(m), qos)
        # the tool's --remap (several rules after one flag) is not for rcl; the ROS
        # arguments after --ros-args are: the IMU goes out remapped to /imu_moved
        proc = subprocess.Popen([sys.executable, '-m', 'navprop_ros.cli.replay', str(sim_bag),
                                 '--live', '--rate', '200', '--remap', 'imu:=/imu',
                                 'heading:=/heading', '--ros-args', '-r', '/imu:=/imu_moved'],
                                cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        import time
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        # drain what is still queued: one callback per spin_once, and the IMU topic holds
        # hundreds, so a fixed number of spins can leave the last /clock messages untaken
        idle_since, seen = time.monotonic(), -1
        while time.monotonic() - idle_since < 1.0 and time.monotonic() < deadline + 30:
            rclpy.spin_once(node, timeout_sec=0.05)
            if len(got['imu']) + len(got['clock']) != seen:
                idle_since, seen = time.monotonic(), len(got['imu']) + len(got['clock'])
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert 'deprecated' not in err, err  # rcl took no tool argument for a remap rule
        assert len(got['imu']) > 100 and len(got['clock']) > 10
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got['imu']]
        assert stamps == sorted(stamps)
        clock = got['clock'][-1].clock
        assert abs(clock.sec + 1e-9 * clock.nanosec - stamps[-1]) < 2.0
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_diagnostics_as_the_node_builds_them(sim_bag, tmp_path):
    """The output /diagnostics: the node's status name and keys, ERROR past the threshold.

    With the default ``alert.quantity: bound`` the elapsed bound is compared with the
    threshold. Fixes every 30 s hold the radius below 60 m; in the 2-min outage it grows
    past 100 m, so the bound reaches 100 m there, stays (it does not fall back) until the
    first fix after the outage, and the level is OK before and after (the forecast lead is
    off: ``warn_before_s: 0``).
    """
    from navprop_ros.cli.replay import main
    (tmp_path / 'p.yaml').write_text('navprop:\n  ros__parameters:\n    alert:\n'
                                     '      threshold_m: 100.0\n      warn_before_s: 0.0\n')
    assert main([str(sim_bag), '--params', str(tmp_path / 'p.yaml'),
                 '--out', str(tmp_path / 'o')]) == 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / 'o' / 'budget.csv').read_text())))
    with AnyReader([tmp_path / 'o' / 'outputs']) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        statuses = [reader.deserialize(raw, c.msgtype).status[0]
                    for c, _, raw in reader.messages(connections=conns)]
    assert len(statuses) == len(rows)
    levels = []
    for status, row in zip(statuses, rows):
        values = {kv.key: kv.value for kv in status.values}
        assert status.name == 'navprop: inertial error budget'
        # both rounded: 3 decimals in the diagnostics, 4 in the CSV
        assert float(values['radius_m']) == pytest.approx(float(row['radius_m']), abs=5.5e-4)
        assert float(values['budget_stamp_s']) == pytest.approx(float(row['time_s']), abs=1e-6)
        assert [k for k in values if k.startswith('term.')] == \
            ['term.' + column.removesuffix('_sigma_m') + '_m' for column in list(row)[6:-1]]
        warn = row['update_needed'] == '1' or 'flags' in values
        expected = 2 if float(row['bound_m']) >= 100.0 else (1 if warn else 0)
        levels.append((status.level, expected))
    assert [a for a, _ in levels] == [b for _, b in levels]
    got = ''.join(str(a) for a, _ in levels)
    # one ERROR stretch (the outage, from the crossing to the next fix), OK around it: the
    # first tick is OK too (the speed that comes with the heading at alignment is no
    # missing speed)
    assert re.fullmatch(r'0+2+0+', got), got
    t0 = float(rows[0]['time_s'])
    error_times = [float(r['time_s']) - t0 for r, (a, _) in zip(rows, levels) if a == 2]
    assert 200.0 < error_times[0] < error_times[-1] < 330.0


REPORT_RUN = ROOT / 'bags' / 'report_run'


def test_existing_output_refused_unless_overwrite(sim_bag, tmp_path):
    """A second replay into the same --out: exit 2 and nothing touched; --overwrite replaces."""
    out = tmp_path / 'twice'
    assert _run(sim_bag, '--out', out).returncode == 0
    before = (out / 'summary.txt').stat().st_mtime_ns
    proc = _run(sim_bag, '--out', out)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr
    assert proc.stderr.strip().count('\n') == 0 and '--overwrite' in proc.stderr
    assert (out / 'summary.txt').stat().st_mtime_ns == before
    proc = _run(sim_bag, '--out', out, '--overwrite')
    assert proc.returncode == 0, proc.stderr
    assert (out / 'summary.txt').stat().st_mtime_ns != before
    assert (out / 'outputs' / 'metadata.yaml').is_file()


def test_symlinked_outputs_refused(sim_bag, tmp_path):
    """outputs/ a symbolic link to an earlier output bag: exit 2 in one line, even --overwrite."""
    earlier = tmp_path / 'earlier'
    assert _run(sim_bag, '--out', earlier).returncode == 0
    out = tmp_path / 'linked'
    out.mkdir()
    (out / 'outputs').symlink_to(earlier / 'outputs')
    for extra in ([], ['--overwrite']):
        proc = _run(sim_bag, '--out', out, *extra)
        assert proc.returncode == 2, proc.stderr
        assert 'Traceback' not in proc.stderr and proc.stderr.strip().count('\n') == 0
        assert 'outputs: a symbolic link' in proc.stderr
    assert (earlier / 'outputs' / 'metadata.yaml').is_file()  # what it points to is kept


def _start_replay(out, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, '-m', 'navprop_ros.cli.replay', str(REPORT_RUN),
                             '--out', str(out), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def test_sigterm_ends_like_ctrl_c(tmp_path):
    """SIGTERM mid-replay: exit 143, outputs/ with metadata.yaml, a summary saying INTERRUPTED."""
    out = tmp_path / 'term'
    proc = _start_replay(out, '--progress-every', '0.5')
    line = proc.stderr.readline()
    if 'not in the budget' in line:  # the start line on the zero error sources comes first
        line = proc.stderr.readline()
    assert 'messages' in line, line  # the first progress line: the replay is under way
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    assert 'Traceback' not in stderr
    assert 'INTERRUPTED' in stdout
    assert (out / 'outputs' / 'metadata.yaml').is_file()
    summary = (out / 'summary.txt').read_text()
    assert 'INTERRUPTED' in summary
    read = _summary_counts(summary)
    assert 0 < read[0] < 80945 and read[0] == read[1] + read[2]
    with AnyReader([out / 'outputs']) as reader:  # a valid bag of what was done
        assert reader.message_count > 0


def test_progress_lines_without_a_terminal(tmp_path):
    """Without a terminal on stderr (no tqdm bar): a line every --progress-every seconds.

    Every 0.5 s: the whole replay takes about 4 s on an idle machine.
    """
    proc = _start_replay(tmp_path / 'o', '--progress-every', '0.5')
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    lines = [line for line in stderr.splitlines() if line.startswith('report_run: ')]
    assert len(lines) >= 2, stderr
    counts = [int(re.match(r'report_run: (\d+) of 80945 messages \(\d+ %\) after \d+ s$',
                           line).group(1)) for line in lines]
    assert counts == sorted(counts) and counts[-1] <= 80945
    assert '\r' not in stderr  # lines for a log, not a redrawn bar
    assert '80945 messages' in stdout
