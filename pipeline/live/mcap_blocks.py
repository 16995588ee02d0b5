"""Messages of a growing MCAP file to :class:`~pipeline.io.base.Block` objects, the reader's rules.

The reading rules are the MCAP reader's (:mod:`pipeline.io.mcap.reader`):
``TOPIC:FIELD`` sources split by its :func:`~pipeline.io.mcap.reader.parse_source`,
messages decoded by its decoder factories (json, protobuf, cdr), an array
FIELD timed by the ``t0_ns`` and ``rate_hz`` beside it (else at the message's
top level), a scalar FIELD by ``header.stamp`` (the reader's
:func:`~pipeline.io.mcap.reader.message_stamp_ns`), else the log time.
Samples are converted to SI with the channel's unit. What the watcher adds:
the messages arrive a chunk at a time, so the samples of one poll are joined
into one block per channel.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np

from pipeline.config import Config
from pipeline.errors import IngestError
from pipeline.io.base import Block
from pipeline.io.mcap.reader import decoder_factories, message_stamp_ns, parse_source


def json_loads(data: bytes) -> object:
    """The reader's ``json.loads``, by orjson (7x faster on sample arrays: the live lane's
    largest cost); a message orjson refuses (``NaN`` tokens, which json accepts) by json."""
    import orjson

    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)


def _field(msg: object, path: tuple[str, ...]) -> tuple[object, object, bool]:
    """(value at the dotted ``path``, its parent, found) in a decoded message."""
    parent, obj = msg, msg
    for part in path:
        parent = obj
        if isinstance(obj, dict):
            if part not in obj:
                return None, parent, False
            obj = obj[part]
        elif hasattr(obj, part):
            obj = getattr(obj, part)
        else:
            return None, parent, False
    return obj, parent, True


def _lookup(holder: object, key: str) -> object | None:
    return holder.get(key) if isinstance(holder, dict) else getattr(holder, key, None)


class BlockMaker:
    """Decode messages of the configured topics and gather each channel's samples.

    Parameters
    ----------
    path : path
        The file (for messages).
    cfg : Config
        The channels, their sources and units.
    """

    def __init__(self, path, cfg: Config) -> None:
        self.path = path
        self._by_topic: dict[str, list[tuple[object, tuple[str, ...]]]] = {}
        for ch in cfg.channels:
            topic, fld = parse_source(ch)
            self._by_topic.setdefault(topic, []).append((ch, fld))
        self._factories = decoder_factories()
        self._decoders: dict[int, Callable[[bytes], object]] = {}
        self.seen_topics: set[str] = set()

    @property
    def topics(self) -> list[str]:
        return list(self._by_topic)

    def blocks(self, records: list[tuple[object, object]], schema_of) -> list[Block]:
        """One block per channel with the samples of ``records`` ((channel, message) pairs)."""
        parts: dict[str, _Parts] = {}
        for channel, message in records:
            msg = self._decode(channel, message, schema_of)
            self.seen_topics.add(channel.topic)
            for cfg, fld in self._by_topic[channel.topic]:
                p = parts.get(cfg.name)
                if p is None:
                    p = parts[cfg.name] = _Parts(cfg.to_si)
                self._samples(p, cfg, fld, channel.topic, msg, message.log_time)
        return [p.block(name) for name, p in parts.items()]

    def _decode(self, channel, message, schema_of) -> object:
        decode = self._decoders.get(channel.id)
        if decode is None:
            decode = self._decoders[channel.id] = self._decoder(channel, schema_of(channel))
        try:
            return decode(message.data)
        except Exception as exc:  # a decoder's own error type varies by encoding
            raise IngestError(
                f"{self.path}: topic {channel.topic!r}: cannot decode "
                f"{channel.message_encoding} message: {exc}"
            ) from None

    def _decoder(self, channel, schema) -> Callable[[bytes], object]:
        if channel.message_encoding == "json":
            return json_loads
        for f in self._factories:
            d = f.decoder_for(channel.message_encoding, schema)
            if d is not None:
                return d
        raise IngestError(
            f"{self.path}: topic {channel.topic!r}: unsupported message encoding "
            f"{channel.message_encoding!r}; railvib reads json, protobuf and cdr"
        )

    def _samples(self, parts: _Parts, cfg, fld, topic, msg, log_time) -> None:
        value, parent, found = _field(msg, fld)
        if not found:
            raise IngestError(
                f"{self.path}: channel {cfg.name!r}: field {'.'.join(fld)!r} "
                f"not in messages of topic {topic!r}"
            )
        if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__"):
            stamp = message_stamp_ns(msg)
            t = stamp if stamp is not None else int(log_time)
            parts.scalar(t, _number(value, cfg, fld, topic))
            return
        t0, rate = self._timing(cfg, fld, topic, msg, parent)
        if not isinstance(value, list):
            try:
                value = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                value = None
            if value is None or value.ndim != 1:
                raise IngestError(
                    f"{self.path}: channel {cfg.name!r}: field {'.'.join(fld)!r} on topic "
                    f"{topic!r} is not a numeric scalar or 1-D array"
                )
        parts.batch(t0, rate, value)

    def _timing(self, cfg, fld, topic, msg, parent) -> tuple[int, float]:
        for holder in (parent, msg):
            t0, rate = _lookup(holder, "t0_ns"), _lookup(holder, "rate_hz")
            if t0 is not None and rate is not None:
                if not float(rate) > 0:
                    raise IngestError(
                        f"{self.path}: channel {cfg.name!r}: message rate_hz={rate} must be positive"
                    )
                return int(t0), float(rate)
        raise IngestError(
            f"{self.path}: channel {cfg.name!r}: array field {'.'.join(fld)!r} on topic "
            f"{topic!r} has no t0_ns and rate_hz beside it"
        )


class _Parts:
    """One channel's samples of one poll: contiguous batches are joined, times made once."""

    __slots__ = ("to_si", "runs", "times", "scalars")

    def __init__(self, to_si: float) -> None:
        self.to_si = to_si
        self.runs: list[list] = []  # [t0_ns, rate_hz, n, [values...]] per contiguous run
        self.times: list[int] = []
        self.scalars: list[float] = []

    def batch(self, t0: int, rate: float, values) -> None:
        if self.runs:
            last = self.runs[-1]
            expected = last[0] + last[2] * 1e9 / last[1]
            if rate == last[1] and abs(t0 - expected) <= 0.25e9 / rate:
                last[3].append(values)
                last[2] += len(values)
                return
        self.runs.append([t0, rate, len(values), [values]])

    def scalar(self, t_ns: int, value: float) -> None:
        self.times.append(t_ns)
        self.scalars.append(value)

    def block(self, name: str) -> Block:
        t_parts, v_parts, rate = [], [], None
        for t0, r, n, vals in self.runs:
            t_parts.append(t0 + np.rint(np.arange(n) * (1e9 / r)).astype(np.int64))
            flat = vals[0] if len(vals) == 1 else [x for v in vals for x in v]
            v_parts.append(np.asarray(flat, dtype=np.float64))
            rate = r
        if self.scalars:
            t_parts.append(np.asarray(self.times, dtype=np.int64))
            v_parts.append(np.asarray(self.scalars, dtype=np.float64))
        t = np.concatenate(t_parts) if len(t_parts) > 1 else t_parts[0]
        v = np.concatenate(v_parts) if len(v_parts) > 1 else v_parts[0]
        if v.ndim != 1 or v.size != t.size:
            raise IngestError(f"channel {name!r}: samples are not numeric scalars or 1-D arrays")
        return Block(name, t, v * self.to_si if self.to_si != 1.0 else v, rate)


def _number(value: object, cfg, fld, topic) -> float:
    if value is None:
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise IngestError(
            f"channel {cfg.name!r}: field {'.'.join(fld)!r} on topic {topic!r} "
            f"is not numeric ({value!r})"
        ) from None
