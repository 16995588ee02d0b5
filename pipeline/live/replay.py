"""``--replay SPEED``: a finished MCAP file handed out as if a logger were writing it.

:class:`PacedFile` stands in for :class:`~pipeline.live.growing.GrowingFile`:
it hands out the file's bytes record by record, each data record (a chunk, or
an un-chunked message) once the wall clock reaches the time of its newest
message divided by SPEED, counted from the first message. Records before the
first message (magic, header, schemas, channels) come at once, the summary
and footer right after the last data record. The pacing comes from one pass
over the record framing (a chunk's ``message_end_time``, a message's log
time); nothing is decompressed for it.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

from pipeline.errors import IngestError
from pipeline.live.mcap_follow import MAGIC

_CHUNK, _MESSAGE = 6, 5


def record_schedule(path: Path) -> list[tuple[int, int | None]]:
    """``(end offset, newest log time ns or None)`` of each record of a finished MCAP file."""
    out: list[tuple[int, int | None]] = []
    with open(path, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise IngestError(f"{path}: not an MCAP file (bad magic bytes)")
        pos = len(MAGIC)
        while True:
            head = fh.read(9)
            if len(head) < 9:
                break
            opcode, length = head[0], struct.unpack("<Q", head[1:])[0]
            t = None
            if opcode == _CHUNK:  # message_start_time, message_end_time lead the chunk
                t = struct.unpack("<QQ", fh.read(16))[1]
                fh.seek(length - 16, 1)
            elif opcode == _MESSAGE:  # channel id u16, sequence u32, log time u64
                t = struct.unpack("<HIQ", fh.read(14))[2]
                fh.seek(length - 14, 1)
            else:
                fh.seek(length, 1)
            pos += 9 + length
            out.append((pos, t))
    return out


class PacedFile:
    """A finished MCAP file whose bytes appear at ``speed`` x the pace of its log times."""

    def __init__(self, path: str | Path, speed: float) -> None:
        self.path = Path(path)
        self.speed = float(speed)
        self._schedule = record_schedule(self.path)
        times = [t for _, t in self._schedule if t is not None]
        self._t0 = min(times) if times else 0
        self._fh = open(self.path, "rb")  # noqa: SIM115 - held for the whole replay
        self._start = time.monotonic()
        self._k = 0  # records handed out
        self.offset = 0

    def close(self) -> None:
        self._fh.close()

    def read_new(self, limit: int = 64 << 20) -> bytes:
        """The bytes of the records now due (all records up to the next data record due later)."""
        now_ns = (time.monotonic() - self._start) * self.speed * 1e9
        end = self.offset
        while self._k < len(self._schedule):
            stop, t = self._schedule[self._k]
            if t is not None and t - self._t0 > now_ns:
                break
            end = stop
            self._k += 1
            if end - self.offset >= limit:
                break
        if end <= self.offset:
            return b""
        self._fh.seek(self.offset)
        data = self._fh.read(end - self.offset)
        self.offset = end
        return data
