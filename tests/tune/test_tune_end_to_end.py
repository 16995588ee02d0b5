"""``railvib simulate`` -> ``process`` -> ``tune`` against the simulator swept over the mount.

The whole chain: the run is simulated with known parameters, processed
(identification: the mount, the diamond mode), tuned from ``fit.json`` and
``frame_csd.npz``; the simulator (the same seed, so the same frame motion)
re-run over the mount gives the truth. A 3 t type B equipment at the centre
on a 9.5 Hz, 4 % mount.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tune_kit import DURATION_S, SEED, config_text, parabola_minimum, simulate, simulated_rms

from model.params import EquipmentParams
from pipeline.commands.cli import main

#: sweep around the recommended frequency (relative; the middle one is the recommendation)
SWEEP = np.array([0.97, 1.0, 1.03])


def test_simulate_process_tune_finds_the_simulated_optimum(tmp_path: Path) -> None:
    eq = EquipmentParams("box", 3000.0, 12.75, 2.5, 1.0, 1.0, damping_ratio=0.04)
    eq = eq.with_frequency(9.5)
    cfg, run = tmp_path / "b.toml", tmp_path / "b.mcap"
    cfg.write_text(config_text(eq), encoding="utf-8")
    sim = ["simulate", "-c", str(cfg), "--duration", str(DURATION_S), "--seed", str(SEED)]
    assert main([*sim, "--out", str(run)]) == 0
    out = tmp_path / "out"
    flags = ["--no-report", "--no-rerun", "-q", "--workers", "1"]
    assert main(["process", str(run), "-c", str(cfg), "-o", str(out), *flags]) == 0
    assert main(["tune", str(out / "b"), "--equipment", "box"]) == 0
    doc = json.loads((out / "b" / "tune.json").read_text())
    (entry,) = [e for e in doc["results"] if e["direction"] == "lateral"]
    assert entry["type"] == "B"
    assert abs(entry["current"]["frequency_hz"] / 9.5 - 1) < 0.01  # identified, not configured
    opt = entry["optimum"]
    f_rec, z_rec = opt["frequency_hz"], opt["damping_ratio"]
    # the simulator without sensor noise (the config's 0.005 m/s^2 is on the recorded channels)
    rms = np.array([simulated_rms(simulate(eq, f, z_rec, ())) for f in f_rec * SWEEP])
    f_sim = parabola_minimum(f_rec * SWEEP, rms)
    assert abs(f_rec / f_sim - 1) < 0.03, (f_rec, f_sim, rms)
    simulated = 1 - rms[1] / simulated_rms(simulate(eq, 9.5, 0.04, ()))
    predicted = opt["improvement_pct"] / 100
    assert simulated > 0.05
    assert abs(predicted - simulated) <= 0.10 * simulated, (predicted, simulated)
