"""Read bags for the tools: every format rosbags reads, with specific errors.

:class:`Bag` opens a rosbag2 directory (mcap or sqlite3 storage), a bare
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag`` file, lists its topics and
types, and iterates the messages of chosen topics in log-time order,
deserialised. Before rosbags sees a file its first bytes are checked, so that
a zero-length file, a ROS 1 bag renamed ``.mcap``, or a storage plugin that
does not match the content each give their own error
(:mod:`navprop_ros.tools.errors`).

A bag cut short (a recording killed, a partial copy) is read without the
index it lost, by a scan of what the file still holds:

- MCAP without its footer: every complete record, in file order;
- a rosbag2 SQLite file cut mid-way (SQLite itself refuses a file shorter
  than its header says): the rows of the ``messages`` table in the complete
  pages, read from the b-tree leaf pages directly, up to the first missing
  row id;
- a ROS 1 bag without its index (cut, or never closed): the chunks in file
  order, the complete records of a cut chunk included.

:attr:`Bag.stopped` then says where reading stopped (the last message's log
time and topic, the message count, the byte offset and the reason). A read
error in the middle of any bag ends the iteration the same way, so a tool
processes the prefix and still writes its outputs. A file cut before its
header or schema, or with no connection record left, remains a
:class:`~navprop_ros.tools.errors.BagFormatError`.

Topic names follow ROS: a relative name resolves in the root namespace
(``imu`` is ``/imu``) and ``--remap NAME:=TOPIC`` replaces the name.
"""

import bz2
import heapq
import mmap
import struct
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from navprop_ros.msgconv import ROLES
from navprop_ros.tools.errors import BagFormatError, BagNotFoundError, EmptyBagError, \
    NoImuError, RemapError, RenamedBagError, StoragePluginError, TopicMissingError, \
    TopicTypeError, UnknownMessageTypeError

__all__ = ['TYPESTORE', 'MCAP_MAGIC', 'ROS1_MAGIC', 'SQLITE_MAGIC', 'TopicInfo', 'StopInfo',
           'Bag', 'detect_format', 'parse_remaps', 'resolve_name', 'role_topics',
           'check_roles', 'EXTRA_NAMES', 'roles_by_topic']

#: the ROS 2 Jazzy message definitions (serialisation and bags without definitions)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MCAP_MAGIC = b'\x89MCAP0\r\n'
ROS1_MAGIC = b'#ROSBAG V2.0'
SQLITE_MAGIC = b'SQLite format 3\x00'
#: names other than the input roles that ``--remap`` accepts (the INS output topic)
EXTRA_NAMES = {'ins': '/ins/fix'}
_SUFFIX_FORMAT = {'.mcap': 'mcap', '.db3': 'sqlite3', '.bag': 'ros1'}
_FORMAT_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3', 'ros1': '.bag'}


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    topic : str
        Topic name.
    msgtype : str
        ROS 2 style type name (``sensor_msgs/msg/Imu``).
    count : int
        Messages on the topic (as the bag's index says).
    """

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class StopInfo:
    """Where reading stopped early.

    Attributes
    ----------
    time_ns : int or None
        Log time of the last message read, ns (None if none was).
    count : int
        Messages read (of the topics asked for) before the stop.
    reason : str
        What went wrong (naming the byte offset where it can).
    topic : str or None
        Topic of the last message read.
    offset : int or None
        Byte offset in the file where the damage starts, when known.
    """

    time_ns: int | None
    count: int
    reason: str
    topic: str | None = None
    offset: int | None = None

    def describe(self) -> str:
        """Return one line for the summary."""
        when = 'before the first message' if self.time_ns is None \
            else f'at log time {self.time_ns * 1e-9:.3f} s'
        last = f' (the last on {self.topic})' if self.topic else ''
        return f'stopped {when} after {self.count} messages{last}: {self.reason}'


def _content_format(path: Path) -> str | None:
    with path.open('rb') as f:
        head = f.read(16)
    if head.startswith(MCAP_MAGIC):
        return 'mcap'
    if head.startswith(ROS1_MAGIC):
        return 'ros1'
    if head.startswith(SQLITE_MAGIC):
        return 'sqlite3'
    return None


def _check_file(path: Path, expected: str | None) -> str:
    """Return the content format of a bag file, or raise naming the mismatch."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise BagNotFoundError(f'{path}: cannot read the bag: {exc.strerror}') from None
    if size == 0:
        raise EmptyBagError(f'{path}: the bag file is empty (0 bytes)')
    content = _content_format(path)
    if content is None:
        raise BagFormatError(f'{path}: not a bag: the header is neither MCAP, SQLite 3 nor '
                             f'ROS 1 (#ROSBAG V2.0); the file is corrupt or of another kind')
    if expected is not None and content != expected:
        if content == 'ros1':
            raise RenamedBagError(f'{path}: this is a ROS 1 bag (#ROSBAG V2.0 header) named '
                                  f'{path.suffix!r}; rename it to .bag')
        raise StoragePluginError(f'{path}: wrong storage plugin: the name or metadata says '
                                 f'{expected} but the content is {content}; use '
                                 f'{_FORMAT_SUFFIX[content]} or fix metadata.yaml')
    return content


def detect_format(path: Path) -> tuple[str, list[Path]]:
    """Return ``(format, files)`` of a bag path after checking it.

    Parameters
    ----------
    path : Path
        A rosbag2 directory, or an ``.mcap``, ``.db3`` or ``.bag`` file.

    Returns
    -------
    tuple
        ``'mcap'``, ``'sqlite3'`` or ``'ros1'``, and the storage files.

    Raises
    ------
    ToolError
        A subclass naming the problem and the path.
    """
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f'{path}: no such bag (expected a rosbag2 directory or an '
                               f'.mcap, .db3 or ROS 1 .bag file)')
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if not meta.is_file():
            raise BagFormatError(f'{path}: a directory without metadata.yaml is not a '
                                 f'rosbag2 bag')
        try:
            info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
            storage = str(info['storage_identifier'])
            names = [str(x) for x in info['relative_file_paths']]
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagFormatError(f'{meta}: unreadable rosbag2 metadata: {exc}') from None
        if storage not in ('mcap', 'sqlite3'):
            raise StoragePluginError(f'{meta}: storage plugin {storage!r} is not supported '
                                     f'(mcap, sqlite3)')
        if info.get('compression_mode') == 'FILE' or str(info.get('compression_mode')) == 'file':
            return storage, [path / n for n in names]
        files = []
        for name in names:
            file = path / name
            if not file.is_file():
                raise BagFormatError(f'{file}: listed in metadata.yaml but missing')
            _check_file(file, storage)
            files.append(file)
        return storage, files
    suffix = path.suffix.lower()
    expected = _SUFFIX_FORMAT.get(suffix)
    content = _check_file(path, expected)
    if expected is None:
        raise BagFormatError(f'{path}: unknown bag extension {suffix!r}; the content is '
                             f'{content}, name it {_FORMAT_SUFFIX[content]}')
    return content, [path]


def resolve_name(name: str) -> str:
    """Resolve a topic name in the root namespace (``imu`` -> ``/imu``)."""
    name = name.strip()
    if name.startswith('~/'):
        name = name[2:]
    return name if name.startswith('/') else '/' + name


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """Parse ``NAME:=TOPIC`` arguments into ``{name: resolved topic}``.

    Raises
    ------
    RemapError
        For a malformed argument or a name that is no input role or extra name.
    """
    known = set(ROLES) | set(EXTRA_NAMES)
    out: dict[str, str] = {}
    for item in items:
        name, sep, target = item.partition(':=')
        name = name.strip().lstrip('/').removeprefix('~/')
        if not sep or not name or not target.strip():
            raise RemapError(f'--remap {item!r}: expected NAME:=TOPIC, e.g. imu:=/imu/data')
        if name not in known:
            raise RemapError(f'--remap {item!r}: unknown name {name!r}; use one of '
                             f'{", ".join(sorted(known))}')
        out[name] = resolve_name(target)
    return out


def role_topics(roles: Collection[str], remaps: dict[str, str]) -> dict[str, str]:
    """Return the topic of each role (remapped, else ``/<role>``)."""
    return {role: remaps.get(role, resolve_name(role)) for role in roles}


def roles_by_topic(topics: dict[str, str], present: Collection[str]) -> dict[str, list[str]]:
    """Return the roles read from each topic that is present (one topic may feed several)."""
    out: dict[str, list[str]] = {}
    for role, topic in topics.items():
        if topic in present:
            out.setdefault(topic, []).append(role)
    return out


class _McapScan:
    """Sequential reader of an MCAP file whose footer or index is missing."""

    kind = 'channel'
    #: the reason when the scan reaches the end of the file without an error
    ending = 'the file ends without its MCAP footer'

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[str, int]] = {}
        self.counts: dict[int, int] = {}
        self.error: str | None = None
        self.offset: int | None = None
        for _ in self._records(count_only=True):
            pass

    @property
    def connections(self) -> dict[int, tuple[str, str]]:
        """Return ``{channel id: (topic, msgtype)}``."""
        return {cid: (topic, self.schemas.get(sid, ('', '', b''))[0])
                for cid, (topic, sid) in self.channels.items()}

    def close(self) -> None:
        """Nothing to release (each pass opens the file)."""

    def known_type(self, msgtype: str) -> bool:
        """Return True if the ROS 2 Jazzy typestore defines ``msgtype``."""
        return msgtype in TYPESTORE.types

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialise one CDR message."""
        return TYPESTORE.deserialize_cdr(raw, msgtype)

    def _records(self, count_only: bool = False) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(channel_id, log_time, data)``; set :attr:`error` on a bad record."""
        with self.path.open('rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            view = memoryview(mm)
            self.offset = len(view)
            try:
                yield from self._parse(view, len(MCAP_MAGIC), len(view), count_only, True)
            finally:
                view.release()

    def _parse(self, buf, pos: int, end: int, count_only: bool, top: bool):
        unpack = struct.unpack_from
        while pos < end:
            if pos + 9 > end:
                self.error = f'record header cut at byte {pos}' if top else 'chunk cut'
                if top:
                    self.offset = pos
                return
            op, length = unpack('<BQ', buf, pos)
            body = pos + 9
            if body + length > end:
                self.error = f'record (opcode 0x{op:02x}) cut at byte {pos} of {end}'
                if top:
                    self.offset = pos
                return
            if op == 0x03:
                sid, = unpack('<H', buf, body)
                n, = unpack('<I', buf, body + 2)
                name = bytes(buf[body + 6:body + 6 + n]).decode()
                p = body + 6 + n
                m, = unpack('<I', buf, p)
                enc = bytes(buf[p + 4:p + 4 + m]).decode()
                p += 4 + m
                k, = unpack('<I', buf, p)
                self.schemas[sid] = (name, enc, bytes(buf[p + 4:p + 4 + k]))
            elif op == 0x04:
                cid, sid = unpack('<HH', buf, body)
                n, = unpack('<I', buf, body + 4)
                topic = bytes(buf[body + 8:body + 8 + n]).decode()
                self.channels.setdefault(cid, (topic, sid))
            elif op == 0x05:
                cid, _, log_time = unpack('<HIQ', buf, body)
                if count_only:
                    self.counts[cid] = self.counts.get(cid, 0) + 1
                else:
                    yield cid, log_time, bytes(buf[body + 22:body + length])
            elif op == 0x06 and top:
                p = body + 28
                n, = unpack('<I', buf, p)
                compression = bytes(buf[p + 4:p + 4 + n]).decode()
                p += 4 + n
                size, = unpack('<Q', buf, p)
                data = bytes(buf[p + 8:p + 8 + size])
                try:
                    if compression == 'zstd':
                        from rosbags.rosbag2.storage_mcap import zstd
                        data = zstd.decompress(data)
                    elif compression == 'lz4':
                        from lz4.frame import decompress
                        data = decompress(data)
                    elif compression:
                        raise ValueError(f'unknown chunk compression {compression!r}')
                except Exception as exc:  # noqa: BLE001 - any decoder failure ends the scan
                    self.error = f'chunk at byte {pos} cannot be decompressed: {exc}'
                    self.offset = pos
                    return
                items = list(self._parse(memoryview(data), 0, len(data), count_only, False))
                items.sort(key=lambda item: item[1])
                yield from items
            elif op in (0x02, 0x0F):  # footer, data end
                return
            pos = body + length

    def messages(self, channel_ids: Collection[int]) -> Iterator[tuple[int, int, bytes]]:
        """Yield the messages of the channels in file order (chunks sorted by time)."""
        self.error = None
        for cid, log_time, data in self._records():
            if cid in channel_ids:
                yield cid, log_time, data


_SQLITE_INT = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8, 8: 0, 9: 0}
_SQLITE_TEXT = {1: 'utf-8', 2: 'utf-16-le', 3: 'utf-16-be'}
#: errors a damaged page or record raises while it is decoded
_DECODE_ERRORS = (IndexError, ValueError, struct.error, UnicodeDecodeError)


def _varint(buf, pos: int) -> tuple[int, int]:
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


def _sqlite_cut(path: Path) -> bool:
    """Tell whether an SQLite file is shorter than its header says (or its header is cut)."""
    layout = _sqlite_layout(path)
    return layout is None or layout[0] < layout[1] * layout[2]


class _Sqlite3Scan:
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
        roots = {}
        for _, values in self._table_rows(1):
            if len(values) >= 4 and values[0] == 'table' and isinstance(values[3], int):
                roots[values[1]] = values[3]
        if 'messages' not in roots or 'topics' not in roots:
            raise BagFormatError(f'{self.path}: cannot read the bag: the readable part of the '
                                 f'SQLite schema has no messages and topics tables; it is '
                                 f'truncated or corrupt')
        for rowid, values in self._table_rows(roots['topics']):
            if len(values) >= 3 and isinstance(values[1], str) and isinstance(values[2], str):
                self.connections[rowid] = (values[1], values[2])
        free = self._free_pages()
        rows: dict[int, tuple[int, int, int]] = {}
        for page in range(2, self.complete + 1):
            base = (page - 1) * self.page_size
            if buf[base] != 0x0D or page in free:
                continue
            found = []
            for cell in self._cells(page):
                row = self._message(cell, base)
                if row is None:  # another table's page, or a damaged one
                    found = []
                    break
                found.append((row[0], (row[1], row[2], cell)))
            for rowid, row in found:
                rows.setdefault(rowid, row)
        kept = []
        expect = min(rows, default=1)
        for rowid in sorted(rows):
            timestamp, topic_id, cell = rows[rowid]
            if rowid != expect or timestamp is None:  # missing, or its overflow pages are
                break
            kept.append((timestamp, rowid, topic_id, cell))
            expect += 1
        missing = len(rows) - len(kept)
        kept.sort()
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

    def _payload(self, size: int, start: int, local: int, overflow: int,
                 check_only: bool = False) -> bytes | bool | None:
        """Return a cell's payload (True when ``check_only``), None if a page is missing."""
        buf = self._mm
        if start + local > len(buf):
            return None
        parts = [] if check_only else [buf[start:start + local]]
        left = size - local
        page = overflow
        hops = 0
        while left > 0:
            if not self._present(page) or hops > self.complete:
                return None
            base = (page - 1) * self.page_size
            take = min(left, self.usable - 4)
            if not check_only:
                parts.append(buf[base + 4:base + 4 + take])
            left -= take
            page, = struct.unpack_from('>I', buf, base)
            hops += 1
        return True if check_only else b''.join(parts)

    def _values(self, payload: bytes) -> list:
        """Decode an SQLite record."""
        size, pos = _varint(payload, 0)
        kinds = []
        while pos < size:
            kind, pos = _varint(payload, pos)
            kinds.append(kind)
        pos = size
        values: list = []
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

    def _table_rows(self, root: int) -> Iterator[tuple[int, list]]:
        """Yield ``(rowid, values)`` of a table, walking its b-tree over the pages present."""
        buf = self._mm
        stack, seen = [root], set()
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
                        rowid, *where = self._local(cell)
                        payload = self._payload(*where)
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

    def _message(self, cell: int, base: int, blob: bool = False):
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
            kinds = []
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
        if local < size and not self._payload(size, start, local, overflow, check_only=True):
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
                yield topic_id, timestamp, self._message(cell, base, blob=True)


def _ros1_fields(buf, start: int, end: int) -> dict[str, bytes]:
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


class _Ros1Scan:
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
        types: dict = {}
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

    def _chunks(self, count_only: bool) -> Iterator[list[tuple[int, int, bytes]]]:
        """Yield the messages ``(conn, log_time, raw)`` of each chunk; set :attr:`error`."""
        with self.path.open('rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            view = memoryview(mm)
            try:
                yield from self._top(view, count_only)
            finally:
                view.release()

    def _top(self, buf, count_only: bool) -> Iterator[list[tuple[int, int, bytes]]]:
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
            if op == 0x05:
                try:
                    data = self._decompress(fields, bytes(buf[start:start + length]), True)
                except Exception as exc:  # noqa: BLE001 - any decoder failure ends the scan
                    self._fail(pos, f'chunk at byte {pos} cannot be decompressed: {exc}')
                    return
                items: list[tuple[int, int, bytes]] = []
                problem = self._inner(memoryview(data), items, count_only)
                if problem:
                    self._fail(pos, f'chunk at byte {pos}: {problem}')
                if not count_only and items:
                    yield items
                if problem:
                    return
            elif op in (0x02, 0x07):
                items = []
                try:
                    self._handle(op, fields, buf[start:start + length], items, count_only)
                except (KeyError, ValueError, struct.error) as exc:
                    self._fail(pos, f'record at byte {pos}: {exc}')
                    return
                if items:
                    yield items
            elif op == 0x06:
                self.indexed = True
            elif op not in (0x03, 0x04):
                self._fail(pos, f'unknown record op 0x{op:02x} at byte {pos}')
                return
            pos = start + length

    @staticmethod
    def _record(buf, pos: int, end: int) -> tuple[int, dict[str, bytes], int, int]:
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
            from lz4.frame import decompress, LZ4FrameDecompressor
            return decompress(data) if whole else LZ4FrameDecompressor().decompress(data)
        raise ValueError(f'unknown chunk compression {compression!r}')

    def _cut_chunk(self, buf, pos: int, fields: dict[str, bytes], start: int, length: int,
                   count_only: bool) -> list[tuple[int, int, bytes]]:
        """Return the messages of the complete records of a chunk the file cuts."""
        end = len(buf)
        items: list[tuple[int, int, bytes]] = []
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

    def _inner(self, buf, items: list, count_only: bool) -> str | None:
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

    def _handle(self, op: int, fields: dict[str, bytes], data, items: list,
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


class Bag:
    """An open bag of any supported format.

    Parameters
    ----------
    path : Path
        Bag directory or file.

    Raises
    ------
    ToolError
        A specific subclass for a missing path, an empty file, a renamed or
        mismatched format, or an unreadable bag.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.format, self.files = detect_format(self.path)
        self.stopped: StopInfo | None = None
        self.partial = False
        #: why rosbags could not open the bag, when a scan reads it instead
        self.open_error: str | None = None
        self._reader: AnyReader | None = None
        self._scan: _McapScan | _Sqlite3Scan | _Ros1Scan | None = None
        single = self.files[0] if len(self.files) == 1 and self.files[0].is_file() \
            and _content_format(self.files[0]) == self.format else None
        if single is not None and self.format == 'sqlite3' and _sqlite_cut(single):
            # SQLite refuses a file shorter than its header says: no point asking rosbags
            self._start_scan(single, None)
        else:
            try:
                reader = AnyReader([self.path], default_typestore=TYPESTORE)
                reader.open()
                self._reader = reader
            except Exception as exc:  # noqa: BLE001 - rosbags raises several unrelated types
                if single is None:
                    raise BagFormatError(f'{self.path}: cannot read the bag ({exc}); it is '
                                         f'truncated or corrupt') from None
                self._start_scan(single, str(exc))
        self.topics = self._topics()

    def _start_scan(self, file: Path, open_error: str | None) -> None:
        """Read ``file`` with the scan of its format (rosbags could not open it)."""
        if self.format == 'mcap':
            scan = _McapScan(file)
        elif self.format == 'sqlite3':
            scan = _Sqlite3Scan(file)
        else:
            scan = _Ros1Scan(file)
        self._scan = scan
        self.partial = True
        self.open_error = open_error
        if not scan.connections:
            scan.close()
            why = open_error or scan.error
            raise BagFormatError(f'{self.path}: cannot read the bag ({why}); no complete '
                                 f'{scan.kind} record either') from None

    def _topics(self) -> dict[str, TopicInfo]:
        out: dict[str, TopicInfo] = {}
        if self._reader is not None:
            for conn in self._reader.connections:
                old = out.get(conn.topic)
                out[conn.topic] = TopicInfo(conn.topic, conn.msgtype,
                                            conn.msgcount + (old.count if old else 0))
        else:
            scan = self._scan
            for cid, (topic, msgtype) in scan.connections.items():
                old = out.get(topic)
                out[topic] = TopicInfo(topic, msgtype,
                                       scan.counts.get(cid, 0) + (old.count if old else 0))
        return out

    def __enter__(self) -> 'Bag':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the bag."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None
        if self._scan is not None:
            self._scan.close()

    @property
    def is_ros1(self) -> bool:
        """Tell whether this is a ROS 1 bag (its messages need conversion for ROS 2)."""
        return self.format == 'ros1'

    def known_type(self, msgtype: str) -> bool:
        """Return True if messages of ``msgtype`` can be deserialised."""
        if self._reader is not None:
            return msgtype in self._reader.typestore.types or msgtype in TYPESTORE.types
        return self._scan.known_type(msgtype)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialise one raw message of this bag."""
        if self._reader is not None:
            return self._reader.deserialize(raw, msgtype)
        return self._scan.deserialize(raw, msgtype)

    def raw_messages(self, topics: Collection[str]) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, log_time_ns, raw)`` of the topics in log-time order.

        A read error ends the iteration and sets :attr:`stopped`, as does the
        end of a scan (a truncated bag).
        """
        self.stopped = None
        count = 0
        last = None
        topic = None
        if self._reader is not None:
            conns = [c for c in self._reader.connections if c.topic in topics]
            source = ((c.topic, c.msgtype, t, raw) for c, t, raw in
                      self._reader.messages(connections=conns)) if conns else iter(())
        else:
            scan = self._scan
            ids = {cid: conn for cid, conn in scan.connections.items() if conn[0] in topics}
            source = ((ids[cid][0], ids[cid][1], t, raw) for cid, t, raw in scan.messages(ids))
        while True:
            try:
                item = next(source)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - any read error ends the bag here
                self.stopped = StopInfo(last, count, f'read error: {exc}', topic)
                return
            count += 1
            topic, last = item[0], item[2]
            yield item
        if self._scan is not None:
            reason = self._scan.error or self._scan.ending
            if self.open_error:
                reason = f'{reason} ({self.open_error})'
            self.stopped = StopInfo(last, count, reason, topic, self._scan.offset)

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)`` of the topics, deserialised."""
        deserialize = self.deserialize
        for topic, msgtype, t, raw in self.raw_messages(topics):
            yield topic, t, deserialize(raw, msgtype)


def check_roles(bag: Bag, topics: dict[str, str], remapped: Collection[str], *,
                expected: dict[str, str] | None = None) -> None:
    """Check a bag against the roles a tool needs.

    Parameters
    ----------
    bag : Bag
        The open bag.
    topics : dict
        Role to topic.
    remapped : collection of str
        Roles the user named explicitly: their topic must exist.
    expected : dict, optional
        Role to accepted type(s) (``a|b``); default :data:`ROLES`.

    Raises
    ------
    NoImuError, TopicMissingError, TopicTypeError, UnknownMessageTypeError
        Naming the role, the topic and the types.
    """
    expected = expected or ROLES
    listing = ', '.join(f'{t.topic} ({t.msgtype})' for t in bag.topics.values()) or 'none'
    for role, topic in topics.items():
        info = bag.topics.get(topic)
        if info is None:
            if role == 'imu':
                raise NoImuError(f'{bag.path}: no IMU: topic {topic} (role imu) is not in the '
                                 f'bag; topics: {listing}; use --remap imu:=TOPIC')
            if role in remapped:
                raise TopicMissingError(f'{bag.path}: topic {topic} (--remap {role}:={topic}) '
                                        f'is not in the bag; topics: {listing}')
            continue
        allowed = expected[role].split('|')
        if not bag.known_type(info.msgtype):
            raise UnknownMessageTypeError(f'{bag.path}: topic {topic} (role {role}) has '
                                          f'unknown message type {info.msgtype!r}: no '
                                          f'definition in the bag or the ROS 2 Jazzy '
                                          f'typestore; expected {" or ".join(allowed)}')
        if info.msgtype not in allowed:
            raise TopicTypeError(f'{bag.path}: topic {topic} (role {role}) has type '
                                 f'{info.msgtype}; expected {" or ".join(allowed)}')
        if role == 'imu' and info.count == 0 and not bag.partial:
            raise NoImuError(f'{bag.path}: no IMU: topic {topic} has no messages')
