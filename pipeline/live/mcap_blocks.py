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

from collections.abc import Callable

import numpy as np

from pipeline.config import Config
from pipeline.errors import IngestError
from pipeline.io.base import Block
from pipeline.io.mcap.reader import decoder_factories, message_stamp_ns, parse_source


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
        times: dict[str, list[np.ndarray]] = {}
        values: dict[str, list[np.ndarray]] = {}
        rates: dict[str, float | None] = {}
        for channel, message in records:
            msg = self._decode(channel, message, schema_of)
            self.seen_topics.add(channel.topic)
            for cfg, fld in self._by_topic[channel.topic]:
                t, v, rate = self._samples(cfg, fld, channel.topic, msg, message.log_time)
                times.setdefault(cfg.name, []).append(t)
                values.setdefault(cfg.name, []).append(v * cfg.to_si if cfg.to_si != 1.0 else v)
                rates[cfg.name] = rate
        return [
            Block(name, np.concatenate(times[name]), np.concatenate(values[name]), rates[name])
            for name in times
        ]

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
        for f in self._factories:
            d = f.decoder_for(channel.message_encoding, schema)
            if d is not None:
                return d
        raise IngestError(
            f"{self.path}: topic {channel.topic!r}: unsupported message encoding "
            f"{channel.message_encoding!r}; railvib reads json, protobuf and cdr"
        )

    def _samples(
        self, cfg, fld, topic, msg, log_time
    ) -> tuple[np.ndarray, np.ndarray, float | None]:
        value, parent, found = _field(msg, fld)
        if not found:
            raise IngestError(
                f"{self.path}: channel {cfg.name!r}: field {'.'.join(fld)!r} "
                f"not in messages of topic {topic!r}"
            )
        if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__"):
            stamp = message_stamp_ns(msg)
            t = np.array([stamp if stamp is not None else int(log_time)], dtype=np.int64)
            return t, np.array([_number(value, cfg, fld, topic)]), None
        t0, rate = self._timing(cfg, fld, topic, msg, parent)
        try:
            v = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            v = np.empty((0, 0))
        if v.ndim != 1:
            raise IngestError(
                f"{self.path}: channel {cfg.name!r}: field {'.'.join(fld)!r} on topic {topic!r} "
                "is not a numeric scalar or 1-D array"
            )
        t = t0 + np.rint(np.arange(v.size) * (1e9 / rate)).astype(np.int64)
        return t, v, rate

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
