"""Signal conditioning: streaming decimation, block-wise Welch spectra, zero-phase band-pass.

Two lanes (see DESIGN.md):

* the **wide lane** reads raw blocks and uses :class:`StreamDecimator` (stateful
  anti-alias filter + decimation to the analysis rate) and
  :class:`WelchAccumulator` / :class:`CrossWelchAccumulator` (PSD and CSD at the
  raw rate, accumulated block by block);
* the **analysis lane** works on whole arrays at the analysis rate with the
  zero-phase :func:`bandpass` and the gap helper :func:`finite_runs`.

Gaps are NaN samples on a regular grid. Nothing here interpolates across a
gap: a decimator restarts after it, a Welch segment touching it is skipped and
counted, a band-pass filters each finite stretch separately.

The analysis rate
-----------------
:data:`DEFAULT_ANALYSIS_RATE_HZ` is 500 Hz. The ISO 2631-1 / EN 12299
weightings (Wb, Wc, Wd, Wk, Wp) include a 100 Hz band-limiting low-pass, so the
analysis lane must be flat to ~100 Hz and resolve the band-limit's roll-off; the
decimator's pass band ends at 0.4 x the output rate (200 Hz at 500 Hz), so the
lowest usable rate is :data:`MIN_ANALYSIS_RATE_HZ` = 250 Hz. 500 Hz is an integer
divisor of the usual raw rates (1, 2, 2.5, 5, 10 kHz: the seed's bogie frames at
2 kHz and axle boxes at 5 kHz), which 400 Hz is not (5000/400 = 12.5). One hour of
ten channels at 500 Hz is 144 MB of float64. :func:`choose_analysis_rate` picks
another common divisor when the raw rates need one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from fractions import Fraction

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import signal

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


# --------------------------------------------------------------------------- helpers


def finite_runs(x: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, stop)`` of the finite stretches of ``x``.

    Parameters
    ----------
    x : numpy.ndarray
        1-D samples; NaN or inf marks a gap.

    Returns
    -------
    list of (int, int)
        The stretches in order; empty when ``x`` has no finite sample.
    """
    ok = np.isfinite(np.asarray(x, dtype=np.float64))
    if ok.size == 0:
        return []
    edges = np.flatnonzero(np.diff(ok.astype(np.int8))) + 1
    bounds = np.concatenate(([0], edges, [ok.size]))
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if ok[a]]


def _runs_with_flag(ok: np.ndarray) -> list[tuple[int, int, bool]]:
    """All stretches of equal ``ok`` value as ``(start, stop, value)``."""
    if ok.size == 0:
        return []
    edges = np.flatnonzero(np.diff(ok.astype(np.int8))) + 1
    bounds = np.concatenate(([0], edges, [ok.size]))
    return [(int(a), int(b), bool(ok[a])) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _as_1d(name: str, x: object) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def _check_rate(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name}={value!r} must be a positive finite rate in Hz")
    return v


def _fraction(rate_hz: float) -> Fraction:
    return Fraction(rate_hz).limit_denominator(1000)


def choose_analysis_rate(
    raw_rates_hz: Iterable[float],
    preferred_hz: float = DEFAULT_ANALYSIS_RATE_HZ,
    min_rate_hz: float = MIN_ANALYSIS_RATE_HZ,
) -> float:
    """The analysis rate: a common integer divisor of every raw rate, near ``preferred_hz``.

    Parameters
    ----------
    raw_rates_hz : iterable of float
        Raw sample rates of the acceleration channels, Hz.
    preferred_hz : float
        Wanted rate (``[analysis] rate_hz``), Hz; returned when it divides every raw rate.
    min_rate_hz : float
        Lowest acceptable rate, Hz (250 Hz keeps the weightings' 100 Hz band limit).

    Returns
    -------
    float
        Among the rates ``g / k`` (``g`` the greatest common divisor of the raw
        rates, ``k`` a positive integer) at or above ``min_rate_hz``: the lowest
        one at or above ``preferred_hz``, else the highest one below it.

    Raises
    ------
    InputError
        No raw rate given, or no common divisor at or above ``min_rate_hz``.
    """
    rates = [_check_rate("raw_rates_hz", r) for r in raw_rates_hz]
    preferred = _check_rate("preferred_hz", preferred_hz)
    lowest = _check_rate("min_rate_hz", min_rate_hz)
    if not rates:
        raise InputError("raw_rates_hz is empty: no acceleration channel to set the analysis rate")
    fr = [_fraction(r) for r in rates]
    num = math.gcd(*(f.numerator for f in fr))
    den = math.lcm(*(f.denominator for f in fr))
    g = Fraction(num, den)
    if all((f / _fraction(preferred)).denominator == 1 for f in fr) and preferred >= lowest:
        return preferred
    divisors = []
    k = 1
    while float(g / k) >= lowest:
        divisors.append(float(g / k))
        k += 1
    above = [d for d in divisors if d >= preferred]
    best = min(above) if above else (max(divisors) if divisors else None)
    if best is None:
        raise InputError(
            f"raw rates {sorted(set(rates))} Hz have no common integer divisor at or above "
            f"min_rate_hz={lowest:g} Hz (their greatest common divisor is {float(g):g} Hz)"
        )
    return best


def decimation_ratio(rate_in_hz: float, rate_out_hz: float) -> int:
    """The integer ratio ``rate_in_hz / rate_out_hz``.

    Raises
    ------
    InputError
        Either rate is not a positive finite number, or the ratio is not an integer >= 1.
    """
    fin = _check_rate("rate_in_hz", rate_in_hz)
    fout = _check_rate("rate_out_hz", rate_out_hz)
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


# --------------------------------------------------------------------------- decimator


class _Stage:
    """One anti-alias low-pass + keep-every-``factor``-th-sample stage."""

    def __init__(self, sos: np.ndarray, factor: int, rate_in_hz: float) -> None:
        self.sos = sos
        self.factor = factor
        self.rate_in_hz = rate_in_hz
        self.zi_unit = signal.sosfilt_zi(sos)
        self.dc_gain = float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))
        self.zi = np.zeros_like(self.zi_unit)
        self.count = 0  # inputs consumed so far, real or skipped

    def restart(self, level: float) -> float:
        """Steady state for a constant input ``level``; returns the output level."""
        self.zi = self.zi_unit * level
        return level * self.dc_gain

    def run(self, x: np.ndarray) -> np.ndarray:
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
        factors = _stage_factors(self.ratio)
        ripple = PASSBAND_RIPPLE_DB / max(1, len(factors))
        self._stages: list[_Stage] = []
        fs = self.rate_in_hz
        for i, r in enumerate(factors):
            sos = _design_stage(fs, r, self.passband_hz, i == len(factors) - 1, ripple)
            self._stages.append(_Stage(sos, r, fs))
            fs /= r
        settle = sum(_settle_time_s(s.sos, s.rate_in_hz) for s in self._stages)
        self.settle_samples = math.ceil(settle * self.rate_out_hz) if self._stages else 0
        f_low = min(1.0, self.passband_hz / 100)
        self.delay_s = sum(_low_freq_delay_s(s.sos, s.rate_in_hz, f_low) for s in self._stages)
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
        x = _as_1d("block", block)
        parts: list[np.ndarray] = []
        for a, b, finite in _runs_with_flag(np.isfinite(x)):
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


# --------------------------------------------------------------------------- Welch


def welch_segment_length(rate_hz: float, bin_width_hz: float) -> int:
    """Welch segment length ``round(rate_hz / bin_width_hz)`` in samples.

    Raises
    ------
    InputError
        ``bin_width_hz`` is not positive, or gives fewer than 8 samples per segment.
    """
    fs = _check_rate("rate_hz", rate_hz)
    bw = float(bin_width_hz)
    if not (math.isfinite(bw) and bw > 0):
        raise InputError(f"bin_width_hz={bin_width_hz!r} must be a positive frequency in Hz")
    n = round(fs / bw)
    if n < 8:
        raise InputError(
            f"bin_width_hz={bw:g} Hz is too coarse for rate_hz={fs:g} Hz "
            f"(segment of {n} samples; need at least 8)"
        )
    return int(n)


def segment_spectra(
    x: np.ndarray,
    y: np.ndarray | None,
    window: np.ndarray,
    step: int,
    nfft: int,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, int, int]:
    """Sums of windowed, mean-removed segment spectra of ``x`` (and ``y``).

    Segments start at ``0, step, 2 step, ...`` and have ``window.size`` samples;
    a segment with a non-finite sample in ``x`` or ``y`` is skipped.

    Returns
    -------
    sxx, syy, sxy : numpy.ndarray
        Sums over the used segments of ``|X|^2``, ``|Y|^2`` and ``conj(X) * Y``
        (``rfft`` of length ``nfft``); ``syy`` and ``sxy`` are None without ``y``.
    n_used, n_skipped : int
        Segments used and segments skipped for a gap.
    """
    nseg = window.size
    nf = nfft // 2 + 1
    if x.size < nseg:
        zero = np.zeros(nf)
        return (
            zero,
            (zero.copy() if y is not None else None),
            (zero.astype(complex) if y is not None else None),
            0,
            0,
        )
    xs = sliding_window_view(x, nseg)[::step]
    ok = np.isfinite(xs).all(axis=1)
    ys = None
    if y is not None:
        ys = sliding_window_view(y, nseg)[::step]
        ok &= np.isfinite(ys).all(axis=1)
    n_used, n_skipped = int(ok.sum()), int((~ok).sum())
    sxx, syy = np.zeros(nf), (np.zeros(nf) if ys is not None else None)
    sxy = np.zeros(nf, dtype=complex) if ys is not None else None
    # segments in batches: all at once would materialise ~4x the record (overlap, complex)
    idx = np.flatnonzero(ok)
    for i0 in range(0, idx.size, _SEGMENT_BATCH):
        sel = idx[i0 : i0 + _SEGMENT_BATCH]
        fx = _windowed_rfft(xs[sel], window, nfft)
        sxx += (fx.real**2 + fx.imag**2).sum(axis=0)
        if ys is not None:
            fy = _windowed_rfft(ys[sel], window, nfft)
            syy += (fy.real**2 + fy.imag**2).sum(axis=0)
            sxy += (np.conj(fx) * fy).sum(axis=0)
    return sxx, syy, sxy, n_used, n_skipped


_SEGMENT_BATCH = 64  # Welch segments transformed at a time


def _windowed_rfft(segs: np.ndarray, window: np.ndarray, nfft: int) -> np.ndarray:
    if segs.shape[0] == 0:
        return np.zeros((0, nfft // 2 + 1), dtype=complex)
    seg = segs - segs.mean(axis=1, keepdims=True)
    return np.fft.rfft(seg * window, n=nfft, axis=1)


def density_scale(window: np.ndarray, rate_hz: float, nfft: int) -> np.ndarray:
    """Per-bin factor from summed ``|X|^2`` to a one-sided density, per Hz."""
    scale = np.full(nfft // 2 + 1, 2.0 / (rate_hz * float(np.sum(window**2))))
    scale[0] /= 2
    if nfft % 2 == 0:
        scale[-1] /= 2
    return scale


class _WelchSegments:
    """Segmenting shared by the Welch accumulators: 50 % overlap, a window, counters."""

    def __init__(self, rate_hz: float, bin_width_hz: float, window: str = "hann") -> None:
        self.rate_hz = _check_rate("rate_hz", rate_hz)
        self.nperseg = welch_segment_length(rate_hz, bin_width_hz)
        self.bin_width_hz = self.rate_hz / self.nperseg
        try:
            self.window = signal.get_window(window, self.nperseg)
        except ValueError as exc:
            raise InputError(f"window={window!r} is not a scipy.signal window: {exc}") from None
        self.step = self.nperseg - self.nperseg // 2
        self.n_segments = 0
        self.n_skipped = 0

    @property
    def freqs_hz(self) -> np.ndarray:
        return np.fft.rfftfreq(self.nperseg, 1.0 / self.rate_hz)

    def _scale(self) -> np.ndarray:
        """Summed ``|X|^2`` to a one-sided mean density per Hz."""
        return density_scale(self.window, self.rate_hz, self.nperseg) / self.n_segments


class CrossWelchAccumulator(_WelchSegments):
    """Welch auto and cross spectra of two channels, accumulated block by block.

    Same segmenting as :class:`WelchAccumulator`; a segment is skipped when
    either channel has a gap in it. The cross spectrum follows scipy's
    ``csd`` convention, ``S_xy = conj(X) * Y``: if ``y`` lags ``x`` by ``tau``
    seconds, ``angle(S_xy) = -2 pi f tau`` (negative).

    Parameters
    ----------
    rate_hz : float
        Sample rate of both channels, Hz.
    bin_width_hz : float
        Frequency resolution, Hz; the segment is ``round(rate_hz / bin_width_hz)`` samples.
    window : str
        A scipy.signal window name (default ``"hann"``).
    """

    def __init__(self, rate_hz: float, bin_width_hz: float, window: str = "hann") -> None:
        super().__init__(rate_hz, bin_width_hz, window)
        self._bx = np.empty(0)
        self._by = np.empty(0)
        nf = self.nperseg // 2 + 1
        self._sxx, self._syy, self._sxy = np.zeros(nf), np.zeros(nf), np.zeros(nf, complex)

    def update(self, x_block: np.ndarray, y_block: np.ndarray) -> None:
        """Add the next contiguous blocks of both channels (equal lengths)."""
        x = _as_1d("x_block", x_block)
        y = _as_1d("y_block", y_block)
        if x.size != y.size:
            raise InputError(f"x_block has {x.size} samples but y_block has {y.size}")
        self._bx, self._by = np.concatenate((self._bx, x)), np.concatenate((self._by, y))
        sxx, syy, sxy, used, skipped = segment_spectra(
            self._bx, self._by, self.window, self.step, self.nperseg
        )
        self._sxx += sxx
        self._syy += syy  # type: ignore[operator]
        self._sxy += sxy  # type: ignore[operator]
        self.n_segments += used
        self.n_skipped += skipped
        keep = (used + skipped) * self.step
        self._bx, self._by = self._bx[keep:], self._by[keep:]

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """``(freqs_hz, S_xx, S_yy, S_xy, n_segments)``, densities per Hz (NaN before any segment)."""
        freqs = self.freqs_hz
        if self.n_segments == 0:
            nan = np.full(freqs.size, np.nan)
            return freqs, nan, nan.copy(), nan.astype(complex), 0
        scale = self._scale()
        return (
            freqs,
            self._sxx * scale,
            self._syy * scale,
            self._sxy * scale,
            self.n_segments,
        )


class WelchAccumulator(_WelchSegments):
    """Welch PSD of one channel, accumulated block by block at its (raw) rate.

    One-sided power spectral density in (unit)^2/Hz ((m/s^2)^2/Hz for an
    acceleration), segments of ``round(rate_hz / bin_width_hz)`` samples with
    50 % overlap, each mean-removed and windowed, averaged (mean). On
    contiguous finite data the result equals ``scipy.signal.welch(x, fs,
    window, nperseg, noverlap=nperseg // 2)`` (default ``detrend="constant"``).
    A segment containing a non-finite sample is skipped and counted in
    :attr:`n_skipped`; samples that do not fill a last segment are not used.

    Parameters
    ----------
    rate_hz : float
        Sample rate, Hz.
    bin_width_hz : float
        Frequency resolution, Hz; the actual one is :attr:`bin_width_hz` = ``rate_hz / nperseg``.
    window : str
        A scipy.signal window name (default ``"hann"``).
    """

    def __init__(self, rate_hz: float, bin_width_hz: float, window: str = "hann") -> None:
        super().__init__(rate_hz, bin_width_hz, window)
        self._buf = np.empty(0)
        self._sxx = np.zeros(self.nperseg // 2 + 1)

    def update(self, block: np.ndarray) -> None:
        """Add the next contiguous block of samples (NaN marks a gap)."""
        self._buf = np.concatenate((self._buf, _as_1d("block", block)))
        sxx, _, _, used, skipped = segment_spectra(
            self._buf, None, self.window, self.step, self.nperseg
        )
        self._sxx += sxx
        self.n_segments += used
        self.n_skipped += skipped
        self._buf = self._buf[(used + skipped) * self.step :]

    def result(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(freqs_hz, psd, n_segments)``; the PSD is NaN before any segment was used."""
        freqs = self.freqs_hz
        if self.n_segments == 0:
            return freqs, np.full(freqs.size, np.nan), 0
        scale = self._scale()
        return freqs, self._sxx * scale, self.n_segments


# --------------------------------------------------------------------------- band-pass


def check_band(
    band_hz: Sequence[float], rate_hz: float, what: str = "band_hz"
) -> tuple[float, float]:
    """``(low, high)`` of a band, checked against the Nyquist frequency of ``rate_hz``.

    Raises
    ------
    InputError
        Not two increasing positive edges, or the upper edge at or above ``rate_hz / 2``.
    """
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise InputError(f"{what}={band_hz!r} must be [low, high] in Hz") from None
    if not (0 < lo < hi and math.isfinite(hi)):
        raise InputError(f"{what}={[lo, hi]} must be [low, high] with 0 < low < high, Hz")
    if hi >= rate_hz / 2:
        raise InputError(
            f"{what} upper edge {hi:g} Hz is at or above the Nyquist frequency "
            f"{rate_hz / 2:g} Hz of rate_hz={rate_hz:g}"
        )
    return lo, hi


def bandpass_sos(
    band_hz: Sequence[float], rate_hz: float, order: int = 4, zero_phase: bool = True
) -> np.ndarray:
    """Butterworth band-pass SOS of ``order`` (per edge) for ``band_hz`` at ``rate_hz``.

    With ``zero_phase`` (for :func:`sosfiltfilt`, which squares the magnitude)
    the band is widened about its geometric centre so that the forward-backward
    response is -3 dB at the nominal edges, like the single-pass Butterworth a
    recording instrument would apply, instead of -6 dB.
    """
    lo, hi = check_band(band_hz, rate_hz)
    if zero_phase:
        k = (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * order))  # prototype cut-off scale
        fc2, bw = lo * hi, k * (hi - lo)
        hi = (bw + math.sqrt(bw * bw + 4 * fc2)) / 2
        lo = fc2 / hi
        if hi >= rate_hz / 2:
            hi = min(hi, 0.499 * rate_hz)
    return signal.butter(order, [lo, hi], btype="bandpass", fs=rate_hz, output="sos")


def bandpass(x: np.ndarray, rate_hz: float, band_hz: Sequence[float], order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth band-pass of ``x``, each finite stretch on its own.

    Forward-backward ``sosfiltfilt``: zero phase, and -3 dB at the band edges
    (the design widens the band to compensate the squared magnitude, see
    :func:`bandpass_sos`). A finite stretch too
    short for the filter (``3 * (2 * len(sos) + 1)`` samples) is returned as
    NaN rather than filtered badly; gaps stay NaN. Each stretch is padded by odd
    extension over ``3 / low`` seconds (capped at its length) so the edges'
    transients stay short.

    Parameters
    ----------
    x : numpy.ndarray
        1-D samples, NaN marks a gap.
    rate_hz : float
        Sample rate, Hz.
    band_hz : sequence of 2 float
        ``[low, high]`` edges, Hz; ``high`` must be below ``rate_hz / 2``.
    order : int
        Butterworth order per edge (default 4).

    Raises
    ------
    InputError
        The band is malformed or reaches the Nyquist frequency.
    """
    arr = _as_1d("x", x)
    sos = bandpass_sos(band_hz, rate_hz, order)
    return filtfilt_runs(arr, sos, padlen=int(math.ceil(3 * rate_hz / float(band_hz[0]))))


def filtfilt_runs(x: np.ndarray, sos: np.ndarray, padlen: int | None = None) -> np.ndarray:
    """``sosfiltfilt`` applied to each finite stretch of ``x`` separately (NaN elsewhere).

    Each stretch is padded by odd extension of ``padlen`` samples (default
    scipy's ``3 * (2 * len(sos) + 1)``; capped at the stretch length - 1). A
    stretch of at most ``3 * (2 * len(sos) + 1)`` samples is left NaN.
    """
    out = np.full(x.shape, np.nan)
    min_len = 3 * (2 * len(sos) + 1)
    pad = min_len if padlen is None else max(int(padlen), min_len)
    for a, b in finite_runs(x):
        if b - a > min_len:
            out[a:b] = signal.sosfiltfilt(sos, x[a:b], padlen=min(pad, b - a - 1))
    return out
