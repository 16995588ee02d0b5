"""Anti-alias decimation to the analysis rate, fed block by block.

The analysis rate
-----------------
:data:`DEFAULT_ANALYSIS_RATE_HZ` is 500 Hz. The ISO 2631-1 / EN 12299
weightings (Wb, Wc, Wd, Wk, Wp) include a 100 Hz band-limiting low-pass, so the
analysis lane must be flat to ~100 Hz and resolve the band-limit's roll-off; the
decimator's pass band ends at 0.4 x the output rate (200 Hz at 500 Hz), so the
lowest usable rate is :data:`MIN_ANALYSIS_RATE_HZ` = 250 Hz. 500 Hz is an integer
divisor of the usual raw rates (1, 2, 2.5, 5, 10 kHz: the seed's bogie frames at
2 kHz and axle boxes at 5 kHz), which 400 Hz is not (5000/400 = 12.5). One hour of
ten channels at 500 Hz is 144 MB of float64.
A channel whose rate is not a multiple of the analysis rate is resampled by
the wide lane (:mod:`pipeline.wide.lane`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.dsp.checks import as_1d, check_rate
from pipeline.dsp.gaps import runs_with_flag
from pipeline.errors import InputError

#: Default analysis-lane sample rate, Hz (see the module docstring).
DEFAULT_ANALYSIS_RATE_HZ = 500.0
#: Lowest analysis rate that keeps the weightings' 100 Hz band limit in the pass band, Hz.
MIN_ANALYSIS_RATE_HZ = 250.0
#: Decimator pass band as a fraction of the output rate (0.4 -> 200 Hz at 500 Hz).
PASSBAND_FRACTION = 0.4
#: Total pass-band ripple of a decimator cascade, dB.
PASSBAND_RIPPLE_DB = 0.01
#: Stop-band attenuation of each decimator stage, dB.
STOPBAND_ATTENUATION_DB = 100.0
#: Relative impulse-response level below which a stage counts as settled.
SETTLE_LEVEL = 1e-3


def decimation_ratio(rate_in_hz: float, rate_out_hz: float) -> int:
    """The integer ratio ``rate_in_hz / rate_out_hz``.

    Raises
    ------
    InputError
        Either rate is not a positive finite number, or the ratio is not an integer >= 1.
    """
    fin = check_rate("rate_in_hz", rate_in_hz)
    fout = check_rate("rate_out_hz", rate_out_hz)
    ratio = fin / fout
    r = round(ratio)
    if r < 1 or abs(ratio - r) > 1e-9 * max(1.0, ratio):
        raise InputError(
            f"rate_in_hz={fin:g} Hz is not an integer multiple of rate_out_hz={fout:g} Hz "
            f"(ratio {ratio:g}); choose an analysis rate that divides every raw rate"
        )
    return int(r)


def _stage_factors(ratio: int) -> list[int]:
    """Prime factors of ``ratio``, largest first (the sharp last stage runs slowest)."""
    out: list[int] = []
    n, p = ratio, 2
    while p * p <= n:
        while n % p == 0:
            out.append(p)
            n //= p
        p += 1
    if n > 1:
        out.append(n)
    return sorted(out, reverse=True)


class _Stage:
    """One anti-alias low-pass + keep-every-``factor``-th-sample stage."""

    def __init__(self, design: StageDesign) -> None:
        # copies: the design is shared by every decimator of the same rates (a cache)
        self.sos = design.sos.copy()
        self.factor = design.factor
        self.rate_in_hz = design.rate_in_hz
        self.zi_unit = design.zi_unit.copy()
        self.dc_gain = design.dc_gain
        self.zi = np.zeros_like(self.zi_unit)
        self.count = 0  # inputs consumed so far, real or skipped

    def restart(self, level: float) -> float:
        """Steady state for a constant input ``level``; returns the output level."""
        self.zi = self.zi_unit * level
        return level * self.dc_gain

    def run(self, x: np.ndarray) -> np.ndarray:
        if x.size == 0:  # a short finite stretch can leave an earlier stage no output
            return np.empty(0)
        y, self.zi = signal.sosfilt(self.sos, x, zi=self.zi)
        first = (-self.count) % self.factor
        self.count += x.size
        # a copy, not a view: a view would keep the whole full-rate block alive with it
        return np.ascontiguousarray(y[first :: self.factor])

    def skip(self, n: int) -> int:
        """Advance over ``n`` gap inputs; returns how many outputs they would have made."""
        r = self.factor
        n_out = -(-(self.count + n) // r) - (-(-self.count // r))
        self.count += n
        return n_out


@dataclass(frozen=True)
class StageDesign:
    """One designed stage: its SOS at ``rate_in_hz``, factor, unit-step state and DC gain."""

    sos: np.ndarray
    factor: int
    rate_in_hz: float
    zi_unit: np.ndarray
    dc_gain: float


@dataclass(frozen=True)
class CascadeDesign:
    """A decimator's stages with their total settling span (output samples) and delay (s)."""

    stages: tuple[StageDesign, ...]
    settle_samples: int
    delay_s: float


@functools.lru_cache(maxsize=64)
def cascade_design(rate_in_hz: float, rate_out_hz: float) -> CascadeDesign:
    """The stages of a ``rate_in_hz -> rate_out_hz`` decimator, designed once per pair of rates.

    Every channel of a run at the same raw rate shares one design (an elliptic
    design, its settling time and its delay cost ~15 ms a stage); callers copy
    the arrays they keep state beside (:class:`_Stage` does).

    Raises
    ------
    InputError
        A rate is not positive and finite, or the ratio is not an integer.
    """
    ratio = decimation_ratio(rate_in_hz, rate_out_hz)
    passband = PASSBAND_FRACTION * float(rate_out_hz)
    factors = _stage_factors(ratio)
    ripple = PASSBAND_RIPPLE_DB / max(1, len(factors))
    stages: list[StageDesign] = []
    fs = float(rate_in_hz)
    for i, r in enumerate(factors):
        sos = _design_stage(fs, r, passband, i == len(factors) - 1, ripple)
        dc = float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))
        stages.append(StageDesign(sos, r, fs, signal.sosfilt_zi(sos), dc))
        fs /= r
    settle = sum(_settle_time_s(s.sos, s.rate_in_hz) for s in stages)
    f_low = min(1.0, passband / 100)
    delay = sum(_low_freq_delay_s(s.sos, s.rate_in_hz, f_low) for s in stages)
    return CascadeDesign(
        tuple(stages), math.ceil(settle * float(rate_out_hz)) if stages else 0, delay
    )


def _design_stage(
    rate_in_hz: float, factor: int, passband_hz: float, final: bool, ripple_db: float
) -> np.ndarray:
    nyq = rate_in_hz / 2
    rate_out = rate_in_hz / factor
    stop_hz = rate_out / 2 if final else rate_out - passband_hz
    wp, ws = passband_hz / nyq, stop_hz / nyq
    order, wn = signal.ellipord(wp, ws, ripple_db, STOPBAND_ATTENUATION_DB)
    return signal.ellip(order, ripple_db, STOPBAND_ATTENUATION_DB, wn, output="sos")


def _settle_time_s(sos: np.ndarray, rate_hz: float) -> float:
    n = int(rate_hz * 2) + 64
    imp = np.zeros(n)
    imp[0] = 1.0
    h = np.abs(signal.sosfilt(sos, imp))
    above = np.flatnonzero(h > SETTLE_LEVEL * h.max())
    return (int(above[-1]) + 1) / rate_hz


def _low_freq_delay_s(sos: np.ndarray, rate_hz: float, f_hz: float) -> float:
    _, h = signal.sosfreqz(sos, worN=[f_hz], fs=rate_hz)
    return float(-np.angle(h[0]) / (2 * np.pi * f_hz))


class StreamDecimator:
    """Stateful anti-alias filter and integer decimation, fed block by block.

    Design: the ratio ``R = rate_in_hz / rate_out_hz`` (an integer) is split
    into its prime factors, largest first; each factor ``r`` is one stage of an
    elliptic low-pass (scipy.signal ``ellip``, second-order sections, causal
    ``sosfilt`` with carried state) followed by keeping every ``r``-th sample.
    Every stage passes 0 to ``0.4 * rate_out_hz`` with at most
    :data:`PASSBAND_RIPPLE_DB` in total and attenuates by
    :data:`STOPBAND_ATTENUATION_DB` what would alias into that band (the last
    stage from ``rate_out_hz / 2`` up). Output sample ``m`` is the filtered
    signal at input sample ``m * R``, i.e. at time ``t0 + m / rate_out_hz``.

    The filter is causal, so the output lags the input by about
    :attr:`delay_s` (the low-frequency group delay, a few ms; constant to a
    fraction of a degree of phase across the 0.5-15 Hz analysis band). Channels
    decimated from the same raw rate share it; to compare channels from
    different raw rates, subtract it from the output start time.

    Gaps: a non-finite input sample (NaN) gives NaN at every output sample
    whose input index falls in the gap, and the filter restarts at the first
    finite sample after it in the steady state of that sample's value. The
    first :attr:`settle_samples` output samples after each restart (including
    the very start of the stream) are NaN too, because the restarted filter
    has no history yet (the impulse response has not decayed to
    :data:`SETTLE_LEVEL`). Nothing is interpolated.

    Feeding a signal in contiguous blocks of any size gives exactly the output
    of feeding it whole.

    Parameters
    ----------
    rate_in_hz : float
        Input (raw) sample rate, Hz.
    rate_out_hz : float
        Output (analysis) sample rate, Hz; must divide ``rate_in_hz``.

    Raises
    ------
    InputError
        A rate is not positive and finite, or the ratio is not an integer.
    """

    def __init__(self, rate_in_hz: float, rate_out_hz: float) -> None:
        self.ratio = decimation_ratio(rate_in_hz, rate_out_hz)
        self.rate_in_hz = float(rate_in_hz)
        self.rate_out_hz = float(rate_out_hz)
        self.passband_hz = PASSBAND_FRACTION * self.rate_out_hz
        design = cascade_design(self.rate_in_hz, self.rate_out_hz)
        self._stages = [_Stage(d) for d in design.stages]
        self.settle_samples = design.settle_samples
        self.delay_s = design.delay_s
        self._need_restart = True
        self._settle_left = 0

    @property
    def stage_factors(self) -> tuple[int, ...]:
        """Decimation factor of each stage, in order."""
        return tuple(s.factor for s in self._stages)

    @property
    def sos(self) -> tuple[np.ndarray, ...]:
        """Second-order sections of each stage (at that stage's input rate)."""
        return tuple(s.sos for s in self._stages)

    def process(self, block: np.ndarray) -> np.ndarray:
        """Filter and decimate the next contiguous block.

        Parameters
        ----------
        block : numpy.ndarray
            1-D samples at ``rate_in_hz`` following the previous block; NaN marks a gap.

        Returns
        -------
        numpy.ndarray
            float64 output samples at ``rate_out_hz`` (possibly empty), NaN over gaps
            and settling spans.
        """
        x = as_1d("block", block)
        parts: list[np.ndarray] = []
        for a, b, finite in runs_with_flag(np.isfinite(x)):
            if finite:
                parts.append(self._run_finite(x[a:b]))
            else:
                parts.append(np.full(self._skip(b - a), np.nan))
                self._need_restart = True
        return np.concatenate(parts) if parts else np.empty(0)

    def flush(self) -> np.ndarray:
        """Output still held back: always empty (the IIR stages emit immediately)."""
        return np.empty(0)

    def _run_finite(self, x: np.ndarray) -> np.ndarray:
        if not self._stages:
            return x.copy()
        if self._need_restart:
            level = float(x[0])
            for st in self._stages:
                level = st.restart(level)
            self._need_restart = False
            self._settle_left = self.settle_samples
        y = x
        for st in self._stages:
            y = st.run(y)
        if self._settle_left:
            n = min(self._settle_left, y.size)
            y[:n] = np.nan
            self._settle_left -= n
        return y

    def _skip(self, n: int) -> int:
        self._settle_left = 0
        for st in self._stages:
            n = st.skip(n)
        return n


def decimate(x: np.ndarray, rate_in_hz: float, rate_out_hz: float) -> np.ndarray:
    """Decimate a whole array with a fresh :class:`StreamDecimator` (same output)."""
    return StreamDecimator(rate_in_hz, rate_out_hz).process(x)
