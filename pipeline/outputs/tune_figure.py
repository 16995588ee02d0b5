"""The mount-tuning figure: the weighted car-body floor rms over mount frequency x damping.

One panel per tuned equipment and direction (a ``tune.json`` entry with its
``contour``): the predicted floor rms of the identified model, pooled over
the runs, as a colour map over the search grid (cells centred on the grid
points, the colour bar in m/s^2), with the current mount (open circle), the
optimum (filled triangle), the robust optimum (open triangle) and the seed's
rule (filled circle) marked where known, and iso-lines of the map at
:data:`ISO_LEVELS` above its lowest value (:func:`iso_lines`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.outputs.builder import ReportBuilder
from pipeline.outputs.style import MEASURED
from pipeline.outputs.svgfigure import Figure
from pipeline.outputs.svgplot import ColorScale, Panel

#: px right of each panel for its colour bar
COLORBAR_PX = 80.0
#: ``(entry key, label, colour, shape, filled)`` of the marked mounts
MARKS = (
    ("current", "current", "#ff7f0e", "o", False),
    ("optimum", "optimum", "#000000", "v", True),
    ("robust", "robust optimum", "#000000", "v", False),
    ("rule", "seed's rule", MEASURED, "o", True),
)


#: iso-lines drawn at these fractions above the map's lowest floor rms (2 % ... 50 % worse)
ISO_LEVELS = (0.02, 0.05, 0.1, 0.2, 0.5)
#: the iso-lines' colour (white: readable on every colour of the scale)
ISO_COLOR = "#ffffff"


def iso_lines(
    x: np.ndarray, y: np.ndarray, v: np.ndarray, level: float
) -> tuple[np.ndarray, np.ndarray]:
    """Segments of the iso-line ``v = level`` of a grid (marching squares), NaN between segments.

    ``v`` is ``[y][x]``. Each grid cell crossed by the level contributes one
    segment (two at a saddle, paired by the cell's mean) between the points
    where the level crosses its edges, found by linear interpolation of ``v``
    along the edge; the crossing's coordinate is interpolated geometrically
    when the axis' values are all positive (the search grid is geometric),
    else linearly. Cells with a non-finite corner are skipped.
    """
    v = np.asarray(v, dtype=float)
    xs: list[float] = []
    ys: list[float] = []
    for i in range(v.shape[0] - 1):
        for j in range(v.shape[1] - 1):
            for p, q in _cell_segments(x, y, v, i, j, level):
                xs += [p[0], q[0], math.nan]
                ys += [p[1], q[1], math.nan]
    return np.array(xs), np.array(ys)


def _cell_segments(x, y, v: np.ndarray, i: int, j: int, level: float) -> list[tuple]:
    """The iso-line's segments ``((x, y), (x, y))`` in the cell ``v[i:i+2, j:j+2]``."""
    corners = [(i, j), (i, j + 1), (i + 1, j + 1), (i + 1, j)]  # around the cell
    vals = [float(v[c]) for c in corners]
    if not all(math.isfinite(c) for c in vals):
        return []
    cross = []
    for k in range(4):
        (ia, ja), (ib, jb) = corners[k], corners[(k + 1) % 4]
        va, vb = vals[k], vals[(k + 1) % 4]
        if (va < level) != (vb < level):
            t = (level - va) / (vb - va)
            cross.append((_between(x, ja, jb, t), _between(y, ia, ib, t)))
    # at a saddle the first pairing cuts off corners 1 and 3: right when the centre is on 0's side
    if len(cross) == 4 and (sum(vals) / 4 < level) != (vals[0] < level):
        cross = cross[1:] + cross[:1]
    return list(zip(cross[::2], cross[1::2], strict=True))


def _between(axis: np.ndarray, a: int, b: int, t: float) -> float:
    """The point a fraction ``t`` from ``axis[a]`` to ``axis[b]`` (geometric when both > 0)."""
    lo, hi = float(axis[a]), float(axis[b])
    return lo * (hi / lo) ** t if lo > 0 and hi > 0 else lo + t * (hi - lo)


def _edges(x: np.ndarray) -> np.ndarray:
    """Cell edges around grid points: midpoints between them, half a step beyond the ends."""
    mid = 0.5 * (x[1:] + x[:-1]) if x.size > 1 else np.array([])
    first = x[0] - (mid[0] - x[0] if mid.size else 0.5 * x[0])
    last = x[-1] + (x[-1] - mid[-1] if mid.size else 0.5 * x[-1])
    return np.concatenate([[first], mid, [last]])


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _map(ax: Panel, contour: Mapping) -> None:
    f = np.asarray(contour["frequency_hz"], dtype=float)
    z = np.asarray(contour["damping_ratio"], dtype=float)
    v = np.asarray(contour["floor_weighted_rms_ms2"], dtype=float)  # [damping][frequency]
    ok = v[np.isfinite(v)]
    lo, hi = (float(ok.min()), float(ok.max())) if ok.size else (0.0, 1.0)
    scale = ColorScale(lo, hi if hi > lo else lo + 1e-12, "weighted floor rms (m/s²)")
    fe, ze = _edges(f), _edges(z)
    for i in range(z.size):
        ax.barh(
            np.full(f.size, 0.5 * (ze[i] + ze[i + 1])),
            fe[:-1],
            fe[1:],
            scale.colors(np.nan_to_num(v[i], nan=hi)),
            height=float(ze[i + 1] - ze[i]),
        )
    ax.set(xlim=(float(fe[0]), float(fe[-1])), ylim=(float(ze[0]), float(ze[-1])), colorbar=scale)
    for frac in ISO_LEVELS:
        ix, iy = iso_lines(f, z, v, lo * (1 + frac))
        if ix.size:
            ax.plot(ix, iy, ISO_COLOR, lw=0.8, gid="isoline")
    if fe[-1] > 3.0 * fe[0]:  # a wide range (type A, D): the grid is geometric, so is the axis
        ax.xscale = "log"


def _marks(ax: Panel, entry: Mapping) -> None:
    for key, label, color, shape, filled in MARKS:
        m = entry.get(key) or {}
        f, z = m.get("frequency_hz"), m.get("damping_ratio")
        if _finite(f) and _finite(z):
            ax.markers([f], [z], color, shape=shape, size=6.0, filled=filled, label=label)


def tune_rows(entries: Sequence[Mapping]) -> list[dict]:
    """One table row per entry and mount: frequency, damping, floor rms, improvement."""
    out = []
    for e in entries:
        for key in ("current", "optimum", "robust", "rule"):
            m = e.get(key) or {}
            ci = m.get("improvement_ci_pct") or [None, None]
            out.append(
                {
                    "equipment": e.get("equipment"),
                    "direction": e.get("direction"),
                    "mount": key,
                    "frequency_hz": m.get("frequency_hz"),
                    "damping_ratio": m.get("damping_ratio"),
                    "stiffness_n_per_mm": m.get("stiffness_n_per_mm"),
                    "floor_weighted_rms_ms2": m.get("floor_weighted_rms_ms2"),
                    "improvement_pct": m.get("improvement_pct"),
                    "improvement_ci_pct": (
                        f"{ci[0]:.1f} to {ci[1]:.1f}" if _finite(ci[0]) and _finite(ci[1]) else None
                    ),
                    "binding": "; ".join(m.get("binding") or []) or m.get("missing"),
                }
            )
    return out


def tune_figure(entries: Sequence[Mapping]) -> Figure | None:
    """The figure of the module docstring for ``tune.json`` ``results``; None without a contour."""
    rows = [e for e in entries if e.get("contour")]
    if not rows:
        return None
    fig = Figure(max(520.0, 480.0 * len(rows)), 380.0)
    axes = fig.subplots(1, len(rows))
    for j, e in enumerate(rows):
        ax = axes[0, j]
        x0, y0, w, h = ax.box
        ax.box = (x0, y0, max(w - COLORBAR_PX, 40.0), h)
        _map(ax, e["contour"])
        _marks(ax, e)
        ax.set(
            title=f"{e.get('equipment')} ({e.get('direction')}, type {e.get('type')})",
            title_loc="center",
            xlabel="mount frequency (Hz)",
            ylabel="mount damping ratio" if j == 0 else "",
        )
    axes[0, 0].legend(loc="upper right")
    return fig


#: the figure's caption in the reports
CAPTION = (
    "Predicted weighted floor rms (Wd lateral, Wb vertical; the identified model driven by the "
    "measured bogie frames) over the mount's frequency and damping within its limits. "
    "Open circle: the current (identified) mount; filled triangle: the optimum; open triangle: "
    "the robust optimum over the identification's intervals (railvib tune); filled circle: the "
    "seed's rule for the equipment's type. White lines: 2, 5, 10, 20 and 50 % above the map's "
    "lowest value."
)


def add_tune_section(b: ReportBuilder, doc: Mapping | None, section: str, why: str = "") -> None:
    """The reports' mount-tuning section from a ``tune.json`` document (None: ``why`` not)."""
    if doc is None:
        b.add_missing("Mount tuning", section=section, why=why)
        return
    fig = tune_figure(doc.get("results") or [])
    if fig is not None:
        b.add_figure(fig, "Mount tuning: predicted floor rms", caption=CAPTION, section=section)
        rows = tune_rows(doc["results"])
        b.add_table(rows, "Mounts", section=section, columns=list(rows[0]), name="tune")
    for m in doc.get("missing") or []:
        b.add_text(
            f"Not tuned: {m.get('equipment')} ({m.get('direction')}): {'; '.join(m['reasons'])}",
            section=section,
        )


def tune_doc(folders: Sequence) -> tuple[dict | None, str]:
    """``(tune.json document without the robust optimum, "")`` of run folders, or ``(None, why)``."""
    from pipeline.errors import InputError
    from pipeline.tune.document import tune_document

    try:
        return tune_document(folders, robust=False), ""
    except (InputError, ValueError, np.linalg.LinAlgError) as exc:  # said in the report
        return None, f"{type(exc).__name__}: {exc}" if not isinstance(exc, InputError) else str(exc)
