"""A file that a logger is still appending to: new bytes, and whether it was cut or replaced.

A watched file may only grow. Two things end a watch with exit 2 and one line
naming the file: the path now names another file (a new inode: the logger
restarted, or the file was copied over), or the file got shorter than what
has already been read (it was truncated). Both leave what was read so far
meaningless for the new content, so the watcher refuses rather than guesses.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.errors import IngestError


class GrowingFile:
    """An open file read forward as it grows.

    Parameters
    ----------
    path : path
        The file being written.

    Raises
    ------
    IngestError
        The file cannot be opened.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 - held for the whole watch
        except OSError as exc:
            raise IngestError(f"{self.path}: cannot open: {exc.strerror}") from None
        st = os.fstat(self._fh.fileno())
        self._identity = (st.st_dev, st.st_ino)
        self.offset = 0  # bytes handed out so far

    def close(self) -> None:
        self._fh.close()

    def size(self) -> int:
        """The file's size now, bytes, after checking it was neither replaced nor truncated.

        Raises
        ------
        IngestError
            The path was removed or now names another file, or the file is
            shorter than what has been read.
        """
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            raise IngestError(f"{self.path}: removed while being watched") from None
        if (st.st_dev, st.st_ino) != self._identity:
            raise IngestError(
                f"{self.path}: replaced while being watched (the path now names a new file); "
                "watch the new file from its start"
            )
        size = os.fstat(self._fh.fileno()).st_size
        if size < self.offset:
            raise IngestError(
                f"{self.path}: truncated while being watched ({size} bytes, "
                f"{self.offset} already read)"
            )
        return size

    def read_new(self, limit: int = 64 << 20) -> bytes:
        """The bytes appended since the last call (at most ``limit``), possibly none."""
        size = self.size()
        if size <= self.offset:
            return b""
        self._fh.seek(self.offset)
        data = self._fh.read(min(size - self.offset, limit))
        self.offset += len(data)
        return data
