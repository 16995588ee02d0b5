"""``railvib view`` errors and spawning, ``railvib demo`` end to end on a tiny campaign."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from railvib_testkit import channel_toml, one_error_line, write_config

from pipeline.commands import demo, view
from pipeline.commands.cli import main
from pipeline.io.mcap.writer import ArraySeries, ScalarSeries, write_mcap_run


def test_view_missing_run_or_recording_is_one_clear_line(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope")]) == 2
    assert "no such run folder" in one_error_line(capsys)
    (tmp_path / "run1").mkdir()
    assert main(["view", str(tmp_path / "run1")]) == 2
    line = one_error_line(capsys)
    assert "recording.rrd" in line and "--no-rerun" in line


def test_view_without_display_says_so(tmp_path, capsys, monkeypatch):
    (tmp_path / "run1").mkdir()
    (tmp_path / "run1" / "recording.rrd").write_bytes(b"x")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert main(["view", str(tmp_path / "run1")]) == 2
    line = one_error_line(capsys)
    assert "no display" in line and "--web-viewer" in line


def test_view_spawns_the_viewer(tmp_path, capsys, monkeypatch):
    rrd = tmp_path / "run1" / "recording.rrd"
    rrd.parent.mkdir()
    rrd.write_bytes(b"x")
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(view, "STARTUP_GRACE_S", 0.2)
    seen = []

    def fake(path):
        seen.append(path)
        return [sys.executable, "-c", "import time; time.sleep(0.6)"]

    monkeypatch.setattr(view, "viewer_command", fake)
    assert main(["view", str(rrd.parent)]) == 0
    assert seen == [rrd]
    assert "opened" in capsys.readouterr().out
    monkeypatch.setattr(
        view, "viewer_command", lambda p: [sys.executable, "-c", "import sys; sys.exit(3)"]
    )
    monkeypatch.setattr(view, "STARTUP_GRACE_S", 5.0)
    assert main(["view", str(rrd.parent)]) == 1
    assert "exited with status 3" in capsys.readouterr().err


def _tiny_campaign(d: Path) -> None:
    d.mkdir()
    fs = 500.0
    t = np.arange(int(20 * fs)) / fs
    burst = (t > 6) & (t < 14)
    frame = 1.2 * burst * np.sin(2 * np.pi * 7.6 * t)  # in g: 11.8 m/s^2, hunting
    cb = 0.1 * frame + 0.002 * np.sin(2 * np.pi * 13 * t)
    ts = np.arange(0, 20, 0.1)
    for name in ("a", "b"):
        write_mcap_run(
            d / f"{name}.mcap",
            [
                ArraySeries("/bogie1/frame/accel", {"y": frame}, fs, 0),
                ArraySeries("/carbody/floor/accel", {"y": cb}, fs, 0),
            ],
            [ScalarSeries("/speed", "v", (ts * 1e9).astype(np.int64), np.full(ts.size, 250.0))],
        )
    chans = (
        channel_toml(
            "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "g", direction="lateral", bogie=1
        )
        + channel_toml("cb_lat", "/carbody/floor/accel:y", "car_body", "g", direction="lateral")
        + channel_toml("speed", "/speed:v", "speed", "km/h")
    )
    write_config(d / "campaign.toml", chans)


def test_demo_processes_every_sample_run(tmp_path, capsys, monkeypatch):
    sample = tmp_path / "sample"
    _tiny_campaign(sample)
    (sample / "notes.txt").write_text("not a run")
    monkeypatch.setattr(demo, "sample_dir", lambda: sample)
    out = tmp_path / "reports"
    assert main(["demo", "--out", str(out), "-q"]) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert str(out / "report.html") in printed
    for name in ("a", "b"):
        for f in ("report.html", "recording.rrd", "events.parquet", "run.json"):
            assert (out / name / f).is_file(), (name, f)
    html = (out / "report.html").read_text(encoding="utf-8")
    assert '<a href="a/report.html">' in html and '<a href="b/report.html">' in html


def test_demo_without_sample_data_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(demo.pipeline, "__file__", str(tmp_path / "pkg" / "pipeline" / "x.py"))
    assert main(["demo", "--out", str(tmp_path / "o")]) == 2
    assert "sample campaign is not here" in one_error_line(capsys)


@pytest.mark.slow
def test_demo_on_the_shipped_sample(tmp_path, capsys):
    try:
        runs = demo.sample_runs(demo.sample_dir())
    except Exception as exc:  # noqa: BLE001 - the sample data is built by another issue
        pytest.skip(f"no sample data: {exc}")
    assert main(["demo", "--out", str(tmp_path / "s"), "-q"]) == 0, capsys.readouterr().err
    for p in runs:
        name = p.stem if p.is_file() else p.name
        assert (tmp_path / "s" / name / "report.html").is_file()
