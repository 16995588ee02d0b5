"""Welch spectra accumulated block by block (the wide lane's raw-rate PSD and CSD).

Built on the project's one Welch kernel, :mod:`model.spectral` (its module
docstring states the conventions: Hann, 50 % overlap, mean removed, gap
segments skipped, one-sided densities, ``S_xy = conj(X) Y``).
"""

from __future__ import annotations

import numpy as np

from model import spectral
from model.spectral import density_scale, segment_length, spectral_sums, window
from pipeline.dsp.checks import as_1d, as_1d_lane, check_rate
from pipeline.errors import InputError


def welch_segment_length(rate_hz: float, bin_width_hz: float) -> int:
    """Welch segment length ``round(rate_hz / bin_width_hz)`` in samples.

    Raises
    ------
    InputError
        ``bin_width_hz`` is not positive, or gives fewer than 8 samples per segment.
    """
    check_rate("rate_hz", rate_hz)
    try:
        return segment_length(rate_hz, bin_width_hz)
    except spectral.SpectralParameterError as exc:
        raise InputError(str(exc)) from None


def welch(
    x: np.ndarray,
    y: np.ndarray | None = None,
    *,
    fs: float,
    bin_width_hz: float,
    min_segments: int = 1,
) -> spectral.WelchEstimate:
    """:func:`model.spectral.welch` whose impossible parameters are :class:`InputError`."""
    try:
        return spectral.welch(x, y, fs=fs, bin_width_hz=bin_width_hz, min_segments=min_segments)
    except spectral.SpectralParameterError as exc:
        raise InputError(str(exc)) from None


class WelchAccumulator:
    """Welch PSD of one channel, accumulated block by block at its (raw) rate.

    One-sided power spectral density in (unit)^2/Hz ((m/s^2)^2/Hz for an
    acceleration), segments of ``round(rate_hz / bin_width_hz)`` samples with
    50 % overlap, each mean-removed and windowed, averaged (mean). On
    contiguous finite data the result equals ``scipy.signal.welch(x, fs,
    window, nperseg, noverlap=nperseg // 2)`` (default ``detrend="constant"``).
    Segments lie inside the finite stretches, each from its stretch's own
    first sample (:func:`model.spectral.segment_starts`); :attr:`n_skipped`
    counts what the gaps cost; samples that do not fill a last segment of
    their stretch are not used.

    Parameters
    ----------
    rate_hz : float
        Sample rate, Hz.
    bin_width_hz : float
        Frequency resolution, Hz; the actual one is :attr:`bin_width_hz` = ``rate_hz / nperseg``.
    window_name : str
        A scipy.signal window name (default ``"hann"``).
    dtype : numpy float type
        Precision of the segment transforms (:func:`model.spectral.segment_ffts`):
        float64 by default; float32 (``model.spectral.FAST_DTYPE``) for a PSD
        that is only shown, at half the cost.
    """

    def __init__(
        self,
        rate_hz: float,
        bin_width_hz: float,
        window_name: str = "hann",
        dtype: type[np.floating] = np.float64,
    ) -> None:
        self.rate_hz = check_rate("rate_hz", rate_hz)
        self.nperseg = welch_segment_length(rate_hz, bin_width_hz)
        self.bin_width_hz = self.rate_hz / self.nperseg
        try:
            self.window = window(self.nperseg, window_name)
        except ValueError as exc:
            raise InputError(
                f"window={window_name!r} is not a scipy.signal window: {exc}"
            ) from None
        self.step = self.nperseg - self.nperseg // 2
        self.dtype = dtype
        self.n_segments = 0
        self._n_seen = 0  # samples consumed (not carried to the next block)
        self._buf = np.empty(0)
        self._sxx = np.zeros(self.nperseg // 2 + 1)

    @property
    def freqs_hz(self) -> np.ndarray:
        """The bins' frequencies, Hz."""
        return np.fft.rfftfreq(self.nperseg, 1.0 / self.rate_hz)

    @property
    def n_skipped(self) -> int:
        """Segments a gap-free record of the samples consumed so far would hold beyond those used."""
        n = self._n_seen + self._buf.size
        return max(spectral.possible_segments(n, self.nperseg, self.step) - self.n_segments, 0)

    def update(self, block: np.ndarray) -> None:
        """Add the next contiguous block of samples (NaN marks a gap)."""
        x = as_1d("block", block)
        # only the last segment's tail (< nperseg samples) is carried from block to block
        self._buf = np.concatenate((self._buf, x)) if self._buf.size else x
        sums = spectral_sums(self._buf, None, self.window, self.step, self.nperseg, self.dtype)
        self._sxx += sums.sxx
        self.n_segments += sums.n_used
        self._n_seen += sums.next_start
        # a copy: a view would keep the caller's whole block alive (and see its changes)
        self._buf = self._buf[sums.next_start :].copy()

    def result(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(freqs_hz, psd, n_segments)``; the PSD is NaN before any segment was used."""
        freqs = self.freqs_hz
        if self.n_segments == 0:
            return freqs, np.full(freqs.size, np.nan), 0
        scale = density_scale(self.window, self.rate_hz, self.nperseg) / self.n_segments
        return freqs, self._sxx * scale, self.n_segments


def block_periodogram_sums(
    x: np.ndarray, *, fs: float, bin_width_hz: float, n_blocks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Welch segments' periodograms summed over ``n_blocks`` consecutive blocks of segments.

    The segments, window and scaling of :func:`welch` (Hann, 50 % overlap, mean
    removed, segments inside the finite stretches; float32 samples are taken to
    float64 one batch at a time), in time order, split into
    blocks as ``numpy.array_split`` splits their indices, for estimators that
    resample blocks of segments (a delete-one-block jackknife over time): the
    sums are all such an estimator needs, so the memory is ``n_blocks`` rows
    and one batch of segments, not one row per segment (a whole-run float64
    copy of the record: an hour at 500 Hz is 3.6 M bins).

    Returns
    -------
    freqs_hz : numpy.ndarray
        ``(n_bins,)`` Hz.
    sums : numpy.ndarray
        ``(n_used, n_bins)`` in unit^2/Hz: each non-empty block's sum of periodograms
        (their mean over every segment is :func:`welch`'s PSD); no rows without a segment.
    counts : numpy.ndarray
        ``(n_used,)`` int: the segments in each of those blocks.

    Raises
    ------
    InputError
        Impossible ``fs`` or ``bin_width_hz``.
    """
    check_rate("fs", fs)
    nperseg = welch_segment_length(fs, bin_width_hz)
    win = window(nperseg)
    step = nperseg - nperseg // 2
    data = as_1d_lane("x", x)[None, :]  # the lane's float32: float64 per batch
    freqs = np.fft.rfftfreq(nperseg, 1.0 / fs)
    scale = density_scale(win, fs, nperseg)
    starts, _ = spectral.segment_starts(np.isfinite(data[0]), nperseg, step)  # none if too short
    counts = np.array([b.size for b in np.array_split(np.arange(starts.size), n_blocks)])
    first = np.cumsum(counts) - counts  # the index of each block's first segment
    sums = np.zeros((counts.size, freqs.size))
    done = 0
    for spec in spectral.segment_ffts(data, win, step, nperseg, starts=starts):
        pg = (spec[:, 0].real ** 2 + spec[:, 0].imag ** 2) * scale
        block = np.searchsorted(first, np.arange(done, done + pg.shape[0]), side="right") - 1
        for b in np.unique(block):
            sums[b] += pg[block == b].sum(axis=0)
        done += pg.shape[0]
    used = counts > 0
    return freqs, sums[used], counts[used]
