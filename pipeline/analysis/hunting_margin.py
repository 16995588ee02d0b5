"""One run's ``hunting_margin``: the kinematic mode per steady-speed span, and the run's margin.

Spans
    The speed (read every second) is cut into *steady* sections: a section
    ends where the speed moves more than :data:`STEADY_SPEED_CHANGE` (3 %)
    from its first speed (the mode's frequency moves with it, and a moving
    peak reads as damping). Every hunting event (any channel, any criterion)
    is cut out with :data:`EVENT_MARGIN_S` either side: the estimate is of
    the mode *before* it hunts. What is left shorter than :data:`MIN_SPAN_S`,
    or slower than :data:`MIN_SPEED_KMH`, is not used, and the run's notes
    say how much. Without a speed channel the run (less its events) is one
    span with no speed: a mode, but no conicity and no point of a speed trend.
Estimate
    On every lateral bogie-frame and axle-box channel, each span's mode by
    :func:`pipeline.analysis.kinematic.estimate_mode`, searched in
    ``[analysis.hunting] band_hz`` narrowed to Klingel's frequencies for
    conicities :data:`CONICITY_RANGE` at the span's speed; the equivalent
    conicity its frequency implies (:func:`pipeline.analysis.stability.equivalent_conicity`).
Margin
    The run's lowest resolved damping ratio (its span, channel and interval),
    whether it is below ``warning_damping_ratio``, and - where the run itself
    holds steady spans at several speeds - that channel's damping-speed trend
    (:func:`pipeline.analysis.margin.speed_trend`); the campaign's trend over
    all runs is ``stability.parquet`` (:mod:`pipeline.stability_table`).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.analysis.en14363 import interp_channel
from pipeline.analysis.hunting import HUNTING_ROLES, HuntingEvent
from pipeline.analysis.kinematic import ModeEstimate, estimate_mode
from pipeline.analysis.margin import speed_trend, trend_fields
from pipeline.analysis.stability import equivalent_conicity
from pipeline.config import Config
from pipeline.types import Channel, Run

#: relative speed change that ends a steady section
STEADY_SPEED_CHANGE = 0.03
#: time cut out either side of a hunting event, s
EVENT_MARGIN_S = 5.0
#: the shortest span estimated, s
MIN_SPAN_S = 60.0
#: spans slower than this are not estimated, km/h (no kinematic mode to speak of)
MIN_SPEED_KMH = 30.0
#: the conicities whose Klingel frequencies bound the mode's search
CONICITY_RANGE = (0.01, 1.0)
NO_SPAN = (
    f"no steady span of {MIN_SPAN_S:g} s or more (speed within {100 * STEADY_SPEED_CHANGE:g} %, "
    f"at least {MIN_SPEED_KMH:g} km/h, outside hunting events +- {EVENT_MARGIN_S:g} s)"
)


def steady_sections(run: Run, speed: Channel | None) -> list[tuple[float, float]]:
    """``(t_start_s, t_end_s)`` stretches whose speed stays within 3 % of their first speed.

    Read on a 1 s grid; a NaN speed ends a section. Without a speed channel: the whole run.
    """
    t0 = min((c.t0_s for c in run), default=0.0)
    if speed is None:
        return [(t0, run.t_end_s)]
    grid = np.arange(t0, run.t_end_s + 1e-9, 1.0)
    v = np.abs(interp_channel(speed, grid))
    out: list[tuple[float, float]] = []
    start, ref = None, math.nan
    for t, vi in zip(grid, v, strict=True):
        steady = math.isfinite(vi) and abs(vi - ref) <= STEADY_SPEED_CHANGE * ref
        if start is not None and not steady:
            out.append((start, float(t)))
            start = None
        if start is None and math.isfinite(vi):
            start, ref = float(t), float(vi)
    if start is not None:
        out.append((start, float(grid[-1])))
    return out


def _cut_events(
    sections: list[tuple[float, float]], events: list[HuntingEvent]
) -> list[tuple[float, float]]:
    """``sections`` less every event's span widened by :data:`EVENT_MARGIN_S`."""
    spans = sorted((e.t_start_s - EVENT_MARGIN_S, e.t_end_s + EVENT_MARGIN_S) for e in events)
    out = []
    for a, b in sections:
        for e0, e1 in spans:
            if e1 <= a or e0 >= b:
                continue
            if e0 > a:
                out.append((a, e0))
            a = max(a, e1)
        if b > a:
            out.append((a, b))
    return out


def _mean_speed_kmh(speed: Channel | None, a: float, b: float) -> float | None:
    if speed is None:
        return None
    v = np.abs(interp_channel(speed, np.linspace(a, b, 64)))
    return float(np.nanmean(v) * 3.6) if np.isfinite(v).any() else None


def search_band(cfg: Config, speed_kmh: float | None, r0: float, b0: float) -> tuple[float, float]:
    """Where the mode is looked for at ``speed_kmh``: the hunting band, narrowed by conicity, Hz."""
    lo, hi = cfg.analysis.hunting.band_hz
    if speed_kmh is None:
        return lo, hi
    k = speed_kmh / 3.6 / (2 * math.pi) / math.sqrt(r0 * b0)
    return max(lo, k * math.sqrt(CONICITY_RANGE[0])), min(hi, k * math.sqrt(CONICITY_RANGE[1]))


def _row(ch: Channel, span: tuple[float, float], v: float | None, est: ModeEstimate, geom):
    """One span's estimate as a ``hunting_margin`` ``sections`` entry."""
    vm = v / 3.6 if v is not None else None
    ci = est.frequency_ci95_hz
    cone = [equivalent_conicity(f, vm, *geom) for f in ci] if ci else None
    return {
        "channel": ch.name,
        "role": ch.role,
        "bogie": ch.bogie,
        "t_start_s": span[0],
        "t_end_s": span[1],
        "speed_kmh": v,
        "status": est.status,
        "reason": est.reason,
        "n_segments": est.n_segments,
        "frequency_hz": est.frequency_hz,
        "frequency_ci95_hz": list(ci) if ci else None,
        "damping_ratio": est.damping_ratio,
        "damping_ratio_ci95": list(est.damping_ratio_ci95) if est.damping_ratio_ci95 else None,
        "damping_se": est.damping_se,
        "equivalent_conicity": equivalent_conicity(est.frequency_hz, vm, *geom)
        if est.status == "ok"
        else None,
        "equivalent_conicity_ci95": cone if cone and None not in cone else None,
    }


def _summary(rows: list[dict], warning: float) -> dict[str, object]:
    """The run's lowest resolved damping and its own damping-speed trend."""
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        why = "no span with a resolved kinematic mode" if rows else NO_SPAN
        return {"status": "no_estimate", "reason": why, "below_warning": None}
    low = min(ok, key=lambda r: r["damping_ratio"])
    same = [r for r in ok if r["channel"] == low["channel"]]
    trend = speed_trend(
        np.array([np.nan if r["speed_kmh"] is None else r["speed_kmh"] for r in same]),
        np.array([r["damping_ratio"] for r in same]),
        np.array([r["damping_se"] for r in same]),
        warning,
    )
    keys = ("channel", "speed_kmh", "frequency_hz", "damping_ratio", "damping_ratio_ci95")
    return {
        "status": "ok",
        "reason": None,
        **{k: low[k] for k in (*keys, "equivalent_conicity")},
        "below_warning": bool(low["damping_ratio"] < warning),
        **trend_fields(trend),
    }


def hunting_margin(
    run: Run, cfg: Config, events: list[HuntingEvent], geom: tuple[float, float]
) -> dict[str, object]:
    """``fit.json``'s ``hunting_margin`` of one run (module docstring); ``geom`` is ``(r0, b0)``, m."""
    warning = cfg.analysis.hunting.warning_damping_ratio
    speeds = run.select(role="speed")
    speed = speeds[0] if speeds else None
    spans = _cut_events(steady_sections(run, speed), events)
    used, notes = [], []
    for a, b in spans:
        v = _mean_speed_kmh(speed, a, b)
        if b - a >= MIN_SPAN_S and (speed is None or (v is not None and v >= MIN_SPEED_KMH)):
            used.append((a, b, v))
    left = sum(b - a for a, b in spans) - sum(b - a for a, b, _ in used)
    if left > 0:
        notes.append(
            f"{left:.0f} s of steady running outside hunting events not estimated (spans "
            f"under {MIN_SPAN_S:g} s or under {MIN_SPEED_KMH:g} km/h)"
        )
    if speed is None:
        notes.append("no speed channel: one span, no conicity and no speed trend")
    rows = []
    for ch in (c for role in HUNTING_ROLES for c in run.select(role=role, direction="lateral")):
        for a, b, v in used:
            x = ch.slice_time(a, b).samples
            band = search_band(cfg, v, *geom)
            est = estimate_mode(x, ch.rate_hz, band, cfg.analysis.bin_width_hz)
            rows.append(_row(ch, (a, b), v, est, geom))
    return {
        "warning_damping_ratio": warning,
        **_summary(rows, warning),
        "sections": rows,
        "notes": notes,
    }
