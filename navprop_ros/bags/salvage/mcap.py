# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""An MCAP file whose footer or index is missing, read record by record."""

import mmap
import struct
import sys
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from navprop_ros.bags.formats import MCAP_MAGIC, TYPESTORE

__all__ = ['McapScan', 'chunk_records', 'UnknownCompressionError']

#: one message: ``(channel_id, log_time, data)``
_Item = tuple[int, int, bytes]


class McapScan:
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

    def _records(self, count_only: bool = False) -> Iterator[_Item]:
        """Yield ``(channel_id, log_time, data)``; set :attr:`error` on a bad record."""
        with self.path.open('rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            view = memoryview(mm)
            self.offset = len(view)
            try:
                yield from self._parse(view, len(MCAP_MAGIC), len(view), count_only, True)
            finally:
                view.release()

    def _parse(self, buf: memoryview, pos: int, end: int, count_only: bool,
               top: bool) -> Iterator[_Item]:
        while pos < end:
            length = self._record_length(buf, pos, end, top)
            if length is None:
                return
            op = buf[pos]
            body = pos + 9
            if op == 0x03:
                self._schema(buf, body)
            elif op == 0x04:
                self._channel(buf, body)
            elif op == 0x05:
                cid, _, log_time = struct.unpack_from('<HIQ', buf, body)
                if count_only:
                    self.counts[cid] = self.counts.get(cid, 0) + 1
                else:
                    yield cid, log_time, bytes(buf[body + 22:body + length])
            elif op == 0x06 and top:
                data = self._chunk_data(buf, pos, body)
                if data is None:
                    return
                items = list(self._parse(memoryview(data), 0, len(data), count_only, False))
                items.sort(key=lambda item: item[1])
                yield from items
            elif op in (0x02, 0x0F):  # footer, data end
                return
            pos = body + length

    def _record_length(self, buf: memoryview, pos: int, end: int, top: bool) -> int | None:
        """Return the body length of the record at ``pos``, or None (and say why) if cut."""
        if pos + 9 > end:
            self.error = f'record header cut at byte {pos}' if top else 'chunk cut'
        else:
            op, length = struct.unpack_from('<BQ', buf, pos)
            if pos + 9 + length <= end:
                return int(length)
            self.error = f'record (opcode 0x{op:02x}) cut at byte {pos} of {end}'
        if top:
            self.offset = pos
        return None

    def _schema(self, buf: memoryview, body: int) -> None:
        unpack = struct.unpack_from
        sid, = unpack('<H', buf, body)
        n, = unpack('<I', buf, body + 2)
        name = bytes(buf[body + 6:body + 6 + n]).decode()
        p = body + 6 + n
        m, = unpack('<I', buf, p)
        enc = bytes(buf[p + 4:p + 4 + m]).decode()
        p += 4 + m
        k, = unpack('<I', buf, p)
        self.schemas[sid] = (name, enc, bytes(buf[p + 4:p + 4 + k]))

    def _channel(self, buf: memoryview, body: int) -> None:
        cid, sid = struct.unpack_from('<HH', buf, body)
        n, = struct.unpack_from('<I', buf, body + 4)
        topic = bytes(buf[body + 8:body + 8 + n]).decode()
        self.channels.setdefault(cid, (topic, sid))

    def _chunk_data(self, buf: memoryview, pos: int, body: int) -> bytes | None:
        """Return the decompressed records of the chunk at ``pos`` (None: cannot, and why)."""
        try:
            return chunk_records(buf, body)
        except Exception as exc:  # noqa: BLE001 - any decoder failure ends the scan
            self.error = f'chunk at byte {pos} cannot be decompressed: {exc}'
            self.offset = pos
            return None

    def messages(self, channel_ids: Collection[int]) -> Iterator[_Item]:
        """Yield the messages of the channels in file order (chunks sorted by time)."""
        self.error = None
        for cid, log_time, data in self._records():
            if cid in channel_ids:
                yield cid, log_time, data


class UnknownCompressionError(ValueError):
    """A chunk compressed with something other than zstd, lz4 or nothing."""


def chunk_records(buf: memoryview, body: int) -> bytes:
    """Return the decompressed records of the MCAP chunk whose body starts at byte ``body``.

    Raises
    ------
    UnknownCompressionError
        For a compression other than ``zstd``, ``lz4`` or none.
    """
    p = body + 28
    n, = struct.unpack_from('<I', buf, p)
    compression = bytes(buf[p + 4:p + 4 + n]).decode()
    p += 4 + n
    size, = struct.unpack_from('<Q', buf, p)
    data = bytes(buf[p + 8:p + 8 + size])
    if compression == 'zstd':
        if sys.version_info >= (3, 14):  # the zstd rosbags' MCAP storage uses
            from compression import zstd
        else:
            from backports import zstd
        return zstd.decompress(data)
    if compression == 'lz4':
        from lz4.frame import decompress  # type: ignore[import-untyped]
        return bytes(decompress(data))
    if compression:
        raise UnknownCompressionError(f'unknown chunk compression {compression!r}')
    return data
