"""``inspect`` on MCAP runs: json, protobuf and ROS 2 files list the right sources, rates and times."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.commands.cli import main
from pipeline.io.inspect import inspect_run
from pipeline.io.mcap import inspect as mcap_inspect
from pipeline.io.mcap.writer import ArraySeries, ScalarSeries, write_mcap_run

T0_NS = 1_709_543_520_000_000_000  # 2024-03-04T09:12:00Z on the logger's epoch clock
DUR_S = 6.0


def _write(path, rng, encoding, **opts):
    n2, n5 = int(DUR_S * 2000), int(DUR_S * 5000)
    bf = 0.5 * np.sin(2 * np.pi * 7.6 * np.arange(n2) / 2000) + 0.01 * rng.standard_normal(n2)
    ab = 3.0 * np.sin(2 * np.pi * 40.0 * np.arange(n5) / 5000)
    ts = T0_NS + np.arange(int(DUR_S * 10)) * 100_000_000
    arrays = [
        ArraySeries("/bogie1/frame/accel", {"y": bf, "z": bf * 0.5}, 2000.0, T0_NS),
        ArraySeries("/bogie1/axlebox1/accel", {"y": ab}, 5000.0, T0_NS),
    ]
    scalars = [ScalarSeries("/vehicle/speed", "speed_kmh", ts, np.full(ts.size, 250.0))]
    write_mcap_run(path, arrays, scalars, encoding=encoding, **opts)
    return bf, ab


EXPECTED = {  # source -> (samples, rate Hz)
    "/bogie1/frame/accel:y": (12000, 2000.0),
    "/bogie1/frame/accel:z": (12000, 2000.0),
    "/bogie1/axlebox1/accel:y": (30000, 5000.0),
    "/vehicle/speed:speed_kmh": (60, 10.0),
}


@pytest.mark.parametrize("encoding", ["json", "protobuf"])
def test_batch_and_scalar_sources_rates_and_start(tmp_path, rng, encoding):
    bf, ab = _write(tmp_path / "run.mcap", rng, encoding)
    inv = inspect_run(tmp_path / "run.mcap")
    # the protobuf schema has more fields (x, value, speed_ms, ...): unwritten ones are not sources
    assert {s.source for s in inv.sources} == set(EXPECTED)
    for src, (n, rate) in EXPECTED.items():
        s = inv.source(src)
        assert s.n_samples == n
        assert s.rate_measured_hz == pytest.approx(rate, rel=0.005)
        assert s.start_utc == "2024-03-04T09:12:00.000Z"
        assert s.span_s == pytest.approx((n - 1) / rate, abs=1e-6)
    for src in ("/bogie1/frame/accel:y", "/bogie1/axlebox1/accel:y"):
        assert inv.source(src).rate_stated_hz == EXPECTED[src][1]
    assert inv.source("/vehicle/speed:speed_kmh").rate_stated_hz is None
    y = inv.source("/bogie1/frame/accel:y")  # a sample of the values: inside the true range
    assert bf.min() <= y.minimum < 0 < y.maximum <= bf.max()
    assert y.nan_fraction == 0.0
    topics = {g.name: g for g in inv.groups}
    assert topics["/vehicle/speed"].messages == 60
    assert topics["/bogie1/frame/accel"].schema == "railvib.AccelBatch"
    assert topics["/bogie1/frame/accel"].encoding == encoding


def _imu_msgdef() -> str:
    sep = "=" * 80 + "\n"
    return (
        "std_msgs/Header header\ngeometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance\n"
        + sep + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
        + sep + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
        + sep + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
    )  # fmt: skip


def test_ros2_imu_fields_rate_from_header_stamps(tmp_path):
    from mcap_ros2.writer import Writer

    path, rate, n = tmp_path / "bag.mcap", 200.0, 600
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", _imu_msgdef())
        for i in range(n):
            t = 1_700_000_000 * 10**9 + int(i * 1e9 / rate)
            msg = {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "imu"},
                "linear_acceleration": {"x": 0.0, "y": 0.1 * i, "z": 9.81},
                "linear_acceleration_covariance": [0.0] * 9,
            }
            # log times drift late (1 ms per message): a rate from them would be 167 Hz
            w.write_message("/imu", schema, msg, log_time=t + i * 1_000_000, publish_time=t)
        w.finish()
    inv = inspect_run(path)
    # the covariance is an array without t0_ns/rate_hz: not a readable source, said in a note
    assert {s.source for s in inv.sources} == {f"/imu:linear_acceleration.{a}" for a in "xyz"}
    assert any("linear_acceleration_covariance" in note for note in inv.notes)
    s = inv.source("/imu:linear_acceleration.z")
    assert s.rate_measured_hz == pytest.approx(rate, rel=0.005)
    assert s.n_samples == n
    assert s.minimum == s.maximum == pytest.approx(9.81)
    assert s.start_utc == "2023-11-14T22:13:20.000Z"
    g = inv.groups[0]
    assert (g.schema, g.encoding, g.messages) == ("sensor_msgs/msg/Imu", "cdr", n)


def test_long_file_decodes_a_bounded_sample(tmp_path, rng, monkeypatch):
    """A 5 min log of 30 000 messages is listed from a few dozen decoded ones."""
    n_s, rate = 300, 1000.0
    x = rng.standard_normal(int(n_s * rate))
    arrays = [ArraySeries("/carbody/a/accel", {"y": x}, rate, T0_NS)]
    path = write_mcap_run(tmp_path / "long.mcap", arrays, batch_s=0.01, chunk_size=128 << 10)
    decoded = []
    real = mcap_inspect.decoder_for

    def counting(enc, schema):
        d = real(enc, schema)
        return None if d is None else (lambda b: decoded.append(1) or d(b))

    monkeypatch.setattr(mcap_inspect, "decoder_for", counting)
    inv = inspect_run(path)
    for g in inv.groups:
        assert g.messages == 30_000
        assert g.decoded <= mcap_inspect.CHUNKS_PER_TOPIC * mcap_inspect.MESSAGES_PER_CHUNK
    assert len(decoded) == sum(g.decoded for g in inv.groups) <= 48
    s = inv.source("/carbody/a/accel:y")
    assert s.n_samples == x.size
    assert s.rate_measured_hz == pytest.approx(rate, rel=0.005)
    assert s.span_s == pytest.approx(n_s - 1 / rate, abs=1e-6)
    assert s.std == pytest.approx(1.0, rel=0.2)  # the sample's spread is the signal's


LAYOUTS = {  # the mcap writer's layouts, as the ingest tests write them
    "chunked-lz4": {"compression": "lz4"},
    "small-chunks": {"chunk_size": 4096},
    "unchunked": {"use_chunking": False},
    "no-index": {"index_types": "none"},
    "no-summary": {
        "index_types": "none",
        "repeat_channels": False,
        "repeat_schemas": False,
        "use_statistics": False,
        "use_summary_offsets": False,
    },
    "no-statistics": {"use_statistics": False},
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_every_writer_layout_lists_the_same(tmp_path, rng, layout):
    from mcap.writer import CompressionType, IndexType

    opts = dict(LAYOUTS[layout])
    if "compression" in opts:
        opts["compression"] = CompressionType.LZ4
    if "index_types" in opts:
        opts["index_types"] = IndexType.NONE
    _write(tmp_path / "run.mcap", rng, "json", **opts)
    inv = inspect_run(tmp_path / "run.mcap")
    assert {s.source for s in inv.sources} == set(EXPECTED)
    for src, (n, rate) in EXPECTED.items():
        assert inv.source(src).n_samples == n
        assert inv.source(src).rate_measured_hz == pytest.approx(rate, rel=0.005)


def test_truncated_file_is_listed_up_to_its_last_complete_record(tmp_path, rng):
    path = tmp_path / "run.mcap"
    _write(path, rng, "json", chunk_size=32 << 10)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    inv = inspect_run(path)
    assert any("truncated MCAP" in n for n in inv.notes)
    s = inv.source("/bogie1/frame/accel:y")
    assert 0 < s.n_samples < 12000 and s.rate_measured_hz == pytest.approx(2000.0, rel=0.005)


def test_cli_text_table_and_json(tmp_path, rng, capsys):
    _write(tmp_path / "run.mcap", rng, "json")
    assert main(["inspect", str(tmp_path / "run.mcap")]) == 0
    out = capsys.readouterr().out.splitlines()
    head = next(i for i, ln in enumerate(out) if ln.startswith("source "))
    rows = {ln.split()[0]: ln.split() for ln in out[head + 1 :] if ln.startswith("/")}
    assert set(rows) == set(EXPECTED)
    assert rows["/bogie1/axlebox1/accel:y"][1:3] == ["~30000", "5000"]  # ~: from the message count
    assert any(ln.startswith("/vehicle/speed ") and "railvib.Scalar" in ln for ln in out)
    assert main(["inspect", str(tmp_path / "run.mcap"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["format"] == "mcap"
    src = {s["source"]: s for s in doc["sources"]}
    assert src["/vehicle/speed:speed_kmh"]["rate_measured_hz"] == pytest.approx(10.0, rel=0.005)
    assert set(src["/bogie1/frame/accel:y"]) >= {
        "n_samples", "rate_stated_hz", "rate_measured_hz", "start_utc", "span_s", "unit",
        "min", "max", "nan_fraction",
    }  # fmt: skip


def test_damaged_chunk_is_noted_and_skipped_as_process_skips_it(tmp_path, rng, capsys):
    from mcap.writer import CompressionType
    from railvib_testkit import channel_toml, process_argv, write_config

    path = tmp_path / "run.mcap"
    from mcap.reader import make_reader

    _write(path, rng, "json", compression=CompressionType.NONE, chunk_size=16 << 10)
    with open(path, "rb") as fh:
        first = min(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(path.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0xFF  # the first chunk: sampled
    path.write_bytes(bytes(data))
    inv = inspect_run(path)
    assert any("failed its CRC: skipped" in n for n in inv.notes), inv.notes
    assert inv.source("/bogie1/frame/accel:y").n_samples > 0
    cfg = write_config(
        tmp_path / "c.toml",
        channel_toml(
            "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "g", direction="lateral", bogie=1
        )
        + channel_toml("speed", "/vehicle/speed:speed_kmh", "speed", "km/h"),
    )
    argv = process_argv(path, cfg, tmp_path / "out", "--no-report", "--no-rerun", "--quiet")
    assert main([*argv, "--workers", "1"]) == 0, capsys.readouterr().err
    issues = json.loads((tmp_path / "out" / "run" / "run.json").read_text())["issues"]
    assert any("failed its CRC" in i and "lost on" in i for i in issues), issues


@pytest.mark.parametrize(
    "name, content, says",
    [
        ("short.mcap", b"abc", "not an MCAP file (3 bytes, shorter than the 8-byte magic)"),
        (
            "almost.mcap",
            b"\x89MCAP0\r",
            "not an MCAP file (7 bytes, shorter than the 8-byte magic)",
        ),
        ("other.mcap", b"PK\x03\x04zip file, not a log" * 4, "not an MCAP file (bad magic bytes)"),
        ("empty.tdms", b"", "not a TDMS file: empty (0 bytes)"),
    ],
)
def test_file_without_magic_is_refused_not_listed_empty(tmp_path, capsys, name, content, says):
    """Exit 2 and one line, as ``process`` refuses it, never "0 sources" with exit 0."""
    path = tmp_path / name
    path.write_bytes(content)
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"railvib: error: {path}: {says}"), err
