"""Live hunting alarms: the offline peak-count criterion on the causal lane, decided as data arrive.

:class:`PeakCountWatch` holds the trailing seconds of one channel's causally
band-passed signal (:class:`~pipeline.live.lane.CausalBandpass`) and, after
every new piece, runs the offline criterion's own functions on it
(:func:`~pipeline.analysis.hunting.half_cycle_peaks`: half-cycle peaks with
10 % hysteresis; :func:`~pipeline.analysis.hunting.qualifying_runs`:
``required_peaks`` successive peaks at or above ``peak_threshold_ms2``, runs
broken at gaps). A half-cycle peak exists only once its half-cycle has ended
(the signal crossed the hysteresis band to the other side), so every decision
uses past samples only. Peaks are found once: only the samples since the
start of the newest complete half-cycle are searched again after each piece.

States, per channel and criterion:

``alarm``
    A run of qualifying peaks long enough appears whose first peak is more
    than ``merge_gap_s`` after the end of the previous event (the offline
    merge rule: closer runs are one event). ``t_s`` is the run time of the
    sample that completed the criterion: the first sample past the
    hysteresis band after the run's ``required_peaks``-th qualifying peak.
``clear``
    The event's last qualifying peak is more than ``merge_gap_s`` in the
    past and no run of qualifying peaks that began within ``merge_gap_s`` of
    it is still going (it could still grow into a merged part of the event).
    A run with no complete half-cycle for ``merge_gap_s`` counts as ended (the
    signal went quiet inside the hysteresis band; offline, that half-cycle
    would stay open until the signal crossed again).
    ``t_s`` is when that was decided; ``t_end_s`` the last qualifying peak.

Times of peaks (``t_start_s``, ``t_end_s``) are corrected for the lane's delay
(decimator plus band-pass group delay at the event's frequency), so they
compare with the offline event's start and end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.analysis.hunting import (
    HYSTERESIS_FRACTION,
    dominant_frequency,
    half_cycle_peaks,
    qualifying_runs,
    required_peaks,
)
from pipeline.config import HuntingConfig

#: seconds of band-passed signal kept for an event's frequency
FREQUENCY_WINDOW_S = 20.0
#: longest piece judged at once, s (a catch-up read is judged in steps of this)
STEP_S = 1.0
#: half-cycle peaks kept (the open run and the current event need far fewer)
MAX_PEAKS = 4096


@dataclass
class Decision:
    """One alarm or clear of one channel (times in s of the run)."""

    state: str
    t_s: float
    t_start_s: float
    t_end_s: float
    peak_ms2: float
    frequency_hz: float
    n_cycles: int
    extra: dict = field(default_factory=dict)


class PeakCountWatch:
    """The ``uic515`` / ``gbt5599`` peak count of one channel, incrementally.

    Parameters
    ----------
    hcfg : HuntingConfig
        ``[analysis.hunting]`` (threshold, count, consecutive_peaks, merge_gap_s, band_hz).
    rate_hz : float
        Rate of the band-passed samples fed, Hz.
    t0_s : float
        Run time of the newest raw sample in fed sample 0, s.
    delay_s : callable
        ``delay_s(f_hz)``: the lane's delay at ``f_hz`` (decimator + band-pass), s.
    """

    def __init__(self, hcfg: HuntingConfig, rate_hz: float, t0_s: float, delay_s) -> None:
        self.hcfg = hcfg
        self.fs = float(rate_hz)
        self.t0_s = float(t0_s)
        self.delay_s = delay_s
        self.thr = hcfg.peak_threshold_ms2
        self.hyst = HYSTERESIS_FRACTION * self.thr
        self.n_req = required_peaks(hcfg)
        self.gap = int(round(hcfg.merge_gap_s * self.fs))
        self.n = 0  # samples fed so far
        self.tail = np.empty(0)  # samples from absolute index tail0 on, searched again
        self.tail0 = 0
        self.recent = np.empty(0)  # the last FREQUENCY_WINDOW_S of samples, for frequencies
        self.last_nan = -1  # absolute index of the newest NaN sample
        self.p_idx = np.empty(0, dtype=np.int64)  # complete half-cycle peaks: absolute index,
        self.p_val = np.empty(0)  # signed value,
        self.p_gap = np.empty(0, dtype=bool)  # and whether a gap precedes each
        self._break_at: int | None = None  # a peak after this index starts a new run (quiet)
        self.in_event = False
        self.start = self.end = -(10**15)  # absolute peak indices of the current/last event
        self.peak = 0.0
        self.n_peaks = 0

    def t(self, i: int) -> float:
        """Run time of absolute sample ``i``, s."""
        return self.t0_s + i / self.fs

    def feed(self, y: np.ndarray) -> list[Decision]:
        """Add band-passed samples; the alarms and clears they decide, in order.

        A long piece (a catch-up read) is judged in steps of :data:`STEP_S`,
        so each decision is taken at the sample that allowed it.
        """
        out: list[Decision] = []
        step = max(1, int(STEP_S * self.fs))
        for a in range(0, y.size, step):
            out += self._step(np.asarray(y[a : a + step], dtype=np.float64))
        return out

    def _step(self, y: np.ndarray) -> list[Decision]:
        done = self._add_peaks(y)
        out: list[Decision] = []
        while True:  # an event can end and the next start in the same piece
            found = self._decide(done)
            if not found:
                break
            out += found
        self._prune(self._trailing_run())
        return out

    def _decide(self, done: dict[int, int]) -> list[Decision]:
        """The alarm, extension and clear the peaks so far allow (at most one alarm or clear)."""
        gap = self.p_gap.copy()
        if gap.size:
            gap[0] = True  # peaks dropped before the first kept one: no run reaches past it
        for sp in qualifying_runs(self.p_idx, self.p_val, gap, self.thr, self.n_req):
            if self.in_event and sp.i0 <= self.end + self.gap and sp.i1 >= self.start:
                self._extend(sp)
            elif not self.in_event and sp.i0 > self.end + self.gap:
                return [self._alarm(sp, done)]
        trail = self._trailing_run()
        now = self.n - 1
        if trail is not None and now - self.p_idx[-1] > self.gap:
            # no half-cycle completed for merge_gap_s: the signal has gone quiet, the run is over
            # (offline a half-cycle may span a quiet stretch; live it ends the run)
            trail, self._break_at = None, now
        if self.in_event and now > self.end + self.gap:
            if trail is None or trail > self.end + self.gap:
                return [self._clear(now)]
        return []

    def _add_peaks(self, y: np.ndarray) -> dict[int, int]:
        """Append the peaks ``y`` completes; {peak index: index of the sample completing it}."""
        base = self.n
        self.n += y.size
        self.recent = np.concatenate([self.recent, y])[-int(FREQUENCY_WINDOW_S * self.fs) :]
        self.tail = np.concatenate([self.tail, y])
        # gaps between peaks: in the tail, and the newest one before it (the tail starts after it)
        nans = np.concatenate([[self.last_nan], np.flatnonzero(np.isnan(self.tail)) + self.tail0])
        if np.isnan(y).any():
            self.last_nan = max(self.last_nan, int(np.flatnonzero(np.isnan(y))[-1]) + base)
        idx, val = half_cycle_peaks(self.tail, self.hyst)
        done: dict[int, int] = {}
        if idx.size:
            a_idx = idx + self.tail0
            prev = np.concatenate([[self.p_idx[-1] if self.p_idx.size else -1], a_idx[:-1]])
            gap = np.searchsorted(nans, a_idx) > np.searchsorted(nans, prev, side="right")
            if not self.p_idx.size:
                gap[0] = True
            if self._break_at is not None:  # the quiet stretch the run cannot bridge
                gap |= (prev < self._break_at) & (a_idx > self._break_at)
                self._break_at = None
            for k, p in enumerate(idx):
                nxt = int(idx[k + 1]) if k + 1 < idx.size else self.tail.size
                done[int(a_idx[k])] = _side_change(self.tail, int(p), nxt, self.hyst) + self.tail0
            self.p_idx = np.concatenate([self.p_idx, a_idx])
            self.p_val = np.concatenate([self.p_val, val])
            self.p_gap = np.concatenate([self.p_gap, gap])
            cut = _half_cycle_start(self.tail, int(idx[-1]), self.hyst)
        else:
            cut = 0
        if self.last_nan >= self.tail0 + cut:
            cut = self.last_nan + 1 - self.tail0  # a gap restarts the half-cycles
        if cut > 0:
            self.tail = self.tail[cut:].copy()
            self.tail0 += cut
        return done

    def _alarm(self, sp, done: dict[int, int]) -> Decision:
        k0 = int(np.searchsorted(self.p_idx, sp.i0))
        p = int(self.p_idx[k0 + self.n_req - 1])
        # the event as it stood when decided (the piece may hold later peaks: they extend it)
        self.in_event = True
        self.start, self.end = sp.i0, p
        self.n_peaks = self.n_req
        self.peak = float(np.max(np.abs(self.p_val[k0 : k0 + self.n_req])))
        f = self._frequency(p)
        self._extend(sp)
        d = self.delay_s(f) if math.isfinite(f) else 0.0
        return Decision(
            "alarm",
            t_s=self.t(done.get(p, self.n - 1)),
            t_start_s=self.t(self.start) - d,
            t_end_s=self.t(p) - d,
            peak_ms2=float(np.max(np.abs(self.p_val[k0 : k0 + self.n_req]))),
            frequency_hz=f,
            n_cycles=self.n_req // 2 if self.hcfg.count == "cycles" else self.n_req,
        )

    def _extend(self, sp) -> None:
        k0 = int(np.searchsorted(self.p_idx, sp.i0))
        self.peak = max(self.peak, float(np.max(np.abs(self.p_val[k0 : k0 + sp.n_peaks]))))
        if sp.i1 > self.end:
            new = (self.p_idx >= sp.i0) & (self.p_idx <= sp.i1) & (self.p_idx > self.end)
            self.n_peaks += int(np.count_nonzero(new))
            self.end = sp.i1

    def _clear(self, now: int) -> Decision:
        self.in_event = False
        f = self._frequency(self.end)
        d = self.delay_s(f) if math.isfinite(f) else 0.0
        return Decision(
            "clear",
            t_s=self.t(now),
            t_start_s=self.t(self.start) - d,
            t_end_s=self.t(self.end) - d,
            peak_ms2=self.peak,
            frequency_hz=f,
            n_cycles=self._cycles(),
        )

    def close(self) -> Decision | None:
        """The clear of an event still open when the run ends; None when there is none."""
        if not self.in_event:
            return None
        d = self._clear(self.n - 1)
        d.extra["ended_by"] = "end of run"
        return d

    def _cycles(self) -> int:
        return self.n_peaks // 2 if self.hcfg.count == "cycles" else self.n_peaks

    def _frequency(self, until: int | None = None) -> float:
        """Dominant frequency of the event's samples still in :attr:`recent`, Hz."""
        first = self.n - self.recent.size
        a = max(self.start, first) - first
        b = (until if until is not None else self.n - 1) - first + 1
        if b - a < 8:
            return math.nan
        return dominant_frequency(self.recent[a:b], self.fs, tuple(self.hcfg.band_hz))

    def _trailing_run(self) -> int | None:
        """Absolute index of the first peak of the run of qualifying peaks still open.

        The run is the newest peaks with ``|peak| >= threshold`` that no gap
        breaks; None when the newest peak does not qualify or a gap followed it.
        """
        if not self.p_idx.size or abs(self.p_val[-1]) < self.thr:
            return None
        if self.last_nan > self.p_idx[-1]:
            return None
        not_q = np.flatnonzero(np.abs(self.p_val) < self.thr)
        gaps = np.flatnonzero(self.p_gap)
        k = max(int(not_q[-1]) + 1 if not_q.size else 0, int(gaps[-1]) if gaps.size else 0)
        return int(self.p_idx[k])

    def _prune(self, trail: int | None) -> None:
        """Forget peaks no decision needs (before the open run and the current event)."""
        keep_from = self.n - 1 - self.gap
        if trail is not None:
            keep_from = min(keep_from, trail)
        if self.in_event:
            keep_from = min(keep_from, self.start)
        k = int(np.searchsorted(self.p_idx, keep_from))
        k = max(k, self.p_idx.size - MAX_PEAKS)
        if k > 0:
            self.p_idx, self.p_val, self.p_gap = self.p_idx[k:], self.p_val[k:], self.p_gap[k:]


def _side(x: np.ndarray, hysteresis: float) -> np.ndarray:
    return (x > hysteresis).view(np.int8) - (x < -hysteresis).view(np.int8)


def _side_change(x: np.ndarray, p: int, stop: int, hysteresis: float) -> int:
    """First index after peak ``p`` (before ``stop``) beyond the hysteresis band on the other side."""
    tail = x[p + 1 : stop]
    hit = np.flatnonzero(tail < -hysteresis) if x[p] > 0 else np.flatnonzero(tail > hysteresis)
    return p + 1 + int(hit[0]) if hit.size else max(stop - 1, p)


def _half_cycle_start(x: np.ndarray, p: int, hysteresis: float) -> int:
    """Index of the edge that began the half-cycle holding peak ``p``.

    The first sample on ``p``'s side after the last sample before ``p`` on
    the other side (the hysteresis rule of :func:`half_cycle_peaks`).
    """
    state = _side(x[: p + 1], hysteresis)
    own = 1 if x[p] > 0 else -1
    other = np.flatnonzero(state == -own)
    if not other.size:
        return 0
    after = np.flatnonzero(state[other[-1] + 1 :] == own)
    return int(other[-1] + 1 + after[0])
