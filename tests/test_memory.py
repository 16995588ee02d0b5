"""Long runs in bounded memory: the analysis lane is stored once, float32, and analysed per channel.

The bound tested: the memory the analysis stage allocates beyond its input
grows, per sample of the run, by at most :data:`COPIES_BOUND` float64 copies of
*one* channel (a whole-run float64 copy of every channel, as the stage made
before it worked channel by channel, is one copy per channel: 7 here; that
stage grew by 6.3 copies, this one by 1.2). The
figures a user sees (peak RSS of ``railvib process`` on 6-min, 1-h and 10-h
runs) are ``bench/bench_memory.py``'s.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from msgspec.structs import replace
from scipy import signal

from pipeline.analysis import comfort
from pipeline.analysis.stage import analyse_run
from pipeline.config import parse_config
from pipeline.dsp.filters import FILTER_CHUNK, bandpass_sos, sosfiltfilt_into
from pipeline.types import Channel, Run
from pipeline.wide.lane import LANE_DTYPE, lane_dtype

FS = 500.0
#: float64 copies of one channel the analysis stage may hold at once beyond its input
COPIES_BOUND = 3.0
ACCEL = (
    ("bf1_lat", "bogie_frame", "lateral", {"bogie": 1}),
    ("bf2_lat", "bogie_frame", "lateral", {"bogie": 2}),
    ("ab1_lat", "axle_box", "lateral", {"bogie": 1}),
    ("cb_lat", "car_body", "lateral", {"position_m": 12.0}),
    ("cb_vert", "car_body", "vertical", {"position_m": 12.0}),
    ("cb_long", "car_body", "longitudinal", {"position_m": 12.0}),
    ("seat_x", "seat", "longitudinal", {"position_m": 12.0, "seat_part": "back"}),
)


def _config():
    chans = [
        {"name": n, "source": n, "role": r, "unit": "m/s^2", "direction": d, **kw}
        for n, r, d, kw in ACCEL
    ]
    chans.append({"name": "speed", "source": "speed", "role": "speed", "unit": "m/s"})
    return parse_config({"channels": chans})


def _run(seconds: float) -> Run:
    """7 float32 channels at 500 Hz: noise, and 3 hunting-like 7 Hz bursts of 10 m/s^2 (5 s each).

    The bursts (the events, whose spectra are results) are the same in every
    run length, so what grows with the length is the stage's working memory.
    """
    rng = np.random.default_rng(11)
    t = np.arange(int(seconds * FS)) / FS
    burst = 10.0 * np.sin(2 * np.pi * 7.0 * t) * ((t % 100.0) < 5.0) * (t < 300.0)
    chans = {}
    for name, role, direction, kw in ACCEL:
        x = 0.3 * rng.standard_normal(t.size) + (burst if role == "bogie_frame" else 0.0)
        chans[name] = Channel(name, role, x.astype(np.float32), FS, direction=direction, **kw)
    chans["speed"] = Channel("speed", "speed", np.full(int(seconds), 60.0), 1.0)
    return Run("r", "r.mcap", chans)


def _peak_bytes(func) -> int:
    """tracemalloc peak of ``func()`` above what was traced before it, bytes."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        func()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak - base


def _analysis_peak_bytes(seconds: float) -> int:
    run, cfg = _run(seconds), _config()
    results = []
    peak = _peak_bytes(lambda: results.append(analyse_run(run, cfg)))
    assert len(results[0].events) == (6 if seconds > 300 else 2), "bursts found on both frames"
    return peak


def test_analysis_memory_per_sample_is_a_few_copies_of_one_channel():
    short_s, long_s = 400.0, 800.0  # both hold full batches of Welch segments
    _analysis_peak_bytes(60.0)  # first-call costs (imports, filter designs) out of the way
    grow = _analysis_peak_bytes(long_s) - _analysis_peak_bytes(short_s)
    per_channel_copy = 8 * (long_s - short_s) * FS  # one float64 channel's growth, bytes
    copies = grow / per_channel_copy
    assert copies <= COPIES_BOUND, f"analysis grows by {copies:.1f} float64 copies of a channel"


def test_lane_dtype_float32_but_coupling_and_track_channels():
    cfg = parse_config(
        {
            "channels": [
                {"name": "bf", "source": "bf", "role": "bogie_frame", "unit": "m/s^2",
                 "direction": "lateral", "bogie": 1},
                {"name": "cb", "source": "cb", "role": "car_body", "unit": "m/s^2",
                 "direction": "lateral"},
                {"name": "v", "source": "v", "role": "speed", "unit": "m/s"},
            ]
        }
    )  # fmt: skip
    got = {c.name: lane_dtype(c) for c in cfg.channels}
    assert got == {"bf": LANE_DTYPE, "cb": LANE_DTYPE, "v": np.float64}
    assert np.dtype(LANE_DTYPE).itemsize == 4
    # channels that may enter the coupling table keep float64 (their phases near 0 deg)
    cb = cfg.channels[1]
    assert lane_dtype(replace(cb, at_equipment="conv")) == np.float64
    assert lane_dtype(replace(cb, role="equipment", equipment="conv")) == np.float64
    assert Channel("x", "car_body", np.zeros(3, np.float32), FS).samples.dtype == np.float32
    assert Channel("x", "car_body", np.zeros(3, np.int16), FS).samples.dtype == np.float64


@pytest.mark.parametrize("out_dtype", [np.float64, np.float32])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("n, pad", [(3 * FILTER_CHUNK + 17, 3000), (5000, 300), (40, 1)])
def test_chunked_zero_phase_filter_is_scipys(dtype, out_dtype, n, pad):
    """scipy's values; into a float32 result, scipy's float64 values rounded once."""
    x = np.random.default_rng(2).standard_normal(n).astype(dtype)
    sos = bandpass_sos((0.5, 10.0), FS)
    out = np.empty(n, dtype=out_dtype)
    sosfiltfilt_into(sos, x, out, pad)
    ref = signal.sosfiltfilt(sos, x.astype(np.float64), padlen=pad)
    np.testing.assert_array_equal(out, ref.astype(out_dtype))


def _report_growth_copies(func, short_n: int, long_n: int) -> float:
    """Growth of ``func(n)``'s tracemalloc peak from ``short_n`` to ``long_n`` samples.

    In float64 copies of the added samples.
    """
    func(short_n // 8)  # first-call costs (imports, filter designs) out of the way
    grow = _peak_bytes(lambda: func(long_n)) - _peak_bytes(lambda: func(short_n))
    return grow / (8 * (long_n - short_n))


def _frame_run(n: int) -> tuple[Run, dict]:
    """A float32 bogie frame of ``n`` samples at 500 Hz (7 Hz and noise), speed, envelope."""
    from pipeline.wide.lane import Envelope

    rng = np.random.default_rng(6)
    t = np.arange(n) / FS
    x = (np.sin(2 * np.pi * 7.0 * t) + 0.3 * rng.standard_normal(n)).astype(np.float32)
    frame = Channel("bf1_lat", "bogie_frame", x, FS, direction="lateral", bogie=1)
    speed = Channel("speed", "speed", np.full(n // 50, 60.0), FS / 50)
    m = x[: n // 25 * 25].reshape(-1, 25)
    env = Envelope(np.arange(m.shape[0]) * 25 / FS, m.min(axis=1), m.max(axis=1))
    return Run("r", "r.mcap", {"bf1_lat": frame, "speed": speed}), {"bf1_lat": env}


def test_report_overview_holds_a_float32_trace_of_one_frame():
    """The overview's band-passed frame trace is float32 (0.5 copies), not float64 (1 copy).

    Measured on the parent (a float64 band-pass of the whole float32 lane per frame
    panel): 1.03 copies per added sample, 144 MB a frame at the report stage of a 10-h
    run; the float32 trace (its values the float64 filter's, rounded once), with the
    min/max bins reduced 1 M samples at a time (the overview's 2000 bins were one chunk),
    0.50.
    """
    from pipeline.outputs.figures import overview_figure

    runs = {}

    def draw(n: int) -> None:
        run, env = runs.get(n) or runs.setdefault(n, _frame_run(n))
        overview_figure(run, env, [], (0.5, 15.0))

    for n in (1_000_000, 3_000_000):
        runs[n] = _frame_run(n)  # built outside the measured call
    copies = _report_growth_copies(draw, 1_000_000, 3_000_000)
    assert copies <= 0.7, f"the overview grows by {copies:.2f} float64 copies of a frame"


def test_measured_transmissibility_holds_no_copy_of_the_pair():
    """The whole-run H1 of a (car body, equipment) pair, for the report and the recording.

    The pair's longest common stretch is half the record here (a gap in the middle).
    Measured on the parent: the Welch sums stacked the two records (``np.vstack``),
    1.06 float64 copies per added sample of the record (two of the stretch); the
    records as they are, with one mask of where both are finite, 0.29. The values are
    the stacked ones to the bit (tests/dsp/test_spectral_kernel.py).
    """
    from pipeline.outputs.fit_curves import measured_transmissibility

    rng = np.random.default_rng(9)
    pairs = {}
    for n in (1_000_000, 3_000_000):
        x = rng.standard_normal(n)
        y = 0.5 * x + 0.1 * rng.standard_normal(n)
        x[n // 2 : n // 2 + 100] = np.nan  # a gap: the gathered (not strided) segments
        cb = Channel("cb_lat", "car_body", x, FS, direction="lateral", at_equipment="conv")
        eq = Channel("conv_lat", "equipment", y, FS, direction="lateral", equipment="conv")
        pairs[n] = (cb, eq)
    got = []

    def estimate(n: int) -> None:
        cb, eq = pairs.get(n) or pairs[1_000_000]
        got.append(measured_transmissibility(cb, eq, 0.5, 20.0))

    copies = _report_growth_copies(estimate, 1_000_000, 3_000_000)
    assert copies <= 0.5, f"the transmissibility grows by {copies:.2f} float64 copies"
    tr = got[-1]
    band = (tr.freqs_hz > 1.0) & (tr.freqs_hz < 15.0)
    np.testing.assert_allclose(tr.magnitude[band], 0.5, atol=0.01)  # H1 of y = 0.5 x + noise


def test_trailing_rms_by_stretches_is_the_whole_record_rms():
    """EN 12299 C_C over 5-s windows every 1 s, against a direct rms of each window."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal(int(2.3 * comfort.TRAILING_CHUNK))
    x[123_456] = np.nan
    t, cc = comfort.trailing_rms(x.astype(np.float32), FS)
    n = int(5 * FS)
    ends = np.arange(n, x.size, int(FS))
    np.testing.assert_array_equal(np.round(t * FS).astype(int), ends)
    x32 = x.astype(np.float32).astype(np.float64)
    direct = np.array([np.sqrt(np.mean(x32[e + 1 - n : e + 1] ** 2)) for e in ends])
    np.testing.assert_allclose(cc, direct, rtol=1e-9)  # NaN where the window holds the gap
    assert np.isnan(cc).sum() == 5


def _mode_peak_bytes(seconds: float) -> int:
    """tracemalloc peak of one kinematic-mode estimate of a float32 span of ``seconds``, bytes."""
    from pipeline.analysis.kinematic import estimate_mode

    rng = np.random.default_rng(4)
    x = rng.standard_normal(int(seconds * FS)).astype(np.float32)
    ests = []
    peak = _peak_bytes(lambda: ests.append(estimate_mode(x, FS, (2.0, 9.0), 0.1)))
    assert ests[0].n_segments == 2 * int(seconds / 10) - 1  # 10-s segments, half overlapping
    return peak


def test_kinematic_mode_memory_does_not_grow_with_the_span():
    """A steady span's mode estimate keeps block sums of periodograms, not one row a segment.

    One row per segment (2501 bins every 5 s at 500 Hz) is a float64 copy of the span, and
    the float32 lane's float64 copy another: the estimate grew by 2.4 copies (18 MB for 1000 s
    more); the block sums and one batch of segments (64, 2.6 MB) hold the same for any span
    longer than a few batches.
    """
    _mode_peak_bytes(60.0)  # first-call costs out of the way
    grow = _mode_peak_bytes(2000.0) - _mode_peak_bytes(1000.0)
    copies = grow / (8 * 1000.0 * FS)
    assert copies <= 0.1, f"the mode estimate grows by {copies:.2f} float64 copies of the span"


def _peak_copies(func, n: int) -> float:
    """tracemalloc peak of ``func()`` in float64 copies of ``n`` samples."""
    return _peak_bytes(func) / (8 * n)


def test_whole_record_helpers_hold_one_copy_at_most():
    """Sample times, segment starts in a gappy record and half-cycle peaks, in few copies.

    Measured on the parent: ``t0 + arange(n) / fs`` held two float64 arrays at once (the
    integers and the quotient); the gap edges of the Welch segment starts were int64 (2.0
    copies: ``[0]`` promoted the int8 mask), now 0.25; the half-cycle peaks held an int64
    index of every definite sample and the repeated maxima of every half-cycle beside the
    magnitudes (2.3 copies), now 1.1.
    """
    from model.spectral import segment_starts
    from pipeline.analysis.hunting import half_cycle_peaks

    n = 2_000_000
    ch = Channel("x", "car_body", np.zeros(n, np.float32), FS)
    assert _peak_copies(lambda: ch.times_s, n) <= 1.05
    np.testing.assert_array_equal(ch.times_s, np.arange(n) / FS)
    ok = np.ones(n, bool)
    ok[:7] = ok[n // 2 : n // 2 + 100] = False
    assert _peak_copies(lambda: segment_starts(ok, 5000, 2500), n) <= 0.4
    t = np.arange(n) / FS
    x = np.sin(2 * np.pi * 7.0 * t) + 0.1 * np.random.default_rng(3).standard_normal(n)
    x[n // 3 : n // 3 + 50] = np.nan
    assert _peak_copies(lambda: half_cycle_peaks(x, 0.1), n) <= 1.5


def test_carbody_percentiles_hold_a_bounded_number_of_values():
    """EN 14363's 0.15 / 99.85 % points from the m extreme values so far, merged per chunk.

    Kept per chunk, the candidates were ``m`` a chunk: ``0.0015 n^2 / chunk`` values (on the
    parent the peak grew from 2.28 to 2.55 copies between 4 M and 8 M samples); merged,
    ``2 m`` plus one chunk.
    """
    from pipeline.analysis.carbody_en14363 import EN14363_PERCENTILES, section_stats

    x = np.random.default_rng(8).standard_normal(8_000_000)
    short = _peak_copies(lambda: section_stats(x[:4_000_000]), 4_000_000)
    long = _peak_copies(lambda: section_stats(x), 8_000_000)
    assert long <= short + 0.01, (short, long)
    st = section_stats(x[:1_000_000], chunk=1000)
    np.testing.assert_allclose(
        (st.p_lo, st.p_hi), np.percentile(x[:1_000_000], EN14363_PERCENTILES), rtol=1e-12
    )
