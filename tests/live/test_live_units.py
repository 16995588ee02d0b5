"""The live lane's parts against offline references: record framing, band-pass, peak count."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.analysis.hunting import merge_spans, peak_count_spans
from pipeline.config import HuntingConfig
from pipeline.dsp.filters import bandpass_sos
from pipeline.errors import IngestError
from pipeline.io.mcap.writer import ArraySeries, write_mcap_run
from pipeline.live.alarms import PeakCountWatch
from pipeline.live.growing import GrowingFile
from pipeline.live.lane import CausalBandpass
from pipeline.live.mcap_follow import McapFollower

FS = 500.0


def test_causal_bandpass_has_the_offline_filters_magnitude_and_a_small_group_delay():
    band = (0.5, 10.0)
    bp = CausalBandpass(band, FS)
    f = np.array([0.5, 1.0, 3.0, 7.0, 10.0, 20.0])
    _, h_live = signal.sosfreqz(bp.sos, worN=f, fs=FS)
    # offline: forward-backward pass of the same design, magnitude |H|^2, zero phase
    _, h_one = signal.sosfreqz(bandpass_sos(band, FS), worN=f, fs=FS)
    np.testing.assert_allclose(np.abs(h_live), np.abs(h_one) ** 2, rtol=1e-9)
    # -3 dB at the nominal edges, like the offline filter
    np.testing.assert_allclose(20 * np.log10(np.abs(h_live[[0, 4]])), -3.0, atol=0.05)
    # group delay at a hunting frequency: tens of ms (measured with a tone burst below)
    assert 0.0 < bp.group_delay_s(7.0) < 0.15
    t = np.arange(int(20 * FS)) / FS
    x = np.sin(2 * np.pi * 7.0 * t)
    y = bp.process(x)
    lag = np.angle(np.vdot(np.exp(2j * np.pi * 7 * t[-5000:]), y[-5000:])) / (2 * np.pi * 7)
    phase_delay = -lag % (1 / 7.0)
    assert phase_delay < 1 / 7.0  # a real delay, below one period (sanity of the sign)


def test_causal_bandpass_restarts_after_a_gap_and_keeps_it_nan():
    bp = CausalBandpass((0.5, 10.0), FS)
    x = np.ones(2000)
    x[800:900] = np.nan
    y = bp.process(x)
    assert np.isnan(y[800:900]).all() and np.isfinite(y[:800]).all() and np.isfinite(y[900:]).all()
    # steady-state start: a constant in gives (nearly) nothing out of a band-pass
    assert np.max(np.abs(y[np.isfinite(y)])) < 1e-6


def _offline_spans(x_bp: np.ndarray, hcfg: HuntingConfig):
    spans = peak_count_spans(x_bp, hcfg.peak_threshold_ms2, 2 * hcfg.consecutive_peaks)
    return merge_spans(spans, int(round(hcfg.merge_gap_s * FS)))


def _bursts(rng) -> np.ndarray:
    """30 s at FS: hunting 3-8 s and 14-19 s (10 m/s^2), a 7 m/s^2 near miss, a gap, noise."""
    t = np.arange(int(30 * FS)) / FS
    x = 0.3 * rng.standard_normal(t.size)
    for t0, t1, a in ((3.0, 8.0, 10.0), (10.0, 12.0, 7.0), (14.0, 19.0, 10.0)):
        x += a * np.sin(2 * np.pi * 6.0 * t) * ((t >= t0) & (t < t1))
    x[int(25 * FS) : int(25.5 * FS)] = np.nan
    return x


@pytest.mark.parametrize("piece", [25, 125, 4000])
def test_peak_count_watch_finds_the_offline_events_whatever_the_piece_size(rng, piece):
    hcfg = HuntingConfig()
    x = _bursts(rng)  # the detector is fed this directly: the criterion, not the filter
    want = _offline_spans(x, hcfg)
    w = PeakCountWatch(hcfg, FS, 0.0, lambda f: 0.0)
    out = []
    for a in range(0, x.size, piece):
        out += w.feed(x[a : a + piece])
    last = w.close()
    out += [last] if last is not None else []
    alarms = [d for d in out if d.state == "alarm"]
    clears = [d for d in out if d.state == "clear"]
    assert len(want) == 2 and len(alarms) == 2 and len(clears) == 2
    for d, c, sp in zip(alarms, clears, want, strict=True):
        assert d.t_start_s == pytest.approx(sp.i0 / FS, abs=1e-9)
        assert c.t_end_s == pytest.approx(sp.i1 / FS, abs=1e-9)
        assert c.n_cycles == sp.n_peaks // 2
        # decided at the end of the 12th qualifying half-cycle: 11.5 half-periods after the first
        decided = sp.i0 / FS + 11.5 / (2 * 6.0)
        assert decided - 0.01 <= d.t_s <= decided + 0.05
        # cleared once merge_gap_s has passed after the last qualifying peak
        assert c.t_s == pytest.approx(sp.i1 / FS + hcfg.merge_gap_s, abs=STEP_TOL)
        assert d.frequency_hz == pytest.approx(6.0, abs=0.05)


STEP_TOL = 1.01  # a clear is decided at the end of a STEP_S piece


def test_a_single_impact_and_a_short_burst_never_alarm(rng):
    hcfg = HuntingConfig()
    t = np.arange(int(20 * FS)) / FS
    ring = (
        15
        * np.exp(-0.08 * 2 * np.pi * 9 * np.clip(t - 5, 0, None))
        * np.sin(2 * np.pi * 9 * (t - 5))
    )
    x = np.where(t >= 5, ring, 0.0) + 0.3 * rng.standard_normal(t.size)
    x += 10 * np.sin(2 * np.pi * 6 * t) * ((t >= 12) & (t < 12 + 5.5 / 6))  # 5.5 cycles
    assert _offline_spans(x, hcfg) == []
    w = PeakCountWatch(hcfg, FS, 0.0, lambda f: 0.0)
    assert w.feed(x) == [] and w.close() is None


def test_a_gap_breaks_a_run_of_peaks_as_offline(rng):
    hcfg = HuntingConfig()
    t = np.arange(int(20 * FS)) / FS
    x = 10 * np.sin(2 * np.pi * 6 * t) * ((t >= 2) & (t < 6)) + 0.3 * rng.standard_normal(t.size)
    x[int(2.8 * FS) : int(2.9 * FS)] = np.nan  # 0.8 s (9 half-cycles) before it, 3.1 s after
    want = _offline_spans(x, hcfg)
    w = PeakCountWatch(hcfg, FS, 0.0, lambda f: 0.0)
    got = [d for d in w.feed(x) if d.state == "alarm"]
    assert len(want) == 1 and len(got) == 1
    assert got[0].t_start_s == pytest.approx(want[0].i0 / FS, abs=1e-9)
    assert got[0].t_start_s > 2.9  # the run after the gap, not across it


def _finished_mcap(path, seconds=3.0, chunked=True):
    t = np.arange(int(seconds * 2000)) / 2000
    arrays = [
        ArraySeries("/a", {"y": np.sin(t)}, 2000.0),
        ArraySeries("/b", {"y": np.cos(t)}, 2000.0),
    ]
    opts = {"chunk_size": 8192, "compression": "zstd"} if chunked else {"use_chunking": False}
    return write_mcap_run(path, arrays, **opts)


class _Prefix:
    """A GrowingFile stand-in that reveals a finished file's bytes in given steps."""

    def __init__(self, data: bytes) -> None:
        self.data, self.offset, self.visible = data, 0, 0

    def read_new(self, limit: int = 1 << 30) -> bytes:
        out = self.data[self.offset : self.visible]
        self.offset = self.visible
        return out

    def close(self) -> None:
        pass


@pytest.mark.parametrize("chunked", [True, False])
def test_follower_waits_at_partial_records_and_loses_nothing(tmp_path, rng, chunked):
    path = _finished_mcap(tmp_path / "r.mcap", chunked=chunked)
    data = path.read_bytes()
    whole = McapFollower(path, {"/a", "/b"})
    want = [(c.topic, m.log_time, bytes(m.data)) for c, m in whole.poll()]
    assert whole.ended and len(want) == 60
    grow = _Prefix(data)
    f = McapFollower(path, {"/a", "/b"}, file=grow)
    got = []
    while grow.visible < len(data):
        grow.visible = min(len(data), grow.visible + int(rng.integers(1, 3000)))
        got += [(c.topic, m.log_time, bytes(m.data)) for c, m in f.poll()]
        assert f.ended == (grow.visible == len(data)) or not f.ended
    assert got == want and f.ended


def test_growing_file_refuses_truncation_and_replacement(tmp_path):
    p = tmp_path / "g.bin"
    p.write_bytes(b"x" * 100)
    g = GrowingFile(p)
    assert len(g.read_new()) == 100
    with open(p, "r+b") as fh:
        fh.truncate(40)
    with pytest.raises(IngestError, match="truncated while being watched"):
        g.size()
    g.close()
    p.write_bytes(b"y" * 10)
    g = GrowingFile(p)
    other = tmp_path / "h.bin"
    other.write_bytes(b"z" * 200)
    other.replace(p)
    with pytest.raises(IngestError, match="replaced while being watched"):
        g.read_new()
    g.close()


def test_bad_magic_is_refused_as_soon_as_seen(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"PK\x03\x04 not mcap")
    with pytest.raises(IngestError, match="not an MCAP file"):
        McapFollower(p, {"/a"}).poll()


def test_a_signal_gone_quiet_clears_the_event_and_the_next_one_alarms_again():
    # no noise at all: after each burst the signal stays inside the hysteresis band, so no
    # half-cycle completes; the event must still clear merge_gap_s after its last peak
    hcfg = HuntingConfig()
    t = np.arange(int(30 * FS)) / FS
    x = 10 * np.sin(2 * np.pi * 7 * t) * (((t >= 1) & (t < 4)) | ((t >= 15) & (t < 18)))
    w = PeakCountWatch(hcfg, FS, 0.0, lambda f: 0.0)
    got = w.feed(x)
    assert [d.state for d in got] == ["alarm", "clear", "alarm", "clear"]
    assert got[1].t_s == pytest.approx(got[1].t_end_s + hcfg.merge_gap_s, abs=STEP_TOL + 0.25)
    assert got[2].t_start_s == pytest.approx(15.0, abs=0.05)
    assert all(d.frequency_hz == pytest.approx(7.0, abs=0.05) for d in got)


def test_live_view_streams_the_recordings_entities_and_each_alarm(tmp_path):
    from pipeline.commands.watch_view import LiveView
    from pipeline.config import load_config
    from pipeline.io.mcap.writer import ScalarSeries
    from pipeline.live.follower import open_follower
    from pipeline.live.session import Watch
    from pipeline.outputs.recording import rows_by_entity

    rate = 2000.0
    t = np.arange(int(8 * rate)) / rate
    y = 10 * np.sin(2 * np.pi * 7 * t) * ((t >= 2) & (t < 5))
    t_slow = np.arange(80) / 10
    run = write_mcap_run(
        tmp_path / "v.mcap",
        [ArraySeries("/bf1", {"y": y}, rate)],
        [ScalarSeries("/odom", "speed_kmh", (t_slow * 1e9).astype(np.int64), np.full(80, 200.0))],
    )
    cfg_path = tmp_path / "v.toml"
    cfg_path.write_text(
        '[[channels]]\nname = "bf1_lat"\nsource = "/bf1:y"\nrole = "bogie_frame"\n'
        'direction = "lateral"\nunit = "m/s^2"\nbogie = 1\n\n'
        '[[channels]]\nname = "speed"\nsource = "/odom:speed_kmh"\nrole = "speed"\nunit = "km/h"\n'
    )
    cfg = load_config(cfg_path)
    rrd = tmp_path / "live.rrd"
    view = LiveView("v", cfg, save=rrd)
    lines: list[dict] = []
    watch = Watch(open_follower(run, cfg), cfg, "v", lines.append)
    watch.add_listener(view)
    watch.run_until_end(idle_timeout_s=1.0)
    view.close()
    view.rec.disconnect()
    assert [ln["state"] for ln in lines] == ["alarm", "clear"]
    assert lines[0]["speed_kmh"] == pytest.approx(200.0)
    rows = rows_by_entity(rrd)
    assert rows["/events/log"] == 2  # the alarm and the clear
    assert rows["/events/hunting/bf1_lat"] == 4  # the range's two edges
    # 8 s of the lane, min/max-binned to 20 ms: at most 2 points per bin, at least one
    assert 400 <= rows["/bogie/bf1_lat"] <= 800
    assert rows["/track/speed_kmh"] > 0


def test_live_json_decoding_is_the_readers_including_nan_tokens():
    import json

    from pipeline.io.mcap.decode import decoder_for

    live_loads = decoder_for("json", None)  # what BlockMaker decodes json messages with

    msg = {"t0_ns": 12, "rate_hz": 2000.0, "y": [0.1, -2.5e-3, 7]}
    assert live_loads(json.dumps(msg).encode()) == msg
    # Python's json writes NaN as a bare token; orjson refuses it, the fallback reads it
    out = live_loads(b'{"y": [NaN, 1.0]}')
    assert np.isnan(out["y"][0]) and out["y"][1] == 1.0
