"""MDF4/MDF3, TDMS and MATLAB readers on files written by asammdf, npTDMS, scipy.io and h5py.

Known truth: multi-rate groups (2 kHz frame, 5 kHz axle box, 10 Hz speed)
with sines of known amplitude in g and m/s²; each reader must give the same
samples in SI at the same times, keep NaN samples, and refuse bad input with
one line naming the file and the channel.
"""

from __future__ import annotations

import numpy as np
import pytest
from msgspec.structs import replace
from railvib_testkit import G0, channel_toml, write_config

from pipeline.config import load_config
from pipeline.errors import IngestError
from pipeline.io import resolve
from pipeline.io.mat.writer import USERBLOCK_BYTES, write_mat_run
from pipeline.io.mdf.writer import write_mdf_run
from pipeline.io.registry import open_run
from pipeline.io.series import SeriesGroup
from pipeline.io.tdms.writer import write_tdms_run
from pipeline.wide.lane import read_run

START_NS = 1_765_000_000_000_000_000
DUR_S = 3.0


def _groups(nan_at: int | None = None) -> list[SeriesGroup]:
    t2, t5 = np.arange(int(DUR_S * 2000)) / 2000, np.arange(int(DUR_S * 5000)) / 5000
    bf = 0.5 * np.sin(2 * np.pi * 7.6 * t2)  # g
    if nan_at is not None:
        bf[nan_at : nan_at + 3] = np.nan
    return [
        SeriesGroup(
            "frame", 2000.0, {"bf1_lat": bf, "acc": 0.1 * bf}, {"bf1_lat": "g", "acc": "g"}
        ),
        SeriesGroup(
            "axle",
            5000.0,
            {"ab1_lat": 3.0 * np.sin(2 * np.pi * 40 * t5), "acc": 0 * t5},
            {"ab1_lat": "m/s²", "acc": "m/s2"},
        ),
        SeriesGroup("vehicle", 10.0, {"speed": np.full(int(DUR_S * 10), 250.0)}, {"speed": "km/h"}),
    ]


def _cfg(tmp_path, sources: dict[str, str], extra: str = "", **kw):
    chans = channel_toml(
        "bf1_lat",
        sources["bf1_lat"],
        "bogie_frame",
        "g",
        direction="lateral",
        bogie=1,
        **kw.get("bf1_lat", {}),
    )
    chans += channel_toml(
        "ab1_lat",
        sources["ab1_lat"],
        "axle_box",
        "m/s^2",
        direction="lateral",
        bogie=1,
        **kw.get("ab1_lat", {}),
    )
    chans += channel_toml("speed", sources["speed"], "speed", "km/h", **kw.get("speed", {}))
    return load_config(write_config(tmp_path / "c.toml", chans, extra))


def _one(tmp_path, source: str, extra: str = ""):
    """A config of one channel whose name is in no file, so only its ``source`` can match."""
    chans = channel_toml("bogie_x", source, "bogie_frame", "g", direction="lateral", bogie=1)
    return load_config(write_config(tmp_path / "one.toml", chans, extra))


def _collect(path, cfg, chunk=None):
    src = open_run(path, cfg)
    got: dict[str, tuple[list, list]] = {}
    for b in src.blocks() if chunk is None else _chunked(src, chunk):
        t, v = got.setdefault(b.channel, ([], []))
        t.append(b.t_ns)
        v.append(b.values)
    return src, {k: (np.concatenate(t), np.concatenate(v)) for k, (t, v) in got.items()}


def _chunked(src, chunk):
    """The source's blocks read ``chunk`` samples (MDF: records) at a time."""
    from pipeline.io.mdf import reader as mdf_reader

    orig = resolve.CHUNK_SAMPLES, mdf_reader.CHUNK_RECORDS
    resolve.CHUNK_SAMPLES = mdf_reader.CHUNK_RECORDS = chunk
    try:
        blocks = list(src.blocks())
    finally:
        resolve.CHUNK_SAMPLES, mdf_reader.CHUNK_RECORDS = orig
    assert max(b.values.size for b in blocks) <= chunk
    yield from blocks


def _assert_truth(got, t0_ns=START_NS):
    g = _groups()
    t, v = got["bf1_lat"]
    np.testing.assert_allclose(v, g[0].channels["bf1_lat"] * G0, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(t - t0_ns, np.rint(np.arange(6000) * 5e5).astype(np.int64))
    t, v = got["ab1_lat"]
    np.testing.assert_allclose(v, g[1].channels["ab1_lat"], atol=1e-12)
    assert np.all(np.abs(np.diff(t) - 200_000) <= 1)  # 5 kHz, ns
    t, v = got["speed"]
    np.testing.assert_allclose(v, 250.0 / 3.6)
    assert t.size == 30 and t[0] == t0_ns


# --- MDF -----------------------------------------------------------------------------------

MDF_SOURCES = {"bf1_lat": "bf1_lat", "ab1_lat": "ab1_lat", "speed": "speed"}


@pytest.mark.parametrize("version", ["4.10", "3.30"])
def test_mdf_multi_rate_groups_read_in_chunks(tmp_path, version):
    name = "r.mf4" if version >= "4" else "r.mdf"
    path = write_mdf_run(tmp_path / name, _groups(), START_NS, version=version, compression=2)
    cfg = _cfg(tmp_path, MDF_SOURCES)
    _, got = _collect(path, cfg, chunk=1000)
    _assert_truth(got)


def test_mdf_nan_samples_are_kept_and_counted(tmp_path):
    path = write_mdf_run(tmp_path / "r.mf4", _groups(nan_at=100), START_NS)
    cfg = _cfg(tmp_path, MDF_SOURCES)
    q = {r.channel: r for r in read_run(open_run(path, cfg), cfg).run.quality}
    assert q["bf1_lat"].nan_count == 3 and q["bf1_lat"].n_samples == 6000
    assert q["ab1_lat"].rate_hz == 5000.0 and q["speed"].rate_hz == pytest.approx(10.0)


def test_mdf_repeated_name_needs_group_index_or_acquisition_name(tmp_path):
    path = write_mdf_run(tmp_path / "r.mf4", _groups(), START_NS)
    with pytest.raises(IngestError, match=r"r\.mf4: channel 'bf1_lat'.*0:acc, 1:acc, frame:acc"):
        open_run(path, _cfg(tmp_path, MDF_SOURCES | {"bf1_lat": "acc"}))
    for qualified in ("0:acc", "frame:acc"):
        _, got = _collect(path, _cfg(tmp_path, MDF_SOURCES | {"bf1_lat": qualified}))
        np.testing.assert_allclose(got["bf1_lat"][1], 0.1 * _groups()[0].channels["bf1_lat"] * G0)
    _, got = _collect(path, _cfg(tmp_path, MDF_SOURCES | {"ab1_lat": "axle:ab1_lat"}))
    assert got["ab1_lat"][1].size == 15000


def test_mdf_unknown_channel_lists_closest_and_unit_mismatch_names_both(tmp_path):
    path = write_mdf_run(tmp_path / "r.mf4", _groups(), START_NS)
    with pytest.raises(
        IngestError, match=r"channel 'bogie_x': MDF channel 'bf1_lt' not in file \(closest: bf1_lat"
    ):
        open_run(path, _one(tmp_path, "bf1_lt"))
    with pytest.raises(
        IngestError,
        match=r"channel 'speed': the file gives unit 'km/h', the config says unit='m/s'",
    ):
        cfg = _cfg(tmp_path, MDF_SOURCES)
        chans = cfg.channels[:2] + [replace(cfg.channels[2], unit="m/s")]
        open_run(path, replace(cfg, channels=chans))


# --- TDMS ----------------------------------------------------------------------------------

TDMS_SOURCES = {"bf1_lat": "frame/bf1_lat", "ab1_lat": "axle/ab1_lat", "speed": "vehicle/speed"}


@pytest.mark.parametrize("time_channel", [False, True])
def test_tdms_waveform_or_time_channel_over_segments(tmp_path, time_channel):
    path = write_tdms_run(
        tmp_path / "r.tdms", _groups(), START_NS, segment_s=0.7, time_channel=time_channel
    )
    _, got = _collect(path, _cfg(tmp_path, TDMS_SOURCES), chunk=777)
    _assert_truth(got, 0 if time_channel else START_NS)


def test_tdms_cut_off_last_segment_is_salvaged_and_recorded(tmp_path):
    path = write_tdms_run(tmp_path / "r.tdms", _groups(), START_NS, segment_s=1.0)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 5000])  # the logger lost power in the 3rd segment
    cfg = _cfg(tmp_path, TDMS_SOURCES)
    src, got = _collect(path, cfg)
    assert src.notes.truncated and "salvaged 2 complete segments" in src.notes.issues[0]
    assert got["bf1_lat"][1].size == 4000 and got["ab1_lat"][1].size == 10000  # 2 of 3 s
    np.testing.assert_allclose(got["bf1_lat"][1], _groups()[0].channels["bf1_lat"][:4000] * G0)
    run = read_run(open_run(path, cfg), cfg).run
    assert run.issues and all("file truncated" in q.issues for q in run.quality)


def test_tdms_names_and_units(tmp_path):
    path = write_tdms_run(tmp_path / "r.tdms", _groups(), START_NS)
    _, got = _collect(path, _cfg(tmp_path, TDMS_SOURCES | {"bf1_lat": "x/bf1_lat"}))  # by name
    assert got["bf1_lat"][1].size == 6000
    with pytest.raises(
        IngestError,
        match=r"r\.tdms: channel 'bogie_x': TDMS channel 'axle/ab1' not in file \(closest: axle/ab1_lat",
    ):
        open_run(path, _one(tmp_path, "axle/ab1"))
    with pytest.raises(IngestError, match="several groups; name it as one of axle/acc, frame/acc"):
        open_run(path, _cfg(tmp_path, TDMS_SOURCES | {"bf1_lat": "acc"}))
    with pytest.raises(IngestError, match=r"the file gives unit 'm/s2', the config says unit='g'"):
        open_run(path, _cfg(tmp_path, TDMS_SOURCES | {"bf1_lat": "axle/acc"}))


# --- MATLAB --------------------------------------------------------------------------------

MAT_SOURCES = {"bf1_lat": "frame.bf1_lat", "ab1_lat": "axle.ab1_lat", "speed": "vehicle.speed"}


@pytest.mark.parametrize("version", ["v5", "v7.3"])
@pytest.mark.parametrize("oned_as", ["column", "row"])
def test_mat_dotted_paths_timed_by_time_column(tmp_path, version, oned_as):
    path = write_mat_run(tmp_path / "r.mat", _groups(), version, oned_as)
    if version == "v7.3":
        assert path.read_bytes()[:19] == b"MATLAB 7.3 MAT-file"
        assert path.read_bytes()[USERBLOCK_BYTES : USERBLOCK_BYTES + 4] == b"\x89HDF"
    _, got = _collect(
        path, _cfg(tmp_path, MAT_SOURCES, '[input]\ntime_column = "time"\n'), chunk=999
    )
    _assert_truth(got, 0)


@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_mat_time_source_and_declared_rate(tmp_path, version):
    path = write_mat_run(tmp_path / "r.mat", _groups(), version)
    kw = {
        "bf1_lat": {"time_source": "frame.time"},
        "ab1_lat": {"rate_hz": 5000.0},
        "speed": {"time_source": "time"},
    }  # "time" beside vehicle.speed
    cfg = _cfg(tmp_path, MAT_SOURCES, **kw)
    run = read_run(open_run(path, cfg), cfg).run
    q = {r.channel: r for r in run.quality}
    assert q["ab1_lat"].rate_hz == 5000.0 and q["ab1_lat"].n_samples == 15000
    assert any("declared in the config (rate_hz), not measured" in i for i in q["ab1_lat"].issues)
    assert not q["bf1_lat"].issues and q["speed"].rate_hz == pytest.approx(10.0)


def test_mat_without_time_or_with_unknown_variable_is_refused(tmp_path):
    path = write_mat_run(tmp_path / "r.mat", _groups(), "v5")
    with pytest.raises(
        IngestError, match=r"channel 'bf1_lat': no time for variable 'frame.bf1_lat': set"
    ):
        open_run(path, _cfg(tmp_path, MAT_SOURCES))
    with pytest.raises(
        IngestError,
        match=r"channel 'bogie_x': variable 'frame.bf1' not in file \(closest: frame.bf1_lat",
    ):
        open_run(path, _one(tmp_path, "frame.bf1", '[input]\ntime_column = "time"\n'))


# --- corrupt files -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("suffix", "what"),
    [
        (".mf4", "not a readable MDF file"),
        (".mdf", "not a readable MDF file"),
        (".tdms", "not a TDMS file"),
        (".mat", "not a readable MATLAB file"),
    ],
)
def test_corrupt_files_are_one_line_errors(tmp_path, rng, suffix, what):
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(IngestError, match=what) as exc:
        open_run(path, _cfg(tmp_path, MDF_SOURCES))
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_bad_runs_among_good_ones_in_the_cli(tmp_path, capsys):
    from pipeline.commands.cli import main

    good = write_mat_run(tmp_path / "good.mat", _groups(), "v7.3")
    bad = tmp_path / "bad.tdms"
    bad.write_bytes(b"TDSm" + b"\x00" * 40)
    cut = write_mdf_run(tmp_path / "cut.mf4", _groups(), START_NS)
    cut.write_bytes(cut.read_bytes()[:40_000])  # a copy that stopped early
    ch = channel_toml("bf1_lat", "frame.bf1_lat", "bogie_frame", "g", direction="lateral", bogie=1)
    cfg = write_config(tmp_path / "c.toml", ch, '[input]\ntime_column = "time"\n')
    out = tmp_path / "out"
    argv = ["process", str(good), str(bad), str(cut), "--config", str(cfg), "--out", str(out)]
    assert main([*argv, "-q", "--workers", "1", "--no-report", "--no-rerun"]) == 2
    err = capsys.readouterr().err
    lines = sorted(ln for ln in err.splitlines() if ln.strip())
    assert len(lines) == 2 and all(ln.startswith("railvib: error: ") for ln in lines), err
    assert "bad.tdms" in lines[0] and "cut.mf4: not a readable MDF file" in lines[1]
    assert "Traceback" not in err and (out / "good" / "quality.parquet").exists()


# --- railvib simulate writes the lab formats --------------------------------------------------


@pytest.mark.parametrize("suffix", [".mf4", ".mdf", ".tdms", ".mat"])
def test_simulate_writes_each_lab_format_the_reader_reads(tmp_path, suffix):
    from pipeline.commands.cli import main

    chans = channel_toml(
        "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "g", direction="lateral", bogie=1
    ) + channel_toml("speed", "/vehicle/speed:speed_kmh", "speed", "km/h")
    cfg_path = write_config(
        tmp_path / "c.toml", chans, '[input]\ntime_column = "time"\n[simulate]\nspeed_kmh = 200.0\n'
    )
    out = tmp_path / f"run{suffix}"
    argv = ["simulate", "--config", str(cfg_path), "--duration", "2", "--out", str(out)]
    assert main(argv) == 0 and (tmp_path / "run.truth.json").exists()
    _, got = _collect(out, load_config(cfg_path))
    assert got["bf1_lat"][1].size == 4000 and got["speed"][1].size == 20
    np.testing.assert_allclose(got["speed"][1], 200 / 3.6)
    assert np.all(np.diff(got["bf1_lat"][0]) == 500_000)  # 2 kHz, ns


def test_times_to_ns_rounds_to_the_nearest_ns_and_refuses_non_finite_times():
    t = np.arange(10_001) / 3000.0  # 1/3000 s is no whole number of ns
    want = np.array([round(i * 1e9 / 3000) for i in range(t.size)], dtype=np.int64)
    np.testing.assert_array_equal(resolve.times_to_ns(t), want)
    np.testing.assert_array_equal(resolve.times_to_ns(t, START_NS), want + START_NS)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="NaN or infinite"):
            resolve.times_to_ns(np.r_[t[:5], bad, t[6:10]])


def test_times_to_ns_over_many_scratch_steps_in_other_units_and_into_a_slice():
    n = 100_003  # three and a bit of the converter's scratch steps
    t_ms = np.arange(n) / 3.0  # ms, no whole number of ns
    want = np.array([round(i * 1e6 / 3) for i in range(n)], dtype=np.int64)
    np.testing.assert_array_equal(resolve.times_to_ns(t_ms, unit_ns=1_000_000), want)
    out = np.full(n + 2, -1, dtype=np.int64)
    resolve.times_to_ns(t_ms, 7, unit_ns=1_000_000, out=out[1:-1])
    np.testing.assert_array_equal(out[1:-1], want + 7)
    assert out[0] == out[-1] == -1  # nothing written outside the slice
    us = np.arange(n, dtype=np.int64) * 500  # integer counts are exact
    np.testing.assert_array_equal(resolve.times_to_ns(us, unit_ns=1000), us * 1000)
    late = t_ms.copy()
    late[n - 2] = np.nan  # in the last step: the check covers every step
    with pytest.raises(resolve.NonFiniteTimeError, match="NaN or infinite"):
        resolve.times_to_ns(late, unit_ns=1_000_000)


def test_times_to_ns_of_single_precision_times_is_the_nearest_ns_of_the_stored_value():
    # a MATLAB ``single`` time vector: scaled in float64, not in its own precision
    t32 = np.float32([0.1, 0.3, 1.7, 49.9995])
    want = [round(float(x) * 1e9) for x in t32]  # exact: float32 -> float64 is exact
    assert resolve.times_to_ns(t32).tolist() == want
    assert want[:3] == [100000001, 300000012, 1700000048]
    assert resolve.times_to_ns(np.float16([0, 0.5, 1])).tolist() == [0, 500_000_000, 1_000_000_000]


def test_times_to_ns_refuses_times_beyond_the_int64_range_and_a_wrong_out():
    with pytest.raises(ValueError, match="beyond the int64 ns range"):
        resolve.times_to_ns(np.array([10**10]))  # 1e19 ns: would wrap round
    with pytest.raises(ValueError, match="beyond the int64 ns range"):
        resolve.times_to_ns(np.array([0.0, 1e10]))
    with pytest.raises(ValueError, match="beyond the int64 ns range"):
        resolve.times_to_ns(np.array([9.0e9]), t0_ns=START_NS)  # t0 added, past 2262
    late = np.array(["2024-01-01", "2500-01-01"], "datetime64[us]")  # 2500 wraps round in ns
    with pytest.raises(ValueError, match="beyond the int64 ns range"):
        resolve.times_to_ns(late)
    with pytest.raises(resolve.NonFiniteTimeError, match="NaT"):
        resolve.times_to_ns(np.array(["2024-01-01", "NaT"], "datetime64[ns]"))
    stamp = np.array(["2024-01-01T00:00:00.123456789"], "datetime64[ns]")
    assert resolve.times_to_ns(stamp).tolist() == [1_704_067_200_123_456_789]
    for out in (np.empty(3, np.int32), np.empty(4, np.int64), np.empty((3, 2), np.int64)[:, 0]):
        with pytest.raises(TypeError, match="contiguous int64 array of shape"):
            resolve.times_to_ns(np.arange(3.0), out=out)


@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_mat_channel_scaled_in_place_leaves_its_time_variable_alone(tmp_path, version):
    """A channel that reads its own time variable (unit g): values scaled, times not."""
    path = write_mat_run(tmp_path / "r.mat", _groups(), version)
    chans = channel_toml("tt", "frame.time", "bogie_frame", "g", direction="lateral", bogie=1)
    chans += channel_toml(
        "bf1_lat", "frame.bf1_lat", "bogie_frame", "g", direction="lateral", bogie=2
    )
    cfg = load_config(write_config(tmp_path / "c.toml", chans, '[input]\ntime_column = "time"\n'))
    _, got = _collect(path, cfg, chunk=700)
    t, v = got["tt"]
    secs = np.arange(6000) / 2000
    np.testing.assert_array_equal(t, np.rint(secs * 1e9).astype(np.int64))
    np.testing.assert_allclose(v, secs * G0, rtol=1e-12)
    np.testing.assert_allclose(got["bf1_lat"][1], _groups()[0].channels["bf1_lat"] * G0, atol=1e-12)
