"""Fuzz cases of issue 17 that were silently wrong or misleading: refusals, messages, TDMS/MDF4 salvage.

- inputs that gave a plausible but wrong result are refused with one line
  naming the culprit: one ``source`` on two channels, a run name with control
  characters or a leading ``.`` (from ``[run] name`` or from the file name);
- every error line of ``process`` names the run's file (and the run where
  ``[run] name`` renames it), including the paths that did not: an MCAP
  batch at ``rate_hz = 0``, nested arrays, an analysis-stage error, an
  internal error;
- library warnings are recorded in ``run.json``, never printed to a stderr
  that is not a terminal;
- CSV edge cases: a header over 64 KiB and a line over 1 MiB are read, the
  millisecond advice is one that works when followed; a coarse time column
  is rebuilt from the sample index;
- a damaged TDMS segment and a damaged MDF4 data block lose only their own
  span: the data before and after is kept at its true times, the lost span is
  a gap in ``quality.parquet`` and an issue in ``run.json``, exit 0; a file
  with nothing intact left is refused.

The processed cases share one ``process`` call (one start-up); refusals that
cannot hang run in-process through :func:`pipeline.commands.cli.main`.
"""

from __future__ import annotations

import contextlib
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from fuzz_kit import (
    BASE_CHANNELS,
    CSV_CHANNELS,
    HUNT_SPAN_S,
    RATE_HZ,
    SPEED_RATE_HZ,
    Outcome,
    base_mcap,
    base_signals,
    quality_issue,
    quality_rows,
    run_cli,
    run_manifest,
    write_base_config,
)

from pipeline.commands.cli import main
from pipeline.io.mdf.writer import write_mdf_run
from pipeline.io.series import SeriesGroup
from pipeline.io.tdms.segments import walk_segments
from pipeline.io.tdms.writer import write_tdms_run

FRAMES = ("bf1_lat", "bf2_lat", "cb_lat")
SECONDS = 8.0  # the salvage runs: bogie 1 hunts from 3 s to 6 s
#: the span the damaged TDMS segment held (1 s segments), after the hunting
DAMAGED_S = (
    6.0,
    7.0,
)  # the span the damaged TDMS segment held (1 s segments), away from the hunting


def cli(*argv: str | Path) -> Outcome:
    """``railvib ARGV`` in this process (for cases that cannot hang); stderr captured."""
    args = tuple(str(a) for a in argv)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(list(args))
    return Outcome(args, rc, out.getvalue(), err.getvalue(), 0.0)


def process_here(runs: list[Path], cfg: Path, out: Path, *flags: str) -> Outcome:
    """``railvib process`` in this process, one worker, no report or recording."""
    base = ("-q", "--workers", "1", "--no-report", "--no-rerun")
    return cli("process", *runs, "--config", cfg, "--out", out, *base, *flags)


def _groups(seconds: float = SECONDS) -> list[SeriesGroup]:
    s = base_signals(seconds)
    accel = {"bf1_lat": s["bf1"], "bf2_lat": s["bf2"], "cb_lat": s["cb"]}
    return [
        SeriesGroup("accel", RATE_HZ, accel, {k: "g" for k in FRAMES}),
        SeriesGroup("vehicle", SPEED_RATE_HZ, {"speed": s["speed"]}, {"speed": "km/h"}),
    ]


def _csv(
    path: Path, t: np.ndarray, header: str = "time_s", fmt: str = "{:.6f}", spare: int = 0
) -> Path:
    """A single-file CSV run of the base signals at times ``t``; ``spare`` zero columns after time."""
    s = base_signals(t.size / RATE_HZ + 0.001)
    pad = "".join(f",spare_{i:05d}" for i in range(spare))
    zeros = ",0" * spare
    rows = [
        f"{fmt.format(t[i])}{zeros},{s['bf1'][i]:.5f},{s['bf2'][i]:.5f},{s['cb'][i]:.5f},250"
        for i in range(t.size)
    ]
    path.write_text(f"{header}{pad},bf1_lat,bf2_lat,cb_lat,speed\n" + "\n".join(rows) + "\n")
    return path


def _wipe_tdms_segment(path: Path, index: int) -> tuple[int, int]:
    """Overwrite segment ``index``'s 28-byte lead-in with zeros (a bad sector); its byte span."""
    a, b = walk_segments(path).segments[index]
    data = bytearray(path.read_bytes())
    data[a : a + 28] = bytes(28)
    path.write_bytes(bytes(data))
    return a, b


def _damage_mdf_block(path: Path, index: int, what: str) -> None:
    """Damage data block ``index`` of channel group 0: its block id, or bytes of its deflate stream."""
    from asammdf import MDF

    with open(path, "rb") as fh:
        mdf = MDF(fh)
        info = mdf.groups[0].data_blocks[index]
        mdf.close()
    data = bytearray(path.read_bytes())
    if what == "id":
        head = 24 if info.block_type == 0 else 48
        data[info.address - head : info.address - head + 4] = b"\x00\x01\x02\x03"
    else:
        data[info.address + 100 : info.address + 200] = bytes(100)
    path.write_bytes(bytes(data))


# --- the processed cases: one campaign ---------------------------------------------------


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> tuple[Path, Outcome]:
    d = tmp_path_factory.mktemp("silent")
    runs = []
    for name, time_channel in (("tdms_hole", False), ("tdms_hole_tc", True)):
        tdms = write_tdms_run(
            d / f"{name}.tdms", _groups(), segment_s=1.0, time_channel=time_channel
        )
        _wipe_tdms_segment(tdms, int(DAMAGED_S[0]))
        runs.append(tdms)
    for name, comp, what in (("mdf_dz", 2, "payload"), ("mdf_id", 0, "id")):
        mdf = write_mdf_run(d / f"{name}.mf4", _groups(), compression=comp, fragment_bytes=1 << 16)
        _damage_mdf_block(mdf, 6, what)  # 2048 records a block at 32 bytes a record: 6.144 s on
        runs.append(mdf)
    t = np.arange(4000) / RATE_HZ
    runs.append(_csv(d / "wide_header.csv", t[:400], spare=6000))  # a 78 KiB header
    long_line = _csv(d / "long_line.csv", t).read_text().splitlines()
    long_line[101] = long_line[101].rsplit(",", 1)[0] + "," + "1" * (3 << 19)  # a 1.5 MiB cell
    (d / "long_line.csv").write_text("\n".join(long_line) + "\n")
    runs.append(d / "long_line.csv")
    runs.append(_csv(d / "coarse.csv", t, fmt="{:.3f}"))  # 1 ms stamps at 2 kHz
    runs.append(_csv(d / "ms_unit.csv", t * 1000, header="time (ms)", fmt="{:.1f}"))
    cfg = write_base_config(d / "c.toml", CSV_CHANNELS)
    outcome = process_here(runs, cfg, d / "out")
    return d / "out", outcome


def test_campaign_of_damaged_and_odd_files_is_processed(campaign):
    out, outcome = campaign
    outcome.processed()
    assert outcome.err == ""


def _hunting_kept(out: Path, run: str) -> None:
    events = [e for e in json_rows(out, run, "events") if e["channel"] == "bf1_lat"]
    assert len(events) == 1, events
    assert HUNT_SPAN_S[0] - 1.0 <= events[0]["t_start_s"] <= HUNT_SPAN_S[0] + 0.5
    assert HUNT_SPAN_S[1] - 0.5 <= events[0]["t_end_s"] <= HUNT_SPAN_S[1] + 1.0


def json_rows(out: Path, run: str, table: str) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(out / run / f"{table}.parquet").to_pylist()


@pytest.mark.parametrize("run", ["tdms_hole", "tdms_hole_tc"])
def test_damaged_tdms_segment_is_a_gap_with_the_data_after_it_at_its_true_times(campaign, run):
    """Timed by waveform properties (the lost samples added back) or by a time channel (its own times)."""
    out, _ = campaign
    for ch in (*FRAMES, "speed"):
        row = quality_issue(out, run, ch, "damaged TDMS segment")
        assert row["gap_count"] == 1
        assert row["gap_total_s"] == pytest.approx(DAMAGED_S[1] - DAMAGED_S[0], abs=0.11)
    row = quality_issue(out, run, "bf1_lat", "damaged TDMS segment")
    # the second after the hole keeps its times: the run still ends at 8 s, not 7 s
    assert row["t_end_s"] == pytest.approx(SECONDS - 1 / RATE_HZ, abs=1e-6)
    assert row["n_samples"] == (SECONDS - 1) * RATE_HZ
    issues = run_manifest(out, run)["issues"]
    assert any("damaged TDMS segment" in i and "bytes" in i for i in issues), issues
    if run == "tdms_hole":  # sized from its neighbour segment: exactly one of the logger's
        assert any("1 s lost on 4 channels" in i for i in issues), issues
    _hunting_kept(out, run)


@pytest.mark.parametrize("run", ["mdf_dz", "mdf_id"])
def test_damaged_mdf4_data_block_is_a_gap_with_the_blocks_after_it_kept(campaign, run):
    out, _ = campaign
    lost_s = 2048 / RATE_HZ  # one 64 KiB block of 32-byte records
    for ch in FRAMES:
        row = quality_issue(out, run, ch, "damaged MDF data block")
        assert row["gap_count"] == 1
        assert row["gap_total_s"] == pytest.approx(lost_s, abs=0.01)
        assert row["n_samples"] == SECONDS * RATE_HZ - 2048
        assert row["t_end_s"] == pytest.approx(SECONDS - 1 / RATE_HZ, abs=1e-6)
    issues = run_manifest(out, run)["issues"]
    assert any("damaged MDF data block" in i and "2048 records lost" in i for i in issues)
    assert not [r for r in quality_rows(out, run) if r["channel"] == "speed"][0]["gap_count"]
    _hunting_kept(out, run)


def test_a_header_over_64_kib_is_read_whole(campaign):
    out, _ = campaign
    rows = {r["channel"]: r for r in quality_rows(out, "wide_header")}
    assert rows["bf1_lat"]["n_samples"] == 400 and rows["speed"]["n_samples"] == 400


def test_a_line_over_1_mib_is_read_and_its_cell_counted(campaign):
    out, _ = campaign
    rows = {r["channel"]: r for r in quality_rows(out, "long_line")}
    assert rows["bf1_lat"]["n_samples"] == 4000
    assert "1 NaN sample" in rows["speed"]["issues"]


def test_coarse_time_column_is_rebuilt_from_the_sample_index(campaign):
    out, _ = campaign
    row = quality_issue(out, "coarse", "bf1_lat", "time resolution 1 ms is coarser")
    assert row["n_samples"] == 4000 and row["rate_hz"] == RATE_HZ and not row["gap_count"]


def test_millisecond_time_column_with_its_unit_in_the_header_is_read(campaign):
    out, _ = campaign
    row = {r["channel"]: r for r in quality_rows(out, "ms_unit")}["bf1_lat"]
    assert row["rate_hz"] == RATE_HZ and row["t_end_s"] == pytest.approx(1.9995, abs=1e-6)


# --- refused: silently wrong before ------------------------------------------------------


def test_one_source_on_two_channels_is_refused_naming_both(tmp_path):
    cfg = write_base_config(
        tmp_path / "c.toml",
        CSV_CHANNELS.replace('source = "bf2_lat"', 'source = "bf1_lat"'),
    )
    run = _csv(tmp_path / "r.csv", np.arange(200) / RATE_HZ)
    line = process_here([run], cfg, tmp_path / "out").refused("bf1_lat", "bf2_lat", "c.toml")
    assert "channels[1].source" in line


@pytest.mark.parametrize("name", ["a\nb", "tab\there", "del\x7f", ".hidden"])
def test_run_name_with_control_characters_or_a_leading_dot_is_refused(tmp_path, name):
    cfg = write_base_config(
        tmp_path / "c.toml", CSV_CHANNELS, f"[run]\nname = {json.dumps(name)}\n"
    )
    run = _csv(tmp_path / "r.csv", np.arange(200) / RATE_HZ)
    process_here([run], cfg, tmp_path / "out").refused("run.name", "c.toml")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("stem", ["a\nb", ".hidden"])
def test_a_file_name_that_cannot_name_a_run_is_refused(tmp_path, stem):
    cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS)
    run = _csv(tmp_path / f"{stem}.csv", np.arange(200) / RATE_HZ)
    line = process_here([run], cfg, tmp_path / "out").refused("run name", "[run] name")
    assert repr(stem) in line
    # the same file is processed under a name of the user's choosing
    named = write_base_config(tmp_path / "n.toml", CSV_CHANNELS, '[run]\nname = "renamed"\n')
    assert process_here([run], named, tmp_path / "out2").rc == 0


# --- messages name run and file ----------------------------------------------------------

#: the base runs' bogie-1 frame channel alone (its MCAP source)
ONE_CHANNEL = "[[channels]]" + BASE_CHANNELS.split("[[channels]]")[1]


def _json_mcap(path: Path, messages: list[dict]) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("batch", "jsonschema", b"{}")
        cid = w.register_channel("/bogie1/frame/accel", "json", sid)
        for i, m in enumerate(messages):
            t = i * 100_000_000
            w.add_message(cid, log_time=t, data=json.dumps(m).encode(), publish_time=t)
        w.finish()
    return path


def _bad_runs(d: Path) -> dict[str, tuple[Path, str]]:
    """Hostile runs of every format, each with a fragment its error line must hold."""
    batch = {"t0_ns": 0, "rate_hz": 2000.0, "y": [0.0] * 200}
    rate0 = _json_mcap(d / "rate0.mcap", [{**batch, "rate_hz": 0}])
    nested = _json_mcap(d / "nested.mcap", [{**batch, "y": [[0.0, 1.0]] * 100}])
    ms = _csv(d / "ms.csv", np.arange(400) * 1.0, header="time", fmt="{:.1f}")
    tdms = write_tdms_run(d / "first_seg.tdms", _groups(2.0), segment_s=1.0)
    _wipe_tdms_segment(tdms, 0)
    cut = write_mdf_run(d / "cut.mf4", _groups(2.0))
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    return {
        "rate0": (rate0, "'rate_hz' = 0"),
        "nested": (nested, "holds a non-number"),
        "ms": (ms, "time_column = 'time_ms'"),
        "tdms": (tdms, "first TDMS segment is damaged"),
        "cut": (cut, "truncated MDF4 file"),
    }


def test_every_refusal_names_its_run_file(tmp_path):
    runs = _bad_runs(tmp_path)
    mcap_cfg = write_base_config(tmp_path / "m.toml", ONE_CHANNEL)
    csv_cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS)
    for key, (path, fragment) in runs.items():
        cfg = mcap_cfg if path.suffix == ".mcap" else csv_cfg
        line = process_here([path], cfg, tmp_path / key).refused(str(path), fragment)
        assert "block size" not in line
    # renamed by [run] name: the line names the run too
    named = write_base_config(tmp_path / "n.toml", ONE_CHANNEL, '[run]\nname = "day7"\n')
    path = runs["rate0"][0]
    process_here([path], named, tmp_path / "named").refused(
        "run 'day7'", str(path), "'rate_hz' = 0"
    )


def test_millisecond_advice_works_when_followed(tmp_path):
    t_ms = np.arange(400) * 0.5
    run = _csv(tmp_path / "time_ms.csv", t_ms, header="time_ms", fmt="{:.1f}")
    cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS, '[input]\ntime_column = "time_ms"\n')
    process_here([run], cfg, tmp_path / "out").processed()


def _small_run(tmp_path: Path) -> tuple[Path, Path]:
    run = _csv(tmp_path / "short.csv", np.arange(2000) / RATE_HZ)
    return run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS)


def test_a_later_stage_error_and_an_internal_error_name_the_run_file(tmp_path, monkeypatch):
    from pipeline.commands import process_run
    from pipeline.errors import InputError

    run, cfg = _small_run(tmp_path)

    def no_overlap(ctx):
        raise InputError("channels ['cb_lat', 'eq'] do not overlap in time")

    monkeypatch.setattr(process_run, "analysis_stage", no_overlap)
    process_here([run], cfg, tmp_path / "a").refused(str(run), "do not overlap in time")

    def crash(ctx):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(process_run, "analysis_stage", crash)
    got = process_here([run], cfg, tmp_path / "b")
    lines = got.err.strip().splitlines()
    assert got.rc == 1 and len(lines) == 1, got.err
    assert lines[0].startswith("railvib: internal error: ") and str(run) in lines[0]
    assert "ZeroDivisionError" in lines[0] and "RAILVIB_DEBUG=1" in lines[0]


def test_a_library_warning_is_a_run_issue_not_stderr(tmp_path, monkeypatch, capfd):
    from pipeline.commands import process_run

    run, cfg = _small_run(tmp_path)
    stage = process_run.analysis_stage

    def noisy(ctx):
        warnings.warn("Mean of empty slice", RuntimeWarning, stacklevel=1)
        return stage(ctx)

    monkeypatch.setattr(process_run, "analysis_stage", noisy)
    process_here([run], cfg, tmp_path / "out").processed()
    assert "Mean of empty slice" not in capfd.readouterr().err
    issues = run_manifest(tmp_path / "out", "short")["issues"]
    assert any("RuntimeWarning: Mean of empty slice" in i for i in issues), issues


def test_stderr_is_silent_with_report_and_recording(tmp_path):
    """Child process (stderr a pipe, not a terminal), report and recording on: no warning noise."""
    run = base_mcap(tmp_path / "quiet.mcap", seconds=2.0)
    cfg = write_base_config(tmp_path / "c.toml")
    got = run_cli("process", run, "--config", cfg, "--out", tmp_path / "out", "--workers", "1")
    got.processed()
    assert got.err == "", got.err
    assert (tmp_path / "out" / "quiet" / "report.html").exists()


# --- run names: any text (hypothesis) ----------------------------------------------------


def test_every_accepted_run_name_is_one_visible_folder_name(tmp_path):
    """Whatever ``[run] name`` holds, an accepted one makes one non-hidden folder of exactly that name."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from pipeline.config import parse_config
    from pipeline.errors import ConfigError

    alphabet = st.characters(codec="utf-8", exclude_categories=("Cs",))

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(st.text(alphabet, min_size=1, max_size=12))
    def check(name: str) -> None:
        try:
            parse_config({"run": {"name": name}})
        except ConfigError as exc:
            assert "run.name" in str(exc) and "\n" not in str(exc)
            return
        folder = tmp_path / name
        assert folder.name == name and folder.parent == tmp_path
        assert not name.startswith(".") and name.strip()
        assert all(ord(c) >= 32 and ord(c) != 127 for c in name), repr(name)

    check()
