"""Progress lines on long work: per run and per stage, on stderr.

Silent with ``--quiet`` or when stderr is not a terminal (CI logs, pipes), so
tables and JSON on stdout are never interleaved with progress.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path


class Progress:
    """Prints ``railvib: <what>: <stage> ...`` lines unless quiet."""

    def __init__(self, what: str, quiet: bool = False, total: int | None = None) -> None:
        self.what = what
        self.quiet = quiet
        self.total = total
        self.n_done = 0
        self.t0 = time.perf_counter()
        self._last_tick = 0.0

    def _say(self, text: str) -> None:
        if not self.quiet:
            print(f"railvib: {self.what}: {text}", file=sys.stderr, flush=True)

    def stage(self, name: str) -> None:
        self._say(f"{name} ...")

    def tick(self, text: str) -> None:
        now = time.perf_counter()
        if now - self._last_tick >= 2.0:  # at most every 2 s
            self._last_tick = now
            self._say(text)

    def done(self) -> None:
        self._say(f"done in {time.perf_counter() - self.t0:.1f} s")

    def run_done(self, outcome) -> None:
        self.n_done += 1
        of = f"/{self.total}" if self.total else ""
        self._say(f"[{self.n_done}{of}] {outcome.name}: {outcome.status} ({outcome.seconds:.1f} s)")

    def summary(self, outcomes: Sequence, out: Path) -> None:
        counts: dict[str, int] = {}
        for o in outcomes:
            counts[o.status] = counts.get(o.status, 0) + 1
        parts = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
        self._say(f"{parts}; outputs in {out}")
