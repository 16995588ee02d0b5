"""The contract's output tables: their schemas, building and atomic writing.

Every table has a fixed pyarrow schema, so an empty run gives an empty table
with the same columns. Tables are written to a temporary file in the target
directory and renamed into place, so a crash never leaves a partial table that
looks complete.
"""

from __future__ import annotations

import contextlib
import operator
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.atomic import (  # noqa: F401  (re-exported: the writers import them from here)
    KILL_ENV,
    atomic_target,
    rename_atomic,
    rename_count,
    temp_path_beside,
    write_bytes_atomic,
    write_error,
    write_json_atomic,
)

if TYPE_CHECKING:
    import pyarrow as pa

#: a table's columns, ``((name, type), ...)``, type one of :data:`SQL_TYPES`' keys
ColumnSpec = tuple[tuple[str, str], ...]
#: each column type and its DuckDB name (the schemas are plain data, so that
#: reading the results, as ``railvib query`` does, needs no pyarrow import)
SQL_TYPES = {
    "string": "VARCHAR",
    "int64": "BIGINT",
    "float64": "DOUBLE",
    "bool": "BOOLEAN",
    "timestamp_utc": "TIMESTAMP WITH TIME ZONE",
}

#: a run folder's manifest (``process`` writes it last; its presence marks a complete run)
MANIFEST = "run.json"
#: a run folder's identified parameters
FIT_JSON = "fit.json"
#: ``railvib tune``'s output (in a run folder for one run)
TUNE_JSON = "tune.json"

COLUMNS: dict[str, ColumnSpec] = {
    "events": (
        ("run", "string"),
        ("event", "int64"),
        ("bogie", "int64"),
        ("channel", "string"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("duration_s", "float64"),
        ("frequency_hz", "float64"),
        ("peak_ms2", "float64"),
        ("rms_ms2", "float64"),
        ("n_cycles", "int64"),
        ("criterion", "string"),
        ("speed_kmh", "float64"),
        ("position_km", "float64"),
        ("equivalent_conicity", "float64"),
        ("kinematic_wavelength_m", "float64"),
        ("role", "string"),
        ("band_low_hz", "float64"),
        ("band_high_hz", "float64"),
        ("f0_hz", "float64"),
        ("band_clipped", "bool"),
        ("non_standard", "bool"),
        ("unreliable", "string"),
        # where on the line (pipeline/analysis/line.py)
        ("position_km_end", "float64"),
        ("travel_direction", "string"),
        ("latitude_deg", "float64"),
        ("longitude_deg", "float64"),
    ),
    "coupling": (
        ("run", "string"),
        ("event", "int64"),
        ("equipment", "string"),
        ("direction", "string"),
        ("label", "string"),
        ("frequency_hz", "float64"),
        ("cb_amplitude_ms2", "float64"),
        ("equipment_amplitude_ms2", "float64"),
        ("ratio", "float64"),
        ("phase_deg", "float64"),
        ("coherence", "float64"),
        ("unreliable", "string"),
    ),
    "peaks": (
        ("run", "string"),
        ("event", "int64"),
        ("channel", "string"),
        ("rank", "int64"),
        ("frequency_hz", "float64"),
        ("amplitude_ms2", "float64"),
        ("label", "string"),
    ),
    "quality": (
        ("run", "string"),
        ("channel", "string"),
        ("rate_hz", "float64"),
        ("n_samples", "int64"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("gap_count", "int64"),
        ("gap_total_s", "float64"),
        ("nan_count", "int64"),
        ("clipped_fraction", "float64"),
        ("issues", "string"),
    ),
    "comfort": (
        ("run", "string"),
        ("channel", "string"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("sperling_wz", "float64"),
        ("nmv", "float64"),
        ("weighting", "string"),
        ("a_w_rms_ms2", "float64"),
        ("a_w95_ms2", "float64"),
        ("mtvv_ms2", "float64"),
        ("vdv_ms175", "float64"),
        ("crest_factor", "float64"),
        ("band_limited", "bool"),
        ("upper_band_hz", "float64"),
        # extensions (docs/outputs.md)
        ("short_block", "bool"),
        ("nvd", "float64"),
        ("nva", "float64"),
        ("note", "string"),
        ("vdv_ratio", "float64"),
        ("a_v_standing_ms2", "float64"),
        ("a_v_seated_ms2", "float64"),
        ("p_ct_standing_pct", "float64"),
        ("p_ct_seated_pct", "float64"),
        ("p_de_standing_pct", "float64"),
        ("p_de_seated_pct", "float64"),
    ),
    "comfort_cc": (
        ("run", "string"),
        ("channel", "string"),
        ("t_s", "float64"),
        ("cc_ms2", "float64"),
    ),
    "carbody_en14363": (
        ("run", "string"),
        ("channel", "string"),
        ("direction", "string"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("rms_ms2", "float64"),
        ("p0_15_ms2", "float64"),
        ("p99_85_ms2", "float64"),
        ("short_block", "bool"),
        ("band_limited", "bool"),
        ("upper_band_hz", "float64"),
        ("section", "int64"),
        ("speed_kmh", "float64"),
        ("max_ms2", "float64"),
        ("max_limit_ms2", "float64"),
        ("max_margin_ms2", "float64"),
        ("rms_limit_ms2", "float64"),
        ("rms_margin_ms2", "float64"),
    ),
    "track": (
        ("run", "string"),
        ("t_s", "float64"),
        ("position_km", "float64"),
        ("speed_kmh", "float64"),
        ("latitude_deg", "float64"),
        ("longitude_deg", "float64"),
        ("travel_direction", "string"),
        ("position_source", "string"),
        ("line_problem", "string"),
    ),
}

TABLE_NAMES = tuple(COLUMNS)

#: the campaign's own tables (``DIR/<name>.parquet`` only, built from the run tables)
CAMPAIGN_COLUMNS: dict[str, ColumnSpec] = {
    "hotspots": (
        ("hotspot", "int64"),
        ("km_from", "float64"),
        ("km_to", "float64"),
        ("passes", "int64"),
        ("hunting_passes", "int64"),
        ("recurrence", "float64"),
        ("frequency_hz_median", "float64"),
        ("conicity_median", "float64"),
        ("speed_kmh_median", "float64"),
        ("directions", "string"),
        ("first_date", "timestamp_utc"),
        ("last_date", "timestamp_utc"),
        ("frequency_hz_min", "float64"),
        ("frequency_hz_max", "float64"),
        ("conicity_min", "float64"),
        ("conicity_max", "float64"),
        ("speed_kmh_min", "float64"),
        ("speed_kmh_max", "float64"),
        ("peak_ms2_median", "float64"),
        ("peak_ms2_min", "float64"),
        ("peak_ms2_max", "float64"),
        ("mileage_km_first", "float64"),
        ("mileage_km_last", "float64"),
        ("partial_passes", "int64"),
        ("events", "int64"),
        ("runs", "string"),
        ("latitude_deg", "float64"),
        ("longitude_deg", "float64"),
    ),
    "passes": (
        ("run", "string"),
        ("pass", "int64"),
        ("travel_direction", "string"),
        ("km_start", "float64"),
        ("km_end", "float64"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("position_source", "string"),
        ("gps_shift_m", "float64"),
        ("date", "timestamp_utc"),
        ("mileage_km", "float64"),
        ("events", "int64"),
        ("left_out", "string"),
    ),
    # every run's kinematic-mode estimate per steady span and channel, and the campaign margin
    "stability": (
        ("run", "string"),
        ("date", "timestamp_utc"),
        ("mileage_km", "float64"),
        ("channel", "string"),
        ("role", "string"),
        ("bogie", "int64"),
        ("t_start_s", "float64"),
        ("t_end_s", "float64"),
        ("speed_kmh", "float64"),
        ("status", "string"),
        ("reason", "string"),
        ("frequency_hz", "float64"),
        ("frequency_ci95_lo_hz", "float64"),
        ("frequency_ci95_hi_hz", "float64"),
        ("damping_ratio", "float64"),
        ("damping_ratio_ci95_lo", "float64"),
        ("damping_ratio_ci95_hi", "float64"),
        ("damping_se", "float64"),
        ("equivalent_conicity", "float64"),
        ("equivalent_conicity_ci95_lo", "float64"),
        ("equivalent_conicity_ci95_hi", "float64"),
        ("critical_speed_kmh", "float64"),
        ("critical_speed_ci95_lo_kmh", "float64"),
        ("critical_speed_ci95_hi_kmh", "float64"),
        ("warning_speed_kmh", "float64"),
        ("warning_speed_ci95_lo_kmh", "float64"),
        ("warning_speed_ci95_hi_kmh", "float64"),
        ("damping_slope_per_100kmh", "float64"),
        ("margin_reason", "string"),
        ("damping_per_1000km", "float64"),
        ("damping_per_1000km_ci95_lo", "float64"),
        ("damping_per_1000km_ci95_hi", "float64"),
        ("wear_at_mileage_km", "float64"),
        ("wear_critical_speed_kmh", "float64"),
        ("wear_critical_speed_ci95_lo_kmh", "float64"),
        ("wear_critical_speed_ci95_hi_kmh", "float64"),
        ("wear_reason", "string"),
        ("warning_damping_ratio", "float64"),
    ),
    # every bogie-frame event placed on a pass: the events table's columns and the placing
    "line_events": (
        *COLUMNS["events"],
        ("pass", "int64"),
        ("line_km_start", "float64"),
        ("line_km_end", "float64"),
        ("hotspot", "int64"),
        ("date", "timestamp_utc"),
        ("mileage_km", "float64"),
    ),
}


def arrow_type(name: str) -> pa.DataType:
    """The pyarrow type of column type ``name`` (a key of :data:`SQL_TYPES`)."""
    import pyarrow as pa

    types = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64()}
    types |= {"bool": pa.bool_(), "timestamp_utc": pa.timestamp("us", tz="UTC")}
    return types[name]


def arrow_schema(columns: ColumnSpec) -> pa.Schema:
    """``columns`` as a pyarrow schema."""
    import pyarrow as pa

    return pa.schema([(n, arrow_type(t)) for n, t in columns])


@cache
def _schemas() -> dict[str, pa.Schema]:
    return {n: arrow_schema(c) for n, c in (COLUMNS | CAMPAIGN_COLUMNS).items()}


def __getattr__(name: str) -> object:
    # SCHEMAS (table name -> pyarrow schema) is built on first use
    if name == "SCHEMAS":
        return _schemas()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_table(name: str, rows: Iterable[Mapping[str, object]]) -> pa.Table:
    """Build table ``name`` from row mappings; missing nullable values become null.

    Raises
    ------
    KeyError
        A row has a column the schema does not know (a programming error).
    """
    import pyarrow as pa

    schema = _schemas()[name]
    rows = list(rows)
    cols = {f.name: [] for f in schema}
    for r in rows:
        unknown = set(r) - set(cols)
        if unknown:
            raise KeyError(f"table {name!r} has no column(s) {sorted(unknown)}")
        for k in cols:
            cols[k].append(r.get(k))
    kinds = dict((COLUMNS | CAMPAIGN_COLUMNS)[name])
    return pa.table({k: column_array(v, kinds[k]) for k, v in cols.items()}, schema=schema)


def column_array(values: Sequence[object], kind: str) -> pa.Array:
    """``values`` (None for null) as a pyarrow array of column type ``kind``.

    Built from buffers rather than with ``pyarrow.array``, which imports pandas
    (about 0.5 s) on its first call to ask whether the values are a pandas
    object. A float column keeps NaN as NaN; a value of the wrong type raises
    ``TypeError`` as ``pyarrow.array`` would.
    """
    import numpy as np
    import pyarrow as pa

    n = len(values)
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=n)
    nulls = n - int(np.count_nonzero(valid))
    validity = pa.py_buffer(np.packbits(valid, bitorder="little")) if nulls else None
    if kind == "string":
        data = [_text(v).encode() for v in values]
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, data), dtype=np.int64, count=n), out=offsets[1:])
        if offsets[-1] < 2**31:  # pa.string() has int32 offsets
            bufs = [validity, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(data))]
            return pa.Array.from_buffers(pa.string(), n, bufs, null_count=nulls)
        raise ValueError("a string column of more than 2 GiB")
    if kind == "bool":
        bits = np.fromiter((bool(_typed(v, bool, np.bool_)) for v in values), bool, count=n)
        data = pa.py_buffer(np.packbits(bits, bitorder="little"))
        return pa.Array.from_buffers(pa.bool_(), n, [validity, data], null_count=nulls)
    if kind in ("float64", "int64"):
        dtype = np.float64 if kind == "float64" else np.int64
        cast = float if kind == "float64" else _integer
        data = np.fromiter((0 if v is None else cast(v) for v in values), dtype=dtype, count=n)
        typ = arrow_type(kind)
        return pa.Array.from_buffers(typ, n, [validity, pa.py_buffer(data)], null_count=nulls)
    return pa.array(list(values), type=arrow_type(kind))


def _text(v: object) -> str:
    if v is None or isinstance(v, str):
        return v or ""
    raise TypeError(f"expected a str, got {type(v).__name__} {v!r}")


def _integer(v: object) -> int:
    if isinstance(v, float):  # 2.0 is not an integer column's value; pyarrow refuses it too
        raise TypeError(f"expected an integer, got float {v!r}")
    return operator.index(v)


def _typed(v: object, *types: type) -> object:
    if v is None or isinstance(v, types):
        return v or False
    raise TypeError(f"expected a bool, got {type(v).__name__} {v!r}")


class _NoPandas:
    """A ``sys.meta_path`` finder that makes ``import pandas`` fail (see :func:`pandas_hidden`).

    ``find_spec`` is the finder protocol's one method; the import system calls it.
    """

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("pandas is not needed here (railvib hides it from pyarrow)")


@contextlib.contextmanager
def pandas_hidden() -> Iterator[None]:
    """Inside the block ``import pandas`` fails, unless pandas is imported already.

    pyarrow imports pandas (about 0.5 s) on its first conversion, and on every
    conversion that infers a type, only to ask whether the values are pandas
    objects; rerun's archetypes and the campaign's JSON views convert that way
    and never hold pandas objects. Inside the block pyarrow finds no pandas
    and goes on without it (its own answer when pandas is not installed).
    After the block pandas imports as usual, and pyarrow imports it again
    where a conversion needs it (``Table.to_pandas``).
    """
    if "pandas" in sys.modules:
        yield
        return
    finder = _NoPandas()
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)


def empty_table(name: str) -> pa.Table:
    return make_table(name, ())  # Schema.empty_table would import pandas


def write_table(table: pa.Table, path: str | Path) -> Path:
    """Write a Parquet table atomically (temporary file, then rename)."""
    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        import pyarrow.parquet as pq

        pq.write_table(table, tmp)
        rename_atomic(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise write_error(exc, path) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_table(path: str | Path, name: str) -> pa.Table:
    """Read a table written by :func:`write_table`, cast to its schema."""
    import pyarrow.parquet as pq

    return pq.read_table(path).cast(_schemas()[name])


def concat_tables(name: str, tables: Sequence[pa.Table]) -> pa.Table:
    """Union of per-run tables (the campaign table); empty with the schema when none."""
    if not tables:
        return empty_table(name)
    import pyarrow as pa

    return pa.concat_tables([t.cast(_schemas()[name]) for t in tables])
