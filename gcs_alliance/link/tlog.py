"""A ``.tlog`` writer: every frame sent and received, as MAVProxy writes them.

Each record is an 8-byte big-endian unsigned integer of microseconds since the Unix epoch
followed by the raw MAVLink frame (MAVProxy ``mavproxy.py`` writes
``struct.pack('>Q', int(time.time() * 1e6)) + msg.get_msgbuf()``). pymavlink reads it back with
``mavutil.mavlink_connection(path)`` and ``mavlogdump.py``, taking each message's
``_timestamp`` from its record.

The file is written through a buffer that is flushed at most ``flush_interval_s`` after a
write (and on :meth:`TlogWriter.flush`/:meth:`TlogWriter.close`), so a killed run loses at most
that much; every write is a whole record, so a reader never sees half a frame except at the
very end of a killed file.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends ``(timestamp, frame)`` records to a ``.tlog`` file.

    ``wall_clock`` returns seconds since the Unix epoch (injectable for tests); ``flush_clock``
    is a monotonic clock for the flush interval.
    """

    def __init__(
        self,
        path: Path,
        *,
        flush_interval_s: float = 0.2,
        wall_clock: Callable[[], float] = time.time,
        flush_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = open(self.path, "ab")  # noqa: SIM115 - closed in close()
        self._flush_interval_s = flush_interval_s
        self._wall_clock = wall_clock
        self._flush_clock = flush_clock
        self._last_flush = flush_clock()
        self.records = 0

    def write(self, frame: bytes | bytearray, timestamp_us: int | None = None) -> None:
        """Append one frame stamped ``timestamp_us`` (default: now)."""
        f = self._file
        if f is None:
            return
        if timestamp_us is None:
            timestamp_us = int(self._wall_clock() * 1e6)
        f.write(_STAMP.pack(timestamp_us) + frame)
        self.records += 1
        now = self._flush_clock()
        if now - self._last_flush >= self._flush_interval_s:
            f.flush()
            self._last_flush = now

    def write_many(self, frames: list[bytes | bytearray], timestamp_us: int | None = None) -> None:
        """Append several frames with one timestamp (the frames of one datagram)."""
        if self._file is None:
            return
        if timestamp_us is None:
            timestamp_us = int(self._wall_clock() * 1e6)
        stamp = _STAMP.pack(timestamp_us)
        self._file.write(b"".join(stamp + bytes(fr) for fr in frames))
        self.records += len(frames)
        now = self._flush_clock()
        if now - self._last_flush >= self._flush_interval_s:
            self._file.flush()
            self._last_flush = now

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._last_flush = self._flush_clock()

    def close(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_records(path: Path) -> list[tuple[int, bytes]]:
    """``(timestamp_us, frame)`` records of a tlog written by :class:`TlogWriter`
    (frames are split by their MAVLink length byte; for tests and tools)."""
    data = Path(path).read_bytes()
    out: list[tuple[int, bytes]] = []
    i = 0
    while i + 8 + 3 <= len(data):
        (stamp,) = _STAMP.unpack_from(data, i)
        j = i + 8
        magic, plen = data[j], data[j + 1]
        if magic == 0xFD:
            size = 10 + plen + 2 + (13 if data[j + 2] & 1 else 0)
        elif magic == 0xFE:
            size = 6 + plen + 2
        else:
            raise ValueError(f"{path}: no MAVLink frame at byte {j}")
        out.append((stamp, data[j : j + size]))
        i = j + size
    return out
