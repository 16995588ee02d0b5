"""MCAP runs: ``TOPIC:FIELD`` sources, decoded json, protobuf or cdr (ROS 2) messages.

Reading rules (the contract's):

- a channel's source is ``TOPIC:FIELD`` with FIELD a dotted path into the decoded
  message (``linear_acceleration.y``);
- an array FIELD holds samples spread at the message's ``rate_hz`` from its
  ``t0_ns`` (looked up beside the field first, then at the message's top level);
- a scalar FIELD is timed by ``header.stamp`` (``sec`` + ``nanosec``/``nsec``)
  when the message has one (or a Foxglove-style ``timestamp``), else by the
  message's log time.

Only the configured topics are read, with CRC validation on. Files with a
summary are read through the chunk indexes, one chunk at a time: in file
order when the chunks cover successive time spans (the usual logger layout),
else merged in log-time order by the mcap reader; files without one (or with
a damaged end) are read linearly in file order. A file that ends early (a
logger that lost power) is salvaged up to its last complete record and the
truncation is recorded as a run issue and on every channel.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from pipeline.config import ChannelConfig, Config
from pipeline.errors import IngestError
from pipeline.io.base import Block, RunSource
from pipeline.io.mcap.source import split_topic_field
from pipeline.io.resolve import not_found

BLOCK_SAMPLES = 32768  # samples gathered per channel before a block is emitted


class JsonDecoderFactory:
    """Decoder for ``json`` message encoding (mcap ships none)."""

    def decoder_for(
        self, message_encoding: str, schema: object
    ) -> Callable[[bytes], object] | None:
        return json.loads if message_encoding == "json" else None


def _decoder_factories() -> list[object]:
    from mcap_protobuf.decoder import DecoderFactory as ProtobufFactory
    from mcap_ros2.decoder import DecoderFactory as Ros2Factory

    return [JsonDecoderFactory(), ProtobufFactory(), Ros2Factory()]


@dataclass(frozen=True)
class _Source:
    """One configured channel resolved against the file."""

    cfg: ChannelConfig
    topic: str
    path: tuple[str, ...]


def parse_source(ch: ChannelConfig) -> tuple[str, tuple[str, ...]]:
    """Split ``TOPIC:FIELD`` into the topic and the dotted field path."""
    parts = split_topic_field(ch.source)
    if parts is None:
        raise IngestError(
            f"channel {ch.name!r}: source={ch.source!r} must be 'TOPIC:FIELD' for an MCAP run"
        )
    topic, fld = parts
    return topic, tuple(fld.split("."))


_MISSING = object()


def _get(obj: object, part: str) -> object:
    if isinstance(obj, dict):
        return obj.get(part, _MISSING)
    return getattr(obj, part, _MISSING)


def _resolve(msg: object, path: tuple[str, ...]) -> tuple[object, object]:
    """(value at ``path``, its parent object); ``_MISSING`` where absent."""
    parent, obj = msg, msg
    for part in path:
        parent, obj = obj, _get(obj, part)
        if obj is _MISSING:
            return _MISSING, parent
    return obj, parent


def _is_array(value: object) -> bool:
    return not isinstance(value, str | bytes | dict | int | float | bool) and hasattr(
        value, "__len__"
    )


_STAMP_PATHS = (("header", "stamp"), ("timestamp",))  # ROS 2 / ours; Foxglove schemas
_SEC_NAMES = ("sec", "seconds", "secs")
_NSEC_NAMES = ("nanosec", "nsec", "nanos", "nsecs")


def _first(obj: object, names: tuple[str, ...]) -> object:
    for n in names:
        v = _get(obj, n)
        if v is not _MISSING:
            return v
    return _MISSING


def _stamp_ns(msg: object) -> int | None:
    """A scalar message's time, ns: ``header.stamp`` (ROS 2) or ``timestamp`` (Foxglove).

    Both ``sec``/``nanosec`` (ROS 2), ``sec``/``nsec`` and ``seconds``/``nanos``
    (google.protobuf.Timestamp) spellings are read; None when absent.
    """
    for path in _STAMP_PATHS:
        stamp, _ = _resolve(msg, path)
        if stamp is _MISSING or stamp is None:
            continue
        sec, nsec = _first(stamp, _SEC_NAMES), _first(stamp, _NSEC_NAMES)
        if sec is not _MISSING and nsec is not _MISSING:
            return int(sec) * 1_000_000_000 + int(nsec)
    return None


def _batch_timing(msg: object, parent: object, src: _Source) -> tuple[int, float]:
    for holder in (parent, msg):
        t0, rate = _get(holder, "t0_ns"), _get(holder, "rate_hz")
        if t0 is not _MISSING and rate is not _MISSING:
            rate = float(rate)
            if not rate > 0:
                raise IngestError(
                    f"channel {src.cfg.name!r}: message rate_hz={rate} must be positive"
                )
            return int(t0), rate
    raise IngestError(
        f"channel {src.cfg.name!r}: array field {'.'.join(src.path)!r} on topic {src.topic!r} "
        "has no t0_ns and rate_hz beside it"
    )


def _chunks_in_time_order(chunk_indexes: list) -> bool:
    """True when the chunks, in file order, cover successive, non-overlapping time spans.

    Then reading in file order is reading in log-time order, and the reader's
    cross-chunk merge (a heap over every message) can be skipped; files whose
    chunks overlap in time are merged in log-time order.
    """
    last_end = None
    for ci in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset):
        if last_end is not None and ci.message_start_time < last_end:
            return False
        last_end = ci.message_end_time
    return True


def _iter_chunks_in_file_order(fh, summary, topics: set[str]) -> Iterator[tuple]:
    """(schema, channel, message) of ``topics``, one chunk in memory at a time.

    The mcap reader's own file-order mode queues every chunk before yielding
    (it held ~3x the file in memory for an hour-long log), so chunks are read
    here one by one, in file order, skipping those without a wanted channel.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    wanted = {cid for cid, ch in summary.channels.items() if ch.topic in topics}
    size = os.fstat(fh.fileno()).st_size
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if ci.message_index_offsets and not wanted.intersection(ci.message_index_offsets):
            continue
        if ci.chunk_start_offset + ci.chunk_length > size:
            raise ValueError(
                f"chunk at offset {ci.chunk_start_offset} runs past the end of the file"
            )
        fh.seek(ci.chunk_start_offset + 1 + 8)  # past the opcode and the record length
        chunk = Chunk.read(ReadDataStream(fh))
        for record in breakup_chunk(chunk, validate_crc=True):
            if isinstance(record, Message) and record.channel_id in wanted:
                channel = summary.channels[record.channel_id]
                schema = summary.schemas.get(channel.schema_id) if channel.schema_id else None
                yield schema, channel, record


def _corrupt_errors() -> tuple[type[BaseException], ...]:
    """What the mcap reader's decompressors and record parsers raise on damaged bytes."""
    errs: list[type[BaseException]] = [UnicodeDecodeError, ValueError, MemoryError, OverflowError]
    try:
        import zstandard

        errs.append(zstandard.ZstdError)
    except ImportError:  # pragma: no cover - zstandard comes with mcap
        pass
    errs.append(RuntimeError)  # lz4.frame reports a damaged frame as RuntimeError
    return tuple(errs)


_CORRUPT = _corrupt_errors()


class McapRunSource(RunSource):
    """A run in one MCAP file."""

    kind = "mcap"
    hashes_on_read = True  # blocks() opens the file through open_input

    def __init__(self, path: Path, cfg: Config) -> None:
        super().__init__(path, cfg)
        self._sources = [_Source(c, *parse_source(c)) for c in cfg.channels]
        self._by_topic: dict[str, list[_Source]] = {}
        for s in self._sources:
            self._by_topic.setdefault(s.topic, []).append(s)

    # -- reading ---------------------------------------------------------------------------

    def _messages(self, fh) -> Iterator[tuple[object, object, object]]:
        """(schema, channel, message) of the configured topics; salvage on truncation."""
        from mcap.exceptions import EndOfFile, InvalidMagic, McapError
        from mcap.reader import NonSeekingReader, SeekingReader
        from mcap.stream_reader import CRCValidationError

        topics = list(self._by_topic)
        try:
            summary = SeekingReader(fh, validate_crcs=True).get_summary()
        except InvalidMagic:
            raise IngestError(f"{self.path}: not an MCAP file (bad magic bytes)") from None
        except (McapError, EndOfFile, struct.error, ValueError, OSError):
            summary = None  # no usable summary or footer: read linearly below
        complete = summary is not None and bool(summary.chunk_indexes)
        if complete:
            self._check_topics({c.topic for c in summary.channels.values()})
            if _chunks_in_time_order(summary.chunk_indexes):
                it = _iter_chunks_in_file_order(fh, summary, set(topics))
            else:
                fh.seek(0)
                it = SeekingReader(fh, validate_crcs=True).iter_messages(topics=topics)
        else:
            fh.seek(0)
            it = NonSeekingReader(fh, validate_crcs=True).iter_messages(
                topics=topics, log_time_order=False
            )
        n = 0
        try:
            for rec in it:
                n += 1
                yield rec
        except CRCValidationError as exc:
            raise IngestError(f"{self.path}: corrupt MCAP: {exc}") from None
        except InvalidMagic:
            raise IngestError(f"{self.path}: not an MCAP file (bad magic bytes)") from None
        except (EndOfFile, struct.error, McapError) as exc:
            what = type(exc).__name__ if not str(exc) else str(exc)
            if complete:  # the footer and summary are intact: the file is damaged, not cut short
                raise IngestError(f"{self.path}: corrupt MCAP: {what}") from None
            issue = f"truncated MCAP: salvaged {n} messages before the end of data ({what})"
            self.notes.issues.append(issue)
            self.notes.truncated = True
            for s in self._sources:
                self.notes.channel(s.cfg.name, "file truncated")
        except _CORRUPT as exc:  # damaged compressed data, strings or record lengths
            what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise IngestError(f"{self.path}: corrupt MCAP: {' '.join(what.split())}") from None

    def _check_topics(self, present: set[str]) -> None:
        missing = [s for s in self._sources if s.topic not in present]
        if missing:
            raise not_found(self.path, missing[0].cfg, "topic", missing[0].topic, present)

    def blocks(self) -> Iterator[Block]:
        decoders: dict[int, Callable[[bytes], object]] = {}
        factories = _decoder_factories()
        pending: dict[str, _Pending] = {}
        seen: set[str] = set()
        try:
            fh = self.open_input(self.path)
        except OSError as exc:
            raise IngestError(f"{self.path}: cannot open: {exc.strerror}") from None
        with fh:
            for schema, channel, message in self._messages(fh):
                decode = decoders.get(channel.id)
                if decode is None:
                    decode = decoders[channel.id] = self._decoder(factories, schema, channel)
                try:
                    msg = decode(message.data)
                except Exception as exc:  # a decoder's own error type varies by encoding
                    raise IngestError(
                        f"{self.path}: topic {channel.topic!r}: cannot decode "
                        f"{channel.message_encoding} message: {exc}"
                    ) from None
                seen.add(channel.topic)
                for src in self._by_topic[channel.topic]:
                    blk = self._extract(src, msg, message.log_time, pending)
                    if blk is not None:
                        yield blk
        for name, p in pending.items():
            if p.n:
                yield p.block(name, self._source(name))
        self._check_seen(seen)

    def _source(self, name: str) -> _Source:
        return next(s for s in self._sources if s.cfg.name == name)

    def _check_seen(self, seen: set[str]) -> None:
        for s in self._sources:
            if s.topic not in seen:
                what = (
                    "truncated MCAP with no complete message"
                    if self.notes.truncated
                    else "no messages"
                )
                raise IngestError(
                    f"{self.path}: channel {s.cfg.name!r}: {what} on topic {s.topic!r}"
                )

    def _decoder(self, factories, schema, channel) -> Callable[[bytes], object]:
        for f in factories:
            d = f.decoder_for(channel.message_encoding, schema)
            if d is not None:
                return d
        enc = schema.encoding if schema is not None else "none"
        raise IngestError(
            f"{self.path}: topic {channel.topic!r}: unsupported message encoding "
            f"{channel.message_encoding!r} (schema encoding {enc!r}); "
            "railvib reads json, protobuf and cdr"
        )

    def _extract(
        self, src: _Source, msg: object, log_time: int, pending: dict[str, _Pending]
    ) -> Block | None:
        """Add one message's samples of ``src``; a block when enough have gathered."""
        if len(src.path) == 1:  # the common case, without the generic walk
            get = msg.get if type(msg) is dict else partial(getattr, msg)
            value, parent = get(src.path[0], _MISSING), msg
        else:
            value, parent = _resolve(msg, src.path)
        if value is _MISSING:
            raise IngestError(
                f"{self.path}: channel {src.cfg.name!r}: field {'.'.join(src.path)!r} "
                f"not in messages of topic {src.topic!r}"
            )
        name = src.cfg.name
        p = pending.get(name)
        if _is_array(value):
            t0, rate = _batch_timing(msg, parent, src)
            out = None
            if p is not None and p.n and not p.follows(t0, rate):
                out = p.block(name, src)  # a gap or a new rate: close the contiguous run
                p = None
            if p is None or p.n == 0:
                p = pending[name] = _Pending(t0, rate)
            p.add_batch(value)
        else:
            out = None
            if p is None:
                p = pending[name] = _Pending()
            stamp = _stamp_ns(msg)
            p.add_scalar(stamp if stamp is not None else int(log_time), _as_scalar(value, src))
        if out is None and p.n >= BLOCK_SAMPLES:
            out = p.block(name, src)
        return out


class _Pending:
    """Samples of one channel gathered from successive messages into one block.

    Contiguous array batches (each starting where the previous one ended) are
    joined into one block, so the per-block work downstream is paid once per
    :data:`BLOCK_SAMPLES` samples rather than once per message.
    """

    __slots__ = ("t0", "rate", "vals", "arrays", "n", "times")

    def __init__(self, t0: int | None = None, rate: float | None = None) -> None:
        self.t0 = t0
        self.rate = rate
        self.vals: list[float] = []  # JSON arrays arrive as lists: extending is cheapest
        self.arrays: list[np.ndarray] = []  # protobuf/CDR sequences: one asarray each
        self.n = 0
        self.times: list[int] = []

    def follows(self, t0: int, rate: float) -> bool:
        expected = self.t0 + self.n * 1e9 / self.rate
        return rate == self.rate and abs(t0 - expected) <= 0.25e9 / rate

    def add_batch(self, values: object) -> None:
        if isinstance(values, list) and not self.arrays:
            self.vals.extend(values)
            self.n += len(values)
        else:
            if self.vals:  # keep arrival order if a channel ever mixes the two kinds
                self.arrays.append(np.asarray(self.vals, dtype=np.float64))
                self.vals = []
            arr = np.asarray(values, dtype=np.float64)
            self.arrays.append(arr)
            self.n += arr.size

    def add_scalar(self, t_ns: int, value: float) -> None:
        self.times.append(t_ns)
        self.vals.append(value)
        self.n += 1

    def block(self, name: str, src: _Source) -> Block:
        """The gathered samples as a block in SI units; empties the buffer."""
        if self.arrays:
            if self.vals:
                self.arrays.append(_as_float(self.vals, src))
            vals = np.concatenate(self.arrays) if len(self.arrays) > 1 else self.arrays[0]
            if vals.ndim != 1:
                vals = _as_float(vals, src)  # raises with the channel's name
        else:
            vals = _as_float(self.vals, src)
        if src.cfg.to_si != 1.0:
            vals = vals * src.cfg.to_si
        if self.rate is not None:
            t = self.t0 + np.rint(np.arange(vals.size) * (1e9 / self.rate)).astype(np.int64)
            blk = Block(name, t, vals, self.rate)
            self.t0 = self.t0 + int(round(vals.size * 1e9 / self.rate))
        else:
            blk = Block(name, np.asarray(self.times, dtype=np.int64), vals)
        self.vals, self.arrays, self.times, self.n = [], [], [], 0
        return blk


def _as_float(value: object, src: _Source) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise IngestError(
            f"channel {src.cfg.name!r}: field {'.'.join(src.path)!r} on topic {src.topic!r} "
            "is not numeric"
        ) from None
    if arr.ndim != 1:
        raise IngestError(
            f"channel {src.cfg.name!r}: field {'.'.join(src.path)!r} must be a scalar or a "
            f"1-D array, got shape {arr.shape}"
        )
    return arr


def _as_scalar(value: object, src: _Source) -> float:
    if value is None:
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise IngestError(
            f"channel {src.cfg.name!r}: field {'.'.join(src.path)!r} on topic {src.topic!r} "
            f"is not numeric ({value!r})"
        ) from None


# -- the reading rules, public for pipeline.io.mcap.inspect ----------------------------------


def decoder_factories() -> list[object]:
    """The decoder factories a run is read with (json, protobuf, cdr), in the order tried."""
    return _decoder_factories()


def message_stamp_ns(msg: object) -> int | None:
    """A decoded scalar message's ``header.stamp`` (or ``timestamp``), ns; None without one."""
    return _stamp_ns(msg)
