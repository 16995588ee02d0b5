"""Scale: ``railvib process`` as a user types it, against its floor, and the campaign speed-up.

Figures, each against a floor measured in the same run:

1. **whole process**: ``railvib process RUN --config C --out DIR --no-report
   --no-rerun`` on a 6-minute, 7-channel run (2 kHz frames and car body, a
   5 kHz axle box, 10 Hz speed), timed as a whole process (start-up, imports,
   config, ingest, analysis, fit, tables, campaign tables), against the naive
   whole-process script a user would write: the mcap reader, ``json.loads``
   (protobuf: mcap-protobuf's decoder; CSV: ``pyarrow.csv.read_csv``), the
   samples into numpy and one zero-phase band-pass per channel
   (``sosfiltfilt``). Targets: JSON-batch MCAP <= 1.3x (goal < 1.0x),
   protobuf MCAP <= 1.3x, CSV directory <= 1.5x. Floor and railvib alternate,
   median of ``--repeat`` (3) each, after one untimed warm-up of each (page
   cache, ``__pycache__``).
2. **in process**: the same two inside a warm interpreter (imports outside
   the timing), for information: what the work costs without start-up.
3. **where the seconds go**: the stage timings railvib wrote to ``run.json``
   (``timings_s``) of the median run, and the rest of the whole process
   (interpreter start-up, imports, config, campaign tables).
4. **campaign**: 4 runs on 2 workers against the same 4 on 1, alternating,
   median of ``--repeat`` (3) pairs after one untimed warm-up of each; target
   >= 1.6x.
5. **start-up** (``--only startup``): railvib's fixed cost, i.e. ``railvib
   process`` on a 10-second run (protobuf MCAP and CSV directory) less the
   floor script on the same run, in seconds (wall and CPU), median of
   ``--startup-repeat`` (5) alternating pairs; and ``railvib --help`` beside a
   bare ``python -c pass``. On a run that short the work is a few tens of
   milliseconds: the difference is start-up, imports, config, hashing,
   ``run.json`` and the campaign tables.

The load average is printed beside the figures (the machine is shared).
Peak memory is ``bench_memory.py``'s.

Run: ``python bench/bench_scale.py [--minutes 6] [--repeat 3] [--only whole|inprocess|campaign|startup]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_ingest as bi  # noqa: E402

TARGETS = {"json-mcap": 1.3, "protobuf-mcap": 1.3, "csv": 1.5}

#: the naive whole-process script: read, decode, numpy, one band-pass per channel
FLOOR = r"""
import sys, time
T0 = time.perf_counter()
import json
from pathlib import Path
import numpy as np
from scipy.signal import butter, sosfiltfilt
kind, path = sys.argv[1], sys.argv[2]
if kind == "csv":
    import pyarrow.csv as pacsv
else:
    from mcap.reader import make_reader
    if kind == "protobuf-mcap":
        from mcap_protobuf.decoder import DecoderFactory
if "--in-process" in sys.argv:
    T0 = time.perf_counter()  # imports done: time the work only (never in the whole-process figure)
RATES = {"/bogie1/axlebox/accel": 5000.0, "ab1_lat": 5000.0, "speed": 10.0}
chans = []
if kind == "csv":
    for f in sorted(Path(path).glob("*.csv")):
        t = pacsv.read_csv(f)
        for name in t.column_names[1:]:
            chans.append((t.column(name).to_numpy(), RATES.get(name, 2000.0)))
else:
    class Json:
        def decoder_for(self, encoding, schema):
            return json.loads if encoding == "json" else None
    factories = [Json()] + ([DecoderFactory()] if kind == "protobuf-mcap" else [])
    parts = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=factories)
        for _, ch, _, msg in reader.iter_decoded_messages():
            for fld in ("y", "z", "speed_kmh"):
                v = msg.get(fld) if isinstance(msg, dict) else getattr(msg, fld, None)
                if v is not None and (fld == "speed_kmh" or len(v)):
                    parts.setdefault((ch.topic, fld), []).append(np.asarray(v, dtype=np.float64))
    for (topic, fld), v in parts.items():
        chans.append((np.concatenate(v) if v[0].ndim else np.array(v), RATES.get(topic, 2000.0)))
for x, fs in chans:
    if fs < 100:  # the speed channel is not band-passed
        continue
    sosfiltfilt(butter(4, [0.5, 15.0], btype="bandpass", fs=fs, output="sos"), x)
print(time.perf_counter() - T0)
"""

#: railvib's process_run in a warm interpreter (imports outside the timing)
IN_PROCESS = r"""
import sys, time
from pipeline.commands.process_run import RunOptions, process_run
import pipeline.commands.process_run as pr
for m in pr.preload_for(sys.argv[1:2]):
    __import__(m)
import pipeline.context, pipeline.campaign  # noqa: F401
t0 = time.perf_counter()
o = process_run(sys.argv[1], sys.argv[2], sys.argv[3], "run", RunOptions(False, False, force=True))
assert o.status == "done", o
print(time.perf_counter() - t0)
"""


def _env() -> dict[str, str]:
    """The environment of the timed processes: ``__pycache__`` written, as a user's install has."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    root = str(HERE.parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _wall(cmd: list[str]) -> tuple[float, float]:
    """(wall s, CPU s: user + system of the process and its threads) of ``cmd``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env()
    )
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed: {err.strip().splitlines()[-1:]}")
    return dt, usage.ru_utime + usage.ru_stime


def _printed(cmd: list[str]) -> float:
    out = subprocess.run(cmd, capture_output=True, text=True, env=_env())
    if out.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed: {out.stderr.strip().splitlines()[-1:]}")
    return float(out.stdout.strip().splitlines()[-1])


def _config_file(root: Path, kind: str) -> Path:
    cfg = bi._config("csv" if kind == "csv" else "mcap")
    lines = []
    for ch in cfg["channels"]:
        lines.append("[[channels]]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in ch.items()]
    path = root / f"{'csv' if kind == 'csv' else 'mcap'}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _railvib(run: Path, cfg: Path, out: Path) -> list[str]:
    exe = [sys.executable, "-c", "from pipeline.commands.cli import main; raise SystemExit(main())"]
    return [*exe, "process", str(run), "--config", str(cfg), "--out", str(out)] + [
        "--no-report",
        "--no-rerun",
        "--force",
        "--quiet",
    ]


def _alternate(floor: list[str], ours: list[str], repeat: int, measure) -> tuple[list, list]:
    measure(floor), measure(ours)  # warm-up: page cache, __pycache__
    f, o = [], []
    for _ in range(repeat):
        f.append(measure(floor))
        o.append(measure(ours))
    return f, o


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def whole(paths: dict[str, Path], root: Path, repeat: int) -> dict:
    res = {}
    for kind, run in paths.items():
        cfg, out = _config_file(root, kind), root / f"out-{kind}"
        floor = [sys.executable, "-c", FLOOR, kind, str(run)]
        f, o = _alternate(floor, _railvib(run, cfg, out), repeat, _wall)
        fm, om = (statistics.median(x[0] for x in v) for v in (f, o))
        fc, oc = (statistics.median(x[1] for x in v) for v in (f, o))
        name = run.stem if run.is_file() else run.name
        timings = json.loads((out / name / "run.json").read_text()).get("timings_s", {})
        res[kind] = {"floor": f, "process": o, "ratio": om / fm, "cpu_ratio": oc / fc}
        # the timings are the last run's: its own wall time less them is the rest
        res[kind] |= {"timings_s": timings, "rest_s": o[-1][0] - sum(timings.values())}
        stages = ", ".join(f"{k} {v:.2f}" for k, v in timings.items())
        print(
            f"whole process  {kind:14s} railvib {om:6.2f} s vs floor {fm:6.2f} s = {om / fm:4.2f}x "
            f"(target <= {TARGETS[kind]}x); CPU {oc:6.2f} s vs {fc:6.2f} s = {oc / fc:4.2f}x "
            f"[load {_load()}]"
        )
        print(
            f"               where the seconds go (last run): {stages}; start-up, imports, "
            f"config and campaign tables {res[kind]['rest_s']:.2f} s"
        )
    return res


def in_process(paths: dict[str, Path], root: Path, repeat: int) -> dict:
    res = {}
    for kind, run in paths.items():
        cfg, out = _config_file(root, kind), root / f"inproc-{kind}"
        floor = [sys.executable, "-c", FLOOR, kind, str(run), "--in-process"]
        ours = [sys.executable, "-c", IN_PROCESS, str(run), str(cfg), str(out)]
        f, o = _alternate(floor, ours, repeat, _printed)
        fm, om = statistics.median(f), statistics.median(o)
        res[kind] = {"floor_s": f, "process_s": o, "ratio": om / fm}
        print(
            f"in process     {kind:14s} railvib {om:6.2f} s vs floor {fm:6.2f} s = {om / fm:4.2f}x "
            f"[load {_load()}]"
        )
    return res


def startup(root: Path, repeat: int) -> dict:
    """Railvib's fixed cost over the floor on a 10-s run, and ``railvib --help``; seconds."""
    paths = bi.write_runs(root / "short", 10.0, kinds=("protobuf-mcap", "csv"))
    res: dict[str, dict] = {}
    for kind, run in paths.items():
        cfg, out = _config_file(root, kind), root / f"short-{kind}"
        floor = [sys.executable, "-c", FLOOR, kind, str(run)]
        f, o = _alternate(floor, _railvib(run, cfg, out), repeat, _wall)
        fixed = [b[0] - a[0] for a, b in zip(f, o, strict=True)]
        fixed_cpu = [b[1] - a[1] for a, b in zip(f, o, strict=True)]
        res[kind] = {"floor": f, "process": o}
        res[kind] |= {
            "fixed_s": statistics.median(fixed),
            "fixed_cpu_s": statistics.median(fixed_cpu),
        }
        print(
            f"start-up       {kind:14s} 10-s run: railvib {statistics.median(x[0] for x in o):5.2f} s "
            f"vs floor {statistics.median(x[0] for x in f):5.2f} s: fixed cost "
            f"{res[kind]['fixed_s']:5.2f} s wall, {res[kind]['fixed_cpu_s']:5.2f} s CPU "
            f"(median of {repeat} pairs) [load {_load()}]"
        )
    bare = [sys.executable, "-c", "pass"]
    cli = [sys.executable, "-c", "from pipeline.commands.cli import main; raise SystemExit(main())"]
    b, h = _alternate(bare, [*cli, "--help"], repeat, _wall)
    res["help"] = {"python": b, "help": h}
    bm, hm = (statistics.median(x[0] for x in v) for v in (b, h))
    hc = statistics.median(x[1] for x in h)
    print(
        f"start-up       railvib --help {hm:5.2f} s wall ({hc:4.2f} s CPU) vs python -c pass "
        f"{bm:5.2f} s [load {_load()}]"
    )
    return res


def campaign_runs(root: Path, minutes: float, kind: str, n: int = 4) -> tuple[list[Path], Path]:
    """``n`` runs of ``minutes`` each of ``bench_ingest``'s ``kind`` in ``root/camp``, and their config."""
    d = root / "camp"
    runs = []
    for i in range(n):
        p = bi.write_runs(d / f"r{i}", minutes * 60, kinds=(kind,))[kind]
        runs.append(p.rename(d / f"run{i}.mcap"))
    return runs, _config_file(root, kind)


def campaign(root: Path, minutes: float, repeat: int) -> dict:
    """4 runs on 2 workers against the same 4 on 1: alternating, after a warm-up, median of ``repeat``."""
    runs, cfg = campaign_runs(root, minutes, "protobuf-mcap")
    cmds = {}
    for workers in (1, 2):
        cmd = _railvib(runs[0], cfg, root / f"c{workers}")
        cmd[cmd.index(str(runs[0])) : cmd.index(str(runs[0])) + 1] = map(str, runs)
        cmds[workers] = [*cmd, "--workers", str(workers)]
    one, two = _alternate(cmds[1], cmds[2], repeat, _wall)
    t1, t2 = statistics.median(x[0] for x in one), statistics.median(x[0] for x in two)
    pairs = [a[0] / b[0] for a, b in zip(one, two, strict=True)]
    speedup = t1 / t2
    print(
        f"campaign       4 runs: 1 worker {t1:.1f} s, 2 workers {t2:.1f} s = {speedup:.2f}x faster "
        f"(target >= 1.6x; median of {repeat} alternating pairs after a warm-up of each; "
        f"pairs {', '.join(f'{r:.2f}x' for r in pairs)}) [load {_load()}]"
    )
    return {"seconds_1_worker": one, "seconds_2_workers": two, "speedup": speedup}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", "--short-minutes", type=float, default=6.0, dest="minutes")
    ap.add_argument("--long-minutes", type=float, help=argparse.SUPPRESS)  # now bench_memory's
    ap.add_argument("--campaign-minutes", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--startup-repeat", type=int, default=5)
    ap.add_argument("--only", choices=("whole", "inprocess", "campaign", "startup"), default=None)
    ap.add_argument(
        "--kinds", default=",".join(bi.KINDS), help="comma-separated: " + ",".join(bi.KINDS)
    )
    args = ap.parse_args(argv)
    results: dict[str, object] = {"load_before": _load()}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.only in (None, "startup"):
            results["startup"] = startup(root, args.startup_repeat)
        if args.only not in ("campaign", "startup"):
            kinds = tuple(args.kinds.split(","))
            paths = bi.write_runs(root / "runs", args.minutes * 60, kinds=kinds)
        if args.only in (None, "whole"):
            results["whole"] = whole(paths, root, args.repeat)
        if args.only in (None, "inprocess"):
            results["in_process"] = in_process(paths, root, args.repeat)
        if args.only in (None, "campaign"):
            results["campaign"] = campaign(root, args.campaign_minutes, args.repeat)
    results["load_after"] = _load()
    out = HERE / "out" / "scale.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
