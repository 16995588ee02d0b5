"""Zero-phase band-pass filters of the analysis lane, gap by gap.

scipy.signal is imported inside the functions: the modules that import these
(the hunting criteria, the line and hot-spot tables) are also on the path of a
skipped run's campaign tables, which filter nothing.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from pipeline.dsp.checks import as_1d_lane
from pipeline.dsp.gaps import finite_runs
from pipeline.errors import InputError

#: samples per ``sosfilt`` call of :func:`sosfiltfilt_into` (bounds its float64 temporaries)
FILTER_CHUNK = 1 << 18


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
    return _bandpass_sos(lo, hi, float(rate_hz), int(order), bool(zero_phase)).copy()


@functools.lru_cache(maxsize=64)
def _bandpass_sos(lo: float, hi: float, rate_hz: float, order: int, zero_phase: bool) -> np.ndarray:
    """:func:`bandpass_sos` of checked edges, designed once per parameters (every channel reuses it)."""
    if zero_phase:
        k = (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * order))  # prototype cut-off scale
        fc2, bw = lo * hi, k * (hi - lo)
        hi = (bw + math.sqrt(bw * bw + 4 * fc2)) / 2
        lo = fc2 / hi
        if hi >= rate_hz / 2:
            hi = min(hi, 0.499 * rate_hz)
    from scipy import signal

    return signal.butter(order, [lo, hi], btype="bandpass", fs=rate_hz, output="sos")


def bandpass(
    x: np.ndarray,
    rate_hz: float,
    band_hz: Sequence[float],
    order: int = 4,
    dtype: type[np.floating] = np.float64,
) -> np.ndarray:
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
    dtype : numpy float type
        The result's dtype: float64 (the default), or float32 for a signal that is
        only shown (half the whole-record copy; the values are the float64
        filter's, rounded once, see :func:`sosfiltfilt_into`).

    Raises
    ------
    InputError
        The band is malformed or reaches the Nyquist frequency.
    """
    arr = as_1d_lane("x", x)  # float32 is filtered in float64 chunks
    sos = bandpass_sos(band_hz, rate_hz, order)
    padlen = int(math.ceil(3 * rate_hz / float(band_hz[0])))
    return filtfilt_runs(arr, sos, padlen=padlen, dtype=dtype)


def filtfilt_runs(
    x: np.ndarray,
    sos: np.ndarray,
    padlen: int | None = None,
    dtype: type[np.floating] = np.float64,
) -> np.ndarray:
    """``sosfiltfilt`` applied to each finite stretch of ``x`` separately (NaN elsewhere).

    Each stretch is padded by odd extension of ``padlen`` samples (default
    scipy's ``3 * (2 * len(sos) + 1)``; capped at the stretch length - 1). A
    stretch of at most ``3 * (2 * len(sos) + 1)`` samples is left NaN. The
    result is ``dtype`` (:func:`sosfiltfilt_into`).
    """
    out = np.full(x.shape, np.nan, dtype=dtype)
    min_len = 3 * (2 * len(sos) + 1)
    pad = min_len if padlen is None else max(int(padlen), min_len)
    for a, b in finite_runs(x):
        if b - a > min_len:
            sosfiltfilt_into(sos, x[a:b], out[a:b], padlen=min(pad, b - a - 1))
    return out


def sosfiltfilt_into(sos: np.ndarray, x: np.ndarray, out: np.ndarray, padlen: int) -> None:
    """``scipy.signal.sosfiltfilt(sos, x, padlen=padlen)`` (odd extension) written into ``out``.

    The same forward-backward recursion as scipy's, with the same odd
    extension and initial states, run :data:`FILTER_CHUNK` samples at a time
    with the filter state carried across chunks, so the values are scipy's
    while the memory is ``out`` plus one chunk instead of about five float64
    copies of ``x`` (the extended record, the forward pass, its reversal, the
    backward pass, the result). ``x`` may be float32; it is filtered in float64.

    A float32 ``out`` (a signal only shown: half the memory of a float64 one)
    cannot hold the forward pass without rounding it, so the forward pass keeps
    only its state at each chunk's start and is run again chunk by chunk, in
    float64, ahead of the backward pass: ``out`` gets scipy's values rounded
    once to float32, for one more forward pass.
    """
    from scipy import signal

    n = x.size
    zi = signal.sosfilt_zi(sos)
    left = 2 * float(x[0]) - np.asarray(x[padlen:0:-1], dtype=np.float64)
    right = 2 * float(x[-1]) - np.asarray(x[-2 : -(padlen + 2) : -1], dtype=np.float64)
    keep = out.dtype == np.float64  # else the forward pass is re-run from its chunk states

    def chunk(i: int) -> np.ndarray:
        return np.asarray(x[i : i + FILTER_CHUNK], dtype=np.float64)

    # forward over the left extension (its outputs are cut off), the record, the right one
    z = zi * (left[0] if padlen else float(x[0]))
    if padlen:
        z = signal.sosfilt(sos, left, zi=z)[1]
    states, last = [], 0.0
    for i in range(0, n, FILTER_CHUNK):
        states.append(z)
        y, z = signal.sosfilt(sos, chunk(i), zi=z)
        if keep:
            out[i : i + FILTER_CHUNK] = y
        last = float(y[-1])
    # backward from the end of the right extension
    if padlen:
        y_right = signal.sosfilt(sos, right, zi=z)[0]
        z = signal.sosfilt(sos, y_right[::-1], zi=zi * y_right[-1])[1]
    else:
        z = zi * last
    for k in range(len(states) - 1, -1, -1):
        i = k * FILTER_CHUNK
        j = min(n, i + FILTER_CHUNK)
        fwd = out[i:j] if keep else signal.sosfilt(sos, chunk(i), zi=states[k])[0]
        y, z = signal.sosfilt(sos, fwd[::-1], zi=z)
        out[i:j] = y[::-1]
