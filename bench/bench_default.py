"""``railvib process`` with the defaults (report and recording on), as a user types it.

Figures, each a ratio of whole processes timed in the same run, alternating:

1. **default path** on the sample run (``data/sample/hd250_day1.mcap``, 60 s)
   and on a 6-minute, 7-channel JSON-batch MCAP run (``bench_ingest``'s):
   ``process`` with the defaults against ``process --no-report --no-rerun``
   against the floor script (the mcap reader, ``json.loads`` and one
   zero-phase band-pass per channel, :data:`FLOOR`). Targets: default <= 1.5x
   the ``--no-report --no-rerun`` time; ``--no-report --no-rerun`` <= 1.0x
   the floor. The three alternate (floor, no-report, default), median of
   ``--repeat`` (3) each after one untimed warm-up of each; the report and
   recording stages come from each default run's ``run.json`` ``timings_s``
   (target: report <= 2 s on the sample run).
   The same for the 6-minute run as a CSV directory (``--only csv``), whose floor is
   ``bench_scale``'s: ``pyarrow.csv.read_csv`` of every file, ``to_numpy`` and one
   band-pass per channel. Target: ``--no-report --no-rerun`` <= 1.2x that floor.
2. **campaign**: 4 runs (``--campaign-minutes`` each, default 15: the README's
   campaign row that issue 29 quotes, 4 runs of 15 min; a campaign of shorter
   runs is bound lower by the call's fixed cost, the imports each process
   running jobs needs, about 1.1 s: 4 runs of 6 min give about 1.7x) processed with the
   defaults on 2 workers against the same on 1 worker, alternating, median
   of ``--repeat`` after a warm-up of each, timed with nothing watching
   (``bench_scale._wall``); target >= 1.8x faster. Beside it
   the speed-up the CPU times give with a free core per process (the 1-worker
   run's CPU over the 2-worker run's parent CPU plus its busiest worker's,
   :func:`cpu_tree`): on a machine whose CPU is shared per session, a second
   worker gets little more of it and the wall ratio says little. Also the
   serial share (the parent's own CPU over the 1-worker run's) and the bound
   Amdahl's law puts on 2 workers from it; and, in process (:data:`PHASES`),
   the 2-worker parent's seconds before its pool and after it.
3. **memory** with the defaults: the peak resident set of the process tree
   (``bench_memory``'s runs and sampler: protobuf-batch MCAP, the largest
   process's RSS every 20 ms) of a 1-h run over a 6-min run (alternating,
   median of ``--repeat``; target <= 1.5x) and, unless ``--no-day``, a 10-h
   run (once; target < 1.5 GB).

4. **demo**: ``railvib demo`` on a fresh clone (:func:`demo`), median of ``--repeat``
   clones; target: at most 20 s.

The load average (``os.getloadavg``, what ``uptime`` prints) is written
beside every figure: the machine may be shared, and only ratios measured in
the same run mean anything there.

Run: ``python bench/bench_default.py [--repeat 3] [--minutes 6] [--campaign-minutes 15]
[--only sample|six|csv|campaign|memory|demo] [--no-day]``; the figures also go to
``bench/out/default.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import bench_ingest as bi  # noqa: E402
from bench_memory import _rss_tree_mb, write_day  # noqa: E402
from bench_scale import FLOOR as SCALE_FLOOR  # noqa: E402
from bench_scale import _config_file, _env, _load, _wall, campaign_runs  # noqa: E402

SAMPLE_RUN = ROOT / "data" / "sample" / "hd250_day1.mcap"
SAMPLE_CONFIG = ROOT / "data" / "sample" / "campaign.toml"
TARGETS = {"default_over_no_report": 1.5, "no_report_over_floor": 1.0, "report_s": 2.0}
CAMPAIGN_TARGET = 1.8
MEMORY_TARGETS = {"ratio": 1.5, "day_mb": 1536.0}

#: the naive whole-process script on a JSON-batch MCAP run: read, ``json.loads``, numpy,
#: one zero-phase band-pass per numeric field of every topic (its rate from the message)
FLOOR = r"""
import sys, json
import numpy as np
from mcap.reader import make_reader
from scipy.signal import butter, sosfiltfilt
class Json:
    def decoder_for(self, encoding, schema):
        return json.loads if encoding == "json" else None
parts, rates = {}, {}
with open(sys.argv[1], "rb") as fh:
    for _, ch, _, msg in make_reader(fh, decoder_factories=[Json()]).iter_decoded_messages():
        for k, v in msg.items():
            if k in ("t0_ns", "rate_hz") or isinstance(v, dict):  # times, header stamps
                continue
            parts.setdefault((ch.topic, k), []).append(np.asarray(v, dtype=np.float64))
            rates[(ch.topic, k)] = msg.get("rate_hz", 10.0)
for key, v in parts.items():
    x = np.concatenate(v) if v[0].ndim else np.array(v)
    fs = rates[key]
    if fs >= 100:  # speed and position are not band-passed
        sosfiltfilt(butter(4, [0.5, 15.0], btype="bandpass", fs=fs, output="sos"), x)
"""


def _railvib(runs: list[Path], cfg: Path, out: Path, *extra: str) -> list[str]:
    exe = [sys.executable, "-c", "from pipeline.commands.cli import main; raise SystemExit(main())"]
    cmd = [*exe, "process", *map(str, runs), "--config", str(cfg), "--out", str(out)]
    return [*cmd, "--force", "--quiet", *extra]


def _stage(out: Path, name: str, stage: str) -> float:
    timings = json.loads((out / name / "run.json").read_text()).get("timings_s", {})
    return float(timings.get(stage, float("nan")))


def _median(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def default_path(
    label: str,
    run: Path,
    cfg: Path,
    root: Path,
    repeat: int,
    floor: list[str] | None = None,
    floor_target: float = TARGETS["no_report_over_floor"],
) -> dict:
    """Floor, ``--no-report --no-rerun`` and the default ``process`` on ``run``, alternating.

    ``floor``: the floor's command (default :data:`FLOOR` on ``run``, a JSON-batch MCAP) and
    ``floor_target`` the target of ``--no-report --no-rerun`` over it.
    """
    name = run.stem if run.is_file() else run.name
    out_n, out_d = root / f"{label}-noreport", root / f"{label}-default"
    cmds = {
        "floor": floor or [sys.executable, "-c", FLOOR, str(run)],
        "no_report": _railvib([run], cfg, out_n, "--no-report", "--no-rerun"),
        "default": _railvib([run], cfg, out_d),
    }
    for cmd in cmds.values():  # warm-up: page cache, __pycache__
        _wall(cmd)
    got: dict[str, list[dict]] = {k: [] for k in cmds}
    for _ in range(repeat):
        for k, cmd in cmds.items():
            wall, cpu = _wall(cmd)
            row = {"wall_s": wall, "cpu_s": cpu, "load": _load()}
            if k == "default":
                row |= {s: _stage(out_d, name, s) for s in ("report", "recording")}
            got[k].append(row)
    f, n, d = (_median(got[k], "wall_s") for k in ("floor", "no_report", "default"))
    fc, nc, dc = (_median(got[k], "cpu_s") for k in ("floor", "no_report", "default"))
    res = {"runs": got, "default_over_no_report": d / n, "no_report_over_floor": n / f}
    res |= {"default_over_no_report_cpu": dc / nc, "no_report_over_floor_cpu": nc / fc}
    res |= {"report_s": _median(got["default"], "report")}
    res |= {"recording_s": _median(got["default"], "recording")}
    print(
        f"default path   {label:8s} default {d:6.2f} s, --no-report --no-rerun {n:6.2f} s, "
        f"floor {f:6.2f} s: default/no-report {d / n:4.2f}x (target <= 1.5x), "
        f"no-report/floor {n / f:4.2f}x (target <= {floor_target}x); CPU {dc / nc:4.2f}x, {nc / fc:4.2f}x; "
        f"report {res['report_s']:.2f} s, recording {res['recording_s']:.2f} s "
        f"(median of {repeat}) [load {_load()}]",
        flush=True,
    )
    return res


#: ``process`` in a child interpreter with the pool's start and end marked (wall and the
#: parent's CPU, s): start-up, config and the imports the workers share before it; the
#: campaign tables and report after it
PHASES = r"""
import os, sys, time, json
t0 = time.perf_counter()
def mark():
    t = os.times()
    return [time.perf_counter() - t0, t.user + t.system]
from pipeline.commands import orchestrate
from pipeline.commands.cli import main
marks, pool = {}, orchestrate._run_pool
def timed(*a, **k):
    marks["pool_start"] = mark()
    try:
        return pool(*a, **k)
    finally:
        marks["pool_end"] = mark()
orchestrate._run_pool = timed
rc = main(sys.argv[1:])
marks["end"] = mark()
print(json.dumps(marks), file=sys.stderr)
raise SystemExit(rc)
"""


def serial_phases(runs: list[Path], cfg: Path, out: Path, repeat: int) -> dict:
    """The 2-worker parent's serial seconds in process: before the pool and after it."""
    rows = []
    for _ in range(repeat):
        cmd = [sys.executable, "-c", PHASES, *_railvib(runs, cfg, out)[3:], "--workers", "2"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), check=True)
        m = json.loads(proc.stderr.strip().splitlines()[-1])
        (w0, c0), (w1, c1), (w2, c2) = m["pool_start"], m["pool_end"], m["end"]
        rows.append(
            {
                "before_pool_s": w0,
                "before_pool_cpu_s": c0,
                "pool_s": w1 - w0,
                "after_pool_s": w2 - w1,
                "after_pool_cpu_s": c2 - c1,
                "parent_cpu_s": c2,
            }
        )
    res = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print(
        f"campaign       in process, 2 workers: before the pool {res['before_pool_s']:.2f} s "
        f"({res['before_pool_cpu_s']:.2f} s CPU: start-up, config, the imports the workers "
        f"share), pool {res['pool_s']:.2f} s, after it {res['after_pool_s']:.2f} s "
        f"({res['after_pool_cpu_s']:.2f} s CPU: campaign tables, report); parent CPU "
        f"{res['parent_cpu_s']:.2f} s (median of {repeat}) [load {_load()}]",
        flush=True,
    )
    return res


def campaign(root: Path, minutes: float, repeat: int) -> dict:
    """4 runs with the defaults on 2 workers against 1, alternating, after a warm-up of each."""
    runs, cfg = campaign_runs(root, minutes, "json-mcap")
    cmds = {w: [*_railvib(runs, cfg, root / f"c{w}"), "--workers", str(w)] for w in (1, 2)}
    for cmd in cmds.values():
        _wall(cmd)
    # the wall figure from runs nothing watches: cpu_tree's sampler (psutil over the tree every
    # 20 ms) takes CPU from the 2 workers on 2 cores, not from the 1 worker (a core is free)
    walls: dict[int, list[dict]] = {1: [], 2: []}
    for _ in range(repeat):
        for w, cmd in cmds.items():
            wall, cpu = _wall(cmd)
            walls[w].append({"wall_s": wall, "cpu_s": cpu, "load": _load()})
    got: dict[int, list[dict]] = {1: [], 2: []}
    for _ in range(repeat):
        for w, cmd in cmds.items():
            row = cpu_tree(cmd)
            got[w].append(row | {"load": _load()})
    one, two = _median(walls[1], "wall_s"), _median(walls[2], "wall_s")
    sampled = _median(got[1], "wall_s") / _median(got[2], "wall_s")
    # on a machine whose CPU is shared by session (autogroup), more workers get no more CPU;
    # the CPU times say what the speed-up is with a free core per process: the 1-worker run's
    # CPU over the 2-worker run's critical path (the parent's own CPU plus its busiest worker)
    cpu1 = statistics.median(r["cpu_s"] for r in got[1])
    model = cpu1 / _median(got[2], "critical_cpu_s")
    # Amdahl: the parent's own CPU (start-up, imports its workers share, campaign tables and
    # report; it waits while they run) is the serial share of the 1-worker run's work
    serial = _median(got[2], "parent_cpu_s") / cpu1
    amdahl = 1 / (serial + (1 - serial) / 2)
    print(
        f"campaign       4 runs of {minutes:g} min, defaults: 1 worker {one:.1f} s, 2 workers "
        f"{two:.1f} s = {one / two:.2f}x faster (target >= {CAMPAIGN_TARGET}x; median of "
        f"{repeat}, alternating, after a warm-up; {sampled:.2f}x with the CPU sampler "
        f"running beside); from CPU times with a core per process "
        f"{model:.2f}x (1 worker {_median(got[1], 'cpu_s'):.1f} s CPU; 2 workers: parent "
        f"{_median(got[2], 'parent_cpu_s'):.1f} s + busiest worker "
        f"{_median(got[2], 'worker_cpu_s'):.1f} s); serial share {serial:.0%}: Amdahl's bound "
        f"on 2 free cores {amdahl:.2f}x [load {_load()}]",
        flush=True,
    )
    res = {"runs": {str(k): v for k, v in walls.items()}, "sampled": got}
    res |= {"speedup": one / two, "speedup_sampled": sampled, "cpu_model": model}
    res |= {"phases": serial_phases(runs, cfg, root / "c2", repeat)}
    res |= {"per_run": per_run(walls, got, res["phases"], len(runs))}
    return res | {"serial_share": serial, "amdahl_bound": amdahl}


def per_run(walls: dict[int, list[dict]], got: dict[int, list[dict]], phases: dict, n: int) -> dict:
    """Where the 2-worker time goes: a run's seconds on 1 worker and on each of 2, faults, threads.

    The serial part is the 2-worker parent's (in process: before the pool and after it, wall;
    its own CPU); a run's wall is what is left of the call's (the unwatched runs, ``walls``)
    over the runs one worker does (``n`` on 1, ``n / 2`` on 2), its CPU the workers' over
    ``n`` (1 worker: the call's CPU less the serial CPU; the sampled runs, ``got``). With 2
    workers as fast a run as with 1, the speed-up is ``(serial + n run) / (serial + n/2 run)``:
    printed as the bound beside.
    """
    serial_wall = phases["before_pool_s"] + phases["after_pool_s"]
    wall = {
        w: (_median(walls[w], "wall_s") - serial_wall) / (n if w == 1 else n / 2) for w in walls
    }
    cpu1 = (_median(got[1], "cpu_s") - _median(got[2], "parent_cpu_s")) / n
    cpu2 = _median(got[2], "workers_cpu_s") / n
    bound = (serial_wall + n * wall[1]) / (serial_wall + n / 2 * wall[1])
    res = {"serial_wall_s": serial_wall, "run_wall_s": wall, "run_cpu_s": {1: cpu1, 2: cpu2}}
    res |= {"bound_same_run": bound, "minflt": {w: _median(got[w], "minflt") for w in got}}
    res |= {"threads": {w: got[w][-1]["threads"] for w in got}}
    print(
        f"campaign       a run: 1 worker {wall[1]:.2f} s wall, {cpu1:.2f} s CPU; 2 workers "
        f"{wall[2]:.2f} s wall ({wall[2] / wall[1] - 1:+.0%}), {cpu2:.2f} s CPU "
        f"({cpu2 / cpu1 - 1:+.0%}); serial {serial_wall:.2f} s wall: with a run as fast on 2 "
        f"workers as on 1 the bound is {bound:.2f}x; minor faults of the tree 1 worker "
        f"{res['minflt'][1] / 1e3:.0f}k, 2 workers {res['minflt'][2] / 1e3:.0f}k; most "
        f"threads a process (parent, workers) {res['threads']} [load {_load()}]",
        flush=True,
    )
    return res


def cpu_tree(cmd: list[str]) -> dict:
    """Wall and CPU times (user + system, s) of ``cmd``'s process tree, sampled every 20 ms.

    ``cpu_s`` is the whole tree's (the kernel's count, at exit), ``parent_cpu_s`` the
    first process's own, ``worker_cpu_s`` its busiest descendant's (last sample),
    ``workers_cpu_s`` all descendants' and ``critical_cpu_s`` parent plus busiest worker;
    ``minflt`` the tree's minor page faults (the kernel's count) and ``threads`` the most
    threads each process had (the parent first).
    """
    import resource

    import psutil

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    root, last, threads = psutil.Process(proc.pid), {}, {}
    while proc.poll() is None:
        try:
            for p in [root, *root.children(recursive=True)]:
                c = p.cpu_times()
                last[p.pid] = c.user + c.system
                threads[p.pid] = max(threads.get(p.pid, 0), p.num_threads())
        except psutil.Error:
            pass
        time.sleep(0.02)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed: {proc.stderr.read().decode().strip()[-300:]}")
    parent = last.get(proc.pid, 0.0)
    worker = max((v for k, v in last.items() if k != proc.pid), default=0.0)
    total = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "wall_s": wall,
        "cpu_s": total,
        "parent_cpu_s": parent,
        "worker_cpu_s": worker,
        "workers_cpu_s": sum(v for k, v in last.items() if k != proc.pid),
        "critical_cpu_s": parent + worker,
        "minflt": after.ru_minflt - before.ru_minflt,
        "threads": [threads.get(proc.pid, 0)] + [v for k, v in threads.items() if k != proc.pid],
    }


def peak_mb(run: Path, cfg: Path, out: Path) -> tuple[float, float]:
    """``process`` with the defaults on ``run``: (peak RSS of the largest process, MB; seconds)."""
    cmd = [*_railvib([run], cfg, out), "--workers", "1"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, _rss_tree_mb(proc.pid))
        time.sleep(0.02)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"process {run.name} exited {proc.returncode}: {err.strip()}")
    return peak, time.perf_counter() - t0


def memory(root: Path, repeat: int, day: bool) -> dict:
    """Peak memory with the defaults: 1 h over 6 min (alternating), and a 10-h run."""
    cfg = _config_file(root, "mcap")
    short, long = write_day(root / "short.mcap", 360), write_day(root / "long.mcap", 3600)
    pairs = [
        (peak_mb(short, cfg, root / "m")[0], peak_mb(long, cfg, root / "m")[0])
        for _ in range(repeat)
    ]
    ratio = statistics.median(lg / s for s, lg in pairs)
    s_mb, l_mb = (statistics.median(p[k] for p in pairs) for k in (0, 1))
    res = {"pairs_mb": pairs, "short_mb": s_mb, "long_mb": l_mb, "ratio": ratio}
    print(
        f"memory         defaults: 60-min run peak {l_mb:.0f} MB vs 6-min {s_mb:.0f} MB = "
        f"{ratio:.2f}x (target <= {MEMORY_TARGETS['ratio']}x; median of {len(pairs)}) "
        f"[load {_load()}]",
        flush=True,
    )
    long.unlink()
    if day:
        path = write_day(root / "day.mcap", 36000)
        mb, sec = peak_mb(path, cfg, root / "m")
        path.unlink()
        res |= {"day_mb": mb, "day_s": sec}
        print(
            f"memory         defaults: 10-h run peak {mb:.0f} MB in {sec:.0f} s (target < "
            f"{MEMORY_TARGETS['day_mb']:.0f} MB) [load {_load()}]",
            flush=True,
        )
    return res


def demo(root: Path, repeat: int) -> dict:
    """``railvib demo`` on a fresh clone of this repository's last commit, ``repeat`` clones.

    Each clone (``git clone``, so no ``__pycache__`` of railvib's own; the installed packages
    as they are) runs ``demo`` from its own folder, as a user would after cloning: wall and
    CPU (user + system of the process tree) seconds; target: at most 20 s.
    """
    import resource

    rows = []
    for i in range(repeat):
        clone = root / f"clone{i}"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        env = _env() | {"PYTHONPATH": str(clone)}
        code = "from pipeline.commands.cli import main; raise SystemExit(main())"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", code, "demo"],
            cwd=clone,
            env=env,
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = sum(getattr(after, k) - getattr(before, k) for k in ("ru_utime", "ru_stime"))
        rows.append({"wall_s": wall, "cpu_s": cpu, "load": _load()})
    res = {"runs": rows, "wall_s": _median(rows, "wall_s"), "cpu_s": _median(rows, "cpu_s")}
    print(
        f"demo           fresh clone: wall {res['wall_s']:.1f} s, CPU {res['cpu_s']:.1f} s "
        f"(target <= 20 s; median of {repeat} clones) [load {_load()}]",
        flush=True,
    )
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=6.0)
    ap.add_argument("--campaign-minutes", type=float, default=15.0)
    only = ("sample", "six", "csv", "campaign", "memory", "demo")
    ap.add_argument("--only", choices=only, default=None)
    ap.add_argument("--no-day", action="store_true", help="skip the 10-h memory run")
    args = ap.parse_args(argv)
    results: dict[str, object] = {"load_before": _load(), "repeat": args.repeat}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.only in (None, "sample"):
            results["sample"] = default_path("sample", SAMPLE_RUN, SAMPLE_CONFIG, root, args.repeat)
        if args.only in (None, "six"):
            run = bi.write_runs(root / "six", args.minutes * 60, kinds=("json-mcap",))["json-mcap"]
            cfg = _config_file(root, "json-mcap")
            label = f"{args.minutes:g}-min"
            results["six_min"] = default_path(label, run, cfg, root, args.repeat)
        if args.only in (None, "csv"):
            run = bi.write_runs(root / "csv", args.minutes * 60, kinds=("csv",))["csv"]
            floor = [sys.executable, "-c", SCALE_FLOOR, "csv", str(run)]
            cfg = _config_file(root, "csv")
            label = f"{args.minutes:g}-min CSV"
            results["csv"] = default_path(label, run, cfg, root, args.repeat, floor, 1.2)
        if args.only in (None, "campaign"):
            results["campaign"] = campaign(root, args.campaign_minutes, args.repeat)
        if args.only in (None, "demo"):
            results["demo"] = demo(root, args.repeat)
        if args.only in (None, "memory"):
            results["memory"] = memory(root, args.repeat, not args.no_day)
    results["load_after"] = _load()
    out = HERE / "out" / "default.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
