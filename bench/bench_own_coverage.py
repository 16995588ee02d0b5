"""Coverage and error of the fit's 95 % intervals on railvib's own simulator (the README's figures).

Run as ``python bench/bench_own_coverage.py [--seeds N] [--per-seed]``. Simulates the
coverage test's seeded hard runs (``tests/fit/coverage_kit.py``, seeds
1..N, default 24), fits each as ``railvib process`` does and prints per
parameter the coverage of the 95 % interval (an open bound counts as
covering), the median half-width of the bounded intervals and the median,
mean and rms of the relative error and its mean sign (all in %, of the true
value), in process. ``--per-seed`` also prints each seed's signed errors (%)
and the mode's model form, the figures the README compares code versions by
(run the script on each version's checkout). ``--compare BASE`` reads such
output of another version (a file) and prints, for seeds 1-24 and for all,
each parameter's median / mean / rms absolute error on both and the paired
per-seed difference of the absolute errors (this run minus ``BASE``, points)
with its 95 % bootstrap interval (4000 resamples, seeded) and the counts of
seeds worse / better / the same; ``--against NEW`` takes this run's errors
from a second file instead of simulating.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "fit")]

from coverage_kit import config, config_for, estimates, simulate_case  # noqa: E402
from railvib_testkit import covers, open_bound  # noqa: E402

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


def read_per_seed(path: Path) -> dict[int, dict[str, float]]:
    """Each seed's signed errors, %, from ``--per-seed`` output."""
    out = {}
    for line in path.read_text().splitlines():
        words = line.split()
        if len(words) > 2 and words[0] == "seed":
            pairs = dict(zip(words[2::2], words[3::2], strict=False))
            out[int(words[1])] = {p: float(pairs[p]) for p in PARAMETERS}
    return out


def paired(base: dict[int, dict[str, float]], new: dict[int, dict[str, float]]) -> list[str]:
    """The ``--compare`` lines (module docstring) over the seeds both hold."""
    seeds = sorted(set(base) & set(new))
    lines = []
    for label, chosen in (("seeds 1-24", [s for s in seeds if s <= 24]), ("all seeds", seeds)):
        lines.append(f"{label} ({len(chosen)}): base | new, median / mean / rms |error| %")
        for p in PARAMETERS:
            b = np.abs([base[s][p] for s in chosen])
            n = np.abs([new[s][p] for s in chosen])
            d = n - b
            rng = np.random.default_rng(0)
            boot = [d[rng.integers(0, d.size, d.size)].mean() for _ in range(4000)]
            lo, hi = np.percentile(boot, [2.5, 97.5])
            stats = lambda e: f"{np.median(e):.3f} / {e.mean():.3f} / {np.sqrt((e**2).mean()):.3f}"  # noqa: E731
            lines.append(
                f"  {p:22s} {stats(b)} | {stats(n)}  paired {d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"
                f"  worse {int(np.sum(d > 1e-9))} better {int(np.sum(d < -1e-9))}"
                f" same {int(np.sum(np.abs(d) <= 1e-9))}"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--per-seed", action="store_true", help="each seed's signed errors, %%")
    ap.add_argument("--compare", type=Path, help="--per-seed output of another version")
    ap.add_argument("--against", type=Path, help="with --compare: this version's, not simulated")
    args = ap.parse_args(argv)
    if args.against is not None:
        if args.compare is None:
            ap.error("--against needs --compare")
        print("\n".join(paired(read_per_seed(args.compare), read_per_seed(args.against))))
        return 0
    cfg, rows, mine_all = config(), [], {}
    for seed in range(1, args.seeds + 1):
        case = simulate_case(seed, cfg)
        fit = fit_run(case.run, config_for(cfg, case), None)
        mine = [(seed, *e) for e in estimates(fit, case.truth)]
        rows += mine
        # rounded as printed, so that a comparison of two printed runs gives the same figures
        mine_all[seed] = {p: round(100 * (v / t - 1), 2) for _, p, v, _, t, _ in mine}
        if args.per_seed:
            form = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")["model_form"]
            errs = "  ".join(f"{p} {100 * (v / t - 1):+.2f}" for _, p, v, _, t, _ in mine)
            print(f"seed {seed:2d}  {errs}  mode_form {form}", flush=True)
    for p, s in summary(rows).items():
        print(f"{p:22s} " + "  ".join(f"{k} {v:.3g}" for k, v in s.items()))
    if args.compare is not None:
        print("\n".join(paired(read_per_seed(args.compare), mine_all)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
