"""The campaign report's running-stability section, read from the results layer.

Hunting frequency against speed for every event of every run with Klingel's
iso-conicity lines, the equivalent conicity over the campaign's dates, and the
stability margin per run and over the campaign (``fit.json`` ``run_info``,
through the ``runs`` view); the kinematic mode's damping against speed with the
campaign's trend and critical speed (the campaign table ``stability``).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path

from pipeline.analysis.stability import MIN_SPEED_MS
from pipeline.campaign import campaign_table
from pipeline.config import CONTACT_HALF_DISTANCE_M, WHEEL_RADIUS_M
from pipeline.outputs.builder import ReportBuilder
from pipeline.outputs.campaign_figures import (
    conicity_dates_figure,
    damping_speed_figure,
    speed_frequency_figure,
)
from pipeline.results import Results
from pipeline.stability_table import speed_trends

#: every event with its run's date (the ``runs`` view: run.json, else fit.json run_info)
EVENT_POINTS_SQL = """
SELECT e.run, e.event, e.role, e.criterion, e.speed_kmh, e.frequency_hz,
       e.equivalent_conicity, strftime(r.date, '%Y-%m-%dT%H:%M:%S') AS date
FROM events e LEFT JOIN runs r USING (run)
"""
#: the stability margin of every run, km/h
MARGIN_SQL = "SELECT run, lowest_hunting_speed_kmh, highest_stable_speed_kmh FROM runs"


def hunting_points(res: Results) -> list[dict]:
    """Every event of every run for the stability figures, with its run's date and axis place.

    ``order`` ranks the runs by date (UTC), runs without a date after the dated
    ones in campaign order; ``label`` is the run's name and date. Speeds in
    km/h, frequencies in Hz.
    """
    rows = res.in_run_order(res.query(EVENT_POINTS_SQL).to_pylist(), "event")
    dates = {r["run"]: r["date"] for r in rows}
    names = list(dict.fromkeys(r["run"] for r in rows))
    ranked = sorted(names, key=lambda n: (dates[n] is None, dates[n] or "", names.index(n)))
    order = {n: k for k, n in enumerate(ranked)}
    for r in rows:
        date = r["date"]
        r["order"] = order[r["run"]]
        r["label"] = f"{r['run']} ({date[:10]})" if date else f"{r['run']} (no date)"
    return rows


def wheel_geometry_m2(points: Sequence[Mapping]) -> float:
    """``r0 b0`` (m^2) the events' conicities were computed with, else the config defaults.

    ``lambda / (2 pi f / v)^2`` of the events (their median), so the iso-conicity
    lines match the configured ``wheel_radius_m`` and ``contact_half_distance_m``.
    """
    vals = []
    for p in points:
        lam, f, v = p.get("equivalent_conicity"), p.get("frequency_hz"), p.get("speed_kmh")
        if lam and f and v and v / 3.6 >= MIN_SPEED_MS:
            vals.append(lam / (2 * math.pi * f / (v / 3.6)) ** 2)
    return float(statistics.median(vals)) if vals else WHEEL_RADIUS_M * CONTACT_HALF_DISTANCE_M


def stability_rows(res: Results) -> list[dict]:
    """The stability margin per run and over the campaign, km/h (null without a speed channel)."""
    rows = res.in_run_order(res.query(MARGIN_SQL).to_pylist())
    low = [x["lowest_hunting_speed_kmh"] for x in rows if x["lowest_hunting_speed_kmh"] is not None]
    high = [
        x["highest_stable_speed_kmh"] for x in rows if x["highest_stable_speed_kmh"] is not None
    ]
    rows.append(
        {
            "run": "campaign",
            "lowest_hunting_speed_kmh": min(low) if low else None,
            "highest_stable_speed_kmh": max(high) if high else None,
        }
    )
    return rows


def add_stability(b: ReportBuilder, res: Results) -> None:
    """Add the "Running stability" section to the campaign report ``b``."""
    sec = "Running stability"
    pts = hunting_points(res)
    if [p for p in pts if p.get("speed_kmh") and p.get("frequency_hz") is not None]:
        b.add_figure(
            speed_frequency_figure(pts, wheel_geometry_m2(pts)),
            "Hunting frequency against speed",
            caption="Every event of every run (circles: bogie frame, triangles: axle box); "
            "dashed: Klingel's f = v / (2π) √(λ / (r0 b0)) for λ = 0.05, 0.1, 0.2, 0.3, 0.4.",
            section=sec,
        )
    else:
        b.add_missing("Hunting frequency against speed", section=sec, why="no event with a speed")
    if [p for p in pts if p.get("equivalent_conicity") is not None]:
        b.add_figure(
            conicity_dates_figure(pts),
            "Equivalent conicity over the campaign",
            caption="λ = r0 b0 (2π f / v)² of every event, runs in date order "
            "(run date; undated runs last). Wheel wear raises it.",
            section=sec,
        )
    else:
        b.add_missing(
            "Equivalent conicity over the campaign", section=sec, why="no event with a speed"
        )
    b.add_table(
        stability_rows(res),
        "Stability margin, km/h",
        section=sec,
        caption="Lowest speed within a hunting event; highest speed outside every event "
        "(null without a speed channel).",
        name="stability",
    )


def _wear_said(rows: list[dict]) -> str:
    """The channels' wear trends (``stability.parquet``'s ``wear_*`` columns) in words."""
    first = {r["channel"]: r for r in reversed(rows)}
    parts = [
        f"{ch} at {r['wear_at_mileage_km']:.0f} km: critical speed "
        f"{r['wear_critical_speed_kmh']:.0f} km/h (95 % {r['wear_critical_speed_ci95_lo_kmh']:.0f}"
        f"-{r['wear_critical_speed_ci95_hi_kmh']:.0f}), damping "
        f"{r['damping_per_1000km']:+.2g} per 1000 km"
        for ch, r in first.items()
        if r.get("wear_critical_speed_kmh") is not None
    ]
    return ". Against speed and mileage: " + "; ".join(parts) if parts else ""


def add_damping(b: ReportBuilder, out_dir: Path) -> None:
    """Add the kinematic mode's damping against speed to the "Running stability" section."""
    sec, what = "Running stability", "Kinematic-mode damping against speed"
    rows = campaign_table(out_dir, "stability").to_pylist()
    ok = [r for r in rows if r["status"] == "ok" and r["speed_kmh"] is not None]
    if not ok:
        why = "no steady span with a resolved kinematic mode and a speed"
        b.add_missing(what, section=sec, why=why)
        return
    warning = float(ok[0]["warning_damping_ratio"] or 0.05)
    trends = speed_trends(rows, warning)
    said = "; ".join(
        f"{ch}: critical speed {t.critical_speed_kmh:.0f} km/h (95 % "
        f"{t.critical_speed_ci95_kmh[0]:.0f}-{t.critical_speed_ci95_kmh[1]:.0f})"
        if t.critical_speed_kmh is not None and t.critical_speed_ci95_kmh is not None
        else f"{ch}: no critical speed ({t.reason})"
        for ch, t in trends.items()
    )
    said += _wear_said(rows)
    b.add_figure(
        damping_speed_figure(rows, trends, warning),
        what,
        caption="Damping ratio of the kinematic mode per steady span (95 % CI), output-only "
        "from the frame's ambient response; line and band: the campaign's weighted linear "
        "trend and its 95 % band; shaded: Fieller's 95 % interval of the critical speed "
        f"(zero damping); dashed: warning_damping_ratio. {said}.",
        section=sec,
    )
