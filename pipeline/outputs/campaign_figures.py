"""The campaign report's figure: identified suspension frequencies run after run.

A :class:`matplotlib.figure.Figure` built without pyplot (no backend, no display).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

#: spread of a run's markers between series, in run-axis units
SERIES_OFFSET = 0.06


def _series_errorbar(
    ax: Axes, points: Sequence[dict], runs: list[str], offset: float, label: str
) -> None:
    """One series' frequencies (Hz) with their 95 % intervals, shaded with its design range."""
    pts = [p for p in points if p.get("frequency_hz") is not None]
    x = np.array([runs.index(p["run"]) for p in pts], float) + offset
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
        label=label,
    )
    rng = next((p.get("design_range_hz") for p in pts if p.get("design_range_hz")), None)
    if rng and rng[0] is not None:
        top = rng[1] if rng[1] is not None else ax.get_ylim()[1]
        ax.axhspan(rng[0], top, color=line[0].get_color(), alpha=0.08, lw=0)


def trend_figure(points: Sequence[dict]) -> Figure:
    """Campaign trend: identified suspension frequency per equipment and direction per run.

    ``points``: mappings with ``run``, ``series`` (e.g. ``converter lateral``),
    ``frequency_hz``, optional ``ci95_hz`` ``[lo, hi]`` and ``design_range_hz``
    (Hz; :func:`pipeline.outputs.campaign_report.campaign_trend_points`).
    """
    runs = list(dict.fromkeys(p["run"] for p in points))
    series = list(dict.fromkeys(p["series"] for p in points))
    fig = Figure(figsize=(max(6.0, 1.0 + 0.6 * len(runs)), 4.2), dpi=100, layout="constrained")
    ax = fig.subplots()
    for k, s in enumerate(series):
        offset = SERIES_OFFSET * (k - (len(series) - 1) / 2)
        _series_errorbar(ax, [p for p in points if p["series"] == s], runs, offset, s)
    ax.set_xticks(range(len(runs)), runs, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("suspension frequency (Hz)")
    ax.set_title(
        "identified suspension frequency per run (95 % CI; shaded: design range)", fontsize=10
    )
    if series:
        ax.legend(fontsize=8)
    return fig
