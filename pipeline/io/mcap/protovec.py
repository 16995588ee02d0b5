"""Protobuf batches of one topic decoded together: one wire template, numpy columns.

A logger writes the batches of a topic with the same wire layout message
after message: the same tags, the same length prefixes, varints of the same
length. :func:`decode_rows` groups a window's messages by length, takes the
first message of each group as a template (read as
:class:`~pipeline.io.mcap.protowire.WireBatchDecoder` reads one message) and
checks every other message against it exactly, with numpy over the stacked
bytes: equal bytes at every tag and length-prefix position, and for each
varint the continuation bit set on all but its last byte. The messages that
match are then read as columns: ``t0_ns`` and ``rate_hz`` from their byte
columns, each packed sample array as a view of the stacked payloads. A
message that does not match is read by the per-message decoder; the values
are the bytes the logger wrote either way, so both paths give the same
numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.io.mcap.batches import BatchRows


@dataclass(frozen=True)
class _Template:
    """The wire layout of one message: where its structure, scalars and arrays lie."""

    fixed: np.ndarray  # byte positions that must equal the template's (tags, lengths)
    cont: np.ndarray  # varint bytes that must have the continuation bit set
    last: np.ndarray  # varint last bytes that must not
    scalars: tuple  # (name, kind, start, end) in wire order (a later one wins)
    arrays: tuple  # (name, dtype, start, length)


def varint(data: bytes, i: int) -> tuple[int, int]:
    """The varint at ``data[i]`` and the index after it; ValueError beyond 10 bytes."""
    b = data[i]
    if b < 0x80:  # one byte: every tag and most lengths of this layout
        return b, i + 1
    out = shift = 0
    while True:
        b = data[i]
        i += 1
        out |= (b & 0x7F) << shift
        if b < 0x80:
            return out, i
        shift += 7
        if shift > 63:
            raise ValueError("varint longer than 10 bytes")


def _varint_end(data: bytes, i: int) -> int:
    """Index after the varint at ``i``; ValueError beyond 9 bytes (10-byte values: per message)."""
    for j in range(i, min(i + 9, len(data))):
        if data[j] < 0x80:
            return j + 1
    raise ValueError("varint too long or truncated for a template")


def template(data: bytes, layout: dict) -> _Template | None:
    """The wire template of ``data`` for ``layout`` (protowire's); None when it has none.

    None where :class:`~pipeline.io.mcap.protowire.WireBatchDecoder` would not
    read the message itself (a wire type the layout does not expect, a
    repeated array field, a truncation) or a varint is 10 bytes long: such
    messages go through the per-message decoder.
    """
    fixed: list[int] = []
    cont: list[int] = []
    last: list[int] = []
    scalars: list = []
    arrays: list = []
    i, n = 0, len(data)
    try:
        while i < n:
            key_end = _varint_end(data, i)
            key, _ = varint(data, i)
            fixed.extend(range(i, key_end))
            i = key_end
            num, wt = key >> 3, key & 7
            spec = layout.get(num)
            if wt == 0:
                end = _varint_end(data, i)
                cont.extend(range(i, end - 1))
                last.append(end - 1)
                if spec is not None and spec[1] not in ("int", "uint"):
                    return None
                if spec is not None:
                    scalars.append((spec[0], spec[1], i, end))
                i = end
            elif wt in (1, 5):
                want = "double" if wt == 1 else "float"
                if spec is not None and spec[1] != want:
                    return None
                if spec is not None:
                    scalars.append((spec[0], spec[1], i, i + (8 if wt == 1 else 4)))
                i += 8 if wt == 1 else 4
            elif wt == 2:
                end = _varint_end(data, i)
                length, _ = varint(data, i)
                fixed.extend(range(i, end))
                i = end
                if spec is not None:
                    if not spec[1].startswith("<") or any(a[0] == spec[0] for a in arrays):
                        return None
                    if length % (8 if spec[1] == "<f8" else 4):
                        return None
                    arrays.append((spec[0], spec[1], i, length))
                i += length
            else:
                return None
    except (IndexError, ValueError):
        return None
    if i != n:
        return None  # the last field runs past the end: the per-message path decides
    as_idx = lambda v: np.asarray(v, dtype=np.intp)  # noqa: E731
    return _Template(as_idx(fixed), as_idx(cont), as_idx(last), tuple(scalars), tuple(arrays))


def _matches(mat: np.ndarray, tpl: _Template) -> np.ndarray:
    """Rows of ``mat`` (stacked messages of the template's length) laid out as the template."""
    ok = (mat[:, tpl.fixed] == mat[0, tpl.fixed]).all(axis=1)
    if tpl.cont.size:
        ok &= (mat[:, tpl.cont] >= 0x80).all(axis=1)
    if tpl.last.size:
        ok &= (mat[:, tpl.last] < 0x80).all(axis=1)
    return ok


def _scalar_column(mat: np.ndarray, kind: str, start: int, end: int) -> np.ndarray:
    """One scalar field of every row: int64 (``int``, ``uint``) or float64 (``double``, ``float``)."""
    cols = mat[:, start:end]
    if kind == "double":
        return np.ascontiguousarray(cols).view("<f8").ravel().astype(np.float64)
    if kind == "float":
        return np.ascontiguousarray(cols).view("<f4").ravel().astype(np.float64)
    out = np.zeros(mat.shape[0], dtype=np.uint64)
    for j in range(end - start):  # at most 9 bytes: 63 bits, the sign never set
        out |= (cols[:, j].astype(np.uint64) & np.uint64(0x7F)) << np.uint64(7 * j)
    return out.view(np.int64)


def _group(mat: np.ndarray, tpl: _Template, names: list[str]) -> tuple:
    """(t0, rate, arrays by name) of the rows of ``mat``, all matching ``tpl``."""
    k = mat.shape[0]
    vals = {"t0_ns": np.zeros(k, np.int64), "rate_hz": np.zeros(k, np.float64)}
    for name, kind, start, end in tpl.scalars:  # proto3 leaves zeros unwritten: absent is 0
        vals[name] = _scalar_column(mat, kind, start, end)
    arrays: dict[str, list] = {}
    for name, dtype, start, length in tpl.arrays:
        block = np.ascontiguousarray(mat[:, start : start + length]).view(dtype)
        if dtype != "<f8":
            block = block.astype(np.float64)
        arrays[name] = list(block)
    for name in names:
        arrays.setdefault(name, [np.empty(0)] * k)
    return vals["t0_ns"], vals["rate_hz"], arrays


def decode_rows(
    datas: list[bytes], layout: dict, names: list[str], one: Callable[[bytes], object], checked
) -> tuple[BatchRows, int] | None:
    """The batches ``datas`` of one topic as columns, and how many were read by template.

    Parameters
    ----------
    datas : list of bytes
        The messages, in arrival order.
    layout, names : dict and list
        The topic's wire layout and array field names (protowire's).
    one : callable
        The per-message decoder, for messages no template matches.
    checked : type
        The type ``one`` returns for a batch in the layout.

    Returns
    -------
    (BatchRows, int) or None
        None when a message is not a batch in the layout (the reader then
        reads the window message by message, as the reference path).
    """
    k = len(datas)
    t0 = np.zeros(k, np.int64)
    rate = np.zeros(k, np.float64)
    arrays: dict[str, list] = {name: [None] * k for name in names}
    lens = np.fromiter(map(len, datas), np.int64, k)
    fast = 0
    for length in np.unique(lens).tolist():
        idx = np.flatnonzero(lens == length)
        first = datas[idx[0]]
        tpl = template(first, layout) if length else None
        if tpl is not None:
            joined = b"".join(datas if idx.size == k else [datas[i] for i in idx])
            mat = np.frombuffer(joined, np.uint8).reshape(-1, length)
            ok = _matches(mat, tpl)
            sel = idx[ok]
            t0[sel], rate[sel], got = _group(mat if sel.size == idx.size else mat[ok], tpl, names)
            if sel.size == k:  # one layout for the whole window: the columns as they come
                arrays = got
            for name in names if sel.size < k else ():
                col = arrays[name]
                for i, a in zip(sel.tolist(), got[name], strict=True):
                    col[i] = a
            fast += int(ok.sum())
            idx = idx[~ok]
        for i in idx.tolist():
            msg = one(datas[i])
            if type(msg) is not checked or not -(2**63) <= msg.t0_ns < 2**63:
                return None
            t0[i], rate[i] = msg.t0_ns, msg.rate_hz
            for name in names:
                arrays[name][i] = getattr(msg, name)
    sizes = {name: np.fromiter(map(len, col), np.int64, k) for name, col in arrays.items()}
    return BatchRows(t0, rate, arrays, sizes), fast
