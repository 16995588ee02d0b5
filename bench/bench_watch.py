"""``railvib watch``: alarm latency on a run written live, and keep-up on one core.

Two figures, each from whole ``railvib watch`` processes as a user types them:

1. **latency** (target p99 <= 1 s, aim 0.3 s): a separate writer process
   (``tests/live/live_writer.py``: 4 sensors at 2 and 5 kHz, speed and position
   at 10 Hz, 64 KiB zstd chunks, a flush after every message) writes a run in
   which bogie 1 hunts for 4 s in every 10 s, at 1x and at 10x real time. The
   watcher is started first; the writer waits until it says it is watching.
   Latency of an alarm = the time it was printed (its ``wall_time_utc``)
   minus the time the writer's flush put the sample that completed the
   criterion (``t_s``) into the file. p50 and p99 over the alarms of each run,
   both criteria (``uic515`` and ``en14363``) judged.
2. **keep-up** (target >= 20x real time): ``railvib watch`` on finished runs
   of 10 channels (8 at 2 kHz, 2 at 5 kHz, JSON batches), pinned to one core
   (``taskset -c 0`` where available), a long one and one a quarter as long:
   the steady state is the CPU time (user + system, so other load on the
   machine does not count) of the long minus the short, for 3/4 of the long
   run's duration; median of 3, alternating, against its floor measured the
   same way in the same run: a bare python process that reads the file with
   the mcap reader and decodes every message (``json.loads``), nothing else.

Run: ``python bench/bench_watch.py [--latency-seconds 60] [--keepup-seconds 120]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
WRITER = ROOT / "tests" / "live" / "live_writer.py"
sys.path.insert(0, str(WRITER.parent))
import live_writer as lw  # noqa: E402

ONE_CORE = ["taskset", "-c", "0"] if shutil.which("taskset") else []


def _wall(line: dict) -> float:
    return datetime.fromisoformat(line["wall_time_utc"].replace("Z", "+00:00")).timestamp()


def latency_run(tmp: Path, seconds: float, speed: float) -> list[float]:
    """Latencies (s) of every alarm of a run written live at ``speed`` x real time."""
    run, log, go = (
        tmp / f"live_{speed:g}x.mcap",
        tmp / f"log_{speed:g}x.json",
        tmp / f"go_{speed:g}",
    )
    cfg = tmp / "live.toml"
    cfg.write_text(BOTH + lw.CHANNELS_TOML)
    writer = subprocess.Popen(
        [
            sys.executable,
            str(WRITER),
            str(run),
            "--seconds",
            str(seconds),
            "--speed",
            str(speed),
            "--events-every",
            "10",
            "--log",
            str(log),
            "--wait-for",
            str(go),
        ],
    )
    while not run.exists():
        time.sleep(0.01)
    watcher = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pipeline.commands.cli",
            "watch",
            str(run),
            "--config",
            str(cfg),
            "--idle-timeout",
            "10",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for line in watcher.stderr:  # "railvib watch: RUN: watching (...)" once it is ready
        if "watching" in line:
            break
    go.touch()
    out, err = watcher.communicate(timeout=seconds / speed + 120)
    writer.wait(timeout=60)
    if watcher.returncode != 0:
        raise SystemExit(f"watch failed: {err}")
    flushes = np.array(json.loads(log.read_text()))
    alarms = [json.loads(ln) for ln in out.splitlines() if '"alarm"' in ln]
    lat = []
    for a in alarms:
        k = int(np.searchsorted(flushes[:, 1], a["t_s"]))
        lat.append(_wall(a) - flushes[k, 0])
        if os.environ.get("BENCH_WATCH_DEBUG"):
            print(a["criterion"], a["channel"], a["t_s"], round(lat[-1], 3), file=sys.stderr)
    expected = 2 * len(lw.periodic_events(seconds, 10.0))  # uic515 and en14363 on bogie 1
    if len(alarms) != expected:
        raise SystemExit(f"{len(alarms)} alarms, expected {expected}")
    return lat


#: both criteria; the en14363 limit between the near miss's and axle box's rms and bogie 1's
BOTH = '[analysis.hunting]\ncriterion = "both"\nen14363_limit_ms2 = 5.5\n'

KEEPUP_TOML = "\n".join(
    f'[[channels]]\nname = "ch{i}"\nsource = "/s{i}/accel:y"\nrole = "bogie_frame"\n'
    f'direction = "lateral"\nunit = "m/s^2"\nbogie = {1 + i % 2}\n'
    for i in range(10)
)

FLOOR = r"""
import json, sys
from mcap.reader import make_reader
n = 0
with open(sys.argv[1], "rb") as fh:
    for _, ch, msg in make_reader(fh).iter_messages(log_time_order=False):
        n += len(json.loads(msg.data)["y"])
print(n)
"""


def keepup_file(tmp: Path, seconds: float) -> Path:
    """A finished run of 10 channels (8 at 2 kHz, 2 at 5 kHz; hunting 5 s in every 30 s)."""
    from pipeline.io.mcap.writer import ArraySeries, write_mcap_run

    rng = np.random.default_rng(5)
    arrays = []
    for i in range(10):
        rate = 5000.0 if i >= 8 else 2000.0
        t = np.arange(int(seconds * rate)) / rate
        y = 0.3 * rng.standard_normal(t.size) + 11 * np.sin(2 * np.pi * 7 * t) * ((t % 30) < 5)
        arrays.append(ArraySeries(f"/s{i}/accel", {"y": y}, rate))
    path = tmp / f"keepup_{seconds:g}s.mcap"
    return write_mcap_run(path, arrays, chunk_size=64 * 1024, compression="zstd")


def _timed(cmd: list[str]) -> tuple[float, float]:
    """(wall time, CPU time user + system) of a child process, s."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def keepup(tmp: Path, seconds: float) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) s of the watch and the floor on a short and a long run, alternating.

    Keys ``watch_short``, ``watch_long``, ``floor_short``, ``floor_long``; the
    short run is a quarter of the long one, so long minus short is the
    steady-state cost of 3/4 ``seconds`` of data without the start-up.
    """
    cfg = tmp / "keepup.toml"
    cfg.write_text(BOTH + KEEPUP_TOML)
    runs = {"short": keepup_file(tmp, seconds / 4), "long": keepup_file(tmp, seconds)}
    times: dict[str, list] = {}
    for _ in range(3):
        for size, run in runs.items():
            watch = [*ONE_CORE, sys.executable, "-m", "pipeline.commands.cli", "watch"]
            watch += [str(run), "--config", str(cfg), "--idle-timeout", "5"]
            times.setdefault(f"watch_{size}", []).append(_timed(watch))
            floor = [*ONE_CORE, sys.executable, "-c", FLOOR, str(run)]
            times.setdefault(f"floor_{size}", []).append(_timed(floor))
    return {k: tuple(float(v) for v in np.median(np.array(x), axis=0)) for k, x in times.items()}


def _say_keepup(k: dict[str, tuple[float, float]], seconds: float) -> bool:
    steady = 0.75 * seconds
    w_cpu = k["watch_long"][1] - k["watch_short"][1]
    f_cpu = k["floor_long"][1] - k["floor_short"][1]
    x_cpu = steady / w_cpu
    x_wall = seconds / k["watch_long"][0]
    core = " on one core" if ONE_CORE else ""
    print(
        f"keep-up, 10 channels at 2/5 kHz{core}: {x_cpu:.1f}x real time in the steady state "
        f"({w_cpu:.2f} s CPU for {steady:g} s of run: long run minus short run) (target >= 20x); "
        f"whole process incl. start-up {seconds / k['watch_long'][1]:.1f}x per CPU second, "
        f"{x_wall:.1f}x by the wall clock (load {os.getloadavg()[0]:.1f}); floor (mcap read + "
        f"json decode) {f_cpu:.2f} s CPU: ratio {w_cpu / f_cpu:.2f}x"
    )
    return x_cpu >= 20


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--latency-seconds", type=float, default=60.0)
    ap.add_argument("--keepup-seconds", type=float, default=120.0)
    args = ap.parse_args(argv)
    ok = True
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for speed in (1.0, 10.0):
            secs = args.latency_seconds * (1 if speed == 1 else 5)
            lat = np.array(latency_run(tmp, secs, speed))
            p50, p99 = np.percentile(lat, 50), np.percentile(lat, 99)
            ok &= bool(p99 <= 1.0)
            print(
                f"latency at {speed:g}x ({len(lat)} alarms, {secs:g} s of run): "
                f"p50 {p50:.3f} s, p99 {p99:.3f} s, max {lat.max():.3f} s (target p99 <= 1 s)"
            )
        ok &= _say_keepup(keepup(tmp, args.keepup_seconds), args.keepup_seconds)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
