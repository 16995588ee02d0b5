"""``railvib inspect`` for MCAP runs: every numeric ``TOPIC:FIELD`` from the summary and a sample.

The summary gives the topics, their schemas, encodings and message counts.
The values come from a bounded sample: for each topic, up to
:data:`CHUNKS_PER_TOPIC` chunks spread over the file (the first and the last
among them) and in each up to :data:`MESSAGES_PER_CHUNK` messages spread over
the chunk, so an hour-long log is listed after decoding a few hundred
messages. A FIELD is listed as the reader takes it (see
:mod:`pipeline.io.mcap.reader`): a numeric array beside ``t0_ns`` and
``rate_hz`` (a batch), or a numeric scalar timed by ``header.stamp`` or the
log time. A file without a usable summary (unchunked, or cut short) is read
linearly: every record is parsed, but still only a thinned sample is decoded.
Sample counts of batch fields are the message count times the sampled
messages' length (exact when every message was decoded).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from pipeline.errors import IngestError
from pipeline.io.inventory import GroupInfo, RunInventory, SourceInfo, ValueStats
from pipeline.io.mcap.chunks import (
    Damage,
    Truncated,
    corrupt_errors,
    damage_reason,
    file_size,
    linear_messages,
    message_types,
    read_indexed_chunk,
    summary_crc_error,
)
from pipeline.io.mcap.decode import SchemaError, decoder_for
from pipeline.io.mcap.fields import FieldError, check_rate_hz, check_samples, check_t0_ns
from pipeline.io.mcap.reader import message_stamp_ns

CHUNKS_PER_TOPIC = 6  # chunks sampled per topic, spread over the file
MESSAGES_PER_CHUNK = 8  # messages decoded per topic and sampled chunk
LINEAR_KEEP = 48  # messages kept per topic when the file must be read linearly
TIMING_FIELDS = ("t0_ns", "rate_hz")
STAMP_ROOTS = ("header", "timestamp")
MAGIC = b"\x89MCAP0\r\n"  # the 8 bytes every MCAP file starts (and ends) with

Sample = list[tuple[int, bytes]]  # (log time ns, message data), in log-time order


def _spread(n: int, k: int) -> list[int]:
    """Up to ``k`` indexes spread evenly over ``range(n)``, first and last included."""
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, min(n, k))}) if n else []


def _open_error(path: Path, exc: BaseException) -> IngestError:
    from mcap.exceptions import InvalidMagic
    from mcap.stream_reader import CRCValidationError

    if isinstance(exc, InvalidMagic):
        return IngestError(f"{path}: not an MCAP file (bad magic bytes)")
    if isinstance(exc, CRCValidationError):
        return IngestError(f"{path}: corrupt MCAP: {exc}")
    what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return IngestError(f"{path}: corrupt MCAP: {' '.join(what.split())}")


def _summary(fh, path: Path):
    """The file's summary, or None when it has none usable (then it is read linearly)."""
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError
    from mcap.reader import SeekingReader

    try:
        summary = SeekingReader(fh, validate_crcs=True).get_summary()
    except InvalidMagic as exc:
        raise _open_error(path, exc) from None
    except (McapError, EndOfFile, struct.error, ValueError, OSError):
        return None
    if summary is None or not summary.chunk_indexes or summary.statistics is None:
        return None
    return None if summary_crc_error(fh) is not None else summary


def _sample_indexed(fh, summary, notes: list[str]) -> dict[int, Sample]:
    """A spread sample of every channel's messages, through the chunk indexes.

    A damaged chunk among those sampled is skipped and noted, as ``process`` skips it.
    """
    order = sorted(
        summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)
    )
    wanted: dict[int, set[int]] = {}  # chunk position in ``order`` -> channels sampled there
    for cid in summary.channels:
        holding = [
            i
            for i, ci in enumerate(order)
            if not ci.message_index_offsets or cid in ci.message_index_offsets
        ]
        for i in _spread(len(holding), CHUNKS_PER_TOPIC):
            wanted.setdefault(holding[i], set()).add(cid)
    out: dict[int, Sample] = {cid: [] for cid in summary.channels}
    size, errors = file_size(fh), corrupt_errors()
    for i in sorted(wanted, key=lambda j: order[j].chunk_start_offset):
        got: dict[int, Sample] = {cid: [] for cid in wanted[i]}
        try:
            records = read_indexed_chunk(fh, order[i], size)
        except errors as exc:
            notes.append(
                f"chunk at byte {order[i].chunk_start_offset} {damage_reason(exc)}: skipped"
            )
            continue
        for m in records:
            if isinstance(m, message_types()) and m.channel_id in got:
                got[m.channel_id].append((m.log_time, m.data))
        for cid, msgs in got.items():
            out[cid] += [msgs[j] for j in _spread(len(msgs), MESSAGES_PER_CHUNK)]
    for msgs in out.values():
        msgs.sort(key=lambda r: r[0])
    return out


def _thin(kept: Sample, stride: int) -> tuple[Sample, int]:
    return (kept[::2], stride * 2) if len(kept) >= 2 * LINEAR_KEEP else (kept, stride)


def _sample_linear(fh, notes: list[str]):
    """(channels, schemas, message counts, samples) from reading every record in file order."""
    channels, schemas, counts, kept, last = {}, {}, {}, {}, {}
    strides: dict[int, int] = {}
    crc_errors: list[str] = []
    for rec in linear_messages(fh, None, crc_errors):
        if isinstance(rec, Truncated):
            what = rec.what
            notes.append(
                f"truncated MCAP: listed {rec.n_messages} messages before the end of data ({what})"
            )
            continue
        if isinstance(rec, Damage):
            notes.append(f"chunk at byte {rec.offset} {rec.reason}: skipped")
            continue
        schema, channel, m = rec
        cid = channel.id
        channels[cid], schemas[channel.schema_id] = channel, schema
        i = counts.get(cid, 0)
        counts[cid] = i + 1
        last[cid] = (m.log_time, m.data)
        if i % strides.setdefault(cid, 1) == 0:
            kept.setdefault(cid, []).append((m.log_time, m.data))
            kept[cid], strides[cid] = _thin(kept[cid], strides[cid])
    notes += [f"corrupt MCAP: {e}" for e in crc_errors]
    samples = {}
    for cid, msgs in kept.items():
        samples[cid] = sorted(set(msgs) | {last[cid]}, key=lambda r: r[0])
    return channels, schemas, counts, samples


# -- fields of decoded messages ----------------------------------------------------------


def _children(obj: object) -> Iterable[tuple[str, object]] | None:
    """Named members of a decoded message: JSON dict, protobuf message or ROS 2 object."""
    if isinstance(obj, dict):
        return obj.items()
    if hasattr(obj, "ListFields") and hasattr(obj, "DESCRIPTOR"):
        # protobuf: the fields set in this message (an unwritten proto3 field reads as 0)
        return ((f.name, v) for f, v in obj.ListFields())
    slots = getattr(type(obj), "__slots__", None)
    if slots and not isinstance(obj, str | bytes):
        return ((n, getattr(obj, n, None)) for n in slots)
    return None


def _is_number(v: object) -> bool:
    return isinstance(v, int | float | np.number) and not isinstance(v, bool)


def _leaves(obj: object, prefix: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], str]]:
    """(path, ``"scalar"`` | ``"array"``) of every numeric member, depth first."""
    for name, v in _children(obj) or ():
        path = (*prefix, name)
        if v is None or _is_number(v):
            yield path, "scalar"
        elif isinstance(v, str | bytes | bool):
            continue
        elif _children(v) is not None:
            yield from _leaves(v, path)
        elif hasattr(v, "__len__") and all(_is_number(x) for x in list(v)[:8]):
            yield path, "array"


def _at(msg: object, path: tuple[str, ...]) -> object:
    for part in path:
        msg = msg.get(part) if isinstance(msg, dict) else getattr(msg, part, None)
        if msg is None:
            return None
    return msg


def _timing_holder(msgs: list[object], path: tuple[str, ...]) -> tuple[str, ...] | None:
    """Where a batch field's ``t0_ns``/``rate_hz`` are: beside it, else at the top level."""
    for holder in (path[:-1], ()):
        if all(_at(msgs[0], (*holder, k)) is not None for k in TIMING_FIELDS):
            return holder
    return None


def _scalar_info(source: str, topic: str, path, decoded, count: int) -> SourceInfo:
    """A scalar field: one sample per message, timed by its stamp, else the log time."""
    st = ValueStats()
    for log_time, msg in decoded:
        stamp = message_stamp_ns(msg)
        v = _at(msg, path)
        st.add(np.array([stamp if stamp is not None else log_time]), np.array([_float(v)]))
    span = st.span_s
    rate = (count - 1) / span if count > 1 and span > 0 else None
    return _info(st, source, topic, "scalar", count, None, rate, span, True)


def _array_info(source: str, topic: str, path, holder, decoded, count: int) -> SourceInfo:
    """A batch field: ``rate_hz`` samples per second from each message's ``t0_ns``."""
    st = ValueStats()
    sizes, rates, t0s = [], [], []
    for _, msg in decoded:
        t0 = check_t0_ns(_at(msg, (*holder, "t0_ns")), ".".join((*holder, "t0_ns")))
        rate = check_rate_hz(_at(msg, (*holder, "rate_hz")), ".".join((*holder, "rate_hz")))
        vals = check_samples(list(_at(msg, path) or ()), ".".join(path))
        st.add(t0 + np.rint(np.arange(vals.size) * 1e9 / rate).astype(np.int64), vals)
        sizes.append(vals.size)
        rates.append(rate)
        t0s.append(t0)
    typical = int(np.median(sizes[:-1])) if len(sizes) > 1 else sizes[-1]
    n = (count - 1) * typical + sizes[-1]
    span = (t0s[-1] - t0s[0]) / 1e9 + max(sizes[-1] - 1, 0) / rates[-1]
    elapsed = (t0s[-1] - t0s[0]) / 1e9
    measured = (n - sizes[-1]) / elapsed if elapsed > 0 else None
    stated = rates[0] if len(set(rates)) == 1 else None
    return _info(st, source, topic, "array", n, stated, measured, span, count == len(decoded))


def _info(st: ValueStats, source, topic, kind, n, stated, measured, span, exact) -> SourceInfo:
    seen = st.info(source, topic, None, kind)
    return SourceInfo(
        **{
            **seen.__dict__,
            "n_samples": n,
            "rate_stated_hz": stated,
            "rate_measured_hz": measured,
            "span_s": span,
            "n_samples_exact": exact,
        }
    )


def _float(v: object) -> float:
    try:
        return math.nan if v is None else float(v)
    except (TypeError, ValueError):
        return math.nan


def _topic_sources(topic: str, decoded: list, count: int) -> tuple[list[SourceInfo], list[str]]:
    """The readable numeric fields of one topic, and notes on the numeric ones it cannot read."""
    paths: dict[tuple[str, ...], str] = {}
    for _, msg in decoded:
        for path, kind in _leaves(msg):
            paths.setdefault(path, kind)
    msgs = [m for _, m in decoded]
    out, notes = [], []
    for path, kind in paths.items():
        if path[-1] in TIMING_FIELDS or path[0] in STAMP_ROOTS and len(path) > 1:
            continue
        source = f"{topic}:{'.'.join(path)}"
        if kind == "scalar":
            out.append(_scalar_info(source, topic, path, decoded, count))
            continue
        holder = _timing_holder(msgs, path)
        if holder is None:
            notes.append(f"{source}: array without t0_ns and rate_hz beside it (not readable)")
            continue
        try:
            out.append(_array_info(source, topic, path, holder, decoded, count))
        except FieldError as exc:
            notes.append(f"{source}: {exc} (not readable: process refuses it)")
    return out, notes


def _topic(path: Path, channel, schema, sample: Sample, count: int):
    """(GroupInfo, sources, notes) of one topic."""
    schema_name = schema.name if schema is not None else None
    try:
        decode = decoder_for(channel.message_encoding, schema)
    except SchemaError as exc:
        raise IngestError(f"{path}: topic {channel.topic!r}: {exc}") from None
    if decode is None:
        note = f"unsupported message encoding {channel.message_encoding!r}"
        return (
            GroupInfo(channel.topic, schema_name, channel.message_encoding, count, 0, 0, note),
            [],
            [],
        )
    decoded = []
    for log_time, data in sample:
        try:
            decoded.append((log_time, decode(data)))
        except Exception as exc:  # a decoder's own error type varies by encoding
            raise IngestError(
                f"{path}: topic {channel.topic!r}: cannot decode "
                f"{channel.message_encoding} message: {exc}"
            ) from None
    sources, notes = _topic_sources(channel.topic, decoded, count) if decoded else ([], [])
    group = GroupInfo(
        channel.topic, schema_name, channel.message_encoding, count, len(decoded), len(sources)
    )
    return group, sources, notes


def inspect_mcap(path: Path) -> RunInventory:
    """Every numeric ``TOPIC:FIELD`` of the MCAP file at ``path`` (see the module docstring)."""
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise IngestError(f"{path}: cannot open: {exc.strerror}") from None
    notes: list[str] = []
    with fh:
        head = fh.read(len(MAGIC))
        if len(head) < len(MAGIC):  # not even the magic: nothing to list, as process refuses it
            raise IngestError(
                f"{path}: not an MCAP file ({len(head)} bytes, shorter than the 8-byte magic)"
            )
        if head != MAGIC:
            raise IngestError(f"{path}: not an MCAP file (bad magic bytes)")
        fh.seek(0)
        summary = _summary(fh, path)
        try:
            if summary is not None:
                channels, schemas = summary.channels, summary.schemas
                counts = summary.statistics.channel_message_counts
                samples = _sample_indexed(fh, summary, notes)
            else:
                channels, schemas, counts, samples = _sample_linear(fh, notes)
        except corrupt_errors() as exc:
            raise _open_error(path, exc) from None
    groups, sources = [], []
    for cid, ch in sorted(channels.items(), key=lambda kv: kv[1].topic):
        schema = schemas.get(ch.schema_id) if ch.schema_id else None
        g, s, n = _topic(path, ch, schema, samples.get(cid, []), counts.get(cid, 0))
        groups.append(g)
        sources += s
        notes += n
    return RunInventory(str(path), "mcap", tuple(groups), tuple(sources), tuple(notes))
