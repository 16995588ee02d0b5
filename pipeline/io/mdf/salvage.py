"""Damaged MDF4 data blocks: found before reading, left out, their records a recorded gap.

An MDF4 channel group's records live in data blocks (``##DT`` uncompressed,
``##DZ`` deflated), listed by a data list. A bad sector in one of them either
breaks the read (a deflate stream that fails its Adler-32 check) or, worse,
reads silently wrong (a ``##DZ`` header whose sizes changed shifts every
record after it). railvib checks each block of the groups it reads before
reading any: the block header's id and, for a deflated block, that its
payload inflates to the size the header states. A damaged block is removed
from asammdf's block list of the group, so the records before and after it
are read as they are; with a master channel their times jump over the lost
records (a gap the wide lane counts), without one the lost records are
added back to the sample index
(:func:`pipeline.io.resolve.index_past_holes`). Only whole-record
blocks can be left out (a block that splits a record would misalign every
record after it: the file is refused then).

The check inflates every deflated block of the groups read once more: 0.9 s
for 10 min of six 2 kHz channels (67 MB of records) against 2.3 s to read
them, measured on the 2-core development machine; uncompressed blocks cost
one 24-byte header read each.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

#: asammdf's block types (``asammdf.blocks.v4_constants``): DT, DZ deflate, DZ transposed
_DT, _DZ_DEFLATE, _DZ_TRANSPOSED = 0, 1, 2
_HEADER = {_DT: (24, b"##DT"), _DZ_DEFLATE: (48, b"##DZ"), _DZ_TRANSPOSED: (48, b"##DZ")}


@dataclass(frozen=True)
class LostBlock:
    """A data block left out of a channel group."""

    group: int
    index: int  # its place in the group's block list
    at_record: int  # index of its first record (records of the intact blocks before it)
    records: int
    byte: int  # file offset of its block header
    why: str


def block_damage(fh, info) -> str | None:
    """Why the data block ``info`` (an asammdf ``DataBlockInfo``) is damaged, None when intact."""
    if info.block_type not in _HEADER:
        return None  # a block kind railvib does not check (asammdf reads it as it can)
    size, tag = _HEADER[info.block_type]
    fh.seek(info.address - size)
    head = fh.read(size)
    if head[:4] != tag:
        return f"its block id {head[:4]!r} is no data block id ({tag.decode()} expected)"
    if info.block_type == _DT:
        return None
    fh.seek(info.address)
    payload = fh.read(info.compressed_size or 0)
    try:
        data = zlib.decompress(payload)
    except zlib.error as exc:
        return f"its deflate stream fails ({exc})"
    if len(data) != info.original_size:
        return f"it inflates to {len(data)} bytes, not the {info.original_size} its header states"
    return None


def damaged_blocks(path: Path, mdf, groups: list[int]) -> list[LostBlock]:
    """The damaged data blocks of ``groups`` of the open ``mdf`` (read from ``path``).

    A lost block's record count is the group's record count less the intact
    blocks' records when it is the group's only damaged block (its own header
    may be what was damaged), else the size its header states.

    Raises
    ------
    ValueError
        An intact block of a group with a damaged one holds no whole number of
        records (leaving the damaged one out would misalign the rest).
    """
    if not str(mdf.version).startswith("4"):
        return []  # MDF 3 data blocks carry no block id to check
    out = []
    with open(path, "rb") as fh:
        for g in groups:
            out += _group_damage(fh, mdf, g)
    return out


def _group_damage(fh, mdf, g: int) -> list[LostBlock]:
    grp = mdf.groups[g]
    cg = grp.channel_group
    rec = int(cg.samples_byte_nr + cg.invalidation_bytes_nr)
    bad: list[tuple[int, str]] = []
    intact: list[int] = []  # records of each intact block, in order
    for i, info in enumerate(grp.data_blocks):
        why = block_damage(fh, info)
        if why is None:
            intact.append(int(info.original_size or 0))
        else:
            bad.append((i, why))
    if not bad:
        return []
    if rec == 0 or any(n % rec for n in intact):
        raise ValueError(
            f"channel group {g}: its data blocks do not hold whole {rec}-byte records, so a "
            f"damaged one ({bad[0][1]}) cannot be left out"
        )
    out, at, k = [], 0, 0
    lost_total = int(cg.cycles_nr) - sum(intact) // rec
    for i, info in enumerate(grp.data_blocks):
        if k < len(bad) and bad[k][0] == i:
            n = lost_total if len(bad) == 1 else int(info.original_size or 0) // rec
            head = _HEADER[info.block_type][0]
            out.append(LostBlock(g, i, at, max(n, 0), info.address - head, bad[k][1]))
            k += 1
        else:
            at += int(info.original_size or 0) // rec
    return out


def leave_out(mdf, lost: list[LostBlock]) -> None:
    """Remove the ``lost`` blocks from the open ``mdf``'s block lists (asammdf reads the rest)."""
    for lb in sorted(lost, key=lambda b: -b.index):
        del mdf.groups[lb.group].data_blocks[lb.index]


def lost_issue(lb: LostBlock, rate_hz: float | None, n_channels: int) -> str:
    """The run issue of one damaged data block: where, why, how much was lost."""
    span = f"{lb.records} records"
    if rate_hz:
        span += f" ({lb.records / rate_hz:.3g} s)"
    return (
        f"damaged MDF data block at byte {lb.byte} of channel group {lb.group} ({lb.why}): "
        f"{span} lost on {n_channels} channels; the intact blocks before and after it are "
        "kept, the lost span is a gap"
    )
