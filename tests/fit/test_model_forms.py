"""Model forms of the suspension fit and the interval's components (issue 25), against known truth."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fit_synth import FS, mount_record, near_node_lines

from model.assembly import Point
from model.beam import mode_shape
from model.carbody import carbody_point
from model.identify import base_motion_ratio, identify_suspension
from model.identify.fitting import data_half, failed_fit
from model.identify.intervals import (
    average_forms,
    ci_components,
    form_weights,
    resolved,
    variance_inflation,
)
from model.identify.mounts import MountForm, stiffness_ratio, transmissibility


@pytest.mark.parametrize("zeta", [0.05, 0.15])
def test_hysteretic_law_is_kjartansson_constant_q(zeta: float) -> None:
    """k*/k_n = r^s (1 + 2 i zeta), s = (2/pi) atan(2 zeta): loss factor constant, |k*| ~ r^s."""
    r = np.array([0.5, 1.0, 2.0])
    k = stiffness_ratio(r, zeta, "hysteretic")
    assert k[1] == pytest.approx(1 + 2j * zeta)
    np.testing.assert_allclose(k.imag / k.real, 2 * zeta)
    s = 2 / math.pi * math.atan(2 * zeta)
    np.testing.assert_allclose(np.abs(k[2] / k[1]), 2.0**s)
    # at resonance both laws give |T| = sqrt(1 + (2 zeta)^2) / (2 zeta)
    for law in ("viscous", "hysteretic"):
        t = transmissibility(np.array([6.0]), 6.0, zeta, law)
        assert abs(t[0]) == pytest.approx(math.sqrt(1 + 4 * zeta**2) / (2 * zeta))


def test_form_names() -> None:
    assert MountForm().name == "sdof"
    assert MountForm(mean_ratio=lambda f: np.ones(f.size)).name == "mount_lines"


def _ratio(f: np.ndarray) -> np.ndarray:
    """A base-motion ratio of the mount lines to the sensor: 8 % less motion, rising with f."""
    return 0.92 + 0.004 * np.asarray(f) + 0.02j


def test_mount_lines_form_recovers_the_suspension_the_sdof_form_misses() -> None:
    """The equipment follows the lines' motion B(f) x (sensor): the right form finds (6 Hz, 0.08)."""
    x, y = mount_record(lambda f: transmissibility(f, 6.0, 0.08, "hysteretic") * _ratio(f))
    right = identify_suspension(
        x, y, FS, (0.5, 15.0), form=MountForm(mean_ratio=_ratio), laws=("viscous", "hysteretic")
    )
    assert right.model_form == "mount_lines"
    assert right.frequency_hz == pytest.approx(6.0, rel=0.005)
    assert right.damping_ratio == pytest.approx(0.08, rel=0.06)
    lo, hi = right.frequency_ci95_hz
    assert lo <= 6.0 <= hi
    assert right.mount_law["hysteretic"] > 0.9  # the evidence picks the law the data have
    assert {"noise", "lack_of_fit", "band_jackknife", "model_form"} <= set(right.components)
    wrong = identify_suspension(x, y, FS, (0.5, 15.0), laws=("hysteretic",))
    assert wrong.model_form == "sdof"
    assert wrong.cost > 1.2 * right.cost  # the data tell the forms apart
    assert abs(wrong.damping_ratio / 0.08 - 1) > 0.03  # the lines' lesser motion reads as damping


def test_average_forms_adds_the_spread_between_forms() -> None:
    """Two forms equally good: the centre is their mean, the half-width holds their spread."""
    base = replace(failed_fit("ok"), cost=10.0, chi2_reduced=1.0, cov_log=np.eye(2) * 1e-6)
    a = replace(base, frequency_hz=6.0, damping_ratio=0.1, frequency_ci95_hz=(5.94, 6.06),
                damping_ratio_ci95=(0.09, 0.11), components={"noise": np.array([0.01, 0.1])})  # fmt: skip
    b = replace(a, frequency_hz=6.12, frequency_ci95_hz=(6.06, 6.18))
    assert form_weights({"a": a, "b": b}) == pytest.approx({"a": 0.5, "b": 0.5})
    avg = average_forms({"a": a, "b": b})
    assert avg.frequency_hz == pytest.approx(math.sqrt(6.0 * 6.12))
    between = 1.96 * 0.5 * math.log(6.12 / 6.0)
    assert avg.components["model_form"][0] == pytest.approx(between)
    lo, hi = avg.frequency_ci95_hz
    within = 0.5 * (0.5 * math.log(6.06 / 5.94) + 0.5 * math.log(6.18 / 6.06))
    assert 0.5 * math.log(hi / lo) == pytest.approx(math.hypot(within, between), rel=1e-6)
    # a much worse fit has no weight
    worse = replace(b, cost=40.0)
    assert form_weights({"a": a, "b": worse})["b"] < 1e-6
    comps = ci_components(avg)
    assert (
        comps["model_form"]["frequency_hz"][0]
        < avg.frequency_hz
        < comps["model_form"]["frequency_hz"][1]
    )


def test_model_form_terms_widen_but_do_not_open() -> None:
    """Resolution is judged on the data terms; a wide band jackknife leaves the interval bounded."""
    parts = {"noise": np.array([0.01, 0.3]), "band_jackknife": np.array([0.02, 0.9])}
    half = np.max(np.stack(list(parts.values())), axis=0)
    theta = np.log([8.0, 0.03])
    status, out = resolved("ok", theta, half, (5.0, 11.0), data_half(parts))
    assert status == "ok" and np.all(np.isfinite(out)) and out[1] == pytest.approx(0.9)
    status, out = resolved("ok", theta, half, (5.0, 11.0))  # judged on everything: open
    assert status == "unresolved" and np.all(np.isinf(out))


# --------------------------------------------------------------------------- node shift


def test_shifted_ratios_are_the_base_motion_ratio_of_the_shifted_shape() -> None:
    """At a shift delta the ratios are base_motion_ratio with the mode shape read at x - delta."""
    vehicle, eq, model, inputs, s_in, sensor, shifted = near_node_lines()
    f = np.linspace(3.0, 12.0, 37)
    length = vehicle.carbody_length_m

    def point(x: float, delta: float) -> Point:
        rigid = carbody_point(vehicle, x, "lateral").terms
        terms = {k: v for k, v in rigid.items() if ".q_" not in k}
        terms["carbody.q_diamond"] = float(mode_shape(1, x - delta, length))  # Eq. 15, by hand
        return Point(terms)

    a = eq.length_m / 2
    for delta in (0.0, 0.3, -0.2):
        mean, diff = shifted(f)(delta)
        lines = point(eq.position_m - a, delta), point(eq.position_m + a, delta)
        c = point(sensor, delta)
        want_mean = base_motion_ratio(model, f, s_in(f), inputs, c, (lines[0] + lines[1]) * 0.5)
        want_diff = base_motion_ratio(
            model, f, s_in(f), inputs, c, (lines[1] - lines[0]) * (1 / (2 * a))
        )
        np.testing.assert_allclose(mean, want_mean, rtol=1e-9)
        np.testing.assert_allclose(diff, want_diff, rtol=1e-9)
    # near the node a shift of 0.3 m changes the lines' motion against the sensor's by over 10 %
    assert np.max(np.abs(shifted(f)(0.3)[0] / shifted(f)(0.0)[0] - 1)) > 0.1


def test_a_fitted_node_shift_recovers_the_suspension_a_fixed_shape_misses() -> None:
    """Data from a car body whose node is 0.3 m off the model's: the shift is found, f_n with it."""
    *_, shifted = near_node_lines()
    arm = 0.1
    form = MountForm(
        mean_ratio=lambda f: shifted(f)(0.0)[0],
        diff_ratio=lambda f: shifted(f)(0.0)[1],
        arm_m=arm,
        rotation_ratio=1.5,
        shifted=shifted,
    )
    truth = form.response  # the data: the same form at the true shift

    def h_true(f: np.ndarray) -> np.ndarray:
        f = np.where(f > 0, f, 1e-6)
        return truth(f)(6.5, 0.08, 0.3)

    x, y = mount_record(h_true, seed=5, duration_s=240.0)
    fit = identify_suspension(x, y, FS, (0.5, 15.0), form=form, laws=("viscous",))
    assert fit.frequency_hz == pytest.approx(6.5, rel=0.005)
    assert fit.nuisance[0] == pytest.approx(0.3, abs=0.1)
    lo, hi = fit.frequency_ci95_hz
    assert lo <= 6.5 <= hi
    fixed = identify_suspension(x, y, FS, (0.5, 15.0), form=replace(form, shifted=None),
                                laws=("viscous",))  # fmt: skip
    assert fixed.cost > 1.5 * fit.cost  # the residuals show a wrong node
    assert abs(fixed.frequency_hz / 6.5 - 1) > 3 * abs(fit.frequency_hz / 6.5 - 1)


def test_akaike_weights_charge_the_node_shift_its_parameter() -> None:
    """Equal fits: the one with an extra parameter weighs e^-1 of the other (AIC = chi2/s2 + 2k);
    the mount-law and form weights are the sums over the forms averaged."""
    base = replace(failed_fit("ok"), cost=10.0, chi2_reduced=1.0, cov_log=np.eye(2) * 1e-6,
                   frequency_hz=6.0, damping_ratio=0.1, frequency_ci95_hz=(5.94, 6.06),
                   damping_ratio_ci95=(0.09, 0.11), components={"noise": np.array([0.01, 0.1])})  # fmt: skip
    plain = replace(base, model_form="mount_lines", mount_law={"viscous": 1.0})
    shifted = replace(plain, model_form="mount_lines_shifted", nuisance=np.array([0.2]))
    w = form_weights({"a": plain, "b": shifted})
    assert w["b"] / w["a"] == pytest.approx(math.exp(-1.0))
    # a shift that lowers chi2 by 2 s2 (cost by s2) pays for itself: equal weights
    assert form_weights({"a": plain, "b": replace(shifted, cost=9.0)}) == pytest.approx(
        {"a": 0.5, "b": 0.5}
    )
    hyst = replace(shifted, cost=9.0, mount_law={"hysteretic": 1.0})
    avg = average_forms({"a": plain, "b": hyst})
    assert avg.mount_law == pytest.approx({"viscous": 0.5, "hysteretic": 0.5})
    assert avg.form_weights == pytest.approx({"mount_lines": 0.5, "mount_lines_shifted": 0.5})


def test_takeuchi_penalty_charges_a_nuisance_its_variance_inflation() -> None:
    """TIC = chi2/s2 + 2 k with each nuisance counted by its variance inflation (tr J^-1 K).

    A shift that lowers the cost by 3 (chi2 by 6 s2) weighs e^(3 - 1) of the plain form when the
    noise model holds (Akaike's count, no inflation known), e^(3 - 4) when the data's own spread
    says its variance is 4 times the noise model's; an enormous inflation on the lowest-cost
    form neither overflows nor keeps weight.
    """
    base = replace(failed_fit("ok"), cost=10.0, chi2_reduced=1.0, cov_log=np.eye(2) * 1e-6,
                   frequency_hz=6.0, damping_ratio=0.1, frequency_ci95_hz=(5.94, 6.06),
                   damping_ratio_ci95=(0.09, 0.11), components={"noise": np.array([0.01, 0.1])})  # fmt: skip
    plain = replace(base, model_form="mount_lines")
    shifted = replace(plain, model_form="mount_lines_shifted", nuisance=np.array([0.6]), cost=7.0)
    w = form_weights({"a": plain, "b": shifted})
    assert w["b"] / w["a"] == pytest.approx(math.exp(2.0))
    w = form_weights({"a": plain, "b": replace(shifted, nuisance_penalty=4.0)})
    assert w["b"] / w["a"] == pytest.approx(math.exp(-1.0))
    # the residual scale still divides the cost: s2 = 2 halves the shift's gain
    w = form_weights({"a": replace(plain, chi2_reduced=2.0),
                      "b": replace(shifted, nuisance_penalty=4.0, chi2_reduced=2.0)})  # fmt: skip
    assert w["b"] / w["a"] == pytest.approx(math.exp(1.5 - 4.0))
    w = form_weights({"a": plain, "b": replace(shifted, nuisance_penalty=5000.0)})
    assert w["a"] == pytest.approx(1.0) and 0.0 <= w["b"] < 1e-300
    # both forms far from the best cost's scale: weights relative to the heaviest, not 0/0
    far = replace(plain, cost=shifted.cost + 800.0)
    w = form_weights({"a": far, "b": replace(shifted, nuisance_penalty=5000.0)})
    assert w == pytest.approx({"a": 1.0, "b": 0.0})


def test_variance_inflation_is_the_largest_term_over_the_noise_model() -> None:
    """max_t sd_t^2 / sd_noise^2 per parameter, at least 1; a gated-out (0) term adds nothing."""
    sds = {
        "noise": np.array([0.02, 0.10, 0.15]),
        "lack_of_fit": np.array([0.01, 0.12, 0.30]),
        "time_jackknife": np.array([0.03, 0.05, 0.20]),
        "band_jackknife": np.array([0.0, 0.0, 1.0]),
    }
    got = variance_inflation(sds)
    np.testing.assert_allclose(got, [(0.03 / 0.02) ** 2, (0.12 / 0.10) ** 2, (1.0 / 0.15) ** 2])
    # the noise model is one of the terms (never below it); one it pins (sd 0) counts as 1
    calm = {"noise": np.array([0.1, 0.0]), "lack_of_fit": np.array([0.05, 0.02])}
    np.testing.assert_allclose(variance_inflation(calm), [1.0, 1.0])
    assert np.isnan(variance_inflation({"noise": np.array([0.1]), "x": np.array([np.nan])}))[0]
