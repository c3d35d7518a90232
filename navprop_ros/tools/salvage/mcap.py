"""An MCAP file whose footer or index is missing, read record by record."""

import mmap
import struct
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from navprop_ros.tools.formats import MCAP_MAGIC, TYPESTORE

__all__ = ['McapScan']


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
