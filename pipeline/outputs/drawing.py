"""Axes helpers shared by the run and campaign figures (matplotlib, Agg, no pyplot).

Figures are :class:`matplotlib.figure.Figure` objects built without pyplot, so
no global state or display is touched; the Agg backend is selected here once
for every figure module. Colours come from :mod:`pipeline.outputs.style`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import LogLocator, NullLocator

from pipeline.dsp.filters import bandpass
from pipeline.outputs.figure_data import minmax_downsample, thin_envelope
from pipeline.outputs.style import EVENT_LABEL, EVENT_SHADE
from pipeline.types import Channel
from pipeline.wide.lane import Envelope

matplotlib.use("Agg", force=False)  # only pyplot would use a backend; never a display

OVERVIEW_BINS = 2000  # min/max bins per trace (about a figure's pixel width)
MAX_EVENT_LABELS = 60  # events numbered in the overview (all are shaded)


def log_limits(ax: Axes, arrays: Sequence[np.ndarray], decades_span: float) -> None:
    """Log-axis limits from the data's maximum down ``decades_span`` (a ratio).

    So values near zero do not make matplotlib lay out ticks over dozens of
    decades; minor ticks are switched off (they cost seconds of layout).
    """
    vals = [np.asarray(a)[np.isfinite(a) & (np.asarray(a) > 0)] for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return
    top = max(float(v.max()) for v in vals)
    bottom = max(min(float(v.min()) for v in vals), top / decades_span)
    ax.set_ylim(bottom / 1.5, top * 1.5)
    ax.yaxis.set_major_locator(LogLocator(numticks=6))
    ax.yaxis.set_minor_locator(NullLocator())


def shade_events(ax: Axes, events: Sequence[Mapping], label: bool = False) -> None:
    """Shade each event's ``[t_start_s, t_end_s]``; with ``label`` the first one is "hunting"."""
    for i, ev in enumerate(events):
        ax.axvspan(
            ev["t_start_s"],
            ev["t_end_s"],
            color=EVENT_SHADE,
            alpha=0.35,
            lw=0,
            label="hunting" if (label and i == 0) else None,
        )


def number_events(ax: Axes, events: Sequence[Mapping]) -> None:
    """Each event's number at the top of its span (none past :data:`MAX_EVENT_LABELS` events)."""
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
            color=EVENT_LABEL,
        )


def plot_envelope(
    ax: Axes,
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
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0, label=label)


def plot_trace(
    ax: Axes,
    ch: Channel,
    x: np.ndarray,
    label: str | None,
    color: str,
    t0: float | None = None,
    t1: float | None = None,
    lw: float = 0.7,
) -> None:
    """``x`` (samples on ``ch``'s grid) against time, min/max-downsampled, within ``[t0, t1]`` s."""
    t = ch.times_s
    if t0 is not None and t1 is not None:
        i0 = max(0, int(np.floor((t0 - ch.t0_s) * ch.rate_hz)))
        i1 = min(ch.n_samples, int(np.ceil((t1 - ch.t0_s) * ch.rate_hz)) + 1)
        t, x = t[i0:i1], x[i0:i1]
    t, x = minmax_downsample(t, x, 2 * OVERVIEW_BINS)
    ax.plot(t, x, color=color, lw=lw, label=label)


def bandpassed(ch: Channel, band_hz: tuple[float, float]) -> np.ndarray:
    """``ch``'s samples zero-phase band-passed to ``band_hz`` (capped at 0.45 of the rate).

    The samples unchanged when the channel is too short (64 samples) or the
    band is above the cap.
    """
    hi = min(band_hz[1], 0.45 * ch.rate_hz)
    if ch.n_samples < 64 or hi <= band_hz[0]:
        return ch.samples
    return bandpass(ch.samples, ch.rate_hz, (band_hz[0], hi))
