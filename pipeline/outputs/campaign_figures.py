"""The campaign report's figures: identified suspension frequencies run after run, hunting
frequency against speed with iso-conicity lines, equivalent conicity over the campaign, the
kinematic mode's damping against speed with the extrapolated critical speed.

:class:`~pipeline.outputs.svgfigure.Figure` s (inline SVG, fixed layout, written
once), as the run report's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.analysis.margin import SpeedTrend
from pipeline.analysis.stability import klingel_frequency_hz
from pipeline.outputs.style import GUIDE, GUIDE_TEXT, cycle_color
from pipeline.outputs.svgfigure import Figure
from pipeline.outputs.svgplot import Panel

#: spread of a run's markers between series, in run-axis units
SERIES_OFFSET = 0.06
DASH = "5,3"  # the iso-conicity lines
TICKS_PX = 70.0  # room under a panel for slanted run names


def _series_errorbar(
    ax: Panel, points: Sequence[dict], runs: list[str], offset: float, label: str, color: str
) -> None:
    """One series' frequencies (Hz) with their 95 % intervals, shaded with its design range."""
    pts = [p for p in points if p.get("frequency_hz") is not None]
    x = np.array([runs.index(p["run"]) for p in pts], float) + offset
    y = np.array([p["frequency_hz"] for p in pts], float)
    lo = np.array([(p.get("ci95_hz") or [v, v])[0] for p, v in zip(pts, y, strict=True)], float)
    hi = np.array([(p.get("ci95_hz") or [v, v])[1] for p, v in zip(pts, y, strict=True)], float)
    ax.plot(x, y, color, lw=1.2, label=label)
    ax.errorbar(x, y, np.minimum(lo, y), np.maximum(hi, y), color)
    rng = next((p.get("design_range_hz") for p in pts if p.get("design_range_hz")), None)
    if rng and rng[0] is not None:
        top = rng[1] if rng[1] is not None else max(float(np.nanmax(hi, initial=rng[0])), rng[0])
        ax.axhspan(rng[0], top, color, alpha=0.08)


def _figure(width: float, height: float) -> tuple[Figure, Panel]:
    """A one-panel figure with room under the panel for slanted tick labels."""
    fig = Figure(width, height + TICKS_PX)
    ax = fig.subplots(1, 1)[0, 0]
    x, y, w, h = ax.box
    ax.box = (x, y, w, h - TICKS_PX)
    return fig, ax


def trend_figure(points: Sequence[dict]) -> Figure:
    """Campaign trend: identified suspension frequency per equipment and direction per run.

    ``points``: mappings with ``run``, ``series`` (e.g. ``converter lateral``),
    ``frequency_hz``, optional ``ci95_hz`` ``[lo, hi]`` and ``design_range_hz``
    (Hz; :func:`pipeline.outputs.campaign_report.campaign_trend_points`).
    """
    runs = list(dict.fromkeys(p["run"] for p in points))
    series = list(dict.fromkeys(p["series"] for p in points))
    fig, ax = _figure(max(640.0, 120.0 + 50.0 * len(runs)), 300.0)
    for k, s in enumerate(series):
        offset = SERIES_OFFSET * (k - (len(series) - 1) / 2)
        mine = [p for p in points if p["series"] == s]
        _series_errorbar(ax, mine, runs, offset, s, cycle_color(k))
    ax.set(xticks=(list(range(len(runs))), runs), xlim=(-0.5, max(len(runs) - 0.5, 0.5)))
    ax.set(ylabel="suspension frequency (Hz)", title_loc="center")
    ax.title = "identified suspension frequency per run (95 % CI; shaded: design range)"
    if series:
        ax.legend()
    return fig


#: the iso-conicity lines of the speed-frequency figure (equivalent conicity, dimensionless)
ISO_CONICITIES = (0.05, 0.1, 0.2, 0.3, 0.4)
_ROLE_MARKERS = {"bogie_frame": "o", "axle_box": "v"}


def _plot_by_role(
    ax: Panel, pts: Sequence[dict], keys: tuple[str, str], prefix: str, color: str
) -> None:
    """One marker series per channel role (circles: bogie frame, triangles: axle box)."""
    for role, marker in _ROLE_MARKERS.items():
        sel = [p for p in pts if (p.get("role") or "bogie_frame") == role]
        if sel:
            xs, ys = ([p[k] for p in sel] for k in keys)
            label = f"{prefix}({role.replace('_', ' ')})"
            ax.markers(xs, ys, color, shape=marker, size=5.0, label=label)


def speed_frequency_figure(points: Sequence[dict], r0b0_m2: float) -> Figure:
    """Hunting frequency against speed, every event of every run, with iso-conicity lines.

    ``points``: mappings with ``run``, ``role``, ``speed_kmh`` and
    ``frequency_hz`` (Hz). The lines are Klingel's ``f = v / (2 pi)
    sqrt(lambda / (r0 b0))`` for :data:`ISO_CONICITIES`, ``r0b0_m2`` = ``r0 b0`` in m^2.
    """
    pts = [p for p in points if p.get("speed_kmh") and p.get("frequency_hz") is not None]
    fig = Figure(520.0, 360.0)
    ax = fig.subplots(1, 1)[0, 0]
    top = max([p["speed_kmh"] for p in pts] + [100.0]) * 1.1
    v = np.linspace(0.0, top, 200)
    for lam in ISO_CONICITIES:
        f = klingel_frequency_hz(v / 3.6, lam, r0b0_m2, 1.0)
        ax.plot(v, f, GUIDE, lw=0.9, dash=DASH)
        k = int(np.searchsorted(f, 11.0)) - 1 if f[-1] > 11.0 else v.size - 1
        ax.annotate(f"λ={lam:g}", v[k], f[k], anchor="end", dy=3.0, size=9.0, color=GUIDE_TEXT)
    for i, run in enumerate(dict.fromkeys(p["run"] for p in pts)):
        mine = [p for p in pts if p["run"] == run]
        _plot_by_role(ax, mine, ("speed_kmh", "frequency_hz"), f"{run} ", cycle_color(i))
    ax.set(xlim=(0.0, top), ylim=(0.0, 12.0), xlabel="speed (km/h)")
    ax.set(ylabel="hunting frequency (Hz)", title_loc="center")
    ax.title = "hunting frequency against speed; dashed: iso-conicity (Klingel)"
    if pts:
        ax.legend(loc="upper left")
    return fig


def conicity_dates_figure(points: Sequence[dict]) -> Figure:
    """Equivalent conicity of every event, run after run in date order.

    ``points``: mappings with ``run``, ``label`` (the run's name and date, the
    axis tick), ``order`` (its place on the axis), ``role`` and
    ``equivalent_conicity``.
    """
    pts = [p for p in points if p.get("equivalent_conicity") is not None]
    ticks = dict(sorted({p["order"]: p["label"] for p in points}.items()))
    fig, ax = _figure(max(560.0, 120.0 + 70.0 * len(ticks)), 290.0)
    _plot_by_role(ax, pts, ("order", "equivalent_conicity"), "", cycle_color(0))
    lo, hi = (min(ticks), max(ticks)) if ticks else (0, 1)
    top = max([p["equivalent_conicity"] for p in pts] + [0.0])
    ax.set(xticks=(list(ticks), list(ticks.values())), xlim=(lo - 0.5, hi + 0.5))
    ax.set(ylim=(0.0, top * 1.1 if top > 0 else 1.0), ylabel="equivalent conicity λ")
    ax.set(title="equivalent conicity of the hunting events over the campaign", title_loc="center")
    if pts:
        ax.legend()
    return fig


def damping_speed_figure(
    rows: Sequence[dict], trends: Mapping[str, SpeedTrend], warning: float
) -> Figure:
    """The kinematic mode's damping ratio against speed, per channel, with its campaign trend.

    ``rows``: ``stability.parquet`` rows (``channel``, ``status``, ``speed_kmh``,
    ``damping_ratio`` and its 95 % bounds); ``trends``: each channel's
    :class:`~pipeline.analysis.margin.SpeedTrend`, drawn as its line and 95 %
    band, its critical speed marked with its interval shaded; dashed: the
    ``warning`` damping ratio.
    """
    ok = [r for r in rows if r["status"] == "ok" and r.get("speed_kmh") is not None]
    speeds = [r["speed_kmh"] for r in ok] or [100.0]
    crit = [t.critical_speed_kmh for t in trends.values() if t.critical_speed_kmh is not None]
    top = min(max(speeds + crit) * 1.08, 2.0 * max(speeds))
    left = min(speeds) * 0.9
    fig = Figure(560.0, 360.0)
    ax = fig.subplots(1, 1)[0, 0]
    for i, ch in enumerate(dict.fromkeys(r["channel"] for r in ok)):
        color = cycle_color(i)
        mine = [r for r in ok if r["channel"] == ch]
        x = np.array([r["speed_kmh"] for r in mine], float)
        y = np.array([r["damping_ratio"] for r in mine], float)
        lo = np.array([r.get("damping_ratio_ci95_lo") or np.nan for r in mine], float)
        hi = np.array([r.get("damping_ratio_ci95_hi") or np.nan for r in mine], float)
        ax.errorbar(x, y, lo, hi, color)
        ax.markers(x, y, color, size=5.0, label=ch)
        tr = trends.get(ch)
        if tr is None or tr.slope_per_kmh is None:
            continue
        v = np.linspace(left, top, 120)
        z, z_lo, z_hi = tr.line(v)
        ax.plot(v, z, color, lw=1.2)
        ax.fill_between(v, z_lo, z_hi, color, alpha=0.15)
        if tr.critical_speed_kmh is not None and tr.critical_speed_ci95_kmh is not None:
            c_lo, c_hi = tr.critical_speed_ci95_kmh
            ax.axvspan(c_lo, min(c_hi, top), color, alpha=0.12)
            ax.annotate(
                f"{tr.critical_speed_kmh:.0f} km/h", tr.critical_speed_kmh, 0.0, dy=4.0,
                size=9.0, color=color, anchor="middle",
            )  # fmt: skip
    ax.axhline(0.0, GUIDE, lw=0.9)
    ax.axhline(warning, GUIDE, lw=0.9, dash=DASH, label=f"warning level {warning:g}")
    high = max([r.get("damping_ratio_ci95_hi") or r["damping_ratio"] for r in ok] + [warning])
    ax.set(xlim=(left, top), ylim=(-0.1 * high, 1.1 * high), xlabel="speed (km/h)")
    ax.set(ylabel="damping ratio ζ", title_loc="center")
    ax.title = "kinematic-mode damping against speed (95 % CI); line, band: campaign trend"
    ax.legend(loc="upper right")
    return fig
