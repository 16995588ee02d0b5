"""``tune``'s pooling over runs, its robust optimum and its intervals, against independent routes.

Built on the seed's Figure 6 car body (2.6 t at the centre) driven by a
broadband frame spectrum: the pooled objective against the runs' separate
predictions (duration weights), the current mount and the type C rule pooled
by duration, the robust optimum against the grid's minimax, and the
improvement's interval against one-scenario tunings of each interval corner.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_tune_seed import FREQS, figure6_case

from model.params import ModeParams
from pipeline.tune.cases import Case, Scenario
from pipeline.tune.result import tune_entry
from pipeline.tune.search import Predictor, grid, limits

LIM = {"max_static_deflection_mm": 10.0, "mount_stroke_mm": None, "mount_count": 8}


def broadband_csd(level: float) -> np.ndarray:
    """Frames with ``level`` (m/s^2)^2/Hz each over 3-20 Hz, coherence 0.5 (real cross term)."""
    s = np.zeros((FREQS.size, 2, 2), dtype=complex)
    band = (FREQS >= 3.0) & (FREQS <= 20.0)
    s[band] = level * np.array([[1.0, 0.5], [0.5, 1.0]])
    return s


def run(level: float, duration_s: float, current_hz: float = 11.0, hunting_hz=None) -> Case:
    case, _ = figure6_case(current_hz)
    return replace(
        case,
        csd=broadband_csd(level),
        duration_s=duration_s,
        current=(current_hz, 0.01),
        hunting_hz=hunting_hz,
    )


def test_runs_pool_by_duration_and_the_stroke_is_the_largest_run() -> None:
    a, b = run(1e-3, 30.0), run(4e-3, 90.0)
    f, z = np.array([6.0, 9.0]), np.array([0.02, 0.1])
    pa, pb = (
        Predictor([a], "equipment", "lateral")(f, z),
        Predictor([b], "equipment", "lateral")(f, z),
    )
    both = Predictor([b, a], "equipment", "lateral")(f, z)  # the louder first
    ms = (30.0 * pa.floor_rms**2 + 90.0 * pb.floor_rms**2) / 120.0
    np.testing.assert_allclose(both.floor_rms, np.sqrt(ms), rtol=1e-12)
    assert pb.stroke_rms[0, 0] > pa.stroke_rms[0, 0]  # the louder run moves the mount more
    np.testing.assert_allclose(both.stroke_rms, np.maximum(pa.stroke_rms, pb.stroke_rms))
    # linear: four times the input PSD is twice the rms
    np.testing.assert_allclose(pb.floor_rms, 2.0 * pa.floor_rms, rtol=1e-12)


def test_current_mount_and_hunting_rule_are_duration_weighted() -> None:
    from model.params import EquipmentParams

    eq = EquipmentParams("equipment", 1500.0, 4.0, 1.6, 1.0, 1.0, damping_ratio=0.01)
    eq = eq.with_frequency(8.0)
    a, b = (run(1e-3, t, f, h) for t, f, h in ((30.0, 8.0, 6.8), (90.0, 8.4, 7.2)))
    a, b = (replace(c, scenarios=[replace(c.scenarios[0], equipment=(eq,))]) for c in (a, b))
    entry = tune_entry([a, b], eq, "lateral", dict(LIM), robust=False)
    assert entry["type"] == "C"
    assert entry["current"]["frequency_hz"] == pytest.approx((30 * 8.0 + 90 * 8.4) / 120, abs=1e-9)
    assert entry["rule"]["frequency_hz"] == pytest.approx((30 * 6.8 + 90 * 7.2) / 120, abs=1e-9)
    assert entry["current"]["nmv_term"] == pytest.approx(
        6.0 * entry["current"]["floor_weighted_rms_ms2"], rel=1e-12
    )


def _scenarios(case: Case, modes: list[tuple[float, float]]) -> list[Scenario]:
    v = case.scenarios[0].vehicle
    return [
        Scenario(f"{f} Hz {z}", replace(v, modes=(ModeParams("diamond", "lateral", 1, f, z),)), eq)
        for (f, z), eq in zip(modes, [case.scenarios[0].equipment] * len(modes), strict=True)
    ]


MODES = [(8.5, 0.02), (8.2, 0.015), (8.2, 0.025), (8.8, 0.015), (8.8, 0.025)]


def test_robust_optimum_is_the_minimax_and_improvement_spans_the_corners() -> None:
    base = run(1e-3, 60.0)
    eq = base.scenarios[0].equipment[0]
    case = replace(base, scenarios=_scenarios(base, MODES), current_ci=((7.0, 16.0), (None, None)))
    entry = tune_entry([case], eq, "lateral", dict(LIM))
    rob, opt = entry["robust"], entry["optimum"]
    # minimax: no grid point has a lower worst case over the scenarios than the robust mount
    pred = Predictor([case], "equipment", "lateral")
    lim = limits([float(x) for x in entry["limits"]["frequency_hz"]], "lateral", LIM)
    fg, zg = grid(lim)
    ff, zz = (x.ravel() for x in np.meshgrid(fg, zg, indexing="ij"))
    worst = pred(ff, zz).floor_rms.max(axis=0)
    assert rob["worst_case_floor_rms_ms2"] <= worst.min() * (1 + 1e-3)
    assert rob["worst_case_floor_rms_ms2"] < opt["worst_case_floor_rms_ms2"] * (1 - 1e-3)
    # the interval: each scenario tuned alone (current mount in it), and the current mount's corners
    f, z = opt["frequency_hz"], opt["damping_ratio"]
    singles = [replace(case, scenarios=[s]) for s in case.scenarios]
    singles += [replace(case, current=(fc, 0.01)) for fc in (7.0, 16.0)]
    imps = []
    for c in singles:
        p = Predictor([c], "equipment", "lateral")
        now = p(np.array([c.current[0]]), np.array([c.current[1]]), [0]).floor_rms[0, 0]
        new = p(np.array([f]), np.array([z]), [0]).floor_rms[0, 0]
        imps.append(100.0 * (1.0 - new / now))
    assert opt["improvement_pct"] == pytest.approx(imps[0], abs=0.01)
    lo, hi = opt["improvement_ci_pct"]
    assert lo == pytest.approx(min(imps), abs=0.01) and hi == pytest.approx(max(imps), abs=0.01)
    assert hi - lo > 1.0  # the scenarios matter here
    scen = imps[: len(MODES)]
    assert min(imps) < min(scen) - 0.1 or max(imps) > max(scen) + 0.1  # so do the mount's corners


def test_robust_stroke_limit_binds_on_the_worst_scenario() -> None:
    """The minimax search holds the stroke in every scenario; ``binding`` says so."""
    base = run(1e-3, 60.0)
    eq = base.scenarios[0].equipment[0]
    spread = [(8.5, 0.02), (7.0, 0.01), (7.0, 0.03), (10.0, 0.01), (10.0, 0.03)]
    case = replace(base, scenarios=_scenarios(base, spread))
    free = tune_entry([case], eq, "lateral", dict(LIM))["robust"]
    pred = Predictor([case], "equipment", "lateral")
    f, z = np.array([free["frequency_hz"]]), np.array([free["damping_ratio"]])
    peaks = 3000.0 * pred(f, z).stroke_rms[:, 0]  # mm, per scenario
    stroke = 0.5 * (peaks[0] + peaks.max())  # above the identified model's peak, below the worst
    held = tune_entry([case], eq, "lateral", {**LIM, "mount_stroke_mm": stroke})["robust"]
    f, z = np.array([held["frequency_hz"]]), np.array([held["damping_ratio"]])
    assert 3000.0 * pred(f, z).stroke_rms.max() <= stroke * 1.0001
    assert held["stroke_peak_mm"] < 0.98 * stroke  # the identified model's is not the one held
    assert any(b.startswith("stroke") for b in held["binding"])
