"""The node shift's evidence on railvib's own simulator, whose node is the model's (issue 25).

Development seed 58 of :mod:`coverage_kit` (outside the coverage test's seeds 1-24): a
50 s run, the diamond mode at 8.0 Hz, the converter 0.6 m from the mode's node. The
shifted mount-line form lowers the cost by 7.7 (s2 1.9) with the shift at 0.92 m, but the
shift is not a feature of the data: the delete-one-band jackknife spreads it by 1.0 m
against the noise model's 0.15 m (a variance inflation of about 44). Counted as one
parameter (Akaike) the shifted form took 96 % of the weight and read the suspension
frequency -0.68 %, its damping +3.9 % and the diamond damping +10.3 %; charged its
inflation (:func:`model.identify.intervals.form_weights`) it takes none, and
the fit reads what the fixed-node form reads (-0.22 %, +2.7 %, +0.3 %).
:mod:`tests.validation.test_node_shift_independent` checks the other side: a node the
data do show is kept.

Truth: the simulator's parameters; limits in per cent of them.
"""

from __future__ import annotations

from coverage_kit import config, config_for, estimates, simulate_case

from pipeline.fit.stage import fit_run

SEED = 58


def test_a_shift_that_only_fits_one_band_takes_no_weight() -> None:
    cfg = config()
    case = simulate_case(SEED, cfg)
    fit = fit_run(case.run, config_for(cfg, case))
    eq = next(e for e in fit["equipment"] if e["name"] == "converter")
    assert eq["model_forms"]["mount_lines_shifted"] < 0.05
    assert eq["model_form"] == "mount_lines"
    err = {p: 100 * (v / t - 1) for p, v, _ci, t, _st in estimates(fit, case.truth)}
    assert abs(err["suspension_frequency"]) < 0.4
    assert abs(err["suspension_damping"]) < 3.3
    assert abs(err["mode_damping"]) < 4.0
