"""Fuzz findings of issue 28 that exited 1, hung or were silently wrong, each one case.

A named pipe as RUN (``inspect`` and ``process`` blocked for ever); tiny or huge
vehicle numbers (``OverflowError``, a ``ValueError`` from the fit, NaN cells in
``model frf``, 1.8e10 Hz from ``mount_count = 1e20``); a fit without enough
gap-free segments; flipped bits in a TDMS lead-in; cells of 1e300; a 2 MiB
cell; ``init`` of mixed formats; a numpy warning on stderr; MATLAB int16
counts with a scale variable. The contract: exit 0 with the fault recorded,
or exit 2 with one line naming it; never exit 1, a hang, or a silent wrong value.
"""

from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
import pytest
from fuzz_kit import (
    CSV_CHANNELS,
    RATE_HZ,
    base_csv_dir,
    base_mcap,
    base_signals,
    process,
    run_cli,
    write_base_config,
)
from railvib_testkit import DIAMOND, config_toml

from model.dva import den_hartog
from model.identify.estimate import SegmentError, reference_frf, welch_frf
from model.seed import example_converter, seed_vehicle
from pipeline.commands.cli import main
from pipeline.commands.model import frf_table
from pipeline.config import load_config
from pipeline.errors import InputError
from pipeline.io.mat.writer import write_hdf5_mat
from pipeline.io.mdf.writer import write_mdf_run
from pipeline.io.registry import open_run
from pipeline.io.series import SeriesGroup
from pipeline.io.tdms.segments import walk_segments
from pipeline.io.tdms.writer import write_tdms_run


@pytest.mark.parametrize("where", ["run", "csv_in_folder"])
@pytest.mark.parametrize("command", ["process", "inspect"])
def test_a_named_pipe_is_refused_not_read_for_ever(tmp_path, where, command):
    if where == "run":
        run = tmp_path / "pipe.csv"
        os.mkfifo(run)
        culprit = "pipe.csv"
    else:
        run = base_csv_dir(tmp_path / "folder", seconds=1.0)
        os.mkfifo(run / "z_pipe.csv")
        culprit = "z_pipe.csv"
    if command == "process":
        cfg = write_base_config(tmp_path / "c.toml", CSV_CHANNELS)
        outcome = process(run, cfg, tmp_path / "out", timeout_s=60)
    else:
        outcome = run_cli("inspect", run, timeout_s=60)
    line = outcome.refused(culprit)
    assert "not a regular file" in line, line


def test_a_named_pipe_among_mcap_runs_is_refused_by_a_pool_too(tmp_path):
    """With two workers the parent reads each MCAP run's summary for its preload: a named
    pipe named ``*.mcap`` was opened there and the call blocked for ever."""
    good = base_mcap(tmp_path / "a.mcap", seconds=1.0)
    pipe = tmp_path / "pipe.mcap"
    os.mkfifo(pipe)
    cfg = write_base_config(tmp_path / "c.toml")
    outcome = process([good, pipe], cfg, tmp_path / "out", "--workers", "2", timeout_s=60)
    line = outcome.refused("pipe.mcap")
    assert "not a regular file" in line, line


# --- numbers: tiny, huge and past int64 ----------------------------------------------------

VEHICLE = config_toml(seed_vehicle(modes=(DIAMOND,)))
EQUIPMENT = config_toml(equipment=(example_converter(excitation="electromagnetic"),))


@pytest.mark.parametrize(
    ("key", "old", "new"),
    [
        ("carbody_mass_kg", "28800.0", "1e-300"),
        ("secondary_lateral_damping_ns_per_m", "40000.0", "1e300"),
        ("mount_stiffness_n_per_mm", None, "5e-324"),
        ("mount_count", None, "100000000000000000000"),  # 1e20, past int64
    ],
)
@pytest.mark.parametrize("command", ["design", "frf"])
def test_a_tiny_or_huge_vehicle_number_is_refused_naming_its_key(
    tmp_path, capsys, key, old, new, command
):
    text = VEHICLE + EQUIPMENT
    if old is None:  # an equipment key: set it after the table's header
        text = text.replace("[[equipment]]\n", f"[[equipment]]\n{key} = {new}\n", 1)
        text = "\n".join(
            ln for ln in text.splitlines() if not ln.startswith(f"{key} = ") or new in ln
        )
    else:
        assert f"{key} = {old}" in text
        text = text.replace(f"{key} = {old}", f"{key} = {new}")
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    argv = ["design", "--config", str(cfg), "--json"]
    if command == "frf":
        argv = ["model", "frf", "--config", str(cfg), "--direction", "lateral"]
        argv += ["--excitation", "bogie1", "--freq", "0:20:0.5", "--out", str(tmp_path / "f.csv")]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    line = one_line_of(err)
    assert key in line and "c.toml" in line, line
    assert not (tmp_path / "f.csv").exists()


def one_line_of(err: str) -> str:
    """The one ``railvib: error:`` line of ``err`` (asserted one line, no traceback)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("railvib: error: "), err
    return lines[0]


@pytest.mark.parametrize("mu", [1e-300, 1e-12, 0.05, 1e120, 1e300])
def test_den_hartog_of_any_finite_mass_ratio_is_its_closed_form_without_overflow(mu):
    f, zeta = den_hartog(mu)
    # f = 1/(1+mu), zeta = sqrt(3 mu / (8 (1+mu)^3)), evaluated in logs (no overflow possible)
    log_zeta = 0.5 * (math.log(3.0) + math.log(mu) - math.log(8.0) - 3.0 * math.log1p(mu))
    assert f == pytest.approx(1.0 / (1.0 + mu), rel=1e-12)
    assert math.log(zeta) == pytest.approx(log_zeta, abs=1e-9)
    if mu == 0.05:  # Den Hartog's table value
        assert (f, zeta) == pytest.approx((0.95238, 0.12727), abs=1e-5)


def test_a_model_whose_response_is_not_finite_is_refused_not_written_as_nan_cells(tmp_path):
    """Past the config's bounds (a Config built in code): ``model frf`` raises, no NaN CSV."""
    import msgspec

    cfg_path = tmp_path / "c.toml"
    cfg_path.write_text(VEHICLE + EQUIPMENT)
    cfg = load_config(cfg_path)
    vehicle = msgspec.structs.replace(cfg.vehicle, secondary_lateral_damping_ns_per_m=1e300)
    bad = msgspec.structs.replace(cfg, vehicle=vehicle)
    freqs = np.arange(0.0, 20.5, 0.5)
    good = frf_table(cfg, "lateral", "bogie1", freqs)
    assert all(np.isfinite(v).all() for v in good.values())
    with pytest.raises(InputError, match=r"c\.toml: the model's lateral response is not finite"):
        frf_table(bad, "lateral", "bogie1", freqs, str(cfg_path))


# --- the fit: few gap-free segments, samples of 1e300 --------------------------------------


def test_too_few_gap_free_segments_for_the_reference_estimate_skip_the_fit():
    """Two gap-free 100-sample segments (50 % overlap in 150 samples) for one reference: a
    SegmentError (the fit is skipped with its reason), not a ValueError (exit 1)."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal((3, 400))
    x[:, 150:] = np.nan
    with pytest.raises(SegmentError, match="only 2 gap-free Welch segments of 100 samples"):
        reference_frf([x[0]], x[1], x[2], 100.0, 1.0, (1.0, 40.0))


def test_a_sample_of_1e300_costs_its_own_segments_not_the_estimate():
    """y = 2 x + noise with one sample of 1e300 in x: H1 still 2 in every bin (old: SVD did not
    converge / NaN), from every segment but the two that hold the bad sample."""
    rng = np.random.default_rng(4)
    x = rng.standard_normal(20_000)
    y = 2.0 * x + 0.01 * rng.standard_normal(x.size)
    x[10_025] = 1e300
    est = welch_frf([x], y, 100.0, 1.0, (1.0, 40.0))
    clean = welch_frf([x[:10_000]], y[:10_000], 100.0, 1.0, (1.0, 40.0))
    assert np.isfinite(est.h).all()
    assert np.abs(est.h[:, 0] - 2.0).max() < 0.01
    # 399 segments of 100 samples at 50 % overlap; the bad sample lies in two of them
    assert est.n_segments == 399 - 2 and clean.n_segments == 199


# --- TDMS: a flipped bit in a next-segment offset -----------------------------------------


TDMS_CHANNELS = """
[[channels]]
name = "bf1_lat"
source = "accel/bf1_lat"
role = "bogie_frame"
direction = "lateral"
unit = "g"
bogie = 1

[[channels]]
name = "speed"
source = "vehicle/speed"
role = "speed"
unit = "km/h"
"""


def _tdms_counts(path, cfg) -> tuple[dict[str, int], list[str]]:
    """Samples per channel read from ``path``, and the run's issues."""
    source = open_run(path, cfg)
    counts: dict[str, int] = {}
    for b in source.blocks():
        counts[b.channel] = counts.get(b.channel, 0) + b.values.size
    return counts, source.notes.issues


def _clean_tdms(tmp_path):
    """A 4 s TDMS run in 1 s segments (2 kHz bf1_lat, 10 Hz speed), its config, and the byte
    offset of segment 1's lead-in."""
    groups = [
        SeriesGroup(
            "accel", RATE_HZ, {"bf1_lat": np.sin(np.arange(8000) / 50.0)}, {"bf1_lat": "g"}
        ),
        SeriesGroup("vehicle", 10.0, {"speed": np.full(40, 250.0)}, {"speed": "km/h"}),
    ]
    clean = write_tdms_run(tmp_path / "clean.tdms", groups, segment_s=1.0)
    cfg = load_config(write_base_config(tmp_path / "c.toml", TDMS_CHANNELS))
    return clean, cfg, walk_segments(clean).segments[1][0]


def test_a_flipped_next_segment_offset_loses_that_segment_not_the_alignment(tmp_path):
    """Segment 1's next-segment offset with one more bit set (64 bytes to 64 KiB more than it
    holds): the segment is skipped as damaged, exactly as if its lead-in were wiped (the salvage
    of a bad sector), never read on into the next segment's bytes as samples (before: 7 samples
    too many for 64 bytes more). A bit cleared instead (a segment claiming less than it holds) still
    loses only the bytes it no longer claims, recorded as a damaged segment."""
    clean, cfg, a = _clean_tdms(tmp_path)
    data = bytearray(clean.read_bytes())
    data[a : a + 28] = bytes(28)
    wiped = tmp_path / "wiped.tdms"
    wiped.write_bytes(bytes(data))
    full, _ = _tdms_counts(clean, cfg)
    want, _ = _tdms_counts(wiped, cfg)
    assert want != full
    (offset,) = struct.unpack("<Q", clean.read_bytes()[a + 12 : a + 20])
    grown = [k for k in range(6, 17) if not offset >> k & 1]
    assert len(grown) >= 4, offset
    for k in grown:
        data = bytearray(clean.read_bytes())
        data[a + 12 : a + 20] = struct.pack("<Q", offset | 1 << k)
        flipped = tmp_path / f"flipped_{k}.tdms"
        flipped.write_bytes(bytes(data))
        got, issues = _tdms_counts(flipped, cfg)
        assert got == want, (k, got, want, full)
        assert any("damaged TDMS segment" in i for i in issues), issues


# --- messages: a 2 MiB cell ------------------------------------------------------------------


@pytest.mark.parametrize("command", ["process", "inspect"])
def test_a_2_mib_text_cell_is_named_in_a_short_line(tmp_path, command):
    s = base_signals(seconds=1.0)
    rows = ["time_s,bf1_lat,bf2_lat,cb_lat,speed"]
    rows += [
        f"{float(s['t'][i])!r},{float(s['bf1'][i])!r},{float(s['bf2'][i])!r},{float(s['cb'][i])!r},250"
        for i in range(s["t"].size)
    ]
    cells = rows[100].split(",")
    cells[2] = "x" * (2 << 20)
    rows[100] = ",".join(cells)
    run = tmp_path / "r.csv"
    run.write_text("\n".join(rows) + "\n")
    if command == "process":
        outcome = process(run, write_base_config(tmp_path / "c.toml", CSV_CHANNELS), tmp_path / "o")
    else:
        outcome = run_cli("inspect", run)
    line = outcome.refused("r.csv", "line 101", "bf2_lat")  # the file, the line, the column
    assert len(line) < 400, len(line)
    assert "x" * 20 in line and "x" * 61 not in line, line  # the value shown, cut short


# --- inspect: cells near the float64 limit ---------------------------------------------------


def test_inspect_of_cells_near_the_float64_limit_prints_no_numpy_warning(tmp_path):
    t = np.arange(4000) / RATE_HZ
    a = np.sin(t)
    a[100], a[200] = 1e300, -1e308
    lines = [f"{float(t[i])!r},{float(a[i])!r},1e308" for i in range(t.size)]
    run = tmp_path / "big.csv"
    run.write_text("time_s,a,b\n" + "\n".join(lines) + "\n")
    outcome = run_cli("inspect", "--json", run)
    outcome.processed()
    assert outcome.err == "", outcome.err  # was "RuntimeWarning: overflow encountered in dot"
    src = {s["source"]: s for s in json.loads(outcome.out)["sources"]}
    assert (src["a"]["min"], src["a"]["max"]) == (-1e308, 1e300)
    # the mean of the samples as they are: (1e300 - 1e308 + sum of the rest) / 4000
    assert src["a"]["mean"] == pytest.approx((1e300 - 1e308) / 4000, rel=1e-6)
    assert src["b"]["mean"] == 1e308 and src["b"]["std"] == 0.0


# --- init of mixed formats ---------------------------------------------------------------------


@pytest.mark.parametrize("other", ["tdms", "mf4"])
def test_init_of_mixed_formats_drafts_the_first_format_and_names_the_others(tmp_path, other):
    """``init a.mcap c.tdms`` (or ``d.mf4``) exited 2 ("no source recognisable") although each file
    drafts on its own: a channel has one source, so the MCAP channels are drafted active, the
    other file's commented out, and a warning says how to draft it."""
    s = base_signals(seconds=4.0)
    mcap = base_mcap(tmp_path / "a.mcap", seconds=4.0)
    groups = [
        SeriesGroup(
            "accel",
            RATE_HZ,
            {"bf1_lat": s["bf1"], "bf2_lat": s["bf2"]},
            {"bf1_lat": "g", "bf2_lat": "g"},
        ),
        SeriesGroup("vehicle", 10.0, {"speed": s["speed"]}, {"speed": "km/h"}),
    ]
    if other == "tdms":
        lab = write_tdms_run(tmp_path / "c.tdms", groups)
    else:
        lab = write_mdf_run(tmp_path / "d.mf4", groups)
    alone = run_cli("init", lab, "--out", tmp_path / "alone.toml")
    alone.processed()
    both = run_cli("init", mcap, lab, "--out", tmp_path / "both.toml")
    both.processed()
    assert f"railvib: warning: {lab}" in both.err and f"railvib init {lab}" in both.err, both.err
    cfg = load_config(tmp_path / "both.toml")
    sources = {c.name: c.source for c in cfg.channels}
    assert sources and all(":" in src for src in sources.values()), sources  # MCAP TOPIC:FIELD
    assert {"bogie_frame", "speed"} <= {c.role for c in cfg.channels}
    process(mcap, tmp_path / "both.toml", tmp_path / "out").processed()
    process(lab, tmp_path / "alone.toml", tmp_path / "out2").processed()


# --- MATLAB int16 counts with a scale variable ---------------------------------------------------

MAT_CHANNEL = """
[[channels]]
name = "ab1_lat"
source = "{source}"
role = "axle_box"
direction = "lateral"
unit = "g"
bogie = 1
time_source = "t"
"""


def _mat_values(path, source: str) -> tuple[np.ndarray, list[str]]:
    """The channel's samples (m/s^2) read from ``path`` and its quality issues."""
    cfg = load_config(
        write_base_config(path.with_suffix(".toml"), MAT_CHANNEL.format(source=source))
    )
    run = open_run(path, cfg)
    values = np.concatenate([b.values for b in run.blocks()])
    return values, run.notes.channel_issues.get("ab1_lat", [])


@pytest.mark.parametrize("layout", ["v5 top level", "v7.3 struct"])
def test_matlab_int16_counts_are_scaled_by_the_files_scale_variable(tmp_path, layout):
    """int16 counts with ``ab1_lat_scale`` (g per count) beside them: counts x scale x g0, not the
    counts read as g (before: only 97 % clipping hinted at the fault)."""
    import scipy.io

    rng = np.random.default_rng(5)
    t = np.arange(4000) / RATE_HZ
    g = 2.0 * np.sin(2 * np.pi * 7.0 * t) + 0.1 * rng.standard_normal(t.size)  # in g
    scale = 16.0 / 32768  # a +-16 g converter
    counts = np.round(g / scale).astype(np.int16)
    path = tmp_path / "r.mat"
    if layout == "v5 top level":
        scipy.io.savemat(
            path, {"ab1_lat": counts, "ab1_lat_scale": scale, "t": t}, oned_as="column"
        )
        source = "ab1_lat"
    else:
        write_hdf5_mat(path, {"meas": {"t": t, "ab1_lat_scale": np.array([scale])}}, "column")
        import h5py

        with h5py.File(path, "r+") as f:
            ds = f["meas"].create_dataset("ab1_lat", data=counts.reshape(1, -1))
            ds.attrs["MATLAB_class"] = np.bytes_("int16")
        source = "meas.ab1_lat"
    values, issues = _mat_values(path, source)
    g0 = 9.80665
    np.testing.assert_allclose(values, counts.astype(np.float64) * scale * g0, rtol=1e-12)
    assert np.abs(values / g0 - g).max() <= scale / 2 + 1e-12  # within half a count of the truth
    assert any("integer counts scaled by" in i and "ab1_lat_scale" in i for i in issues), issues


def test_matlab_integers_without_a_scale_are_flagged_and_a_bad_scale_refused(tmp_path):
    import scipy.io

    t = np.arange(100) / RATE_HZ
    counts = np.arange(100, dtype=np.int16)
    path = tmp_path / "r.mat"
    scipy.io.savemat(path, {"ab1_lat": counts, "t": t}, oned_as="column")
    values, issues = _mat_values(path, "ab1_lat")
    np.testing.assert_array_equal(values, counts * 9.80665)
    assert any("integer samples (int16) read as g unscaled" in i for i in issues), issues
    scipy.io.savemat(path, {"ab1_lat": counts, "ab1_lat_scale": [1.0, 2.0], "t": t})
    with pytest.raises(
        InputError, match=r"r\.mat: channel 'ab1_lat': scale variable 'ab1_lat_scale'"
    ):
        _mat_values(path, "ab1_lat")


def test_a_flipped_raw_data_offset_is_recorded_not_read_silently(tmp_path):
    """Segment 1's raw-data offset with one bit flipped (32 bytes to 1 KiB off): npTDMS reads the
    segment's samples from the wrong place (3 to 130 samples too many or too few), so its warning
    (data size no multiple of the chunk size) is a run issue and a quality issue on every
    channel; before, npTDMS's logger was silenced and nothing was said."""
    clean, cfg, a = _clean_tdms(tmp_path)
    full, issues = _tdms_counts(clean, cfg)
    assert issues == []
    for k in range(5, 11):
        data = bytearray(clean.read_bytes())
        data[a + 20 + k // 8] ^= 1 << (k % 8)
        flipped = tmp_path / f"raw_{k}.tdms"
        flipped.write_bytes(bytes(data))
        source = open_run(flipped, cfg)
        got = {}
        for b in source.blocks():
            got[b.channel] = got.get(b.channel, 0) + b.values.size
        assert got != full, k  # the damage this test is about: wrong samples
        assert any("npTDMS: Data size" in i for i in source.notes.issues), source.notes.issues
        for ch in ("bf1_lat", "speed"):
            said = source.notes.channel_issues.get(ch, [])
            assert any("npTDMS warned" in i for i in said), (k, ch, said)
