"""Coverage of the 95 % intervals on seeded hard runs of the project's simulator (issue 16).

24 runs (seeds 1..24, :mod:`coverage_kit`) vary the SNR, the length, the
hunting (none, one event, two events and a near miss, a frequency ramp as
the speed rises), the diamond mode's distance to the hunting and the
converter's position (centre or near the mode's node). The truth is the
simulator's: the converter's uncoupled lateral suspension frequency and
mount damping ratio, the diamond mode's frequency and damping ratio (the
``[[vehicle.modes]]`` parameters the fit reports). The method was tuned on
seeds 1000-1015, never on these.

Asserted per parameter: the interval covers the truth in at least 90 % of
the runs (an open interval, null bounds, covers; at most a quarter of them
may be open), the median half-width of the bounded ones is at most 2 % of
the value for frequencies and 25 % for damping ratios, and the median
error is within 1 % (frequencies) and 15 % (damping ratios).
"""

from __future__ import annotations

import numpy as np
import pytest
from coverage_kit import config, config_for, estimates, simulate_case
from railvib_testkit import covers, open_bound

from pipeline.fit.stage import fit_run

SEEDS = range(1, 25)
LIMITS = {  # median half-width, median |error|, both as a fraction of the value
    "suspension_frequency": (0.02, 0.01),
    "suspension_damping": (0.25, 0.15),
    "mode_frequency": (0.02, 0.01),
    "mode_damping": (0.25, 0.15),
}


#: one xdist worker runs the module, so its campaign (the module fixture) is fitted once
pytestmark = pytest.mark.xdist_group("own_coverage")


@pytest.fixture(scope="module")
def table() -> list[tuple[int, str, float | None, list, float, str]]:
    """``(seed, parameter, value, ci95, truth, status)`` of every run (simulated once)."""
    cfg = config()
    rows = []
    for seed in SEEDS:
        case = simulate_case(seed, cfg)
        fit = fit_run(case.run, config_for(cfg, case), None)
        rows += [(seed, *e) for e in estimates(fit, case.truth)]
    return rows


@pytest.mark.parametrize("parameter", list(LIMITS))
def test_intervals_cover_the_truth_and_stay_useful(table, parameter):
    rows = [r for r in table if r[1] == parameter]
    assert len(rows) == len(SEEDS)
    covered = [covers(ci, truth) for _, _, _, ci, truth, _ in rows]
    missed = [
        (s, v, ci, truth, st)
        for (s, _, v, ci, truth, st), c in zip(rows, covered, strict=True)
        if not c
    ]
    assert np.mean(covered) >= 0.90, missed
    bounded = [(v, ci) for _, _, v, ci, _, _ in rows if not any(map(open_bound, ci))]
    assert len(bounded) >= 0.75 * len(rows)
    half = np.median([(hi - lo) / 2 / v for v, (lo, hi) in bounded])
    errors = [abs(v / truth - 1) for _, _, v, _, truth, _ in rows if v is not None]
    max_half, max_error = LIMITS[parameter]
    assert half <= max_half
    assert np.median(errors) <= max_error
    # and a wrong interval is not a tight one far off: within 3 half-widths of the truth
    for s, v, (lo, hi), truth, st in missed:
        if not open_bound(lo) and not open_bound(hi):
            assert abs(np.log(v / truth)) <= 3 * np.log(hi / lo) / 2, (s, st)
