"""Ingest: a run on disk to a stream of per-channel blocks in SI units.

A RUN is one ``.mcap`` file, one ``.csv`` file, or a directory of CSV files
that together form one run. :func:`open_run` returns a :class:`RunSource`
whose :meth:`~RunSource.blocks` yields :class:`Block` objects (a channel's
next timestamps and samples) so later stages can stream: the whole file is
never concatenated. Units are converted to SI here (g = 9.80665 m/s^2, km/h,
km) using each channel's configured unit.

The readers live in :mod:`pipeline.ingest_mcap` and :mod:`pipeline.ingest_csv`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import Config
from .errors import IngestError


@dataclass(frozen=True)
class Block:
    """The next samples of one channel.

    Parameters
    ----------
    channel : str
        Channel name (from the config).
    t_ns : numpy.ndarray
        int64 sample times, ns, on the file's own clock (epoch or logger time).
    values : numpy.ndarray
        float64 samples in SI units; NaN where the file had an empty or NaN cell.
    rate_hz : float or None
        The nominal rate when the file states it (MCAP batches' ``rate_hz``).
    """

    channel: str
    t_ns: np.ndarray
    values: np.ndarray
    rate_hz: float | None = None


@dataclass
class SourceNotes:
    """What a reader noticed about the file as a whole (filled while streaming)."""

    issues: list[str] = field(default_factory=list)
    channel_issues: dict[str, list[str]] = field(default_factory=dict)
    truncated: bool = False

    def channel(self, name: str, issue: str) -> None:
        lst = self.channel_issues.setdefault(name, [])
        if issue not in lst:
            lst.append(issue)


class RunSource:
    """A run on disk, read block by block. Subclasses implement :meth:`blocks`."""

    kind = "run"

    def __init__(self, path: Path, cfg: Config) -> None:
        self.path = path
        self.cfg = cfg
        self.notes = SourceNotes()

    @property
    def name(self) -> str:
        """The run's name: ``[run] name`` when set, else the file stem or directory name."""
        return self.cfg.run_name or (self.path.stem if self.path.is_file() else self.path.name)

    def blocks(self) -> Iterator[Block]:  # pragma: no cover - abstract
        raise NotImplementedError


def run_name(path: str | Path) -> str:
    """Run name from its path: the file stem or the directory name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def open_run(path: str | Path, cfg: Config) -> RunSource:
    """Open a run for block-by-block reading.

    Raises
    ------
    IngestError
        The path does not exist, is of an unknown kind, or the config has no
        ``[[channels]]``.
    """
    from .ingest_csv import CsvRunSource
    from .ingest_mcap import McapRunSource

    p = Path(path)
    if not cfg.channels:
        raise IngestError(f"{p}: the config has no [[channels]] to read")
    if not p.exists():
        raise IngestError(f"{p}: no such file or directory")
    if p.is_dir():
        return CsvRunSource(p, cfg)
    suffix = p.suffix.lower()
    if suffix == ".mcap":
        return McapRunSource(p, cfg)
    if suffix in (".csv", ".txt"):
        return CsvRunSource(p, cfg)
    raise IngestError(f"{p}: unknown run kind {suffix!r} (expected .mcap, .csv or a CSV directory)")
