"""What an MCAP read dropped or lost, in words: damaged chunks' spans and resent batches.

The reader tells the :class:`Ledger` each channel's sample spans as they are
read, each damaged chunk as it is skipped, and each batch it takes. The
ledger then answers two questions:

- how much a damaged chunk cost each channel: the time from the end of the
  channel's last sample before the chunk to its first sample after it (to
  the end of the chunk's span when none follows), in seconds;
- whether a batch is a resend: its channel took a batch with the same
  ``t0_ns`` from a byte-identical message among the last ``window`` batches.

Its issues are worded for ``quality.parquet`` (per channel) and ``run.json``
(per run): "chunk at byte 18327 failed its CRC: 0.21 s lost on 3 channels",
"12 duplicate batches dropped on /bogie1/frame/accel (resent with the same
t0_ns and samples)".
"""

from __future__ import annotations

import numpy as np

from pipeline.io.mcap.chunks import Damage


class Ledger:
    """Losses and resends of one MCAP read.

    Parameters
    ----------
    topics : dict
        Channel name -> its topic.
    window : int
        Batches per channel remembered to recognise a resend.
    """

    def __init__(self, topics: dict[str, str], window: int) -> None:
        self.topics = topics
        self.window = window
        self.damage: list[Damage] = []
        self._open: dict[str, tuple[Damage, int | None]] = {}  # channel -> (damage, last end ns)
        self._last_end: dict[str, int] = {}  # channel -> end of its last sample, ns
        self._last_t: dict[str, int] = {}  # scalar channel -> time of its last sample, ns
        self._sent: dict[str, dict[int, bytes]] = {}  # channel -> t0_ns -> message bytes
        self.resends: dict[str, int] = {}  # channel -> batches dropped as resends

    # -- damaged chunks --------------------------------------------------------------------

    def damaged(self, damage: Damage, channels: list[str]) -> None:
        """A chunk was skipped; ``channels`` may have had samples in it."""
        self.damage.append(damage)
        for name in channels:
            if name not in self._open:
                self._open[name] = (damage, self._last_end.get(name))

    def sample(self, name: str, start_ns: int, end_ns: int) -> None:
        """Channel ``name`` read samples from ``start_ns`` to ``end_ns`` (end exclusive)."""
        if self._open:
            opened = self._open.pop(name, None)
            if opened is not None:
                damage, last = opened
                since = last if last is not None else damage.start_ns
                if since is not None and start_ns > since:
                    damage.lost_s[name] = damage.lost_s.get(name, 0.0) + (start_ns - since) / 1e9
        self._last_end[name] = end_ns

    def scalar(self, name: str, t_ns: int) -> None:
        """Scalar channel ``name`` read a sample at ``t_ns``; it lasts one interval as the last."""
        prev = self._last_t.get(name)
        self._last_t[name] = t_ns
        self.sample(name, t_ns, t_ns + (t_ns - prev if prev is not None and t_ns > prev else 0))

    def _close_open(self) -> None:
        """Channels with no sample after a damaged chunk lost up to the chunk's end."""
        for name, (damage, last) in self._open.items():
            since = last if last is not None else damage.start_ns
            if damage.end_ns is not None and since is not None and damage.end_ns >= since:
                damage.lost_s[name] = (damage.end_ns - since) / 1e9
            else:
                damage.lost_s.setdefault(name, float("nan"))
        self._open.clear()

    # -- resends ---------------------------------------------------------------------------

    def remember(self, name: str, t0_ns: int, data: bytes) -> None:
        """Channel ``name`` took the batch at ``t0_ns`` from the message ``data``."""
        sent = self._sent.setdefault(name, {})
        if t0_ns not in sent:
            sent[t0_ns] = data
            if len(sent) > self.window:
                del sent[next(iter(sent))]  # the oldest: dicts keep insertion order

    def remember_many(self, name: str, t0_ns: np.ndarray, datas: list[bytes]) -> None:
        """:meth:`remember` of successive batches (int64 ``t0_ns``, their messages) in order.

        Batches later than every remembered one, in increasing order (a
        contiguous run), are all new: only the last ``window`` of them stay.
        """
        sent = self._sent.setdefault(name, {})
        rising = t0_ns.size < 2 or bool((np.diff(t0_ns) > 0).all())
        if not rising or (sent and t0_ns.size and int(t0_ns[0]) <= max(sent)):
            for t, data in zip(t0_ns.tolist(), datas, strict=True):
                self.remember(name, t, data)
            return
        keep = max(t0_ns.size - self.window, 0)
        sent.update(zip(t0_ns[keep:].tolist(), datas[keep:], strict=True))
        if len(sent) > self.window:  # the newest `window`, in insertion order, as remember keeps
            self._sent[name] = dict(list(sent.items())[-self.window :])

    def resent(self, name: str, t0_ns: int, data: bytes) -> bool:
        """True (and counted) when the batch repeats a remembered one byte for byte."""
        if self._sent.get(name, {}).get(t0_ns) == data:
            self.resends[name] = self.resends.get(name, 0) + 1
            return True
        return False

    # -- issues ----------------------------------------------------------------------------

    def run_issues(self) -> list[str]:
        """The run-level issues, one per damaged chunk and one per topic with resends."""
        self._close_open()
        out = []
        for d in self.damage:
            lost = [v for v in d.lost_s.values() if v == v and v > 0]
            n = len([v for v in d.lost_s.values() if v != v or v > 0])
            span = f"{max(lost):.3g} s lost" if lost else "data lost"
            out.append(f"chunk at byte {d.offset} {d.reason}: {span} on {n} channel(s)")
        topics: dict[str, int] = {}
        for name, k in self.resends.items():
            topics[self.topics[name]] = max(topics.get(self.topics[name], 0), k)
        out += [self._resend_words(k, t) for t, k in topics.items()]
        return out

    def channel_issues(self) -> list[tuple[str, str]]:
        """(channel, issue) pairs for ``quality.parquet``."""
        self._close_open()
        out = []
        for d in self.damage:
            for name, lost in d.lost_s.items():
                if lost == lost and lost <= 0:
                    continue
                span = f"{lost:.3g} s lost" if lost == lost else "data lost"
                out.append((name, f"chunk at byte {d.offset} {d.reason}: {span}"))
        out += [(n, self._resend_words(k, self.topics[n])) for n, k in self.resends.items()]
        return out

    @staticmethod
    def _resend_words(k: int, topic: str) -> str:
        return f"{k} duplicate batches dropped on {topic} (resent with the same t0_ns and samples)"
