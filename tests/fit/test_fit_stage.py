"""The fit stage on synthetic runs with known truth: fit.json shape, skips, events, campaign trend."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from fit_synth import FS, broadband, mode_record
from railvib_testkit import channel_toml, write_config

from model.identify import with_mode
from pipeline.campaign import campaign_trend, read_fit
from pipeline.config import load_config
from pipeline.context import RunContext
from pipeline.errors import InputError
from pipeline.fit.stage import fit_run, fit_stage
from pipeline.params import model_params
from pipeline.types import Channel, Run
from pipeline.wide.lane import WideResult

CONTRACT_EQ = {
    "name", "direction", "suspension_frequency_hz", "suspension_frequency_ci95_hz",
    "damping_ratio", "damping_ratio_ci95", "nominal_frequency_hz", "type", "design_range_hz",
    "within_design", "nrmse",
}  # fmt: skip
CONTRACT_MODE = {
    "name", "direction", "frequency_hz", "frequency_ci95_hz", "damping_ratio",
    "damping_ratio_ci95", "nrmse",
}  # fmt: skip

CHANNELS = (
    channel_toml("bf1", "bf1", "bogie_frame", "m/s^2", direction="lateral", bogie=1)
    + channel_toml("bf2", "bf2", "bogie_frame", "m/s^2", direction="lateral", bogie=2)
    + channel_toml("cb", "cb", "car_body", "m/s^2", direction="lateral", at_equipment="converter")
    + channel_toml("eq", "eq", "equipment", "m/s^2", direction="lateral", equipment="converter")
)


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    return load_config(write_config(tmp_path_factory.mktemp("cfg") / "c.toml", CHANNELS))


def _truth(cfg, f_eq=6.3, z_eq=0.08, f_mode=9.0, z_mode=0.04):
    vehicle, equipment = model_params(cfg)
    eq = replace(equipment[0].with_frequency(f_eq), damping_ratio=z_eq)
    return with_mode(vehicle, "diamond", f_mode, z_mode), [eq]


def _run(cfg, seed=0, duration=300.0, names=("bf1", "bf2", "cb", "eq"), **truth) -> Run:
    vehicle, eqs = _truth(cfg, **truth)
    frames, outs = mode_record(
        seed, vehicle, eqs, duration, ["carbody_at_converter", "equipment_converter"], noise=0.1
    )
    arrays = dict(zip(("bf1", "bf2", "cb", "eq"), [*frames, *outs], strict=True))
    specs = {
        "bf1": dict(role="bogie_frame", bogie=1),
        "bf2": dict(role="bogie_frame", bogie=2),
        "cb": dict(role="car_body", at_equipment="converter"),
        "eq": dict(role="equipment", equipment="converter"),
    }
    chans = {
        n: Channel(n, samples=arrays[n], rate_hz=FS, direction="lateral", **specs[n]) for n in names
    }
    return Run(f"run{seed}", "synthetic", chans)


def _events(*spans):
    evs = [
        SimpleNamespace(event=i, t_start_s=a, t_end_s=b, duration_s=b - a, frequency_hz=7.6)
        for i, (a, b) in enumerate(spans, start=1)
    ]
    return SimpleNamespace(events=tuple(evs), hunting_frequency_hz=7.6)


def test_fit_run_recovers_the_truth_in_the_contract_shape(cfg):
    fit = fit_run(_run(cfg), cfg, _events((20.0, 80.0), (100.0, 104.0)))
    assert fit["hunting_frequency_hz"] == 7.6
    (eq,) = fit["equipment"]
    assert CONTRACT_EQ <= set(eq)
    assert eq["status"] == "ok"
    assert abs(eq["suspension_frequency_hz"] / 6.3 - 1) < 0.02
    lo, hi = eq["suspension_frequency_ci95_hz"]
    assert lo < eq["suspension_frequency_hz"] < hi
    assert abs(eq["damping_ratio"] - 0.08) < 0.016
    assert eq["nominal_frequency_hz"] == pytest.approx(6.8, abs=0.05)
    assert eq["type"] == "A" and eq["within_design"] is True
    assert eq["drift_from_nominal_pct"] == pytest.approx(
        100 * (eq["suspension_frequency_hz"] / eq["nominal_frequency_hz"] - 1), abs=0.1
    )
    assert "Identified lateral suspension 6.2" in eq["advice"] or "6.3" in eq["advice"]
    assert [e["event"] for e in eq["events"]] == [1]
    assert abs(eq["events"][0]["suspension_frequency_hz"] / 6.3 - 1) < 0.05
    assert eq["events_skipped"] == [{"event": 2, "reason": "shorter than 8 s"}]
    assert len(eq["transmissibility"]["frequency_hz"]) <= 400
    (mode,) = fit["carbody_modes"]
    assert CONTRACT_MODE <= set(mode)
    assert abs(mode["frequency_hz"] / 9.0 - 1) < 0.02
    assert abs(mode["damping_ratio"] - 0.04) < 0.01
    assert mode["inputs"] == [["bf1"], ["bf2"]]
    mvm = {c["channel"]: c for c in fit["model_vs_measurement"]["lateral"]["channels"]}
    assert set(mvm) == {"cb", "eq"}
    assert mvm["eq"]["reference"] == "cb"
    for c in mvm.values():
        assert c["level_error_db"] < 2.0 and abs(c["rms_ratio"] - 1) < 0.05  # white noise floor
        assert c["phase_error_deg"] < 10.0


def test_fit_stage_writes_fit_json(cfg, tmp_path):
    run = _run(cfg, seed=1, duration=200.0)
    ctx = RunContext("run1", cfg, "c.toml", WideResult(run=run), tmp_path, analysis=_events())
    out = fit_stage(ctx)
    assert out.stages[-1] == "fit" and out.fit is not None
    on_disk = json.loads((tmp_path / "fit.json").read_text())
    assert on_disk["equipment"][0]["name"] == "converter"
    assert on_disk == json.loads(json.dumps(out.fit))
    assert ctx.fit is None  # the input context is not edited


def test_run_without_equipment_channel_skips_the_equipment_and_says_why(cfg):
    fit = fit_run(_run(cfg, duration=200.0, names=("bf1", "bf2", "cb")), cfg, _events())
    assert fit["equipment"] == []
    assert {"equipment": "converter", "reason": "no equipment channel"} in fit["skipped"]
    (mode,) = fit["carbody_modes"]  # the modes do not need it (nominal equipment: some bias)
    assert mode["status"] in ("ok", "resolution_limited")
    assert abs(mode["frequency_hz"] / 9.0 - 1) < 0.03


def test_run_without_bogie_frames_skips_the_modes(cfg):
    fit = fit_run(_run(cfg, duration=200.0, names=("cb", "eq")), cfg, None)
    assert fit["carbody_modes"] == []
    assert {
        "mode": "diamond",
        "direction": "lateral",
        "reason": "no bogie_frame lateral channel",
    } in fit["skipped"]
    assert fit["hunting_frequency_hz"] is None
    assert fit["equipment"][0]["status"] == "ok"


def test_single_bogie_is_noted(cfg):
    fit = fit_run(_run(cfg, duration=200.0, names=("bf1", "cb", "eq")), cfg, _events())
    assert "one bogie" in fit["carbody_modes"][0]["note"]


def test_hunting_frequency_falls_back_to_the_frame_spectrum(cfg):
    run = _run(cfg, duration=100.0, names=("bf1", "cb", "eq"))
    t = np.arange(run["bf1"].n_samples) / FS
    bf1 = replace(run["bf1"], samples=run["bf1"].samples + 5 * np.sin(2 * np.pi * 7.3 * t))
    run = run.with_channels({**run.channels, "bf1": bf1})
    fit = fit_run(run, cfg, None)
    assert fit["hunting_frequency_hz"] == pytest.approx(7.3, abs=0.1)
    assert fit["hunting_frequency_source"].startswith("spectral_peak")


def test_rigid_equipment_reports_no_frequency_but_a_lower_bound(cfg, rng):
    run = _run(cfg, duration=200.0, names=("cb",))
    cb = run["cb"].samples
    eq = Channel(
        "eq",
        "equipment",
        cb + 0.02 * np.std(cb) * rng.normal(size=cb.size),
        FS,
        direction="lateral",
        equipment="converter",
    )
    fit = fit_run(run.with_channels({**run.channels, "eq": eq}), cfg, None)
    (row,) = fit["equipment"]
    assert row["status"] == "above_band"
    assert row["suspension_frequency_hz"] is None
    assert row["suspension_frequency_ci95_hz"][0] > 15.0
    assert "rigid" in row["note"]


def test_no_vehicle_table(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        CHANNELS.replace('at_equipment = "converter"\n', "").replace(
            'equipment = "converter"\n', 'equipment = "x"\n'
        )
    )
    with pytest.raises(InputError):
        load_config(path)  # channels naming unknown equipment are a config error already
    path.write_text(
        channel_toml("bf1", "bf1", "bogie_frame", "m/s^2", direction="lateral", bogie=1)
    )
    run = Run(
        "r",
        "s",
        {
            "bf1": Channel(
                "bf1",
                "bogie_frame",
                broadband(5000, np.random.default_rng(0)),
                FS,
                direction="lateral",
                bogie=1,
            )
        },
    )
    fit = fit_run(run, load_config(path), None)
    assert fit["equipment"] == [] and fit["carbody_modes"] == []
    assert "no [vehicle]" in fit["skipped"][0]["reason"]


def test_campaign_trend_flags_a_run_outside_the_design_range(cfg, tmp_path):
    from pipeline.tables import write_json_atomic

    for name, f_eq in (("r1", 6.3), ("r2", 4.3)):
        (tmp_path / name).mkdir()
        write_json_atomic(
            fit_run(_run(cfg, duration=150.0, f_eq=f_eq), cfg, None), tmp_path / name / "fit.json"
        )
    table = campaign_trend(
        tmp_path, ["r1", "r2"], {"r2": {"date": "2026-03-01", "mileage_km": 120000.0}}
    )
    rows = table.to_pylist()
    assert [r["run"] for r in rows] == ["r1", "r2"]
    assert rows[0]["flagged"] is False and rows[1]["flagged"] is True
    assert rows[1]["date"] == "2026-03-01" and rows[1]["mileage_km"] == 120000.0
    assert rows[1]["suspension_frequency_hz"] == pytest.approx(4.3, rel=0.02)
    assert rows[0]["design_low_hz"] == pytest.approx(5.0)
    assert campaign_trend(tmp_path).num_rows == 2
    with pytest.raises(InputError, match="no such file"):
        read_fit(tmp_path / "nope" / "fit.json")


def test_fits_that_used_a_clipped_channel_are_marked_not_dropped():
    from pipeline.fit.stage import mark_unreliable

    clipped = {"cb_lat": "channel 'cb_lat' clipped", "bf2_lat": "channel 'bf2_lat' clipped"}
    suspension = [
        {"carbody_channel": "cb_lat", "channel": "eq_lat"},
        {"carbody_channel": "cb_vert", "channel": "eq_vert"},
    ]
    modes = [
        {"inputs": [["bf1_lat"], ["bf2_lat"]], "outputs": ["cb_lat", "cb_rear_lat"]},
        {"inputs": [["bf1_vert"]], "outputs": ["cb_vert"]},
    ]
    mark_unreliable(suspension, clipped)
    mark_unreliable(modes, clipped)
    assert suspension[0]["unreliable"] == "channel 'cb_lat' clipped"
    assert "unreliable" not in suspension[1]
    assert modes[0]["unreliable"] == "channel 'bf2_lat' clipped; channel 'cb_lat' clipped"
    assert "unreliable" not in modes[1] and len(suspension) == len(modes) == 2
