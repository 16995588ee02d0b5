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
- transmissibility is ``H1 = S_xy / S_xx`` with ``S_xy = conj(X) * Y``, x the
  car body at the equipment's mounts and y the equipment (the pairing rule of
  :func:`pipeline.analysis.coupling.equipment_pairs`): its phase is the
  equipment's relative to the car body, negative when the equipment lags. The
  model curve is :func:`model.identify.base_transmissibility` (``e^{+i w t}``,
  so it is negative above resonance too).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pyarrow as pa

from model.identify import base_transmissibility
from model.roles import ACCEL_ROLES
from model.spectral import enbw_hz, window
from pipeline.analysis.coupling import equipment_pairs
from pipeline.analysis.stage import AnalysisResult
from pipeline.context import RunContext
from pipeline.dsp.gaps import finite_stretch, longest_run
from pipeline.dsp.welch import welch
from pipeline.types import Channel
from pipeline.wide.lane import WideSpectrum

#: equivalent noise bandwidth of the kernel's (Hann) window, in resolution bins (1.5)
HANN_ENBW_BINS = enbw_hz(window(256), 256.0)
MIN_SPECTRUM_SAMPLES = 16  # shortest stretch given an amplitude spectrum
MIN_TRANSMISSIBILITY_SAMPLES = 64  # shortest common stretch given a transmissibility
TRANSMISSIBILITY_SEGMENTS = (
    7  # half-overlapping segments at least, so the coherence means something
)
SPECTRUM_MAX_HZ = 60.0  # spectra are shown up to here (the 49-50 Hz electromagnetic lines)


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
    n = x.size
    if n <= max_points:
        return t, x
    per = int(math.ceil(2 * n / max(2, max_points)))
    nb = n // per
    m = nb * per
    xb = x[:m].reshape(nb, per)
    tb = t[:m].reshape(nb, per)
    with np.errstate(invalid="ignore"):
        filled_lo = np.where(np.isnan(xb), np.inf, xb)
        filled_hi = np.where(np.isnan(xb), -np.inf, xb)
    ilo, ihi = filled_lo.argmin(axis=1), filled_hi.argmax(axis=1)
    first, second = np.minimum(ilo, ihi), np.maximum(ilo, ihi)
    rows = np.arange(nb)
    t_out = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    x_out = np.column_stack([xb[rows, first], xb[rows, second]]).ravel()
    return t_out, x_out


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
        one's time, the minimum of the lows, the maximum of the highs; a
        trailing partial group is dropped).
    """
    if t.size <= max_rows:
        return t, lo, hi
    per = int(np.ceil(t.size / max_rows))
    m = (t.size // per) * per
    return (
        t[:m:per],
        np.fmin.reduce(lo[:m].reshape(-1, per), axis=1),
        np.fmax.reduce(hi[:m].reshape(-1, per), axis=1),
    )


# --- tables and events ---------------------------------------------------------------------


def table_rows(tables: Mapping[str, pa.Table], name: str) -> list[dict] | None:
    """Rows of contract table ``name`` as dicts, or None when the table was not built."""
    tab = tables.get(name)
    return None if tab is None else tab.to_pylist()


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


# --- transmissibility ----------------------------------------------------------------------


@dataclass(frozen=True)
class Transmissibility:
    """Measured and model transmissibility of one equipment against the car body.

    ``magnitude`` is ``|H1|`` (equipment over car body), ``phase_deg`` its
    phase (negative: the equipment lags), ``coherence`` in [0, 1]; the
    ``model_*`` curves are on their own grid ``model_freqs_hz``.
    """

    equipment: str
    direction: str
    freqs_hz: np.ndarray
    magnitude: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray | None
    model_freqs_hz: np.ndarray | None = None
    model_magnitude: np.ndarray | None = None
    model_phase_deg: np.ndarray | None = None
    model_label: str = ""


def _common_stretch(cb: Channel, eq: Channel) -> tuple[np.ndarray, np.ndarray]:
    """Both channels' samples over their longest common stretch where both are finite."""
    t0, t1 = max(cb.t0_s, eq.t0_s), min(cb.t_end_s, eq.t_end_s)
    x, y = cb.slice_time(t0, t1).samples, eq.slice_time(t0, t1).samples
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return x[:0], y[:0]
    i0, i1 = longest_run(ok)
    return x[i0:i1], y[i0:i1]


def measured_transmissibility(
    cb: Channel, eq: Channel, bin_width_hz: float, max_hz: float
) -> Transmissibility | None:
    """H1 of equipment over car body (``S_xy / S_xx``, ``S_xy = conj(X) Y``) with coherence.

    Parameters
    ----------
    cb, eq : Channel
        The car body at the equipment's mounts (x) and the equipment (y).
    bin_width_hz : float
        Grid spacing, Hz (segments shortened so the stretch holds
        :data:`TRANSMISSIBILITY_SEGMENTS`).
    max_hz : float
        Highest frequency kept, Hz (0 Hz is dropped).

    Returns
    -------
    Transmissibility or None
        On the longest stretch where both are finite; None when the rates
        differ or the stretch is shorter than :data:`MIN_TRANSMISSIBILITY_SAMPLES`.
    """
    if abs(cb.rate_hz - eq.rate_hz) > 1e-9 * cb.rate_hz:
        return None
    x, y = _common_stretch(cb, eq)
    if x.size < MIN_TRANSMISSIBILITY_SAMPLES:
        return None
    est = welch(
        x, y, fs=cb.rate_hz, bin_width_hz=bin_width_hz, min_segments=TRANSMISSIBILITY_SEGMENTS
    )
    if est.n_segments == 0 or est.syy is None or est.sxy is None:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        h = est.sxy / est.sxx
        coh = np.abs(est.sxy) ** 2 / (est.sxx * est.syy)
    sel = (est.freqs_hz > 0) & (est.freqs_hz <= max_hz)
    return Transmissibility(
        eq.equipment or eq.name,
        eq.direction or "",
        est.freqs_hz[sel],
        np.abs(h[sel]),
        np.degrees(np.angle(h[sel])),
        coh[sel],
    )


def fit_entry(fit: Mapping | None, equipment: str, direction: str) -> dict | None:
    """The ``fit.json`` equipment entry of ``equipment`` in ``direction`` (None when absent)."""
    if not fit:
        return None
    for e in fit.get("equipment") or []:
        if e.get("name") == equipment and e.get("direction", direction) == direction:
            return e
    return None


def _curves(entry: Mapping) -> Mapping:
    """The ``transmissibility`` curves of a ``fit.json`` equipment entry (empty when none)."""
    curves = entry.get("transmissibility")
    return curves if isinstance(curves, Mapping) else {}


def _array(curves: Mapping, key: str) -> np.ndarray | None:
    v = curves.get(key)
    return None if v is None else np.asarray(v, dtype=float)


def fit_transmissibility(entry: Mapping) -> Transmissibility | None:
    """The measured curves a ``fit.json`` entry carries, or None.

    ``entry["transmissibility"]`` holds ``frequency_hz``, ``measured_ratio``,
    ``measured_phase_deg`` and ``coherence`` (the fit stage's thinned H1).
    """
    curves = _curves(entry)
    f, mag = _array(curves, "frequency_hz"), _array(curves, "measured_ratio")
    if f is None or mag is None:
        return None
    ph = _array(curves, "measured_phase_deg")
    return Transmissibility(
        entry.get("name", ""),
        entry.get("direction", ""),
        f,
        mag,
        ph if ph is not None else np.full(f.size, np.nan),
        _array(curves, "coherence"),
    )


def with_model(tr: Transmissibility, entry: Mapping | None) -> Transmissibility:
    """``tr`` with the fitted model overlaid.

    The fit's own model curve when the entry carries one (``transmissibility``
    with ``frequency_hz``, ``model_ratio`` and ``model_phase_deg``); otherwise
    :func:`model.identify.base_transmissibility` of the identified
    ``suspension_frequency_hz`` and ``damping_ratio`` on ``tr``'s grid;
    ``tr`` unchanged when the entry has neither.
    """
    if not entry:
        return tr
    curves = _curves(entry)
    f, mag = _array(curves, "frequency_hz"), _array(curves, "model_ratio")
    if f is not None and mag is not None:
        ph = _array(curves, "model_phase_deg")
        return replace(
            tr, model_freqs_hz=f, model_magnitude=mag, model_phase_deg=ph, model_label="fit model"
        )
    fn, zeta = entry.get("suspension_frequency_hz"), entry.get("damping_ratio")
    if fn is None or zeta is None or not (fn > 0):
        return tr
    h = base_transmissibility(tr.freqs_hz, float(fn), float(zeta))
    return replace(
        tr,
        model_freqs_hz=tr.freqs_hz,
        model_magnitude=np.abs(h),
        model_phase_deg=np.degrees(np.angle(h)),
        model_label=f"1-DOF fit: {fn:.2f} Hz, zeta {zeta:.3f}",
    )


def transmissibilities(ctx: RunContext) -> list[Transmissibility]:
    """Measured transmissibility of every (car body, equipment) pair, with the fitted model.

    Pairs by :func:`pipeline.analysis.coupling.equipment_pairs`. Curves carried
    in ``fit.json`` (``equipment[i].transmissibility``) win over the ones
    estimated here from the whole run (at twice the analysis bin width, up to
    ``max(2 * band high, 20)`` Hz).
    """
    out = []
    an = ctx.cfg.analysis
    hi = max(2 * an.band_hz[1], 20.0)
    pairs, _ = equipment_pairs(ctx.run)
    for pair in pairs:
        entry = fit_entry(ctx.fit, pair.equipment_name, pair.direction)
        tr = fit_transmissibility(entry) if entry else None
        if tr is None:
            tr = measured_transmissibility(pair.car_body, pair.equipment, 2 * an.bin_width_hz, hi)
        if tr is not None:
            out.append(with_model(tr, entry))
    return out


# --- model against measurement -------------------------------------------------------------


@dataclass(frozen=True)
class ModelComparison:
    """A measured and a model PSD of one channel ((m/s^2)^2/Hz against Hz) and the agreement."""

    name: str
    direction: str
    freqs_hz: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    metrics: dict


def _comparison(direction: str, row: Mapping) -> ModelComparison | None:
    c = row.get("curves") or {}
    f, m, y = c.get("frequency_hz"), c.get("measured_psd"), c.get("model_psd")
    if f is None or m is None or y is None:
        return None
    return ModelComparison(
        str(row.get("channel", "?")),
        direction,
        np.asarray(f, float),
        np.asarray(m, float),
        np.asarray(y, float),
        {k: v for k, v in row.items() if k != "curves"},
    )


def model_comparisons(fit: Mapping | None) -> list[ModelComparison]:
    """Model-vs-measurement spectra from ``fit["model_vs_measurement"]``.

    The fit stage's shape: per direction a mapping with ``channels``, each
    with ``channel``, ``curves`` (``frequency_hz``, ``measured_psd``,
    ``model_psd``) and agreement metrics (``level_error_db``, ``rms_ratio``,
    ``phase_error_deg``); a direction may instead hold ``skipped``. Empty when
    the fit has none.
    """
    src = (fit or {}).get("model_vs_measurement")
    if not isinstance(src, Mapping):
        return []
    out = []
    for direction, block in src.items():
        rows = block.get("channels") if isinstance(block, Mapping) else None
        for row in rows or []:
            item = _comparison(str(direction), row)
            if item is not None:
                out.append(item)
    return out


def model_skipped(fit: Mapping | None) -> list[str]:
    """Directions the model comparison skipped, with the reason."""
    src = (fit or {}).get("model_vs_measurement")
    if not isinstance(src, Mapping):
        return []
    return [
        f"{d}: {b['skipped']}" for d, b in src.items() if isinstance(b, Mapping) and "skipped" in b
    ]
