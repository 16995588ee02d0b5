"""Streaming placement of timestamped samples on a channel's regular time grid.

The wide lane works on regular grids: sample k of a channel is at
``t0 + k / rate``. :class:`Regridder` takes a channel's blocks in arrival
order and emits the grid samples, with NaN where data is missing, while
counting what was wrong with the timestamps. Its policy, stated once:

- **rate**: the file's stated rate (MCAP ``rate_hz``) when there is one, else
  the median sample interval of the first :data:`RATE_PROBE` samples;
- **regular samples** (every sample within 25 % of an interval of a grid
  point) are placed on their nearest grid point, so nothing is interpolated;
- **irregular sampling** (phones, loggers without hardware clocks): the block
  is resampled to the grid by linear interpolation between neighbouring
  samples, never across an interval longer than :data:`GAP_FACTOR` nominal
  intervals, and the channel's quality records it;
- **gaps** (a missing batch, a timestamp jump) become NaN grid samples and are
  counted with their total duration; NaN cells count as NaN, not as gaps;
- **coarse stamps** (a resolution coarser than the sample interval: regular
  runs of repeated stamps, e.g. 3 decimals at 2 kHz): the times are
  reconstructed from the sample index at the true rate when the stamps are
  those of a constant-rate clock, and the quality table says so; otherwise the
  channel is refused (:mod:`pipeline.dsp.timebase`, the same for every format);
- **clock jumps** (a logger's clock stepped at a GPS sync or a reboot: a
  forward step longer than :data:`CLOCK_JUMP_FORWARD_S`, or a backward one
  longer than :data:`CLOCK_JUMP_BACKWARD_S`, e.g. a reset to 1970) are not
  elapsed time: the timeline is closed up to a :data:`CLOCK_JUMP_GAP_S` gap
  (NaN, so filters restart and no Welch segment spans it), every later
  time is shifted by the same amount on every channel of the run
  (:class:`ClockJumps`), and the quality table records the jump. So no
  array is ever sized from a jumped timestamp;
- **rows slightly out of order** (a block whose backward steps are all within
  :data:`REORDER_INTERVALS` sample intervals and at most
  :data:`REORDER_FRACTION` of its steps, e.g. swapped CSV rows) are put
  back in time order and counted;
- **duplicated or decreasing timestamps** drop the offending sample and are
  counted; when more than :data:`MAX_BACKWARDS_FRACTION` of a channel's
  samples go backwards the input is rejected (the file is not in time order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.dsp.timebase import (
    STATED_RATE_TOLERANCE,
    ClockReconstructor,
    batch_rate_hz,
    coarse_clock,
    retime_batches,
    wants_longer_probe,
)

RATE_PROBE = 256
GAP_FACTOR = 3.0
ON_GRID_TOL = 0.25
MAX_BACKWARDS_FRACTION = 0.01
#: A forward timestamp step longer than this is a clock jump, not a gap, s (bounds a gap's array).
CLOCK_JUMP_FORWARD_S = 600.0
#: A backward timestamp step longer than this is a clock jump (a reset), not disorder, s.
CLOCK_JUMP_BACKWARD_S = 10.0
#: The gap a clock jump is closed up to, s.
CLOCK_JUMP_GAP_S = 1.0
#: Backward steps within this many sample intervals are re-sorted, not dropped.
REORDER_INTERVALS = 4.0
#: Largest fraction of a block's steps that may go backward for the block to be re-sorted.
REORDER_FRACTION = 0.1
#: Samples (or 3 batches) held to check a stated rate against the batches' spacing.
STATED_PROBE = 4096


@dataclass(frozen=True)
class ClockJump:
    """One clock jump: the raw times either side of it and the shift applied after it, ns."""

    before_ns: int
    after_ns: int
    shift_ns: int


class ClockJumps:
    """A run's clock jumps, shared by its channels' regridders.

    The channels of a run share a clock, so they see a jump between (nearly)
    the same raw times; the first channel to meet it fixes the shift and the
    others reuse it, which keeps their samples aligned across the jump.
    """

    def __init__(self) -> None:
        self.jumps: list[ClockJump] = []

    def shift_ns(self, before_ns: int, after_ns: int) -> int:
        """The shift (subtracted from raw times from ``after_ns`` on) that closes the jump, ns."""
        gap = int(CLOCK_JUMP_GAP_S * 1e9)
        for j in self.jumps:
            near = abs(j.before_ns - before_ns) <= 2 * gap and abs(j.after_ns - after_ns) <= 2 * gap
            if near and after_ns - j.shift_ns > before_ns:
                return j.shift_ns
        # whole seconds: every whole-Hz grid maps onto itself, so the channels stay in step
        shift = (after_ns - before_ns - gap) // 1_000_000_000 * 1_000_000_000
        self.jumps.append(ClockJump(before_ns, after_ns, shift))
        return shift


@dataclass(frozen=True)
class Steps:
    """A block's time steps ``dt = diff(t)`` (ns) with their least and largest (inf, -inf if none)."""

    dt: np.ndarray
    lo: float
    hi: float

    @classmethod
    def of(cls, t: np.ndarray) -> Steps:
        """The steps of the times ``t``, ns."""
        dt = np.diff(t)
        if dt.size == 0:
            return cls(dt, math.inf, -math.inf)
        return cls(dt, int(dt.min()), int(dt.max()))


@dataclass
class GridStats:
    """What the regridder saw on one channel's timestamps."""

    n_received: int = 0
    n_duplicate: int = 0
    n_backwards: int = 0
    n_off_grid: int = 0
    n_interpolated_blocks: int = 0
    gap_count: int = 0
    gap_samples: int = 0
    dt_sum_ns: float = 0.0
    dt_count: int = 0
    coarse_time: str | None = None  # how coarse stamps were replaced, in words
    n_reordered: int = 0  # samples put back in time order
    stated_rate: str | None = None  # how a stated rate disagreed with the timestamps, in words
    clock_jumps: list[tuple[int, int]] = field(
        default_factory=list
    )  # (corrected ns before, raw step ns)


class Regridder:
    """Place one channel's samples on its regular grid, block by block.

    Parameters
    ----------
    name : str
        Channel name (for messages).
    rate_hz : float or None
        Nominal rate when known, else measured from the first samples.
    jumps : ClockJumps, optional
        The run's clock jumps, shared by its channels (a private one when omitted).
    """

    def __init__(
        self, name: str, rate_hz: float | None = None, jumps: ClockJumps | None = None
    ) -> None:
        self.jumps = jumps if jumps is not None else ClockJumps()
        self._offset_ns = 0  # subtracted from raw times: the clock jumps closed so far
        self._last_raw: int | None = None
        self.name = name
        self.rate_hz = rate_hz
        self.t0_ns: int | None = None
        self.stats = GridStats()
        self._next = 0  # grid index of the next sample to emit
        self._last_t: int | None = None
        self._last_v = np.nan
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []
        self._n_pending = 0
        self._clock: ClockReconstructor | None = None
        self._stated_hz: float | None = None  # the rate the file states
        self._retime_hz: float | None = None  # the batches' own rate, when the stated one is wrong
        self._stated_probe = False  # holding the first batches to check the stated rate

    @property
    def n_emitted(self) -> int:
        return self._next

    def push(
        self, t_ns: np.ndarray, values: np.ndarray, rate_hz: float | None = None
    ) -> np.ndarray:
        """Add samples; returns the grid samples now complete (possibly empty)."""
        if self.rate_hz is None and rate_hz is not None:
            self.rate_hz = self._stated_hz = float(rate_hz)
            self._stated_probe = True
        if self._stated_probe:  # hold the first batches until the stated rate is checked
            self._pending.append((t_ns, values))
            self._n_pending += t_ns.size
            if len(self._pending) < 3 and self._n_pending < STATED_PROBE:
                return np.empty(0)
            return self._release_stated()
        if self._retime_hz is not None:
            t_ns = retime_batches(t_ns, self._stated_hz, self._retime_hz)
        if self.rate_hz is None:
            self._pending.append((t_ns, values))
            self._n_pending += t_ns.size
            if self._n_pending < RATE_PROBE or self._probe_growing():
                return np.empty(0)
            return self._release()
        return self._place(t_ns, values)

    def _check_stated(self, t: np.ndarray) -> np.ndarray:
        """Check the file's stated rate against its batches' spacing (once); re-time if it must.

        Batches that overlap the next one cannot be: the stated rate is too low,
        and the samples are re-timed at the batches' own rate. Batches that cover
        less than their spacing may have lost samples: kept at the stated rate
        (the rest is gaps) and said so.
        """
        measured = batch_rate_hz(t, self._stated_hz)
        if measured is None or abs(measured / self._stated_hz - 1) <= STATED_RATE_TOLERANCE:
            return t
        snapped = (
            float(round(measured))
            if abs(round(measured) - measured) < 1e-3 * measured
            else measured
        )
        if measured > self._stated_hz:
            self.stats.stated_rate = (
                f"stated rate_hz {self._stated_hz:g} disagrees with the batches' timestamps "
                f"({snapped:.6g} Hz: batches would overlap): timed at {snapped:.6g} Hz"
            )
            self._retime_hz = self.rate_hz = snapped
            return retime_batches(t, self._stated_hz, snapped)
        self.stats.stated_rate = (
            f"batches hold fewer samples than their stated rate_hz {self._stated_hz:g} fills "
            f"({snapped:.6g} Hz from their spacing): kept at the stated rate, the rest is gaps"
        )
        return t

    def _release_stated(self) -> np.ndarray:
        self._stated_probe = False
        t, v = self._joined()
        self._pending.clear()
        self._n_pending = 0
        return self._place(self._check_stated(np.asarray(t, np.int64)), v)

    def finish(self) -> np.ndarray:
        """Emit what is still pending at the end of the stream."""
        if self._stated_probe and self._pending:
            return self._release_stated()
        if self.rate_hz is None and self._pending:
            return self._release()
        return np.empty(0)

    def _probe_growing(self) -> bool:
        """Repeated stamps: hold samples until the probe can tell a coarse clock."""
        if len(self._pending) > 1:
            self._pending = [self._joined()]
        return wants_longer_probe(self._pending[0][0])

    def _joined(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.concatenate([p[0] for p in self._pending])
        v = np.concatenate([p[1] for p in self._pending])
        return t, v

    def _release(self) -> np.ndarray:
        t, v = self._joined()
        self._pending.clear()
        clock = coarse_clock(t, v)  # raises CoarseTimeError on irregular repeats
        if clock is not None:
            self._clock = ClockReconstructor(clock)
            self.rate_hz = clock.rate_hz
            self.stats.coarse_time = clock.describe()
        else:
            self.rate_hz = _measure_rate(t)
        return self._place(t, v)

    def _drop_unordered(self, t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        last = np.iinfo(np.int64).min if self._last_t is None else self._last_t
        prev_max = np.maximum.accumulate(np.concatenate([[last], t[:-1]]))
        keep = t > prev_max
        self.stats.n_duplicate += int(np.count_nonzero(t == prev_max))
        self.stats.n_backwards += int(np.count_nonzero(t < prev_max))
        if keep.all():
            return t, v
        return t[keep], v[keep]

    def _place(self, t: np.ndarray, v: np.ndarray) -> np.ndarray:
        self.stats.n_received += t.size
        t, steps = self._close_jumps(np.asarray(t, np.int64))
        if self._clock is not None:
            t, steps = self._clock.times(t), None
        v = np.asarray(v, np.float64)
        steps = steps or Steps.of(t)
        # the usual block, in strict time order after the last one: nothing to sort or drop
        ordered = t.size > 0 and (self._last_t is None or t[0] > self._last_t) and steps.lo > 0
        if not ordered:
            t, v = self._reorder(t, v)
            t, v = self._drop_unordered(t, v)
            steps = Steps.of(t)
        if t.size == 0:
            return np.empty(0)
        if self.t0_ns is None:
            self.t0_ns = int(t[0])
        self._interval_stats(t, steps)
        if self._continues_exactly(t, steps):
            self._next += t.size  # no gap, no duplicate, nothing off the grid
            self._last_t, self._last_v = int(t[-1]), float(v[-1])
            return v.copy()
        k = (t - self.t0_ns).astype(np.float64)
        k *= self.rate_hz / 1e9
        ki = np.rint(k)
        dev = k - ki
        np.abs(dev, out=dev)
        n_off = int(np.count_nonzero(dev > ON_GRID_TOL))
        self.stats.n_off_grid += n_off
        if n_off:
            out = self._interpolate(k, v)
        else:
            # steps over half an interval between on-grid samples land on distinct grid points
            out = self._direct(ki.astype(np.int64), v, steps.lo > 0.5e9 / self.rate_hz)
        self._last_t, self._last_v = int(t[-1]), float(v[-1])
        return out

    def _continues_exactly(self, t: np.ndarray, steps: Steps) -> bool:
        """The block is stamped at exactly one grid interval, its first sample on the next point.

        Then every sample sits as far from its grid point as the first (to a
        rounding of 1e-16 of its index), so the general placement would find the
        same: grid points ``next, next + 1, ...``, none off the grid.
        """
        if t.size > 1 and not (steps.lo == steps.hi and steps.lo * self.rate_hz == 1e9):
            return False
        k0 = (int(t[0]) - self.t0_ns) * (self.rate_hz / 1e9)
        return round(k0) == self._next and abs(k0 - self._next) < ON_GRID_TOL - 1e-6

    def _close_jumps(self, raw: np.ndarray) -> tuple[np.ndarray, Steps | None]:
        """Raw times with every clock jump closed up (see the module docstring), ns.

        Also returns their :class:`Steps` when no jump was closed in the block
        (a constant offset keeps the steps), else None.
        """
        if raw.size == 0:
            return raw, None
        prev = raw[0] if self._last_raw is None else self._last_raw
        steps = Steps.of(raw)
        first = int(raw[0]) - int(prev)
        fwd, back = int(CLOCK_JUMP_FORWARD_S * 1e9), int(CLOCK_JUMP_BACKWARD_S * 1e9)
        self._last_raw = int(raw[-1])
        if max(first, steps.hi) <= fwd and min(first, steps.lo) >= -back:
            return (raw - self._offset_ns if self._offset_ns else raw), steps
        step = np.concatenate(([first], steps.dt))
        at = np.flatnonzero((step > fwd) | (step < -back))
        shift = np.zeros(raw.size, np.int64)
        for i in at:
            before = int(raw[i - 1]) if i else int(prev)
            s = self._snapped(self.jumps.shift_ns(before, int(raw[i])), int(raw[i]), raw[0])
            shift[i] += s
            self.stats.clock_jumps.append((before - self._offset_ns, int(step[i])))
            self._offset_ns += s
        return raw - (np.cumsum(shift) + (self._offset_ns - int(shift.sum()))), None

    def _snapped(self, shift: int, after_raw: int, first_raw: int) -> int:
        """``shift`` nudged (by under half a sample) to put the sample after the jump on the grid."""
        t0 = self.t0_ns if self.t0_ns is not None else int(first_raw) - self._offset_ns
        k = (after_raw - self._offset_ns - shift - t0) * self.rate_hz / 1e9
        return shift + int(round((k - round(k)) * 1e9 / self.rate_hz))

    def _reorder(self, t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A block whose backward steps are all short put back in time order (stable)."""
        if t.size < 2:
            return t, v
        dt = np.diff(t)
        n_back = int(np.count_nonzero(dt < 0))
        if not n_back or n_back > REORDER_FRACTION * dt.size:
            return t, v  # in order, or not locally disordered (a reversed file is refused)
        if dt.min() < -REORDER_INTERVALS * 1e9 / self.rate_hz:
            return t, v
        order = np.argsort(t, kind="stable")
        self.stats.n_reordered += int(np.count_nonzero(order != np.arange(t.size)))
        return t[order], v[order]

    def _interval_stats(self, t: np.ndarray, steps: Steps) -> None:
        """Add the block's regular sample intervals (its steps, and the step from the last)."""
        nominal = 1e9 / self.rate_hz
        if self._last_t is not None and t[0] - self._last_t < 1.5 * nominal:
            self.stats.dt_sum_ns += float(t[0] - self._last_t)
            self.stats.dt_count += 1
        dt = steps.dt
        if dt.size and steps.hi < 1.5 * nominal:  # every step regular: their sum is the span
            self.stats.dt_sum_ns += float(t[-1] - t[0])
            self.stats.dt_count += int(dt.size)
            return
        regular = dt[dt < 1.5 * nominal]
        self.stats.dt_sum_ns += float(regular.sum())
        self.stats.dt_count += int(regular.size)

    def _direct(self, idx: np.ndarray, v: np.ndarray, distinct: bool = False) -> np.ndarray:
        """Samples on grid points ``idx`` (non-decreasing); ``distinct``: strictly increasing."""
        if distinct and idx[0] == self._next and int(idx[-1]) == self._next + idx.size - 1:
            self._next += idx.size  # contiguous from the next grid point: no gap, no duplicate
            return v.copy()
        keep = idx >= self._next  # a sample rounding onto an already emitted grid point
        if not keep.all():
            self.stats.n_duplicate += int(np.count_nonzero(~keep))
            idx, v = idx[keep], v[keep]
        if idx.size == 0:
            return np.empty(0)
        steps = np.diff(idx, prepend=self._next - 1)
        self.stats.n_duplicate += int(np.count_nonzero(steps == 0))
        jumps = steps[steps > 1] - 1
        self.stats.gap_count += int(jumps.size)
        self.stats.gap_samples += int(jumps.sum())
        n = int(idx[-1]) + 1 - self._next
        if jumps.size == 0 and n == v.size:
            out = v.copy()
        else:
            out = np.full(n, np.nan)
            out[idx - self._next] = v
        self._next += n
        return out

    def _interpolate(self, k: np.ndarray, v: np.ndarray) -> np.ndarray:
        self.stats.n_interpolated_blocks += 1
        if self._last_t is not None:
            k_prev = (self._last_t - self.t0_ns) * (self.rate_hz / 1e9)
            k = np.concatenate([[k_prev], k])
            v = np.concatenate([[self._last_v], v])
        g = np.arange(self._next, int(np.floor(k[-1])) + 1, dtype=np.float64)
        if g.size == 0:
            return np.empty(0)
        out = np.interp(g, k, v)
        # grid points inside an over-long interval are a gap, not data
        seg = np.searchsorted(k, g, side="right") - 1
        seg = np.clip(seg, 0, k.size - 2) if k.size > 1 else np.zeros_like(seg)
        widths = np.diff(k)[seg] if k.size > 1 else np.full(g.size, np.inf)
        exact = np.isin(g, k)
        in_gap = (widths > GAP_FACTOR) & ~exact
        if in_gap.any():
            out[in_gap] = np.nan
            starts = np.flatnonzero(in_gap & ~np.concatenate([[False], in_gap[:-1]]))
            self.stats.gap_count += int(starts.size)
            self.stats.gap_samples += int(np.count_nonzero(in_gap))
        self._next += g.size
        return out

    def measured_rate_hz(self) -> float:
        """Rate from the mean of the regular sample intervals, Hz."""
        if self.stats.dt_count == 0:
            return float(self.rate_hz or np.nan)
        return 1e9 / (self.stats.dt_sum_ns / self.stats.dt_count)


def _measure_rate(t: np.ndarray) -> float:
    dt = np.diff(np.asarray(t, np.int64))
    dt = dt[dt > 0]
    if dt.size == 0:
        return 1.0  # a single sample: any rate places it; the quality table shows n_samples=1
    return 1e9 / float(np.median(dt))
