"""pyarrow columns of a text table as numpy: samples in SI units, times in int64 ns.

Time units are inferred from the column, so an epoch-nanosecond column and a
seconds column are never mistaken for one another: a stated unit (in brackets
or a units row) wins; a name ending in ``_ns``/``_us``/``_ms``/``_s`` uses
that unit; otherwise the values are read by magnitude (median |t| above 1e16
is ns since the epoch, above 1e13 us, above 1e10 ms, else seconds; phone-app
exports such as Sensor Logger write epoch ns in ``time`` next to
``seconds_elapsed``).

A file without a time column is timed by its sample clock
(:func:`pipeline.io.resolve.regular_times`): the row index, or a sample-counter column, divided by
the declared rate, from t = 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from pipeline.errors import IngestError
from pipeline.io.resolve import NonFiniteTimeError, times_to_ns

SUFFIX_SCALE = {"_ns": 1, "_us": 1_000, "_ms": 1_000_000, "_s": 1_000_000_000}
_UNIT_SCALE = {
    "ns": 1,
    "us": 1_000,
    "µs": 1_000,
    "ms": 1_000_000,
    "s": 1_000_000_000,
    "sec": 1_000_000_000,
}
_NUMPY_TYPES = {"double": np.float64, "int64": np.int64, "float": np.float32, "int32": np.int32}


def time_scale_ns(name: str, sample: np.ndarray, unit: str | None = None) -> int:
    """Nanoseconds per unit of a time column: its stated unit, name suffix, else its magnitude."""
    if unit is not None and unit.lower() in _UNIT_SCALE:
        return _UNIT_SCALE[unit.lower()]
    low = name.lower()
    for suffix, scale in SUFFIX_SCALE.items():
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


def to_numpy(col: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """A numeric column as numpy, null cells NaN (an integer column with nulls becomes float64).

    Read from the column's buffers: pyarrow's own ``to_numpy`` imports pandas
    (about 0.5 s) the first time it converts a column with nulls or several
    chunks, which a CSV run would pay on every ``process``.
    """
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    dtype = _NUMPY_TYPES.get(str(arr.type))
    if dtype is None:  # another type (rare): pyarrow's conversion
        return arr.to_numpy(zero_copy_only=False)
    n = len(arr)
    data = np.frombuffer(arr.buffers()[1], dtype=dtype, count=n, offset=arr.offset * dtype().nbytes)
    if not arr.null_count:
        return data
    bits = np.frombuffer(arr.buffers()[0], dtype=np.uint8)
    valid = np.unpackbits(bits, bitorder="little", count=arr.offset + n)[arr.offset :]
    out = data.astype(np.float64)
    out[valid == 0] = np.nan
    return out


def valid_rows(col: pa.ChunkedArray) -> np.ndarray | None:
    """Where ``col`` holds a value (not a null cell), as booleans; None when every row does."""
    if not col.null_count:
        return None
    out = np.empty(len(col), dtype=bool)
    i = 0
    for chunk in col.chunks:
        n = len(chunk)
        if chunk.null_count:
            bits = np.frombuffer(chunk.buffers()[0], dtype=np.uint8)
            out[i : i + n] = np.unpackbits(bits, bitorder="little", count=chunk.offset + n)[
                chunk.offset :
            ].astype(bool)
        else:
            out[i : i + n] = True
        i += n
    return out


def to_si(col: pa.ChunkedArray, k: float) -> np.ndarray:
    """A channel column in SI units: ``values * k``, each chunk written straight into the result.

    One chunk and ``k == 1``: the column's own buffer, no copy.
    """
    if col.num_chunks == 1 and k == 1.0:
        return to_numpy(col.chunk(0))
    out = np.empty(len(col), dtype=np.float64)
    i = 0
    for chunk in col.chunks:
        arr = to_numpy(chunk)
        np.multiply(arr, k, out=out[i : i + arr.size], casting="unsafe")
        i += arr.size
    return out


def is_numeric(col: pa.ChunkedArray) -> bool:
    return pa.types.is_integer(col.type) or pa.types.is_floating(col.type)


def numeric_time(col: pa.ChunkedArray, f: Path, name: str) -> np.ndarray:
    """The first chunk's time column as numbers (its unit is judged on them), once per file."""
    if not is_numeric(col):
        raise IngestError(f"{f}: time column {name!r} is not numeric (type {col.type})")
    return np.concatenate([to_numpy(c) for c in col.chunks])


def to_ns(col: pa.ChunkedArray, scale: int, path: Path, name: str, t0_ns: int = 0) -> np.ndarray:
    """A time column in int64 ns (plus ``t0_ns``), converted chunk by chunk into one array."""
    if not is_numeric(col):
        # pyarrow infers the time column's type per text chunk: a later stretch of text or
        # empty cells reads as string or null
        raise IngestError(
            f"{path}: time column {name!r} has empty or non-numeric cells (a stretch of "
            f"{len(col)} rows read as {col.type})"
        )
    out = np.empty(len(col), dtype=np.int64)
    i = 0
    for chunk in col.chunks:
        arr = to_numpy(chunk)
        try:
            times_to_ns(arr, t0_ns, unit_ns=scale, out=out[i : i + arr.size])
        except NonFiniteTimeError:
            raise IngestError(
                f"{path}: time column {name!r} has empty or non-numeric cells"
            ) from None
        except ValueError as exc:
            raise IngestError(f"{path}: time column {name!r}: {exc}") from None
        i += arr.size
    return out


def counter_times(col: pa.ChunkedArray, rate_hz: float, path: Path, name: str) -> np.ndarray:
    """int64 ns of a sample-counter column: count / ``rate_hz`` (a skipped count is a gap)."""
    if not is_numeric(col):
        raise IngestError(
            f"{path}: counter column {name!r} ([input] counter_column) has empty or "
            f"non-numeric cells (a stretch of {len(col)} rows read as {col.type})"
        )
    counts = to_numpy(col)
    if counts.dtype.kind == "f" and not np.all(np.isfinite(counts)):
        raise IngestError(f"{path}: counter column {name!r} has empty or non-numeric cells")
    try:
        return times_to_ns(counts.astype(np.float64) / rate_hz)
    except ValueError as exc:
        raise IngestError(f"{path}: counter column {name!r}: {exc}") from None
