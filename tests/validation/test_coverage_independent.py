"""Coverage of the fit's 95 % intervals on the independent validation simulator (issue 25).

24 seeded runs (:data:`~tests.validation.campaign.TEST_SEEDS`; the method was
developed on :data:`~tests.validation.campaign.DEV_SEEDS`) of
:mod:`tests.validation.runs`: the converter at the car body's centre or
0.3-0.8 m from the diamond mode's node, either bogie leading, mount damping
ratio 0.05-0.15, the diamond mode 0.3-1 Hz above or below the hunting
frequency, hunting none / one / two episodes, low SNR. Each run is fitted as
``railvib process`` fits it (:func:`pipeline.fit.stage.fit_run`).

Each seed runs at its scenario's own length (60-360 s, as the issue asks;
the bench below prints the CPU time per run); ``RAILVIB_QUICK_VALIDATION=1`` caps
each at :data:`QUICK_MAX_S` for a quicker look (60-90 s: the limits are
stated for the full lengths, so a quick run may fail or pass differently).
``bench/bench_independent_coverage.py`` prints this campaign's table, the
README's. What is asserted: the fit runs on every seed and records its model
form and interval components; each done-when limit (coverage >= 90 %, median
half-width <= 2 % / 25 %, median error <= 0.5 % / 10 %, at most a quarter of
the intervals open) is its own test, and the limits the method does not meet
yet are strict expected failures that say what was measured (they fail loudly
the day they pass).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from railvib_testkit import covers

from .campaign import LIMITS, TEST_SEEDS, run_seed, summary
from .scenario import scenario

#: Longest run with ``RAILVIB_QUICK_VALIDATION=1``, s.
QUICK_MAX_S = 90.0
QUICK = os.environ.get("RAILVIB_QUICK_VALIDATION") == "1"
#: Done-when limits not met yet, with what was measured (the test seeds at their own lengths).
#: Every limit is met since session 11 (docs/identification.md §5.1 gives the figures).
NOT_MET: dict[tuple[str, str], str] = {}


#: one xdist worker runs the module, so its campaign (the module fixture) is fitted once
pytestmark = pytest.mark.xdist_group("independent_coverage")


@pytest.fixture(scope="module")
def rows() -> list[tuple]:
    out = []
    for seed in TEST_SEEDS:
        length = scenario(seed)["duration_s"]
        out += run_seed(seed, duration_s=min(length, QUICK_MAX_S) if QUICK else length)
    return out


def test_every_run_is_fitted_with_its_model_form(rows) -> None:
    assert len(rows) == 4 * len(TEST_SEEDS)
    forms = {(r[1], r[6]) for r in rows}
    assert {f for p, f in forms if p == "suspension_frequency"} & {
        "mount_lines",
        "mount_lines_shifted",
    }
    assert {f for p, f in forms if p.startswith("mode")} <= {
        "carbody_modal",
        "carbody_modal_scaled",
    }
    assert all(r[2] is not None for r in rows)


def _limit(parameter: str, kind: str, ok: bool, stats: dict) -> None:
    """Assert one done-when limit; a listed unmet one is an expected failure until it holds."""
    reason = NOT_MET.get((parameter, kind))
    if reason is None:
        assert ok, stats
    elif ok:
        pytest.fail(f"{parameter} {kind} is met now ({stats}): remove it from NOT_MET")
    else:
        pytest.xfail(f"{reason}; this run: {stats}")


@pytest.mark.parametrize("parameter", list(LIMITS))
def test_coverage(rows, parameter) -> None:
    stats = summary(rows)[parameter]
    _limit(parameter, "coverage", stats["coverage"] >= 0.90 and stats["open"] <= 0.25, stats)


@pytest.mark.parametrize("parameter", list(LIMITS))
def test_half_width(rows, parameter) -> None:
    stats = summary(rows)[parameter]
    _limit(parameter, "half_width", stats["half_width"] <= LIMITS[parameter][0], stats)


@pytest.mark.parametrize("parameter", list(LIMITS))
def test_error(rows, parameter) -> None:
    stats = summary(rows)[parameter]
    _limit(parameter, "error", stats["error"] <= LIMITS[parameter][1], stats)


def test_a_missed_interval_is_not_a_tight_one_far_off(rows) -> None:
    """Every bounded interval that misses is within 5 of its half-widths of the truth."""
    for seed, p, v, (lo, hi), truth, status, _ in rows:
        if covers([lo, hi], truth):
            continue
        assert abs(np.log(v / truth)) <= 5 * np.log(hi / lo) / 2, (
            seed,
            p,
            v,
            lo,
            hi,
            truth,
            status,
        )
