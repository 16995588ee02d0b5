"""The one Welch / CSD kernel (``model.spectral``): scipy's estimator, its sign, gaps, scaling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from model import spectral

FS = 500.0


def test_psd_and_csd_equal_scipy_on_gap_free_data(rng):
    x = rng.normal(size=40_000)  # 80 s: well over one batch of segments
    y = np.convolve(x, [0.2, 0.5, 0.3], mode="same") + 0.1 * rng.normal(size=x.size)
    est = spectral.welch(x, y, fs=FS, bin_width_hz=0.5)
    nper = 1000
    f, pxx = signal.welch(x, FS, "hann", nper, nper // 2)
    _, pyy = signal.welch(y, FS, "hann", nper, nper // 2)
    _, pxy = signal.csd(x, y, FS, "hann", nper, nper // 2)
    np.testing.assert_allclose(est.freqs_hz, f)
    np.testing.assert_allclose(est.sxx, pxx, rtol=1e-10)
    np.testing.assert_allclose(est.syy, pyy, rtol=1e-10)
    np.testing.assert_allclose(est.sxy, pxy, rtol=1e-9, atol=1e-12 * np.abs(pxy).max())
    assert est.n_segments == (x.size - nper) // (nper // 2) + 1
    assert est.resolution_hz == pytest.approx(0.5)


def test_a_delayed_copy_has_negative_phase_minus_360_f_tau():
    # y(t) = x(t - tau): S_xy = conj(X) Y has angle -2 pi f tau (y lags x)
    tau_s, f0 = 0.012, 7.0
    t = np.arange(int(60 * FS)) / FS
    x = np.sin(2 * np.pi * f0 * t)
    y = np.sin(2 * np.pi * f0 * (t - tau_s))
    est = spectral.welch(x, y, fs=FS, bin_width_hz=0.25)
    k = int(np.argmin(np.abs(est.freqs_hz - f0)))
    assert np.degrees(np.angle(est.sxy[k])) == pytest.approx(-360 * f0 * tau_s, abs=0.5)


def test_a_sine_of_amplitude_a_has_power_a2_over_2():
    amp, f0 = 3.0, 9.3
    t = np.arange(int(120 * FS)) / FS
    est = spectral.welch(amp * np.sin(2 * np.pi * f0 * t), fs=FS, bin_width_hz=0.2)
    df = est.freqs_hz[1] - est.freqs_hz[0]
    assert np.sum(est.sxx) * df == pytest.approx(amp**2 / 2, rel=1e-3)
    assert est.freqs_hz[np.argmax(est.sxx)] == pytest.approx(f0, abs=0.2)


def test_segments_lie_inside_each_finite_stretch_from_its_own_start(rng):
    x = rng.normal(size=20_000)
    nper, step = 500, 250
    gappy = x.copy()
    gappy[:37] = np.nan  # a decimator's settling at the start
    gappy[5_100] = np.nan  # one bad sample
    est = spectral.welch(gappy, fs=FS, bin_width_hz=1.0)
    # by hand: each stretch [37, 5100) and [5101, 20000) holds segments from its first sample
    keep = [
        a + k * step
        for a, b in ((37, 5_100), (5_101, 20_000))
        for k in range((b - a - nper) // step + 1)
    ]
    assert est.n_segments == len(keep) == 19 + 58
    win = signal.get_window("hann", nper)
    segs = np.stack([x[s : s + nper] - x[s : s + nper].mean() for s in keep])
    p = np.mean(np.abs(np.fft.rfft(segs * win, axis=1)) ** 2, axis=0)
    np.testing.assert_allclose(est.sxx, p * spectral.density_scale(win, FS, nper), rtol=1e-10)
    # a fixed stride from sample 0 would have lost the first segment and one after the gap
    sums = spectral.spectral_sums(gappy, None, win, step, nper)
    assert sums.n_skipped == (x.size - nper) // step + 1 - len(keep)


def test_a_record_just_over_one_segment_after_settling_gets_its_spectrum():
    """12.4 s gap-free at 500 Hz with 0.2 s of settling NaN: one whole 10 s segment (0.1 Hz)."""
    fs = 500.0
    x = np.random.default_rng(4).normal(size=int(12.4 * fs))
    x[:100] = np.nan
    est = spectral.welch(x, fs=fs, bin_width_hz=0.1)
    assert est.n_segments == 1 and np.isfinite(est.sxx).all()


def test_block_wise_accumulation_equals_the_whole_record_with_gaps(rng):
    from pipeline.dsp.welch import WelchAccumulator

    x = rng.normal(size=30_000)
    x[:120] = np.nan
    x[9_000:9_050] = np.nan
    x[17_777] = np.nan
    whole = spectral.welch(x, fs=FS, bin_width_hz=1.0)
    acc = WelchAccumulator(FS, 1.0)
    for i in range(0, x.size, 1_234):
        acc.update(x[i : i + 1_234])
    _, p, n = acc.result()
    assert n == whole.n_segments
    np.testing.assert_allclose(p, whole.sxx, rtol=1e-10)


def test_a_short_record_gets_shorter_zero_padded_segments():
    x = np.random.default_rng(3).normal(size=1200)  # 2.4 s, 0.1 Hz bins would need 10 s
    est = spectral.welch(x, fs=FS, bin_width_hz=0.1, min_segments=3)
    assert est.n_segments == 3
    assert est.freqs_hz[1] == pytest.approx(0.1)  # grid kept
    assert est.resolution_hz == pytest.approx(FS / 600)  # resolution coarsened


def test_no_usable_segment_gives_nan_not_zero():
    est = spectral.welch(np.full(5000, np.nan), fs=FS, bin_width_hz=1.0)
    assert est.n_segments == 0 and np.isnan(est.sxx).all()


def test_multichannel_cross_spectral_matrix_equals_pairwise_scipy(rng):
    a = rng.normal(size=10_000)
    b = 0.5 * a + rng.normal(size=a.size)
    spec, freqs, win, scale = spectral.multichannel_ffts([a, b], FS, 500, (1.0, 20.0))
    s_ab = np.mean(np.conj(spec[:, 0]) * spec[:, 1], axis=0) * scale
    f, pab = signal.csd(a, b, FS, "hann", 500, 250)
    sel = (f >= 1.0) & (f <= 20.0)
    np.testing.assert_allclose(freqs, f[sel])
    np.testing.assert_allclose(s_ab, pab[sel], rtol=1e-9)


def test_hann_enbw_is_one_and_a_half_bins():
    win = spectral.window(1000)
    assert spectral.enbw_hz(win, FS) == pytest.approx(1.5 * FS / 1000, rel=1e-12)


@pytest.mark.parametrize(
    ("fs", "bw", "match"),
    [(500.0, 100.0, "too coarse"), (500.0, 0.0, "bin_width_hz"), (-1.0, 1.0, "rate_hz")],
)
def test_impossible_segment_lengths_name_the_parameter(fs, bw, match):
    with pytest.raises(spectral.SpectralParameterError, match=match):
        spectral.segment_length(fs, bw)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("gappy", [False, True])
def test_unstacked_records_give_the_stacked_segments_to_the_bit(rng, dtype, gappy):
    """A float32 and a float64 record, not stacked: the segments of the stacked pair.

    The reference is the stacked pair's gather (``np.vstack``, then the segments by index
    or as strided views, in ``dtype``); the records are no longer stacked (two whole-record
    copies), and the batch keeps the gather's memory layout, so its means round alike.
    """
    x = rng.normal(size=40_000).astype(np.float32)
    y = rng.normal(size=40_000)
    if gappy:
        x[5_000:5_300] = np.nan
        y[22_222] = np.nan
    nseg, step = 1_000, 500
    win = spectral.window(nseg)
    stacked = np.vstack([x, y])
    starts, _ = spectral.segment_starts(np.isfinite(stacked).all(axis=0), nseg, step)
    if gappy:
        ref = np.array(stacked[:, starts[:, None] + np.arange(nseg)], dtype=dtype)
    else:  # one stretch from sample 0: the strided view of the stack
        view = np.lib.stride_tricks.sliding_window_view(stacked, nseg, axis=1)[:, ::step]
        ref = np.array(view[:, : starts.size], dtype=dtype)
    ref -= ref.mean(axis=2, keepdims=True)
    ref *= np.asarray(win, dtype=dtype)
    rfft = np.fft.rfft if dtype == np.float64 else __import__("scipy.fft").fft.rfft
    want = np.transpose(rfft(ref, n=nseg, axis=2), (1, 0, 2))
    got = np.concatenate(list(spectral.segment_ffts([x, y], win, step, nseg, dtype=dtype)))
    np.testing.assert_array_equal(got, want)
