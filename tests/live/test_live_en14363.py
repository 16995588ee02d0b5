"""Live ``en14363`` (pipeline/live/rms_watch.py) against ``process``'s detector on the same samples.

In process, no child: a seeded frame signal at 500 Hz with two episodes over the
rms limit (one in each speed section, at different frequencies), a near miss
under it and an impact, fed to :class:`RmsWatch` in 0.1 s pieces as the live lane
would; the truth is :func:`pipeline.analysis.hunting.detect_en14363` on the whole
array (the offline reading), computed independently of the live code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.analysis.hunting import detect_en14363
from pipeline.config import HuntingConfig
from pipeline.live.lane import TrackTail
from pipeline.live.rms_watch import RmsWatch
from pipeline.types import Channel

FS = 500.0
LIMIT = 5.0  # m/s^2 rms


def _signal(seed: int, episodes, seconds: float = 60.0) -> np.ndarray:
    """Noise plus sine episodes ``(t0, t1, f_hz, amplitude)`` with 0.3 s cosine ramps."""
    t = np.arange(int(seconds * FS)) / FS
    x = 0.3 * np.random.default_rng(seed).standard_normal(t.size)
    for t0, t1, f, a in episodes:
        env = np.clip(np.minimum(t - t0, t1 - t) / 0.3, 0, 1)
        x += a * np.sin(np.pi * env / 2) ** 2 * np.sin(2 * np.pi * f * t)
    # a single impact at 27 s: 14 m/s^2 ringing at 9 Hz, 8 % damping
    k = t >= 27.0
    w = 2 * np.pi * 9.0
    x[k] += 14 * np.exp(-0.08 * w * (t[k] - 27)) * np.sin(w * (t[k] - 27))
    return x


def _speed(seconds: float, step_at: float) -> tuple[np.ndarray, np.ndarray]:
    """10 Hz speed, m/s: 200 km/h, then 250 km/h from ``step_at`` (a new speed section)."""
    t = np.arange(int(seconds * 10)) / 10
    return t, np.where(t < step_at, 200 / 3.6, 250 / 3.6)


def _live(x: np.ndarray, hcfg: HuntingConfig, speed) -> list:
    tail = None
    if speed is not None:
        tail = TrackTail()
    watch = RmsWatch(hcfg, LIMIT, FS, 0.0, 0.0, tail)
    out, piece = [], int(0.1 * FS)
    for a in range(0, x.size, piece):
        if tail is not None:  # the speed arrives with the acceleration of the same 0.1 s
            k = (speed[0] >= a / FS) & (speed[0] < (a + piece) / FS)
            tail.add(speed[0][k], speed[1][k])
        out += watch.feed(x[a : a + piece])
    return out + watch.close()


@pytest.mark.parametrize("with_speed", [True, False])
def test_live_en14363_alarms_match_the_offline_events(with_speed):
    episodes = [(8.0, 14.0, 5.5, 9.0), (40.0, 46.0, 7.0, 10.0), (50.0, 55.0, 7.0, 5.0)]
    x = _signal(11, episodes)
    hcfg = HuntingConfig(criterion="en14363", en14363_limit_ms2=LIMIT)
    speed = _speed(60.0, 30.0) if with_speed else None
    ch = Channel("bf1_lat", "bogie_frame", x, FS, direction="lateral", bogie=1)
    sp = Channel("v", "speed", speed[1], 10.0) if with_speed else None
    events = detect_en14363(ch, hcfg, LIMIT, sp)
    # the truth: the two episodes; the near miss (rms 3.5) and the impact do not reach the limit
    # (one section without speed: its f0 is 7 Hz, the 5.5 Hz episode sits near the band edge)
    assert len(events) == 2 and 8 <= events[0].t_start_s < 9.5 and 40 <= events[1].t_start_s < 41
    decisions = _live(x, hcfg, speed)
    alarms = [d for d in decisions if d.state == "alarm"]
    clears = [d for d in decisions if d.state == "clear"]
    assert len(alarms) == len(clears) == len(events)
    v = np.array([200, 250]) / 3.6 if with_speed else np.array([math.inf, math.inf])
    for a, c, ev, vi in zip(alarms, clears, events, v, strict=True):
        half_s = min(hcfg.en14363_window_m / vi, hcfg.en14363_window_s) / 2
        if not with_speed:
            half_s = hcfg.en14363_window_s / 2
        decidable = ev.t_start_s + half_s  # the centred window's last sample, offline
        assert ev.t_start_s < a.t_s <= decidable + 1.0
        # without speed the band (about the whole run's f0 offline) can differ: looser
        tol = 0.2 if with_speed else 0.5
        assert a.t_start_s == pytest.approx(ev.t_start_s, abs=tol)
        assert c.t_end_s == pytest.approx(ev.t_end_s, abs=tol + 0.05)
        if with_speed:  # without speed the run is one section: offline f0 is the whole run's
            assert a.extra["f0_hz"] == pytest.approx(ev.f0_hz, abs=0.5)
        assert c.frequency_hz == pytest.approx(ev.frequency_hz, abs=0.1)
        rel = 0.1 if with_speed else 0.2
        assert c.extra["rms_ms2"] == pytest.approx(ev.rms_ms2, rel=rel)
        assert c.peak_ms2 == pytest.approx(ev.peak_ms2, rel=rel)


@pytest.mark.parametrize("first", [True, False])
def test_section_spectrum_grown_piecewise_is_the_offline_f0_of_the_section_so_far(first):
    from pipeline.analysis.en14363 import psd_peak_frequency, section_f0
    from pipeline.live.rms_watch import SectionSpectrum

    hcfg = HuntingConfig(criterion="en14363")
    rng = np.random.default_rng(5)
    # two lines: 4.3 Hz the first 30 s, then a stronger 6.1 Hz (the peak moves as the section grows)
    t = np.arange(int(70 * FS)) / FS
    x = rng.standard_normal(t.size) + 3 * np.sin(2 * np.pi * 4.3 * t)
    x += np.where(t > 30, 8 * np.sin(2 * np.pi * 6.1 * t), 0.0)
    x[:40] = np.nan  # the lane's settling samples: not part of the section's spectrum
    spec = SectionSpectrum(FS, hcfg, first=first)
    cuts = np.cumsum(rng.integers(20, 900, 400))
    seen = []
    for a, b in zip(np.concatenate([[0], cuts]), cuts, strict=False):
        if a >= x.size:
            break
        spec.add(x[a:b])
        if b % 5 == 0 or b >= x.size:
            so_far = x[40 : min(b, x.size)]
            whole = psd_peak_frequency(so_far, FS, hcfg.band_hz)
            truth = whole if first else section_f0(so_far, FS, hcfg, whole)
            if math.isfinite(truth):
                assert spec.estimate() == pytest.approx(truth, abs=1e-9), b
                seen.append(truth)
    assert seen and seen[-1] == pytest.approx(6.1, abs=0.05) and min(seen) < 5  # the peak moved


def test_a_band_above_nyquist_is_not_judged_and_says_so():
    # en14363_f0_hz = 249 Hz at 500 Hz: f0 + 2 Hz is past Nyquist; process notes "not evaluated"
    hcfg = HuntingConfig(criterion="en14363", en14363_f0_hz=249.0, band_hz=(0.5, 10.0))
    watch = RmsWatch(hcfg, LIMIT, FS, 0.0, 0.0)
    t = np.arange(int(5 * FS)) / FS
    assert watch.feed(20 * np.sin(2 * np.pi * 7 * t)) + watch.close() == []
    assert watch.problem and "en14363 band" in watch.problem
