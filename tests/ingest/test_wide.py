"""The wide lane's analysis lane: one common time grid across raw rates, phase kept."""

from __future__ import annotations

import numpy as np
import pytest
from railvib_testkit import channel_toml, write_config
from scipy import signal

from pipeline.config import load_config
from pipeline.io.csv.writer import CsvFile, write_csv_run
from pipeline.io.registry import open_run
from pipeline.wide.lane import read_run, to_common_grid


@pytest.mark.parametrize("t0", [0.0015016, 0.0007762, 0.0013])
def test_to_common_grid_is_exact_for_band_limited_signals(t0):
    fs = 500.0
    t = t0 + np.arange(5000) / fs
    x = np.sin(2 * np.pi * 15.0 * t)
    y, t1, shift = to_common_grid(x, t0, fs)
    assert t1 * fs == pytest.approx(round(t1 * fs), abs=1e-9)
    assert 0 < shift < 1 / fs
    tt = t1 + np.arange(y.size) / fs
    assert np.max(np.abs(y - np.sin(2 * np.pi * 15.0 * tt))) < 1e-4


def test_channels_from_2_and_5_khz_loggers_keep_their_phase(tmp_path):
    """Car body at 2 kHz, equipment at 5 kHz lagging 30 deg: the analysis lane keeps the 30 deg."""
    lag = np.deg2rad(30.0)

    def sig(t, phase):
        return 0.5 * np.sin(2 * np.pi * 7.6 * t - phase) + 0.3 * np.sin(
            2 * np.pi * 3.0 * t - phase * 3 / 7.6
        )

    t2 = np.arange(40000) / 2000
    t5 = np.arange(100000) / 5000
    write_csv_run(
        tmp_path / "r",
        [CsvFile("a", t2, {"cb": sig(t2, 0.0)}), CsvFile("b", t5, {"eq": sig(t5, lag)})],
    )
    ch = channel_toml("cb", "cb", "car_body", "m/s^2", direction="lateral") + channel_toml(
        "eq", "eq", "car_body", "m/s^2", direction="vertical"
    )
    cfg = load_config(write_config(tmp_path / "c.toml", ch))
    run = read_run(open_run(tmp_path / "r", cfg), cfg).run
    cb, eq = run["cb"], run["eq"]
    fs = cb.rate_hz
    for c in (cb, eq):
        assert c.t0_s * fs == pytest.approx(round(c.t0_s * fs), abs=1e-6)  # on the common grid
    i0 = int(round((max(cb.t0_s, eq.t0_s) + 0.5) * fs))
    n = 8000
    x = cb.samples[i0 - int(round(cb.t0_s * fs)) :][:n]
    y = eq.samples[i0 - int(round(eq.t0_s * fs)) :][:n]
    f, sxy = signal.csd(x, y, fs=fs, nperseg=2000)
    k = int(np.argmax(np.abs(sxy)))
    assert f[k] == pytest.approx(7.6, abs=0.3)
    assert np.degrees(np.angle(sxy[k])) == pytest.approx(-30.0, abs=0.5)
