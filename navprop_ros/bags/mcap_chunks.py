# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A healthy indexed MCAP bag read chunk by chunk: rosbags' messages, in its order, in bulk.

rosbags reads an indexed MCAP file through a generator per chunk, merged
by time with :func:`heapq.merge`, each message parsed from a ``BytesIO``;
that costs several microseconds a message in Python. When the chunks that
hold the wanted channels do not overlap in time (each starts after the
previous one ends, as a recorder writes them), rosbags' merge is their
concatenation in file order, so :class:`ChunkReader` decompresses each
chunk with rosbags' own :func:`~rosbags.rosbag2.storage_mcap.decompress`
(its checks and errors) and cuts its message records out in one pass,
sorted by log time within the chunk as rosbags sorts them (stable).

Anything else (several storage files, per-message compression, an
unindexed file, overlapping chunks, a channel rosbags would map otherwise)
makes :func:`chunk_reader` return None and the caller reads through rosbags.
A chunk whose records do not parse cleanly is read by rosbags' own chunk
reader (:func:`~rosbags.rosbag2.storage_mcap.msgsrc`), so a damaged chunk
yields what rosbags yields and raises what it raises.
"""

import struct
from bisect import bisect_left
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from operator import itemgetter
from typing import Any, BinaryIO

from rosbags.highlevel import AnyReader
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import ChunkInfo, decompress, McapReader, msgsrc, \
    read_exact

__all__ = ['ChunkReader', 'chunk_reader', 'RawMessage', 'Part']

#: ``(topic, msgtype, log_time_ns, raw)``, as :meth:`navprop_ros.bags.bagio.Bag.raw_messages`
RawMessage = tuple[str, str, int, bytes]

#: a record's opcode and length, then a message's channel, sequence and log time
_MESSAGE = struct.Struct('<BQHIQ')
_RECORD = struct.Struct('<BQ')
#: bytes of a message record before its data (opcode, length, channel, sequence, two times)
_MESSAGE_HEAD = 31
_BY_TIME = itemgetter(2)


@dataclass(frozen=True, kw_only=True)
class Part:
    """Messages in log-time order, one topic's kept apart as a run (its bytes and times).

    Attributes
    ----------
    run : tuple of str or None
        ``(topic, msgtype)`` of the run's messages (None: no run).
    raws : list of bytes
        The run's messages, in order.
    times : list of int
        Their log times, ns.
    others : list of tuple
        ``(k, message)``: every other message, after the run's first ``k``.
    """

    run: tuple[str, str] | None
    raws: list[bytes]
    times: list[int]
    others: list[tuple[int, RawMessage]]

    def __len__(self) -> int:
        return len(self.raws) + len(self.others)

    @classmethod
    def of(cls, messages: Sequence[RawMessage], run: tuple[str, str] | None) -> 'Part':
        """Return the part of ``messages`` (in order) with the messages of ``run`` apart."""
        raws: list[bytes] = []
        times: list[int] = []
        others: list[tuple[int, RawMessage]] = []
        for msg in messages:
            if run is not None and msg[0] == run[0] and msg[1] == run[1]:
                raws.append(msg[3])
                times.append(msg[2])
            else:
                others.append((len(raws), msg))
        return cls(run=run, raws=raws, times=times, others=others)

    def messages(self) -> list[RawMessage]:
        """Return every message in order."""
        topic, msgtype = self.run or ('', '')
        out: list[RawMessage] = []
        start = 0
        for k, msg in self.others + [(len(self.raws), None)]:
            out += [(topic, msgtype, t, raw) for t, raw in
                    zip(self.times[start:k], self.raws[start:k])]
            if msg is not None:
                out.append(msg)
            start = k
        return out

    def last(self) -> RawMessage:
        """Return the last message (the part is not empty)."""
        if self.others and self.others[-1][0] == len(self.raws):
            return self.others[-1][1]
        assert self.run is not None
        return self.run[0], self.run[1], self.times[-1], self.raws[-1]

    def before(self, time_ns: int) -> 'Part':
        """Return the messages logged before ``time_ns`` (a prefix: the part is in order)."""
        k = bisect_left(self.times, time_ns)
        return Part(run=self.run, raws=self.raws[:k], times=self.times[:k],
                    others=[o for o in self.others if o[1][2] < time_ns])


class _Irregular(Exception):
    """A chunk's records do not parse cleanly (rosbags reads that chunk instead)."""


def _same_connection(top: Any, stored: Any) -> bool:
    """Return True if rosbags maps storage connection ``stored`` to top-level ``top``."""
    return top.topic == stored.topic and top.msgtype == stored.msgtype \
        and top.ext == stored.ext \
        and (not stored.digest or not top.digest or top.digest == stored.digest)


def _storage(reader: AnyReader) -> tuple[McapReader, bool] | None:
    """Return the one MCAP storage of a rosbag2 reader and whether it is in a directory."""
    readers = list(reader.readers)
    if len(readers) != 1:
        return None
    storage = getattr(readers[0], 'storage', None)
    if isinstance(storage, McapReader):
        return storage, False
    if not isinstance(storage, DirectoryReader) or len(storage.storages) != 1 \
            or storage.metadata.compression_mode == 'message':
        return None
    inner = storage.storages[0]
    return (inner, True) if isinstance(inner, McapReader) else None


def _channels(reader: AnyReader, storage: McapReader, nested: bool,
              topics: Collection[str]) -> dict[int, tuple[str, str]]:
    """Return ``{channel id: (topic, msgtype)}`` of the wanted topics, as rosbags maps them."""
    tops = [c for c in reader.connections if c.topic in topics]
    out: dict[int, tuple[str, str]] = {}
    if not nested:  # rosbags' MCAP reader maps the connections by id
        return {c.id: (c.topic, c.msgtype) for c in tops}
    for stored in storage.connections:
        match = next((c for c in tops if _same_connection(c, stored)), None)
        if match is not None:
            out[stored.id] = (match.topic, match.msgtype)
    return out


def _ordered(chunks: list[ChunkInfo], channels: Collection[int]) -> list[ChunkInfo] | None:
    """Return the chunks with wanted channels in file order if they do not overlap in time.

    Chunks may meet at one time (the next starts when the previous ends):
    rosbags gives the previous chunk's messages at that time first, by
    file offset, as the concatenation does.
    """
    used = sorted((c for c in chunks if any(c.channel_count.get(cid, 0) for cid in channels)),
                  key=lambda c: c.chunk_start_offset)
    for before, after in zip(used, used[1:]):
        if after.message_start_time < before.message_end_time:
            return None
    for first, middle, last in zip(used, used[1:], used[2:]):
        if first.message_end_time == middle.message_start_time == middle.message_end_time \
                == last.message_start_time:
            return None  # rosbags opens the last before the first's messages at that time
    return used


def chunk_reader(reader: AnyReader | None, topics: Collection[str]) -> 'ChunkReader | None':
    """Return a :class:`ChunkReader` of ``topics`` for an open reader, or None (see module)."""
    if reader is None:
        return None
    found = _storage(reader)
    if found is None:
        return None
    storage, nested = found
    if storage.bio is None or not storage.chunks:
        return None
    channels = _channels(reader, storage, nested, topics)
    chunks = _ordered(storage.chunks, channels)
    return None if chunks is None else ChunkReader(storage, chunks, channels)


class ChunkReader:
    """The wanted messages of an MCAP storage, one list per chunk (see module).

    Parameters
    ----------
    storage : McapReader
        rosbags' open MCAP storage (its file and index).
    chunks : list of ChunkInfo
        The chunks to read, in order.
    channels : dict
        Channel id to ``(topic, msgtype)``.
    """

    def __init__(self, storage: McapReader, chunks: list[ChunkInfo],
                 channels: dict[int, tuple[str, str]]) -> None:
        self.storage = storage
        self.chunks = chunks
        self.channels = channels

    def parts(self, run_topic: str | None = None) -> Iterator[Part]:
        """Yield the wanted messages of each chunk, in rosbags' order, ``run_topic``'s apart.

        rosbags opens a chunk once every message before its start time is out
        (before those at that time when the previous chunk ends at it), so a
        chunk is read before the previous one's messages are given, and a
        chunk that cannot be read raises after the messages rosbags gives
        before it.
        """
        run = next((named for named in self.channels.values() if named[0] == run_topic), None)
        pending: Part | None = None
        for chunk in self.chunks:
            try:
                part = self._chunk(chunk, run)
            except Exception:
                head = None if pending is None else pending.before(chunk.message_start_time)
                if head:
                    yield head
                raise
            if pending:
                yield pending
            pending = part
        if pending:
            yield pending

    def _chunk(self, chunk: ChunkInfo, run: tuple[str, str] | None) -> Part:
        """Return one chunk's wanted messages (rosbags reads a chunk that is not regular)."""
        bio = self.storage.bio
        assert bio is not None
        data = _chunk_data(bio, chunk)
        try:
            part, rising = self._parse(data, chunk, run)
        except (_Irregular, struct.error):
            return Part.of(self._through_rosbags(chunk), run)
        if not rising:  # sorted by log time as rosbags sorts a chunk (stable)
            part = Part.of(sorted(part.messages(), key=_BY_TIME), run)
        return part

    def _parse(self, data: bytes, chunk: ChunkInfo,
               run: tuple[str, str] | None) -> tuple[Part, bool]:
        """Return the wanted messages of a decompressed chunk in file order, and if rising."""
        channels = self.channels
        ids = {cid for cid, named in channels.items() if named == run}
        lo, hi = chunk.message_start_time, chunk.message_end_time
        unpack, skip = _MESSAGE.unpack_from, _RECORD.unpack_from
        raws: list[bytes] = []
        times: list[int] = []
        others: list[tuple[int, RawMessage]] = []
        pos, end, last, rising = 0, len(data), -1, True
        while pos < end:
            if data[pos] != 0x05:
                pos += 9 + skip(data, pos)[1]
                continue
            _, length, cid, _, t = unpack(data, pos)
            if length < 22:
                raise _Irregular
            stop = pos + 9 + length
            if lo <= t <= hi and cid in channels:
                if cid in ids:
                    raws.append(data[pos + _MESSAGE_HEAD:stop])
                    times.append(t)
                else:
                    topic, msgtype = channels[cid]
                    others.append((len(raws), (topic, msgtype, t, data[pos + _MESSAGE_HEAD:stop])))
                rising = rising and t >= last
                last = t
            pos = stop
        if pos != end:
            raise _Irregular
        return Part(run=run, raws=raws, times=times, others=others), rising

    def _through_rosbags(self, chunk: ChunkInfo) -> list[RawMessage]:
        """Read one chunk with rosbags' chunk reader (its results and its errors)."""
        conns = {cid: _Named(*named) for cid, named in self.channels.items()}
        bio = self.storage.bio
        assert bio is not None
        out: list[RawMessage] = []
        for msg in msgsrc(chunk, conns, chunk.message_start_time,  # type: ignore[arg-type]
                          chunk.message_end_time + 1, bio):
            named = msg.connection
            if named is not None and msg.data is not None:
                out.append((named.topic, named.msgtype, msg.timestamp, msg.data))
        return out


class _Named:
    """A channel's topic and type, standing in for a rosbags connection."""

    def __init__(self, topic: str, msgtype: str) -> None:
        self.topic = topic
        self.msgtype = msgtype


def _chunk_data(bio: BinaryIO, chunk: ChunkInfo) -> bytes:
    """Return a chunk's records, read, decompressed and checked as rosbags does."""
    bio.seek(chunk.chunk_start_offset + 9 + 24)
    crc, = struct.unpack('<I', read_exact(bio, 4))
    bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
    return decompress(read_exact(bio, chunk.compressed_size), chunk.compression,
                      chunk.uncompressed_size, crc)
