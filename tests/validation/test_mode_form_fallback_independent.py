"""The mode fit's form fallback on the independent simulator (issue 25): physics railvib did not write.

:mod:`tests.fit.test_fit_passes` checks the fallback on railvib's own simulator (seed 27, a
first pass). Here development seed 1069 (60 s, a 3.3 t box at the car body's centre, the
mode at 8.15 Hz with damping 0.017, two hunting episodes) reaches it in the final pass:
the BIC prefers the scaled form, whose nuisances leave the damping unbounded (``unresolved``;
in the first pass it sat on its bound), and the fixed-shape form is reported instead. Measured:
8.05 Hz [7.82, 8.28] and damping 0.051 [0.011, 0.243], ``resolution_limited`` (the record too
short for the bins the damping needs, so it reads high, and says so), ``model_form_reason``
``other_form_unresolved``. Without the fallback the mode is ``unresolved`` with null bounds.
"""

from __future__ import annotations

from railvib_testkit import covers

from pipeline.fit.stage import fit_run

from .campaign import lateral_only, simulate

SEED = 1069


def test_the_fixed_form_reported_when_the_bics_form_cannot_bound_the_mode() -> None:
    sim = simulate(SEED)
    fit = fit_run(lateral_only(sim.run), sim.config(), None)
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    truth = sim.truth["modes"]["diamond"]
    assert md["model_form"] == "carbody_modal"
    assert md["model_form_reason"] == "other_form_unresolved"
    assert md["status"] == "resolution_limited"
    assert covers(md["frequency_ci95_hz"], truth["frequency_hz"])
    assert covers(md["damping_ratio_ci95"], truth["damping_ratio"])
    assert None not in md["frequency_ci95_hz"] and None not in md["damping_ratio_ci95"]
    assert abs(md["frequency_hz"] / truth["frequency_hz"] - 1) < 0.02
