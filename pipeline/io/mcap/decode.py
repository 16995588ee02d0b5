"""Message decoders of MCAP runs: a typed JSON fast path, orjson, protobuf and CDR (ROS 2).

JSON batches in the railvib layout (``t0_ns``, ``rate_hz`` and arrays of
numbers at the top level) are decoded by a :mod:`msgspec` decoder typed for
the fields a topic's channels read: parsing, type checks and the range
checks of :mod:`pipeline.io.mcap.fields` happen in one C pass (about ten
times faster than :func:`json.loads`). A message that does not fit the
typed layout (a scalar message, a nested field, a malformed batch) is
decoded by :mod:`orjson` into plain objects, which the reader checks field
by field so that its error names the field; JSON with ``NaN`` or
``Infinity`` literals (Python's :func:`json.dumps` writes them, strict JSON
parsers refuse them) falls back to :func:`json.loads`.

Protobuf and CDR decoders come from ``mcap-protobuf-support`` and
``mcap-ros2-support``; a schema they cannot parse is reported as
:class:`SchemaError`.
"""

from __future__ import annotations

import json
import keyword
from collections.abc import Callable

from pipeline.io.mcap.fields import INT64_MAX, INT64_MIN, MAX_RATE_HZ, MIN_RATE_HZ

Decoder = Callable[[bytes], object]


class SchemaError(Exception):
    """A channel's schema that its encoding's decoder cannot parse."""


def _typed_batch(fields: tuple[str, ...]) -> tuple[type, object] | None:
    """(struct type, msgspec decoder) of a JSON batch with ``fields``; None when not typeable."""
    import msgspec

    if not fields or any(
        not f.isidentifier() or keyword.iskeyword(f) or f in ("t0_ns", "rate_hz") for f in fields
    ):
        return None
    from typing import Annotated

    t0 = Annotated[int, msgspec.Meta(ge=INT64_MIN, le=INT64_MAX)]
    rate = Annotated[float, msgspec.Meta(ge=MIN_RATE_HZ, le=MAX_RATE_HZ)]
    spec = [("t0_ns", t0), ("rate_hz", rate), *((f, list[float]) for f in dict.fromkeys(fields))]
    cls = msgspec.defstruct("RailvibJsonBatch", spec, module=__name__)
    return cls, msgspec.json.Decoder(cls)


def _plain_json(data: bytes) -> object:
    import orjson

    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)  # NaN / Infinity literals; raises on anything else


class JsonDecoder:
    """Decoder of one JSON topic; ``checked`` is the type of messages whose fields are checked.

    Parameters
    ----------
    fields : tuple of str
        The top-level fields the topic's channels read (the typed fast path
        applies when each is a plain name); empty for none.
    """

    def __init__(self, fields: tuple[str, ...] = ()) -> None:
        typed = _typed_batch(fields)
        self.checked: type | None = typed[0] if typed else None
        self._typed = typed[1] if typed else None
        self._fields = tuple(dict.fromkeys(fields))
        self._first = True

    def batch(self, datas: list[bytes]) -> tuple | None:
        """Many typed batches of the topic at once: (BatchRows, count); None unless all typed.

        Each message is still decoded on its own (a joined buffer would let a
        message that is not one JSON value borrow its neighbour's bytes); the
        saving is the per-message work around the decoder.
        """
        if self._typed is None:
            return None
        import numpy as np

        from pipeline.io.mcap.batches import BatchRows

        dec = self._typed.decode
        try:
            msgs = [dec(d) for d in datas]
        except Exception:  # noqa: BLE001 - a message out of the typed layout: per message
            return None
        self._first = False
        k = len(msgs)
        t0 = np.fromiter([m.t0_ns for m in msgs], np.int64, k)
        rate = np.fromiter([m.rate_hz for m in msgs], np.float64, k)
        arrays = {f: [getattr(m, f) for m in msgs] for f in self._fields}
        sizes = {f: np.fromiter(map(len, a), np.int64, k) for f, a in arrays.items()}
        return BatchRows(t0, rate, arrays, sizes), k

    def __call__(self, data: bytes) -> object:
        if self._typed is not None:
            try:
                msg = self._typed.decode(data)
                self._first = False
                return msg
            except Exception:  # msgspec.DecodeError and ValidationError: read it plainly
                if self._first:  # the topic is not in the batch layout: stop trying
                    self._typed, self.checked = None, None
        self._first = False
        return _plain_json(data)


def _guarded(factory: object, encoding: str, schema: object) -> Decoder | None:
    try:
        return factory.decoder_for(encoding, schema)
    except Exception as exc:  # each schema parser has its own error types
        name = getattr(schema, "name", "?")
        what = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
        raise SchemaError(f"{encoding} schema {name!r} cannot be parsed ({what})") from None


def decoder_for(encoding: str, schema: object, fields: tuple[str, ...] = ()) -> Decoder | None:
    """The decoder of messages in ``encoding`` with ``schema``; None when unsupported.

    Parameters
    ----------
    encoding : str
        The channel's message encoding (``json``, ``protobuf``, ``cdr``).
    schema : mcap.records.Schema or None
        The channel's schema record.
    fields : tuple of str
        Top-level fields read from the topic (for the typed JSON and protobuf
        batch decoders, :mod:`pipeline.io.mcap.protowire`).

    Raises
    ------
    SchemaError
        When the encoding's decoder cannot parse the schema.
    """
    if encoding == "json":
        return JsonDecoder(fields)
    if encoding == "protobuf":
        from mcap_protobuf.decoder import DecoderFactory

        from pipeline.io.mcap.protowire import WireBatchDecoder, wire_layout

        generic = _guarded(DecoderFactory(), encoding, schema)
        layout = wire_layout(schema, fields) if generic is not None else None
        return WireBatchDecoder(generic, layout) if layout else generic
    if encoding == "cdr":
        from mcap_ros2.decoder import DecoderFactory

        return _guarded(DecoderFactory(), encoding, schema)
    return None


class CdrChecked:
    """A CDR decoder that checks, on a channel's first message, that the schema fits the data.

    A ROS 2 message decoded with the wrong schema (float32 fields read from
    float64 data, a field missing) decodes without error into garbage; its
    re-encoding under the same schema is then shorter or longer than the
    message. More than :data:`CDR_PADDING` bytes apart (the alignment padding a
    serializer may add at the end) is a mismatch.
    """

    def __init__(self, decode: Decoder, schema: object) -> None:
        self._decode = decode
        self._schema = schema
        self._checked = False

    def __call__(self, data: bytes) -> object:
        msg = self._decode(data)
        if not self._checked:
            self._checked = True
            n = self._encoded_size(msg)
            if n is not None and not 0 <= len(data) - n <= CDR_PADDING:
                name = getattr(self._schema, "name", "?")
                raise SchemaError(
                    f"message of {len(data)} bytes does not match its schema {name!r} "
                    f"(which reads {n} bytes of it): schema and data types differ"
                )
        return msg

    def _encoded_size(self, msg: object) -> int | None:
        try:
            from mcap_ros2._dynamic import serialize_dynamic

            name = self._schema.name
            encode = serialize_dynamic(name, self._schema.data.decode())[name]
            return len(encode(msg))
        except Exception:  # noqa: BLE001 - cannot re-encode: nothing to compare
            return None


CDR_PADDING = 3  # bytes of end padding a CDR serializer may add (to a 4-byte boundary)
