"""The campaign tables read with pyarrow alone equal the DuckDB view of the same run folders.

``pipeline.campaign.union_table`` replaces DuckDB on the ``process`` path; the
view of :class:`pipeline.results.Results` (DuckDB, ``union_by_name``) is the
independent reference. The run files here differ the way old and new run
folders do: a column missing (written before it existed), an unknown extra
column, columns in another order, an integer column stored as int32, a run
without the table, a run with no rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline import tables
from pipeline.campaign import conform, union_table
from pipeline.errors import InputError
from pipeline.results import Results

NAME = "events"


def _full(run: str, n: int, rng: np.random.Generator) -> pa.Table:
    cols = {}
    for f in tables.SCHEMAS[NAME]:
        if f.name == "run":
            cols[f.name] = pa.array([run] * n, pa.string())
        elif pa.types.is_floating(f.type):
            cols[f.name] = pa.array(rng.normal(size=n), f.type)
        elif pa.types.is_integer(f.type):
            cols[f.name] = pa.array(rng.integers(0, 100, n), f.type)
        elif pa.types.is_boolean(f.type):
            cols[f.name] = pa.array(rng.integers(0, 2, n).astype(bool), f.type)
        else:
            cols[f.name] = pa.array([f"{run}-{i}" for i in range(n)], pa.string())
    return pa.table(cols)


def _campaign(root: Path) -> list[Path]:
    rng = np.random.default_rng(11)
    dirs = [root / n for n in ("a", "b", "c", "d", "e")]
    for d in dirs:
        d.mkdir()
    pq.write_table(_full("a", 4, rng), dirs[0] / f"{NAME}.parquet")
    old = _full("b", 3, rng).drop_columns(["peak_ms2"])  # written before the column existed
    old = old.append_column("retired", pa.array([1.0, 2.0, 3.0]))  # a column no longer known
    pq.write_table(old.select(list(reversed(old.column_names))), dirs[1] / f"{NAME}.parquet")
    narrow = _full("c", 2, rng)
    narrow = narrow.set_column(
        narrow.schema.get_field_index("event"), "event", pa.array([7, 8], pa.int32())
    )
    pq.write_table(narrow, dirs[2] / f"{NAME}.parquet")
    # d: no table at all; e: a table without rows
    pq.write_table(_full("e", 0, rng), dirs[4] / f"{NAME}.parquet")
    return dirs


def test_union_table_equals_the_duckdb_view_of_the_same_folders(tmp_path):
    dirs = _campaign(tmp_path)
    ours = union_table(dirs, NAME)
    with Results(dirs) as res:
        reference = conform(res.table(NAME), NAME)
    assert ours.schema == tables.SCHEMAS[NAME]
    assert ours.to_pylist() == reference.to_pylist()
    assert ours.column("run").to_pylist() == ["a"] * 4 + ["b"] * 3 + ["c"] * 2
    assert ours.column("peak_ms2").to_pylist()[4:7] == [None] * 3
    assert ours.column("event").to_pylist()[7:] == [7, 8]


def test_union_table_of_no_run_is_the_empty_table_of_the_schema(tmp_path):
    (tmp_path / "a").mkdir()
    t = union_table([tmp_path / "a"], NAME)
    assert t.num_rows == 0 and t.schema == tables.SCHEMAS[NAME]


def test_an_unreadable_run_table_is_an_input_error_naming_the_file(tmp_path):
    d = tmp_path / "a"
    d.mkdir()
    (d / f"{NAME}.parquet").write_bytes(b"PAR1 not parquet at all")
    with pytest.raises(InputError, match=r"a/events\.parquet"):
        union_table([d], NAME)
