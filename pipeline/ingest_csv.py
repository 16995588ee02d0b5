"""CSV runs: one file, or a directory of files that together form one run.

Each file has its own time column: ``[input] time_column`` when set, else the
first of ``time_s``, ``time``, ``t``, ``timestamp`` (case-insensitive). A
channel's column is its ``source`` or, when no column has that name, the
channel's ``name`` (so one config serves MCAP and CSV runs); a column name is
unique across the directory. Files are
read in blocks with pyarrow's streaming CSV reader; comma or semicolon
separators are detected from the header line; empty or NaN cells are kept
as NaN (gaps).

Time units are inferred from the column, so an epoch-nanosecond column and
a seconds column are never mistaken for one another: a column whose name
ends in ``_ns``/``_us``/``_ms``/``_s`` uses that unit; otherwise integer or
float values are read by magnitude (median |t| above 1e16 is ns since the
epoch, above 1e13 us, above 1e10 ms, else seconds; phone-app exports such as
Sensor Logger write epoch ns in ``time`` next to ``seconds_elapsed``).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .config import Config
from .errors import IngestError
from .ingest import Block, RunSource

DEFAULT_TIME_COLUMNS = ("time_s", "time", "t", "timestamp")
BLOCK_BYTES = 8 << 20  # pyarrow CSV block size
_SUFFIX_SCALE = {"_ns": 1, "_us": 1_000, "_ms": 1_000_000, "_s": 1_000_000_000}


def _sniff(path: Path) -> tuple[str, list[str]]:
    """(delimiter, header names) of a text CSV; errors for binary or empty files."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError as exc:
        raise IngestError(f"{path}: cannot open: {exc.strerror}") from None
    if not head.strip():
        raise IngestError(f"{path}: empty CSV file")
    if b"\x00" in head:
        raise IngestError(f"{path}: not a text CSV file (binary content)")
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        try:
            text = head[:-4].decode("utf-8-sig")  # a multi-byte char cut at the read boundary
        except UnicodeDecodeError:
            raise IngestError(f"{path}: not a text CSV file (not UTF-8)") from None
    first = text.splitlines()[0]
    delim = ";" if first.count(";") > first.count(",") else ","
    names = [n.strip().strip('"').strip() for n in first.split(delim)]
    if len(names) < 2:
        raise IngestError(f"{path}: no columns found in the header line {first[:60]!r}")
    return delim, names


def _time_column(path: Path, names: list[str], wanted: str | None) -> str:
    if wanted is not None:
        if wanted not in names:
            raise IngestError(f"{path}: time column {wanted!r} ([input] time_column) not in header")
        return wanted
    lower = {n.lower(): n for n in names}
    for cand in DEFAULT_TIME_COLUMNS:
        if cand in lower:
            return lower[cand]
    raise IngestError(
        f"{path}: no time column (looked for {', '.join(DEFAULT_TIME_COLUMNS)}; "
        "set [input] time_column)"
    )


def time_scale_ns(name: str, sample: np.ndarray) -> int:
    """Nanoseconds per unit of a time column, from its name suffix or its magnitude."""
    low = name.lower()
    for suffix, scale in _SUFFIX_SCALE.items():
        if low.endswith(suffix):
            return scale
    finite = sample[np.isfinite(sample)] if sample.dtype.kind == "f" else sample
    mag = float(np.median(np.abs(finite))) if finite.size else 0.0
    if mag > 1e16:
        return 1
    if mag > 1e13:
        return 1_000
    if mag > 1e10:
        return 1_000_000
    return 1_000_000_000


def _to_ns(col: pa.ChunkedArray | pa.Array, scale: int, path: Path, name: str) -> np.ndarray:
    arr = col.to_numpy(zero_copy_only=False) if hasattr(col, "to_numpy") else np.asarray(col)
    if arr.dtype.kind in "iu":
        return arr.astype(np.int64) * scale
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise IngestError(f"{path}: time column {name!r} has empty or non-numeric cells")
    return np.rint(arr * scale).astype(np.int64)


class CsvRunSource(RunSource):
    """A run in one CSV file or a directory of CSV files."""

    kind = "csv"

    def __init__(self, path: Path, cfg: Config) -> None:
        super().__init__(path, cfg)
        files = sorted(path.glob("*.csv")) if path.is_dir() else [path]
        if not files:
            raise IngestError(f"{path}: directory has no .csv files")
        self._plan = self._plan_files(files)

    def _plan_files(self, files: list[Path]) -> list[tuple[Path, str, str, dict[str, str]]]:
        """(file, delimiter, time column, {column: channel}) per file that holds channels."""
        headers = [(f, *_sniff(f)) for f in files]
        present = {n for _, _, names in headers for n in names}
        # a channel's column is its source, else its name (one config for MCAP and CSV runs)
        wanted = {(c.source if c.source in present else c.name): c.name for c in self.cfg.channels}
        owner: dict[str, Path] = {}
        plan = []
        for f, delim, names in headers:
            cols = {n: wanted[n] for n in names if n in wanted}
            for n in cols:
                if n in owner:
                    raise IngestError(
                        f"{f}: column {n!r} also in {owner[n].name}: a channel's column must be "
                        "unique across the run directory"
                    )
                owner[n] = f
            if cols:
                plan.append((f, delim, _time_column(f, names, self.cfg.input.time_column), cols))
        for c in self.cfg.channels:
            if c.source not in owner and c.name not in owner:
                raise IngestError(f"{self.path}: channel {c.name!r}: column {c.source!r} not found")
        return plan

    def blocks(self) -> Iterator[Block]:
        for f, delim, tcol, cols in self._plan:
            yield from self._file_blocks(f, delim, tcol, cols)

    def _file_blocks(self, f: Path, delim: str, tcol: str, cols: dict[str, str]) -> Iterator[Block]:
        factors = {c.name: c.to_si for c in self.cfg.channels}
        types = {c: pa.float64() for c in cols}
        read = pacsv.ReadOptions(block_size=BLOCK_BYTES)
        parse = pacsv.ParseOptions(delimiter=delim)
        conv = pacsv.ConvertOptions(
            include_columns=[tcol, *cols],
            column_types=types,
            strings_can_be_null=True,
        )
        scale = None
        try:
            reader = pacsv.open_csv(f, read_options=read, parse_options=parse, convert_options=conv)
            for batch in reader:
                if batch.num_rows == 0:
                    continue
                tcol_arr = batch.column(tcol)
                if scale is None:
                    scale = time_scale_ns(tcol, _numeric_time(tcol_arr, f, tcol))
                t_ns = _to_ns(tcol_arr, scale, f, tcol)
                for col, ch in cols.items():
                    vals = batch.column(col).to_numpy(zero_copy_only=False)
                    k = factors[ch]
                    yield Block(ch, t_ns, vals * k if k != 1.0 else vals)
        except pa.ArrowInvalid as exc:
            raise IngestError(f"{f}: {_arrow_msg(exc)}") from None


def _numeric_time(col: pa.Array, f: Path, name: str) -> np.ndarray:
    if not (pa.types.is_integer(col.type) or pa.types.is_floating(col.type)):
        raise IngestError(f"{f}: time column {name!r} is not numeric (type {col.type})")
    return col.to_numpy(zero_copy_only=False)


def _arrow_msg(exc: Exception) -> str:
    msg = " ".join(str(exc).split())
    return msg.replace("CSV conversion error to double", "non-numeric cell")
