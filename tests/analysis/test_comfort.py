"""Comfort: weightings against ISO 2631-1 tables and closed forms, Sperling, N_MV."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from pipeline.analysis.comfort import (
    WEIGHTINGS,
    nmv,
    sperling,
    sperling_factor,
    sperling_windows,
    weight,
    weighting_response,
    weighting_sos,
)
from pipeline.errors import InputError

# ISO 2631-1:1997 Table 3, weighting factors x 1000 at the one-third-octave bands
# 0.5 ... 80 Hz (nominal frequencies; the exact ones are 10^(n/10)).
BANDS_HZ = 10 ** (np.arange(-3, 20) / 10)
ISO_WK = [418, 459, 477, 482, 484, 494, 531, 631, 804, 967, 1039, 1054]
ISO_WK += [1036, 988, 902, 768, 636, 513, 405, 314, 246, 186, 132]
ISO_WD = [853, 944, 992, 1011, 1008, 968, 890, 776, 642, 512, 409, 323]
ISO_WD += [253, 202, 161, 125, 100, 80.0, 63.2, 49.4, 38.8, 29.5, 21.1]


@pytest.mark.parametrize(("name", "table"), [("Wk", ISO_WK), ("Wd", ISO_WD)])
def test_closed_form_matches_iso_2631_table(name: str, table: list[float]) -> None:
    got = np.abs(weighting_response(name, BANDS_HZ)) * 1000
    # the table is rounded to 3 digits at nominal band frequencies: 1.5 % covers both
    np.testing.assert_allclose(got, table, rtol=0.015)


def test_wb_closed_form_shape() -> None:
    h = np.abs(weighting_response("Wb", np.array([0.5, 1.0, 8.0, 80.0])))
    assert h[1] == pytest.approx(0.391, abs=0.005)  # EN 12299 K = 0.4 at low frequency
    f = np.linspace(4, 12, 801)
    peak = np.abs(weighting_response("Wb", f))
    assert f[np.argmax(peak)] == pytest.approx(8.0, abs=0.6)
    assert peak.max() == pytest.approx(1.056, abs=0.01)
    # Wp is Wd without the 0.4 Hz high-pass: equal above a few Hz, flat towards DC
    f = np.array([0.01, 0.1, 10.0])
    wp, wd = np.abs(weighting_response("Wp", f)), np.abs(weighting_response("Wd", f))
    assert wp[0] == pytest.approx(1.0, abs=1e-3) and wd[0] < 1e-3
    assert wp[2] == pytest.approx(wd[2], rel=1e-3)


@pytest.mark.parametrize("name", sorted(WEIGHTINGS))
def test_digital_filter_matches_closed_form(name: str) -> None:
    fs = 500.0
    f = np.logspace(-1, 2, 300)
    _, h = signal.sosfreqz(weighting_sos(name, fs), worN=f, fs=fs)
    err_db = 20 * np.log10(np.abs(h) / np.abs(weighting_response(name, f)))
    assert np.max(np.abs(err_db[f <= 10])) < 0.01
    assert np.max(np.abs(err_db[f <= 40])) < 0.15
    assert np.max(np.abs(err_db)) < 0.7  # to 100 Hz, inside ISO 8041's +-1 dB


@pytest.mark.parametrize(("name", "f0"), [("Wb", 6.3), ("Wd", 1.0), ("Wk", 16.0), ("Wc", 2.0)])
def test_weighted_sine_rms(name: str, f0: float) -> None:
    fs, amp = 500.0, 1.5
    t = np.arange(int(60 * fs)) / fs
    y = weight(amp * np.sin(2 * np.pi * f0 * t), fs, name)
    rms = np.sqrt(np.mean(y[int(20 * fs) :] ** 2))  # after the start-from-rest transient
    expected = abs(weighting_response(name, f0)) * amp / math.sqrt(2)
    assert rms == pytest.approx(expected, rel=2e-3)


def test_weight_is_causal_and_restarts_after_gap() -> None:
    fs = 500.0
    x = np.zeros(5000)
    x[2000] = 1.0
    y = weight(x, fs, "Wb")
    assert np.all(y[:2000] == 0.0)  # nothing before the impulse: causal
    x[3000:3100] = np.nan
    y = weight(x, fs, "Wb")
    assert np.isnan(y[3000:3100]).all() and np.isfinite(y[3100:]).all()


def test_weighting_checks() -> None:
    with pytest.raises(InputError, match=r"name='Wz' must be one of"):
        weight(np.zeros(10), 500.0, "Wz")
    with pytest.raises(InputError, match=r"f2=100 Hz is at or above the Nyquist"):
        weight(np.zeros(10), 150.0, "Wd")


def test_sperling_single_sine_closed_form() -> None:
    fs = 500.0
    t = np.arange(int(60 * fs)) / fs
    for direction, f0, amp in (("vertical", 7.6, 0.5), ("lateral", 4.0, 0.3), ("lateral", 30, 1)):
        x = amp * np.sin(2 * np.pi * f0 * t)
        b_cm = 100 * amp
        expected = 0.896 * (b_cm**3 * float(sperling_factor(f0, direction)) / f0) ** 0.1
        assert sperling(x, fs, direction) == pytest.approx(expected, rel=1e-6)
        # the classic 18 s windows agree on a steady sine on a bin of both grids
        if abs(f0 * 18 - round(f0 * 18)) < 1e-9:
            assert sperling(x, fs, direction, window_s=18.0) == pytest.approx(expected, rel=1e-6)


def test_sperling_factor_is_continuous_enough_and_windows_skip_gaps() -> None:
    for d, f_mid, f_hi in (("vertical", 5.9, 20.0), ("lateral", 5.4, 26.0)):
        lo, hi = sperling_factor(np.array([f_mid - 1e-6, f_mid + 1e-6]), d)
        assert hi == pytest.approx(lo, rel=0.05)
        assert float(sperling_factor(f_hi + 1, d)) == 1.0
    x = np.random.default_rng(0).normal(size=500 * 30)
    x[100] = np.nan
    assert sperling_windows(x, 500.0, "vertical").size == 5  # 6 windows, one with the gap
    assert math.isnan(sperling(x[:1000], 500.0, "vertical"))


def test_nmv_closed_form() -> None:
    fs = 500.0
    t = np.arange(int(300 * fs)) / fs
    ax = 0.2 * np.sin(2 * np.pi * 1.0 * t)
    ay = 0.3 * np.sin(2 * np.pi * 2.0 * t)
    az = 0.4 * np.sin(2 * np.pi * 8.0 * t)
    terms = [
        abs(weighting_response("Wd", 1.0)) * 0.2,
        abs(weighting_response("Wd", 2.0)) * 0.3,
        abs(weighting_response("Wb", 8.0)) * 0.4,
    ]
    expected = 6 * math.sqrt(sum((a / math.sqrt(2)) ** 2 for a in terms))
    assert nmv(ax, ay, az, fs) == pytest.approx(expected, rel=5e-3)
    assert math.isnan(nmv(ax[:100], ay, az, fs))
