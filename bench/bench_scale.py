"""Scale: bounded memory, process throughput against its floor, campaign speed-up.

Three figures, each against a baseline measured in the same run:

1. **memory**: peak RSS of processing (``--no-report --no-rerun``) a 60-minute
   run against a 6-minute run of the same 7 channels at 2/5 kHz (protobuf
   batches); target <= 2x (the raw data is only ever held block by block).
2. **throughput**: ``process --no-report --no-rerun`` on a 6-minute run against
   its floor: the mcap reader, decode into numpy and one zero-phase band-pass
   per channel (``sosfiltfilt``), nothing else (for CSV: ``read_csv`` plus the
   band-pass); target <= 1.5x for JSON-batch MCAP.
3. **campaign**: 4 runs on 2 workers against the same 4 on 1 worker;
   target >= 1.6x faster.

Run: ``python bench/bench_scale.py [--long-minutes 60] [--short-minutes 6]``.
Each measurement runs in a fresh interpreter so peak RSS is its own.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import bench_ingest as bi  # noqa: E402

from pipeline.config import parse_config


def _config_file(root: Path, kind: str) -> Path:
    cfg = bi._config("csv" if kind == "csv" else "mcap")
    lines = []
    for ch in cfg["channels"]:
        lines.append("[[channels]]")
        for k, v in ch.items():
            lines.append(f"{k} = {json.dumps(v)}")
    path = root / f"{kind}.toml"
    path.write_text("\n".join(lines) + "\n")
    parse_config(cfg)  # validates
    return path


_PEAK = r"""
def peak_mb():
    # VmHWM is this process's own peak; ru_maxrss would carry the parent's peak over
    # fork and exec on Linux (the parent held the generated signals)
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
"""

_CHILD = r"""
import json, resource, sys, time
from pipeline.commands.process_run import RunOptions, process_run
import pipeline.analysis.stage, pipeline.io.mcap.reader, pipeline.io.csv.reader, pipeline.dsp.decimate  # noqa: F401
import mcap.reader, mcap_protobuf.decoder, mcap_ros2.decoder, pyarrow.parquet, pyarrow.csv  # noqa: F401
t0 = time.perf_counter()  # imports are outside the timing, as in the floor
o = process_run(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], RunOptions(report=False, rerun=False, force=True))
dt = time.perf_counter() - t0
assert o.status == "done", o
print(json.dumps({"seconds": dt, "maxrss_mb": peak_mb()}))
"""

_FLOOR = r"""
import json, resource, sys, time
import numpy as np
from scipy.signal import butter, sosfiltfilt
sys.path.insert(0, sys.argv[3])
import bench_ingest as bi
import mcap.reader, mcap_protobuf.decoder, pyarrow.csv, pipeline.io.mcap.reader  # noqa: F401
RATES = {c[0]: c[3] for c in bi.CHANNELS} | {(c[1], c[2]): c[3] for c in bi.CHANNELS}
t0 = time.perf_counter()
kind, path = sys.argv[1], sys.argv[2]
chans = {}
if kind == "csv":
    import pyarrow.csv as pacsv
    from pathlib import Path
    for f in sorted(Path(path).glob("*.csv")):
        t = pacsv.read_csv(f)
        for name in t.column_names[1:]:
            chans[name] = (t.column(name).to_numpy(), RATES.get(name, 10.0))
else:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from pipeline.io.mcap.reader import JsonDecoderFactory
    parts = {}
    with open(path, "rb") as fh:
        r = make_reader(fh, validate_crcs=True, decoder_factories=[JsonDecoderFactory(), DecoderFactory()])
        for _, ch, _, msg in r.iter_decoded_messages():
            if ch.topic == "/vehicle/speed":
                continue
            for fld in ("y", "z"):
                v = msg.get(fld) if isinstance(msg, dict) else getattr(msg, fld, None)
                if v:
                    parts.setdefault((ch.topic, fld), []).append(np.asarray(v, dtype=np.float64))
    for k, v in parts.items():
        chans[k] = (np.concatenate(v), RATES[k])
for x, fs in chans.values():
    if fs < 100:  # the speed channel is not band-passed
        continue
    sos = butter(4, [0.5, 15.0], btype="bandpass", fs=fs, output="sos")
    sosfiltfilt(sos, x)
print(json.dumps({"seconds": time.perf_counter() - t0, "maxrss_mb": peak_mb()}))
"""


def _child(code: str, *args: str) -> dict:
    code = code.replace(
        "import json, resource, sys, time", "import json, resource, sys, time" + _PEAK, 1
    )
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark child failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _process(run: Path, cfg: Path, out: Path) -> dict:
    return _child(_CHILD, str(run), str(cfg), str(out), run.stem)


def memory(root: Path, short_min: float, long_min: float) -> dict:
    cfg = _config_file(root, "mcap")
    res = {}
    for label, minutes in (("short", short_min), ("long", long_min)):
        d = root / label
        d.mkdir()
        t0 = time.perf_counter()
        paths = bi.write_runs(d, minutes * 60, kinds=("protobuf-mcap",))
        write_s = time.perf_counter() - t0
        res[label] = {
            **_process(paths["protobuf-mcap"], cfg, root / "out"),
            "minutes": minutes,
            "write_s": write_s,
        }
    ratio = res["long"]["maxrss_mb"] / res["short"]["maxrss_mb"]
    print(
        f"memory       {long_min:g}-min run peak {res['long']['maxrss_mb']:.0f} MB vs {short_min:g}-min "
        f"{res['short']['maxrss_mb']:.0f} MB = {ratio:.2f}x (target <= 2x); "
        f"{long_min:g}-min run processed in {res['long']['seconds']:.1f} s"
    )
    return {**res, "ratio": ratio}


def throughput(root: Path, minutes: float, repeat: int) -> dict:
    d = root / "tp"
    d.mkdir()
    paths = bi.write_runs(d, minutes * 60)
    res = {}
    for kind, path in paths.items():
        cfg = _config_file(root, "csv" if kind == "csv" else "mcap")
        floor = min(
            _child(_FLOOR, kind, str(path), str(Path(__file__).parent))["seconds"]
            for _ in range(repeat)
        )
        proc = min(_process(path, cfg, root / "out")["seconds"] for _ in range(repeat))
        res[kind] = {"floor_s": floor, "process_s": proc, "ratio": proc / floor}
        target = " (target <= 1.5x)" if kind == "json-mcap" else ""
        print(
            f"throughput   {kind:14s} process {proc:6.2f} s vs floor {floor:6.2f} s = {proc / floor:4.2f}x{target}"
        )
    return res


def campaign(root: Path, minutes: float) -> dict:
    d = root / "camp"
    d.mkdir()
    runs = []
    for i in range(4):
        p = bi.write_runs(d / f"r{i}", minutes * 60, kinds=("protobuf-mcap",))["protobuf-mcap"]
        runs.append(p.rename(d / f"run{i}.mcap"))
    cfg = _config_file(root, "mcap")
    times = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        subprocess.run(
            [
                "railvib",
                "process",
                *map(str, runs),
                "--config",
                str(cfg),
                "--out",
                str(root / f"c{workers}"),
                "--workers",
                str(workers),
                "--no-report",
                "--no-rerun",
                "--quiet",
                "--force",
            ],
            check=True,
        )
        times[workers] = time.perf_counter() - t0
    speedup = times[1] / times[2]
    print(
        f"campaign     4 runs: 1 worker {times[1]:.1f} s, 2 workers {times[2]:.1f} s = {speedup:.2f}x faster (target >= 1.6x)"
    )
    return {"seconds_1_worker": times[1], "seconds_2_workers": times[2], "speedup": speedup}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short-minutes", type=float, default=6.0)
    ap.add_argument("--long-minutes", type=float, default=60.0)
    ap.add_argument("--campaign-minutes", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--only", choices=("memory", "throughput", "campaign"), default=None)
    args = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.only in (None, "throughput"):
            results["throughput"] = throughput(root, args.short_minutes, args.repeat)
        if args.only in (None, "campaign"):
            results["campaign"] = campaign(root, args.campaign_minutes)
        if args.only in (None, "memory"):
            results["memory"] = memory(root, args.short_minutes, args.long_minutes)
    out = Path(__file__).parent / "out" / "scale.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
