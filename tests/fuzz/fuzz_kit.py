"""The fuzz suite's kit: small seeded runs, the CLI in a child process under a timeout, the promised outcomes.

Every fuzz case builds a hostile input from a small clean run (:func:`base_mcap`,
:func:`base_csv_dir` with :data:`BASE_CHANNELS`), runs ``railvib`` as a user
would (:func:`run_cli`: a child process, so a hang is a failure and not a
stuck suite) and asserts one of the two outcomes the contract allows:

- :meth:`Outcome.refused`: exit 2 and one line ``railvib: error: ...`` naming
  the culprit (file, run, channel, topic, field or key), no traceback;
- :meth:`Outcome.processed`: exit 0 with the fault recorded in the run's
  ``quality.parquet`` (or ``run.json``).

Never exit 1 (an internal error) and never a hang (:data:`TIMEOUT_S`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pipeline.io.csv.writer import CsvFile, write_csv_run
from pipeline.io.mcap.writer import ArraySeries, ScalarSeries, write_mcap_run

REPO = Path(__file__).resolve().parents[2]
#: Seconds a single ``railvib`` call may take before the case counts as a hang.
TIMEOUT_S = 90.0
RATE_HZ = 2000.0
SPEED_RATE_HZ = 10.0
#: Hunting burst of the base run on bogie 1: 7 Hz, 1.0 g (above the 8 m/s² default threshold), 3 s to 6 s.
HUNT_HZ, HUNT_G, HUNT_SPAN_S = 7.0, 1.0, (3.0, 6.0)

#: The base runs' channels: two bogie frames, one car body point (2 kHz) and a speed (10 Hz).
BASE_CHANNELS = textwrap.dedent(
    """
    [[channels]]
    name = "bf1_lat"
    source = "/bogie1/frame/accel:y"
    role = "bogie_frame"
    direction = "lateral"
    unit = "g"
    bogie = 1
    range = 10.0

    [[channels]]
    name = "bf2_lat"
    source = "/bogie2/frame/accel:y"
    role = "bogie_frame"
    direction = "lateral"
    unit = "g"
    bogie = 2
    range = 10.0

    [[channels]]
    name = "cb_lat"
    source = "/carbody/floor/accel:y"
    role = "car_body"
    direction = "lateral"
    unit = "g"
    position_m = 12.0
    range = 2.0

    [[channels]]
    name = "speed"
    source = "/vehicle/speed:speed_kmh"
    role = "speed"
    unit = "km/h"
    """
)

#: ``BASE_CHANNELS`` with CSV column names as sources (the CSV-directory base run).
CSV_CHANNELS = (
    BASE_CHANNELS.replace('"/bogie1/frame/accel:y"', '"bf1_lat"')
    .replace('"/bogie2/frame/accel:y"', '"bf2_lat"')
    .replace('"/carbody/floor/accel:y"', '"cb_lat"')
    .replace('"/vehicle/speed:speed_kmh"', '"speed"')
)


def base_signals(seconds: float = 10.0, seed: int = 0) -> dict[str, np.ndarray]:
    """The base run's samples: ``t`` (s, 2 kHz), ``bf1``, ``bf2``, ``cb`` (g), ``t_speed`` (s), ``speed`` (km/h).

    Bogie 1 hunts at :data:`HUNT_HZ` during :data:`HUNT_SPAN_S`; everything else
    is seeded broadband noise (0.02 g rms on the frames, 0.005 g on the car body).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    burst = (t >= HUNT_SPAN_S[0]) & (t < HUNT_SPAN_S[1])
    bf1 = 0.02 * rng.standard_normal(t.size) + HUNT_G * np.sin(2 * np.pi * HUNT_HZ * t) * burst
    t_speed = np.arange(int(seconds * SPEED_RATE_HZ)) / SPEED_RATE_HZ
    return {
        "t": t,
        "bf1": bf1,
        "bf2": 0.02 * rng.standard_normal(t.size),
        "cb": 0.005 * rng.standard_normal(t.size),
        "t_speed": t_speed,
        "speed": np.full(t_speed.size, 250.0),
    }


def base_mcap(path: Path, seconds: float = 10.0, seed: int = 0, **options: object) -> Path:
    """Write the base run as an MCAP file (json batches unless ``encoding=`` says otherwise)."""
    s = base_signals(seconds, seed)
    arrays = [
        ArraySeries("/bogie1/frame/accel", {"y": s["bf1"]}, RATE_HZ, 0),
        ArraySeries("/bogie2/frame/accel", {"y": s["bf2"]}, RATE_HZ, 0),
        ArraySeries("/carbody/floor/accel", {"y": s["cb"]}, RATE_HZ, 0),
    ]
    t_ns = (s["t_speed"] * 1e9).astype(np.int64)
    scalars = [ScalarSeries("/vehicle/speed", "speed_kmh", t_ns, s["speed"])]
    write_mcap_run(path, arrays, scalars, **options)
    return path


def base_csv_dir(path: Path, seconds: float = 10.0, seed: int = 0) -> Path:
    """Write the base run as a CSV directory: one 2 kHz file and one 10 Hz speed file."""
    s = base_signals(seconds, seed)
    fast = CsvFile(
        "accel_2000hz", s["t"], {"bf1_lat": s["bf1"], "bf2_lat": s["bf2"], "cb_lat": s["cb"]}
    )
    slow = CsvFile("speed_10hz", s["t_speed"], {"speed": s["speed"]})
    return write_csv_run(path, [fast, slow])


def write_base_config(path: Path, channels: str = BASE_CHANNELS, extra: str = "") -> Path:
    """A config with ``channels`` and no ``[vehicle]`` (so no fit: fast), ``extra`` TOML first."""
    path.write_text(textwrap.dedent(extra) + "\n" + channels)
    return path


@dataclass(frozen=True)
class Outcome:
    """One ``railvib`` call: exit code, stdout, stderr and wall time (s)."""

    argv: tuple[str, ...]
    rc: int
    out: str
    err: str
    elapsed_s: float

    def refused(self, *names: str) -> str:
        """Assert exit 2 with one ``railvib: error:`` line containing every one of ``names``."""
        assert "Traceback" not in self.err, self.err
        assert self.rc == 2, f"exit {self.rc}, expected 2; stderr:\n{self.err}"
        lines = [ln for ln in self.err.splitlines() if ln.strip()]
        assert len(lines) == 1, f"stderr must be one line:\n{self.err}"
        assert lines[0].startswith("railvib: error: "), lines[0]
        for name in names:
            assert name in lines[0], f"{name!r} not named in: {lines[0]}"
        return lines[0]

    def processed(self) -> None:
        """Assert exit 0 without a traceback."""
        assert "Traceback" not in self.err, self.err
        assert self.rc == 0, f"exit {self.rc}, expected 0; stderr:\n{self.err}"


def run_cli(*argv: str | Path, timeout_s: float = TIMEOUT_S, cwd: Path | None = None) -> Outcome:
    """Run ``railvib ARGV...`` in a child process; a call over ``timeout_s`` fails the test as a hang."""
    args = tuple(str(a) for a in argv)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "pipeline.commands.cli", *args]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env, cwd=cwd)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hang: railvib {' '.join(args)} ran over {timeout_s:.0f} s")
    assert p.returncode != 1, f"internal error (exit 1): railvib {' '.join(args)}\n{p.stderr}"
    return Outcome(args, p.returncode, p.stdout, p.stderr, time.perf_counter() - t0)


def process(runs: Path | list[Path], cfg: Path, out: Path, *flags: str, **kw) -> Outcome:
    """``railvib process RUN... --config CFG --out OUT -q --no-report --no-rerun FLAGS...``."""
    runs = [runs] if isinstance(runs, Path) else runs
    base = ("-q", "--no-report", "--no-rerun")
    return run_cli("process", *runs, "--config", cfg, "--out", out, *base, *flags, **kw)


def quality_rows(out: Path, run: str) -> list[dict]:
    """The run's rows of its ``quality.parquet`` (in the run folder ``out/run``)."""
    import pyarrow.parquet as pq

    return pq.read_table(out / run / "quality.parquet").to_pylist()


def quality_issue(out: Path, run: str, channel: str, fragment: str) -> dict:
    """Assert the run's quality row of ``channel`` names ``fragment`` in its issues; return the row."""
    rows = [r for r in quality_rows(out, run) if r["channel"] == channel]
    assert rows, f"no quality row for {channel!r} in run {run!r}"
    assert fragment in (rows[0]["issues"] or ""), rows[0]
    return rows[0]


def run_manifest(out: Path, run: str) -> dict:
    """The run's ``run.json``."""
    return json.loads((out / run / "run.json").read_text())
