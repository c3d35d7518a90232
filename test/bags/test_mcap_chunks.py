# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The chunk-at-once MCAP read gives rosbags' messages, order, errors and stop point."""

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.writer import CompressionFormat, CompressionMode

from navprop_ros.messages.cdr import encode_float64_cdr, encode_imu_cdr
from navprop_ros.bags.bagio import Bag, TYPESTORE
from navprop_ros.bags.mcap_chunks import chunk_reader
from navprop_ros.sim.sim_bag import IMU_COVARIANCES

ROOT = Path(__file__).resolve().parents[2]
BUNDLED = [ROOT / 'bags' / name for name in ('report_run', 'fixes', 'survey')] + \
    [ROOT / 'bags' / 'jackal_imu_odom.bag', ROOT / 'test' / 'data' / 'rover_slice']
#: IMU messages of the written bags: about four 1-MiB chunks of 300-byte messages
COUNT = 12000


def _write(path: Path, order: np.ndarray, *, compressed: bool = False,
           head_ns: int = 0) -> Path:
    """Write COUNT IMU messages and a Float64 every tenth, in the write order ``order``.

    The Float64 is written after its IMU message, ``head_ns`` later in log time.
    """
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    imu = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=TYPESTORE)
    head = writer.add_connection('/heading', 'std_msgs/msg/Float64', typestore=TYPESTORE)
    ns = 1_700_000_000 * 10 ** 9 + np.arange(COUNT, dtype=np.int64) * 5_000_000
    rng = np.random.default_rng(3)
    raws = encode_imu_cdr(ns, np.tile([0.0, 0.0, 0.0, 1.0], (COUNT, 1)),
                          rng.standard_normal((COUNT, 3)), rng.standard_normal((COUNT, 3)),
                          frame_id='imu_link', covariances=IMU_COVARIANCES)
    values = encode_float64_cdr(np.arange(COUNT, dtype=float))
    for k in order:
        writer.write(imu, int(ns[k]), raws[k].tobytes())
        if k % 10 == 0:  # by default the same log time: a tie inside the chunk
            writer.write(head, int(ns[k]) + head_ns, values[k].tobytes())
    writer.close()
    return path


def _both(path: Path, topics=None):
    """Return (messages, stop) of raw_messages and of raw_parts, and whether bulk read."""
    with Bag(path) as bag:
        topics = set(bag.topics) if topics is None else topics
        one = list(bag.raw_messages(topics))
        stop_one = bag.stopped
        bulk = chunk_reader(bag._reader, topics) is not None
        many = [m for part in bag.raw_parts(topics) for m in part.messages()]
        stop_many = bag.stopped
        for run in {'/imu', '/imu/data', '/imu/data_raw'} & set(bag.topics):
            # the IMU kept apart as runs: the same messages, order and stop
            parts = list(bag.raw_parts(topics, run))
            assert [m for p in parts for m in p.messages()] == many
            assert all(m[0] != run for p in parts for _, m in p.others)
            assert bag.stopped == stop_many
    return (one, stop_one), (many, stop_many), bulk


@pytest.mark.parametrize('path', BUNDLED, ids=lambda p: p.name)
def test_bundled_bags_as_rosbags_reads_them(path):
    """Every bundled bag: the same messages in the same order, all topics and the IMU alone."""
    for topics in (None, {'/imu', '/imu/data', '/imu/data_raw'}):
        one, many, bulk = _both(path, topics)
        assert many == one and one[1] is None and one[0]
        # the simulated bags' chunks meet at a time: still read chunk by chunk
        assert bulk == (path.name in ('report_run', 'fixes', 'survey', 'rover_slice'))


def test_shuffled_within_chunks_sorted_as_rosbags(tmp_path):
    """Messages written out of order inside each chunk come out by time, ties as rosbags."""
    path = _write(tmp_path / 'shuffled', np.arange(COUNT), compressed=True, head_ns=-1)
    one, many, bulk = _both(path)
    assert bulk and many == one
    times = [m[2] for m in one[0]]
    assert times == sorted(times) and len(times) == COUNT + COUNT // 10


def test_overlapping_chunks_read_through_rosbags(tmp_path):
    """Chunks that overlap in time: no bulk read, the same messages through rosbags."""
    order = np.arange(COUNT)[::-1]
    one, many, bulk = _both(_write(tmp_path / 'reversed', order))
    assert not bulk and many == one and len(one[0]) == COUNT + COUNT // 10


def _chunks(path: Path):
    with Bag(path) as bag:
        storage = bag._reader.readers[0].storage.storages[0]
        return sorted(storage.chunks, key=lambda c: c.chunk_start_offset)


def test_damaged_chunk_stops_where_rosbags_stops(tmp_path):
    """A corrupt chunk's data (a compressed chunk, one meeting the previous at a time too)."""
    for k in (3, 7):  # chunk 7 starts when chunk 6 ends
        bag = tmp_path / f'report_{k}'
        shutil.copytree(ROOT / 'bags' / 'report_run', bag)
        mcap = bag / 'report_run.mcap'
        chunk = _chunks(bag)[k]
        data = bytearray(mcap.read_bytes())
        frame = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)
        data[frame:frame + 4] = bytes(4)  # the zstd frame's magic number
        mcap.write_bytes(bytes(data))
        one, many, bulk = _both(bag)
        assert bulk and one[1] is not None and 'read error' in one[1].reason
        assert many == one


def test_damaged_record_read_as_rosbags_reads_it(tmp_path):
    """An uncompressed chunk with a record length that overruns: rosbags' own error."""
    bag = _write(tmp_path / 'plain', np.arange(COUNT))
    mcap = next(bag.glob('*.mcap'))
    chunk = _chunks(bag)[1]
    data = bytearray(mcap.read_bytes())
    records = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)
    assert chunk.compression == ''
    # the first record of the chunk: its length now runs past the chunk
    length, = struct.unpack_from('<Q', data, records + 1)
    struct.pack_into('<Q', data, records + 1, length + 10 ** 7)
    mcap.write_bytes(bytes(data))
    one, many, bulk = _both(bag)
    assert bulk and one[1] is not None and 'read error' in one[1].reason
    assert many == one and 0 < len(one[0]) < COUNT
