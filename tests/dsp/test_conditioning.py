"""Conditioning: streaming decimation, Welch accumulators, zero-phase band-pass."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.dsp.decimate import (
    StreamDecimator,
    decimate,
)
from pipeline.dsp.filters import bandpass, check_band
from pipeline.dsp.gaps import finite_runs
from pipeline.dsp.welch import WelchAccumulator
from pipeline.errors import InputError


def _sine(fs: float, dur_s: float, f: float, amp: float = 1.0) -> np.ndarray:
    t = np.arange(int(round(dur_s * fs))) / fs
    return amp * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("rate_in", [2000.0, 5000.0, 1000.0])
def test_blocks_equal_whole(rate_in: float) -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=int(rate_in * 20))
    x[int(rate_in * 7) : int(rate_in * 7.5)] = np.nan
    whole = decimate(x, rate_in, 500.0)
    d = StreamDecimator(rate_in, 500.0)
    cuts = np.sort(rng.integers(0, x.size, 40))
    parts = [d.process(b) for b in np.split(x, cuts)] + [d.flush()]
    blocks = np.concatenate(parts)
    assert blocks.shape == whole.shape == (int(np.ceil(x.size / (rate_in / 500))),)
    np.testing.assert_array_equal(np.isnan(blocks), np.isnan(whole))
    np.testing.assert_allclose(blocks, whole, rtol=0, atol=1e-12, equal_nan=True)


def test_gap_gives_nan_only_around_gap_and_right_amplitude() -> None:
    fs, fo, amp, f = 2000.0, 500.0, 3.0, 7.0
    x = _sine(fs, 40.0, f, amp)
    x[int(20 * fs) : int(21 * fs)] = np.nan  # 1 s dropout
    d = StreamDecimator(fs, fo)
    y = d.process(x)
    t = np.arange(y.size) / fo
    settle_s = d.settle_samples / fo
    nan_t = t[np.isnan(y)]
    inside = ((nan_t >= 20.0 - 1e-9) & (nan_t < 21.0 + settle_s + 1e-9)) | (nan_t < settle_s)
    assert inside.all(), nan_t[~inside]
    assert np.isnan(y[(t >= 20.0) & (t < 21.0)]).all()
    assert settle_s < 0.3  # the restart costs well under a second
    ref = amp * np.sin(2 * np.pi * f * (t - d.delay_s))
    ok = np.isfinite(y)
    assert np.max(np.abs(y[ok] - ref[ok])) < 1e-3 * amp
    # amplitude after the gap (1 s after) is the amplitude before it
    after = y[(t > 22) & (t < 30)]
    assert np.max(np.abs(after)) == pytest.approx(amp, rel=1e-3)


def test_anti_alias_rejects_what_would_fold_into_the_band() -> None:
    fs = 2000.0
    for f_alias in (260.0, 490.0, 740.0):  # fold to 240, 10, 240 Hz at 500 Hz
        y = decimate(_sine(fs, 10.0, f_alias), fs, 500.0)
        assert np.nanmax(np.abs(y[1000:])) < 1e-4, f_alias
    # pass band flat to 0.01 dB up to 0.4 * 500 = 200 Hz
    for f in (1.0, 15.0, 100.0, 190.0):
        y = decimate(_sine(fs, 10.0, f), fs, 500.0)
        rms = np.sqrt(np.mean(y[1000:] ** 2))
        assert rms * np.sqrt(2) == pytest.approx(1.0, abs=2e-3), f


def test_non_integer_ratio_names_both_rates() -> None:
    with pytest.raises(InputError, match=r"rate_in_hz=5000.*rate_out_hz=400"):
        StreamDecimator(5000.0, 400.0)
    with pytest.raises(InputError, match="rate_out_hz"):
        StreamDecimator(2000.0, -1.0)


def test_identity_ratio_passes_samples_through() -> None:
    x = np.array([1.0, 2.0, np.nan, 4.0])
    np.testing.assert_array_equal(StreamDecimator(500.0, 500.0).process(x), x)


def test_welch_accumulator_matches_scipy_blockwise() -> None:
    rng = np.random.default_rng(2)
    fs = 2000.0
    x = rng.normal(size=50_000) + _sine(fs, 25.0, 49.0, 0.5)
    acc = WelchAccumulator(fs, 0.5)
    for b in np.split(x, np.sort(rng.integers(0, x.size, 30))):
        acc.update(b)
    f, p, n = acc.result()
    fr, pr = signal.welch(x, fs, nperseg=4000, noverlap=2000)
    np.testing.assert_allclose(f, fr)
    np.testing.assert_allclose(p, pr, rtol=1e-10)
    assert n == (x.size - 4000) // 2000 + 1
    assert acc.bin_width_hz == 0.5


def test_welch_skips_and_counts_gap_segments() -> None:
    fs = 1000.0
    x = np.random.default_rng(3).normal(size=20_000)
    x[5000] = np.nan
    acc = WelchAccumulator(fs, 1.0)  # 1000-sample segments, step 500
    acc.update(x)
    _, p, n = acc.result()
    assert acc.n_skipped == 2  # segments starting at 4500 and 5000
    assert n == 39 - 2
    assert np.isfinite(p).all()
    empty = WelchAccumulator(fs, 1.0)
    empty.update(x[:10])
    assert empty.result()[2] == 0 and np.isnan(empty.result()[1]).all()


def test_sine_psd_integral_is_half_amplitude_squared_and_parseval() -> None:
    fs, amp, f0 = 500.0, 2.5, 7.6
    acc = WelchAccumulator(fs, 0.1)
    acc.update(_sine(fs, 200.0, f0, amp))
    f, p, _ = acc.result()
    df = f[1] - f[0]
    assert f[np.argmax(p)] == pytest.approx(f0, abs=df)
    assert np.sum(p) * df == pytest.approx(amp**2 / 2, rel=1e-3)
    sigma = 1.7
    noise = np.random.default_rng(4).normal(scale=sigma, size=200_000)
    acc = WelchAccumulator(fs, 1.0)
    acc.update(noise)
    f, p, _ = acc.result()
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(sigma**2, rel=0.02)


def test_bandpass_zero_phase_and_gap_split() -> None:
    fs = 500.0
    t = np.arange(int(60 * fs)) / fs
    x = np.sin(2 * np.pi * 5.0 * t) + 3.0  # offset removed, in-band sine kept in phase
    x[10000:10500] = np.nan
    y = bandpass(x, fs, (0.5, 15.0))
    assert np.isnan(y[10000:10500]).all()
    core = slice(2500, 7500)  # 5 s from the edges: the 0.5 Hz edge transient has decayed
    np.testing.assert_allclose(y[core], np.sin(2 * np.pi * 5.0 * t[core]), atol=2e-3)
    assert finite_runs(x) == [(0, 10000), (10500, x.size)]


def test_band_above_nyquist_is_an_error() -> None:
    with pytest.raises(InputError, match=r"Nyquist frequency 100 Hz of rate_hz=200"):
        check_band((0.5, 120.0), 200.0)
    with pytest.raises(InputError, match="low < high"):
        check_band((5.0, 1.0), 200.0)


def test_zero_phase_bandpass_is_minus_3_db_at_its_edges() -> None:
    from pipeline.dsp.filters import bandpass_sos

    for band in ((0.5, 10.0), (5.6, 9.6), (0.5, 15.0)):
        _, h = signal.sosfreqz(bandpass_sos(band, 500.0), worN=list(band), fs=500.0)
        np.testing.assert_allclose(20 * np.log10(np.abs(h) ** 2), -3.01, atol=0.02)
