"""The fit's third pass on the independent simulator (issue 25): physics railvib did not write.

:mod:`tests.fit.test_fit_passes` checks the mechanism on railvib's own simulator. Here
development seed 1006 (the box near the diamond mode's node, whose FE car body has its
node 0.13 m from the uniform beam's) is fitted with its first pass's mode fit forced
``unresolved`` (the vehicle left at the config's mode): the second pass then builds the
mount-line form on the config's mode, and the third on the mode the second identified.
Measured: without the forcing the suspension reads +0.87 % / +7.2 % (frequency / damping,
its frequency interval missing the truth); forced, through the third pass, +0.48 % /
+2.9 %, every interval holding the truth.
"""

from __future__ import annotations

import pytest
from railvib_testkit import covers, force_unresolved_first_pass

import pipeline.fit.stage as stage

from .campaign import estimates, lateral_only, simulate

SEED = 1006


def test_third_pass_on_the_independent_simulator_keeps_every_interval_on_the_truth(monkeypatch):
    sim = simulate(SEED)
    built = force_unresolved_first_pass(monkeypatch)
    fit = stage.fit_run(lateral_only(sim.run), sim.config(), None)
    rows = {r[0]: r for r in estimates(sim, fit)}
    nominal = next(m.frequency_hz for m in sim.config().vehicle.modes if m.name == "diamond")
    truth_mode = rows["mode_frequency"][3]
    assert len(built) == 2 and built[0] == pytest.approx(nominal)
    assert built[1] == pytest.approx(truth_mode, rel=0.01)
    for name, (_, value, ci, truth, *_rest) in rows.items():
        assert covers(ci, truth), (name, value, ci, truth)
    assert abs(rows["suspension_frequency"][1] / rows["suspension_frequency"][3] - 1) < 0.01
    assert abs(rows["suspension_damping"][1] / rows["suspension_damping"][3] - 1) < 0.06
