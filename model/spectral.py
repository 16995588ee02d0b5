"""The one Welch / cross-spectral kernel of railvib, shared by ``pipeline`` and ``model``.

Every Welch PSD and cross spectrum railvib reports (the wide lane's raw-rate
PSD, the analysis lane's event spectra and peaks, the coupling table, the
figures, the identification) comes from the functions here, so those numbers
were all made by the same estimator. Two other estimators are deliberately
their own: the hunting frequency's DTFT refinement and Sperling's per-window
amplitude spectrum (both defined by their method; see ``docs/``).

Conventions
-----------
- Segments of ``nperseg`` samples start every ``step`` samples (50 % overlap:
  ``step = nperseg - nperseg // 2``) inside a finite stretch; each is mean-removed, multiplied by the
  window (periodic Hann by default, :func:`window`) and transformed with
  ``rfft`` of length ``nfft >= nperseg`` (zero padding refines the grid, not
  the resolution ``fs / nperseg``).
- Segments lie inside the finite stretches (finite in every channel): each
  stretch holds them from its own first sample on, every ``step`` samples
  (:func:`segment_starts`), so a gap or the settling at the start costs only
  the tail of its stretch that does not fill a segment; nothing is interpolated.
- Densities are one-sided, in unit^2/Hz: ``S_xy = 2 mean(conj(X) Y) / (fs sum w^2)``
  (DC and Nyquist bins not doubled). This is scipy.signal's ``csd``
  convention, so if ``y(t) = x(t - tau)`` then ``angle(S_xy) = -2 pi f tau``:
  a negative phase means ``y`` lags ``x``.
- On gap-free data the PSD equals ``scipy.signal.welch(x, fs, "hann", nperseg,
  noverlap=nperseg // 2, nfft=nfft)``.

Arrays in, arrays or small frozen results out; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

#: Welch segments transformed at a time: all at once would hold ~4x the record (overlap, complex)
SEGMENT_BATCH = 64
#: shortest segment the estimators accept, samples
MIN_SEGMENT = 8
#: the transform dtype of spectra that are shown, not tabulated (see :func:`segment_ffts`)
FAST_DTYPE = np.float32


class SpectralParameterError(ValueError):
    """A rate, bin width or record length the estimator cannot work with (names the values)."""


def window(nperseg: int, name: str = "hann") -> np.ndarray:
    """The periodic (DFT-even) window of ``nperseg`` samples (scipy.signal ``get_window``).

    Raises
    ------
    ValueError
        ``name`` is not a scipy.signal window.
    """
    from scipy import signal

    return signal.get_window(name, nperseg)


def segment_length(rate_hz: float, bin_width_hz: float) -> int:
    """Segment length ``round(rate_hz / bin_width_hz)`` for a wanted resolution, samples.

    Raises
    ------
    SpectralParameterError
        A rate or bin width that is not positive and finite, or a segment of
        fewer than :data:`MIN_SEGMENT` samples (the message names both values).
    """
    fs, bw = float(rate_hz), float(bin_width_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise SpectralParameterError(f"rate_hz={rate_hz!r} must be a positive finite rate in Hz")
    if not (math.isfinite(bw) and bw > 0):
        raise SpectralParameterError(
            f"bin_width_hz={bin_width_hz!r} must be a positive frequency in Hz"
        )
    n = round(fs / bw)
    if n < MIN_SEGMENT:
        raise SpectralParameterError(
            f"bin_width_hz={bw:g} Hz is too coarse for rate_hz={fs:g} Hz "
            f"(segment of {n} samples; need at least {MIN_SEGMENT})"
        )
    return int(n)


def segment_plan(n: int, fs: float, bin_width_hz: float, min_segments: int) -> tuple[int, int]:
    """``(nperseg, nfft)`` for a record of ``n`` samples.

    ``nfft`` is :func:`segment_length` of the wanted bin width (the grid);
    ``nperseg`` is the same, shortened when needed so the record holds
    ``min_segments`` half-overlapping segments (a short event): the resolution
    ``fs / nperseg`` is then coarser than the grid spacing ``fs / nfft``.
    """
    nfft = segment_length(fs, bin_width_hz)
    fit = int(2 * n // (min_segments + 1)) if min_segments > 1 else n
    return min(nfft, fit), nfft


def density_scale(win: np.ndarray, rate_hz: float, nfft: int) -> np.ndarray:
    """Per-bin factor from a summed ``|X|^2`` of one segment to a one-sided density, per Hz."""
    scale = np.full(nfft // 2 + 1, 2.0 / (rate_hz * float(np.sum(win**2))))
    scale[0] /= 2
    if nfft % 2 == 0:
        scale[-1] /= 2
    return scale


def enbw_hz(win: np.ndarray, rate_hz: float) -> float:
    """Equivalent noise bandwidth of the window, Hz: ``fs sum w^2 / (sum w)^2`` (Hann: 1.5 fs/N)."""
    return float(rate_hz * np.sum(win**2) / np.sum(win) ** 2)


def segment_starts(ok: np.ndarray, nseg: int, step: int) -> tuple[np.ndarray, int]:
    """Where the segments start: every ``step`` samples **inside each finite stretch**.

    Each stretch of ``ok`` (finite in every channel) holds segments from its
    own first sample on, so the settling NaNs at a record's start, or a gap,
    lose only the samples that do not fill a last segment of their stretch,
    never a segment of good data after them (a fixed stride from sample 0 lost
    up to one segment after every gap).

    Parameters
    ----------
    ok : numpy.ndarray
        Boolean, True where every channel is finite.
    nseg, step : int
        Segment length and the step between segment starts, samples.

    Returns
    -------
    starts, next_start
        The segment start indices (increasing), and where the next segment
        would start if the record went on (the first unplaced position of a
        stretch that reaches the end; ``ok.size`` when the record ends in a gap):
        a block-wise caller keeps the samples from there on.
    """
    n = int(ok.size)
    if ok.all():  # the usual record: one stretch
        k = possible_segments(n, nseg, step)
        return np.arange(k, dtype=np.int64) * step, k * step
    parts = []
    next_start = n
    # int8 throughout: ``[0]`` would make the padded mask and its diff int64 (16 B a sample)
    pad = np.zeros(1, np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate((pad, ok.view(np.int8), pad))))
    for a, b in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        k = possible_segments(b - a, nseg, step)
        parts.append(a + np.arange(k, dtype=np.int64) * step)
        if b == n:
            next_start = a + k * step
    starts = np.concatenate(parts) if parts else np.empty(0, np.int64)
    return starts, next_start


def possible_segments(n: int, nseg: int, step: int) -> int:
    """Segments a gap-free record of ``n`` samples holds."""
    return (n - nseg) // step + 1 if n >= nseg else 0


def segment_ffts(
    data: np.ndarray | Sequence[np.ndarray],
    win: np.ndarray,
    step: int,
    nfft: int,
    bins: np.ndarray | None = None,
    dtype: type[np.floating] = np.float64,
    starts: np.ndarray | None = None,
) -> Iterator[np.ndarray]:
    """Windowed, mean-removed ``rfft`` of the gap-free segments of every channel, in batches.

    Parameters
    ----------
    data : numpy.ndarray or sequence of numpy.ndarray
        ``(n_channels, n_samples)``, or the channels' equal-length 1-D records (no
        stacked copy of them is made: a batch's segments are copied record by
        record); a non-finite sample marks a gap.
    win : numpy.ndarray
        The window; its length is the segment length.
    step : int
        Samples between segment starts inside a finite stretch (:func:`segment_starts`).
    nfft : int
        FFT length (>= the segment length).
    bins : numpy.ndarray, optional
        Boolean mask or indices of the frequency bins to keep (default all).
    dtype : numpy float type
        Precision of the transform. float64 (the default, for every estimate a
        table reports); float32 (:data:`FAST_DTYPE`) halves the FFT's cost and
        keeps a PSD within ~1e-6 relative down to ~120 dB below the record's
        power (float32 rounding of the samples themselves), for spectra that
        are only shown (the wide lane's raw-rate PSD).
    starts : numpy.ndarray, optional
        The segment starts, when the caller has them from :func:`segment_starts`.

    Yields
    ------
    numpy.ndarray
        ``(n_batch, n_channels, n_bins)`` complex spectra of a batch of the
        gap-free segments, in time order.
    """
    nseg = win.size
    rows = [np.asarray(r) for r in data]
    if rows[0].size < nseg:
        return
    if starts is None:
        starts, _ = segment_starts(_all_finite(rows), nseg, step)
    rfft = np.fft.rfft if dtype == np.float64 else _fast_rfft()
    w = np.asarray(win, dtype=dtype)
    offsets = np.arange(nseg)
    # the usual record, one stretch from sample 0: strided views (no index arrays)
    strided = starts.size == 0 or (starts[0] == 0 and starts[-1] == (starts.size - 1) * step)
    views = [sliding_window_view(r, nseg)[::step] for r in rows] if strided else None
    for i0 in range(0, starts.size, SEGMENT_BATCH):
        batch = starts[i0 : i0 + SEGMENT_BATCH]
        # the batch's one copy, in the transform's dtype; centred and windowed in place
        sel = _batch_copy(rows, views, i0, batch, offsets, dtype)
        sel -= sel.mean(axis=2, keepdims=True)  # pairwise sums: float32 keeps ~1e-7 of the mean
        sel *= w
        spec = rfft(sel, n=nfft, axis=2)
        if bins is not None:
            spec = spec[..., bins]
        yield np.transpose(spec, (1, 0, 2))


def _batch_copy(
    rows: Sequence[np.ndarray],
    views: Sequence[np.ndarray] | None,
    i0: int,
    batch: np.ndarray,
    offsets: np.ndarray,
    dtype: type[np.floating],
) -> np.ndarray:
    """``(n_channels, n_batch, nseg)`` segments of a batch starting at ``batch``, in ``dtype``.

    From the strided ``views`` (segment ``i0`` on) when given, C-ordered; else gathered
    by index with the channel innermost in memory, the layout numpy's gather of a
    stacked ``(n_channels, n)`` array gives, so the means (hence the spectra) are the
    same to the bit as when the records were stacked.
    """
    if views is not None:
        sel = np.empty((len(rows), batch.size, offsets.size), dtype=dtype)
        for k, v in enumerate(views):
            sel[k] = v[i0 : i0 + batch.size]
        return sel
    sel = np.empty((batch.size, offsets.size, len(rows)), dtype=dtype).transpose(2, 0, 1)
    idx = batch[:, None] + offsets
    for k, r in enumerate(rows):
        sel[k] = r[idx]
    return sel


def _all_finite(rows: Sequence[np.ndarray]) -> np.ndarray:
    """Where every record of ``rows`` is finite (one boolean mask, no stacked copy)."""
    ok = np.isfinite(rows[0])
    for r in rows[1:]:
        ok &= np.isfinite(r)
    return ok


def _fast_rfft():
    """``scipy.fft.rfft``: unlike numpy before 2.0 it transforms float32 in float32."""
    from scipy import fft

    return fft.rfft


@dataclass(frozen=True)
class SpectralSums:
    """Sums over the used segments of ``|X|^2``, ``|Y|^2`` and ``conj(X) Y`` (not yet scaled).

    ``n_skipped``: the segments a gap-free record of the same length would hold
    beyond the ``n_used`` ones (what the gaps cost); ``next_start``: where the
    next segment would start if the record went on (:func:`segment_starts`).
    """

    sxx: np.ndarray
    syy: np.ndarray | None
    sxy: np.ndarray | None
    n_used: int
    n_skipped: int
    next_start: int = 0


def spectral_sums(
    x: np.ndarray,
    y: np.ndarray | None,
    win: np.ndarray,
    step: int,
    nfft: int,
    dtype: type[np.floating] = np.float64,
) -> SpectralSums:
    """Segment sums of the auto spectra of ``x`` (and ``y``) and their cross spectrum.

    Segments start every ``step`` samples inside each stretch where ``x`` (and
    ``y``) are finite (:func:`segment_starts`). Multiply by
    :func:`density_scale` and divide by ``n_used`` for densities. A segment
    whose powers would overflow (a sample of 1e300) is left out and counted in
    ``n_skipped``. ``dtype``: the transform's precision (:func:`segment_ffts`);
    the sums are float64 either way.
    """
    nf = nfft // 2 + 1
    # the records as they are, not stacked: a stacked pair was two whole-record copies
    data = [np.asarray(x)] if y is None else [np.asarray(x), np.asarray(y)]
    ok = _all_finite(data)
    starts, next_start = segment_starts(ok, win.size, step)
    sxx = np.zeros(nf)
    syy = np.zeros(nf) if y is not None else None
    sxy = np.zeros(nf, dtype=complex) if y is not None else None
    # a segment with a sample of 1e300 (a corrupt cell) is finite but its powers are not: it is
    # left out like one with a gap, so one bad sample costs its own segments, not the spectrum
    limit = np.sqrt(np.finfo(np.float64).max / (4.0 * max(int(starts.size), 1)))
    overflowing = 0
    for spec in segment_ffts(data, win, step, nfft, dtype=dtype, starts=starts):
        keep = np.all(np.abs(spec) < limit, axis=(1, 2))
        if not keep.all():
            overflowing += int(np.count_nonzero(~keep))
            spec = spec[keep]
        fx = spec[:, 0]
        # summed in float64 for float32 transforms too: the sums then hardly depend on batching
        sxx += (fx.real**2 + fx.imag**2).sum(axis=0, dtype=np.float64)
        if y is not None:
            fy = spec[:, 1]
            syy += (fy.real**2 + fy.imag**2).sum(axis=0)  # type: ignore[operator]
            sxy += (np.conj(fx) * fy).sum(axis=0)  # type: ignore[operator]
    used = int(starts.size) - overflowing
    skipped = max(possible_segments(data[0].size, win.size, step) - used, 0)
    return SpectralSums(sxx, syy, sxy, used, skipped, next_start)


@dataclass(frozen=True)
class WelchEstimate:
    """Welch auto (and cross) spectral densities of one or two equal-length records.

    ``sxx`` (and ``syy``) in unit^2/Hz, ``sxy = conj(X) Y`` (module conventions)
    at ``freqs_hz``; all NaN when no segment was usable. ``resolution_hz`` is
    ``fs / nperseg`` (NaN when the record is too short for any segment).
    """

    freqs_hz: np.ndarray
    sxx: np.ndarray
    syy: np.ndarray | None
    sxy: np.ndarray | None
    n_segments: int
    resolution_hz: float


def welch(
    x: np.ndarray,
    y: np.ndarray | None = None,
    *,
    fs: float,
    bin_width_hz: float,
    min_segments: int = 1,
) -> WelchEstimate:
    """Welch PSD of ``x``, and with ``y`` also ``y``'s PSD and the CSD ``conj(X) Y``.

    Parameters
    ----------
    x, y : numpy.ndarray
        Records at ``fs`` (equal lengths); NaN marks a gap.
    fs : float
        Sample rate, Hz.
    bin_width_hz : float
        Grid spacing, Hz (:func:`segment_plan`: a short record gets shorter,
        zero-padded segments so it holds ``min_segments`` of them).
    min_segments : int
        Segments the record must hold.

    Raises
    ------
    ValueError
        ``x`` and ``y`` differ in length (a caller's error); a
        :class:`SpectralParameterError` when the bin width is too coarse for ``fs``.
    """
    x = _record(x)
    if y is not None:
        y = _record(y)
        if y.size != x.size:
            raise ValueError(f"x has {x.size} samples but y has {y.size}")
    nseg, nfft = segment_plan(x.size, fs, bin_width_hz, min_segments)
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    if nseg < MIN_SEGMENT:
        return _empty(freqs, y is not None, math.nan)
    win = window(nseg)
    sums = spectral_sums(x, y, win, nseg - nseg // 2, nfft)
    if sums.n_used == 0:
        return _empty(freqs, y is not None, fs / nseg)
    scale = density_scale(win, fs, nfft) / sums.n_used
    return WelchEstimate(
        freqs,
        sums.sxx * scale,
        None if sums.syy is None else sums.syy * scale,
        None if sums.sxy is None else sums.sxy * scale,
        sums.n_used,
        fs / nseg,
    )


def _record(x: np.ndarray) -> np.ndarray:
    """``x`` as float64, except that a float32 record stays float32 (no whole-record copy).

    The segments are converted to float64 batch by batch in :func:`segment_ffts`, so a
    float32 record gives the float64 result of its float64 copy.
    """
    arr = np.asarray(x)
    return arr if arr.dtype == np.float32 else np.asarray(arr, dtype=np.float64)


def _empty(freqs: np.ndarray, cross: bool, resolution_hz: float) -> WelchEstimate:
    nan = np.full(freqs.size, np.nan)
    if not cross:
        return WelchEstimate(freqs, nan, None, None, 0, resolution_hz)
    return WelchEstimate(freqs, nan, nan.copy(), nan.astype(complex), 0, resolution_hz)


def multichannel_ffts(
    channels: Sequence[np.ndarray], fs: float, nperseg: int, band_hz: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment spectra of several channels in a band, for cross-spectral matrices.

    Returns
    -------
    spec : numpy.ndarray
        ``(n_segments, n_channels, n_bins)`` windowed, mean-removed rFFTs of
        the segments gap-free in every channel, bins in ``band_hz``.
    freqs_hz : numpy.ndarray
        The bins' frequencies, Hz.
    win : numpy.ndarray
        The window (Hann, ``nperseg``).
    scale : numpy.ndarray
        Per-bin factor from ``conj(X_a) X_b`` of one segment to a one-sided density.

    Raises
    ------
    ValueError
        The channels are shorter than one segment.
    """
    data = np.vstack([np.asarray(c, dtype=float) for c in channels])
    if data.shape[1] < nperseg:
        raise ValueError(f"need at least nperseg={nperseg} samples, got {data.shape[1]}")
    win = window(nperseg)
    freqs = np.fft.rfftfreq(nperseg, 1.0 / fs)
    keep = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    parts = list(segment_ffts(data, win, nperseg - nperseg // 2, nperseg, keep))
    spec = (
        np.concatenate(parts) if parts else np.zeros((0, data.shape[0], int(keep.sum())), complex)
    )
    return spec, freqs[keep], win, density_scale(win, fs, nperseg)[keep]
