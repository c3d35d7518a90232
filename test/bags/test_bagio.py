# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The bag reading layer: formats, topics, log-time order and specific errors."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.bags import errors
from navprop_ros.bags.bagio import (Bag, check_roles, MAX_METADATA_BYTES, parse_remaps,
                                    role_topics, TYPESTORE)
from navprop_ros.errors import RemapError
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
JACKAL = ROOT / 'bags' / 'jackal_imu_odom.bag'
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
F64 = TYPESTORE.types['std_msgs/msg/Float64']


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    """Simulate the short scenario once."""
    out = tmp_path_factory.mktemp('sim') / 'short'
    simulate(load_scenario(SHORT), out)
    return out


def _bare_mcap(sim_bag, tmp_path, name='bag.mcap'):
    target = tmp_path / name
    shutil.copy(next(sim_bag.glob('*.mcap')), target)
    return target


def test_topics_of_rosbag2_and_bare_mcap(sim_bag, tmp_path):
    """A rosbag2 directory and its bare .mcap list the same topics and counts."""
    with AnyReader([sim_bag]) as reader:
        expected = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    for path in (sim_bag, _bare_mcap(sim_bag, tmp_path)):
        with Bag(path) as bag:
            assert bag.format == 'mcap'
            assert {t: (i.msgtype, i.count) for t, i in bag.topics.items()} == expected
    assert expected['/imu'] == ('sensor_msgs/msg/Imu', (330 + 90 // 3 + 360) * 10 + 1)


def test_ros1_bag_messages_in_log_order():
    """The jackal ROS 1 bag: both topics, log-time order, deserialised messages."""
    with Bag(JACKAL) as bag:
        assert bag.is_ros1
        assert bag.topics['/imu/data'].count == 3061
        times = []
        kinds = set()
        for topic, t, msg in bag.messages({'/imu/data', '/jackal_velocity_controller/odom'}):
            times.append(t)
            kinds.add((topic, type(msg).__name__.split('__')[-1]))
        assert len(times) == 3061 + 3060
        assert times == sorted(times)
        assert kinds == {('/imu/data', 'Imu'), ('/jackal_velocity_controller/odom', 'Odometry')}
        assert bag.stopped is None


def test_missing_path(tmp_path):
    """A missing path names the path."""
    with pytest.raises(errors.BagNotFoundError, match='no such bag'):
        Bag(tmp_path / 'nothing.mcap')


def test_zero_length(tmp_path):
    """A zero-length file is reported as empty."""
    (tmp_path / 'empty.mcap').write_bytes(b'')
    with pytest.raises(errors.EmptyBagError, match='empty'):
        Bag(tmp_path / 'empty.mcap')


def test_ros1_renamed_mcap(tmp_path):
    """A ROS 1 bag named .mcap is recognised by its header."""
    shutil.copy(JACKAL, tmp_path / 'jackal.mcap')
    with pytest.raises(errors.RenamedBagError, match=r'ROS 1 bag .*rename it to \.bag'):
        Bag(tmp_path / 'jackal.mcap')


def test_wrong_storage_plugin(sim_bag, tmp_path):
    """An MCAP named .db3, or metadata saying sqlite3 over MCAP, is a storage mismatch."""
    with pytest.raises(errors.StoragePluginError, match='wrong storage plugin'):
        Bag(_bare_mcap(sim_bag, tmp_path, 'bag.db3'))
    copy = tmp_path / 'meta'
    shutil.copytree(sim_bag, copy)
    meta = copy / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('storage_identifier: mcap',
                                             'storage_identifier: sqlite3'))
    with pytest.raises(errors.StoragePluginError, match='sqlite3 but the content is mcap'):
        Bag(copy)


def test_oversized_metadata_is_refused_before_it_is_parsed(sim_bag, tmp_path):
    """A metadata.yaml over 1 MiB: refused naming it; one just under is read as before."""
    copy = tmp_path / 'big'
    shutil.copytree(sim_bag, copy)
    meta = copy / 'metadata.yaml'
    text = meta.read_text()
    padding = MAX_METADATA_BYTES - len(text.encode())
    meta.write_text(text + '#' * (padding - 1) + '\n')  # a comment: exactly the limit
    with Bag(copy) as bag:
        assert '/imu' in bag.topics
    meta.write_text(text + '#' * padding + '\n')
    with pytest.raises(errors.BagFormatError,
                       match=f'metadata.yaml: {MAX_METADATA_BYTES + 1} bytes .* not read'):
        Bag(copy)
    proc = subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay', str(copy),
                           '--out', str(tmp_path / 'out')],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'bytes of rosbag2 metadata' in proc.stderr, proc.stderr


def test_not_a_bag(tmp_path):
    """Random bytes are not a bag."""
    (tmp_path / 'noise.mcap').write_bytes(np.random.default_rng(0).bytes(1000))
    with pytest.raises(errors.BagFormatError, match='not a bag'):
        Bag(tmp_path / 'noise.mcap')


def test_truncated_mcap_reads_prefix(sim_bag, tmp_path):
    """A bag cut in half yields a time-ordered prefix and says where it stopped."""
    data = next(sim_bag.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with Bag(sim_bag) as full:
        total = sum(1 for _ in full.raw_messages({'/imu'}))
    with Bag(cut) as bag:
        assert bag.partial
        times = [t for _, _, t, _ in bag.raw_messages({'/imu'})]
        assert 0 < len(times) < total
        assert times == sorted(times)
        assert bag.stopped is not None and bag.stopped.count == len(times)
        assert bag.stopped.time_ns == times[-1]
        assert 'footer' in bag.stopped.describe() or 'cut' in bag.stopped.describe()


def test_check_roles_errors(sim_bag):
    """Wrong type on a role's topic, a missing remapped topic, no IMU."""
    with Bag(sim_bag) as bag:
        with pytest.raises(errors.TopicTypeError, match=r'/heading \(role imu\) has type '
                                                        r'std_msgs/msg/Float64'):
            check_roles(bag, {'imu': '/heading'}, remapped={'imu'})
        with pytest.raises(errors.TopicMissingError, match='/gps/fix'):
            check_roles(bag, {'imu': '/imu', 'fix': '/gps/fix'}, remapped={'fix'})
        check_roles(bag, {'imu': '/imu', 'twist': '/twist'}, remapped=())  # optional: fine
        with pytest.raises(errors.NoImuError, match='no IMU'):
            check_roles(bag, {'imu': '/imu/data'}, remapped=())


def test_unknown_message_type(tmp_path):
    """A needed topic whose type nobody defines is an unknown message type."""
    path = tmp_path / 'custom'
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/imu', 'acme_msgs/msg/Imu', msgdef='',
                                 rihs01='RIHS01_' + '0' * 64)
    writer.write(conn, 1, b'\x00\x01\x00\x00' + np.float64(1.0).tobytes())
    writer.close()
    with Bag(path) as bag:
        with pytest.raises(errors.UnknownMessageTypeError, match='acme_msgs/msg/Imu'):
            check_roles(bag, {'imu': '/imu'}, remapped=())


def test_remaps():
    """Remaps resolve relative names and reject bad syntax or unknown names."""
    assert parse_remaps(['imu:=imu/data', 'odom:=/odom']) == {'imu': '/imu/data',
                                                              'odom': '/odom'}
    assert role_topics(['imu', 'fix'], {'imu': '/imu/data'}) == {'imu': '/imu/data',
                                                                 'fix': '/fix'}
    with pytest.raises(RemapError, match='NAME:=TOPIC'):
        parse_remaps(['imu=/x'])
    with pytest.raises(RemapError, match="unknown name 'gyro'"):
        parse_remaps(['gyro:=/x'])


def test_bundled_bags_small_and_readable():
    """The bundled bags exist, are under 5 MB and hold the expected topics."""
    for name in ('report_run', 'survey', 'fixes'):
        path = ROOT / 'bags' / name
        size = sum(f.stat().st_size for f in path.iterdir())
        assert size < 5 * 1024 * 1024, (name, size)
        with Bag(path) as bag:
            assert {'/imu', '/heading', '/speed', '/temperature', '/fix', '/ins/fix'} <= \
                set(bag.topics)
    assert JACKAL.stat().st_size == 533743
