"""One simulated hold-out run, five formats: MDF4, TDMS, MAT v5 and v7.3 give what its MCAP copy gives.

The run (40 s at 250 km/h with a 7.6 Hz hunting episode on bogie 1, frames at
2 kHz, an axle box at 5 kHz, speed and position at 10 Hz) is simulated once
and written by the real libraries (mcap, asammdf, npTDMS, scipy.io, h5py);
each copy is processed by ``railvib process``. The MCAP copy's hunting
events, speeds and identified suspension are the reference: the readers of
the other formats must hand the wide lane the same samples at the same times.
"""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pyarrow.parquet as pq
import pytest
from railvib_testkit import channel_toml

from model.simulate import simulate_run
from pipeline.commands.process import process_campaign
from pipeline.commands.simulate import mcap_series, sensor_specs, sim_start_ns, simulation_settings
from pipeline.config import load_config
from pipeline.io.mat.writer import write_mat_run
from pipeline.io.mcap.writer import write_mcap_run
from pipeline.io.mdf.writer import write_mdf_run
from pipeline.io.series import groups_by_rate, groups_by_topic
from pipeline.io.tdms.writer import write_tdms_run
from pipeline.params import model_params

SAMPLE = Path(__file__).resolve().parents[2] / "data" / "sample" / "campaign.toml"
NAMES = ("bf1_lat", "bf2_lat", "ab1_lat", "cb_conv_lat", "eq_conv_lat", "speed", "position")
COPIES = ("run_mdf", "run_tdms", "run_mat5", "run_mat73")


def _given(c: object) -> dict:
    """The keys of a config table that are set and not at their defaults."""
    keys = ((f, getattr(c, f.name)) for f in msgspec.structs.fields(c))
    return {f.name: v for f, v in keys if v is not None and v != f.default}


def _config(path: Path) -> Path:
    """The sample campaign with its lateral channels; MATLAB structs timed by their ``time``."""
    head = SAMPLE.read_text().split("[[channels]]")[0]
    chans = [c for c in load_config(SAMPLE).channels if c.name in NAMES]
    text = "".join(channel_toml(**_given(c)) for c in chans)
    path.write_text(head + '[input]\ntime_column = "time"\n\n' + text)
    return path


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    d = tmp_path_factory.mktemp("copies")
    cfg_path = _config(d / "c.toml")
    cfg = load_config(cfg_path)
    vehicle, equipment = model_params(cfg)
    sim = simulate_run(vehicle, equipment, sensor_specs(cfg), simulation_settings(cfg, 40.0, 11))
    arrays, scalars = mcap_series(cfg, sim)
    start = sim_start_ns(cfg)
    write_mcap_run(d / "run_mcap.mcap", arrays, scalars)
    units = {c.source: c.unit for c in cfg.channels}
    # MDF4: one channel group per MCAP topic, so the sources resolve as ACQ_NAME:NAME
    write_mdf_run(d / "run_mdf.mf4", groups_by_topic(arrays, scalars, start, units), start)
    # TDMS and MATLAB: one group per rate, channels by their config names
    by_rate = groups_by_rate(sim.channels, {c.name: c.unit for c in cfg.channels})
    write_tdms_run(d / "run_tdms.tdms", by_rate, start, segment_s=15.0)
    write_mat_run(d / "run_mat5.mat", by_rate, "v5", oned_as="row")
    write_mat_run(d / "run_mat73.mat", by_rate, "v7.3")
    runs = [d / "run_mcap.mcap", d / "run_mdf.mf4", d / "run_tdms.tdms"]
    runs += [d / "run_mat5.mat", d / "run_mat73.mat"]
    out = d / "out"
    rc = process_campaign(runs, cfg_path, out, workers=1, report=False, rerun=False, quiet=True)
    assert rc == 0
    return out


def _events(out: Path, run: str) -> list[dict]:
    return pq.read_table(out / run / "events.parquet").to_pylist()


def test_hunting_events_and_speeds_match_the_mcap_copy(processed):
    ref = _events(processed, "run_mcap")
    assert ref and {e["bogie"] for e in ref} == {1}  # the simulated episode (12-24 s) is found
    assert ref[0]["frequency_hz"] == pytest.approx(7.6, abs=0.1)
    assert ref[0]["speed_kmh"] == pytest.approx(250.0, abs=0.5)
    for run in COPIES:
        got = _events(processed, run)
        assert len(got) == len(ref), run
        for e, r in zip(got, ref, strict=True):
            assert (e["channel"], e["criterion"]) == (r["channel"], r["criterion"])
            assert e["t_start_s"] == pytest.approx(r["t_start_s"], abs=2e-3), run  # 1 sample
            assert e["t_end_s"] == pytest.approx(r["t_end_s"], abs=2e-3), run
            assert e["frequency_hz"] == pytest.approx(r["frequency_hz"], abs=1e-3), run
            assert e["speed_kmh"] == pytest.approx(r["speed_kmh"], abs=1e-3), run
            assert e["position_km"] == pytest.approx(r["position_km"], abs=1e-4), run


def test_identified_suspension_matches_the_mcap_copy(processed):
    ref = json.loads((processed / "run_mcap" / "fit.json").read_text())
    (r_eq,) = [e for e in ref["equipment"] if e["name"] == "converter"]
    assert r_eq["suspension_frequency_hz"] is not None
    for run in COPIES:
        fit = json.loads((processed / run / "fit.json").read_text())
        (eq,) = [e for e in fit["equipment"] if e["name"] == "converter"]
        assert eq["status"] == r_eq["status"], run
        assert eq["suspension_frequency_hz"] == pytest.approx(
            r_eq["suspension_frequency_hz"], rel=1e-4
        ), run
        assert eq["damping_ratio"] == pytest.approx(r_eq["damping_ratio"], rel=1e-3), run


def test_quality_rows_match_the_mcap_copy(processed):
    ref = {
        r["channel"]: r
        for r in pq.read_table(processed / "run_mcap" / "quality.parquet").to_pylist()
    }
    assert ref["ab1_lat"]["rate_hz"] == 5000.0 and ref["speed"]["rate_hz"] == pytest.approx(10.0)
    for run in COPIES:
        for r in pq.read_table(processed / run / "quality.parquet").to_pylist():
            m = ref[r["channel"]]
            assert r["n_samples"] == m["n_samples"], (run, r["channel"])
            assert r["rate_hz"] == pytest.approx(m["rate_hz"], rel=1e-9), (run, r["channel"])
            assert r["t_start_s"] == pytest.approx(m["t_start_s"], abs=1e-6), (run, r["channel"])
            assert r["gap_count"] == 0 and r["nan_count"] == 0, (run, r["channel"])
