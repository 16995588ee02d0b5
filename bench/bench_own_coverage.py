"""Coverage and error of the fit's 95 % intervals on railvib's own simulator (the README's figures).

Run as ``python bench/bench_own_coverage.py [--seeds N] [--per-seed]``. Simulates the
coverage test's seeded hard runs (``tests/fit/coverage_kit.py``, seeds
1..N, default 24), fits each as ``railvib process`` does and prints per
parameter the coverage of the 95 % interval (an open bound counts as
covering), the median half-width of the bounded intervals and the median,
mean and rms of the relative error and its mean sign (all in %, of the true
value), in process. ``--per-seed`` also prints each seed's signed errors (%)
and the mode's model form, the figures the README compares code versions by
(run the script on each version's checkout).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "fit")]

from coverage_kit import (  # noqa: E402
    config,
    config_for,
    covers,
    estimates,
    open_bound,
    simulate_case,
)

from pipeline.fit.stage import fit_run  # noqa: E402

PARAMETERS = ("suspension_frequency", "suspension_damping", "mode_frequency", "mode_damping")


def summary(rows: list[tuple]) -> dict[str, dict[str, float]]:
    """Per parameter: coverage, median half-width and error statistics, % (module docstring)."""
    out = {}
    for p in PARAMETERS:
        r = [x for x in rows if x[1] == p and x[2] is not None]
        err = np.array([v / t - 1 for _, _, v, _, t, _ in r])
        covered = [covers(ci, t) for _, _, _, ci, t, _ in r]
        half = [
            (hi - lo) / 2 / v
            for _, _, v, (lo, hi), _, _ in r
            if not open_bound(lo) and not open_bound(hi)
        ]
        out[p] = {
            "n": len(r),
            "coverage_pct": 100 * float(np.mean(covered)),
            "median_half_width_pct": 100 * float(np.median(half)),
            "median_abs_error_pct": 100 * float(np.median(np.abs(err))),
            "mean_abs_error_pct": 100 * float(np.mean(np.abs(err))),
            "rms_error_pct": 100 * float(np.sqrt(np.mean(err**2))),
            "mean_error_pct": 100 * float(np.mean(err)),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--per-seed", action="store_true", help="each seed's signed errors, %%")
    args = ap.parse_args(argv)
    cfg, rows = config(), []
    for seed in range(1, args.seeds + 1):
        case = simulate_case(seed, cfg)
        fit = fit_run(case.run, config_for(cfg, case), None)
        mine = [(seed, *e) for e in estimates(fit, case.truth)]
        rows += mine
        if args.per_seed:
            form = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")["model_form"]
            errs = "  ".join(f"{p} {100 * (v / t - 1):+.2f}" for _, p, v, _, t, _ in mine)
            print(f"seed {seed:2d}  {errs}  mode_form {form}", flush=True)
    for p, s in summary(rows).items():
        print(f"{p:22s} " + "  ".join(f"{k} {v:.3g}" for k, v in s.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
