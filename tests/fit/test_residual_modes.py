"""The car body's higher modes in a mode fit (model.identify.residual, issue 25)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from fit_synth import FS, converter, mode_record, vehicle_with_mode

import model.identify.modes as modes
from model.beam import free_free_roots
from model.carbody import carbody_point
from model.identify import identify_mode
from model.identify.residual import residual_names, with_residual_modes
from model.params import ModeParams

INPUTS = ["bogie1.y", "bogie2.y"]


def test_residual_modes_are_the_next_orders_at_the_uniform_beams_ratios():
    veh = with_residual_modes(vehicle_with_mode(8.0, 0.03), "diamond")
    extra = [m for m in veh.modes if m.name in residual_names(veh, "diamond")]
    lam = free_free_roots(3)
    assert [m.order for m in extra] == [2, 3]
    np.testing.assert_allclose(
        [m.frequency_hz for m in extra], 8.0 * (lam[1:] / lam[0]) ** 2, rtol=1e-12
    )
    np.testing.assert_allclose([m.frequency_hz / 8.0 for m in extra], [2.7565, 5.4039], atol=1e-4)
    # an order the config already lists is not added twice
    listed = replace(
        vehicle_with_mode(8.0, 0.03),
        modes=(*vehicle_with_mode(8.0, 0.03).modes, ModeParams("s", "lateral", 2, 21.0, 0.02)),
    )
    assert [m.order for m in with_residual_modes(listed, "diamond").modes].count(2) == 1


def _forced(level: int):
    """``_select_form`` that takes ``level`` whenever it was solved."""
    return lambda solved: level if level in solved else max(solved)


def test_the_residual_form_finds_the_higher_modes_of_a_car_body_that_has_them(monkeypatch):
    """Truth: railvib's car body with the diamond at 8.5 Hz and the 2nd and 3rd bending orders
    at the uniform beam's ratios (the residual modes exactly, amplitude 1); the config lists the
    diamond alone. The residual form finds the amplitude 1 and a frequency nearer the truth than
    the scaled form without it (which lowers the mode to make up for the missing background)."""
    eq = [converter(6.8, 0.1)]
    lam = free_free_roots(3)
    truth = vehicle_with_mode(8.5, 0.03)
    higher = [ModeParams(f"b{k}", "lateral", k, 8.5 * (lam[k - 1] / lam[0]) ** 2, 0.03)
              for k in (2, 3)]  # fmt: skip
    truth = replace(truth, modes=(*truth.modes, *higher))
    prior = vehicle_with_mode(8.2, 0.03)
    xs = (4.5, 10.0, 12.3, 20.5)
    frames, ys = mode_record(
        7, truth, eq, 300.0, [carbody_point(truth, x, "lateral") for x in xs], noise=0.02
    )
    with_res = with_residual_modes(prior, "diamond")  # the points carry the residual modes' shapes
    pts = [carbody_point(with_res, x, "lateral") for x in xs]
    fits = {}
    for level in (1, 2):
        monkeypatch.setattr(modes, "_select_form", _forced(level))
        fits[level] = identify_mode(frames, ys, FS, pts, prior, eq, "diamond", INPUTS)
    assert fits[2].model_form == "carbody_modal_residual"
    assert abs(fits[2].nuisance[len(xs)] - 1.0) < 0.3  # the amplitude r, after the shape scales
    err = {k: abs(f.frequency_hz / 8.5 - 1) for k, f in fits.items()}
    assert err[2] < 0.7 * err[1], err
    assert fits[2].frequency_ci95_hz[0] <= 8.5 <= fits[2].frequency_ci95_hz[1]
