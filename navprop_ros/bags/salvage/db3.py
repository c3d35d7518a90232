# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A rosbag2 SQLite file that SQLite refuses, read from its complete b-tree pages."""

import mmap
import struct
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any, Literal, overload

from navprop_ros.bags.errors import BagFormatError
from navprop_ros.bags.formats import SQLITE_MAGIC, TYPESTORE

__all__ = ['Sqlite3Scan', 'sqlite_is_cut']

#: one value of an SQLite record
_Value = int | float | str | bytes | None
#: a messages row: ``rowid -> (timestamp, topic id, cell)``; no timestamp: an overflow page is
#: missing
_Row = tuple[int | None, int, int]

_SQLITE_INT = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8, 8: 0, 9: 0}
_SQLITE_TEXT = {1: 'utf-8', 2: 'utf-16-le', 3: 'utf-16-be'}
#: errors a damaged page or record raises while it is decoded
_DECODE_ERRORS = (IndexError, ValueError, struct.error, UnicodeDecodeError)


def _varint(buf: bytes | mmap.mmap, pos: int) -> tuple[int, int]:
    """Return the SQLite varint at ``pos`` and the position after it."""
    value = 0
    for i in range(8):
        byte = buf[pos + i]
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, pos + i + 1
    return (value << 8) | buf[pos + 8], pos + 9


def _serial_size(kind: int) -> int:
    """Return the body size of an SQLite record value of serial type ``kind``."""
    if kind >= 12:
        return (kind - 12) // 2
    if kind == 7:
        return 8
    if kind == 0:
        return 0
    return _SQLITE_INT[kind]


def _sqlite_layout(path: Path) -> tuple[int, int, int] | None:
    """Return ``(file size, page size, page count of the header)`` of an SQLite file.

    The page count is 0 when the header's count is not valid (a file last
    written by SQLite before 3.7.0); None when the header itself is cut.
    """
    with path.open('rb') as f:
        head = f.read(100)
        size = f.seek(0, 2)
    if len(head) < 100 or not head.startswith(SQLITE_MAGIC):
        return None
    page, = struct.unpack_from('>H', head, 16)
    counter, pages = struct.unpack_from('>II', head, 24)
    valid_for, = struct.unpack_from('>I', head, 92)
    return size, 65536 if page == 1 else page, pages if counter == valid_for else 0


def sqlite_is_cut(path: Path) -> bool:
    """Tell whether an SQLite file is shorter than its header says (or its header is cut)."""
    layout = _sqlite_layout(path)
    return layout is None or layout[0] < layout[1] * layout[2]


class Sqlite3Scan:
    """Reader of a rosbag2 SQLite file that SQLite refuses, from its b-tree pages.

    SQLite rejects a file shorter than its header's page count, and a cut
    file has also lost the interior b-tree pages allocated last, which hide
    the leaves before the cut. So the schema (page 1) and the ``topics``
    table are read by walking their b-trees, and the ``messages`` rows from
    every complete table-leaf page (not on the free list) whose cells all
    have the shape of that table: id, topic id, timestamp, data blob. A
    recorder inserts rows in arrival order, so the rows are used up to the
    first missing row id (a strict prefix) and yielded in timestamp order,
    as rosbags' ``ORDER BY timestamp`` would.
    """

    kind = 'topics table'

    def __init__(self, path: Path) -> None:
        self.path = path
        self.error: str | None = None
        self.offset: int | None = None
        self.connections: dict[int, tuple[str, str]] = {}
        self.counts: dict[int, int] = {}
        self._rows: list[tuple[int, int, int, int]] = []
        layout = _sqlite_layout(path)
        if layout is None or layout[0] < layout[1]:
            size = path.stat().st_size
            raise BagFormatError(f'{path}: cannot read the bag: the SQLite file is cut at byte '
                                 f'{size}, inside its first page (header and schema); it is '
                                 f'truncated or corrupt')
        size, self.page_size, header_pages = layout
        with path.open('rb') as f:
            self._mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            self._read(size, header_pages)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the file."""
        if not self._mm.closed:
            self._mm.close()

    # -- pages ------------------------------------------------------------------------
    def _read(self, size: int, header_pages: int) -> None:
        buf = self._mm
        self.usable = self.page_size - buf[20]
        self.encoding = _SQLITE_TEXT.get(struct.unpack_from('>I', buf, 56)[0], 'utf-8')
        self.complete = size // self.page_size
        roots = self._schema_roots()
        for rowid, values in self._table_rows(roots['topics']):
            if len(values) >= 3 and isinstance(values[1], str) and isinstance(values[2], str):
                self.connections[rowid] = (values[1], values[2])
        rows = self._message_rows()
        kept, expect = self._leading_rows(rows)
        missing = len(rows) - len(kept)
        self._rows = kept
        for _, _, topic_id, _ in kept:
            self.counts[topic_id] = self.counts.get(topic_id, 0) + 1
        used = f'{len(kept)} messages table rows'
        if missing:
            used += f' up to row {expect - 1} (row {expect} is missing; {missing} later rows ' \
                    f'are not used)'
        if size < self.page_size * header_pages:
            self.offset = self.complete * self.page_size
            self.error = (f'the SQLite file ends at byte {size}, in page {self.complete + 1} of '
                          f'{header_pages} ({self.page_size}-byte pages): read {used} from the '
                          f'complete pages')
        else:
            self.error = f'SQLite cannot read the file: read {used} from its intact pages'

    def _schema_roots(self) -> dict[str, int]:
        """Return the root pages of the tables named in the readable schema."""
        roots: dict[str, int] = {}
        for _, values in self._table_rows(1):
            if len(values) >= 4 and values[0] == 'table' and isinstance(values[1], str) \
                    and isinstance(values[3], int):
                roots[values[1]] = values[3]
        if 'messages' not in roots or 'topics' not in roots:
            raise BagFormatError(f'{self.path}: cannot read the bag: the readable part of the '
                                 f'SQLite schema has no messages and topics tables; it is '
                                 f'truncated or corrupt')
        return roots

    def _message_rows(self) -> dict[int, _Row]:
        """Return ``rowid -> (timestamp, topic_id, cell)`` from every intact leaf page."""
        buf = self._mm
        free = self._free_pages()
        rows: dict[int, _Row] = {}
        for page in range(2, self.complete + 1):
            base = (page - 1) * self.page_size
            if buf[base] != 0x0D or page in free:
                continue
            for rowid, row in self._page_messages(page, base):
                rows.setdefault(rowid, row)
        return rows

    def _page_messages(self, page: int, base: int) -> list[tuple[int, _Row]]:
        """Return the message rows of one leaf page ([] for another table's or a damaged one)."""
        found: list[tuple[int, _Row]] = []
        for cell in self._cells(page):
            row = self._message(cell, base)
            if row is None:
                return []
            found.append((row[0], (row[1], row[2], cell)))
        return found

    @staticmethod
    def _leading_rows(rows: dict[int, _Row]) -> tuple[list[tuple[int, int, int, int]], int]:
        """Return the rows before the first missing one, in time order, and that rowid."""
        kept: list[tuple[int, int, int, int]] = []
        expect = min(rows, default=1)
        for rowid in sorted(rows):
            timestamp, topic_id, cell = rows[rowid]
            if rowid != expect or timestamp is None:  # missing, or its overflow pages are
                break
            kept.append((timestamp, rowid, topic_id, cell))
            expect += 1
        kept.sort()
        return kept, expect

    def _header(self, page: int) -> int:
        return (page - 1) * self.page_size + (100 if page == 1 else 0)

    def _cells(self, page: int) -> list[int]:
        """Return the absolute offsets of the cells of a b-tree page ([] if damaged)."""
        buf = self._mm
        base = (page - 1) * self.page_size
        head = self._header(page)
        count, = struct.unpack_from('>H', buf, head + 3)
        array = head + (12 if buf[head] in (0x02, 0x05) else 8)
        if array + 2 * count > base + self.usable:
            return []
        cells = [base + ptr for ptr in struct.unpack_from(f'>{count}H', buf, array)]
        if any(not array + 2 * count <= cell < base + self.usable for cell in cells):
            return []
        return cells

    def _present(self, page: int) -> bool:
        return 1 <= page <= self.complete

    def _local(self, cell: int) -> tuple[int, int, int, int, int]:
        """Return ``(rowid, payload size, local start, local size, first overflow page)``."""
        size, pos = _varint(self._mm, cell)
        rowid, pos = _varint(self._mm, pos)
        usable = self.usable
        most = usable - 35
        if size <= most:
            return rowid, size, pos, size, 0
        least = (usable - 12) * 32 // 255 - 23
        local = least + (size - least) % (usable - 4)
        if local > most:
            local = least
        overflow, = struct.unpack_from('>I', self._mm, pos + local)
        return rowid, size, pos, local, overflow

    def _overflow_parts(self, size: int, local: int,
                        overflow: int) -> list[tuple[int, int]] | None:
        """Return ``(offset, length)`` of a cell's overflow parts, None if a page is missing."""
        buf = self._mm
        parts: list[tuple[int, int]] = []
        left = size - local
        page = overflow
        while left > 0:
            if not self._present(page) or len(parts) > self.complete:
                return None
            base = (page - 1) * self.page_size
            take = min(left, self.usable - 4)
            parts.append((base + 4, take))
            left -= take
            page, = struct.unpack_from('>I', buf, base)
        return parts

    def _payload(self, size: int, start: int, local: int, overflow: int) -> bytes | None:
        """Return a cell's payload, None if a page of it is missing."""
        buf = self._mm
        if start + local > len(buf):
            return None
        parts = self._overflow_parts(size, local, overflow)
        if parts is None:
            return None
        return b''.join([buf[start:start + local]] + [buf[o:o + n] for o, n in parts])

    def _payload_present(self, size: int, start: int, local: int, overflow: int) -> bool:
        """Tell whether every page of a cell's payload is in the file."""
        return (start + local <= len(self._mm)
                and self._overflow_parts(size, local, overflow) is not None)

    def _values(self, payload: bytes) -> list[_Value]:
        """Decode an SQLite record."""
        size, pos = _varint(payload, 0)
        kinds: list[int] = []
        while pos < size:
            kind, pos = _varint(payload, pos)
            kinds.append(kind)
        pos = size
        values: list[_Value] = []
        for kind in kinds:
            n = _serial_size(kind)
            if pos + n > len(payload) or kind in (10, 11):
                raise ValueError('record overruns its payload')
            if kind == 0:
                values.append(None)
            elif kind in (8, 9):
                values.append(kind - 8)
            elif kind == 7:
                values.append(struct.unpack_from('>d', payload, pos)[0])
            elif kind < 12:
                values.append(int.from_bytes(payload[pos:pos + n], 'big', signed=True))
            elif kind % 2:
                values.append(payload[pos:pos + n].decode(self.encoding))
            else:
                values.append(bytes(payload[pos:pos + n]))
            pos += n
        return values

    def _table_rows(self, root: int) -> Iterator[tuple[int, list[_Value]]]:
        """Yield ``(rowid, values)`` of a table, walking its b-tree over the pages present."""
        buf = self._mm
        stack, seen = [root], set[int]()
        while stack:
            page = stack.pop()
            if page in seen or not self._present(page):
                continue
            seen.add(page)
            head = self._header(page)
            if buf[head] == 0x05:
                children = [struct.unpack_from('>I', buf, cell)[0] for cell in self._cells(page)]
                children.append(struct.unpack_from('>I', buf, head + 8)[0])
                stack.extend(reversed(children))
            elif buf[head] == 0x0D:
                for cell in self._cells(page):
                    try:
                        rowid, size, start, local, overflow = self._local(cell)
                        payload = self._payload(size, start, local, overflow)
                        if payload is not None:
                            yield rowid, self._values(payload)
                    except _DECODE_ERRORS:
                        continue

    def _free_pages(self) -> set[int]:
        """Return the free-list pages (trunks and leaves) present in the file."""
        buf = self._mm
        free: set[int] = set()
        trunk, = struct.unpack_from('>I', buf, 32)
        while self._present(trunk) and trunk not in free:
            free.add(trunk)
            base = (trunk - 1) * self.page_size
            following, count = struct.unpack_from('>II', buf, base)
            count = min(count, (self.usable - 8) // 4)
            free.update(struct.unpack_from(f'>{count}I', buf, base + 8))
            trunk = following
        return free

    @overload
    def _message(self, cell: int, base: int,
                 blob: Literal[False] = False) -> tuple[int, int | None, int] | None: ...

    @overload
    def _message(self, cell: int, base: int, blob: Literal[True]) -> bytes | None: ...

    def _message(self, cell: int, base: int,
                 blob: bool = False) -> tuple[int, int | None, int] | bytes | None:
        """Return ``(rowid, timestamp, topic id)`` of a messages row (the data if ``blob``).

        None if the cell does not have the messages table's shape; the
        timestamp is None for a row whose overflow pages are missing.
        """
        buf = self._mm
        try:
            rowid, size, start, local, overflow = self._local(cell)
            if start + local + (4 if overflow else 0) > base + self.usable:
                return None
            head, pos = _varint(buf, start)
            kinds: list[int] = []
            while pos < start + head and len(kinds) < 5:
                kind, pos = _varint(buf, pos)
                kinds.append(kind)
        except _DECODE_ERRORS:
            return None
        if len(kinds) != 4 or head > local or kinds[0] not in (0, 1, 2, 3, 4, 5, 6) \
                or kinds[1] not in _SQLITE_INT or kinds[2] not in _SQLITE_INT \
                or kinds[3] < 12 or kinds[3] % 2:
            return None
        sizes = [_serial_size(k) for k in kinds]
        if head + sum(sizes) != size:
            return None
        body = start + head + sizes[0]
        values = []
        for kind, n in zip(kinds[1:3], sizes[1:3]):
            values.append(kind - 8 if kind in (8, 9) else
                          int.from_bytes(buf[body:body + n], 'big', signed=True))
            body += n
        topic_id, timestamp = values
        if blob:
            payload = self._payload(size, start, local, overflow)
            return None if payload is None else payload[size - sizes[3]:]
        if local < size and not self._payload_present(size, start, local, overflow):
            return rowid, None, topic_id
        return rowid, timestamp, topic_id

    # -- interface --------------------------------------------------------------------
    ending = 'the SQLite file ends'

    def known_type(self, msgtype: str) -> bool:
        """Return True if the ROS 2 Jazzy typestore defines ``msgtype``."""
        return msgtype in TYPESTORE.types

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialise one CDR message."""
        return TYPESTORE.deserialize_cdr(raw, msgtype)

    def messages(self, ids: Collection[int]) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(topic id, timestamp, data)`` of the topics in timestamp order."""
        for timestamp, _, topic_id, cell in self._rows:
            if topic_id in ids:
                base = cell - (cell % self.page_size)
                data = self._message(cell, base, blob=True)
                assert data is not None, 'a kept row has all its pages'
                yield topic_id, timestamp, data
