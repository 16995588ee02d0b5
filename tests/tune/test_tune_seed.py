"""``tune`` on the seed's Figure 6 case and the predictor against closed forms.

Figure 6: a 28.8 t car body, 2.6 t equipment at its centre on 1 % damped
mounts, both bogie frames hunting in phase at 7 Hz through 20 % damped
secondary suspension (:mod:`model.seed`). The seed finds the car body's
amplitude 0.23 m/s^2 with the mounts at 11 Hz falling to 0.05 m/s^2 at 7 Hz
(the excitation frequency): an undamped absorber tuned to the hunting.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.carbody import carbody_point
from model.seed import FIG6_HUNTING_ACCEL_MS2, figure6_equipment, figure6_response, figure6_vehicle
from model.tune import mount_split, predict_mounts, static_deflection_min_hz
from pipeline.tune.cases import Case, Scenario
from pipeline.tune.result import sperling_from_psd, tune_entry
from pipeline.tune.search import limits

DF = 0.05
FREQS = np.arange(1, 601) * DF  # 0.05-30 Hz; 7 Hz is bin 140
HUNT_HZ = 7.0
CENTRE = 25.5 / 2


def hunting_csd(amplitude_ms2: float = FIG6_HUNTING_ACCEL_MS2) -> np.ndarray:
    """In-phase 7 Hz frame acceleration of amplitude ``amplitude_ms2`` on one bin, a faint floor."""
    s = np.zeros((FREQS.size, 2, 2), dtype=complex)
    s[:, 0, 0] = s[:, 1, 1] = 1e-9
    k = int(round(HUNT_HZ / DF)) - 1
    s[k] += amplitude_ms2**2 / 2 / DF  # a sine of amplitude A has power A^2/2
    return s


def figure6_case(current_hz: float = 11.0) -> tuple[Case, object]:
    v, eq = figure6_vehicle(), figure6_equipment(current_hz)
    case = Case(
        run="figure6",
        freqs_hz=FREQS,
        csd=hunting_csd(),
        inputs=["bogie1.y", "bogie2.y"],
        floor=[{"channel": "centre", "position_m": CENTRE}],
        duration_s=60.0,
        scenarios=[Scenario("identified", v, (eq,))],
        current=(current_hz, 0.01),
        current_ci=((None, None), (None, None)),
        hunting_hz=HUNT_HZ,
        assumed=[],
    )
    return case, eq


def test_predicted_amplitude_is_the_frf_times_the_hunting() -> None:
    """Driven by a 7 Hz line of amplitude A, the floor rms is |H(7 Hz)| A / sqrt(2) (unweighted)."""
    v = figure6_vehicle()
    for tuning in (7.0, 11.0):
        eq = figure6_equipment(tuning)
        split = mount_split(
            v,
            [eq],
            "lateral",
            eq.name,
            ["bogie1.y", "bogie2.y"],
            [carbody_point(v, CENTRE, "lateral")],
        )
        p = predict_mounts(
            split,
            FREQS,
            hunting_csd(),
            np.ones((1, FREQS.size)),
            np.array([tuning]),
            np.array([0.01]),
        )
        amp = figure6_response(np.array([HUNT_HZ]), tuning)[0]
        assert math.sqrt(p.floor_ms[0, 0]) == pytest.approx(amp / math.sqrt(2), rel=1e-3)


def test_figure6_recommends_the_hunting_frequency_and_the_amplitude_falls() -> None:
    case, eq = figure6_case(11.0)
    lim = {"max_static_deflection_mm": 10.0, "mount_stroke_mm": None, "mount_count": 8}
    entry = tune_entry([case], eq, "lateral", lim)
    opt = entry["optimum"]
    assert opt["frequency_hz"] == pytest.approx(HUNT_HZ, rel=0.02)
    assert opt["damping_ratio"] == pytest.approx(0.01, rel=0.05)  # the least damping: undamped DVA
    # the seed: 0.23 -> 0.05 m/s^2 (a factor 4.6); the car body falls by well over half
    ratio = entry["current"]["floor_weighted_rms_ms2"] / opt["floor_weighted_rms_ms2"]
    assert ratio > 10.0, ratio  # docs/design-rules.md §8: about twelve-fold
    assert opt["improvement_pct"] > 75.0


def test_sperling_of_a_sine_line_and_limits() -> None:
    """A PSD line of a sine of amplitude A: E[a^3] = (3 sqrt(pi)/4) A^3 (Gaussian expectation)."""
    f = np.arange(1, 201) * 0.2
    psd = np.zeros_like(f)
    k = 49  # 10 Hz
    psd[k] = 1.0**2 / 2 / 0.2  # A = 1 m/s^2 = 100 cm/s^2
    expected = (0.896**10 * 0.75 * math.sqrt(math.pi) * 100.0**3 * 650.0 / 10.0**2 / 10.0) ** 0.1
    assert sperling_from_psd(f, psd, "lateral") == pytest.approx(expected, rel=1e-9)
    # static deflection: g / (2 pi f)^2 = 10 mm at 4.98 Hz
    assert static_deflection_min_hz(0.010) == pytest.approx(4.9841, abs=1e-3)
    lim = limits((4.0, 8.0), "vertical", {"max_static_deflection_mm": 10.0})
    assert lim.f_lo == pytest.approx(4.9841, abs=1e-3) and "static deflection" in lim.f_lo_from
    assert limits((4.0, 8.0), "lateral", {"max_static_deflection_mm": 10.0}).f_lo == 4.0
    # type D's open range: up to twice its lower bound; a 20 mm deflection allows 3.52 Hz
    open_ = limits((10.0, None), "lateral", {"max_static_deflection_mm": 10.0})
    assert (open_.f_lo, open_.f_hi) == (10.0, 20.0) and "twice" in open_.f_hi_from
    soft = limits((3.0, 8.0), "vertical", {"max_static_deflection_mm": 20.0})
    assert soft.f_lo == pytest.approx(3.5243, abs=1e-3)
    assert soft.stroke_m is None
    assert limits((4.0, 8.0), "lateral", {"mount_stroke_mm": 12.0}).stroke_m == 0.012


def test_type_c_without_identified_hunting_has_no_rule() -> None:
    """A 1.5 t equipment near an end is type C; without a hunting frequency its rule is missing."""
    from model.params import EquipmentParams

    v = figure6_vehicle()
    eq = EquipmentParams("battery", 1500.0, 4.0, 1.6, 1.0, 1.0, damping_ratio=0.05).with_frequency(
        7.5
    )
    case, _ = figure6_case()
    case = Case(**{**case.__dict__, "scenarios": [Scenario("identified", v, (eq,))]})
    case = Case(**{**case.__dict__, "current": (7.5, 0.05), "hunting_hz": None})
    lim = {"max_static_deflection_mm": 10.0, "mount_stroke_mm": None, "mount_count": 4}
    entry = tune_entry([case], eq, "lateral", lim, robust=False)
    assert entry["type"] == "C"
    assert entry["rule"] == {"missing": "no hunting frequency identified (too little hunting)"}
    with_hunting = Case(**{**case.__dict__, "hunting_hz": 7.0})
    rule = tune_entry([with_hunting], eq, "lateral", lim, robust=False)["rule"]
    assert rule["frequency_hz"] == 7.0 and rule["damping_ratio"] == 0.01


def test_a_stroke_limit_keeps_the_absorber_off_its_resonance() -> None:
    """The tuned absorber moves most: a stroke below its free optimum's binds and is met."""
    case, eq = figure6_case(11.0)
    lim = {"max_static_deflection_mm": 10.0, "mount_stroke_mm": None, "mount_count": 8}
    free = tune_entry([case], eq, "lateral", lim, robust=False)["optimum"]
    stroke = 0.5 * free["stroke_peak_mm"]
    lim["mount_stroke_mm"] = stroke
    held = tune_entry([case], eq, "lateral", lim, robust=False)
    opt = held["optimum"]
    assert held["limits"]["stroke_mm"] == stroke
    assert opt["stroke_peak_mm"] <= stroke * 1.0001
    assert any(b.startswith("stroke") for b in opt["binding"])
    assert opt["floor_weighted_rms_ms2"] > free["floor_weighted_rms_ms2"]  # the limit costs
