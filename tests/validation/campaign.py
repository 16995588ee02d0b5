"""The coverage campaign on the validation simulator: which seeds, what is compared, the table.

Shared by ``tests/validation/test_coverage_independent.py`` (24 seeds at the
shortest honest settings) and ``bench/bench_independent_coverage.py`` (the
README's table). Per run: the converter's lateral suspension (frequency,
damping ratio) and the diamond-type mode (frequency, damping ratio), fitted
by :func:`pipeline.fit.stage.fit_run` exactly as ``railvib process`` fits
them, against :mod:`.runs`' truth. Only the lateral channels are fitted
(the vertical plane is simulated and its fits are the bench's).

The method was developed on seeds 1000-1031; the test uses 1-24.
"""

from __future__ import annotations

import math

import numpy as np
from railvib_testkit import covers, open_bound

from pipeline.fit.stage import fit_run
from pipeline.types import Run

from .runs import Simulated, simulate

#: Parameters compared, and the done-when limits: median half-width and median |error| (fractions).
LIMITS = {
    "suspension_frequency": (0.02, 0.005),
    "suspension_damping": (0.25, 0.10),
    "mode_frequency": (0.02, 0.005),
    "mode_damping": (0.25, 0.10),
}
#: Test seeds and development seeds.
TEST_SEEDS = tuple(range(1, 25))
DEV_SEEDS = tuple(range(1000, 1032))


def lateral_only(run: Run) -> Run:
    """The run with its lateral channels only."""
    keep = {k: c for k, c in run.channels.items() if c.direction == "lateral"}
    return Run(run.name, run.source, keep)


def estimates(sim: Simulated, fit: dict) -> list[tuple]:
    """``(parameter, value, ci95, truth, status, model_form)`` of the converter's lateral fit and the mode."""
    eq = next(e for e in fit["equipment"] if e["direction"] == "lateral")
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    t_eq, t_md = sim.truth["equipment"]["lateral"], sim.truth["modes"]["diamond"]
    return [
        ("suspension_frequency", eq["suspension_frequency_hz"], eq["suspension_frequency_ci95_hz"],
         t_eq["frequency_hz"], eq["status"], eq["model_form"]),
        ("suspension_damping", eq["damping_ratio"], eq["damping_ratio_ci95"],
         t_eq["damping_ratio"], eq["status"], eq["model_form"]),
        ("mode_frequency", md["frequency_hz"], md["frequency_ci95_hz"], t_md["frequency_hz"],
         md["status"], md["model_form"]),
        ("mode_damping", md["damping_ratio"], md["damping_ratio_ci95"], t_md["damping_ratio"],
         md["status"], md["model_form"]),
    ]  # fmt: skip


def run_seed(seed: int, **overrides: object) -> list[tuple]:
    """Simulate and fit one seed: ``(seed, parameter, value, ci95, truth, status, model_form)`` rows."""
    sim = simulate(seed, **overrides)
    fit = fit_run(lateral_only(sim.run), sim.config(), None)
    return [(seed, *e) for e in estimates(sim, fit)]


def summary(rows: list[tuple]) -> dict[str, dict[str, float]]:
    """Per parameter: coverage, median half-width and median |error| (fractions), open share, n.

    ``coverage`` counts an open bound as covering its side (an interval that
    says "unbounded" is not wrong); ``bounded_coverage`` is over the bounded
    intervals alone, the set the half-width describes, so neither can hide the other.
    """
    out = {}
    for p in LIMITS:
        mine = [r for r in rows if r[1] == p]
        bounded = [
            (v, ci) for _, _, v, ci, *_ in mine if v is not None and not any(map(open_bound, ci))
        ]
        errors = [abs(v / t - 1) for _, _, v, _, t, *_ in mine if v is not None]
        out[p] = {
            "n": len(mine),
            "coverage": float(np.mean([covers(ci, t) for _, _, _, ci, t, *_ in mine])),
            "half_width": float(np.median([(hi - lo) / 2 / v for v, (lo, hi) in bounded]))
            if bounded
            else math.nan,
            "error": float(np.median(errors)) if errors else math.nan,
            "open": 1.0 - len(bounded) / max(len(mine), 1),
            "bounded_coverage": float(
                np.mean(
                    [covers(ci, t) for _, _, _, ci, t, *_ in mine if not any(map(open_bound, ci))]
                )
            )
            if bounded
            else math.nan,
        }
    return out


def table(stats: dict[str, dict[str, float]]) -> str:
    """The README's table (Markdown)."""
    lines = [
        "| parameter | coverage of the 95 % CI | of the bounded ones | median half-width "
        "| median error | open intervals |",
        "|---|---|---|---|---|---|",
    ]
    names = {
        "suspension_frequency": "suspension frequency",
        "suspension_damping": "suspension damping",
        "mode_frequency": "diamond frequency",
        "mode_damping": "diamond damping",
    }
    for p, s in stats.items():
        lines.append(
            f"| {names[p]} | {100 * s['coverage']:.0f} % | {100 * s['bounded_coverage']:.0f} % | "
            f"{100 * s['half_width']:.2g} % | "
            f"{100 * s['error']:.2g} % | {100 * s['open']:.0f} % |"
        )
    return "\n".join(lines)
