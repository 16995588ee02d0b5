"""Which reader opens a run: a table from suffix (or directory) to reader class.

A RUN is one ``.mcap`` file, one ``.csv`` (or ``.txt``) text table, a
directory of CSV files that together form one run, one LabVIEW measurement
file (``.lvm``), one ASAM MDF file (``.mf4``, ``.mdf``), one NI TDMS file
(``.tdms``) or one MATLAB file (``.mat``, v5 or v7.3). A new format adds a row to :data:`READERS` and a
sub-package beside :mod:`pipeline.io.mcap` and :mod:`pipeline.io.csv`; the
readers are imported only when a run of their kind is opened.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

from pipeline.config import Config
from pipeline.errors import IngestError
from pipeline.io.base import RunSource

#: file suffix (lower case) -> (module, class) of its reader
READERS: dict[str, tuple[str, str]] = {
    ".mcap": ("pipeline.io.mcap.reader", "McapRunSource"),
    ".csv": ("pipeline.io.csv.reader", "CsvRunSource"),
    ".txt": ("pipeline.io.csv.reader", "CsvRunSource"),
    ".mf4": ("pipeline.io.mdf.reader", "MdfRunSource"),
    ".mdf": ("pipeline.io.mdf.reader", "MdfRunSource"),
    ".tdms": ("pipeline.io.tdms.reader", "TdmsRunSource"),
    ".mat": ("pipeline.io.mat.reader", "MatRunSource"),
    ".lvm": ("pipeline.io.lvm.reader", "open_lvm"),
}
#: the reader of a directory (a CSV-directory run)
DIRECTORY_READER = ("pipeline.io.csv.reader", "CsvRunSource")


def run_name(path: str | Path) -> str:
    """Run name from its path: the file stem or the directory name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def refuse_special(path: Path) -> None:
    """Refuse a run path that is neither a regular file nor a directory (a named pipe, a device).

    Reading a named pipe blocks until something writes to it, for ever in a
    batch call, so ``process`` and ``inspect`` refuse it before opening it.

    Raises
    ------
    IngestError
        ``path`` exists and is a named pipe, socket or device.
    """
    import stat

    mode = path.stat().st_mode
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return
    what = "a named pipe" if stat.S_ISFIFO(mode) else "a socket or device"
    raise IngestError(
        f"{path}: not a regular file or directory ({what}); a run is a file or a folder"
    )


def _reader_entry(p: Path) -> tuple[str, str] | None:
    """``(module, class)`` of the reader of ``p`` (:data:`READERS`); None for an unknown kind."""
    return DIRECTORY_READER if p.is_dir() else READERS.get(p.suffix.lower())


def reader_module(path: str | Path) -> str | None:
    """The module of the reader that opens ``path`` (:data:`READERS`); None for an unknown kind."""
    entry = _reader_entry(Path(path))
    return entry[0] if entry is not None else None


def _reader(module: str, cls: str) -> Callable[[Path, Config], RunSource]:
    return getattr(importlib.import_module(module), cls)


def open_run(path: str | Path, cfg: Config) -> RunSource:
    """Open a run for block-by-block reading.

    Raises
    ------
    IngestError
        The path does not exist, is no regular file or directory
        (:func:`refuse_special`), is of an unknown kind, or the config has no
        ``[[channels]]``.
    """
    p = Path(path)
    if not cfg.channels:
        raise IngestError(f"{p}: the config has no [[channels]] to read")
    if not p.exists():
        raise IngestError(f"{p}: no such file or directory")
    refuse_special(p)
    entry = _reader_entry(p)
    if entry is not None:
        return _reader(*entry)(p, cfg)
    raise IngestError(
        f"{p}: unknown run kind {p.suffix.lower()!r} (expected .mcap, .csv, .txt, .lvm, .mf4, .mdf, .tdms, .mat or a CSV directory)"
    )
