"""The fuzz kit's own check: its clean base runs process, with bogie 1's hunting found and nothing else."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
from fuzz_kit import CSV_CHANNELS, HUNT_SPAN_S, base_csv_dir, base_mcap, process, write_base_config


@pytest.mark.parametrize("kind", ["mcap", "csv"])
def test_base_run_processes_with_one_hunting_event(tmp_path, kind):
    if kind == "mcap":
        run, cfg = base_mcap(tmp_path / "base.mcap"), write_base_config(tmp_path / "c.toml")
    else:
        run = base_csv_dir(tmp_path / "base")
        cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS)
    outcome = process(run, cfg, tmp_path / "out")
    outcome.processed()
    events = pq.read_table(tmp_path / "out" / "base" / "events.parquet").to_pylist()
    assert [e["channel"] for e in events] == ["bf1_lat"], events
    assert HUNT_SPAN_S[0] - 1.0 <= events[0]["t_start_s"] <= HUNT_SPAN_S[1]
