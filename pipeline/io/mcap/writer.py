"""Writer of on-track runs as MCAP, in the layout the MCAP reader reads.

Used by ``railvib simulate``, the sample-data script and the tests: array
fields in batch messages that carry ``t0_ns`` (time of the first sample, ns)
and ``rate_hz``; scalar fields in messages with a ROS-style ``header.stamp``.
Encodings: ``json`` (schema encoding ``jsonschema``) and ``protobuf``
(messages ``railvib.AccelBatch`` / ``railvib.Scalar``, built in code). Files
are written to a temporary name and renamed into place.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.tables import temp_path_beside


@dataclass(frozen=True)
class ArraySeries:
    """Samples of one MCAP topic written as batch messages.

    ``fields`` maps a field name (e.g. ``"y"``) to the samples (one value per
    sample, all the same length) at ``rate_hz`` from ``t0_ns``.
    """

    topic: str
    fields: dict[str, np.ndarray]
    rate_hz: float
    t0_ns: int = 0


@dataclass(frozen=True)
class ScalarSeries:
    """A scalar field of one MCAP topic, one message per sample, timed by header.stamp."""

    topic: str
    field: str
    times_ns: np.ndarray
    values: np.ndarray


# --- protobuf messages --------------------------------------------------------------------


def _proto_file():
    from google.protobuf import descriptor_pb2

    fdp = descriptor_pb2.FileDescriptorProto(
        name="railvib.proto", package="railvib", syntax="proto3"
    )
    F = descriptor_pb2.FieldDescriptorProto
    batch = fdp.message_type.add(name="AccelBatch")
    batch.field.add(name="t0_ns", number=1, type=F.TYPE_INT64, label=F.LABEL_OPTIONAL)
    batch.field.add(name="rate_hz", number=2, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    for i, name in enumerate(("x", "y", "z", "value"), start=3):
        batch.field.add(name=name, number=i, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    stamp = fdp.message_type.add(name="Stamp")
    stamp.field.add(name="sec", number=1, type=F.TYPE_INT64, label=F.LABEL_OPTIONAL)
    stamp.field.add(name="nanosec", number=2, type=F.TYPE_UINT32, label=F.LABEL_OPTIONAL)
    header = fdp.message_type.add(name="Header")
    header.field.add(
        name="stamp",
        number=1,
        type=F.TYPE_MESSAGE,
        type_name=".railvib.Stamp",
        label=F.LABEL_OPTIONAL,
    )
    scalar = fdp.message_type.add(name="Scalar")
    scalar.field.add(
        name="header",
        number=1,
        type=F.TYPE_MESSAGE,
        type_name=".railvib.Header",
        label=F.LABEL_OPTIONAL,
    )
    for i, name in enumerate(
        ("value", "speed_kmh", "speed_ms", "position_km", "position_m"), start=2
    ):
        scalar.field.add(name=name, number=i, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    return fdp


def proto_classes() -> dict[str, type]:
    """Message classes ``AccelBatch`` and ``Scalar`` of the railvib protobuf schema."""
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(_proto_file())
    return {
        name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"railvib.{name}"))
        for name in ("AccelBatch", "Scalar")
    }


PROTO_BATCH_FIELDS = ("x", "y", "z", "value")
PROTO_SCALAR_FIELDS = ("value", "speed_kmh", "speed_ms", "position_km", "position_m")


# --- MCAP ---------------------------------------------------------------------------------


def _batch_schema(fields: Sequence[str]) -> dict:
    props = {"t0_ns": {"type": "integer"}, "rate_hz": {"type": "number"}}
    props.update({f: {"type": "array", "items": {"type": "number"}} for f in fields})
    return {"type": "object", "title": "railvib.AccelBatch", "properties": props}


def _scalar_schema(field_name: str) -> dict:
    stamp = {
        "type": "object",
        "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}},
    }
    return {
        "type": "object",
        "title": "railvib.Scalar",
        "properties": {
            "header": {"type": "object", "properties": {"stamp": stamp}},
            field_name: {"type": "number"},
        },
    }


def _batches(series: ArraySeries, batch_s: float):
    """(t0_ns, {field: chunk}) for each batch message of a series."""
    n = len(next(iter(series.fields.values())))
    step = max(1, int(round(batch_s * series.rate_hz)))
    for i0 in range(0, n, step):
        t0 = series.t0_ns + int(round(i0 * 1e9 / series.rate_hz))
        yield t0, {k: v[i0 : i0 + step] for k, v in series.fields.items()}


def _stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def _mcap_records(arrays, scalars, batch_s):
    """Yield (log_time_ns, kind, index, payload) in log-time order."""
    recs = []
    for i, s in enumerate(arrays):
        if len({len(v) for v in s.fields.values()}) != 1:
            raise InputError(f"topic {s.topic!r}: array fields must have one length")
        for t0, chunk in _batches(s, batch_s):
            recs.append((t0, 0, i, chunk))
    for i, s in enumerate(scalars):
        for t, v in zip(s.times_ns, s.values, strict=True):
            recs.append((int(t), 1, i, float(v)))
    recs.sort(key=lambda r: (r[0], r[1], r[2]))
    return recs


def write_mcap_run(
    path: str | Path,
    arrays: Sequence[ArraySeries],
    scalars: Sequence[ScalarSeries] = (),
    encoding: str = "json",
    batch_s: float = 0.1,
    **writer_options: object,
) -> Path:
    """Write a run as an MCAP file of batch and scalar messages.

    Parameters
    ----------
    path : path
        Output ``.mcap`` file (written atomically).
    arrays, scalars : sequences of ArraySeries and ScalarSeries
        What to write. Array batches are logged at the time of their first sample.
    encoding : {"json", "protobuf"}
        Message encoding.
    batch_s : float
        Duration of one batch message, s.
    **writer_options
        Passed to :class:`mcap.writer.Writer` (``chunk_size``, ``compression``,
        ``use_chunking``, ``use_summary_offsets``, ...) for layout tests.
    """
    if encoding not in ("json", "protobuf"):
        raise InputError(f"encoding={encoding!r} must be 'json' or 'protobuf'")
    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        with open(tmp, "wb") as fh:
            if encoding == "json":
                _write_json_mcap(fh, arrays, scalars, batch_s, writer_options)
            else:
                _write_proto_mcap(fh, arrays, scalars, batch_s, writer_options)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _write_json_mcap(fh, arrays, scalars, batch_s, options) -> None:
    from mcap.writer import Writer

    w = Writer(fh, **options)
    w.start(profile="", library="railvib")
    chan = {}
    for i, s in enumerate(arrays):
        sid = w.register_schema(
            "railvib.AccelBatch", "jsonschema", json.dumps(_batch_schema(list(s.fields))).encode()
        )
        chan[(0, i)] = w.register_channel(s.topic, "json", sid)
    for i, s in enumerate(scalars):
        sid = w.register_schema(
            "railvib.Scalar", "jsonschema", json.dumps(_scalar_schema(s.field)).encode()
        )
        chan[(1, i)] = w.register_channel(s.topic, "json", sid)
    for seq, (t, kind, i, payload) in enumerate(_mcap_records(arrays, scalars, batch_s)):
        if kind == 0:
            msg = {"t0_ns": t, "rate_hz": arrays[i].rate_hz}
            msg.update({k: v.tolist() for k, v in payload.items()})
        else:
            msg = {"header": {"stamp": _stamp(t)}, scalars[i].field: payload}
        w.add_message(
            chan[(kind, i)], log_time=t, data=json.dumps(msg).encode(), publish_time=t, sequence=seq
        )
    w.finish()


def _write_proto_mcap(fh, arrays, scalars, batch_s, options) -> None:
    from mcap_protobuf.writer import Writer

    cls = proto_classes()
    for s in arrays:
        bad = set(s.fields) - set(PROTO_BATCH_FIELDS)
        if bad:
            raise InputError(
                f"topic {s.topic!r}: protobuf batch fields are {PROTO_BATCH_FIELDS}, not {sorted(bad)}"
            )
    for s in scalars:
        if s.field not in PROTO_SCALAR_FIELDS:
            raise InputError(
                f"topic {s.topic!r}: protobuf scalar fields are {PROTO_SCALAR_FIELDS}, not {s.field!r}"
            )
    w = Writer(fh, **options)
    for seq, (t, kind, i, payload) in enumerate(_mcap_records(arrays, scalars, batch_s)):
        if kind == 0:
            msg = cls["AccelBatch"](t0_ns=t, rate_hz=arrays[i].rate_hz)
            for k, v in payload.items():
                getattr(msg, k).extend(v.tolist())
            topic = arrays[i].topic
        else:
            msg = cls["Scalar"]()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            setattr(msg, scalars[i].field, payload)
            topic = scalars[i].topic
        w.write_message(topic, msg, log_time=t, publish_time=t, sequence=seq)
    w.finish()


def write_raw_mcap(
    path: str | Path,
    messages: Sequence[tuple[str, int, bytes]],
    encoding: str = "json",
    **writer_options: object,
) -> Path:
    """Write ready-made message payloads as an MCAP file (for malformed-input tests).

    Parameters
    ----------
    path : path
        Output ``.mcap`` file (written atomically).
    messages : sequence of (topic, log_time_ns, data)
        The messages in the order written; each topic gets one channel in
        ``encoding`` with an empty schema.
    encoding : str
        The channels' message encoding.
    **writer_options
        Passed to :class:`mcap.writer.Writer` (``chunk_size``, ``compression``, ...).
    """
    from mcap.writer import Writer

    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        with open(tmp, "wb") as fh:
            w = Writer(fh, **writer_options)
            w.start(profile="", library="railvib")
            chan: dict[str, int] = {}
            for seq, (topic, t, data) in enumerate(messages):
                if topic not in chan:
                    chan[topic] = w.register_channel(topic, encoding, 0)
                w.add_message(chan[topic], log_time=t, data=data, publish_time=t, sequence=seq)
            w.finish()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
