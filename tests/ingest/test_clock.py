"""A channel's sample clock: drift re-timed by a straight-line fit, irregular stamps band-limited.

Known truth: each signal is a sum of sines evaluated at the true sample times,
so the value at any grid time is known in closed form; amplitudes are read
by least squares against that closed form.
"""

from __future__ import annotations

import numpy as np
import pytest
from railvib_testkit import G0, channel_toml, write_config

from pipeline.config import load_config
from pipeline.dsp.interp import CUBIC_VALID_FRACTION, LINEAR_VALID_FRACTION, cubic_at
from pipeline.io.csv.writer import CsvFile, write_csv_run
from pipeline.io.registry import open_run
from pipeline.wide.lane import read_run

CH = channel_toml(
    "bf1_lat", "bf1_lat", "bogie_frame", "g", direction="lateral", bogie=1
) + channel_toml("cb_lat", "cb_lat", "car_body", "g", direction="lateral")


def _read(tmp_path, t: np.ndarray, x: np.ndarray):
    write_csv_run(tmp_path / "r", [CsvFile("a", t, {"bf1_lat": x, "cb_lat": x})])
    cfg = load_config(write_config(tmp_path / "c.toml", CH))
    return read_run(open_run(tmp_path / "r", cfg), cfg).run


def _gain_db(t: np.ndarray, y: np.ndarray, f_hz: float) -> float:
    """Amplitude (dB re 1) of the ``f_hz`` sine in ``y`` at times ``t`` (least squares, with phase)."""
    ok = np.isfinite(y)
    a = np.column_stack([np.sin(2 * np.pi * f_hz * t[ok]), np.cos(2 * np.pi * f_hz * t[ok])])
    c, *_ = np.linalg.lstsq(a, y[ok], rcond=None)
    return 20 * np.log10(np.hypot(*c))


def _sines(t: np.ndarray, freqs) -> np.ndarray:
    return sum(np.sin(2 * np.pi * f * t + 0.3 * i) for i, f in enumerate(freqs))


def test_a_clock_60_ppm_slow_is_retimed_not_interpolated(tmp_path):
    fs = 500.0 * (1 - 60e-6)  # 499.97 Hz against its stamps, stamped in microseconds
    t = np.round(np.arange(int(120 * fs)) / fs * 1e6) / 1e6
    run = _read(tmp_path, t, _sines(t, (50.0, 100.0)))
    q = {r.channel: r for r in run.quality}["bf1_lat"]
    issues = " ".join(q.issues)
    assert "clock 60 ppm slow" in issues and "irregular" not in issues, issues
    assert q.rate_hz == pytest.approx(fs, rel=1e-7) and q.gap_count == 0
    ch = run["bf1_lat"]
    ts = ch.times_s + t[0]  # the grid on the stamps' clock
    for f in (50.0, 100.0):  # linear interpolation cost 0.3 dB at 50 Hz, 1.1 dB at 100 Hz
        assert abs(_gain_db(ts, ch.samples / G0, f)) < 0.02, f
    # aligned at the end of two minutes too (a 60 ppm count error is 7.2 ms there, 3.6 samples)
    # (the last 10 samples, the resampling filter's half-length, lean on the end padding)
    tail = (ts > 110) & (np.arange(ts.size) < ts.size - 10)
    err = ch.samples[tail] / G0 - _sines(ts[tail], (50.0, 100.0))
    assert np.nanmax(np.abs(err)) < 0.02


def test_a_nominal_rate_within_the_fits_uncertainty_is_kept_exactly(tmp_path):
    t = np.round(np.arange(60_000) / 500.0 * 1e6) / 1e6  # 500 Hz stamped in microseconds
    run = _read(tmp_path, t, _sines(t, (10.0,)))
    q = {r.channel: r for r in run.quality}["bf1_lat"]
    assert q.rate_hz == 500.0 and not any("ppm" in i for i in q.issues)


def test_irregular_stamps_are_resampled_band_limited_with_the_valid_band_said(tmp_path):
    rng = np.random.default_rng(7)
    dt = 0.005 * (1 + 0.3 * rng.uniform(-1, 1, 24_000))  # a 200 Hz phone, +-30 % jitter
    t = np.cumsum(dt)
    f = 20.0  # f h = 0.1: linear interpolation loses up to 0.44 dB here
    run = _read(tmp_path, t, _sines(t, (f,)))
    q = {r.channel: r for r in run.quality}["bf1_lat"]
    issues = " ".join(q.issues)
    band = CUBIC_VALID_FRACTION / np.median(dt)
    assert "irregular sampling" in issues and f"valid to {band:.3g} Hz" in issues, issues
    ch = run["bf1_lat"]
    assert ch.valid_band_hz == pytest.approx(band, rel=1e-4)
    ts = ch.times_s + t[0]
    assert abs(_gain_db(ts, ch.samples / G0, f)) < 0.05
    err = ch.samples / G0 - _sines(ts, (f,))
    assert np.sqrt(np.nanmean(err**2)) < 0.01  # linear: ~0.04


def test_cubic_interpolation_gain_matches_its_closed_form():
    # regular samples h = 1 apart, read at the midpoints: gain (9 cos(pi f) - cos(3 pi f)) / 8
    k = np.arange(400.0)
    g = k[10:-10] + 0.5
    for fh in (LINEAR_VALID_FRACTION, CUBIC_VALID_FRACTION, 0.25):
        y = cubic_at(k, np.cos(2 * np.pi * fh * k), g, 3.0)
        want = (9 * np.cos(np.pi * fh) - np.cos(3 * np.pi * fh)) / 8
        np.testing.assert_allclose(y, want * np.cos(2 * np.pi * fh * g), atol=1e-12)
    # at the stated edge of the valid band the loss is 0.1 dB
    fh = CUBIC_VALID_FRACTION
    assert 20 * np.log10((9 * np.cos(np.pi * fh) - np.cos(3 * np.pi * fh)) / 8) == pytest.approx(
        -0.1, abs=0.002
    )
    # a gap stays a gap
    kk = np.array([0.0, 1, 2, 3, 10, 11, 12])
    assert np.isnan(cubic_at(kk, kk, np.array([5.0]), 3.0)).all()


def test_a_sample_that_ends_a_gap_keeps_its_value() -> None:
    # the last node ends a gap: it is data, not part of the gap (the grid counts it as data)
    k = np.array([0.0, 1.0, 5.0])
    out = cubic_at(k, np.array([1.0, 2.0, 3.0]), np.arange(6.0), 2.0)
    np.testing.assert_array_equal(out[[0, 1, 5]], [1.0, 2.0, 3.0])
    assert np.isnan(out[2:5]).all()
