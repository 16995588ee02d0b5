"""The fit's passes on runs where the first pass cannot resolve the diamond mode (issue 25).

Two development seeds of the project's simulator (:mod:`coverage_kit`,
outside the coverage test's seeds 1-24), both with the diamond mode at
8.0 Hz, the converter 0.6-0.9 m from the mode's node and a hunting line
near or on the mode:

- seed 42: before the mode fit's fallback below, its first pass's mode fit
  was ``unresolved`` (the ``sdof`` suspensions blur it), so the mount-line
  form of the second pass was built on the config's nominal mode (8.5 Hz,
  6 % off); the fitted node shift took up that error (0.57 m on a simulator
  whose node is the model's) and the suspension damping read +6.8 %. The
  test forces that first pass (its mode rows unresolved, the vehicle
  nominal): with the form built again on the mode the second pass
  identified (a third pass), the damping reads within 2 %.
- seed 27: a hunting ramp ends on the mode; in the first pass the scaled
  form wins the BIC and reads the damping 80 % low, ``unresolved``; the
  fixed-shape form resolves it (+16 %; the final fit +10.8 %).

Truth: the simulator's parameters; limits in per cent of them.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from coverage_kit import config, config_for, estimates, simulate_case
from railvib_testkit import force_unresolved_first_pass

import pipeline.fit.modes as fit_modes
import pipeline.fit.stage as stage


@pytest.fixture(scope="module")
def cfg():
    return config()


def _errors(fit: dict, truth: dict) -> dict[str, float]:
    """Signed relative errors, %, of the converter's lateral fit and the diamond mode."""
    return {p: 100 * (v / t - 1) for p, v, _ci, t, _st in estimates(fit, truth)}


def test_mount_lines_rebuilt_on_the_mode_the_second_pass_identified(cfg, monkeypatch):
    case = simulate_case(42, cfg)
    built_on = force_unresolved_first_pass(monkeypatch)
    fit = stage.fit_run(case.run, config_for(cfg, case))
    nominal = next(m.frequency_hz for m in cfg.vehicle.modes if m.name == "diamond")
    truth = next(m for m in case.truth["carbody_modes"] if m["name"] == "diamond")
    assert built_on[0] == pytest.approx(nominal)
    assert len(built_on) == 2
    assert built_on[-1] == pytest.approx(truth["frequency_hz"], rel=0.005)
    err = _errors(fit, case.truth)
    assert abs(err["suspension_damping"]) < 2.0
    assert abs(err["suspension_frequency"]) < 0.3
    eq = next(e for e in fit["equipment"] if e["name"] == "converter")
    assert abs(eq.get("node_shift_m") or 0.0) < 0.3  # the model's node is the simulator's


def test_no_third_pass_when_the_first_pass_resolved_the_mode(cfg, monkeypatch):
    case = simulate_case(2, cfg)
    calls = []
    original = stage.base_motion_corrections

    def spy(*a):
        calls.append(a)
        return original(*a)

    monkeypatch.setattr(stage, "base_motion_corrections", spy)
    fit = stage.fit_run(case.run, config_for(cfg, case))
    assert len(calls) == 1
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    assert md["model_form_reason"] == "lower_bic"


def test_unresolved_form_gives_way_to_the_one_that_resolves_the_mode(cfg, monkeypatch):
    case = simulate_case(27, cfg)
    first = []
    original = fit_modes.identify_mode

    def spy(*a, **k):
        first.append(original(*a, **k))
        return first[-1]

    monkeypatch.setattr(fit_modes, "identify_mode", spy)
    fit = stage.fit_run(case.run, config_for(cfg, case))
    # the first pass: the BIC's scaled form unresolved, the fixed form reported and saying so
    assert first[0].model_form == "carbody_modal" and first[0].status != "unresolved"
    assert first[0].form_reason == "other_form_unresolved"
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    assert md["status"] != "unresolved"
    assert md["model_form"] == "carbody_modal"
    assert md["model_form_reason"] == "lower_bic"  # built on that pass, the BIC's own choice
    err = _errors(fit, case.truth)
    assert abs(err["mode_frequency"]) < 0.5
    assert abs(err["mode_damping"]) < 20.0
    lo, hi = md["damping_ratio_ci95"]
    t = next(m for m in case.truth["carbody_modes"] if m["name"] == "diamond")["damping_ratio"]
    assert lo <= t <= hi


def test_fit_json_carries_the_mode_fits_reason(cfg, monkeypatch):
    """The row writer passes the fit's ``form_reason`` on: a fallback is visible in ``fit.json``."""
    case = simulate_case(2, cfg)
    original = fit_modes.identify_mode

    def tagged(*a, **k):
        return replace(original(*a, **k), form_reason="other_form_unresolved")

    monkeypatch.setattr(fit_modes, "identify_mode", tagged)
    fit = stage.fit_run(case.run, config_for(cfg, case))
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    assert md["model_form_reason"] == "other_form_unresolved"
