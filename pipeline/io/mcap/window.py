"""Windows of an MCAP read: a topic's batches checked and taken together, on arrays.

The reader takes the messages of the configured topics a window at a time
(up to :data:`WINDOW_MESSAGES` successive messages, never across a damaged
chunk). A topic whose messages in the window all decode as batches in the
railvib layout (:class:`~pipeline.io.mcap.batches.BatchRows`) is checked
with :func:`rows_valid` and its contiguous batches are added by
:func:`add_following` without a Python step per message; everything else (a
scalar topic, a gap, a resend, a rate change, a message that fails a check)
goes through the reader's per-message path, the reference, which raises the
same errors and records the same issues as before.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from pipeline.io.base import Block
from pipeline.io.mcap.batches import BatchRows, Pending, continues
from pipeline.io.mcap.fields import MAX_RATE_HZ, MIN_RATE_HZ
from pipeline.io.mcap.ledger import Ledger

WINDOW_MESSAGES = 4096  # messages held at a time (a few chunks' worth): memory stays bounded
_END_LIMIT = (
    9.2e18  # a batch end closer to the int64 limits (9.22e18 ns) is left to the exact check
)


def windows(records: Iterable) -> Iterator[list | object]:
    """``records`` (message tuples and other records) as lists of successive message tuples.

    Any other record (a :class:`~pipeline.io.mcap.chunks.Damage`) ends the
    window before it and is yielded alone, in its place.
    """
    buf: list = []
    for rec in records:
        if isinstance(rec, tuple):
            buf.append(rec)
            if len(buf) >= WINDOW_MESSAGES:
                yield buf
                buf = []
            continue
        if buf:
            yield buf
            buf = []
        yield rec
    if buf:
        yield buf


def rows_valid(rows: BatchRows) -> bool:
    """True when every batch passes the reader's field checks (rate range, batch end in int64).

    ``t0`` is an int64 column, so within range. False sends the window to
    the per-message path, whose checks then name the field.
    """
    rate = rows.rate
    if not (np.isfinite(rate) & (rate >= MIN_RATE_HZ) & (rate <= MAX_RATE_HZ)).all():
        return False
    t0 = rows.t0.astype(np.float64)
    for sizes in rows.sizes.values():
        end = t0 + np.maximum(sizes - 1, 0) * 1e9 / rate
        if not (np.abs(end) < _END_LIMIT).all():
            return False
    return True


def _take(
    p: Pending, name: str, rows: BatchRows, field: str, datas: list, span: tuple, ledger: Ledger
) -> None:
    """Add batches ``span`` = (start, stop) of ``rows`` to ``p``, as the reader does one by one."""
    s, f = span
    if f <= s:
        return
    vals, sizes = rows.arrays[field], rows.sizes[field]
    ledger.remember_many(name, rows.t0[s:f], datas[s:f])
    # first the first batch (it pops a damaged chunk's open span), then the last (it sets the end)
    for i in (s, f - 1) if f - 1 > s else (s,):
        t, rate = int(rows.t0[i]), float(rows.rate[i])
        ledger.sample(name, t, t + int(round(int(sizes[i]) * 1e9 / rate)))
    p.add_batches(vals[s:f], int(sizes[s:f].sum()))


def add_following(
    name: str,
    to_si: float,
    p: Pending | None,
    rows: BatchRows,
    field: str,
    datas: list,
    ledger: Ledger,
    block_samples: int,
) -> tuple[Pending, list[Block], int]:
    """Add the leading batches of ``rows`` that continue ``p`` (a batch channel's, or None).

    By the rule :meth:`~pipeline.io.mcap.batches.Pending.follows` applies
    batch by batch (:func:`~pipeline.io.mcap.batches.continues`), with a block cut after the
    batch that brings the pending samples to ``block_samples``.

    Returns
    -------
    (Pending, list of Block, int)
        The channel's pending samples, the blocks cut, and how many batches
        were taken; the reader takes the rest one by one.
    """
    vals, sizes = rows.arrays[field], rows.sizes[field]
    k = len(vals)
    fresh = p is None
    if p is None:
        p = Pending(int(rows.t0[0]), float(rows.rate[0]))
    same = rows.rate == p.rate
    stop = k if same.all() else int(np.argmin(same))
    cs = np.concatenate(([0], np.cumsum(sizes)))
    tf = rows.t0.astype(np.float64)
    out: list[Block] = []
    s = 0
    while s < stop:
        before = p.n + (cs[s:stop] - cs[s])  # samples pending before each batch
        after = before + sizes[s:stop]
        cut = np.flatnonzero(after >= block_samples)
        e = s + int(cut[0]) if cut.size else stop - 1  # last batch of this block
        follow = continues(tf[s : e + 1], p.t0, p.rate, before[: e - s + 1])
        if fresh and s == 0:
            follow[0] = True  # a channel's first batch starts its run
        if not follow.all():
            f = s + int(np.argmin(follow))
            _take(p, name, rows, field, datas, (s, f), ledger)
            return p, out, f
        _take(p, name, rows, field, datas, (s, e + 1), ledger)
        if cut.size:
            out.append(p.block(name, to_si))
        s = e + 1
    return p, out, s
