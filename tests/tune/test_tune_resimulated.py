"""``tune`` against a re-simulated truth: the simulator swept over the mount, same excitation.

For a type B equipment near the car body's centre (broadband frames) and a
type C near an end (in-phase hunting at 6.5 Hz on top): the recommended
frequency is within 3 % of the optimum the simulator gives at the
recommended damping (vertex of a parabola through the sweep's lowest point),
and the predicted floor rms improvement over the current mount is within
10 % of the improvement the simulator gives when re-run with the recommended mount.
"""

from __future__ import annotations

import numpy as np
import pytest
from tune_kit import parabola_minimum, simulate, simulated_rms, truth_case

from model.excitation import HuntingSpec
from model.params import EquipmentParams
from pipeline.tune.result import tune_entry

LIMITS = {"max_static_deflection_mm": 10.0, "mount_stroke_mm": None, "mount_count": 8}
#: sweep around the recommended frequency (relative)
SWEEP = np.array([0.97, 0.985, 1.0, 1.015, 1.03])

CASES = {
    # 3 t at the centre, no excitation: type B; current mount 9 Hz, 8 %
    "B_centre": (
        EquipmentParams("box", 3000.0, 12.75, 2.5, 1.0, 1.0, damping_ratio=0.08),
        9.0,
        (),
        "B",
    ),
    # 1.5 t near the front end, no excitation: type C; current 8 Hz, 8 %; hunting 6.5 Hz
    "C_end": (
        EquipmentParams("box", 1500.0, 4.0, 1.6, 1.0, 1.0, damping_ratio=0.08),
        8.0,
        (HuntingSpec(0.0, 200.0, 6.5, 3.0, bogie=None, ramp_s=0.0),),
        "C",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_recommendation_matches_resimulated_optimum(name: str) -> None:
    base, f_now, hunting, kind = CASES[name]
    eq = base.with_frequency(f_now)
    now = simulate(eq, f_now, eq.damping_ratio, hunting)
    entry = tune_entry([truth_case(eq, now, 6.5 if hunting else None)], eq, "lateral", dict(LIMITS))
    assert entry["type"] == kind
    opt = entry["optimum"]
    assert opt["binding"] == []  # an interior optimum: the comparison is not decided by a bound
    f_rec, z_rec = opt["frequency_hz"], opt["damping_ratio"]
    sweep = f_rec * SWEEP
    rms = np.array([simulated_rms(simulate(eq, f, z_rec, hunting)) for f in sweep])
    f_sim = parabola_minimum(sweep, rms)
    assert abs(f_rec / f_sim - 1) < 0.03, (f_rec, f_sim, rms)
    simulated = 1 - rms[2] / simulated_rms(now)  # SWEEP[2] == 1: the recommended mount
    predicted = opt["improvement_pct"] / 100
    assert simulated > 0.05  # a real improvement to compare
    assert abs(predicted - simulated) <= 0.10 * simulated, (predicted, simulated)
    # the current mount's predicted level itself, against the simulator's (same excitation)
    assert entry["current"]["floor_weighted_rms_ms2"] == pytest.approx(simulated_rms(now), rel=0.1)
