"""CSV and other text-table runs: one file, or a directory of files that together form one run.

The layout of each file is sniffed (:mod:`pipeline.io.text.layout`: comma,
semicolon, tab or space separated, ``#`` comment lines, a header or none,
units in brackets or a units row, decimal commas). A channel's column is its
``source`` or, when no column has that name, the channel's ``name`` (so one
config serves MCAP and CSV runs); a column name is unique across the
directory. Files are read in chunks by pyarrow (:mod:`pipeline.io.text.parse`).
Empty or NaN cells are kept as NaN (gaps).

Each file is timed by, in this order:

1. its time column: ``[input] time_column``, else the first of ``time_s``,
   ``time``, ``t``, ``timestamp``, ``timestamps`` (any case), its unit inferred
   (:func:`~pipeline.io.text.columns.time_scale_ns`);
2. ``[input] counter_column``: a sample counter, time = count / rate;
3. the row index / rate from t = 0;

where the rate is the channel's ``rate_hz``, else ``[input] rate_hz``
(recorded as declared, not measured). Where the file states a unit for a
channel (V, mV) its sensitivity applies (:func:`~pipeline.io.resolve.sensor_scale`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pyarrow as pa

from pipeline.config import ChannelConfig, Config
from pipeline.errors import IngestError
from pipeline.io.base import Block, RunSource, run_files
from pipeline.io.resolve import DEFAULT_TIME_NAMES, not_found, regular_times, sensor_scale
from pipeline.io.text import parse
from pipeline.io.text.columns import (
    SUFFIX_SCALE,
    counter_times,
    numeric_time,
    time_scale_ns,
    to_ns,
    to_numpy,
    to_si,
)
from pipeline.io.text.layout import CsvLayout, TextLayout, sniff

__all__ = [
    "DEFAULT_TIME_COLUMNS",
    "CsvLayout",
    "CsvRunSource",
    "sniff",
    "time_scale_ns",
    "to_numpy",
]

DEFAULT_TIME_COLUMNS = DEFAULT_TIME_NAMES


@dataclass(frozen=True)
class FileClock:
    """How one text file times its rows.

    ``kind`` is ``"column"`` (a time column), ``"counter"`` (a sample counter /
    rate) or ``"rate"`` (the row index / rate); ``column`` names the time or
    counter column; ``rates`` is each channel's rate, Hz (counter and rate only).
    """

    kind: str
    column: str | None
    rates: dict[str, float]


@dataclass(frozen=True)
class FilePlan:
    """One file of the run that holds channels: its layout, clock and {column: channel}."""

    path: Path
    layout: TextLayout
    clock: FileClock
    cols: dict[str, str]
    scales: dict[str, float]  # channel -> factor from the file's values to SI


def time_column(names: list[str], wanted: str | None) -> str | None:
    """The time column among ``names``: ``wanted`` when set and present, else the default search."""
    if wanted is not None:
        return wanted if wanted in names else None
    lower = {n.lower(): n for n in names}
    return next((lower[c] for c in DEFAULT_TIME_COLUMNS if c in lower), None)


def file_clock(path: Path, lay: TextLayout, cfg: Config, chans: list[ChannelConfig]) -> FileClock:
    """The clock of a file holding ``chans`` (see the module docstring), or exit 2 saying what is missing."""
    inp = cfg.input
    if inp.time_column is not None and inp.time_column not in lay.names:
        raise IngestError(
            f"{path}: time column {inp.time_column!r} ([input] time_column) not in header"
        )
    if inp.counter_column is None:
        tcol = time_column(lay.names, inp.time_column)
        if tcol is not None:
            return FileClock("column", tcol, {})
    elif inp.counter_column not in lay.names:
        raise IngestError(
            f"{path}: counter column {inp.counter_column!r} ([input] counter_column) not in "
            f"the file's columns ({', '.join(n for n in lay.names if n)})"
        )
    rates = {c.name: c.rate_hz or inp.rate_hz for c in chans}
    missing = [n for n, r in rates.items() if r is None]
    if missing:
        what = (
            f"a counter column {inp.counter_column!r} needs a rate"
            if inp.counter_column
            else f"no time column (looked for {', '.join(DEFAULT_TIME_COLUMNS)})"
        )
        raise IngestError(
            f"{path}: {what} for channel {missing[0]!r}: set [input] rate_hz (or the channel's "
            "rate_hz)" + ("" if inp.counter_column else ", [input] time_column or counter_column")
        )
    kind = "counter" if inp.counter_column else "rate"
    return FileClock(kind, inp.counter_column, {n: float(r) for n, r in rates.items()})


class CsvRunSource(RunSource):
    """A run in one CSV (or other text-table) file or a directory of CSV files."""

    kind = "csv"
    hashes_on_read = True  # every file is read in order through open_input

    def __init__(self, path: Path, cfg: Config, *, as_written: bool = False) -> None:
        """``as_written``: values as the file holds them, units unchecked (``inspect``)."""
        super().__init__(path, cfg)
        self._as_written = as_written
        files = run_files(path)
        if not files:
            raise IngestError(f"{path}: directory has no .csv files")
        self._plan = self._plan_files(files)

    def open_input(self, path: Path) -> BinaryIO:
        """``path`` for reading, hashed on a worker thread while pyarrow parses (no second read)."""
        return self.hashes.open(path, background=True)

    def _plan_files(self, files: list[Path]) -> list[FilePlan]:
        """A :class:`FilePlan` per file that holds channels."""
        layouts = [(f, sniff(f, self.cfg.input)) for f in files]
        present = {n for _, lay in layouts for n in lay.names if n}
        # a channel's column is its source, else its name (one config for MCAP and CSV runs)
        wanted = {(c.source if c.source in present else c.name): c for c in self.cfg.channels}
        owner: dict[str, Path] = {}
        plan = []
        for f, lay in layouts:
            cols = {n: wanted[n] for n in lay.names if n in wanted}
            for n in cols:
                if n in owner:
                    raise IngestError(
                        f"{f}: column {n!r} also in {owner[n].name}: a channel's column must be "
                        "unique across the run directory"
                    )
                owner[n] = f
            if cols:
                clock = file_clock(f, lay, self.cfg, list(cols.values()))
                scales = {
                    c.name: 1.0
                    if self._as_written
                    else sensor_scale(f, c, lay.units.get(n), self.notes, strict=False)
                    for n, c in cols.items()
                }
                if clock.kind != "column":
                    self._note_clock(clock)
                named = {n: c.name for n, c in cols.items()}
                plan.append(FilePlan(f, lay, clock, named, scales))
        for c in self.cfg.channels:
            if c.source not in owner and c.name not in owner:
                raise not_found(self.path, c, "column", c.source, present)
        return plan

    def _note_clock(self, clock: FileClock) -> None:
        for name, rate in clock.rates.items():
            by = (
                f"counter column {clock.column!r} / rate"
                if clock.kind == "counter"
                else ("row index / rate from t = 0")
            )
            key = "rate_hz" if self.cfg.channel(name).rate_hz else "[input] rate_hz"
            self.notes.channel(
                name,
                f"rate {rate:g} Hz declared in the config ({key}), not measured: times are {by}",
            )

    def blocks(self) -> Iterator[Block]:
        for fp in self._plan:
            yield from self._file_blocks(fp)

    def _file_blocks(self, fp: FilePlan) -> Iterator[Block]:
        times = [fp.clock.column] if fp.clock.column else []
        options = parse.arrow_options(fp.layout, times, [*fp.cols])
        try:
            with self.open_input(fp.path) as fh:
                yield from self._parse_chunks(fh, fp, options)
        except pa.ArrowInvalid as exc:
            raise IngestError(f"{fp.path}: {parse.arrow_message(exc)}") from None

    def _parse_chunks(self, fh: BinaryIO, fp: FilePlan, options) -> Iterator[Block]:
        lay, clock, f = fp.layout, fp.clock, fp.path
        times = [clock.column] if clock.column else []
        scale, row = None, 0
        for offset, chunk in parse.text_chunks(fh, lay.skip_lines):
            try:
                table = parse.parse_chunk(chunk, lay, options)
            except pa.ArrowInvalid as exc:
                where = parse.bad_line(f, lay, chunk, offset, [*times, *fp.cols])
                raise IngestError(f"{f}: {where or parse.arrow_message(exc)}") from None
            if table.num_rows == 0:
                continue
            if clock.kind == "column":
                tcol = table.column(clock.column)
                if scale is None:
                    t_raw = numeric_time(tcol, f, clock.column)
                    scale = time_scale_ns(clock.column, t_raw, lay.units.get(clock.column))
                    _check_time_unit(self.cfg, f, clock.column, t_raw, scale, lay, fp.cols)
                t_ns = to_ns(tcol, scale, f, clock.column)
            for col, ch in fp.cols.items():
                vals = to_si(table.column(col), fp.scales[ch])
                if clock.kind == "column":
                    yield Block(ch, t_ns, vals, time_name=clock.column, origin=f.name)
                    continue
                rate = clock.rates[ch]
                if clock.kind == "counter":
                    t = counter_times(table.column(clock.column), rate, f, clock.column)
                else:
                    t = regular_times(0, rate, row, row + table.num_rows)
                yield Block(ch, t, vals, rate_hz=rate, time_name=clock.column, origin=f.name)
            row += table.num_rows


def _check_time_unit(
    cfg: Config,
    f: Path,
    tcol: str,
    t: np.ndarray,
    scale: int,
    lay: TextLayout,
    cols: dict[str, str],
) -> None:
    """Refuse a guessed time unit that makes an accelerometer slower than 5 Hz.

    Loggers that count milliseconds from power-on write small numbers that look
    like seconds; read as seconds, a 500 Hz accelerometer would be a 0.5 Hz one.
    Rather than guess, ask for the unit.
    """
    stated = lay.units.get(tcol) is not None or tcol.lower().endswith(tuple(SUFFIX_SCALE))
    accel = [c for c in cfg.channels if c.name in cols.values() and c.direction is not None]
    if stated or scale != 1_000_000_000 or not accel or t.size < 3:
        return
    dt = np.diff(t[: min(t.size, 2000)].astype(np.float64))
    step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 0.0
    if step >= 0.2:
        raise IngestError(
            f"{f}: time column {tcol!r} read as seconds would sample acceleration channel "
            f"{accel[0].name!r} at {1 / step:.3g} Hz; if it counts milliseconds, state its "
            f"unit in the header ('{tcol} (ms)', or ms in a units row), or rename the column "
            f"'{tcol}_ms' and set [input] time_column = '{tcol}_ms'"
        )
