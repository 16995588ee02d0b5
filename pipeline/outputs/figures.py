"""Figures of the run and campaign reports (matplotlib, Agg), and the data they show.

The first half of the module turns a :class:`~pipeline.context.RunContext`
into plain arrays (the hunting events as rows of the contract's table, the
car body / equipment channel pairs, per-event amplitude spectra, measured
transmissibility and the fitted 1-DOF model), and is shared with
:mod:`pipeline.outputs.recording`. The second half draws :class:`matplotlib.figure.Figure`
objects without pyplot, so no global state or display is touched.

Conventions shown in every figure:

- accelerations in m/s^2, times in s since the start of the run, frequencies in Hz;
- amplitude spectra are *sine-equivalent peak amplitudes*: a sine of amplitude
  A shows a peak of height A (``sqrt(2 * PSD * ENBW)`` with the Hann window's
  equivalent noise bandwidth ``1.5 * resolution``);
- transmissibility is ``H1 = S_xy / S_xx`` with ``S_xy = conj(X) * Y`` (scipy's
  ``csd`` convention), x the car body at the equipment's mounts and y the
  equipment: its phase is the equipment's relative to the car body, negative
  when the equipment lags.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import matplotlib

from model.roles import ACCEL_ROLES

matplotlib.use("Agg", force=False)

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter, NullLocator  # noqa: E402
from scipy import signal  # noqa: E402

from pipeline.types import Channel, Run
from pipeline.wide.lane import Envelope, WideSpectrum

HANN_ENBW_BINS = 1.5  # equivalent noise bandwidth of the Hann window, in resolution bins
OVERVIEW_BINS = 2000  # min/max bins per overview trace (about the figure's pixel width)
ZOOM_S = 2.0  # width of the per-event zoom window, s (the seed's Figure 9 shows about that)
EVENT_PAD_S = 1.0  # shown before and after an event, s
FILTER_PAD_S = 10.0  # extra data band-passed on each side of a shown stretch, s
EVENT_MAX_S = 30.0  # longest stretch of an event shown in its time-history panel, s
SPECTRUM_MAX_HZ = 60.0  # vertical spectra are shown up to here (the 49-50 Hz electromagnetic lines)
LATERAL_SPECTRUM_MAX_HZ = 30.0  # lateral ones (hunting, suspension, diamond mode) up to here
MAX_EVENT_LABELS = 60  # events numbered in the overview (all are shaded)
COLORS = {
    "bogie_frame": "#1f77b4",
    "axle_box": "#17becf",
    "car_body": "#222222",
    "equipment": "#d62728",
    "speed": "#2ca02c",
    "position": "#9467bd",
}
EVENT_SHADE = "#ffbf00"

# --- data ----------------------------------------------------------------------------------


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


def table_rows(tables: Mapping[str, object], name: str) -> list[dict] | None:
    """Rows of contract table ``name`` as dicts, or None when the table was not built."""
    tab = tables.get(name)
    if tab is None:
        return None
    return tab.to_pylist()


def event_rows(tables: Mapping[str, object]) -> list[dict] | None:
    """The run's hunting events (rows of ``events``), ordered by event number; None if not computed."""
    rows = table_rows(tables, "events")
    return None if rows is None else sorted(rows, key=lambda r: (r["event"], r["t_start_s"]))


def detail_events(events: Sequence[dict], n: int) -> list[dict]:
    """The ``n`` strongest events (largest ``peak_ms2``), back in event order."""
    ranked = sorted(events, key=lambda r: -(r.get("peak_ms2") or 0.0))[:n]
    return sorted(ranked, key=lambda r: r["event"])


def channels_of(run: Run, role: str, direction: str | None = None) -> list[Channel]:
    """The run's channels of ``role`` (and ``direction``), in name order."""
    return run.select(role=role, direction=direction)


def equipment_pairs(run: Run) -> list[tuple[Channel, Channel]]:
    """(car body, equipment) channel pairs of the same direction.

    The car-body channel is the one measured at the equipment's mounts
    (``at_equipment``), else the car-body channel nearest the equipment's
    sensor position, else the first car-body channel of that direction.
    """
    pairs = []
    for eq in run.select(role="equipment"):
        cbs = run.select(role="car_body", direction=eq.direction)
        if not cbs:
            continue
        at = [c for c in cbs if c.at_equipment == eq.equipment]
        if at:
            pairs.append((at[0], eq))
            continue
        if eq.position_m is not None and any(c.position_m is not None for c in cbs):
            placed = [c for c in cbs if c.position_m is not None]
            pairs.append((min(placed, key=lambda c: abs(c.position_m - eq.position_m)), eq))
        else:
            pairs.append((cbs[0], eq))
    return pairs


def finite_stretch(x: np.ndarray) -> np.ndarray:
    """The longest run of finite samples of ``x`` (empty when none)."""
    ok = np.isfinite(x)
    if ok.all():
        return x
    if not ok.any():
        return x[:0]
    i0, i1 = _longest_run(ok)
    return x[i0:i1]


@dataclass(frozen=True)
class AmplitudeSpectrum:
    """Sine-equivalent amplitude spectrum of one channel over one stretch (m/s^2 peak, Hz)."""

    channel: str
    freqs_hz: np.ndarray
    amplitude: np.ndarray
    resolution_hz: float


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
        Wanted resolution, Hz; coarsened so the stretch holds ``min_segments``
        half-overlapping segments.

    Returns
    -------
    AmplitudeSpectrum or None
        None when the stretch is shorter than 16 samples.
    """
    y = finite_stretch(np.asarray(x, dtype=float))
    if y.size < 16:
        return None
    nper = min(int(round(fs / bin_width_hz)), max(16, 2 * y.size // (min_segments + 1)))
    nper = min(nper, y.size)
    f, p = signal.welch(y, fs=fs, window="hann", nperseg=nper, scaling="spectrum")
    return AmplitudeSpectrum(name, f, np.sqrt(2.0 * p), fs / nper)


def spectrum_from_psd(name: str, freqs: np.ndarray, psd: np.ndarray, resolution_hz: float):
    """An :class:`AmplitudeSpectrum` from a one-sided Hann-window PSD ((m/s^2)^2/Hz)."""
    amp = np.sqrt(2.0 * np.asarray(psd) * HANN_ENBW_BINS * resolution_hz)
    return AmplitudeSpectrum(name, np.asarray(freqs), amp, float(resolution_hz))


def analysis_spectrum(analysis: object, channel: str, event: int) -> AmplitudeSpectrum | None:
    """The analysis stage's spectrum of ``channel`` over ``event``, if it kept one.

    Accepts ``analysis.spectra`` as a mapping keyed by ``(channel, event)`` or a
    sequence of objects with ``channel``, ``event``, ``freqs_hz``, ``psd`` and
    ``resolution_hz`` (:class:`pipeline.analysis.spectra.Spectrum`).
    """
    spectra = getattr(analysis, "spectra", None)
    if spectra is None:
        return None
    if isinstance(spectra, Mapping):
        items = [spectra.get((channel, event))]
    else:
        items = [s for s in spectra if getattr(s, "channel", None) == channel]
        items = [s for s in items if getattr(s, "event", None) == event]
    for s in items:
        f, p = getattr(s, "freqs_hz", None), getattr(s, "psd", None)
        if f is not None and p is not None:
            res = getattr(s, "resolution_hz", None) or float(np.median(np.diff(f)))
            return spectrum_from_psd(channel, f, p, res)
    return None


def event_spectrum(
    ctx_analysis: object, ch: Channel, event: int, t0: float, t1: float, bin_width_hz: float
) -> AmplitudeSpectrum | None:
    """``ch``'s amplitude spectrum over ``[t0, t1]``: the analysis stage's, else computed here."""
    got = analysis_spectrum(ctx_analysis, ch.name, event)
    if got is not None:
        return got
    return amplitude_spectrum(ch.slice_time(t0, t1).samples, ch.rate_hz, bin_width_hz, ch.name)


@dataclass(frozen=True)
class Transmissibility:
    """Measured and model transmissibility of one equipment against the car body."""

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


def measured_transmissibility(
    cb: Channel, eq: Channel, bin_width_hz: float, max_hz: float
) -> Transmissibility | None:
    """H1 estimate of equipment over car body (``S_xy / S_xx``, ``S_xy = conj(X) Y``) with coherence.

    Uses the longest stretch where both are finite, on the car body's grid;
    None when the channels' rates differ or the stretch is too short.
    """
    if abs(cb.rate_hz - eq.rate_hz) > 1e-9 * cb.rate_hz:
        return None
    t0, t1 = max(cb.t0_s, eq.t0_s), min(cb.t_end_s, eq.t_end_s)
    x, y = cb.slice_time(t0, t1).samples, eq.slice_time(t0, t1).samples
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return None
    i0, i1 = _longest_run(ok)
    x, y = x[i0:i1], y[i0:i1]
    if x.size < 64:
        return None
    fs = cb.rate_hz
    nper = min(int(round(fs / bin_width_hz)), max(64, x.size // 4))
    f, pxx = signal.welch(x, fs=fs, nperseg=nper)
    _, pxy = signal.csd(x, y, fs=fs, nperseg=nper)
    _, coh = signal.coherence(x, y, fs=fs, nperseg=nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = pxy / pxx
    sel = (f > 0) & (f <= max_hz)
    return Transmissibility(
        eq.equipment or eq.name,
        eq.direction or "",
        f[sel],
        np.abs(h[sel]),
        np.degrees(np.angle(h[sel])),
        coh[sel],
    )


def _longest_run(ok: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``ok`` (``ok`` has at least one True)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.view(np.int8), [0]])))
    starts, ends = edges[::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def sdof_transmissibility(f_hz: np.ndarray, fn_hz: float, zeta: float) -> np.ndarray:
    """Complex base-excited 1-DOF transmissibility ``(1 + 2 i zeta r) / (1 - r^2 + 2 i zeta r)``.

    ``r = f / fn``; the ``exp(+i omega t)`` convention, so the phase is negative
    (the mass lags its base) above resonance.
    """
    r = np.asarray(f_hz, dtype=float) / fn_hz
    return (1 + 2j * zeta * r) / (1 - r**2 + 2j * zeta * r)


def _first(d: Mapping, *keys: str):
    for k in keys:
        if k in d and d[k] is not None:
            return d[k]
    return None


def fit_entry(fit: Mapping | None, equipment: str, direction: str) -> dict | None:
    """The ``fit.json`` equipment entry of ``equipment`` in ``direction`` (None when absent)."""
    if not fit:
        return None
    for e in fit.get("equipment") or []:
        if e.get("name") == equipment and e.get("direction", direction) == direction:
            return e
    return None


def with_model(tr: Transmissibility, entry: Mapping | None) -> Transmissibility:
    """``tr`` with the fitted model overlaid.

    The fit's own model curve is used when the entry has one (a
    ``transmissibility`` mapping with ``frequency_hz`` and
    ``model_magnitude``/``model_mag`` and optionally ``model_phase_deg``);
    otherwise the 1-DOF curve of the identified ``suspension_frequency_hz`` and
    ``damping_ratio``; unchanged when the entry has neither.
    """
    if not entry:
        return tr
    curves = entry.get("transmissibility")
    if isinstance(curves, Mapping):
        f = _first(curves, "frequency_hz", "freqs_hz", "f_hz")
        mag = _first(curves, "model_ratio", "model_magnitude", "model_mag", "model")
        if f is not None and mag is not None:
            ph = _first(curves, "model_phase_deg", "model_phase")
            return _replace_model(tr, np.asarray(f, float), np.asarray(mag, float), ph, "fit model")
    fn, zeta = entry.get("suspension_frequency_hz"), entry.get("damping_ratio")
    if fn is None or zeta is None or not (fn > 0):
        return tr
    h = sdof_transmissibility(tr.freqs_hz, float(fn), float(zeta))
    label = f"1-DOF fit: {fn:.2f} Hz, zeta {zeta:.3f}"
    return _replace_model(tr, tr.freqs_hz, np.abs(h), np.degrees(np.angle(h)), label)


def _replace_model(tr, f, mag, phase, label) -> Transmissibility:
    from dataclasses import replace

    ph = None if phase is None else np.asarray(phase, float)
    return replace(tr, model_freqs_hz=f, model_magnitude=mag, model_phase_deg=ph, model_label=label)


def fit_transmissibility(entry: Mapping) -> Transmissibility | None:
    """Measured curves carried in a ``fit.json`` entry (``transmissibility`` with
    ``frequency_hz``, ``measured_ratio``, ``measured_phase_deg``, ``coherence``), or None."""
    curves = entry.get("transmissibility")
    if not isinstance(curves, Mapping):
        return None
    f = _first(curves, "frequency_hz", "freqs_hz", "f_hz")
    mag = _first(curves, "measured_ratio", "magnitude", "mag", "measured_magnitude")
    if f is None or mag is None:
        return None
    ph = _first(curves, "phase_deg", "measured_phase_deg")
    coh = _first(curves, "coherence")
    f = np.asarray(f, float)
    return Transmissibility(
        entry.get("name", ""),
        entry.get("direction", ""),
        f,
        np.asarray(mag, float),
        np.asarray(ph, float) if ph is not None else np.full(f.size, np.nan),
        np.asarray(coh, float) if coh is not None else None,
    )


# --- drawing -------------------------------------------------------------------------------


def _log_limits(ax, arrays: Sequence[np.ndarray], decades_span: float) -> None:
    """Log-axis limits from the data's maximum down ``decades_span`` (a ratio), so values near
    zero do not make matplotlib lay out ticks over dozens of decades."""
    vals = [np.asarray(a)[np.isfinite(a) & (np.asarray(a) > 0)] for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    top = max(float(v.max()) for v in vals)
    bottom = max(min(float(v.min()) for v in vals), top / decades_span)
    ax.set_ylim(bottom / 1.5, top * 1.5)
    ax.yaxis.set_major_locator(LogLocator(numticks=6))
    ax.yaxis.set_minor_locator(NullLocator())  # minor log ticks cost seconds of layout


def _shade_events(ax, events: Sequence[dict], label: bool = False) -> None:
    for i, ev in enumerate(events):
        ax.axvspan(
            ev["t_start_s"],
            ev["t_end_s"],
            color=EVENT_SHADE,
            alpha=0.35,
            lw=0,
            label="hunting" if (label and i == 0) else None,
        )


def _number_events(ax, events: Sequence[dict]) -> None:
    if len(events) > MAX_EVENT_LABELS:
        return
    for ev in events:
        ax.annotate(
            str(ev["event"]),
            ((ev["t_start_s"] + ev["t_end_s"]) / 2, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, -9),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            color="#8a5a00",
        )


def _plot_envelope(ax, env: Envelope | None, color: str, label: str, t0=None, t1=None) -> None:
    if env is None or env.t_s.size == 0:
        return
    t, lo, hi = env.t_s, env.lo, env.hi
    if t0 is not None:
        sel = (t >= t0) & (t <= t1)
        t, lo, hi = t[sel], lo[sel], hi[sel]
    if t.size > OVERVIEW_BINS:
        per = int(math.ceil(t.size / OVERVIEW_BINS))
        m = (t.size // per) * per
        t = t[:m:per]
        lo = np.fmin.reduce(lo[:m].reshape(-1, per), axis=1)
        hi = np.fmax.reduce(hi[:m].reshape(-1, per), axis=1)
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0, label=label)


def _plot_trace(ax, ch: Channel, x: np.ndarray, label: str, color: str, t0=None, t1=None, **kw):
    t = ch.times_s
    if t0 is not None:
        i0 = max(0, int(np.floor((t0 - ch.t0_s) * ch.rate_hz)))
        i1 = min(ch.n_samples, int(np.ceil((t1 - ch.t0_s) * ch.rate_hz)) + 1)
        t, x = t[i0:i1], x[i0:i1]
    t, x = minmax_downsample(t, x, 2 * OVERVIEW_BINS)
    ax.plot(t, x, color=color, lw=kw.pop("lw", 0.7), label=label, **kw)


def _bandpassed(ch: Channel, band_hz: tuple[float, float]) -> np.ndarray:
    from pipeline.dsp.filters import bandpass

    hi = min(band_hz[1], 0.45 * ch.rate_hz)
    if ch.n_samples < 64 or hi <= band_hz[0]:
        return ch.samples
    return bandpass(ch.samples, ch.rate_hz, (band_hz[0], hi))


def overview_figure(
    run: Run,
    envelopes: Mapping[str, Envelope],
    events: Sequence[dict],
    band_hz: tuple[float, float],
) -> Figure:
    """Run overview: speed, position and each bogie frame's lateral acceleration.

    The frame panels show the raw-rate min/max envelope (light) and the
    analysis lane band-passed to ``band_hz`` (line); hunting events are shaded.
    """
    frames = channels_of(run, "bogie_frame", "lateral") or channels_of(run, "bogie_frame")
    track = channels_of(run, "speed")[:1] + channels_of(run, "position")[:1]
    n = max(1, len(track) + len(frames))
    fig = Figure(figsize=(11, 1.2 + 1.7 * n), dpi=100, layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    k = 0
    for ch in track:
        ax = axes[k]
        scale, unit = (3.6, "km/h") if ch.role == "speed" else (1e-3, "km")
        _plot_trace(ax, ch, ch.samples * scale, ch.name, COLORS[ch.role])
        ax.set_ylabel(f"{ch.role}\n{unit}")
        _shade_events(ax, events)
        k += 1
    for ch in frames:
        ax = axes[k]
        _plot_envelope(ax, envelopes.get(ch.name), "#7f7f7f", "raw (min/max)")
        _plot_trace(
            ax, ch, _bandpassed(ch, band_hz), f"{band_hz[0]:g}-{band_hz[1]:g} Hz", COLORS[ch.role]
        )
        _shade_events(ax, events, label=True)
        _number_events(ax, [e for e in events if e.get("channel") in (None, ch.name)])
        ax.set_ylabel(f"{ch.name}\nm/s²")
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=3, frameon=False)
        k += 1
    if k == 0:
        axes[0].text(
            0.5,
            0.5,
            "no speed, position or bogie-frame channel",
            ha="center",
            transform=axes[0].transAxes,
        )
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{run.name}: overview ({len(events)} hunting event(s) shaded)", fontsize=11)
    return fig


@dataclass(frozen=True)
class _Row:
    title: str
    channels: list[Channel]


def _event_rows(run: Run) -> list[_Row]:
    rows = []
    frames = channels_of(run, "bogie_frame", "lateral")
    if frames:
        rows.append(_Row("bogie frame, lateral", frames))
    for d in ("lateral", "vertical"):
        chs = channels_of(run, "car_body", d) + channels_of(run, "equipment", d)
        if chs:
            rows.append(_Row(f"car body and equipment, {d}", chs))
    return rows


def _peak_time(ch: Channel | None, t0: float, t1: float) -> float:
    if ch is None:
        return t0
    part = ch.slice_time(t0, t1)
    if part.n_samples == 0 or not np.isfinite(part.samples).any():
        return t0
    return float(part.t0_s + np.nanargmax(np.abs(part.samples)) / part.rate_hz)


def event_figure(
    run: Run,
    envelopes: Mapping[str, Envelope],
    event: Mapping,
    band_hz: tuple[float, float],
    spectra: Mapping[str, AmplitudeSpectrum],
    peaks: Sequence[dict],
) -> Figure:
    """One hunting event as the seed's Figures 9, 10 and 13.

    Rows: bogie frame lateral (raw envelope and band-passed, Figure 9), car
    body and equipment lateral (Figure 10), vertical (Figure 13). Columns:
    the event (at most :data:`EVENT_MAX_S`, padded by :data:`EVENT_PAD_S`),
    a :data:`ZOOM_S` zoom centred on the frame's largest band-passed peak, and
    the amplitude spectra over the event with the event's ranked peaks labelled.
    """
    rows = _event_rows(run) or [_Row("no acceleration channel", [])]
    t0 = event["t_start_s"] - EVENT_PAD_S
    t1 = min(event["t_end_s"], event["t_start_s"] + EVENT_MAX_S) + EVENT_PAD_S
    fig = Figure(figsize=(13, 0.9 + 2.3 * len(rows)), dpi=100, layout="constrained")
    axes = fig.subplots(len(rows), 3, squeeze=False, gridspec_kw={"width_ratios": [2.2, 1.3, 1.8]})
    frame = (
        rows[0].channels[0]
        if rows[0].channels and rows[0].channels[0].role == "bogie_frame"
        else None
    )
    tp = event["t_start_s"]
    if frame is not None:
        part = frame.slice_time(event["t_start_s"] - FILTER_PAD_S, event["t_end_s"] + FILTER_PAD_S)
        tp = _peak_time(
            part.evolve("band-pass", samples=_bandpassed(part, band_hz)),
            event["t_start_s"],
            event["t_end_s"],
        )
    z0, z1 = tp - ZOOM_S / 2, tp + ZOOM_S / 2
    for r, row in enumerate(rows):
        for c, (a, b) in enumerate(((t0, t1), (z0, z1))):
            ax = axes[r, c]
            _shade_events(ax, [event])
            for ch in row.channels:
                color = _channel_color(ch, row.channels)
                if ch.role == "bogie_frame":
                    part = ch.slice_time(a - FILTER_PAD_S, b + FILTER_PAD_S)
                    if c == 0:
                        _plot_envelope(
                            ax, envelopes.get(ch.name), "#7f7f7f", _raw_label(ch, row), a, b
                        )
                    else:  # the zoom: unfiltered analysis lane, as the seed's Figure 9
                        _plot_trace(
                            ax,
                            part,
                            part.samples,
                            _raw_label(ch, row, "unfiltered"),
                            "#9a9a9a",
                            a,
                            b,
                            lw=0.6,
                        )
                    _plot_trace(ax, part, _bandpassed(part, band_hz), ch.name, color, a, b)
                else:
                    _plot_trace(ax, ch, ch.samples, ch.name, color, a, b)
            ax.set_xlim(a, b)
            ax.set_ylabel("m/s²")
            if c == 0:
                ax.set_title(row.title, fontsize=9, loc="left")
                ax.legend(loc="upper right", fontsize=7, ncol=2)
            else:
                ax.set_title(f"{ZOOM_S:g} s zoom", fontsize=9, loc="left")
        vertical = any(ch.direction == "vertical" for ch in row.channels)
        max_hz = SPECTRUM_MAX_HZ if vertical else LATERAL_SPECTRUM_MAX_HZ
        _spectrum_panel(axes[r, 2], row.channels, spectra, peaks, max_hz)
    for c in range(2):
        axes[-1, c].set_xlabel("time (s)")
    axes[-1, 2].set_xlabel("frequency (Hz)")
    fig.suptitle(_event_title(event), fontsize=11)
    return fig


def _raw_label(ch: Channel, row: _Row, what: str = "raw (min/max)") -> str | None:
    return what if ch is row.channels[0] else None


def _channel_color(ch: Channel, group: Sequence[Channel]) -> str:
    same = [c for c in group if c.role == ch.role]
    base = COLORS[ch.role]
    if len(same) <= 1:
        return base
    palette = {
        "bogie_frame": ["#1f77b4", "#6baed6", "#08306b"],
        "car_body": ["#222222", "#7f7f7f", "#8c564b"],
        "equipment": ["#d62728", "#ff7f0e", "#e377c2"],
    }.get(ch.role, [base])
    return palette[same.index(ch) % len(palette)]


def _event_title(ev: Mapping) -> str:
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


def _spectrum_panel(ax, chs, spectra, peaks, max_hz: float = SPECTRUM_MAX_HZ) -> None:
    top = 0.0
    for ch in chs:
        sp = spectra.get(ch.name)
        if sp is None:
            continue
        sel = sp.freqs_hz <= SPECTRUM_MAX_HZ
        ax.plot(
            sp.freqs_hz[sel],
            sp.amplitude[sel],
            color=_channel_color(ch, chs),
            lw=0.8,
            label=ch.name,
        )
        top = max(top, float(np.nanmax(sp.amplitude[sel])) if sel.any() else 0.0)
        mine = sorted(
            (p for p in peaks if p["channel"] == ch.name), key=lambda p: p["frequency_hz"]
        )
        for i, pk in enumerate(mine):
            f, a = pk["frequency_hz"], pk.get("amplitude_ms2")
            y = a if a is not None else float(np.interp(f, sp.freqs_hz, sp.amplitude))
            ax.plot([f], [y], "v", ms=4, color=_channel_color(ch, chs))
            txt = f"{f:.1f}" + (f" {pk['label']}" if pk.get("label") else "")
            ax.annotate(
                txt, (f, y), xytext=(3, 3 + 8 * (i % 3)), textcoords="offset points", fontsize=6.5
            )
    ax.set_xlim(0, max_hz)
    if top > 0:
        ax.set_ylim(0, 1.2 * top)
    ax.set_ylabel("amplitude (m/s²)")
    ax.set_title("spectra over the event, peaks labelled", fontsize=9, loc="left")
    if top > 0:
        ax.legend(loc="upper right", fontsize=7)
    else:
        ax.text(0.5, 0.5, "no spectrum (event too short)", ha="center", transform=ax.transAxes)


def transmissibility_figure(items: Sequence[Transmissibility], coupling: Sequence[dict]) -> Figure:
    """Magnitude, phase and coherence of each equipment against the car body.

    Measured H1 (line), the fitted model (dashed) when available, and the
    ``coupling`` table's values at labelled frequencies (markers).
    """
    n = max(1, len(items))
    fig = Figure(figsize=(4.2 * n + 0.8, 7.2), dpi=100, layout="constrained")
    axes = fig.subplots(3, n, sharex="col", squeeze=False)
    for j, tr in enumerate(items):
        mag, ph, coh = axes[0, j], axes[1, j], axes[2, j]
        mag.semilogy(tr.freqs_hz, tr.magnitude, color="#d62728", lw=0.9, label="measured H1")
        ph.plot(tr.freqs_hz, tr.phase_deg, color="#d62728", lw=0.9)
        if tr.coherence is not None:
            coh.plot(tr.freqs_hz, tr.coherence, color="#555555", lw=0.9)
        if tr.model_magnitude is not None:
            mf = tr.model_freqs_hz
            sel = mf <= tr.freqs_hz.max() if tr.freqs_hz.size else slice(None)
            mag.semilogy(
                mf[sel], tr.model_magnitude[sel], "--", color="#1f77b4", label=tr.model_label
            )
            if tr.model_phase_deg is not None:
                ph.plot(mf[sel], tr.model_phase_deg[sel], "--", color="#1f77b4")
        pts = [
            r for r in coupling if r["equipment"] == tr.equipment and r["direction"] == tr.direction
        ]
        for r in pts:
            whole = r.get("event", 0) == 0
            style = {
                "marker": "o",
                "ms": 4,
                "ls": "none",
                "color": "k",
                "mfc": "k" if whole else "none",
            }
            if r.get("ratio") is not None:
                mag.plot([r["frequency_hz"]], [r["ratio"]], **style)
                if whole:
                    mag.annotate(
                        r.get("label") or "",
                        (r["frequency_hz"], r["ratio"]),
                        fontsize=6.5,
                        xytext=(3, 3),
                        textcoords="offset points",
                    )
            if r.get("phase_deg") is not None:
                ph.plot([r["frequency_hz"]], [r["phase_deg"]], **style)
            if r.get("coherence") is not None:
                coh.plot([r["frequency_hz"]], [r["coherence"]], **style)
        _log_limits(
            mag, [tr.magnitude, *(() if tr.model_magnitude is None else (tr.model_magnitude,))], 1e4
        )
        mag.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0), numticks=12))
        mag.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        mag.yaxis.set_minor_formatter(NullFormatter())
        mag.set_title(f"{tr.equipment} / car body, {tr.direction}", fontsize=9)
        mag.legend(fontsize=7, loc="upper right")
        ph.set_ylim(-185, 185)
        ph.set_yticks([-180, -90, 0, 90, 180])
        coh.set_ylim(0, 1.05)
        coh.set_xlabel("frequency (Hz)")
    axes[0, 0].set_ylabel("|H| (equipment / car body)")
    axes[1, 0].set_ylabel("phase (deg)")
    axes[2, 0].set_ylabel("coherence")
    return fig


@dataclass(frozen=True)
class ModelComparison:
    """A measured and a model PSD of one channel ((m/s^2)^2/Hz against Hz) and the agreement."""

    name: str
    direction: str
    freqs_hz: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    metrics: dict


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
            c = row.get("curves") or {}
            f, m, y = c.get("frequency_hz"), c.get("measured_psd"), c.get("model_psd")
            if f is None or m is None or y is None:
                continue
            metrics = {k: v for k, v in row.items() if k != "curves"}
            out.append(
                ModelComparison(
                    str(row.get("channel", "?")),
                    str(direction),
                    np.asarray(f, float),
                    np.asarray(m, float),
                    np.asarray(y, float),
                    metrics,
                )
            )
    return out


def model_skipped(fit: Mapping | None) -> list[str]:
    """Directions the model comparison skipped, with the reason."""
    src = (fit or {}).get("model_vs_measurement")
    if not isinstance(src, Mapping):
        return []
    return [
        f"{d}: {b['skipped']}" for d, b in src.items() if isinstance(b, Mapping) and "skipped" in b
    ]


def model_comparison_figure(items: Sequence[ModelComparison]) -> Figure:
    """Model (dashed) against measured (line) PSDs, one panel per channel."""
    n = max(1, len(items))
    cols = min(3, n)
    nrows = int(math.ceil(n / cols))
    fig = Figure(figsize=(4.3 * cols, 2.8 * nrows + 0.4), dpi=100, layout="constrained")
    axes = fig.subplots(nrows, cols, squeeze=False).ravel()
    for ax, it in zip(axes, items, strict=False):
        ax.semilogy(it.freqs_hz, it.measured, color="#d62728", lw=0.9, label="measured")
        ax.semilogy(it.freqs_hz, it.model, "--", color="#1f77b4", lw=0.9, label="model")
        _log_limits(ax, [it.measured, it.model], 1e6)
        ax.set_title(f"{it.name} ({it.direction})", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("PSD ((m/s²)²/Hz)")
        ax.legend(fontsize=7)
    for ax in axes[len(items) :]:
        ax.set_visible(False)
    return fig


def comfort_figure(rows: Sequence[dict]) -> Figure:
    """Sperling Wz per channel and EN 12299 N_MV over the run (one step per evaluation block)."""
    chans = sorted({r["channel"] for r in rows})
    nmv = [r for r in rows if r.get("nmv") is not None]
    n = 2 if nmv else 1
    fig = Figure(figsize=(11, 1.0 + 2.2 * n), dpi=100, layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for ch in chans:
        rr = sorted(
            (r for r in rows if r["channel"] == ch and r.get("sperling_wz") is not None),
            key=lambda r: r["t_start_s"],
        )
        if rr:
            t = [v for r in rr for v in (r["t_start_s"], r["t_end_s"])]
            y = [r["sperling_wz"] for r in rr for _ in (0, 1)]
            axes[0].plot(t, y, lw=1.0, label=ch)
    axes[0].set_ylabel("Sperling Wz")
    axes[0].legend(fontsize=7, ncol=4)
    for lvl, txt in ((2.5, "2.5 very good/good"), (2.75, "2.75 good/satisfactory"), (3.0, "3.0")):
        axes[0].axhline(lvl, color="#bbbbbb", lw=0.6, ls=":")
        axes[0].annotate(
            txt, (0, lvl), xycoords=("axes fraction", "data"), fontsize=6, color="#888888"
        )
    if nmv:
        for ch in sorted({r["channel"] for r in nmv}):
            rr = sorted((r for r in nmv if r["channel"] == ch), key=lambda r: r["t_start_s"])
            t = [v for r in rr for v in (r["t_start_s"], r["t_end_s"])]
            y = [r["nmv"] for r in rr for _ in (0, 1)]
            axes[1].plot(t, y, lw=1.2, label=ch)
        axes[1].set_ylabel("N_MV")
        axes[1].legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    return fig


def wide_spectra_figure(spectra: Mapping[str, WideSpectrum], run: Run) -> Figure:
    """Raw-rate Welch PSDs (log-log) per role: lines such as 49-50 Hz and the axle boxes' band."""
    roles = [
        r for r in ACCEL_ROLES if any(n in spectra for n in (c.name for c in run.select(role=r)))
    ]
    n = max(1, len(roles))
    fig = Figure(figsize=(11, 1.0 + 2.2 * n), dpi=100, layout="constrained")
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for ax, role in zip(axes, roles, strict=False):
        chs = [c for c in run.select(role=role) if c.name in spectra]
        for ch in chs:
            sp = spectra[ch.name]
            sel = sp.freqs_hz > 0
            ax.loglog(
                sp.freqs_hz[sel],
                sp.psd[sel],
                lw=0.7,
                color=_channel_color(ch, chs),
                label=f"{ch.name} ({sp.rate_hz:g} Hz, {sp.n_segments} seg.)",
            )
        _log_limits(ax, [spectra[c.name].psd[spectra[c.name].freqs_hz > 0] for c in chs], 1e8)
        ax.set_ylabel("PSD ((m/s²)²/Hz)")
        ax.set_title(role.replace("_", " "), fontsize=9, loc="left")
        ax.legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("frequency (Hz)")
    return fig


def trend_figure(points: Sequence[dict]) -> Figure:
    """Campaign trend: identified suspension frequency per equipment and direction per run.

    ``points``: mappings with ``run``, ``series`` (e.g. ``converter lateral``),
    ``frequency_hz``, optional ``ci95_hz`` ``[lo, hi]`` and ``design_range_hz``.
    """
    runs = list(dict.fromkeys(p["run"] for p in points))
    series = list(dict.fromkeys(p["series"] for p in points))
    fig = Figure(figsize=(max(6.0, 1.0 + 0.6 * len(runs)), 4.2), dpi=100, layout="constrained")
    ax = fig.subplots()
    for k, s in enumerate(series):
        pts = [p for p in points if p["series"] == s and p.get("frequency_hz") is not None]
        x = np.array([runs.index(p["run"]) for p in pts], float) + 0.06 * (
            k - (len(series) - 1) / 2
        )
        y = np.array([p["frequency_hz"] for p in pts], float)
        lo = np.array([(p.get("ci95_hz") or [v, v])[0] for p, v in zip(pts, y, strict=True)], float)
        hi = np.array([(p.get("ci95_hz") or [v, v])[1] for p, v in zip(pts, y, strict=True)], float)
        line = ax.errorbar(
            x,
            y,
            yerr=[np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)],
            fmt="o-",
            ms=4,
            capsize=3,
            label=s,
        )
        rng = next((p.get("design_range_hz") for p in pts if p.get("design_range_hz")), None)
        if rng and rng[0] is not None:
            top = rng[1] if rng[1] is not None else ax.get_ylim()[1]
            ax.axhspan(rng[0], top, color=line[0].get_color(), alpha=0.08, lw=0)
    ax.set_xticks(range(len(runs)), runs, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("suspension frequency (Hz)")
    ax.set_title(
        "identified suspension frequency per run (95 % CI; shaded: design range)", fontsize=10
    )
    if series:
        ax.legend(fontsize=8)
    return fig
