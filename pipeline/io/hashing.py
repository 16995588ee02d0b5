"""Content hashes of a run's input files from the bytes ingest reads.

``run.json`` records ``input_hash``, a SHA-256 of the run's files. Reading
every file a second time only to hash it costs as much as a cheap ingest, so
the readers open their files through :class:`HashingFile`: each byte a reader
reads in file order is hashed on the way, a short skip (an MCAP message index
the reader steps over) is hashed from the file without moving the reader,
and whatever the reader never read in order (a footer read first, a long
skipped stretch) is hashed by :meth:`HashingFile.sha256` at the end. The
digest is therefore always the SHA-256 of the whole file, whatever order
the library reads in; only the bytes it did not read in order are read twice.

Where a library opens a file by its path, memory-maps it or seeks all over it
(asammdf, npTDMS, h5py, scipy.io), a sequential hash on the way is
impossible; :class:`RunHashes` then hashes the file on a background thread
while ingest runs (hashlib and file reads release the GIL), so it costs a
second read of the file but not the wall time of one on a machine with a
free core.

A reader that parses what it reads on other cores (the CSV reader: pyarrow's
threads) opens with ``background=True``: the bytes read are then copied (a
memcpy, a few ms per 100 MB) and hashed on a worker thread while the parse
runs, at most :data:`QUEUE_BYTES` of them waiting, so memory stays bounded.
"""

from __future__ import annotations

import hashlib
import io
import queue
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: a skipped stretch up to this long is hashed at once (longer ones at the end)
FILL_BYTES = 4 << 20
_CHUNK = 1 << 20
#: bytes read but not yet hashed, at most, with ``background=True`` (in pieces of _CHUNK)
QUEUE_BYTES = 32 << 20


def file_sha256(path: Path, start: int = 0, h: Any = None) -> str:
    """The SHA-256 (hex) of ``path``'s bytes from ``start`` on, continuing ``h`` when given."""
    h = h if h is not None else hashlib.sha256()
    with open(path, "rb", buffering=0) as fh:
        fh.seek(start)
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


class HashingFile(io.RawIOBase):
    """A read-only binary file whose in-order bytes are hashed as they are read.

    Parameters
    ----------
    path : pathlib.Path
        The file. Unbuffered; :meth:`RunHashes.open` wraps it in an
        :class:`io.BufferedReader` for readers that read in small pieces.
    background : bool
        Hash on a worker thread (copies of the bytes read, in file order)
        instead of in the reading thread.
    """

    def __init__(self, path: Path, background: bool = False) -> None:
        super().__init__()
        self.path = Path(path)
        self._f = open(self.path, "rb", buffering=0)  # noqa: SIM115 - closed by close()
        self._hashed = 0  # the bytes [0, _hashed) are in _h (or queued for it)
        self._h = hashlib.sha256()
        self._queue: queue.Queue | None = None
        self._worker: threading.Thread | None = None
        if background:
            self._queue = queue.Queue(maxsize=max(1, QUEUE_BYTES // _CHUNK))

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._f.fileno()

    def tell(self) -> int:
        return self._f.tell()

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._f.seek(offset, whence)

    def readinto(self, buffer) -> int:  # type: ignore[override]
        start = self._f.tell()
        n = self._f.readinto(buffer)
        if n:
            with memoryview(buffer) as view:
                self._take(start, view.cast("B")[:n])
        return n or 0

    def _take(self, start: int, data: memoryview) -> None:
        """Hash ``data`` (the bytes at ``start``) where it continues the hashed prefix."""
        if self._hashed < start <= self._hashed + FILL_BYTES:
            self._hash_to(start)  # a short skip: hash it now, from the file
        if start <= self._hashed < start + len(data):
            self._update(data[self._hashed - start :], owned=False)
            self._hashed = start + len(data)

    def _update(self, data: bytes | memoryview, owned: bool) -> None:
        """Add ``data`` to the hash, now or (``background``) on the worker thread.

        A queued piece is a copy unless ``owned`` (a buffer nobody else writes):
        the caller may reuse its buffer as soon as the read returns.
        """
        if self._queue is None:
            self._h.update(data)
            return
        if self._worker is None:
            self._worker = threading.Thread(target=self._hash_queue, daemon=True)
            self._worker.start()
        for i in range(0, len(data), _CHUNK):
            piece = data[i : i + _CHUNK]
            self._queue.put(piece if owned else bytes(piece))

    def _hash_queue(self) -> None:
        """The worker: hash the queued pieces in order until ``None`` (hashlib frees the GIL)."""
        assert self._queue is not None
        while (piece := self._queue.get()) is not None:
            self._h.update(piece)

    def _drain(self) -> None:
        """Wait until every queued piece is in the hash."""
        if self._worker is not None:
            assert self._queue is not None
            self._queue.put(None)
            self._worker.join()
            self._worker = None

    def _hash_to(self, end: int | None) -> None:
        """Hash the file from the hashed prefix to ``end`` (None: to the end); position kept."""
        pos = self._f.tell()
        self._f.seek(self._hashed)
        while end is None or self._hashed < end:
            want = _CHUNK if end is None else min(_CHUNK, end - self._hashed)
            chunk = self._f.read(want)
            if not chunk:
                break
            self._update(chunk, owned=True)
            self._hashed += len(chunk)
        self._f.seek(pos)

    @property
    def hashed_bytes(self) -> int:
        """How many leading bytes are hashed so far."""
        return self._hashed

    def sha256(self) -> str:
        """The SHA-256 (hex) of the whole file: the bytes not yet hashed are read now."""
        if self.closed:
            return file_sha256(self.path, self._hashed, self._h.copy())
        self._hash_to(None)
        self._drain()
        return self._h.hexdigest()

    def close(self) -> None:
        if not self.closed:
            self._drain()
            self._f.close()
        super().close()


class RunHashes:
    """The content hashes of one run's files, gathered while its reader reads them.

    A reader opens its files through :meth:`open` (hashed on the way) or names
    the files its library opens by itself with :meth:`in_background`.
    """

    def __init__(self) -> None:
        self._opened: dict[Path, list[HashingFile]] = {}
        self._threads: dict[Path, tuple[threading.Thread, list[str]]] = {}

    def open(
        self, path: Path, buffer_size: int = 1 << 16, background: bool = False
    ) -> io.BufferedReader:
        """``path`` opened for reading (buffered), its in-order bytes hashed on the way.

        ``background``: hashed on a worker thread (see :class:`HashingFile`).
        """
        raw = HashingFile(path, background)
        self._opened.setdefault(raw.path, []).append(raw)
        return io.BufferedReader(raw, buffer_size=buffer_size)

    def in_background(self, paths: Sequence[Path]) -> None:
        """Start hashing ``paths`` (files a library reads by itself) on background threads."""
        for p in map(Path, paths):
            if p in self._threads:
                continue
            out: list[str] = []
            t = threading.Thread(target=lambda p=p, out=out: out.append(file_sha256(p)))
            t.daemon = True
            t.start()
            self._threads[p] = (t, out)

    def sha256(self, path: Path) -> str:
        """The SHA-256 (hex) of ``path``: from the reads or the thread, else read now."""
        path = Path(path)
        if path in self._threads:
            t, out = self._threads[path]
            t.join()
            if out:  # a thread that failed (file gone) leaves it to the read below
                return out[0]
        handles = self._opened.get(path, [])
        if not handles:
            return file_sha256(path)
        return max(handles, key=lambda f: f.hashed_bytes).sha256()

    def close(self) -> None:
        """Close the hashing handles (their digests stay available)."""
        for handles in self._opened.values():
            for f in handles:
                f.close()
