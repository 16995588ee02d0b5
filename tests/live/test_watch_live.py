"""``railvib watch`` on runs written live by a separate process (tests/live/live_writer.py).

The done-when test: a multi-rate run (2 and 5 kHz, 10 Hz speed and position)
written in 64 KiB zstd chunks with a flush after every message, with two
hunting events, a near miss and a single impact, one topic that appears only
after the start and a pause shorter than the idle timeout; the watcher
follows it from the first byte and must end by itself at the footer, with
alarms that match ``process`` on the finished file (same count; each alarm at
most 1 s after the criterion could first be decided, printed at most 1 s after
the data completing it reached the file) and none for the near miss or the
impact. Then the faults: a pause longer than the idle timeout, the writer
killed in the middle of a chunk (then ``--out`` salvages the truncated file),
the file truncated or replaced while watched, a bad config, a growing CSV
file, and ``--replay``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import live_writer as lw
import numpy as np
import pandas as pd
import pytest

from pipeline.commands.cli import main
from pipeline.live.session import warm_up

# what a watcher started before the logger has already paid: imports (scipy.signal) and
# filter designs; the writer starts after them, so the latencies are the steady state's
warm_up()

WRITER = Path(__file__).with_name("live_writer.py")
#: --out without report.html and recording.rrd: the tables are what these tests compare
FAST_OUT = ("--no-report", "--no-rerun")
HERE = Path(__file__).resolve().parents[2]


def _config(tmp_path: Path, extra: str = "") -> Path:
    p = tmp_path / "c.toml"
    p.write_text(extra + lw.CHANNELS_TOML)
    return p


def _start_writer(path: Path, log: Path | None = None, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, str(WRITER), str(path), *args]
    if log is not None:
        cmd += ["--log", str(log)]
    proc = subprocess.Popen(cmd, cwd=HERE)
    deadline = time.monotonic() + 60
    while not (path.exists() and path.stat().st_size > 0):
        assert proc.poll() is None or path.exists(), "the writer died before writing"
        assert time.monotonic() < deadline, "the writer did not start"
        time.sleep(0.02)
    return proc


def _watch(capsys, *argv: str) -> tuple[int, list[dict], str]:
    capsys.readouterr()
    code = main(["watch", *argv])
    cap = capsys.readouterr()
    lines = [json.loads(ln) for ln in cap.out.splitlines()]  # stdout: JSON lines and nothing else
    return code, lines, cap.err


def _wall(line: dict) -> float:
    return datetime.fromisoformat(line["wall_time_utc"].replace("Z", "+00:00")).timestamp()


def _events(out: Path, run: str) -> pd.DataFrame:
    return pd.read_parquet(out / run / "events.parquet")


def test_live_run_alarms_match_process_within_a_second(tmp_path, capsys):
    run, log, out = tmp_path / "live.mcap", tmp_path / "log.json", tmp_path / "out"
    args = ("--seconds", "20", "--speed", "4", "--pause-at", "12", "--pause-s", "1.5")
    writer = _start_writer(run, log, *args, "--late-topic", "bf1", "--late-topic-at", "2")
    try:
        cfg = _config(tmp_path, BOTH)
        code, lines, err = _watch(
            capsys,
            str(run),
            "--config",
            str(cfg),
            "--idle-timeout",
            "4",
            "--out",
            str(out),
            *FAST_OUT,
        )
    finally:
        writer.wait(timeout=60)
    assert code == 0, err
    assert "stopped (footer)" in err  # ended by itself at the footer, not the idle timeout
    flushes = np.array(json.loads(log.read_text()))  # (wall time, newest sample's run time)
    all_events = _events(out, "live")
    for crit in ("uic515", "en14363"):
        events = all_events[all_events.criterion == crit]
        alarms = [ln for ln in lines if ln["state"] == "alarm" and ln["criterion"] == crit]
        clears = [ln for ln in lines if ln["state"] == "clear" and ln["criterion"] == crit]
        # the truth: two events on bogie 1; the near miss (bogie 2), the impact and the axle box never
        assert list(events.channel) == ["bf1_lat", "bf1_lat"], crit
        assert [a["channel"] for a in alarms] == list(events.channel)
        assert [c["channel"] for c in clears] == list(events.channel)
        for a, c, ev in zip(alarms, clears, events.itertuples(), strict=True):
            decided = _decidable_s(crit, ev)
            assert ev.t_start_s < a["t_s"] <= decided + 1.0, crit
            assert a["t_start_s"] == pytest.approx(
                ev.t_start_s, abs=0.2 if crit == "en14363" else 0.1
            )
            assert c["t_end_s"] == pytest.approx(
                ev.t_end_s, abs=0.25 if crit == "en14363" else 0.15
            )
            assert c["frequency_hz"] == pytest.approx(ev.frequency_hz, abs=0.1)
            assert a["speed_kmh"] == pytest.approx(lw.SPEED_KMH) and a["position_km"] > 100.0
            reached = flushes[np.searchsorted(flushes[:, 1], a["t_s"]), 0]
            latency = _wall(a) - reached
            assert 0.0 <= latency <= 1.0, (
                f"alarm printed {latency:.2f} s after its data was written"
            )
        assert not any(abs(a["t_s"] - lw.IMPACT[0] - 1) < 2 for a in alarms)
    en = [ln for ln in lines if ln["criterion"] == "en14363"]
    assert all(ln["threshold_ms2"] == EN_LIMIT and ln["f0_hz"] > 0 for ln in en)


#: both criteria; en14363 at a limit between the near miss (4.2) and axle box (5.1) rms and the events (7.8, 8.5)
EN_LIMIT = 5.5
BOTH = f'[analysis.hunting]\ncriterion = "both"\nen14363_limit_ms2 = {EN_LIMIT}\n'


def _decidable_s(crit: str, ev) -> float:
    """When the event could first be decided offline, s of run time."""
    if crit == "en14363":  # the centred 100 m window's last sample
        return ev.t_start_s + 100.0 / (lw.SPEED_KMH / 3.6) / 2
    n_req = 2 * 6  # the end of the 12th qualifying half-cycle
    return ev.t_start_s + (n_req - 0.5) / (2 * ev.frequency_hz)


def test_a_pause_longer_than_the_idle_timeout_ends_the_watch(tmp_path, capsys):
    run = tmp_path / "paused.mcap"
    writer = _start_writer(
        run, None, "--seconds", "12", "--speed", "10", "--pause-at", "3", "--pause-s", "6"
    )
    try:
        t0 = time.monotonic()
        code, lines, err = _watch(
            capsys, str(run), "--config", str(_config(tmp_path)), "--idle-timeout", "1.5"
        )
        took = time.monotonic() - t0
    finally:
        writer.kill()
        writer.wait()
    assert code == 0 and "stopped (idle timeout)" in err
    assert lines == [] and took < 6  # stopped during the pause, before any hunting was written


def test_writer_killed_mid_chunk_then_out_salvages_the_truncated_run(tmp_path, capsys):
    run, out = tmp_path / "killed.mcap", tmp_path / "out"
    writer = _start_writer(run, None, "--seconds", "14", "--speed", "10", "--kill-at", "11.5")
    cfg = _config(tmp_path)
    code, lines, err = _watch(
        capsys,
        str(run),
        "--config",
        str(cfg),
        "--idle-timeout",
        "1.5",
        "--out",
        str(out),
        *FAST_OUT,
    )
    assert writer.wait(timeout=30) == -9  # SIGKILL, half-way through a write
    assert code == 0, err
    assert "stopped (idle timeout)" in err
    assert [(ln["state"], ln["channel"]) for ln in lines] == [
        ("alarm", "bf1_lat"),
        ("clear", "bf1_lat"),
    ]
    ev = _events(out, "killed")
    assert list(ev.channel) == ["bf1_lat"]
    assert lines[0]["t_start_s"] == pytest.approx(ev.t_start_s.iloc[0], abs=0.1)
    quality = pd.read_parquet(out / "killed" / "quality.parquet")
    assert quality.issues.str.contains("file truncated").all()


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """An 11 s run written at once by the writer (one child for every test that reads it)."""
    done = tmp_path_factory.mktemp("finished") / "done.mcap"
    cmd = [sys.executable, str(WRITER), str(done), "--seconds", "11", "--speed", "1000"]
    subprocess.run(cmd, cwd=HERE, check=True)
    return done


def _partial_mcap(tmp_path: Path, finished: Path) -> Path:
    """The run cut before its summary, in the middle of a record, before any hunting (< 4 s)."""
    data = finished.read_bytes()
    part = tmp_path / "part.mcap"
    part.write_bytes(data[: len(data) // 4])
    return part


@pytest.mark.parametrize("fault", ["truncate", "replace"])
def test_a_file_truncated_or_replaced_while_watched_is_exit_2(tmp_path, capsys, fault, finished):
    part = _partial_mcap(tmp_path, finished)

    def spoil() -> None:
        if fault == "truncate":
            os.truncate(part, part.stat().st_size // 2)
        else:
            other = tmp_path / "other.mcap"
            other.write_bytes(part.read_bytes())
            os.replace(other, part)

    timer = threading.Timer(0.6, spoil)
    timer.start()
    try:
        code, lines, err = _watch(
            capsys, str(part), "--config", str(_config(tmp_path)), "--idle-timeout", "10"
        )
    finally:
        timer.join()
    assert code == 2
    err_lines = [ln for ln in err.splitlines() if ln.startswith("railvib: error:")]
    word = "truncated" if fault == "truncate" else "replaced"
    assert (
        len(err_lines) == 1
        and str(part) in err_lines[0]
        and f"{word} while being watched" in err_lines[0]
    )


def test_bad_config_is_exit_2_before_anything_is_watched(tmp_path, capsys, finished):
    bad = _config(tmp_path, "[analysis.hunting]\npeak_treshold_ms2 = 8.0\n")
    missing = tmp_path / "not-yet.mcap"  # the config is judged first: the run is never looked at
    code, lines, err = _watch(capsys, str(missing), "--config", str(bad))
    assert code == 2 and lines == []
    assert err.startswith("railvib: error:") and "peak_treshold_ms2" in err and "not-yet" not in err
    part = _partial_mcap(tmp_path, finished)
    cfg = _config(tmp_path)
    cfg.write_text(cfg.read_text().replace('"/bogie2/frame/accel:y"', '"bogie2_y"'))
    code, lines, err = _watch(capsys, str(part), "--config", str(cfg))
    assert code == 2 and "bf2_lat" in err and "TOPIC:FIELD" in err


def test_a_csv_file_growing_row_by_row(tmp_path, capsys):
    fs, seconds = 500.0, 14.0
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(3)
    x = 0.3 * rng.standard_normal(t.size) + 10 * np.sin(2 * np.pi * 6 * t) * ((t >= 4) & (t < 8))
    csv = tmp_path / "growing.csv"
    csv.write_text("time_s,bf1_lat\n")
    rows = [f"{ti:.4f},{xi:.5f}\n" for ti, xi in zip(t, x, strict=True)]

    def write() -> None:
        with open(csv, "a") as fh:
            for k in range(0, len(rows), 25):
                block = "".join(rows[k : k + 25])
                fh.write(block[: len(block) // 2])  # a row cut in two: the watcher must wait
                fh.flush()
                fh.write(block[len(block) // 2 :])
                fh.flush()
                time.sleep(25 / fs / 20)

    cfg = tmp_path / "csv.toml"
    cfg.write_text(
        '[[channels]]\nname = "bf1_lat"\nsource = "bf1_lat"\nrole = "bogie_frame"\n'
        'direction = "lateral"\nunit = "m/s^2"\nbogie = 1\n'
    )
    th = threading.Thread(target=write)
    th.start()
    try:
        code, lines, err = _watch(capsys, str(csv), "--config", str(cfg), "--idle-timeout", "1")
    finally:
        th.join()
    assert code == 0, err
    assert [ln["state"] for ln in lines] == ["alarm", "clear"]
    assert lines[0]["t_start_s"] == pytest.approx(4.0, abs=0.1)
    assert lines[1]["t_end_s"] == pytest.approx(8.0, abs=0.15)
    assert lines[0]["speed_kmh"] is None  # no speed channel: null, not a guess


def test_replay_plays_a_finished_file_as_if_written(tmp_path, capsys, finished):
    done = finished
    cfg = str(_config(tmp_path))
    _, whole, _ = _watch(capsys, str(done), "--config", cfg)
    t0 = time.monotonic()
    code, replayed, err = _watch(capsys, str(done), "--config", cfg, "--replay", "11")
    took = time.monotonic() - t0
    assert code == 0 and "stopped (footer)" in err
    assert took >= 11 / 11 - 0.1  # paced, not read at once
    # the same decisions; a clear is taken at the first check after it became decidable
    # (checks every <= 1 s of data), so its t_s may differ by one check
    assert len(replayed) == len(whole)
    for r, w in zip(replayed, whole, strict=True):
        assert r["t_s"] == pytest.approx(w["t_s"], abs=1.01 if w["state"] == "clear" else 1e-9)
        keep = set(w) - {"wall_time_utc", "t_s", "speed_kmh", "position_km"}
        assert {k: r[k] for k in keep} == {k: w[k] for k in keep}
    assert [ln["state"] for ln in whole] == ["alarm", "clear"]


def test_sigint_stops_the_watch_cleanly(tmp_path, finished):
    part = _partial_mcap(tmp_path, finished)
    cmd = [sys.executable, "-m", "pipeline.commands.cli", "watch", str(part)]
    cmd += ["--config", str(_config(tmp_path)), "--idle-timeout", "60"]
    proc = subprocess.Popen(
        cmd, cwd=HERE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    for line in proc.stderr:  # ready: everything imported, the file open
        if "watching" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "stopped (interrupted)" in err and "Traceback" not in err
    assert out == ""  # the 2.75 s written hold no hunting: nothing on stdout
