"""Coverage of the fit's 95 % intervals on the independent validation simulator (the README's table).

Run as ``python bench/bench_independent_coverage.py [--seeds test|dev] [--max-duration S]
[--jsonl OUT]``. Simulates each seed of :mod:`tests.validation.campaign`
(``test``: the test's seeds 1-24 at their own lengths, 60-360 s; ``dev``: the
development seeds), fits its lateral channels as ``railvib process`` does and
prints per parameter the coverage, the median half-width, the median error
and the share of open intervals, plus the CPU time per run. ``--jsonl``
writes one row per estimate.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path[:0] = [
    str(Path(__file__).resolve().parents[1]),
    str(Path(__file__).resolve().parents[1] / "tests"),
]

from tests.validation.campaign import DEV_SEEDS, TEST_SEEDS, run_seed, summary, table  # noqa: E402
from tests.validation.scenario import scenario  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", choices=("test", "dev"), default="test")
    ap.add_argument("--max-duration", type=float, default=None, help="cap each run's length, s")
    ap.add_argument("--jsonl", type=Path, default=None)
    args = ap.parse_args(argv)
    seeds = TEST_SEEDS if args.seeds == "test" else DEV_SEEDS
    rows, cpu = [], []
    for seed in seeds:
        over = {}
        if args.max_duration is not None:
            over["duration_s"] = min(scenario(seed)["duration_s"], args.max_duration)
        t = time.process_time()
        mine = run_seed(seed, **over)
        cpu.append(time.process_time() - t)
        rows += mine
        if args.jsonl:
            with args.jsonl.open("a", encoding="utf-8") as fh:
                for r in mine:
                    fh.write(json.dumps(r, default=float) + "\n")
    print(table(summary(rows)))
    print(f"\n{len(seeds)} runs, CPU {sum(cpu):.1f} s ({sum(cpu) / len(cpu):.2f} s per run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
