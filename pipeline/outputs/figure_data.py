"""The arrays the report's figures and the Rerun recording show, from a run's results.

Nothing here draws: the figures (:mod:`pipeline.outputs.figures`) and the
recording (:mod:`pipeline.outputs.recording`) both take these values, so a
page and the viewer show the same numbers.

Conventions:

- accelerations in m/s^2, times in s since the start of the run, frequencies in Hz;
- spectra come from the project's Welch kernel, :func:`model.spectral.welch`
  (through :func:`pipeline.dsp.welch.welch`, whose impossible parameters are
  :class:`~pipeline.errors.InputError`): Hann, 50 % overlap, mean removed, a
  segment touching a gap skipped, ``S_xy = conj(X) Y``;
- amplitude spectra are *sine-equivalent peak amplitudes*: a sine of amplitude
  A shows a peak of height A, ``sqrt(2 * PSD * ENBW)`` with the window's
  equivalent noise bandwidth (Hann: :data:`HANN_ENBW_BINS` resolution bins);
- transmissibility and model-vs-measurement curves: :mod:`pipeline.outputs.fit_curves`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from model.roles import ACCEL_ROLES
from model.spectral import enbw_hz, window
from pipeline.analysis.stage import AnalysisResult
from pipeline.context import RunContext
from pipeline.dsp.gaps import finite_stretch
from pipeline.dsp.welch import welch
from pipeline.types import Channel, Run
from pipeline.wide.lane import WideSpectrum

#: equivalent noise bandwidth of the kernel's (Hann) window, in resolution bins (1.5)
HANN_ENBW_BINS = enbw_hz(window(256), 256.0)
MIN_SPECTRUM_SAMPLES = 16  # shortest stretch given an amplitude spectrum
SPECTRUM_MAX_HZ = 60.0  # spectra are shown up to here (the 49-50 Hz electromagnetic lines)
#: samples reduced at a time by :func:`minmax_indices` (at least one bin)
MINMAX_CHUNK_SAMPLES = 1 << 20


# --- time series ---------------------------------------------------------------------------


def minmax_downsample(
    t: np.ndarray, x: np.ndarray, max_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` points that keep every bin's minimum and maximum, in time order.

    Parameters
    ----------
    t, x : numpy.ndarray
        Sample times (s) and values; NaN values stay NaN (a gap).
    max_points : int
        Upper bound on the returned length (at least 2).

    Returns
    -------
    t, x : numpy.ndarray
        ``t, x`` unchanged when short enough, else two points per bin (the
        bin's minimum and maximum at their own times, the earlier first).
    """
    if x.size <= max_points:
        return t, x
    idx = minmax_indices(x, max_points)
    return t[idx], x[idx]


def minmax_indices(x: np.ndarray, max_points: int) -> np.ndarray:
    """The sample indices :func:`minmax_downsample` keeps, ascending.

    Whole bins of about :data:`MINMAX_CHUNK_SAMPLES` samples are reduced at a time, so
    the temporaries stay a few MB however long ``x`` is (a 10-h lane is hundreds of
    MB) and however few the bins (a report trace's 2000 bins of a 10-h lane were
    one chunk, float32 and boolean copies of the whole lane).
    """
    n = x.size
    if n <= max_points:
        return np.arange(n)
    # at most max_points // 2 bins, the last one the samples after the whole ones
    per = int(math.ceil(n / max(1, max_points // 2)))
    nb = n // per
    out = np.empty((-(-n // per), 2), dtype=np.int64)
    chunk = max(1, MINMAX_CHUNK_SAMPLES // per)  # bins a chunk
    for b0 in range(0, nb, chunk):
        b1 = min(nb, b0 + chunk)
        xb = x[b0 * per : b1 * per].reshape(b1 - b0, per)
        out[b0:b1] = b0 * per + _bin_extremes(xb, per)
    if nb < out.shape[0]:  # the record's last samples: a shorter bin, not dropped
        out[nb] = nb * per + _bin_extremes(x[nb * per :][None, :], per)[0]
    return out.ravel()


def _bin_extremes(xb: np.ndarray, per: int) -> np.ndarray:
    """``(n_bins, 2)`` indices into ``xb.ravel()`` (rows ``per`` apart) of each row's minimum and
    maximum, the earlier first; NaN ignored (a row of NaN gives its first sample)."""
    nan = np.isnan(xb)
    ilo = np.where(nan, np.inf, xb).argmin(axis=1)
    ihi = np.where(nan, -np.inf, xb).argmax(axis=1)
    base = np.arange(xb.shape[0], dtype=np.int64)[:, None] * per
    return base + np.column_stack([np.minimum(ilo, ihi), np.maximum(ilo, ihi)])


def thin_envelope(
    t: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_rows: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A min/max envelope with bins merged so at most ``max_rows`` remain.

    Parameters
    ----------
    t, lo, hi : numpy.ndarray
        Bin start times (s) and each bin's minimum and maximum.
    max_rows : int
        Upper bound on the bins kept.

    Returns
    -------
    t, lo, hi : numpy.ndarray
        Unchanged when short enough, else every ``per`` bins merged (the first
        one's time, the minimum of the lows, the maximum of the highs, NaN
        ignored; a trailing group of fewer bins merged on its own).
    """
    if t.size <= max_rows:
        return t, lo, hi
    per = int(np.ceil(t.size / max_rows))
    first = np.arange(0, t.size, per)  # ceil(size / per) <= max_rows groups
    return t[first], np.fmin.reduceat(lo, first), np.fmax.reduceat(hi, first)


# --- tables and events ---------------------------------------------------------------------


def table_rows(tables: Mapping[str, pa.Table], name: str) -> list[dict] | None:
    """Rows of contract table ``name`` as dicts, or None when the table was not built."""
    tab = tables.get(name)
    return None if tab is None else tab.to_pylist()


def cc_series(
    tables: Mapping[str, pa.Table], run: Run
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], str] | None:
    """EN 12299 continuous comfort per channel against position (km) or, without one, time.

    Returns ``({channel: (x, cc_ms2)}, x label)``, the position interpolated from
    the run's first position channel at each ``t_s``; None without rows.
    """
    rows = table_rows(tables, "comfort_cc")
    if not rows:
        return None
    pos = [c for c in run.select(role="position") if np.isfinite(c.samples).sum() >= 2]
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for ch in sorted({r["channel"] for r in rows}):
        rr = [r for r in rows if r["channel"] == ch]
        t = np.array([r["t_s"] for r in rr], dtype=np.float64)
        cc = np.array([np.nan if r["cc_ms2"] is None else r["cc_ms2"] for r in rr])
        if pos:
            ok = np.isfinite(pos[0].samples)
            t = np.interp(t, pos[0].times_s[ok], pos[0].samples[ok] / 1000.0)
        out[ch] = (t, cc)
    return out, ("position (km)" if pos else "time (s)")


def event_rows(tables: Mapping[str, pa.Table]) -> list[dict] | None:
    """The run's hunting events (rows of ``events``) by event number; None if not computed."""
    rows = table_rows(tables, "events")
    return None if rows is None else sorted(rows, key=lambda r: (r["event"], r["t_start_s"]))


def detail_events(events: Sequence[dict], n: int) -> list[dict]:
    """The ``n`` strongest events (largest ``peak_ms2``), back in event order."""
    ranked = sorted(events, key=lambda r: -(r.get("peak_ms2") or 0.0))[:n]
    return sorted(ranked, key=lambda r: r["event"])


def event_title(ev: Mapping) -> str:
    """One line describing an ``events`` row: number, bogie, channel, span, frequency, peak..."""
    parts = [f"event {ev['event']}", f"bogie {ev.get('bogie')}", str(ev.get("channel"))]
    parts.append(f"{ev['t_start_s']:.1f}-{ev['t_end_s']:.1f} s")
    if ev.get("frequency_hz") is not None:
        parts.append(f"{ev['frequency_hz']:.2f} Hz")
    if ev.get("peak_ms2") is not None:
        parts.append(f"peak {ev['peak_ms2']:.1f} m/s²")
    if ev.get("speed_kmh") is not None:
        parts.append(f"{ev['speed_kmh']:.0f} km/h")
    if ev.get("position_km") is not None:
        parts.append(f"km {ev['position_km']:.3f}")
    parts.append(str(ev.get("criterion")))
    return ", ".join(parts)


# --- amplitude spectra ---------------------------------------------------------------------


@dataclass(frozen=True)
class AmplitudeSpectrum:
    """Sine-equivalent amplitude spectrum of one channel over one stretch (m/s^2 peak, Hz)."""

    channel: str
    freqs_hz: np.ndarray
    amplitude: np.ndarray
    resolution_hz: float


def spectrum_from_psd(
    name: str, freqs: np.ndarray, psd: np.ndarray, resolution_hz: float
) -> AmplitudeSpectrum:
    """An :class:`AmplitudeSpectrum` from a one-sided Hann-window PSD ((m/s^2)^2/Hz).

    ``amplitude = sqrt(2 * psd * ENBW)`` with ``ENBW = HANN_ENBW_BINS * resolution_hz``
    (``resolution_hz = fs / nperseg``, not the grid spacing of a zero-padded PSD).
    """
    amp = np.sqrt(2.0 * np.asarray(psd) * HANN_ENBW_BINS * resolution_hz)
    return AmplitudeSpectrum(name, np.asarray(freqs), amp, float(resolution_hz))


def amplitude_spectrum(
    x: np.ndarray, fs: float, bin_width_hz: float, name: str = "", min_segments: int = 3
) -> AmplitudeSpectrum | None:
    """Welch amplitude spectrum of the longest finite stretch of ``x``.

    Parameters
    ----------
    x : numpy.ndarray
        Samples (m/s^2); NaN gaps.
    fs : float
        Sample rate, Hz.
    bin_width_hz : float
        Grid spacing, Hz; the segments are shortened (and zero-padded) so the
        stretch holds ``min_segments`` half-overlapping segments.
    name : str
        The channel's name, carried along.
    min_segments : int
        Segments the stretch must hold.

    Returns
    -------
    AmplitudeSpectrum or None
        None when the stretch is shorter than :data:`MIN_SPECTRUM_SAMPLES`.
    """
    y = finite_stretch(np.asarray(x, dtype=float))
    if y.size < MIN_SPECTRUM_SAMPLES:
        return None
    est = welch(y, fs=fs, bin_width_hz=bin_width_hz, min_segments=min_segments)
    if est.n_segments == 0:
        return None
    return spectrum_from_psd(name, est.freqs_hz, est.sxx, est.resolution_hz)


def wide_amplitude_spectrum(name: str, ws: WideSpectrum) -> AmplitudeSpectrum:
    """The amplitude spectrum of a raw-rate (wide-lane) PSD; its resolution is its bin spacing."""
    df = float(np.median(np.diff(ws.freqs_hz))) if ws.freqs_hz.size > 1 else ws.rate_hz
    nperseg = max(1, int(round(ws.rate_hz / df)))
    return spectrum_from_psd(name, ws.freqs_hz, ws.psd, ws.rate_hz / nperseg)


def analysis_spectrum(
    analysis: AnalysisResult | None, channel: str, event: int
) -> AmplitudeSpectrum | None:
    """The analysis stage's spectrum of ``channel`` over ``event`` (0: whole run), if it has one."""
    sp = None if analysis is None else analysis.spectra.get((channel, event))
    if sp is None:
        return None
    return spectrum_from_psd(channel, sp.freqs_hz, sp.psd, sp.resolution_hz)


def event_spectrum(
    analysis: AnalysisResult | None,
    ch: Channel,
    event: int,
    t0: float,
    t1: float,
    bin_width_hz: float,
) -> AmplitudeSpectrum | None:
    """``ch``'s amplitude spectrum over ``[t0, t1]`` s: the analysis stage's, else computed here."""
    got = analysis_spectrum(analysis, ch.name, event)
    if got is not None:
        return got
    return amplitude_spectrum(ch.slice_time(t0, t1).samples, ch.rate_hz, bin_width_hz, ch.name)


def event_spectra(ctx: RunContext, ev: Mapping) -> dict[str, AmplitudeSpectrum]:
    """Amplitude spectra of every acceleration channel over event ``ev`` (an events row), by name."""
    out = {}
    for ch in ctx.run:
        if ch.role not in ACCEL_ROLES:
            continue
        sp = event_spectrum(
            ctx.analysis,
            ch,
            int(ev["event"]),
            ev["t_start_s"],
            ev["t_end_s"],
            ctx.cfg.analysis.bin_width_hz,
        )
        if sp is not None:
            out[ch.name] = sp
    return out
