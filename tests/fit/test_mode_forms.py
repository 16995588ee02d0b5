"""The car-body mode fit's forms: variable projection, the higher modes' terms, the secondary
dampers' scale and the choice of form (model.identify.modes, mode_model, projection)."""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest
from fit_synth import FS, converter, mode_record, vehicle_with_mode
from scipy import optimize

from model.identify import identify_mode
from model.identify.mode_model import ROTATION_BOUNDS, higher_modes, with_rotation
from model.identify.modes import form_spread
from model.identify.projection import _bounded_lstsq

INPUTS = ["bogie1.y", "bogie2.y"]
OUTS = ["carbody_at_converter", "carbody_centre"]


def test_bounded_lstsq_matches_scipys_bounded_solver():
    """One bounded coefficient (the shape scale) and two free ones, active and inactive bound."""
    rng = np.random.default_rng(4)
    a = rng.normal(size=(60, 3))
    lo, hi = np.array([0.5, -np.inf, -np.inf]), np.array([2.0, np.inf, np.inf])
    for x_true in ([1.2, 0.3, -0.7], [3.0, 0.3, -0.7], [0.1, 1.0, 2.0]):
        b = a @ np.array(x_true) + 0.05 * rng.normal(size=60)
        ref = optimize.lsq_linear(a, b, bounds=(lo, hi)).x
        np.testing.assert_allclose(_bounded_lstsq(a, b, lo, hi), ref, atol=1e-6)


def test_an_unseen_column_is_held_neutral():
    a = np.column_stack([np.zeros(10), np.arange(10.0)])
    x = _bounded_lstsq(a, 2 * np.arange(10.0), np.array([0.5, -np.inf]), np.array([2.0, np.inf]))
    np.testing.assert_allclose(x, [1.0, 2.0])


def test_higher_modes_shape_is_the_quasi_static_closed_form():
    """``(k + i w c) / (k + w_n c) / (1 - (f / f_+)^2)``, f_+ = 2.757 f_1 (the beam's roots)."""
    veh = vehicle_with_mode(8.0, 0.03)
    prior = veh.modes[0]
    f = np.array([0.0, 8.0, 12.0])
    cols = higher_modes(veh, prior, f, 2)
    k, c = veh.secondary_lateral_stiffness_n_per_m, veh.secondary_lateral_damping_ns_per_m
    f_next = 8.0 * (7.85320462 / 4.73004075) ** 2
    want = (k + 2j * np.pi * f * c) / (k + 2 * np.pi * 8.0 * c) / (1 - (f / f_next) ** 2)
    np.testing.assert_allclose(cols[0][:, 0], want, rtol=1e-6)
    np.testing.assert_allclose(cols[1][:, 1], want, rtol=1e-6)
    assert not np.any(cols[0][:, 1]) and not np.any(cols[1][:, 0])


def _with_background(frames, outs, veh, amplitude):
    """Each output plus ``amplitude`` times the higher modes' shape applied to bogie 1's motion."""
    n = frames[0].size
    f = np.fft.rfftfreq(n, 1.0 / FS)
    g = higher_modes(veh, veh.modes[0], f, 2)[0][:, 0]
    extra = np.fft.irfft(amplitude * g * np.fft.rfft(frames[0]), n=n)
    return [y + extra for y in outs]


@functools.cache
def _fit_with_background():
    """A converter and a diamond mode at 8.6 Hz with a 0.08 background at bogie 1; its fit.

    Computed once: three tests read it, none changes it.
    """
    eq, truth = [converter(6.8, 0.1)], vehicle_with_mode(8.6, 0.03)
    frames, outs = mode_record(5, truth, eq, 200.0, OUTS, noise=0.05)
    outs = _with_background(frames, outs, truth, 0.08)
    fit = identify_mode(frames, outs, FS, OUTS, vehicle_with_mode(8.5, 0.03), eq, "diamond", INPUTS)
    return eq, fit


def test_the_higher_modes_terms_are_identified_and_keep_the_mode_right():
    """A car body with a quasi-static background the model lacks: the scaled form takes it."""
    eq, fit = _fit_with_background()
    assert fit.model_form == "carbody_modal_scaled"
    b = fit.nuisance[len(OUTS) : 3 * len(OUTS)].reshape(len(OUTS), 2)  # (output, bogie)
    np.testing.assert_allclose(b[:, 0], 0.08, atol=0.015)
    np.testing.assert_allclose(b[:, 1], 0.0, atol=0.015)
    assert abs(fit.frequency_hz / 8.6 - 1) < 0.003
    assert abs(fit.damping_ratio / 0.03 - 1) < 0.12


def test_the_secondary_dampers_scale_is_identified():
    """The config's dampers 25 % weaker than the vehicle's: the scale comes out near 1.25."""
    eq, truth = [converter(6.8, 0.1)], vehicle_with_mode(8.6, 0.03)
    frames, outs = mode_record(6, truth, eq, 200.0, OUTS, noise=0.05)
    outs = _with_background(frames, outs, truth, 0.05)  # the scaled form is the one taken
    c = truth.secondary_lateral_damping_ns_per_m
    prior = replace(vehicle_with_mode(8.5, 0.03), secondary_lateral_damping_ns_per_m=c / 1.25)
    fit = identify_mode(frames, outs, FS, OUTS, prior, eq, "diamond", INPUTS)
    assert fit.model_form == "carbody_modal_scaled"
    sigma = np.exp(fit.nuisance[3 * len(OUTS)])
    assert abs(sigma / 1.25 - 1) < 0.08, sigma
    assert abs(fit.frequency_hz / 8.6 - 1) < 0.005
    assert fit.frequency_ci95_hz[0] <= 8.6 <= fit.frequency_ci95_hz[1]


def test_an_exact_model_keeps_the_plain_form():
    """Data from the fit's own model: the nuisances do not pay their BIC price."""
    eq, truth = [converter(6.8, 0.1)], vehicle_with_mode(8.6, 0.03)
    for seed in (7, 8):
        frames, outs = mode_record(seed, truth, eq, 200.0, OUTS)
        prior = vehicle_with_mode(8.5, 0.03)
        fit = identify_mode(frames, outs, FS, OUTS, prior, eq, "diamond", INPUTS)
        assert fit.model_form == "carbody_modal", seed


def test_the_forms_spread_is_the_equal_weight_between_forms_term_of_the_frequency():
    """``0.98 |ln f_scaled - ln f_plain|`` (1.96 sd of two equally weighted values), damping 0."""
    solved = {False: (None, np.log([8.0, 0.03, 1.0])), True: (None, np.log([8.08, 0.02, 1.0]))}
    np.testing.assert_allclose(form_spread(solved), [0.98 * np.log(8.08 / 8.0), 0.0])
    swapped = {False: solved[True], True: solved[False]}
    np.testing.assert_allclose(form_spread(swapped), form_spread(solved))


def test_the_forms_spread_widens_the_frequency_interval():
    """A fit whose forms differ: the interval holds the spread in quadrature, the damping's not."""
    eq, fit = _fit_with_background()
    spread = fit.components["model_form"]
    assert spread[0] > 1e-4 and spread[1] == 0.0
    others = np.max([fit.components[k][0] for k in ("noise", "lack_of_fit")])
    half = 0.5 * np.log(fit.frequency_ci95_hz[1] / fit.frequency_ci95_hz[0])
    assert half >= np.hypot(others, spread[0]) - 1e-9
    assert "model forms" in fit.ci_basis


def test_the_rotation_scale_divides_the_rotation_inertia_alone():
    """rho scales the yaw frequency: the yaw inertia over rho^2; mass and mounts (the coupling) kept."""
    eq = converter(6.8, 0.1)
    (out,) = with_rotation([eq], "lateral", [1.25])
    assert out.yaw_inertia == pytest.approx(eq.yaw_inertia / 1.25**2)
    assert out.pitch_inertia == pytest.approx(eq.pitch_inertia)
    assert out.mass_kg == eq.mass_kg
    assert out.lateral_stiffness_n_per_m == eq.lateral_stiffness_n_per_m


def test_the_scaled_forms_nuisances_end_with_the_rotation_scales():
    """(s_j, b_jb, sigma, rho_e): no coupling scale; the second suspension pass reads rho last."""
    eq, fit = _fit_with_background()
    assert fit.model_form == "carbody_modal_scaled"
    assert fit.nuisance.size == len(OUTS) * (1 + len(INPUTS)) + 1 + len(eq)
    lo, hi = np.log(ROTATION_BOUNDS)
    assert lo <= fit.nuisance[-1] <= hi
