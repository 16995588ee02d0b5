"""``railvib process`` on a synthetic stability campaign: ``hunting_margin`` in fit.json, the runs
view's fields and ``stability.parquet`` with the extrapolated critical speed.

Each run (written here, not by railvib's simulator) holds a bogie-frame lateral acceleration
at a steady speed: white noise filtered through a second-order resonance at Klingel's frequency
(conicity 0.15), its damping ratio falling linearly to zero at 330 km/h, 1 m/s^2 rms (no
threshold-crossing hunting), plus measurement noise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from railvib_testkit import channel_toml, process_argv, write_config
from test_kinematic_margin import mode_hz, true_damping

from pipeline.commands.cli import main
from pipeline.io.mcap.writer import ArraySeries, write_mcap_run
from pipeline.results import open_results

RATE = 200.0
SPEEDS = (180.0, 220.0, 260.0, 300.0)
CHANNELS = channel_toml(
    "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "m/s^2", direction="lateral", bogie=1
) + channel_toml("speed", "/vehicle/odom:v", "speed", "m/s")
ANALYSIS = "\n[analysis]\nrate_hz = 100.0\n"


def _run(path: Path, v_kmh: float, seed: int, duration_s: float = 240.0) -> Path:
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE)
    f = np.fft.rfftfreq(n, 1 / RATE)
    r = f / mode_hz(v_kmh)
    h = 1 / (1 - r**2 + 2j * true_damping(v_kmh) * r)
    y = np.fft.irfft(np.fft.rfft(rng.normal(size=n)) * h, n)
    y = y / y.std() + 0.3 * rng.normal(size=n)
    speed = np.full(int(duration_s * 10), v_kmh / 3.6)
    series = [
        ArraySeries("/bogie1/frame/accel", {"y": y}, RATE),
        ArraySeries("/vehicle/odom", {"v": speed}, 10.0),
    ]
    return write_mcap_run(path, series)


def test_process_gives_each_runs_margin_and_the_campaigns_critical_speed(tmp_path, capsys):
    cfg = write_config(tmp_path / "c.toml", CHANNELS, ANALYSIS)
    runs = [_run(tmp_path / f"v{int(v)}.mcap", v, i) for i, v in enumerate(SPEEDS)]
    out = tmp_path / "out"
    argv = process_argv(runs, cfg, out, "--workers", "2", "--no-report", "--no-rerun")
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "stability: channel 'bf1_lat': critical speed" in err
    with open_results(out) as res:
        rows = {r["run"]: r for r in res.table("runs").to_pylist()}
    for v in SPEEDS:
        row = rows[f"v{int(v)}"]
        assert row["hunting_margin_status"] == "ok"
        assert row["hunting_margin_speed_kmh"] == pytest.approx(v, abs=0.5)
        assert row["hunting_margin_frequency_hz"] == pytest.approx(mode_hz(v), abs=0.1)
        if true_damping(v) >= 0.05:
            assert row["hunting_margin_damping_ratio"] == pytest.approx(true_damping(v), rel=0.2)
        assert row["hunting_margin_below_warning"] is (row["hunting_margin_damping_ratio"] < 0.05)
        # one speed per run: no trend of its own, and it says so
        margin = json.loads((out / f"v{int(v)}" / "fit.json").read_text())["hunting_margin"]
        assert margin["critical_speed_kmh"] is None
        assert margin["margin_reason"].startswith("too few speeds: 1")
        assert margin["sections"][0]["damping_ratio_ci95"][0] < margin["damping_ratio"]
    stab = pq.read_table(out / "stability.parquet").to_pylist()
    assert [r["run"] for r in stab] == [f"v{int(v)}" for v in SPEEDS]
    assert all(r["status"] == "ok" for r in stab)
    crit = stab[0]["critical_speed_kmh"]
    assert crit == pytest.approx(330.0, rel=0.07)
    # the interval covers the truth (325-345 km/h here), not only its own centre
    assert stab[0]["critical_speed_ci95_lo_kmh"] <= 330.0 <= stab[0]["critical_speed_ci95_hi_kmh"]
    assert stab[0]["warning_speed_kmh"] == pytest.approx(280.0, rel=0.07)
    cone = [r["equivalent_conicity"] for r in stab]
    assert cone == pytest.approx([0.15] * 4, rel=0.03)
    assert math.isfinite(stab[0]["damping_slope_per_100kmh"])
    # no [run] mileage_km: no wear trend, and the table says why
    assert stab[0]["damping_per_1000km"] is None
    assert stab[0]["wear_reason"].startswith("runs at 0 mileage(s)")
