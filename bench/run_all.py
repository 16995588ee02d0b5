"""Every benchmark in one command: ``python bench/run_all.py [--quick]``.

Each benchmark prints its figures as ratios to a floor or baseline measured in
the same run; ``--quick`` shortens the runs (6 -> 2 minutes of data, 60 -> 20
minutes for the memory figures; ``bench_memory.py`` then skips its 10-h run)
for a smoke check.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    q = args.quick
    runs = [
        ["bench_ingest.py", "--minutes", "2" if q else "6"],
        ["bench_analysis.py", "--minutes", "5" if q else "20"],
        ["bench_model.py"],
        [
            "bench_watch.py",
            "--latency-seconds",
            "30" if q else "60",
            "--keepup-seconds",
            "60" if q else "120",
        ],
        ["bench_query.py", "--runs", "200" if q else "1000"],
        ["bench_readers.py", "--minutes", "5" if q else "60"],
        ["bench_inspect.py", "--minutes", "5" if q else "60"],
        ["bench_memory.py", *(["--quick"] if q else [])],
        [
            "bench_scale.py",
            "--short-minutes",
            "2" if q else "6",
            "--long-minutes",
            "20" if q else "60",
        ],
    ]
    failed = 0
    for cmd in runs:
        print(f"== {cmd[0]}", flush=True)
        failed += subprocess.run([sys.executable, str(HERE / cmd[0]), *cmd[1:]]).returncode != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
