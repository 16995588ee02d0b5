"""MCAP batches taken a window at a time equal the per-message reference path exactly.

Every file is read twice: as railvib reads it (a topic's batches decoded by
wire template or in one typed pass and added on arrays) and with the window
planner switched off, so that every message goes through the per-message
path. Blocks (times, values, rate), quality records and errors must be
identical. Protobuf variants are hand-made with the protobuf library: a t0
varint crossing a byte boundary, a batch of another size, a field missing or
in another order, unknown extra fields, equal-length messages of different
layouts, negative t0 (10-byte varints), resends, out-of-order batches, a
topic split over many small chunks.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from railvib_testkit import channel_toml, write_config

from pipeline.config import load_config
from pipeline.errors import IngestError
from pipeline.io.mcap import reader as mcap_reader
from pipeline.io.mcap import window as mcap_window
from pipeline.io.mcap.reader import McapRunSource
from pipeline.io.mcap.writer import (
    ArraySeries,
    ScalarSeries,
    proto_classes,
    write_mcap_run,
    write_raw_mcap,
)
from pipeline.io.registry import open_run

T0 = 1_765_000_000_000_000_000
TOPIC, TOPIC2 = "/bogie1/frame/accel", "/carbody/floor/accel"


def _cfg(tmp_path):
    chans = (
        channel_toml("bf_y", f"{TOPIC}:y", "bogie_frame", "g", direction="lateral", bogie=1)
        + channel_toml("cb_y", f"{TOPIC2}:y", "car_body", "m/s^2", direction="lateral")
        + channel_toml("cb_z", f"{TOPIC2}:z", "car_body", "m/s^2", direction="vertical")
        + channel_toml("speed", "/vehicle/speed:speed_kmh", "speed", "km/h")
    )
    return load_config(write_config(tmp_path / "c.toml", chans))


def _read(path, cfg, reference: bool):
    """(blocks by channel, run issues, channel issues, source) or the error text."""
    src = open_run(path, cfg)
    assert isinstance(src, McapRunSource)
    if reference:
        src._plan = lambda *a: None  # every window message by message
    out: dict[str, list] = {}
    try:
        for b in src.blocks():
            out.setdefault(b.channel, []).append((b.t_ns.copy(), b.values.copy(), b.rate_hz))
    except IngestError as exc:
        return str(exc)
    return (
        out,
        list(src.notes.issues),
        {k: list(v) for k, v in src.notes.channel_issues.items()},
        src,
    )


def _same(path, cfg):
    """Read ``path`` both ways, assert identical results; the fast read's source."""
    fast, ref = _read(path, cfg, False), _read(path, cfg, True)
    _compare(fast, ref)
    assert not isinstance(fast, str), fast
    return fast[3]


@pytest.fixture(params=[4096, 5], ids=["window", "tiny-window"])
def small_blocks(request, monkeypatch):
    """Blocks of 1000 samples (cuts inside windows); windows of 4096 or 5 messages."""
    monkeypatch.setattr(mcap_reader, "BLOCK_SAMPLES", 1000)
    monkeypatch.setattr(mcap_window, "WINDOW_MESSAGES", request.param)


def _series(rng, seconds=3.0):
    n2 = int(seconds * 2000)
    arrays = [
        ArraySeries(TOPIC, {"y": rng.standard_normal(n2)}, 2000.0, T0),
        ArraySeries(
            TOPIC2, {"y": rng.standard_normal(n2), "z": rng.standard_normal(n2)}, 2000.0, T0
        ),
    ]
    ts = T0 + np.arange(int(seconds * 10)) * 100_000_000
    return arrays, [ScalarSeries("/vehicle/speed", "speed_kmh", ts, np.full(ts.size, 250.0))]


@pytest.mark.parametrize("encoding", ["protobuf", "json"])
def test_uniform_file_is_read_on_arrays_and_equals_the_reference(
    tmp_path, rng, encoding, small_blocks
):
    arrays, scalars = _series(rng)
    path = write_mcap_run(tmp_path / "u.mcap", arrays, scalars, encoding=encoding)
    src = _same(path, _cfg(tmp_path))
    n_batches = 2 * 30  # two batch topics, 0.1 s batches over 3 s
    assert src.vectorised == n_batches  # the fast path is taken for every batch message
    assert src.taken == 3 * 30  # and every batch of the three batch channels is added on arrays


# -- hand-made protobuf files ---------------------------------------------------------------


def _fds() -> bytes:
    from google.protobuf import descriptor_pb2

    fdp = descriptor_pb2.FileDescriptorProto()
    proto_classes()["AccelBatch"].DESCRIPTOR.file.CopyToProto(fdp)
    return descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


def _write_pb(path, messages, chunk_size=1 << 20):
    """``messages`` (topic, log time, payload) as protobuf MCAP (batch topics and speed)."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size)
        w.start()
        fds = _fds()
        ids = {
            n: w.register_schema(f"railvib.{n}", "protobuf", fds) for n in ("AccelBatch", "Scalar")
        }
        chans: dict[str, int] = {}
        for seq, (topic, t, data) in enumerate(messages):
            if topic not in chans:
                kind = "Scalar" if topic == "/vehicle/speed" else "AccelBatch"
                chans[topic] = w.register_channel(topic, "protobuf", ids[kind])
            w.add_message(chans[topic], log_time=t, data=data, publish_time=t, sequence=seq)
        w.finish()
    return path


def _unknown(num: int, value: int) -> bytes:
    """An unknown varint field ``num`` = ``value`` on the wire."""

    def var(v):
        out = bytearray()
        while True:
            out.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
            v >>= 7
            if not v:
                return bytes(out)

    return var(num << 3) + var(value)


def _pb_run(rng, t0=T0, n=30, size=200, variant=None):
    """Protobuf batch messages of TOPIC and TOPIC2 and speed messages, optionally varied."""
    cls = proto_classes()
    batch, scalar = cls["AccelBatch"], cls["Scalar"]
    out, t = [], t0
    for i in range(n):
        k = 150 if variant == "size" and i == 7 else size
        y, z = rng.standard_normal(k), rng.standard_normal(k)
        m1 = batch(t0_ns=t, rate_hz=2000.0, y=y.tolist()).SerializeToString()
        m2 = batch(t0_ns=t, rate_hz=2000.0, y=y.tolist(), z=z.tolist()).SerializeToString()
        if variant == "order" and i % 3 == 1:  # the arrays before the scalars
            m2 = (
                batch(z=z.tolist()).SerializeToString()
                + batch(t0_ns=t, rate_hz=2000.0).SerializeToString()
            )
        if variant == "order" and i % 3 == 2:  # z before y: the same length, other tags
            m2 = b"".join(
                batch(**kw).SerializeToString()
                for kw in ({"t0_ns": t, "rate_hz": 2000.0}, {"z": z.tolist()}, {"y": y.tolist()})
            )
        if variant == "missing" and i == 11:
            m2 = batch(t0_ns=t, rate_hz=2000.0, y=y.tolist()).SerializeToString()  # no z
        if variant == "unknown":  # unknown varints whose lengths differ, the total the same
            m1 += _unknown(20, 5 if i % 2 else 300) + _unknown(21, 300 if i % 2 else 5)
            m2 += bytes([0xAA, 0x01, 3]) + b"abc"  # field 21, length-delimited
        out += [(TOPIC, max(t, 0), m1), (TOPIC2, max(t, 0), m2)]
        if i % 2 == 0:
            sp = scalar(speed_kmh=250.0)
            sp.header.stamp.sec, sp.header.stamp.nanosec = divmod(max(t, 0), 1_000_000_000)
            out.append(("/vehicle/speed", max(t, 0), sp.SerializeToString()))
        t += int(round(k * 1e9 / 2000.0))
    return out


@pytest.mark.parametrize("variant", [None, "size", "order", "missing", "unknown"])
def test_varied_protobuf_layouts_equal_the_reference(tmp_path, rng, variant, small_blocks):
    path = _write_pb(tmp_path / "v.mcap", _pb_run(rng, variant=variant))
    src = _same(path, _cfg(tmp_path))
    assert src.vectorised > 0


def test_t0_varint_crossing_a_byte_boundary(tmp_path, rng, small_blocks):
    """t0 from below 2**35 ns to above: the message grows by a byte mid-run."""
    msgs = _pb_run(rng, t0=2**35 - 5 * 100_000_000)
    assert len({len(d) for tp, _, d in msgs if tp == TOPIC}) == 2
    src = _same(_write_pb(tmp_path / "b.mcap", msgs), _cfg(tmp_path))
    assert src.vectorised == 60


def test_negative_t0_ten_byte_varints_go_message_by_message(tmp_path, rng, small_blocks):
    msgs = _pb_run(rng, t0=-2_000_000_000)  # the first 10 batches before the epoch
    src = _same(_write_pb(tmp_path / "n.mcap", msgs), _cfg(tmp_path))
    assert 0 < src.vectorised < 60


def test_resent_and_out_of_order_batches_equal_the_reference(tmp_path, rng, small_blocks):
    msgs = _pb_run(rng)
    batches = [m for m in msgs if m[0] == TOPIC]
    msgs.insert(20, batches[4])  # a resend, byte for byte
    msgs.insert(40, batches[12])
    j = msgs.index(batches[20])
    k = msgs.index(batches[21])
    msgs[j], msgs[k] = msgs[k], msgs[j]  # two batches swapped
    src = _same(_write_pb(tmp_path / "r.mcap", msgs), _cfg(tmp_path))
    assert src.ledger.resends.get("bf_y") == 2


def test_a_topic_split_over_many_small_chunks(tmp_path, rng, small_blocks):
    src = _same(_write_pb(tmp_path / "c.mcap", _pb_run(rng), chunk_size=3000), _cfg(tmp_path))
    assert src.vectorised == 60


@pytest.mark.parametrize("bad", ["rate", "garbage", "negative-rate"])
def test_a_bad_message_in_a_window_gives_the_reference_error(tmp_path, rng, bad):
    msgs = _pb_run(rng)
    cls = proto_classes()["AccelBatch"]
    j = [i for i, m in enumerate(msgs) if m[0] == TOPIC2][9]
    if bad == "rate":
        data = cls(t0_ns=msgs[j][1], y=[1.0, 2.0]).SerializeToString()  # rate_hz 0 (absent)
    elif bad == "garbage":
        data = b"\xff\xff\xff"
    else:
        data = cls(t0_ns=msgs[j][1] + 10**9, rate_hz=-5.0, z=[1.0]).SerializeToString()
    msgs[j] = (TOPIC2, msgs[j][1], data)
    path = _write_pb(tmp_path / "e.mcap", msgs)
    cfg = _cfg(tmp_path)
    fast, ref = _read(path, cfg, False), _read(path, cfg, True)
    assert isinstance(ref, str) and "/carbody/floor/accel" in ref
    assert fast == ref


def test_json_batches_out_of_the_typed_layout_equal_the_reference(tmp_path, rng, small_blocks):
    """Nulls, integers and an extra field among typed JSON batches; a resend and a gap."""
    msgs, t = [], T0
    for i in range(30):
        y = np.round(rng.standard_normal(200), 3).tolist()
        body = {"t0_ns": t, "rate_hz": 2000.0, "y": y}
        if i == 5:
            body["y"][3] = None
        if i == 9:
            body["y"] = [int(v * 1000) for v in y]
        if i == 13:
            body["extra"] = {"a": [1, 2]}
        msgs.append((TOPIC, t, json.dumps(body).encode()))
        t += 100_000_000 if i != 20 else 300_000_000
    msgs.insert(17, msgs[12])
    path = write_raw_mcap(tmp_path / "j.mcap", msgs)
    cfg = load_config(
        write_config(
            tmp_path / "one.toml",
            channel_toml("bf_y", f"{TOPIC}:y", "bogie_frame", "g", direction="lateral", bogie=1),
        )
    )
    src = _same(path, cfg)
    assert src.ledger.resends.get("bf_y") == 1


def _compare(fast, ref):
    if isinstance(ref, str) or isinstance(fast, str):
        assert fast == ref
        return
    assert fast[1:3] == ref[1:3]
    assert fast[0].keys() == ref[0].keys()
    for name, blocks in ref[0].items():
        assert len(fast[0][name]) == len(blocks)
        for (t, v, r), (t2, v2, r2) in zip(fast[0][name], blocks, strict=True):
            assert r == r2
            np.testing.assert_array_equal(t, t2)
            np.testing.assert_array_equal(v, v2)


def test_random_byte_changes_in_batches_give_the_reference_result(tmp_path, monkeypatch):
    """A few payload bytes changed at random (tags, lengths, t0, rate, samples): same outcome."""
    monkeypatch.setattr(mcap_reader, "BLOCK_SAMPLES", 1000)
    rng = np.random.default_rng(11)
    base = _pb_run(rng, n=12, size=40)
    cfg = _cfg(tmp_path)
    outcomes = set()
    for trial in range(40):
        msgs = list(base)
        for j in rng.choice([i for i, m in enumerate(msgs) if m[0] != "/vehicle/speed"], 2):
            data = bytearray(msgs[j][2])
            for pos in rng.choice(min(len(data), 40), int(rng.integers(1, 4)), replace=False):
                data[pos] = int(rng.integers(0, 256))
            msgs[j] = (msgs[j][0], msgs[j][1], bytes(data))
        path = _write_pb(tmp_path / f"f{trial}.mcap", msgs)
        fast, ref = _read(path, cfg, False), _read(path, cfg, True)
        _compare(fast, ref)
        outcomes.add(isinstance(ref, str))
    assert outcomes == {True, False}  # both errors and readable damage were exercised


@pytest.mark.parametrize("encoding", ["protobuf", "json"])
def test_a_damaged_chunk_loses_the_same_span_as_the_reference(
    tmp_path, rng, encoding, small_blocks
):
    """Blocks cut inside windows, then a chunk fails its CRC: the same lost seconds both ways."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType

    arrays, scalars = _series(rng, seconds=12.0)
    path = write_mcap_run(
        tmp_path / "d.mcap",
        arrays,
        scalars,
        encoding=encoding,
        compression=CompressionType.NONE,
        chunk_size=48 << 10,
    )
    with open(path, "rb") as fh:
        chunks = sorted(
            make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    assert len(chunks) >= 6
    data = bytearray(path.read_bytes())
    for bad in (chunks[2], chunks[-2]):
        data[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0x10
    path.write_bytes(bytes(data))
    src = _same(path, _cfg(tmp_path))
    assert sum("failed its CRC" in i for i in src.notes.issues) == 2, src.notes.issues
