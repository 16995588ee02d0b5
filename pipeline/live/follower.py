"""The follower of a RUN by its kind: an MCAP file, a CSV file or a directory of CSV files.

A follower has ``poll() -> list[Block]`` (the samples completed since the last
poll, one block per channel), ``ended`` (the run says it is finished: the MCAP
footer), ``bytes_read``, ``unseen_topics()`` and ``close()``.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.config import Config
from pipeline.errors import InputError
from pipeline.io.base import Block
from pipeline.live.mcap_blocks import BlockMaker
from pipeline.live.mcap_follow import McapFollower


class McapLive:
    """A growing MCAP file as blocks: :class:`McapFollower` records through :class:`BlockMaker`."""

    def __init__(self, path: Path, cfg: Config, file=None) -> None:
        self.maker = BlockMaker(path, cfg)  # checks every source is TOPIC:FIELD first
        self.follower = McapFollower(path, self.maker.topics, file=file)

    @property
    def ended(self) -> bool:
        return self.follower.ended

    @property
    def bytes_read(self) -> int:
        return self.follower.file.offset

    def poll(self) -> list[Block]:
        return self.maker.blocks(self.follower.poll(), self.follower.schema_of)

    def unseen_topics(self) -> list[str]:
        return [t for t in self.maker.topics if t not in self.maker.seen_topics]

    def close(self) -> None:
        self.follower.close()


def open_follower(path: str | Path, cfg: Config, replay_speed: float | None = None):
    """The follower for ``path`` (``.mcap``, ``.csv`` or a directory of CSV files).

    Raises
    ------
    InputError
        ``path`` does not exist, is another format, or a channel's source does
        not fit the format.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or directory")
    suffix = p.suffix.lower()
    if replay_speed is not None:
        if suffix != ".mcap":
            raise InputError(f"{p}: --replay plays MCAP files; this is {suffix or 'a directory'}")
        from pipeline.live.replay import PacedFile

        return McapLive(p, cfg, file=PacedFile(p, replay_speed))
    if p.is_file() and suffix == ".mcap":
        return McapLive(p, cfg)
    if p.is_dir() or suffix == ".csv":
        from pipeline.live.csv_follow import CsvLive

        return CsvLive(p, cfg)
    raise InputError(
        f"{p}: railvib watch follows MCAP files and CSV files or folders, not {suffix!r} "
        "(process reads the finished file)"
    )
