"""Fuzz cases of the MCAP reader: malformed batch fields, resent batches, damaged chunks, bad schemas.

Promised outcomes (the contract's): exit 2 with one line naming the file, the
topic and the field; or exit 0 with the fault recorded (a damaged chunk's
lost span, resent batches dropped and counted). Never exit 1, never a hang.
Most cases run the reader or ``railvib process`` in-process (neither can hang
on a bounded input); a few run the CLI in a child process under the kit's
timeout.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fuzz_kit import (
    RATE_HZ,
    base_mcap,
    base_signals,
    process,
    quality_issue,
    run_manifest,
    write_base_config,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from railvib_testkit import channel_toml

from pipeline.commands.cli import main
from pipeline.config import load_config
from pipeline.errors import InputError
from pipeline.io.mcap.writer import write_raw_mcap
from pipeline.io.registry import open_run
from pipeline.wide.lane import read_run

TOPIC = "/bogie1/frame/accel"
ONE_CHANNEL = "\n" + channel_toml(
    "bf1_lat", f"{TOPIC}:y", "bogie_frame", "g", direction="lateral", bogie=1
)
N_BATCHES, BATCH = 20, 200  # 2 s of 0.1 s batches at 2 kHz


def _batches(seed: int = 0) -> list[dict]:
    y = base_signals(N_BATCHES * BATCH / RATE_HZ, seed)["bf1"]
    step = int(BATCH * 1e9 / RATE_HZ)
    return [
        {"t0_ns": i * step, "rate_hz": RATE_HZ, "y": y[i * BATCH : (i + 1) * BATCH].tolist()}
        for i in range(N_BATCHES)
    ]


def _write(path: Path, bodies: list[dict | bytes], topic: str = TOPIC) -> Path:
    msgs = []
    for i, b in enumerate(bodies):
        data = b if isinstance(b, bytes) else json.dumps(b).encode()
        msgs.append((topic, i * 100_000_000, data))
    return write_raw_mcap(path, msgs)


def _with(field: str, value: object, at: int = 7) -> list[dict]:
    """The base batches with ``field`` of batch ``at`` set to ``value`` (``y[k]`` for one sample)."""
    bodies = _batches()
    if field.startswith("y["):
        bodies[at]["y"][int(field[2:-1])] = value
    elif field == "header.stamp":
        bodies[at] = {"header": {"stamp": value}, "y": 0.1}
    else:
        bodies[at][field] = value
    return bodies


def _cli(tmp_path: Path, run: Path, capsys, cfg_text: str = ONE_CHANNEL) -> tuple[int, str]:
    cfg = write_base_config(tmp_path / "c.toml", cfg_text)
    argv = ["process", str(run), "--config", str(cfg), "--out", str(tmp_path / "out"), "-q"]
    rc = main([*argv, "--no-report", "--no-rerun"])
    return rc, capsys.readouterr().err


def _refused(rc: int, err: str, *names: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("railvib: error: "), err
    for n in names:
        assert n in lines[0], f"{n!r} not named in: {lines[0]}"
    return lines[0]


MALFORMED = {
    "t0-null": ("t0_ns", None),
    "t0-string": ("t0_ns", "1765000000"),
    "t0-float": ("t0_ns", 700000000.5),
    "t0-bool": ("t0_ns", True),
    "t0-beyond-int64": ("t0_ns", 2**63),
    "t0-far-below-int64": ("t0_ns", -(2**70)),
    "rate-null": ("rate_hz", None),
    "rate-string": ("rate_hz", "2000"),
    "rate-zero": ("rate_hz", 0),
    "rate-negative": ("rate_hz", -2000.0),
    "rate-nan": ("rate_hz", float("nan")),
    "rate-infinite": ("rate_hz", float("inf")),
    "rate-bool": ("rate_hz", True),
    "sample-bool": ("y[3]", True),
    "sample-string": ("y[3]", "0.5"),
    "sample-nested": ("y[3]", [0.1, 0.2]),
    "sample-object": ("y[3]", {"v": 1}),
    "sample-huge-int": ("y[3]", 10**400),
    "samples-nested": ("y", [[0.1, 0.2], [0.3, 0.4]]),
    "samples-string": ("y", "0.1,0.2"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_batch_field_exit_2_naming_file_topic_and_field(tmp_path, capsys, case):
    field, value = MALFORMED[case]
    run = _write(tmp_path / "run.mcap", _with(field, value))
    line = _refused(*_cli(tmp_path, run, capsys), "run.mcap", TOPIC, field.split("[")[0])
    assert not (tmp_path / "out" / "run").exists(), "a refused run leaves no output folder"
    assert "Traceback" not in line


STAMPS = {
    "stamp-null": None,
    "stamp-no-nanosec": {"sec": 1},
    "stamp-no-sec": {"nanosec": 1},
    "stamp-string-sec": {"sec": "1", "nanosec": 0},
    "stamp-float-nanosec": {"sec": 1, "nanosec": 0.5},
}


@pytest.mark.parametrize("case", list(STAMPS))
def test_malformed_header_stamp_exit_2_naming_the_field(tmp_path, capsys, case):
    good = [{"header": {"stamp": {"sec": i, "nanosec": 0}}, "y": 0.1} for i in range(20)]
    good[7]["header"]["stamp"] = STAMPS[case]
    run = _write(tmp_path / "run.mcap", good)
    _refused(*_cli(tmp_path, run, capsys), "run.mcap", TOPIC, "header.stamp")


def test_protobuf_garbage_schema_exit_2_naming_topic_and_schema(tmp_path, capsys):
    from mcap.writer import Writer

    path = tmp_path / "run.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("railvib.AccelBatch", "protobuf", bytes(range(7, 200)))
        cid = w.register_channel(TOPIC, "protobuf", sid)
        for i in range(5):
            w.add_message(cid, log_time=i, data=b"\x08\x01", publish_time=i)
        w.finish()
    _refused(*_cli(tmp_path, path, capsys), "run.mcap", TOPIC, "schema")


def test_array_and_scalar_mixed_on_one_field_exit_2(tmp_path, capsys):
    bodies = _batches()
    bodies[9] = {"t0_ns": bodies[9]["t0_ns"], "rate_hz": RATE_HZ, "y": 0.5}
    run = _write(tmp_path / "run.mcap", bodies)
    _refused(*_cli(tmp_path, run, capsys), "run.mcap", TOPIC, "'y'")


# -- hypothesis: any JSON value in a batch field -----------------------------------------------

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=2)
    ),
    max_leaves=6,
)
#: t0_ns: anything but a valid time far from the run's (a clock jump is the grid's case, not the reader's)
T0 = JSON.filter(
    lambda v: not isinstance(v, int) or isinstance(v, bool) or abs(v) >= 2**63
) | st.integers(600_000_000, 800_000_000)
#: rate_hz: anything but a valid rate far from the samples' (a disagreeing rate is the grid's case)
RATE = JSON.filter(
    lambda v: isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 1e12
) | st.floats(1500.0, 2500.0)
FIELDS = st.one_of(
    st.tuples(st.just("t0_ns"), T0),
    st.tuples(st.just("rate_hz"), RATE),
    st.tuples(st.sampled_from(["y", "y[0]", "y[99]", "y[199]"]), JSON),
    # samples that are numbers of any size, or null: read (null as NaN) or refused as out of range
    st.tuples(
        st.sampled_from(["y[0]", "y[99]", "y[199]"]), st.none() | st.integers() | st.floats()
    ),
)


@pytest.fixture(scope="module")
def one_cfg(tmp_path_factory):
    return load_config(write_base_config(tmp_path_factory.mktemp("cfg") / "c.toml", ONE_CHANNEL))


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(FIELDS)
def test_any_json_value_in_a_batch_field_is_read_or_refused_by_name(one_cfg, field_value):
    field, value = field_value
    cfg = one_cfg
    with tempfile.TemporaryDirectory() as d:
        run = _write(Path(d) / "run.mcap", _with(field, value))
        try:
            read_run(open_run(run, cfg), cfg)
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg and "run.mcap" in msg, msg
            named = TOPIC in msg and repr(field.split("[")[0]).strip("'") in msg
            assert named or "channel 'bf1_lat'" in msg, msg


# -- resent batches ----------------------------------------------------------------------------


def test_five_percent_resent_batches_process_with_the_count_recorded(tmp_path, capsys):
    """A logger resending 5 % of its batches: exit 0, the run as clean, the resends counted."""
    rng = np.random.default_rng(17)
    first = _batches()
    bodies = first + [{**b, "t0_ns": b["t0_ns"] + N_BATCHES * 100_000_000} for b in first]
    dirty = list(bodies)
    picks = sorted(rng.choice(len(bodies) - 3, size=2, replace=False))
    for k, j in enumerate(picks):
        dirty.insert(j + 2 + k, bodies[j])
    run = _write(tmp_path / "run.mcap", dirty)
    rc, err = _cli(tmp_path, run, capsys)
    assert rc == 0 and not err.strip(), err
    row = quality_issue(
        tmp_path / "out", "run", "bf1_lat", f"2 duplicate batches dropped on {TOPIC}"
    )
    assert row["n_samples"] == len(bodies) * BATCH and row["gap_count"] == 0, row
    assert any(
        "2 duplicate batches dropped" in i for i in run_manifest(tmp_path / "out", "run")["issues"]
    )


# -- damaged chunks ----------------------------------------------------------------------------


def _flip_in_chunks(path: Path, seed: int) -> int:
    """Flip one bit at a seeded position inside the file's chunk records; return the byte offset."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    rng = np.random.default_rng(seed)
    ci = chunks[int(rng.integers(len(chunks)))]
    at = ci.chunk_start_offset + 9 + int(rng.integers(ci.chunk_length - 9))
    data = bytearray(path.read_bytes())
    data[at] ^= 1 << int(rng.integers(8))
    path.write_bytes(bytes(data))
    return at


@pytest.fixture(scope="module")
def chunked_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("chunked")
    path = base_mcap(d / "base.mcap", seconds=4.0, chunk_size=8 << 10)
    cfg = load_config(write_base_config(d / "c.toml"))
    return path.read_bytes(), cfg, base_signals(4.0)


@pytest.mark.parametrize("seed", range(16))
def test_seeded_bit_flip_in_a_zstd_chunk_is_salvaged_exactly(tmp_path, chunked_run, seed):
    """Kept samples are exactly the logged ones; what is missing is a recorded damaged chunk."""
    data, cfg, sig = chunked_run
    path = tmp_path / "run.mcap"
    path.write_bytes(data)
    _flip_in_chunks(path, seed)
    src = open_run(path, cfg)
    try:
        blocks = list(src.blocks())
    except InputError as exc:  # only when a channel has nothing intact left
        assert "run.mcap" in str(exc) and "no intact data" in str(exc), exc
        return
    for name, key in (("bf1_lat", "bf1"), ("bf2_lat", "bf2"), ("cb_lat", "cb")):
        t = np.concatenate([b.t_ns for b in blocks if b.channel == name])
        v = np.concatenate([b.values for b in blocks if b.channel == name])
        i = np.rint(t * RATE_HZ / 1e9).astype(int)
        np.testing.assert_array_equal(v, sig[key][i] * 9.80665)
        if i.size < sig[key].size:
            assert any("chunk at byte" in s for s in src.notes.channel_issues.get(name, [])), name
    assert src.notes.issues and all("chunk at byte" in s for s in src.notes.issues), (
        src.notes.issues
    )


def test_bit_flip_through_the_cli_exits_0_with_the_loss_in_quality_and_run_json(tmp_path):
    path = base_mcap(tmp_path / "run.mcap", seconds=6.0, chunk_size=8 << 10)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    mid = chunks[len(chunks) // 2]
    held = {summary.channels[c].topic for c in mid.message_index_offsets}
    data = bytearray(path.read_bytes())
    data[mid.chunk_start_offset + mid.chunk_length // 2] ^= 0x04
    path.write_bytes(bytes(data))
    outcome = process(path, write_base_config(tmp_path / "c.toml"), tmp_path / "out")
    outcome.processed()
    issues = run_manifest(tmp_path / "out", "run")["issues"]
    assert any(
        i.startswith(f"chunk at byte {mid.chunk_start_offset} ") and " lost on " in i
        for i in issues
    )
    names = {"/bogie1/frame/accel": "bf1_lat", "/bogie2/frame/accel": "bf2_lat"}
    names |= {"/carbody/floor/accel": "cb_lat", "/vehicle/speed": "speed"}
    assert held
    for topic in held:  # each channel the chunk held: the loss in words and as a gap
        row = quality_issue(
            tmp_path / "out", "run", names[topic], f"chunk at byte {mid.chunk_start_offset}"
        )
        assert row["gap_count"] >= 1, row


def test_malformed_field_through_the_cli_exits_2_in_one_line(tmp_path):
    from fuzz_kit import run_cli

    run = _write(tmp_path / "run.mcap", _with("t0_ns", None))
    cfg = write_base_config(tmp_path / "c.toml", ONE_CHANNEL)
    out = run_cli(
        "process",
        run,
        "--config",
        cfg,
        "--out",
        tmp_path / "out",
        "-q",
        "--no-report",
        "--no-rerun",
    )
    out.refused("run.mcap", TOPIC, "t0_ns")
