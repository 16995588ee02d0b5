"""Writer of CSV-directory runs: one file per :class:`CsvFile`, each with its own time column.

Used by ``railvib simulate``, the sample-data script and the tests; the CSV
reader reads what it writes. Files are written to a temporary name and renamed.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.tables import temp_path_beside


@dataclass(frozen=True)
class CsvFile:
    """One CSV file of a CSV-directory run: a time column plus channel columns."""

    name: str
    time_s: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)


def write_csv_run(
    directory: str | Path,
    files: Sequence[CsvFile],
    time_column: str = "time_s",
    delimiter: str = ",",
) -> Path:
    """Write a CSV-directory run: one file per :class:`CsvFile`, each with its own time column.

    NaN values are written as empty cells. Each file is written atomically.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    import pyarrow as pa
    import pyarrow.csv as pacsv

    for f in files:
        cols = {time_column: pa.array(np.asarray(f.time_s, dtype=np.float64))}
        for k, v in f.columns.items():
            # NaN becomes null, which pyarrow writes as an empty cell (a gap)
            cols[k] = pa.array(np.asarray(v, dtype=np.float64), from_pandas=True)
        target = directory / (f.name if f.name.endswith(".csv") else f"{f.name}.csv")
        tmp = temp_path_beside(target)
        try:
            opts = pacsv.WriteOptions(delimiter=delimiter, quoting_style="none")
            pacsv.write_csv(pa.table(cols), tmp, write_options=opts)
            os.replace(tmp, target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return directory
