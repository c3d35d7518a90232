# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Read bags for the tools: every format rosbags reads, with specific errors.

:class:`Bag` opens a rosbag2 directory (mcap or sqlite3 storage), a bare
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag`` file, lists its topics and
types, and iterates the messages of chosen topics in log-time order,
deserialised. Before rosbags sees a file its first bytes are checked, so that
a zero-length file, a ROS 1 bag renamed ``.mcap``, or a storage plugin that
does not match the content each give their own error
(:mod:`navprop_ros.bags.errors`).

A bag cut short (a recording killed, a partial copy) is read without the
index it lost, by a scan of what the file still holds
(:mod:`navprop_ros.bags.salvage`, a module per format):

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
:class:`~navprop_ros.bags.errors.BagFormatError`.

Topic names follow ROS: a relative name resolves in the root namespace
(``imu`` is ``/imu``) and ``--remap NAME:=TOPIC`` replaces the name.
"""

from collections.abc import Callable, Collection, Generator, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped]
from rosbags.highlevel import AnyReader

from navprop_ros.messages.roles import ROLES
from navprop_ros.bags.errors import (BagFormatError, BagNotFoundError, EmptyBagError,
                                     NoImuError, RenamedBagError, StoragePluginError,
                                     TopicMissingError, TopicTypeError, UnknownMessageTypeError)
from navprop_ros.errors import RemapError
from navprop_ros.bags.formats import MCAP_MAGIC, ROS1_MAGIC, SQLITE_MAGIC, TYPESTORE
from navprop_ros.bags.mcap_chunks import chunk_reader, Part, RawMessage
from navprop_ros.bags.salvage import McapScan, Ros1Scan, sqlite_is_cut, Sqlite3Scan

#: a rosbag2 ``metadata.yaml`` larger than this is refused, bytes (1 MiB: some 5000 split
#: files; PyYAML and rosbags' ruamel take 1.6 and 2.4 s for one MiB)
MAX_METADATA_BYTES = 1 << 20
#: libyaml's safe loader where PyYAML has it (8x faster), else PyYAML's
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

__all__ = ['TYPESTORE', 'MCAP_MAGIC', 'ROS1_MAGIC', 'SQLITE_MAGIC', 'TopicInfo', 'StopInfo',
           'Bag', 'detect_format', 'parse_remaps', 'resolve_name', 'role_topics',
           'check_roles', 'EXTRA_NAMES', 'roles_by_topic', 'MAX_METADATA_BYTES']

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
        size = meta.stat().st_size
        if size > MAX_METADATA_BYTES:  # parsing it would take seconds per MiB (rosbags too)
            raise BagFormatError(f'{meta}: {size} bytes of rosbag2 metadata, more than '
                                 f'{MAX_METADATA_BYTES} (a recorder writes a few kB per '
                                 'file): not read')
        try:
            info = yaml.load(meta.read_text(), Loader=_SAFE_LOADER)['rosbag2_bagfile_information']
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
        self._scan: McapScan | Sqlite3Scan | Ros1Scan | None = None
        single = self.files[0] if len(self.files) == 1 and self.files[0].is_file() \
            and _content_format(self.files[0]) == self.format else None
        if single is not None and self.format == 'sqlite3' and sqlite_is_cut(single):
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
        scan: McapScan | Sqlite3Scan | Ros1Scan
        if self.format == 'mcap':
            scan = McapScan(file)
        elif self.format == 'sqlite3':
            scan = Sqlite3Scan(file)
        else:
            scan = Ros1Scan(file)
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
            scan = self._active_scan
            for cid, (topic, msgtype) in scan.connections.items():
                old = out.get(topic)
                out[topic] = TopicInfo(topic, msgtype,
                                       scan.counts.get(cid, 0) + (old.count if old else 0))
        return out

    @property
    def start_s(self) -> float | None:
        """Return the bag's first log time, s (None when a scan reads a damaged bag)."""
        if self._reader is None or not any(t.count for t in self.topics.values()):
            return None
        return self._reader.start_time * 1e-9

    @property
    def _active_scan(self) -> McapScan | Sqlite3Scan | Ros1Scan:
        """Return the scan that reads this bag when rosbags could not open it."""
        if self._scan is None:
            raise RuntimeError(f'{self.path}: no scan: rosbags reads this bag')
        return self._scan

    def __enter__(self) -> 'Bag':
        return self

    def __exit__(self, *exc: object) -> None:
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
        return self._active_scan.known_type(msgtype)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialise one raw message of this bag."""
        if self._reader is not None:
            return self._reader.deserialize(raw, msgtype)
        return self._active_scan.deserialize(raw, msgtype)

    def raw_messages(self, topics: Collection[str]) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, log_time_ns, raw)`` of the topics in log-time order.

        A read error ends the iteration and sets :attr:`stopped`, as does the
        end of a scan (a truncated bag).
        """
        self.stopped = None
        if self._reader is not None:
            conns = [c for c in self._reader.connections if c.topic in topics]
            source = ((c.topic, c.msgtype, t, raw) for c, t, raw in
                      self._reader.messages(connections=conns)) if conns else iter(())
        else:
            scan = self._active_scan
            ids = {cid: conn for cid, conn in scan.connections.items() if conn[0] in topics}
            source = ((ids[cid][0], ids[cid][1], t, raw) for cid, t, raw in scan.messages(ids))
        end = yield from self._guarded(source, lambda item: (1, item))
        if end is not None and self._scan is not None:
            reason = self._scan.error or self._scan.ending
            if self.open_error:
                reason = f'{reason} ({self.open_error})'
            count, last, topic = end
            self.stopped = StopInfo(last, count, reason, topic, self._scan.offset)

    def raw_parts(self, topics: Collection[str], run_topic: str | None = None) -> Iterator[Part]:
        """Yield the messages of :meth:`raw_messages`, in order, a :class:`Part` at a time.

        The messages of ``run_topic`` are kept apart as each part's run. A
        healthy indexed MCAP bag is read a chunk per part
        (:mod:`navprop_ros.bags.mcap_chunks`), several times faster than
        message by message; any other bag in parts of :data:`_GROUP`
        messages. A read error ends the iteration and sets :attr:`stopped`,
        as in :meth:`raw_messages`.
        """
        bulk = chunk_reader(self._reader, topics) if self._scan is None else None
        if bulk is None:
            info = self.topics.get(run_topic) if run_topic is not None else None
            run = None if info is None else (info.topic, info.msgtype)
            for group in _grouped(self.raw_messages(topics)):
                yield Part.of(group, run)
            return
        self.stopped = None
        yield from self._guarded(bulk.parts(run_topic), lambda part: (len(part), part.last()))

    def _guarded(self, source: Iterator[Any], last_of: Callable[[Any], tuple[int, RawMessage]]
                 ) -> Generator[Any, None, tuple[int, int | None, str | None] | None]:
        """Yield from ``source``; return ``(count, last log time, its topic)`` at its end.

        ``last_of(item)`` gives the number of messages ``item`` holds and the
        last of them. Any read error ends the bag there: :attr:`stopped` names
        the last message read before it, and None is returned.
        """
        count, last, topic = 0, None, None
        while True:
            try:
                item = next(source)
            except StopIteration:
                return count, last, topic
            except Exception as exc:  # noqa: BLE001 - any read error ends the bag here
                self.stopped = StopInfo(last, count, f'read error: {exc}', topic)
                return None
            held, (topic, _, last, _) = last_of(item)
            count += held
            yield item

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)`` of the topics, deserialised."""
        deserialize = self.deserialize
        for topic, msgtype, t, raw in self.raw_messages(topics):
            yield topic, t, deserialize(raw, msgtype)


#: messages a part of :meth:`Bag.raw_parts` holds when the bag is read message by message
_GROUP = 1024


def _grouped(messages: Iterator[RawMessage]) -> Iterator[list[RawMessage]]:
    """Yield ``messages`` in lists of :data:`_GROUP` (the last one shorter)."""
    group: list[RawMessage] = []
    for item in messages:
        group.append(item)
        if len(group) == _GROUP:
            yield group
            group = []
    if group:
        yield group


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
