"""Panel helpers of the run report's figures (:mod:`pipeline.outputs.svgplot` panels).

What every figure bounds the same way lives here: traces min/max-downsampled
to about two points per pixel column (:data:`OVERVIEW_BINS` bins), envelopes
thinned to one bin per column, event numbers capped at
:data:`MAX_EVENT_LABELS`, log axes held to a span of decades. Colours come
from :mod:`pipeline.outputs.style`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.dsp.filters import bandpass
from pipeline.outputs.figure_data import minmax_indices, thin_envelope
from pipeline.outputs.style import EVENT_LABEL, EVENT_SHADE
from pipeline.outputs.svgplot import Panel
from pipeline.types import Channel
from pipeline.wide.lane import Envelope

OVERVIEW_BINS = 1000  # min/max bins per trace (about a panel's width in px)
MAX_EVENT_LABELS = 60  # events numbered in the overview (all are shaded)


def log_limits(ax: Panel, arrays: Sequence[np.ndarray], decades_span: float) -> None:
    """Log-axis limits from the data's maximum down ``decades_span`` (a ratio).

    So values near zero do not stretch the axis over dozens of decades.
    """
    vals = [np.asarray(a)[np.isfinite(a) & (np.asarray(a) > 0)] for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    top = max(float(v.max()) for v in vals)
    bottom = max(min(float(v.min()) for v in vals), top / decades_span)
    ax.ylim = (bottom / 1.5, top * 1.5)


def shade_events(
    ax: Panel, events: Sequence[Mapping], label: bool = False, gid_prefix: str | None = None
) -> None:
    """Shade each event's ``[t_start_s, t_end_s]``; with ``label`` the first one is "hunting".

    With ``gid_prefix`` each shading's SVG group has the class ``<gid_prefix><event>``.
    """
    for i, ev in enumerate(events):
        name = "hunting" if (label and i == 0) else None
        gid = f"{gid_prefix}{ev['event']}" if gid_prefix is not None else None
        ax.axvspan(ev["t_start_s"], ev["t_end_s"], EVENT_SHADE, alpha=0.35, label=name, gid=gid)


def number_events(ax: Panel, events: Sequence[Mapping]) -> None:
    """Each event's number at the top of its span (none past :data:`MAX_EVENT_LABELS` events)."""
    if len(events) > MAX_EVENT_LABELS:
        return
    for ev in events:
        ax.annotate(
            str(ev["event"]),
            (ev["t_start_s"] + ev["t_end_s"]) / 2,
            1.0,
            coords=("data", "axes"),
            dy=-11.0,
            anchor="middle",
            size=9.0,
            color=EVENT_LABEL,
        )


def plot_envelope(
    ax: Panel,
    env: Envelope | None,
    color: str,
    label: str | None,
    t0: float | None = None,
    t1: float | None = None,
) -> None:
    """The raw-rate min/max envelope as a band, within ``[t0, t1]`` s when given."""
    if env is None or env.t_s.size == 0:
        return
    t, lo, hi = env.t_s, env.lo, env.hi
    if t0 is not None and t1 is not None:
        sel = (t >= t0) & (t <= t1)
        t, lo, hi = t[sel], lo[sel], hi[sel]
    t, lo, hi = thin_envelope(t, lo, hi, OVERVIEW_BINS)
    ax.fill_between(t, lo, hi, color, alpha=0.25, label=label)


def plot_trace(
    ax: Panel,
    ch: Channel,
    x: np.ndarray,
    label: str | None,
    color: str,
    t0: float | None = None,
    t1: float | None = None,
    lw: float = 0.7,
) -> None:
    """``x`` (samples on ``ch``'s grid) against time, min/max-downsampled, within ``[t0, t1]`` s.

    The times of the kept samples only are computed (not the whole lane's).
    """
    i0, i1 = 0, x.size
    if t0 is not None and t1 is not None:
        i0 = max(0, int(np.floor((t0 - ch.t0_s) * ch.rate_hz)))
        i1 = min(x.size, int(np.ceil((t1 - ch.t0_s) * ch.rate_hz)) + 1)
    idx = i0 + minmax_indices(x[i0:i1], 2 * OVERVIEW_BINS)
    ax.plot(ch.t0_s + idx / ch.rate_hz, x[idx], color, lw=lw, label=label)


def log_minmax(f: np.ndarray, y: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """A spectrum on a log frequency axis bounded to ``n_bins`` log-spaced columns.

    Columns holding one or two points keep them; a fuller column keeps its
    minimum (at its first frequency) and maximum (at its last), so lines and
    peaks survive as on a pixel column. ``f`` (Hz, > 0) ascending.
    """
    if f.size <= 2 * n_bins:
        return f, y
    lf = np.log10(f)
    col = np.floor((lf - lf[0]) / max(lf[-1] - lf[0], 1e-12) * (n_bins - 1)).astype(np.int64)
    starts = np.flatnonzero(np.diff(col, prepend=-1))
    ends = np.append(starts[1:], f.size) - 1
    lo = np.fmin.reduceat(y, starts)
    hi = np.fmax.reduceat(y, starts)
    fo = np.column_stack([f[starts], f[ends]]).ravel()
    yo = np.column_stack([lo, hi]).ravel()
    return fo, yo


def bandpassed(ch: Channel, band_hz: tuple[float, float]) -> np.ndarray:
    """``ch``'s samples zero-phase band-passed to ``band_hz`` (capped at 0.45 of the rate).

    The samples unchanged when the channel is too short (64 samples) or the
    band is above the cap. Only drawn, so in the lane's own dtype: a float32
    lane's whole-run trace (the overview's) is then a float32 copy, not a
    float64 one (the float64 filter's values, rounded once).
    """
    hi = min(band_hz[1], 0.45 * ch.rate_hz)
    if ch.n_samples < 64 or hi <= band_hz[0]:
        return ch.samples
    dtype = np.float32 if ch.samples.dtype == np.float32 else np.float64
    return bandpass(ch.samples, ch.rate_hz, (band_hz[0], hi), dtype=dtype)
