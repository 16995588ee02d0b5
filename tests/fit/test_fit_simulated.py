"""End to end on a run simulated by model.simulate (lateral channels of the sample campaign)."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.simulate import simulate_run
from pipeline.analysis.stage import analyse_run
from pipeline.commands.simulate import sensor_specs, simulation_settings
from pipeline.config import load_config
from pipeline.dsp.decimate import decimate
from pipeline.fit.stage import fit_run
from pipeline.params import model_params
from pipeline.types import Channel, Run

CONFIG = Path(__file__).resolve().parents[2] / "data" / "sample" / "campaign.toml"
RATE = 500.0


@pytest.fixture(scope="module")
def simulated():
    cfg = load_config(CONFIG)
    vehicle, equipment = model_params(cfg)
    sensors = [
        s
        for s in sensor_specs(cfg)
        if s.direction == "lateral" and s.role in ("bogie_frame", "car_body", "equipment")
    ]
    sim = simulate_run(vehicle, equipment, sensors, simulation_settings(cfg, 150.0, 7))
    chans = {}
    for c in sim.channels:
        cc = cfg.channel(c.name)
        x = decimate(c.samples * cc.to_si, c.rate_hz, RATE)
        chans[c.name] = Channel(
            c.name,
            cc.role,
            x,
            RATE,
            direction=cc.direction,
            bogie=cc.bogie,
            equipment=cc.equipment,
            at_equipment=cc.at_equipment,
            position_m=cc.position_m,
        )
    run = Run("sim", "simulated", chans)
    return cfg, sim.truth, run


def test_simulated_run_recovers_the_truth(simulated):
    cfg, truth, run = simulated
    fit = fit_run(run, cfg, analyse_run(run, cfg))
    assert fit["hunting_frequency_hz"] == pytest.approx(7.6, abs=0.1)
    (eq,) = fit["equipment"]
    t_eq = truth["equipment"][0]["lateral"]
    assert eq["name"] == "converter" and eq["status"] in ("ok", "resolution_limited")
    assert abs(eq["suspension_frequency_hz"] / t_eq["nominal_frequency_hz"] - 1) < 0.02
    assert abs(eq["damping_ratio"] / t_eq["damping_ratio"] - 1) < 0.2
    assert eq["base_motion"].startswith("mount-line")
    assert eq["events"] or eq["events_skipped"]
    (mode,) = fit["carbody_modes"]
    t_mode = truth["carbody_modes"][0]
    assert abs(mode["frequency_hz"] / t_mode["frequency_hz"] - 1) < 0.02
    assert abs(mode["damping_ratio"] - t_mode["damping_ratio"]) < max(
        0.2 * t_mode["damping_ratio"], 0.01
    )
    skipped = {(s.get("equipment"), s.get("mode")) for s in fit["skipped"]}
    assert ("battery", None) in skipped and (None, "bending") in skipped
    mvm = fit["model_vs_measurement"]["lateral"]["channels"]
    assert all(c["level_error_db"] < 3.0 for c in mvm)
