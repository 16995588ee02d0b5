"""``railvib simulate`` -> ``process`` -> ``tune`` against the simulator swept over the mount.

The whole chain: the run is simulated with known parameters, processed
(identification: the mount, the diamond mode, the hunting frequency), tuned
from ``fit.json`` and ``frame_csd.npz``; the simulator (the same seed, so the
same frame motion) re-run over the mount gives the truth. Two cases: a 3 t
type B equipment at the centre on a 9.5 Hz, 4 % mount (broadband frames), and
a 1.5 t type C near the front end on a badly tuned 8 Hz, 8 % mount with the
bogies hunting at 6.5 Hz throughout (3 m/s^2 on both frames).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tune_kit import DURATION_S, SEED, config_text, parabola_minimum, simulate, simulated_rms

from model.excitation import HuntingSpec
from model.params import EquipmentParams
from pipeline.commands.cli import main

#: sweep around the recommended frequency (relative; the middle one is the recommendation)
SWEEP = np.array([0.97, 1.0, 1.03])
HUNTING = (HuntingSpec(0.0, 200.0, 6.5, 3.0, bogie=None, ramp_s=0.0),)
#: ``(equipment, current frequency Hz, hunting, type)``
CASES = {
    "B_centre": (EquipmentParams("box", 3000.0, 12.75, 2.5, 1.0, 1.0, damping_ratio=0.04), 9.5, ()),
    "C_end": (EquipmentParams("box", 1500.0, 4.0, 1.6, 1.0, 1.0, damping_ratio=0.08), 8.0, HUNTING),
}


def _tuned(tmp_path: Path, eq: EquipmentParams, hunting: tuple[HuntingSpec, ...]) -> dict:
    """``tune.json`` of the simulated and processed run of ``eq`` (the CLI all the way)."""
    cfg, run = tmp_path / "r.toml", tmp_path / "r.mcap"
    cfg.write_text(config_text(eq, hunting), encoding="utf-8")
    sim = ["simulate", "-c", str(cfg), "--duration", str(DURATION_S), "--seed", str(SEED)]
    assert main([*sim, "--out", str(run)]) == 0
    out = tmp_path / "out"
    flags = ["--no-report", "--no-rerun", "-q", "--workers", "1"]
    assert main(["process", str(run), "-c", str(cfg), "-o", str(out), *flags]) == 0
    assert main(["tune", str(out / "r"), "--equipment", "box"]) == 0
    return json.loads((out / "r" / "tune.json").read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_simulate_process_tune_finds_the_simulated_optimum(tmp_path: Path, name: str) -> None:
    base, f_now, hunting = CASES[name]
    eq = base.with_frequency(f_now)
    doc = _tuned(tmp_path, eq, hunting)
    (entry,) = [e for e in doc["results"] if e["direction"] == "lateral"]
    assert entry["type"] == name[0]
    assert abs(entry["current"]["frequency_hz"] / f_now - 1) < 0.01  # identified, not configured
    if hunting:  # the type C rule: the identified hunting frequency
        assert entry["rule"]["frequency_hz"] == pytest.approx(6.5, abs=0.05)
    opt = entry["optimum"]
    assert opt["binding"] == []  # an interior optimum: the comparison is not decided by a bound
    f_rec, z_rec = opt["frequency_hz"], opt["damping_ratio"]
    # the simulator without sensor noise (the config's 0.005 m/s^2 is on the recorded channels)
    rms = np.array([simulated_rms(simulate(eq, f, z_rec, hunting)) for f in f_rec * SWEEP])
    f_sim = parabola_minimum(f_rec * SWEEP, rms)
    assert abs(f_rec / f_sim - 1) < 0.03, (f_rec, f_sim, rms)
    simulated = 1 - rms[1] / simulated_rms(simulate(eq, f_now, eq.damping_ratio, hunting))
    predicted = opt["improvement_pct"] / 100
    assert simulated > 0.05
    assert abs(predicted - simulated) <= 0.10 * simulated, (predicted, simulated)
