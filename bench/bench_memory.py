"""Peak memory of ``railvib process`` on long runs: 1 h against 6 min, and a 10-h day.

The same 7 channels as ``bench_ingest.py`` (bogie frames, car body and a
converter at 2 kHz, an axle box at 5 kHz, speed at 10 Hz) are written as
protobuf-batch MCAP (0.1 s batches, uncompressed chunks) of 6 minutes, 1 hour
and 10 hours: a 60-s seeded stretch (7.6 Hz sine plus noise, an integer
number of cycles) repeated with advancing time stamps, streamed to disk so the
writer never holds more than that stretch. Each run is processed by
``railvib process --no-report --no-rerun --quiet --force`` as a user types it,
in a fresh process, and the resident set size of every process of its tree is
sampled from outside every 20 ms (psutil, else ``/proc``); the figure is the
largest single process's peak.

Figures: the 1-h peak over the 6-min peak (median of 3 pairs, alternating;
target <= 1.5x, issue 29) and the 10-h peak (once; target < 1.5 GB). The files
live in a temporary directory that is deleted at the end (the 10-h file is
about 4.4 GB). ``--quick`` writes 2 and 20 minutes and skips the 10-h run;
``--profile`` also runs the 1-h file in-process with a 10 ms RSS sampler and
prints the peak RSS per stage (where the MB go).

Run: ``python bench/bench_memory.py [--quick] [--repeat 3] [--no-day] [--profile]``.
``railvib`` is the console script on PATH: it runs the ``pipeline`` that Python
imports (``pip install -e .`` of this checkout, or ``PYTHONPATH`` set to it).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import bench_ingest as bi  # noqa: E402

PERIOD_S = 60  # the repeated stretch, s (7.6 Hz x 60 s = 456 whole cycles)
BATCH_S = 0.1


# --- a streaming protobuf-batch MCAP writer ------------------------------------------------


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _packed(field_no: int, values: np.ndarray) -> bytes:
    raw = values.astype("<f8").tobytes()
    return _varint(field_no << 3 | 2) + _varint(len(raw)) + raw


def _period_payloads() -> dict[str, list[bytes]]:
    """Per topic, the encoded array fields of each batch of one period (after t0_ns, rate_hz)."""
    from pipeline.io.mcap.writer import PROTO_BATCH_FIELDS

    sig = bi._signals(PERIOD_S, np.random.default_rng(7))
    field_no = {f: i for i, f in enumerate(PROTO_BATCH_FIELDS, start=3)}
    topics: dict[str, dict[str, np.ndarray]] = {}
    rates: dict[str, float] = {}
    for name, topic, fld, rate, _, _ in bi.CHANNELS:
        topics.setdefault(topic, {})[fld] = sig[name]
        rates[topic] = rate
    out = {}
    for topic, fields in topics.items():
        step = int(round(BATCH_S * rates[topic]))
        n = len(next(iter(fields.values())))
        out[topic] = [
            b"".join(_packed(field_no[f], v[i0 : i0 + step]) for f, v in sorted(fields.items()))
            for i0 in range(0, n, step)
        ]
    return out, rates


def write_day(path: Path, seconds: float) -> Path:
    """Write ``seconds`` of the benchmark run as protobuf-batch MCAP, one period at a time."""
    from google.protobuf import descriptor_pb2
    from mcap.writer import CompressionType, Writer

    from pipeline.io.mcap.writer import proto_classes

    payloads, rates = _period_payloads()
    fdp = descriptor_pb2.FileDescriptorProto()
    proto_classes()["AccelBatch"].DESCRIPTOR.file.CopyToProto(fdp)
    fds = descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start(profile="", library="railvib bench_memory")
        sid_b = w.register_schema("railvib.AccelBatch", "protobuf", fds)
        sid_s = w.register_schema("railvib.Scalar", "protobuf", fds)
        chans = {t: w.register_channel(t, "protobuf", sid_b) for t in payloads}
        speed = w.register_channel("/vehicle/speed", "protobuf", sid_s)
        n_batches = int(round(seconds / BATCH_S))
        per_period = int(round(PERIOD_S / BATCH_S))
        speed_kmh = b"\x19" + struct.pack("<d", 250.0)  # Scalar.speed_kmh (field 3)
        seq = 0
        for k in range(n_batches):
            t = int(round(k * BATCH_S * 1e9))
            for topic, parts in payloads.items():
                head = b"\x08" + _varint(t) + b"\x11" + struct.pack("<d", rates[topic])
                w.add_message(chans[topic], t, head + parts[k % per_period], t, seq)
                seq += 1
            sec, ns = divmod(t, 1_000_000_000)
            stamp = b"\x08" + _varint(sec) + (b"\x10" + _varint(ns) if ns else b"")
            header = b"\x0a" + _varint(len(stamp)) + stamp
            msg = b"\x0a" + _varint(len(header)) + header + speed_kmh
            w.add_message(speed, t, msg, t, seq)
            seq += 1
        w.finish()
    return path


# --- peak RSS of a process tree, sampled from outside --------------------------------------


def _rss_tree_mb(pid: int) -> float:
    """The largest resident set of ``pid`` and its descendants, MB."""
    try:
        import psutil
    except ImportError:
        return _rss_tree_proc(pid)
    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.Error:
        return 0.0
    best = 0
    for p in procs:
        try:
            best = max(best, p.memory_info().rss)
        except psutil.Error:
            pass
    return best / 2**20


def _rss_tree_proc(pid: int) -> float:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    best, todo = 0, [pid]
    while todo:
        p = todo.pop()
        todo += kids.get(p, [])
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    best = max(best, int(line.split()[1]))
        except OSError:
            pass
    return best / 1024


def process_peak(run: Path, cfg: Path, out: Path) -> tuple[float, float]:
    """``railvib process`` on ``run`` as a whole process: (peak RSS in MB, seconds)."""
    cmd = ["railvib", "process", str(run), "--config", str(cfg), "--out", str(out)]
    cmd += ["--no-report", "--no-rerun", "--quiet", "--force", "--workers", "1"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, _rss_tree_mb(proc.pid))
        time.sleep(0.02)
    seconds = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"railvib process {run.name} exited {proc.returncode}: {err.strip()}")
    return peak, seconds


# --- where the MB go: RSS by stage, in-process ---------------------------------------------


def profile(run: Path, cfg: Path, out: Path) -> dict[str, float]:
    """Peak RSS (MB) per stage of ``process_run`` on ``run``, sampled in-process every 10 ms."""
    import psutil

    from pipeline.commands import process_run as pr
    from pipeline.commands.progress import Progress

    me = psutil.Process()
    state = {"stage": "start-up", "done": False}
    peaks: dict[str, float] = {"start-up": me.memory_info().rss / 2**20}

    def sample() -> None:
        while not state["done"]:
            s, mb = state["stage"], me.memory_info().rss / 2**20
            peaks[s] = max(peaks.get(s, 0.0), mb)
            time.sleep(0.01)

    orig = Progress.stage
    Progress.stage = lambda self, name: (state.__setitem__("stage", name), orig(self, name))[1]
    th = threading.Thread(target=sample, daemon=True)
    th.start()
    try:
        o = pr.process_run(
            str(run), str(cfg), str(out), run.stem, pr.RunOptions(False, False, True)
        )
        state["stage"] = "write tables"
        time.sleep(0.05)
    finally:
        state["done"] = True
        th.join()
        Progress.stage = orig
    if o.status != "done":
        raise RuntimeError(o.message)
    return peaks


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 and 20 minutes, no 10-h run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-day", action="store_true", help="skip the 10-h run")
    ap.add_argument("--day-only", action="store_true", help="only the 10-h run")
    ap.add_argument("--profile", action="store_true", help="RSS by stage on the long run")
    args = ap.parse_args(argv)
    short_s, long_s = (120, 1200) if args.quick else (360, 3600)
    results: dict[str, object] = {}
    root = Path(tempfile.mkdtemp(prefix="railvib-bench-memory-"))
    try:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_scale import _config_file

        cfg = _config_file(root, "mcap")
        if args.day_only:
            results |= day_peak(root, cfg)
            return 0
        short = write_day(root / "short.mcap", short_s)
        long = write_day(root / "long.mcap", long_s)
        pairs = []
        for _ in range(args.repeat):
            s, _ = process_peak(short, cfg, root / "out")
            lg, lsec = process_peak(long, cfg, root / "out")
            pairs.append((s, lg, lsec))
        ratio = statistics.median(lg / s for s, lg, _ in pairs)
        s_mb = statistics.median(p[0] for p in pairs)
        l_mb = statistics.median(p[1] for p in pairs)
        results |= {"short_mb": s_mb, "long_mb": l_mb, "ratio": ratio}
        print(
            f"memory  {long_s / 60:g}-min run peak {l_mb:.0f} MB vs {short_s / 60:g}-min {s_mb:.0f} MB"
            f" = {ratio:.2f}x (median of {args.repeat}; target <= 1.5x); "
            f"{long_s / 60:g}-min run in {statistics.median(p[2] for p in pairs):.1f} s",
            flush=True,
        )
        if args.profile:
            peaks = profile(long, cfg, root / "prof")
            results["profile_mb"] = peaks
            print("profile " + ", ".join(f"{k} {v:.0f} MB" for k, v in peaks.items()), flush=True)
        long.unlink()
        if not (args.quick or args.no_day):
            results |= day_peak(root, cfg)
    finally:
        shutil.rmtree(root, ignore_errors=True)
        out = Path(__file__).parent / "out" / "memory.json"
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(results, indent=2))
    return 0


def day_peak(root: Path, cfg: Path) -> dict[str, float]:
    """Peak RSS (MB) and wall time (s) of processing a 10-h run written into ``root``."""
    day = write_day(root / "day.mcap", 36000)
    print(f"wrote the 10-h run ({day.stat().st_size / 1e9:.1f} GB)", flush=True)
    mb, sec = process_peak(day, cfg, root / "out")
    day.unlink()
    verdict = "met" if mb < 1500 else "NOT met"  # MiB: the stricter reading of 1.5 GB
    print(
        f"memory  10-h run peak {mb:.0f} MB (target < 1.5 GB: {verdict}) in {sec:.0f} s", flush=True
    )
    return {"day_mb": mb, "day_s": sec}


if __name__ == "__main__":
    sys.exit(main())
