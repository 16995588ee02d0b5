"""The wide lane's and the analysis stage's faster paths give the slow paths' values.

Each fast path (shared filter designs, float32 segment transforms, the
regridder's ordered-block path, the vectorised half-cycle argmax, comfort's
one-pass statistics) is checked against an independent computation: scipy
in float64, a Python loop, or the textbook formula.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from model import spectral
from pipeline.analysis.comfort import running_rms, weighted_stats
from pipeline.analysis.hunting import half_cycle_peaks, segment_argmax
from pipeline.dsp.decimate import StreamDecimator, cascade_design
from pipeline.dsp.filters import bandpass_sos
from pipeline.dsp.welch import WelchAccumulator
from pipeline.wide.grid import Regridder


def test_decimators_of_one_rate_share_a_design_but_not_their_state() -> None:
    rng = np.random.default_rng(11)
    x, y = rng.normal(size=20_000), rng.normal(size=20_000)
    a, b = StreamDecimator(2000.0, 500.0), StreamDecimator(2000.0, 500.0)
    assert cascade_design(2000.0, 500.0) is cascade_design(2000.0, 500.0)
    ya = a.process(x)
    yb = b.process(y)  # b's state must not have seen x
    fresh = StreamDecimator(2000.0, 500.0).process(y)
    np.testing.assert_array_equal(yb, fresh)
    # and a's output is the textbook cascade: sosfilt stage by stage from the steady state
    ref = x
    for sos, r in zip(a.sos, a.stage_factors, strict=True):
        zi = signal.sosfilt_zi(sos) * ref[0]
        ref = signal.sosfilt(sos, ref, zi=zi)[0][::r]
    ref[: a.settle_samples] = np.nan
    np.testing.assert_allclose(ya, ref, rtol=0, atol=1e-12, equal_nan=True)


def test_shared_band_pass_design_is_a_copy() -> None:
    s1 = bandpass_sos([0.5, 15.0], 500.0)
    s1[:] = 0.0  # a caller scribbling on its copy must not change the next one
    s2 = bandpass_sos([0.5, 15.0], 500.0)
    assert np.all(np.abs(s2[:, 3]) == 1.0)  # a0 of every section stays 1


def test_float32_welch_stays_within_1e5_of_scipy_float64_80_db_down() -> None:
    rng = np.random.default_rng(5)
    fs, n = 2000.0, 200_000
    t = np.arange(n) / fs
    # a 1 m/s^2 line at 49 Hz over a floor 80 dB (power) below it
    x = np.sin(2 * np.pi * 49.0 * t) + 1e-4 * rng.normal(size=n)
    acc = WelchAccumulator(fs, 0.5, dtype=spectral.FAST_DTYPE)
    for b in np.array_split(x, 17):
        acc.update(b)
    f, p, _ = acc.result()
    fr, pr = signal.welch(x, fs, nperseg=4000, noverlap=2000)
    np.testing.assert_allclose(f, fr)
    line = np.argmin(np.abs(f - 49.0))
    assert p[line] == pytest.approx(pr[line], rel=1e-5)
    floor = (f > 100.0) & (f < 900.0)  # the noise floor, far from the line's leakage
    np.testing.assert_allclose(p[floor], pr[floor], rtol=1e-2)
    # float64 (the default) stays scipy's to rounding
    acc64 = WelchAccumulator(fs, 0.5)
    acc64.update(x)
    np.testing.assert_allclose(acc64.result()[1], pr, rtol=1e-10)


def test_regridder_counts_the_same_in_order_and_out_of_order_blocks() -> None:
    rate = 1000.0
    t = (np.arange(10_000) * 1e6).astype(np.int64)
    v = np.arange(10_000, dtype=float)
    t_dup = t.copy()
    t_dup[5000] = t_dup[4999]  # one duplicated stamp, at a block boundary
    for times, dup in ((t, 0), (t_dup, 1)):
        g = Regridder("x", rate)
        out = np.concatenate([g.push(times[:5000], v[:5000]), g.push(times[5000:], v[5000:])])
        assert g.stats.n_duplicate == dup
        assert out.size == 10_000 and np.isnan(out).sum() == dup  # the dropped sample is a gap
        assert g.measured_rate_hz() == pytest.approx(rate, rel=1e-12)
    # a gap inside an ordered block: counted with its length
    g = Regridder("x", rate)
    keep = np.r_[0:3000, 3010:10_000]
    out = g.push(t[keep], v[keep])
    assert (g.stats.gap_count, g.stats.gap_samples) == (1, 10)
    assert np.isnan(out[3000:3010]).all() and out.size == 10_000


def test_segment_argmax_is_the_first_maximum_of_each_range() -> None:
    rng = np.random.default_rng(3)
    x = rng.integers(0, 5, size=5000).astype(float)  # many ties: the first must win
    starts = np.sort(rng.choice(np.arange(1, 4900), size=400, replace=False))
    stop = 4950
    got = segment_argmax(x, starts, stop)
    ends = np.append(starts[1:], stop)
    want = [s + int(np.argmax(x[s:e])) for s, e in zip(starts, ends, strict=True)]
    np.testing.assert_array_equal(got, want)


def test_half_cycle_peaks_of_a_known_sine() -> None:
    fs, f = 500.0, 5.0
    t = np.arange(int(10 * fs)) / fs
    x = 2.0 * np.sin(2 * np.pi * f * t + 0.3)
    idx, val = half_cycle_peaks(x, 0.1)
    # complete half-cycles only: 2 f T - 1 of them, each extreme at +-2 within sampling
    assert idx.size == int(2 * f * 10) - 1
    np.testing.assert_allclose(np.abs(val), 2.0, rtol=2e-3)
    assert np.all(np.sign(val[1:]) == -np.sign(val[:-1]))
    # at the sine's crests: phase 2 pi f t + 0.3 = pi / 2 + k pi
    crest_t = (np.pi / 2 + np.pi * np.arange(-1, 2 * f * 10 + 1) - 0.3) / (2 * np.pi * f)
    nearest = np.min(np.abs(t[idx][:, None] - crest_t[None, :]), axis=1)
    assert nearest.max() <= 0.5 / fs + 1e-12


def test_weighted_stats_against_the_textbook_formulas_with_a_gap() -> None:
    rng = np.random.default_rng(9)
    fs = 100.0
    x = rng.normal(size=6000)
    x[2210:2230] = np.nan
    st = weighted_stats(x, fs, window_s=5.0)
    fin = x[np.isfinite(x)]
    assert st.a_w_rms == pytest.approx(np.sqrt(np.mean(fin**2)), rel=1e-12)
    assert st.vdv == pytest.approx((np.sum(fin**4) / fs) ** 0.25, rel=1e-12)
    assert st.crest == pytest.approx(np.max(np.abs(fin)) / st.a_w_rms, rel=1e-12)
    # 5 s windows: 12 of 500 samples, the one holding the gap left out
    w = [x[i : i + 500] for i in range(0, 6000, 500)]
    rms5 = [np.sqrt(np.mean(b**2)) for b in w if np.isfinite(b).all()]
    np.testing.assert_allclose(st.rms5, rms5, rtol=1e-12)
    assert st.a_w95 == pytest.approx(np.percentile(rms5, 95.0), rel=1e-12)
    # MTVV: the largest 1 s running rms over windows without a gap, by a plain loop
    n = 100
    rr = [
        np.sqrt(np.mean(x[e - n + 1 : e + 1] ** 2))
        for e in range(n - 1, x.size)
        if np.isfinite(x[e - n + 1 : e + 1]).all()
    ]
    assert st.mtvv == pytest.approx(max(rr), rel=1e-9)
    assert st.mtvv == pytest.approx(np.nanmax(running_rms(x, fs)), rel=1e-12)


def test_wide_lane_results_do_not_depend_on_its_block_size(tmp_path, monkeypatch) -> None:
    from railvib_testkit import channel_toml, write_config

    from pipeline.config import load_config
    from pipeline.io.csv.writer import CsvFile, write_csv_run
    from pipeline.io.registry import open_run
    from pipeline.wide import lane

    rng = np.random.default_rng(4)
    t2 = np.arange(60_000) / 2000
    keep = np.r_[0:21_000, 21_500:60_000]  # a 0.25 s gap: filters restart, segments skip
    write_csv_run(
        tmp_path / "r",
        [CsvFile("a", t2[keep], {"bf": rng.normal(size=keep.size)})],
    )
    ch = channel_toml("bf", "bf", "bogie_frame", "m/s^2", direction="lateral", bogie=1)
    cfg = load_config(write_config(tmp_path / "c.toml", ch))
    src = open_run(tmp_path / "r", cfg)
    blocks = [
        replace(b, t_ns=b.t_ns[i : i + 3000], values=b.values[i : i + 3000])
        for b in src.blocks()
        for i in range(0, b.values.size, 3000)
    ]
    assert len(blocks) == 20
    src.blocks = lambda: iter(blocks)  # the reader's blocks cut small: 3000 samples each
    results = []
    for block in (1 << 10, 1 << 14, 1 << 20):  # each block at once, ~5 together, all at the end
        monkeypatch.setattr(lane, "LANE_BLOCK", block)
        results.append(lane.read_run(src, cfg))
    small, _, large = results
    np.testing.assert_array_equal(small.run["bf"].samples, large.run["bf"].samples)
    # the PSD's sums are added in another order (float64 rounding, 1e-16)
    np.testing.assert_allclose(small.spectra["bf"].psd, large.spectra["bf"].psd, rtol=1e-12)
    np.testing.assert_array_equal(small.envelopes["bf"].hi, large.envelopes["bf"].hi)
    assert small.run.quality == large.run.quality == results[1].run.quality
    np.testing.assert_array_equal(results[1].run["bf"].samples, large.run["bf"].samples)
    assert small.run.quality[0].gap_count == 1
    assert np.isnan(small.run["bf"].samples).any()  # the gap reached the analysis lane
