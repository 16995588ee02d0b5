"""The run report's interval figure: per-event suspension estimates beside the whole-run interval.

One column per identified equipment and direction, two rows (suspension
frequency in Hz, damping ratio): the whole-run estimate as a line with its
95 % confidence interval shaded, and each hunting event's estimate as a
point at the event's mid-time (s since the start of the run) with its own
95 % interval as an error bar. An engineer sees both the scatter between
events and the interval the whole run claims; a scatter much wider than the
interval is a sign of model-form error or of a suspension that changes
during the run. Open intervals (null bounds) are not drawn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pipeline.outputs.style import MEASURED, MODEL

#: ``(value key, interval key, axis label)`` per row of the figure.
ROWS = (
    ("suspension_frequency_hz", "suspension_frequency_ci95_hz", "suspension frequency (Hz)"),
    ("damping_ratio", "damping_ratio_ci95", "damping ratio"),
)


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _whole_run(ax: Axes, row: Mapping, key: str, ci_key: str) -> None:
    """The whole-run estimate (line) and its interval (band), when known."""
    v, ci = row.get(key), row.get(ci_key) or [None, None]
    if not _finite(v):
        return
    ax.axhline(v, color=MODEL, lw=1.2, label="whole run")
    if _finite(ci[0]) and _finite(ci[1]):
        ax.axhspan(ci[0], ci[1], color=MODEL, alpha=0.18, lw=0, label="whole-run 95 % CI")


def _events(ax: Axes, events: Sequence[Mapping], key: str, ci_key: str) -> None:
    """Each event's estimate at its mid-time with its interval (error bar)."""
    for ev in events:
        v, ci = ev.get(key), ev.get(ci_key) or [None, None]
        if not _finite(v):
            continue
        t = 0.5 * (ev["t_start_s"] + ev["t_end_s"])
        err = None
        if _finite(ci[0]) and _finite(ci[1]):
            err = [[max(v - ci[0], 0.0)], [max(ci[1] - v, 0.0)]]
        ax.errorbar([t], [v], yerr=err, fmt="o", color=MEASURED, ms=4, capsize=3, lw=1)
        ax.annotate(str(ev["event"]), (t, v), textcoords="offset points", xytext=(4, 4), fontsize=7)


def interval_figure(equipment: Sequence[Mapping]) -> Figure | None:
    """The figure of the module docstring for ``fit.json``'s ``equipment`` rows; None without events."""
    rows = [r for r in equipment if r.get("events")]
    if not rows:
        return None
    fig = Figure(figsize=(4.2 * len(rows) + 0.8, 5.4), dpi=100, layout="constrained")
    axes = fig.subplots(2, len(rows), sharex="col", squeeze=False)
    for j, row in enumerate(rows):
        for i, (key, ci_key, label) in enumerate(ROWS):
            ax = axes[i, j]
            _whole_run(ax, row, key, ci_key)
            _events(ax, row["events"], key, ci_key)
            if j == 0:
                ax.set_ylabel(label)
        axes[0, j].set_title(f"{row.get('name')} ({row.get('direction')})", fontsize=10)
        axes[-1, j].set_xlabel("event mid-time (s)")
    axes[0, 0].legend(fontsize=7, loc="best")
    return fig
