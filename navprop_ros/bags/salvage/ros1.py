# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A ROS 1 bag without its index (cut, or never closed), read chunk by chunk."""

import bz2
import heapq
import mmap
import struct
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from rosbags.interfaces.typing import Typesdict
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from navprop_ros.bags.formats import ROS1_MAGIC

__all__ = ['Ros1Scan']

#: one message of a chunk: ``(conn, log_time, raw)``
_Item = tuple[int, int, bytes]


def _ros1_fields(buf: memoryview, start: int, end: int) -> dict[str, bytes]:
    """Return the ``name=value`` fields of a ROS 1 record header (ValueError if damaged)."""
    out: dict[str, bytes] = {}
    pos = start
    while pos < end:
        if pos + 4 > end:
            raise ValueError('header field cut')
        n, = struct.unpack_from('<I', buf, pos)
        pos += 4
        if pos + n > end:
            raise ValueError('header field overruns the header')
        name, sep, value = bytes(buf[pos:pos + n]).partition(b'=')
        if not sep:
            raise ValueError('header field without =')
        out[name.decode()] = value
        pos += n
    return out


def _ros1_topic(name: str) -> str:
    """Normalise a ROS 1 topic name (no empty components, the leading slash kept)."""
    return ('/' if name.startswith('/') else '') + '/'.join(x for x in name.split('/') if x)


def _ros1_msgtype(name: str) -> str:
    """Return the ROS 2 style name of a ROS 1 type (``std_msgs/Float64``: ``.../msg/...``)."""
    package, _, rest = name.rpartition('/')
    if not package or package.rpartition('/')[2] in ('msg', 'action'):
        return name
    return f'{package}/msg/{rest}'


class Ros1Scan:
    """Sequential reader of a ROS 1 bag whose index is missing (cut, or never closed).

    ROS 1 bag v2.0 is a sequence of records (header length, ``name=value``
    header fields, data length, data); rosbags needs the connection and chunk
    index at the end, which a cut file has lost. The scan reads the records
    in file order instead: connection records (``op`` 0x07) give the topics
    and message definitions, chunks (0x05; none, bz2 or lz4) hold connection
    and message data (0x02) records. A cut chunk yields the complete records
    that its available bytes decompress to. Messages come out in log-time
    order within each chunk, merged with the next chunk where they overlap.
    """

    kind = 'connection'

    def __init__(self, path: Path) -> None:
        self.path = path
        #: chunk info records (the index) were seen: the file is complete
        self.indexed = False
        self.conns: dict[int, tuple[str, str, str]] = {}
        self.counts: dict[int, int] = {}
        self.error: str | None = None
        self.offset: int | None = None
        for _ in self._chunks(count_only=True):
            pass
        types: Typesdict = {}
        for _, msgtype, msgdef in self.conns.values():
            try:
                types.update(get_types_from_msg(msgdef, msgtype))
            except Exception:  # noqa: BLE001 - an unparsable definition: the type stays unknown
                continue
        self.typestore = get_typestore(Stores.EMPTY)
        self.typestore.register(types)

    @property
    def connections(self) -> dict[int, tuple[str, str]]:
        """Return ``{connection id: (topic, msgtype)}``."""
        return {cid: (topic, msgtype) for cid, (topic, msgtype, _) in self.conns.items()}

    @property
    def ending(self) -> str:
        """Return the reason when the scan reaches the end of the file without an error."""
        if self.indexed:
            return 'the index at the end of the file cannot be used; all records were scanned'
        return 'the file ends without its ROS 1 index'

    def close(self) -> None:
        """Nothing to release (each pass opens the file)."""

    def known_type(self, msgtype: str) -> bool:
        """Return True if the bag's definitions give ``msgtype``."""
        return msgtype in self.typestore.types

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialise one ROS 1 message with the bag's own definitions."""
        return self.typestore.deserialize_ros1(raw, msgtype)

    def _fail(self, offset: int, reason: str) -> None:
        self.error = reason
        self.offset = offset

    def _chunks(self, count_only: bool) -> Iterator[list[_Item]]:
        """Yield the messages ``(conn, log_time, raw)`` of each chunk; set :attr:`error`."""
        with self.path.open('rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            view = memoryview(mm)
            try:
                yield from self._top(view, count_only)
            finally:
                view.release()

    def _top(self, buf: memoryview, count_only: bool) -> Iterator[list[_Item]]:
        end = len(buf)
        pos = len(ROS1_MAGIC) + 1  # with the newline
        self.offset = end
        while pos < end:
            try:
                op, fields, start, length = self._record(buf, pos, end)
            except ValueError as exc:
                self._fail(pos, f'record at byte {pos}: {exc}')
                return
            if start + length > end:
                if op == 0x05:
                    items = self._cut_chunk(buf, pos, fields, start, length, count_only)
                    if items:
                        yield items
                else:
                    self._fail(pos, f'record (op 0x{op:02x}) at byte {pos} cut at byte {end}')
                return
            items, ok = self._complete_record(buf, pos, op, fields, start, length, count_only)
            if items:
                yield items
            if not ok:
                return
            pos = start + length

    def _complete_record(self, buf: memoryview, pos: int, op: int, fields: dict[str, bytes],
                         start: int, length: int,
                         count_only: bool) -> tuple[list[_Item], bool]:
        """Return the messages of one whole record and whether the scan goes on."""
        items: list[_Item] = []
        if op == 0x05:
            return self._whole_chunk(buf[start:start + length], pos, fields, count_only)
        if op in (0x02, 0x07):
            try:
                self._handle(op, fields, buf[start:start + length], items, count_only)
            except (KeyError, ValueError, struct.error) as exc:
                self._fail(pos, f'record at byte {pos}: {exc}')
                return [], False
        elif op == 0x06:
            self.indexed = True
        elif op not in (0x03, 0x04):
            self._fail(pos, f'unknown record op 0x{op:02x} at byte {pos}')
            return [], False
        return items, True

    def _whole_chunk(self, raw: memoryview, pos: int, fields: dict[str, bytes],
                     count_only: bool) -> tuple[list[_Item], bool]:
        """Return the messages of a complete chunk and whether the scan goes on."""
        try:
            data = self._decompress(fields, bytes(raw), True)
        except Exception as exc:  # noqa: BLE001 - any decoder failure ends the scan
            self._fail(pos, f'chunk at byte {pos} cannot be decompressed: {exc}')
            return [], False
        items: list[_Item] = []
        problem = self._inner(memoryview(data), items, count_only)
        if problem:
            self._fail(pos, f'chunk at byte {pos}: {problem}')
        return ([] if count_only else items), not problem

    @staticmethod
    def _record(buf: memoryview, pos: int, end: int) -> tuple[int, dict[str, bytes], int, int]:
        """Return ``(op, header fields, data start, data length)`` of the record at ``pos``."""
        if pos + 4 > end:
            raise ValueError(f'header length cut at byte {end}')
        head, = struct.unpack_from('<I', buf, pos)
        if pos + 4 + head + 4 > end:
            raise ValueError(f'header of {head} bytes cut at byte {end}')
        fields = _ros1_fields(buf, pos + 4, pos + 4 + head)
        op = fields.get('op', b'')
        if len(op) != 1:
            raise ValueError('no op field')
        length, = struct.unpack_from('<I', buf, pos + 4 + head)
        return op[0], fields, pos + 8 + head, length

    @staticmethod
    def _decompress(fields: dict[str, bytes], data: bytes, whole: bool) -> bytes:
        """Decompress a chunk's data (a cut one as far as its bytes go)."""
        compression = fields.get('compression', b'none').decode()
        if compression == 'none':
            return data
        if compression == 'bz2':
            return bz2.decompress(data) if whole else bz2.BZ2Decompressor().decompress(data)
        if compression == 'lz4':
            from lz4.frame import (decompress,  # type: ignore[import-untyped]
                                   LZ4FrameDecompressor)
            out: bytes = decompress(data) if whole else LZ4FrameDecompressor().decompress(data)
            return out
        raise ValueError(f'unknown chunk compression {compression!r}')

    def _cut_chunk(self, buf: memoryview, pos: int, fields: dict[str, bytes], start: int,
                   length: int, count_only: bool) -> list[_Item]:
        """Return the messages of the complete records of a chunk the file cuts."""
        end = len(buf)
        items: list[_Item] = []
        try:
            data = self._decompress(fields, bytes(buf[start:end]), False)
        except Exception:  # noqa: BLE001 - what is there does not decompress
            data = b''
        before = sum(self.counts.values())
        self._inner(memoryview(data), items, count_only)
        read = sum(self.counts.values()) - before if count_only else len(items)
        self._fail(pos, f'chunk at byte {pos} cut at byte {end} ({end - start} of its '
                        f'{length} bytes): {read} messages read from its complete records')
        return items

    def _inner(self, buf: memoryview, items: list[_Item], count_only: bool) -> str | None:
        """Handle the records of a chunk's data; return what is wrong, if anything."""
        pos, end = 0, len(buf)
        while pos < end:
            try:
                op, fields, start, length = self._record(buf, pos, end)
            except ValueError as exc:
                return f'record at chunk byte {pos}: {exc}'
            if start + length > end:
                return f'record at chunk byte {pos} overruns the chunk'
            if op in (0x02, 0x07):
                try:
                    self._handle(op, fields, buf[start:start + length], items, count_only)
                except (KeyError, ValueError, struct.error) as exc:
                    return f'record at chunk byte {pos}: {exc}'
            pos = start + length
        return None

    def _handle(self, op: int, fields: dict[str, bytes], data: memoryview, items: list[_Item],
                count_only: bool) -> None:
        """Take one connection (0x07) or message data (0x02) record."""
        cid, = struct.unpack('<I', fields['conn'])
        if op == 0x07:
            info = _ros1_fields(data, 0, len(data))
            self.conns.setdefault(cid, (_ros1_topic(fields['topic'].decode()),
                                        _ros1_msgtype(info['type'].decode()),
                                        info.get('message_definition', b'').decode()))
            return
        sec, nsec = struct.unpack('<II', fields['time'])
        if count_only:
            self.counts[cid] = self.counts.get(cid, 0) + 1
        else:
            items.append((cid, sec * 1_000_000_000 + nsec, bytes(data)))

    def messages(self, ids: Collection[int]) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(conn, log_time, raw)`` of the connections in log-time order per chunk."""
        self.error = None
        pending: list[tuple[int, int, int, bytes]] = []
        seq = 0
        for items in self._chunks(count_only=False):
            chunk = [(t, seq + k, cid, raw) for k, (cid, t, raw) in enumerate(items)
                     if cid in ids]
            seq += len(items)
            if not chunk:
                continue
            first = min(item[0] for item in chunk)
            while pending and pending[0][0] < first:
                t, _, cid, raw = heapq.heappop(pending)
                yield cid, t, raw
            for item in chunk:
                heapq.heappush(pending, item)
        while pending:
            t, _, cid, raw = heapq.heappop(pending)
            yield cid, t, raw
