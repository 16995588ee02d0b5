"""The kinematic mode's damping from ambient response, and the critical speed it extrapolates to.

Known truth written here, independently of railvib's simulator: white noise
filtered (exactly, in the frequency domain) through a second-order resonance
``1 / (1 - r^2 + 2 i zeta r)`` at Klingel's frequency, plus white measurement
noise; the damping falls linearly to zero at 330 km/h.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.analysis.kinematic import estimate_mode
from pipeline.analysis.margin import fieller_interval, speed_trend

FS = 40.0  # Hz: the mode stays below 9 Hz
R0, B0, CONICITY = 0.46, 0.75, 0.15
V_CRIT = 330.0  # km/h
SEARCH = (0.5, 15.0)


def mode_hz(v_kmh: float) -> float:
    """Klingel's frequency ``v / (2 pi) sqrt(lambda / (r0 b0))``, Hz."""
    return v_kmh / 3.6 / (2 * math.pi) * math.sqrt(CONICITY / (R0 * B0))


def true_damping(v_kmh: float) -> float:
    """0.15 at 180 km/h falling linearly to 0 at 330 km/h."""
    return 0.15 * (V_CRIT - v_kmh) / (V_CRIT - 180.0)


def ambient(rng: np.random.Generator, duration_s: float, fn: float, zeta: float) -> np.ndarray:
    """Unit-rms resonance response to white noise plus 30 % white measurement noise."""
    n = int(duration_s * FS)
    f = np.fft.rfftfreq(n, 1 / FS)
    r = f / fn
    y = np.fft.irfft(np.fft.rfft(rng.normal(size=n)) / (1 - r**2 + 2j * zeta * r), n)
    return y / y.std() + 0.3 * rng.normal(size=n)


def test_resolution_bias_is_modelled():
    # a half-power bandwidth 2 zeta f = 0.072 Hz, under one 0.1 Hz bin: a fit of the
    # resonance itself, not of what the Hann window makes of it, reads ~45 % more damping
    fn, zeta = 6.0, 0.006
    est = estimate_mode(ambient(np.random.default_rng(7), 900.0, fn, zeta), FS, SEARCH, 0.1)
    assert est.status == "ok", est.reason
    assert est.damping_ratio == pytest.approx(zeta, rel=0.20)


def _campaign(seed: int, zeta_of=true_damping, duration_s: float = 300.0):
    """Six 5-minute runs at 180-300 km/h: the runs' estimates and the damping-speed trend."""
    rng = np.random.default_rng(1000 + seed)
    speeds = np.linspace(180.0, 300.0, 6)
    ests = [
        estimate_mode(ambient(rng, duration_s, mode_hz(v), zeta_of(v)), FS, SEARCH, 0.1)
        for v in speeds
    ]
    z = [e.damping_ratio if e.status == "ok" else math.nan for e in ests]
    se = [e.damping_se if e.status == "ok" else math.nan for e in ests]
    return ests, speed_trend(speeds, np.array(z), np.array(se), 0.05)


def test_campaigns_runs_and_critical_speed():
    """20 seeded campaigns: each run's damping within 20 % (at damping >= 0.05) and its 95 %
    interval covering the truth in 85 % of runs, the critical speed within 7 %, its 95 %
    interval covering 330 km/h in at least 90 % of campaigns."""
    covered, n, runs_covered = 0, 20, 0
    for seed in range(n):
        ests, tr = _campaign(seed)
        for v, est in zip(np.linspace(180.0, 300.0, 6), ests, strict=True):
            assert est.status == "ok", est.reason
            lo, hi = est.damping_ratio_ci95
            runs_covered += lo <= true_damping(v) <= hi
            assert est.frequency_hz == pytest.approx(mode_hz(v), abs=0.1)  # Hz
            if true_damping(v) >= 0.05:
                assert est.damping_ratio == pytest.approx(true_damping(v), rel=0.20), (seed, v)
        assert tr.reason is None
        assert tr.critical_speed_kmh == pytest.approx(V_CRIT, rel=0.07)
        lo, hi = tr.critical_speed_ci95_kmh
        covered += lo <= V_CRIT <= hi
        # the warning speed: where the line crosses 0.05 (truth 280 km/h)
        assert tr.warning_speed_kmh == pytest.approx(280.0, rel=0.07)
    assert covered >= 0.9 * n
    # the runs' own jackknife intervals: 112 of 120 cover the truth (85 % asked)
    assert runs_covered >= 0.85 * 6 * n


def test_constant_damping_gives_no_critical_speed():
    """8 seeded campaigns at a constant 0.06: a one-sided 95 % test may cry wolf in one at most."""
    trends = [_campaign(100 + seed, zeta_of=lambda v: 0.06)[1] for seed in range(8)]
    quiet = [tr for tr in trends if tr.critical_speed_kmh is None]
    assert len(quiet) >= 7
    for tr in quiet:
        assert tr.critical_speed_ci95_kmh is None
        assert "no significant fall of damping with speed" in tr.reason


def test_too_few_speeds_and_unresolved_mode():
    tr = speed_trend(np.array([200.0, 200.0, 250.0]), np.array([0.1, 0.1, 0.05]), np.ones(3), 0.05)
    assert tr.critical_speed_kmh is None and tr.reason.startswith("too few speeds: 2")
    noise = np.random.default_rng(2).normal(size=int(180 * FS))
    est = estimate_mode(noise, FS, SEARCH, 0.1)
    assert est.status == "unresolved" and est.damping_ratio_ci95 is None
    short = estimate_mode(noise[: int(30 * FS)], FS, SEARCH, 0.1)
    assert short.status == "too_short"


def test_non_stationary_span():
    x = ambient(np.random.default_rng(4), 180.0, 6.0, 0.05)
    x[x.size // 2 :] *= 4.0  # the level jumps 12 dB halfway
    assert estimate_mode(x, FS, SEARCH, 0.1).status == "non_stationary"


def test_fieller_interval_against_its_definition():
    a, b = 0.4, -0.0012
    cov = np.array([[4e-4, -1.1e-6], [-1.1e-6, 4e-9]])
    t = 2.0
    lo, hi = fieller_interval(a, b, cov, 0.0, t)
    v = np.linspace(0.0, 1000.0, 200001)
    inside = (a + b * v) ** 2 <= t**2 * (cov[0, 0] + 2 * v * cov[0, 1] + v**2 * cov[1, 1])
    assert lo == pytest.approx(v[inside].min(), abs=0.01)
    assert hi == pytest.approx(v[inside].max(), abs=0.01)
    # a slope within its own t standard errors of zero: unbounded
    assert fieller_interval(a, -1e-4, cov, 0.0, t) is None


def test_steady_spans_cut_at_speed_changes_and_around_events():
    from pipeline.analysis.hunting import HuntingEvent
    from pipeline.analysis.hunting_margin import EVENT_MARGIN_S, _cut_events, steady_sections
    from pipeline.types import Channel, Run

    # 200 km/h for 100 s, then a step to 250 km/h (25 %) for 100 s
    v = np.where(np.arange(2000) / 10 < 100, 200.0, 250.0) / 3.6
    speed = Channel("speed", "speed", v, 10.0)
    frame = Channel("bf", "bogie_frame", np.zeros(int(200 * FS)), FS, direction="lateral")
    spans = steady_sections(Run("r", "mem", {"bf": frame, "speed": speed}), speed)
    assert [round(a) for a, _ in spans] == [0, 100]
    assert spans[-1][1] == pytest.approx(199.0, abs=1.0)
    ev = HuntingEvent("bf", 1, "uic515", 140.0, 150.0, 7.0, 9.0, 5.0, 5, 8.0)
    cut = _cut_events(spans, [ev])
    assert cut[1] == (100.0, 140.0 - EVENT_MARGIN_S) and cut[2][0] == 150.0 + EVENT_MARGIN_S


def test_run_margin_without_a_speed_channel():
    from pipeline.analysis.hunting_margin import hunting_margin
    from pipeline.config import parse_config
    from pipeline.types import Channel, Run

    rng = np.random.default_rng(11)
    frame = Channel("bf", "bogie_frame", ambient(rng, 180.0, 6.0, 0.04), FS, direction="lateral")
    box = Channel("ab", "axle_box", ambient(rng, 180.0, 6.0, 0.08), FS, direction="lateral")
    run = Run("r", "mem", {"ab": box, "bf": frame})
    m = hunting_margin(run, parse_config({}), [], (R0, B0))
    assert [s["channel"] for s in m["sections"]] == ["bf", "ab"]  # frames, then axle boxes
    assert m["sections"][1]["damping_ratio"] == pytest.approx(0.08, rel=0.2)
    # the run's margin is its lowest resolved damping: the frame's 0.04, below the warning level
    assert m["status"] == "ok" and m["channel"] == "bf"
    assert m["damping_ratio"] == pytest.approx(0.04, rel=0.2)
    assert m["speed_kmh"] is None and m["equivalent_conicity"] is None
    assert m["critical_speed_kmh"] is None and m["margin_reason"].startswith("too few speeds: 0")
    assert any("no speed channel" in n for n in m["notes"])
    assert m["below_warning"] is True


def test_trend_interval_widened_by_the_scatter_about_the_line():
    """Per-run errors that understate the scatter: the slope's standard error is ordinary least
    squares' ``s / sqrt(Sxx)`` (``s^2`` the residual variance, n - 2 dof), not ``se / sqrt(Sxx)``."""
    v = np.linspace(180.0, 300.0, 6)
    z = 0.001 * (330.0 - v) + np.array([0.01, -0.012, 0.004, 0.009, -0.013, 0.002])
    tr = speed_trend(v, z, np.full(6, 1e-4), 0.05)
    b, a = np.polyfit(v, z, 1)
    s2 = float(np.sum((z - a - b * v) ** 2)) / 4
    assert tr.slope_per_kmh == pytest.approx(b, rel=1e-9)
    assert tr.slope_se == pytest.approx(math.sqrt(s2 / np.sum((v - v.mean()) ** 2)), rel=1e-9)
    # errors that overstate it are kept: the interval is never narrowed below them
    wide = speed_trend(v, z, np.full(6, 0.05), 0.05)
    assert wide.slope_se == pytest.approx(0.05 / math.sqrt(np.sum((v - v.mean()) ** 2)), rel=1e-9)


def test_a_peak_narrower_than_half_a_bin_is_unresolved():
    # zeta = 0.002 at 6 Hz: half-power bandwidth 0.024 Hz, under half of a 0.1 Hz bin
    est = estimate_mode(ambient(np.random.default_rng(9), 300.0, 6.0, 0.002), FS, SEARCH, 0.1)
    assert est.status == "unresolved" and "damping not resolved" in est.reason
    assert est.damping_ratio_ci95 is None


def test_the_shortest_span_used_is_estimated():
    """A span of MIN_SPAN_S (60 s, 11 half-overlapping 10 s segments) is estimated, not
    ``too_short``: the spans and the watch's window would otherwise start at 65 s."""
    from pipeline.analysis.hunting_margin import MIN_SPAN_S
    from pipeline.live.damping_watch import MIN_WINDOW_S

    assert MIN_SPAN_S == MIN_WINDOW_S == 60.0
    covered = 0
    for seed in range(10):
        est = estimate_mode(ambient(np.random.default_rng(seed), 60.0, 6.0, 0.08), FS, SEARCH, 0.1)
        assert est.status == "ok", est.reason
        covered += est.damping_ratio_ci95[0] <= 0.08 <= est.damping_ratio_ci95[1]
    assert covered >= 8  # a minute's estimate is rough (0.064-0.101 here), its interval says so
