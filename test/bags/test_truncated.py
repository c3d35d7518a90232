# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Bags cut mid-way in the SQLite and ROS 1 formats: the prefix is read and replayed.

Real bags are built in tmp_path with rosbags' writers (a SQLite rosbag2 from
the simulated short scenario; ROS 1 bags from the bundled Jackal bag, with
each chunk compression) and cut at several points. Reading must give exactly
the intact bag's first messages and say where it stopped; ``navprop-replay``
exits 2 as for a truncated MCAP, with all outputs written for the prefix.
"""

import re
import shutil
import struct
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader as Reader1, Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer

from navprop_ros.bags import errors
from navprop_ros.bags.bagio import Bag, TYPESTORE
from navprop_ros.cli.replay import main
from navprop_ros.replay.outputs import OUTPUT_TOPICS
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
JACKAL = ROOT / 'bags' / 'jackal_imu_odom.bag'
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
JACKAL_PARAMS = 'navprop:\n  ros__parameters:\n    heading: {source: imu}\n' \
    '    speed: {source: odom}\n'
JACKAL_REMAP = ['--remap', 'imu:=/imu/data', '--remap', 'odom:=/jackal_velocity_controller/odom']
JACKAL_ROUTED = {'/imu/data', '/jackal_velocity_controller/odom'}
SIM_ROUTED = {'/imu', '/heading', '/speed', '/temperature', '/fix'}
FRACTIONS = (0.3, 0.6, 0.9)


@pytest.fixture(scope='module')
def sqlite_bag(tmp_path_factory):
    """Return the short scenario, simulated (MCAP) and copied into a SQLite rosbag2."""
    tmp = tmp_path_factory.mktemp('sqlite')
    simulate(load_scenario(SHORT), tmp / 'sim')
    target = tmp / 'short'
    writer = Writer(target, version=9, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    with AnyReader([tmp / 'sim']) as reader:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        for conn, t, raw in reader.messages():
            writer.write(conns[conn.id], t, raw)
    writer.close()
    return target


@pytest.fixture(scope='module')
def ros1_bags(tmp_path_factory):
    """Return the Jackal bag as recorded (bz2), and rewritten uncompressed and lz4."""
    tmp = tmp_path_factory.mktemp('ros1')
    out = {'bz2': JACKAL}
    for compression in ('none', 'lz4'):
        path = tmp / f'jackal_{compression}.bag'
        writer = Writer1(path)
        if compression == 'lz4':
            writer.set_compression(Writer1.CompressionFormat.LZ4)
        writer.chunk_threshold = 200_000
        writer.open()
        with Reader1(JACKAL) as reader:
            conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                                 md5sum=c.digest) for c in reader.connections}
            for conn, t, raw in reader.messages():
                writer.write(conns[conn.id], t, raw)
        writer.close()
        out[compression] = path
    return out


@pytest.fixture(scope='module')
def replayed(sqlite_bag, tmp_path_factory):
    """Replay the intact SQLite bag and the intact Jackal bag once."""
    tmp = tmp_path_factory.mktemp('full')
    params = tmp / 'jackal.yaml'
    params.write_text(JACKAL_PARAMS)
    # the reading of cut bags is checked, not the model: the report model's replay is
    # about twice as fast as the default full model's
    report = tmp / 'report.yaml'
    report.write_text('navprop:\n  ros__parameters:\n    model: report\n')
    assert main([str(sqlite_bag), '--params', str(report), '--out', str(tmp / 'sqlite')]) == 0
    assert main([str(JACKAL), '--params', str(params), *JACKAL_REMAP,
                 '--out', str(tmp / 'ros1')]) == 0
    return {'sqlite': tmp / 'sqlite', 'ros1': tmp / 'ros1', 'params': params, 'report': report}


def _cut(source: Path, target: Path, fraction: float) -> Path:
    data = source.read_bytes()
    target.write_bytes(data[:int(len(data) * fraction)])
    return target


def _all(path: Path) -> list[tuple[str, str, int, bytes]]:
    with Bag(path) as bag:
        items = list(bag.raw_messages(set(bag.topics)))
        assert bag.stopped is None
    return items


def _check_prefix(cut: Path, full: list, what: str):
    """Read a cut bag: a non-empty strict prefix of the intact one; return its StopInfo."""
    with Bag(cut) as bag:
        assert bag.partial
        got = list(bag.raw_messages(set(bag.topics)))
        stopped = bag.stopped
    assert 0 < len(got) < len(full)
    assert got == full[:len(got)]  # the same messages, bytes and order as the intact bag
    stop = got[-1][2]
    assert sum(m[2] < stop for m in full) <= len(got) <= sum(m[2] <= stop for m in full)
    assert stopped is not None and stopped.count == len(got)
    assert stopped.time_ns == stop and stopped.topic == got[-1][0]
    size = sum(f.stat().st_size for f in ([cut] if cut.is_file() else cut.glob('*.db3')))
    assert stopped.offset is not None and 0 < stopped.offset < size
    text = stopped.describe()
    assert text.startswith('stopped at log time') and what in text
    return stopped


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_sqlite_truncated_reads_prefix(sqlite_bag, tmp_path, fraction):
    """A .db3 cut mid-way (SQLite refuses it) gives the first messages, in time order."""
    full = _all(sqlite_bag)
    cut = _cut(sqlite_bag / 'short.db3', tmp_path / 'cut.db3', fraction)
    stopped = _check_prefix(cut, full, 'the SQLite file ends at byte')
    assert stopped.offset % 4096 == 0  # the first incomplete page
    # the same file as a rosbag2 directory (its metadata still counts the intact bag)
    directory = tmp_path / 'dir'
    directory.mkdir()
    shutil.copy(sqlite_bag / 'metadata.yaml', directory)
    shutil.copy(cut, directory / 'short.db3')
    _check_prefix(directory, full, 'the SQLite file ends at byte')


def test_sqlite_destroyed_page_reads_up_to_it(sqlite_bag, tmp_path):
    """A zeroed page mid-file: rows up to the first missing one; a zeroed root: every row."""
    full = _all(sqlite_bag)
    data = (sqlite_bag / 'short.db3').read_bytes()
    # page 300 holds messages rows; page 6 is the messages table's b-tree root
    for page, expect in ((300, 'is missing'), (6, 'messages table rows from its intact')):
        damaged = tmp_path / f'zero{page}.db3'
        damaged.write_bytes(data[:(page - 1) * 4096] + bytes(4096) + data[page * 4096:])
        with Bag(damaged) as bag:
            got = list(bag.raw_messages(set(bag.topics)))
            assert 0 < len(got) <= len(full) and got == full[:len(got)]
            assert (len(got) == len(full)) == (page == 6)
            assert expect in bag.stopped.describe()


def test_sqlite_cut_in_first_page_is_corrupt(sqlite_bag, tmp_path, capsys):
    """A .db3 cut inside its header page: a specific error, exit 2, no outputs."""
    cut = _cut(sqlite_bag / 'short.db3', tmp_path / 'head.db3', 0.0005)
    with pytest.raises(errors.BagFormatError, match='inside its first page'):
        Bag(cut)
    assert main([str(cut), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('navprop-replay: error: ') and 'inside its first page' in err
    assert not (tmp_path / 'o' / 'summary.txt').exists()


def test_sqlite_cut_before_any_message(sqlite_bag, tmp_path):
    """Cut after the schema and topics but before a messages page: topics, no messages."""
    cut = tmp_path / 'early.db3'  # pages 1-7: the schema, topics and b-tree roots
    cut.write_bytes((sqlite_bag / 'short.db3').read_bytes()[:7 * 4096 + 100])
    with Bag(cut) as bag:
        assert '/imu' in bag.topics and bag.topics['/imu'].count == 0
        assert list(bag.raw_messages({'/imu'})) == []
        assert bag.stopped.count == 0 and bag.stopped.time_ns is None
        assert bag.stopped.describe().startswith('stopped before the first message')


@pytest.mark.parametrize('compression', ['bz2', 'none', 'lz4'])
@pytest.mark.parametrize('fraction', FRACTIONS)
def test_ros1_truncated_reads_prefix(ros1_bags, tmp_path, compression, fraction):
    """A ROS 1 bag cut mid-way (its index lost) gives the first messages, in time order."""
    source = ros1_bags[compression]
    full = _all(source)
    cut = _cut(source, tmp_path / 'cut.bag', fraction)
    stopped = _check_prefix(cut, full, 'cut at byte')
    with Bag(cut) as bag:  # deserialised with the bag's own (ROS 1) definitions
        _, msgtype, _, raw = next(iter(bag.raw_messages({'/imu/data'})))
        message = bag.deserialize(raw, msgtype)
        assert msgtype == 'sensor_msgs/msg/Imu' and hasattr(message.header, 'seq')
    if compression == 'none':  # the complete records of the cut chunk are read too
        before = tmp_path / 'before.bag'
        before.write_bytes(source.read_bytes()[:stopped.offset])
        with Bag(before) as bag:
            assert sum(1 for _ in bag.raw_messages(set(bag.topics))) < stopped.count


def test_ros1_without_index_reads_everything(ros1_bags, tmp_path):
    """Cut exactly where the index starts (as a recording never closed): every message."""
    source = ros1_bags['lz4']
    data = source.read_bytes()
    fields = data[13 + 4:13 + 4 + struct.unpack_from('<I', data, 13)[0]]
    index_pos = struct.unpack_from('<Q', fields, fields.index(b'index_pos=') + 10)[0]
    cut = tmp_path / 'noindex.bag'
    cut.write_bytes(data[:index_pos])
    full = _all(source)
    with Bag(cut) as bag:
        assert bag.partial
        counts = {t: i.count for t, i in bag.topics.items()}
        assert counts == {'/imu/data': 3061, '/jackal_velocity_controller/odom': 3060}
        assert list(bag.raw_messages(set(bag.topics))) == full
        assert 'without its ROS 1 index' in bag.stopped.describe()


def test_ros1_cut_before_any_connection(tmp_path, capsys):
    """The recorded bz2 bag cut inside its first chunk: nothing readable, exit 2."""
    cut = _cut(JACKAL, tmp_path / 'head.bag', 0.02)
    with pytest.raises(errors.BagFormatError, match='no complete connection record'):
        Bag(cut)
    assert main([str(cut), *JACKAL_REMAP, '--out', str(tmp_path / 'o')]) == 2
    assert 'no complete connection record' in capsys.readouterr().err


def _summary_read(text: str) -> int:
    return int(re.search(r'messages read: (\d+) = processed (\d+) \+ rejected 0', text).group(1))


def _check_replay(cut: Path, args: list[str], full_out: Path, routed: set[str], out: Path,
                  full: list, capsys) -> None:
    """Replay a cut bag: exit 2, outputs for the prefix, the summary says where it stopped."""
    assert main([str(cut), *args, '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'truncated or corrupt bag' in err and 'stopped at log time' in err
    for name in ('budget.csv', 'summary.txt', 'budget.png', 'outputs/metadata.yaml'):
        assert (out / name).stat().st_size > 0, name
    text = (out / 'summary.txt').read_text()
    assert 'TRUNCATED: stopped at log time' in text
    with Bag(cut) as bag:
        for _ in bag.raw_messages(set(bag.topics)):
            pass
        stop = bag.stopped.time_ns
    assert f'{stop * 1e-9:.3f} s' in text
    read = _summary_read(text)
    before = sum(1 for m in full if m[0] in routed and m[2] < stop)
    upto = sum(1 for m in full if m[0] in routed and m[2] <= stop)
    assert 0 < before <= read <= upto < _summary_read((full_out / 'summary.txt').read_text())
    rows = (out / 'budget.csv').read_text().splitlines()
    full_rows = (full_out / 'budget.csv').read_text().splitlines()
    assert 1 < len(rows) < len(full_rows)
    assert rows == full_rows[:len(rows)]  # the prefix gives the same numbers
    with AnyReader([out / 'outputs']) as reader:
        assert sum(c.msgcount for c in reader.connections) == len(OUTPUT_TOPICS) * (len(rows) - 1)


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_replay_truncated_sqlite(sqlite_bag, replayed, tmp_path, capsys, fraction):
    """navprop-replay on a cut .db3: exit 2, every output, the prefix's numbers."""
    cut = _cut(sqlite_bag / 'short.db3', tmp_path / 'cut.db3', fraction)
    _check_replay(cut, ['--params', str(replayed['report'])], replayed['sqlite'], SIM_ROUTED,
                  tmp_path / 'o', _all(sqlite_bag), capsys)


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_replay_truncated_ros1(replayed, tmp_path, capsys, fraction):
    """navprop-replay on the Jackal bag cut mid-way: exit 2, every output, the prefix."""
    cut = _cut(JACKAL, tmp_path / 'cut.bag', fraction)
    _check_replay(cut, ['--params', str(replayed['params']), *JACKAL_REMAP], replayed['ros1'],
                  JACKAL_ROUTED, tmp_path / 'o', _all(JACKAL), capsys)


def test_intact_sqlite_replays_as_its_mcap(sqlite_bag, replayed, tmp_path):
    """The SQLite copy replays to the same CSV as the MCAP it was copied from."""
    assert main([str(sqlite_bag.parent / 'sim'), '--params', str(replayed['report']),
                 '--out', str(tmp_path / 'mcap')]) == 0
    assert (tmp_path / 'mcap' / 'budget.csv').read_bytes() == \
        (replayed['sqlite'] / 'budget.csv').read_bytes()
