"""Field-data faults: gaps, dead channels, clock jumps, wrong rates, mixed time bases, bounds, clipping.

Each case builds the fault from the fuzz kit's seeded base run and asserts the
contract's outcome: a processed run with the fault recorded in
``quality.parquet`` (and the affected analyses skipped with a reason), or exit
2 with one line naming the culprit; never exit 1, never a hang. Cases that
cannot hang run in-process (``pipeline.commands.cli.main``); those that hung
or allocated without bound before the fix run in a child process under the
kit's timeout.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from fuzz_kit import (
    CSV_CHANNELS,
    HUNT_HZ,
    HUNT_SPAN_S,
    RATE_HZ,
    base_signals,
    process,
    quality_issue,
    quality_rows,
    write_base_config,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.commands.cli import main
from pipeline.io.csv.writer import CsvFile, write_csv_run
from pipeline.wide.grid import CLOCK_JUMP_FORWARD_S, CLOCK_JUMP_GAP_S, Regridder

SAMPLE = Path(__file__).resolve().parents[2] / "data" / "sample"
QUIET = ("-q", "--no-report", "--no-rerun", "--workers", "1")


def in_process(runs: Path | list[Path], cfg: Path, out: Path, capsys) -> tuple[int, str]:
    """``railvib process`` in this process: ``(exit code, stderr)``; exit 1 fails the test."""
    runs = [runs] if isinstance(runs, Path) else runs
    rc = main(["process", *map(str, runs), "--config", str(cfg), "--out", str(out), *QUIET])
    err = capsys.readouterr().err
    assert rc != 1, f"internal error (exit 1):\n{err}"
    assert "Traceback" not in err, err
    return rc, err


def csv_run(path: Path, s: dict[str, np.ndarray], t=None, t_speed=None, **cols) -> Path:
    """The base CSV run from signals ``s`` with the 2 kHz times ``t`` and columns ``cols`` replaced."""
    fast = {"bf1_lat": s["bf1"], "bf2_lat": s["bf2"], "cb_lat": s["cb"], **cols}
    files = [
        CsvFile("accel_2000hz", s["t"] if t is None else t, fast),
        CsvFile("speed_10hz", s["t_speed"] if t_speed is None else t_speed, {"speed": s["speed"]}),
    ]
    return write_csv_run(path, files)


def events(out: Path, run: str) -> list[dict]:
    return pq.read_table(out / run / "events.parquet").to_pylist()


def bf1_event(out: Path, run: str) -> dict:
    """The bogie-1 hunting event, asserted to lie on the base run's burst."""
    ev = [e for e in events(out, run) if e["channel"] == "bf1_lat"]
    assert ev, events(out, run)
    assert HUNT_SPAN_S[0] - 1.0 <= ev[0]["t_start_s"] <= HUNT_SPAN_S[1], ev[0]
    return ev[0]


# --- gaps and disorder ---------------------------------------------------------------------


def test_one_valid_sample_between_two_nans_is_processed(tmp_path, capsys):
    s = base_signals()
    x = s["bf1"].copy()
    x[[1000, 1002]] = np.nan  # two empty cells one row apart: one finite sample between
    run = csv_run(tmp_path / "lone", s, bf1_lat=x)
    rc, err = in_process(
        run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS), tmp_path / "o", capsys
    )
    assert rc == 0, err
    assert quality_issue(tmp_path / "o", "lone", "bf1_lat", "2 NaN sample(s)")["nan_count"] == 2
    assert abs(bf1_event(tmp_path / "o", "lone")["frequency_hz"] - HUNT_HZ) < 0.2


def test_two_percent_of_rows_swapped_are_put_back_in_order(tmp_path, capsys):
    s = base_signals()
    t = s["t"].copy()
    rng = np.random.default_rng(7)
    i = rng.choice(np.arange(0, t.size - 1, 2), int(0.02 * t.size), replace=False)
    t[i], t[i + 1] = t[i + 1].copy(), t[i].copy()
    # the values travel with their rows: the swapped file is the same signal
    idx = np.rint(t * RATE_HZ).astype(int)
    cols = {k: s[k][idx] for k in ("bf1", "bf2", "cb")}
    run = csv_run(tmp_path / "swap", {**s, **cols}, t=t)
    rc, err = in_process(
        run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS), tmp_path / "o", capsys
    )
    assert rc == 0, err
    row = quality_issue(tmp_path / "o", "swap", "bf1_lat", "put back in order")
    assert row["n_samples"] == t.size and row["gap_count"] == 0  # nothing dropped
    assert abs(bf1_event(tmp_path / "o", "swap")["frequency_hz"] - HUNT_HZ) < 0.2


def test_dropouts_and_a_dead_channel_are_recorded(tmp_path, capsys):
    s = base_signals()
    drop = (s["t"] % 1.0) < 0.025  # 25 ms every second
    cb = np.where(drop, np.nan, s["cb"])
    run = csv_run(tmp_path / "drop", s, bf2_lat=np.full(s["t"].size, np.nan), cb_lat=cb)
    rc, err = in_process(
        run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS), tmp_path / "o", capsys
    )
    assert rc == 0, err
    dead = quality_issue(tmp_path / "o", "drop", "bf2_lat", "no usable segment")
    assert dead["nan_count"] == s["t"].size
    assert quality_issue(tmp_path / "o", "drop", "cb_lat", "NaN")["nan_count"] == drop.sum()
    problems = json.loads((tmp_path / "o" / "drop" / "run.json").read_text())["problems"]
    assert any("bf2_lat" in p and "no usable segment" in p for p in problems), problems
    assert abs(bf1_event(tmp_path / "o", "drop")["frequency_hz"] - HUNT_HZ) < 0.2


def _sample_case(tmp_path: Path, mutate) -> Path:
    """The sample CSV run ``hd250_day2`` (with [vehicle] and equipment) with its 2 kHz file mutated."""
    import pandas as pd

    run = tmp_path / "day2"
    shutil.copytree(SAMPLE / "hd250_day2", run)
    f = run / "channels_2000hz.csv"
    mutate(pd.read_csv(f)).to_csv(f, index=False, na_rep="")
    return run


def test_dead_equipment_and_gappy_car_body_skip_the_fits_with_reasons(tmp_path, capsys):
    def mutate(df):
        df["eq_conv_lat"] = np.nan
        df.loc[(df["time_s"] % 1.0) < 0.025, ["cb_conv_vert", "eq_conv_vert"]] = np.nan
        return df

    run = _sample_case(tmp_path, mutate)
    rc, err = in_process(run, SAMPLE / "campaign.toml", tmp_path / "o", capsys)
    assert rc == 0, err
    quality_issue(tmp_path / "o", "day2", "eq_conv_lat", "no usable segment")
    fit = json.loads((tmp_path / "o" / "day2" / "fit.json").read_text())
    lateral = fit["model_vs_measurement"]["lateral"]
    assert "gap-free Welch segment" in lateral["skipped"], lateral
    eq = {e["direction"]: e for e in fit["equipment"]}
    # no usable data: nothing identified, said by status, never a made-up number
    assert eq["lateral"]["suspension_frequency_hz"] is None, eq["lateral"]


# --- clock jumps ---------------------------------------------------------------------------


def _jumped(s: dict[str, np.ndarray], jump_s: float, at_s: float = 5.0, base_s: float = 0.0):
    t = s["t"] + base_s
    ts = s["t_speed"] + base_s
    return np.where(s["t"] >= at_s, t + jump_s, t), np.where(s["t_speed"] >= at_s, ts + jump_s, ts)


def _assert_closed_up(out: Path, run: str, fragment: str) -> None:
    for ch in ("bf1_lat", "cb_lat", "speed"):
        row = quality_issue(out, run, ch, fragment)
        assert row["gap_count"] == 1, row
        # closed up to CLOCK_JUMP_GAP_S (whole seconds, so under one more second)
        assert CLOCK_JUMP_GAP_S - 0.1 <= row["gap_total_s"] < CLOCK_JUMP_GAP_S + 1.0, row
        assert row["t_end_s"] < 10.0 + CLOCK_JUMP_GAP_S + 1.0, row
    fast = [r for r in quality_rows(out, run) if r["channel"] == "bf1_lat"][0]
    slow = [r for r in quality_rows(out, run) if r["channel"] == "speed"][0]
    # one clock: the speed channel is shifted with the accelerations (within its 0.1 s interval)
    assert abs(fast["t_end_s"] - slow["t_end_s"]) < 0.1 + 1e-6


def test_clock_jump_of_an_hour_is_closed_up(tmp_path, capsys):
    s = base_signals()
    t, ts = _jumped(s, 3600.0)
    run = csv_run(tmp_path / "hour", s, t=t, t_speed=ts)
    rc, err = in_process(
        run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS), tmp_path / "o", capsys
    )
    assert rc == 0, err
    _assert_closed_up(tmp_path / "o", "hour", "clock jump of +3600")
    bf1_event(tmp_path / "o", "hour")


def test_day_jump_and_1970_reset_are_bounded_and_mixed_time_bases_refused(tmp_path):
    # one child process for three runs: before the fix these allocated 14 GB, 62 TiB, and hung
    s = base_signals()
    runs = []
    for name, jump_s, base_s in (("day", 86400.0, 0.0), ("reset", -1.6e9, 1.6e9)):
        t, ts = _jumped(s, jump_s, base_s=base_s)
        runs.append(csv_run(tmp_path / name, s, t=t, t_speed=ts))
    cols = {"bf1_lat": s["bf1"], "bf2_lat": s["bf2"], "cb_lat": s["cb"]}
    fast = CsvFile("accel_2000hz", s["t"], cols)
    slow = CsvFile("speed_10hz", s["t_speed"] * 1e9 + 1.7e18, {"speed": s["speed"]})
    runs.append(write_csv_run(tmp_path / "mixed", [fast, slow], time_column="time"))
    cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS)
    outcome = process(runs, cfg, tmp_path / "o", "--workers", "1")
    # the mixed run is refused naming both files; the other two are processed
    outcome.refused("mixed", "accel_2000hz.csv", "speed_10hz.csv", "time base")
    _assert_closed_up(tmp_path / "o", "day", "clock jump of +86400")
    _assert_closed_up(tmp_path / "o", "reset", "clock jump of -1.6e+09")
    assert not (tmp_path / "o" / "mixed").exists()


# --- stated rates --------------------------------------------------------------------------


def _mcap_batches(
    path: Path, x: np.ndarray, stated_hz: float, spacing_s: float, n: int, jump_ns: int = 0
) -> Path:
    """JSON MCAP: ``/bogie1/frame/accel:y`` in batches of ``n`` samples every ``spacing_s``,
    each saying ``rate_hz = stated_hz``; the other base topics at 2 kHz, 0.1 s batches."""
    from mcap.writer import Writer

    s = base_signals()
    schema = json.dumps({"type": "object"}).encode()
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("railvib.AccelBatch", "jsonschema", schema)
        topics = {"/bogie1/frame/accel": (x, stated_hz, spacing_s, n)}
        topics["/bogie2/frame/accel"] = (s["bf2"], RATE_HZ, 0.1, 200)
        topics["/carbody/floor/accel"] = (s["cb"], RATE_HZ, 0.1, 200)
        recs = []
        for topic, (v, rate, spacing, size) in topics.items():
            cid = w.register_channel(topic, "json", sid)
            for k, i0 in enumerate(range(0, v.size, size)):
                t0 = int(round(k * spacing * 1e9))
                t0 += jump_ns if t0 >= 5 * 10**9 else 0  # the clock synced at 5 s
                msg = {"t0_ns": t0, "rate_hz": rate, "y": v[i0 : i0 + size].tolist()}
                recs.append((t0, cid, json.dumps(msg).encode()))
        spid = w.register_schema("railvib.Scalar", "jsonschema", schema)
        cid = w.register_channel("/vehicle/speed", "json", spid)
        for t, v in zip(s["t_speed"], s["speed"], strict=True):
            t_ns = int(round(t * 1e9))
            t_ns += jump_ns if t_ns >= 5 * 10**9 else 0
            msg = {
                "header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}},
                "speed_kmh": v,
            }
            recs.append((t_ns, cid, json.dumps(msg).encode()))
        for seq, (t, cid, data) in enumerate(sorted(recs, key=lambda r: (r[0], r[1]))):
            w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=seq)
        w.finish()
    return path


def test_stated_rate_below_the_batches_rate_is_retimed(tmp_path, capsys):
    s = base_signals()
    run = _mcap_batches(tmp_path / "slow.mcap", s["bf1"], 1000.0, 0.1, 200)  # 200 samples / 0.1 s
    rc, err = in_process(run, write_base_config(tmp_path / "c.toml"), tmp_path / "o", capsys)
    assert rc == 0, err
    row = quality_issue(tmp_path / "o", "slow", "bf1_lat", "stated rate_hz 1000 disagrees")
    assert row["rate_hz"] == pytest.approx(RATE_HZ) and row["gap_count"] == 0
    assert abs(bf1_event(tmp_path / "o", "slow")["frequency_hz"] - HUNT_HZ) < 0.2  # not 3.5 Hz


def test_batches_shorter_than_stated_are_gaps_and_said(tmp_path, capsys):
    s = base_signals()
    run = _mcap_batches(tmp_path / "short.mcap", s["bf1"][:15000], RATE_HZ, 0.1, 150)
    rc, err = in_process(run, write_base_config(tmp_path / "c.toml"), tmp_path / "o", capsys)
    assert rc == 0, err
    row = quality_issue(tmp_path / "o", "short", "bf1_lat", "fewer samples than their stated")
    assert row["gap_count"] == 99 and row["gap_total_s"] == pytest.approx(99 * 0.025, rel=1e-3)


def test_mcap_logger_clock_from_1970_synced_to_gps_is_closed_up(tmp_path, capsys):
    # the logger boots at 1970 and its clock is set to 2023 at 5 s: a 53-year forward jump
    s = base_signals()
    jump = 1_700_000_000 * 10**9
    run = _mcap_batches(tmp_path / "boot.mcap", s["bf1"], RATE_HZ, 0.1, 200, jump_ns=jump)
    rc, err = in_process(run, write_base_config(tmp_path / "c.toml"), tmp_path / "o", capsys)
    assert rc == 0, err
    _assert_closed_up(tmp_path / "o", "boot", "clock jump of +1.7e+09")
    assert abs(bf1_event(tmp_path / "o", "boot")["frequency_hz"] - HUNT_HZ) < 0.2


# --- config bounds -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("analysis.bin_width_hz", 1e-6),
        ("analysis.wide_bin_width_hz", 1e-6),
        ("analysis.comfort_block_s", 1e-6),
        ("analysis.sperling_window_s", 1e-6),
        ("equipment[0].mass_kg", 1e20),
        ("vehicle.carbody_mass_kg", 1e300),
    ],
)
def test_config_values_that_size_arrays_are_bounded(tmp_path, capsys, key, value):
    text = (SAMPLE / "campaign.toml").read_text()
    if key.startswith("analysis."):
        text = f"[analysis]\n{key.split('.')[1]} = {value!r}\n\n" + text
    else:
        name = key.split(".")[1]
        text = text.replace(f"\n{name} = ", f"\n{name} = {value!r}\n#", 1)
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    rc, err = in_process(SAMPLE / "hd250_day2", cfg, tmp_path / "o", capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and key in lines[0] and "c.toml" in lines[0], err
    assert not (tmp_path / "o" / "hd250_day2").exists()


# --- 512 Hz beside 2 kHz; clipping ---------------------------------------------------------

EQUIPMENT = """
[[equipment]]
name = "converter"
mass_kg = 3155.0
position_m = 12.0
length_m = 3.0
mount_count = 14
mount_stiffness_n_per_mm = 412.0

[[channels]]
name = "eq_lat"
source = "eq_lat"
role = "equipment"
direction = "lateral"
unit = "g"
equipment = "converter"
range = 2.0
"""


@pytest.mark.parametrize("cb_range", [2.0, 0.01])
def test_512_hz_equipment_is_resampled_and_coupled(tmp_path, capsys, cb_range):
    # car body: 0.1 g at 7 Hz (2 kHz); equipment: twice that, lagging 30 deg, logged at 512 Hz
    s = base_signals()
    rng = np.random.default_rng(3)
    cb = 0.1 * np.sin(2 * np.pi * HUNT_HZ * s["t"]) + 0.002 * rng.standard_normal(s["t"].size)
    t512 = np.arange(10 * 512) / 512
    eq = 0.2 * np.sin(2 * np.pi * HUNT_HZ * t512 - math.radians(30.0))
    eq = eq + 0.002 * rng.standard_normal(t512.size)
    run = csv_run(tmp_path / "mixed", {**s, "cb": cb})
    write_csv_run(run, [CsvFile("eq_512hz", t512, {"eq_lat": eq})])
    channels = CSV_CHANNELS.replace(
        "position_m = 12.0\n", 'position_m = 12.0\nat_equipment = "converter"\n'
    ).replace("range = 2.0", f"range = {cb_range}", 1)
    cfg = write_base_config(tmp_path / "c.toml", channels + EQUIPMENT)
    rc, err = in_process(run, cfg, tmp_path / "o", capsys)
    assert rc == 0, err
    quality_issue(tmp_path / "o", "mixed", "eq_lat", "resampled 512 Hz -> 500 Hz (polyphase)")
    rows = pq.read_table(tmp_path / "o" / "mixed" / "coupling.parquet").to_pylist()
    hunt = [r for r in rows if r["label"] == "hunting"]
    assert hunt, rows
    assert hunt[0]["ratio"] == pytest.approx(2.0, abs=0.1)
    assert hunt[0]["phase_deg"] == pytest.approx(-30.0, abs=3.0)
    if cb_range < 0.1:  # the car body clipped throughout: every coupling row says so
        assert all("cb_lat" in (r["unreliable"] or "") for r in rows), rows
    else:
        assert all(r["unreliable"] is None for r in rows), rows


def test_clipped_channel_marks_its_events_unreliable(tmp_path, capsys):
    s = base_signals()
    run = csv_run(tmp_path / "clip", s)
    cfg = write_base_config(
        tmp_path / "c.toml", CSV_CHANNELS.replace("range = 10.0", "range = 0.05", 1)
    )
    rc, err = in_process(run, cfg, tmp_path / "o", capsys)
    assert rc == 0, err
    ev = bf1_event(tmp_path / "o", "clip")
    assert "clipped at full scale" in ev["unreliable"] and "bf1_lat" in ev["unreliable"]


# --- hypothesis: timestamps and CSV cells --------------------------------------------------


@st.composite
def stamps(draw) -> np.ndarray:
    """Times at 1 kHz with jumps (up to decades, both ways), repeats and reversals, ns."""
    n = draw(st.integers(2, 400))
    t = np.arange(n, dtype=np.int64) * 1_000_000
    for _ in range(draw(st.integers(0, 6))):
        i = draw(st.integers(1, n - 1))
        kind = draw(st.sampled_from(["jump", "repeat", "reverse"]))
        if kind == "jump":
            t[i:] += draw(st.integers(-(2**60), 2**60))
        elif kind == "repeat":
            t[i] = t[i - 1]
        else:
            t[i - 1], t[i] = t[i], t[i - 1]
    return t


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(t=stamps(), n_blocks=st.integers(1, 3))
def test_regridder_output_is_bounded_by_the_samples_not_the_stamps(t, n_blocks):
    grid = Regridder("x")
    parts = np.array_split(np.arange(t.size), n_blocks)
    out = [grid.push(t[p], np.ones(p.size)) for p in parts] + [grid.finish()]
    n_out = sum(o.size for o in out)
    assert n_out == grid.n_emitted
    # each step between received samples adds at most one clock-jump bound of grid
    bound = t.size + (t.size - 1) * (CLOCK_JUMP_FORWARD_S * (grid.rate_hz or 1.0) + 1)
    assert n_out <= bound


CELLS = st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e400", "abc", "0"])


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    cells=st.lists(
        st.tuples(st.integers(1, 1999), st.integers(1, 4), CELLS), min_size=1, max_size=6
    )
)
def test_csv_cells_never_give_an_internal_error(tmp_path_factory, capsys, cells):
    d = tmp_path_factory.mktemp("cells")
    s = base_signals(seconds=2.0)
    rows = [["time_s", "bf1_lat", "bf2_lat", "cb_lat", "speed"]]
    for i in range(s["t"].size):
        rows.append(
            [repr(s["t"][i]), repr(s["bf1"][i]), repr(s["bf2"][i]), repr(s["cb"][i]), "250"]
        )
    for row, col, cell in cells:
        rows[row][col] = cell
    (d / "run").mkdir()
    (d / "run" / "all.csv").write_text("\n".join(",".join(r) for r in rows) + "\n")
    rc, err = in_process(d / "run", write_base_config(d / "c.toml", CSV_CHANNELS), d / "o", capsys)
    lines = err.strip().splitlines()
    if rc == 2:
        assert len(lines) == 1 and "all.csv" in lines[0], err
    else:
        assert rc == 0, err
