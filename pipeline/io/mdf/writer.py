"""Writer of ASAM MDF runs with asammdf: one channel group per :class:`~pipeline.io.series.SeriesGroup`.

Each group gets a master (time, s) channel, its acquisition name is the
group's ``name`` and each channel carries its unit, so the MDF reader reads
what this writes. MDF 4.10 by default; ``version="3.30"`` writes MDF 3.
Written to a temporary name and renamed into place.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pipeline.io.series import SeriesGroup, temp_path_beside


def write_mdf_run(
    path: str | Path,
    groups: Sequence[SeriesGroup],
    start_ns: int = 0,
    version: str = "4.10",
    compression: int = 0,
    fragment_bytes: int | None = None,
) -> Path:
    """Write ``groups`` as an MDF file at ``path``.

    Parameters
    ----------
    start_ns : int
        The header's start time, ns since the Unix epoch (the logger clock at t = 0).
    version : str
        MDF version (``"4.10"``; ``"3.30"`` for MDF 3).
    compression : int
        asammdf's compression level (0 none, 1 deflate, 2 transposed deflate).
    fragment_bytes : int, optional
        Size of each data block (asammdf's ``write_fragment_size``; default 4 MiB),
        so a short test file has several blocks per channel group.
    """
    from asammdf import MDF, Signal

    path = Path(path)
    mdf = MDF(version=version)
    if fragment_bytes is not None:
        mdf.configure(write_fragment_size=fragment_bytes)
    mdf.header.start_time = datetime.fromtimestamp(start_ns / 1e9, tz=UTC)
    for grp in groups:
        t = grp.times_s()
        sigs = [
            Signal(np.asarray(x, dtype=np.float64), t, name=n, unit=grp.units.get(n, ""))
            for n, x in grp.channels.items()
        ]
        # MDF 3 has no acquisition name: the group's comment carries its name there
        mdf.append(sigs, acq_name=grp.name, comment=grp.name)
    # asammdf gives the file the suffix of its version (.mf4 for MDF 4, .mdf for MDF 3)
    tmp = temp_path_beside(path, ".mf4" if version >= "4" else ".mdf")
    try:
        mdf.save(tmp, overwrite=True, compression=compression)
        mdf.close()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
