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


class StageTimer:
    """Wall seconds per stage of one run, for ``run.json`` ``timings_s``.

    Each :meth:`lap` charges the time since the previous lap (or ``t0``) to
    ``stage``, so the laps add up to the run's wall time.
    """

    def __init__(self, t0: float | None = None) -> None:
        self._last = time.perf_counter() if t0 is None else t0
        self.seconds: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + (now - self._last)
        self._last = now

    def rounded(self) -> dict[str, float]:
        """The laps, s, to the microsecond."""
        return {k: round(v, 6) for k, v in self.seconds.items()}


def peak_rss_mb() -> float:
    """This process's peak resident memory, MB (Linux ``VmHWM``, else ``ru_maxrss``).

    ``VmHWM`` is the process's own peak; ``ru_maxrss`` of a forked worker can
    carry its parent's peak over the fork.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError):
        pass
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1 << 20) if sys.platform == "darwin" else rss / 1024  # bytes on macOS, else KB
