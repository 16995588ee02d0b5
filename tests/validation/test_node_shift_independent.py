"""The node shift on the independent simulator, whose FE car body's node is not the model's (issue 25).

Development seed 1006: the box near the diamond mode's node. Here the shift is a feature of
the data (fitted -0.37 m, its spread over time and frequency bands within 1.3 times the noise
model's), so charging it its variance inflation leaves it the weight: the suspension
frequency reads +0.87 %, against +4.9 % with the node fixed at the uniform beam's.
:mod:`tests.fit.test_node_shift_evidence` checks the other side on railvib's own simulator.
Akaike's count kept this weight too: the test guards against a penalty too large for a real
shift (it fails with every inflation set to 1000), not against a return to that count.
"""

from __future__ import annotations

from railvib_testkit import covers

from pipeline.fit.stage import fit_run

from .campaign import estimates, lateral_only, simulate

SEED = 1006


def test_a_node_the_data_show_keeps_its_weight() -> None:
    sim = simulate(SEED)
    fit = fit_run(lateral_only(sim.run), sim.config(), None)
    eq = next(e for e in fit["equipment"] if e["direction"] == "lateral")
    assert eq["model_forms"]["mount_lines_shifted"] > 0.9
    assert eq["model_form"] == "mount_lines_shifted"
    rows = {r[0]: r for r in estimates(sim, fit)}
    _, value, ci, truth, *_ = rows["suspension_frequency"]
    assert abs(value / truth - 1) < 0.015
    _, value, ci, truth, *_ = rows["suspension_damping"]
    assert covers(ci, truth) and abs(value / truth - 1) < 0.09
