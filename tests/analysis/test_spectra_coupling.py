"""Spectra, peaks and labels; coupling recovered from known systems."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from railsynth_helpers import FS, base_excited_response, transmissibility
from railvib_testkit import DIAMOND, config_tables
from scipy import signal

from model.seed import example_converter, example_vehicle
from pipeline.analysis.coupling import coupling_at, cross_spectrum, frequency_list, wrap_phase_deg
from pipeline.analysis.spectra import (
    Spectrum,
    band_amplitude,
    label_candidates,
    label_frequency,
    pick_peaks,
    welch_psd,
)
from pipeline.config import parse_config
from pipeline.types import Channel


def test_sine_psd_peak_amplitude_and_parseval() -> None:
    rng = np.random.default_rng(20)
    t = np.arange(int(200 * FS)) / FS
    x = 2.0 * np.sin(2 * np.pi * 6.8 * t) + 0.7 * np.sin(2 * np.pi * 8.5 * t)
    x += 0.05 * rng.normal(size=t.size)
    f, p, n, res = welch_psd(x, FS, 0.1)
    assert n == 39 and res == pytest.approx(0.1)
    df = f[1] - f[0]
    assert np.sum(p) * df == pytest.approx(np.var(x), rel=0.01)  # Parseval
    assert band_amplitude(f, p, 6.8, res) == pytest.approx(2.0, rel=0.01)
    spec = Spectrum("cb", 0, 0.0, 200.0, f, p, n, res)
    peaks = pick_peaks(spec, (0.5, 15.0), 5, 6.0, [("suspension", 6.8), ("carbody_mode", 8.4)])
    assert [(pk.rank, pk.label) for pk in peaks[:2]] == [(1, "suspension"), (2, "carbody_mode")]
    assert peaks[0].frequency_hz == pytest.approx(6.8, abs=0.02)
    assert peaks[1].amplitude_ms2 == pytest.approx(0.7, rel=0.02)


def test_short_stretch_keeps_grid_and_reports_resolution() -> None:
    t = np.arange(int(4 * FS)) / FS
    f, p, n, res = welch_psd(3.0 * np.sin(2 * np.pi * 7.6 * t), FS, 0.1, min_segments=3)
    assert f[1] - f[0] == pytest.approx(0.1) and n == 3
    assert res == pytest.approx(FS / 1000)  # 2 s segments
    assert band_amplitude(f, p, 7.6, res) == pytest.approx(3.0, rel=0.03)


def test_gap_segments_skipped_not_interpolated() -> None:
    x = np.random.default_rng(21).normal(size=int(100 * FS))
    x[int(50 * FS)] = np.nan
    _, p, n, _ = welch_psd(x, FS, 0.1)
    assert n == 17 and np.isfinite(p).all()


def test_labels_and_candidates() -> None:
    assert label_frequency(6.9, [("hunting", 7.6), ("suspension", 6.8)], 0.3) == "suspension"
    assert label_frequency(5.0, [("hunting", 7.6)], 0.3) is None
    cfg = parse_config(_cfg_dict())
    cb = Channel(
        "cb_lat", "car_body", np.zeros(10), FS, direction="lateral", at_equipment="converter"
    )
    cands = dict((k, v) for k, v in label_candidates(cb, cfg, 7.6))
    assert cands["hunting"] == 7.6 and cands["carbody_mode"] == 8.5
    # 14 mounts x 412 N/mm under 3155 kg: the seed's 6.8 Hz
    assert cands["suspension"] == pytest.approx(6.8, abs=0.05)
    bf = Channel("bf", "bogie_frame", np.zeros(10), FS, direction="lateral", bogie=1)
    assert label_candidates(bf, cfg, 7.6) == [("hunting", 7.6)]


def test_delayed_sine_equipment_lagging_has_negative_phase() -> None:
    fs, f0, tau = FS, 6.8, 0.02
    t = np.arange(int(120 * fs)) / fs
    rng = np.random.default_rng(22)
    x = np.sin(2 * np.pi * f0 * t) + 0.02 * rng.normal(size=t.size)
    y = 3.0 * np.sin(2 * np.pi * f0 * (t - tau)) + 0.02 * rng.normal(size=t.size)
    cs = cross_spectrum(x, y, fs, 0.1)
    c = coupling_at(cs, f0, "converter", "lateral", 0, "suspension")
    assert c.phase_deg == pytest.approx(-360 * f0 * tau, abs=0.5)  # -49 deg: lagging
    assert c.ratio == pytest.approx(3.0, rel=1e-3) and c.coherence > 0.999
    assert c.cb_amplitude_ms2 == pytest.approx(1.0, rel=0.01)
    assert c.equipment_amplitude_ms2 == pytest.approx(3.0, rel=0.01)
    _, ref = signal.csd(x, y, fs, nperseg=5000, noverlap=2500)
    np.testing.assert_allclose(cs.sxy, ref, rtol=1e-10)


@pytest.mark.parametrize(("fn", "zeta"), [(6.8, 0.1), (9.0, 0.05)])
def test_base_excited_1dof_transmissibility_recovered(fn: float, zeta: float) -> None:
    rng = np.random.default_rng(23)
    n = int(300 * FS)
    sos = signal.butter(4, [0.5, 20.0], btype="bandpass", fs=FS, output="sos")
    base = signal.sosfilt(sos, rng.normal(size=n))  # broadband car-body acceleration
    resp = base_excited_response(base, fn, zeta)
    resp += 0.05 * np.std(resp) * rng.normal(size=n)  # sensor noise on the equipment
    cs = cross_spectrum(base, resp, FS, 0.1)
    for f in (2.0, 0.8 * fn, fn, 1.2 * fn, 12.0):
        c = coupling_at(cs, f, "e", "lateral", 0, "peak")
        tr = transmissibility(c.frequency_hz, fn, zeta)
        assert c.ratio == pytest.approx(abs(tr), rel=0.03), f
        assert c.phase_deg == pytest.approx(math.degrees(np.angle(tr)), abs=3.0), f
        assert c.coherence > 0.9
    # above resonance the mass lags: negative phase, approaching -180 deg
    assert coupling_at(cs, 2 * fn, "e", "lateral", 0, "peak").phase_deg < -90


def test_phase_wrap_and_frequency_list() -> None:
    assert wrap_phase_deg(-180.0) == 180.0 and wrap_phase_deg(190.0) == -170.0
    out = frequency_list(7.6, [("peak", 7.62), ("suspension", 6.8), ("peak", 6.85)], 0.2)
    assert out == [("hunting", 7.6), ("suspension", 6.8)]


def _cfg_dict() -> dict:
    diamond = replace(DIAMOND, damping_ratio=0.05)
    return config_tables(example_vehicle(modes=(diamond,)), (example_converter(),))
