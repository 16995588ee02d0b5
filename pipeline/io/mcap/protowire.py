"""A typed fast path for protobuf batches: packed sample arrays read straight from the wire.

A protobuf batch in the railvib layout (an integer ``t0_ns``, a floating
``rate_hz`` and packed ``repeated double``/``float`` sample fields, all at the
top level) carries each sample array as one length-delimited run of
little-endian IEEE values. :class:`WireBatchDecoder` walks the message's few
top-level fields and takes each wanted array with :func:`numpy.frombuffer`:
no per-sample Python object is made (the generic path builds the message and
converts its repeated field element by element). The values are the bytes
the logger wrote, so they equal the generic path's exactly.

The fast path applies only when the schema's descriptor says so; any
message it cannot read (an unpacked repeated field, an unknown wire type, a
truncated field) is decoded by the generic decoder instead, which then
raises or returns a message for the reader's field checks.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np

from pipeline.io.mcap.protovec import decode_rows, varint

_SIGNED, _UNSIGNED = {3, 5}, {4, 13}  # int64, int32; uint64, uint32 (plain varints)
_DOUBLE, _FLOAT = 1, 2  # FieldDescriptorProto.Type
_REPEATED = 3  # FieldDescriptorProto.Label


class WireBatch:
    """A protobuf batch read from the wire: ``t0_ns``, ``rate_hz`` and sample arrays by name."""

    __slots__ = ("t0_ns", "rate_hz", "arrays")

    def __init__(self, t0_ns: int, rate_hz: float, arrays: dict[str, np.ndarray]) -> None:
        self.t0_ns = t0_ns
        self.rate_hz = rate_hz
        self.arrays = arrays

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise AttributeError(name) from None


def _layout(descriptor, fields: tuple[str, ...]) -> dict[int, tuple[str, str]] | None:
    """Field number -> (name, kind) of a ``DescriptorProto`` in the batch layout; None if not."""
    by_name = {f.name: f for f in descriptor.field}
    t0, rate = by_name.get("t0_ns"), by_name.get("rate_hz")
    if t0 is None or rate is None or t0.type not in _SIGNED | _UNSIGNED:
        return None
    if rate.type not in (_DOUBLE, _FLOAT) or _REPEATED in (t0.label, rate.label):
        return None
    out = {
        t0.number: ("t0_ns", "int" if t0.type in _SIGNED else "uint"),
        rate.number: ("rate_hz", "double" if rate.type == _DOUBLE else "float"),
    }
    for name in fields:
        f = by_name.get(name)
        if f is None or f.label != _REPEATED or f.type not in (_DOUBLE, _FLOAT):
            return None
        out[f.number] = (name, "<f8" if f.type == _DOUBLE else "<f4")
    return out


class WireBatchDecoder:
    """Decoder of one protobuf topic's batches, falling back to ``generic`` message by message.

    Parameters
    ----------
    generic : callable
        The protobuf decoder of the topic (from ``mcap-protobuf-support``).
    layout : dict
        From :func:`wire_layout`.
    """

    checked = WireBatch

    def __init__(self, generic: Callable[[bytes], object], layout: dict) -> None:
        self._generic = generic
        self._layout = layout
        self._names = [n for n, k in layout.values() if k.startswith("<")]

    def batch(self, datas: list[bytes]) -> tuple | None:
        """Many messages of the topic at once (:func:`pipeline.io.mcap.protovec.decode_rows`)."""
        return decode_rows(datas, self._layout, self._names, self, WireBatch)

    def __call__(self, data: bytes) -> object:
        try:
            got = self._wire(data)
        except (IndexError, ValueError):
            got = None
        return got if got is not None else self._generic(data)

    def _wire(self, data: bytes) -> WireBatch | None:
        vals: dict[str, object] = {}
        arrays: dict[str, np.ndarray] = {}
        i, n = 0, len(data)
        while i < n:
            key, i = varint(data, i)
            num, wt = key >> 3, key & 7
            spec = self._layout.get(num)
            if wt == 0:
                v, i = varint(data, i)
                if spec is not None and spec[1] == "int":
                    vals[spec[0]] = v - (1 << 64) if v >= 1 << 63 else v  # two's complement int64
                elif spec is not None and spec[1] == "uint":
                    vals[spec[0]] = v
                elif spec is not None:
                    return None
            elif wt == 1:
                if spec is not None and spec[1] == "double":
                    vals[spec[0]] = struct.unpack_from("<d", data, i)[0]
                elif spec is not None:
                    return None  # an unpacked repeated double, or an unexpected type
                i += 8
            elif wt == 5:
                if spec is not None and spec[1] == "float":
                    vals[spec[0]] = struct.unpack_from("<f", data, i)[0]
                elif spec is not None:
                    return None
                i += 4
            elif wt == 2:
                length, i = varint(data, i)
                if i + length > n:
                    return None
                if spec is not None and spec[1].startswith("<"):
                    size = 8 if spec[1] == "<f8" else 4
                    if length % size or spec[0] in arrays:
                        return None
                    a = np.frombuffer(data, spec[1], length // size, i)
                    arrays[spec[0]] = a if size == 8 else a.astype(np.float64)
                elif spec is not None:
                    return None
                i += length
            else:
                return None
        for name in self._names:
            arrays.setdefault(name, np.empty(0))
        # proto3 leaves zeros unwritten: absent reads as 0, as the generic decoder reads it
        return WireBatch(vals.get("t0_ns", 0), vals.get("rate_hz", 0.0), arrays)


def wire_layout(schema: object, fields: tuple[str, ...]) -> dict | None:
    """The batch layout of a protobuf ``schema`` (a FileDescriptorSet) for ``fields``; None if not one."""
    if not fields or schema is None:
        return None
    try:
        from google.protobuf import descriptor_pb2

        fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    except Exception:  # noqa: BLE001 - the generic decoder reports a bad schema
        return None
    for f in fds.file:
        for m in f.message_type:  # top-level messages (field protos carry label and type)
            if (f"{f.package}.{m.name}" if f.package else m.name) == schema.name:
                return _layout(m, fields)
    return None
