"""The campaign's ``stability.parquet``: every run's kinematic-mode estimates and the campaign margin.

One row per run, steady span and lateral channel, from each run's
``fit.json`` ``hunting_margin`` ``sections`` (run order, then as the run
lists them), with the run's date and mileage (the ``runs`` view's, from
``run.json`` / ``fit.json``). Per channel, the campaign's damping-speed
trend over every resolved estimate with a speed
(:func:`pipeline.analysis.margin.speed_trend`, ``[analysis.hunting]
warning_damping_ratio``) is repeated on that channel's rows: the critical and
warning speeds with their 95 % intervals, or ``margin_reason`` saying why
there is none. Where the runs carry two or more mileages, the channel's
wear trend (:func:`pipeline.analysis.margin.mileage_trend`: damping against
speed and mileage) adds the damping's change per 1000 km and the critical
speed at the campaign's latest mileage, or ``wear_reason``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from pipeline import tables
from pipeline.analysis.margin import (
    SpeedTrend,
    WearTrend,
    mileage_trend,
    speed_trend,
    trend_fields,
)
from pipeline.config import Config, parse_config
from pipeline.results.fitdocs import read_fit, read_manifest, run_row
from pipeline.tables import FIT_JSON, MANIFEST


def _pair(v: object) -> tuple[object, object]:
    return (v[0], v[1]) if isinstance(v, list) and len(v) == 2 else (None, None)


def _row(run: dict, s: dict) -> dict:
    """One ``sections`` entry of ``run`` as a row (intervals split into lo and hi)."""
    keys = ("channel", "role", "bogie", "t_start_s", "t_end_s", "speed_kmh", "status", "reason")
    keys += ("frequency_hz", "damping_ratio", "damping_se", "equivalent_conicity")
    f_lo, f_hi = _pair(s.get("frequency_ci95_hz"))
    z_lo, z_hi = _pair(s.get("damping_ratio_ci95"))
    c_lo, c_hi = _pair(s.get("equivalent_conicity_ci95"))
    return {
        "run": run["run"],
        "date": run["date"],
        "mileage_km": run["mileage_km"],
        **{k: s.get(k) for k in keys},
        "frequency_ci95_lo_hz": f_lo,
        "frequency_ci95_hi_hz": f_hi,
        "damping_ratio_ci95_lo": z_lo,
        "damping_ratio_ci95_hi": z_hi,
        "equivalent_conicity_ci95_lo": c_lo,
        "equivalent_conicity_ci95_hi": c_hi,
    }


def _column(rows: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)


def _resolved(rows: list[dict], *keys: str) -> dict[str, list[np.ndarray]]:
    """Per channel (first-seen order), the ``keys`` columns of its resolved (``ok``) rows."""
    out = {}
    for ch in dict.fromkeys(r["channel"] for r in rows):
        ok = [r for r in rows if r["channel"] == ch and r["status"] == "ok"]
        out[ch] = [_column(ok, k) for k in keys]
    return out


def speed_trends(rows: list[dict], warning: float) -> dict[str, SpeedTrend]:
    """Per channel, the damping-speed trend of its resolved rows with a speed."""
    cols = _resolved(rows, "speed_kmh", "damping_ratio", "damping_se")
    return {ch: speed_trend(v, z, se, warning) for ch, (v, z, se) in cols.items()}


def wear_trends(rows: list[dict]) -> dict[str, WearTrend]:
    """Per channel, the damping's trend with speed and mileage over its resolved rows."""
    cols = _resolved(rows, "speed_kmh", "mileage_km", "damping_ratio", "damping_se")
    return {ch: mileage_trend(*c) for ch, c in cols.items()}


def _wear_flat(w: WearTrend) -> dict:
    d_lo, d_hi = w.damping_per_1000km_ci95 or (None, None)
    c_lo, c_hi = w.critical_speed_ci95_kmh or (None, None)
    return {
        "damping_per_1000km": w.damping_per_1000km,
        "damping_per_1000km_ci95_lo": d_lo,
        "damping_per_1000km_ci95_hi": d_hi,
        "wear_at_mileage_km": w.at_mileage_km,
        "wear_critical_speed_kmh": w.critical_speed_kmh,
        "wear_critical_speed_ci95_lo_kmh": c_lo,
        "wear_critical_speed_ci95_hi_kmh": c_hi,
        "wear_reason": w.reason,
    }


def _flat(trend: dict) -> dict:
    c_lo, c_hi = _pair(trend["critical_speed_ci95_kmh"])
    w_lo, w_hi = _pair(trend["warning_speed_ci95_kmh"])
    keys = ("critical_speed_kmh", "warning_speed_kmh", "damping_slope_per_100kmh", "margin_reason")
    return {
        **{k: trend[k] for k in keys},
        "critical_speed_ci95_lo_kmh": c_lo,
        "critical_speed_ci95_hi_kmh": c_hi,
        "warning_speed_ci95_lo_kmh": w_lo,
        "warning_speed_ci95_hi_kmh": w_hi,
    }


def stability_table(
    run_dirs: Sequence[Path], cfg: Config | None = None
) -> tuple[pa.Table, list[str]]:
    """``stability.parquet`` of ``run_dirs`` (module docstring) and the margin per channel in words.

    No words when no run has a steady span to estimate (each run's
    ``hunting_margin`` says why); a channel's words say why it has no margin.
    """
    warning = (cfg or parse_config({})).analysis.hunting.warning_damping_ratio
    rows = []
    for d in map(Path, run_dirs):
        fit = read_fit(d / FIT_JSON) if (d / FIT_JSON).exists() else {}
        margin = fit.get("hunting_margin") if isinstance(fit.get("hunting_margin"), dict) else {}
        run = run_row(d, read_manifest(d / MANIFEST), fit)
        rows += [_row(run, s) for s in margin.get("sections") or [] if isinstance(s, dict)]
    trends = {ch: trend_fields(t) for ch, t in speed_trends(rows, warning).items()}
    wear = wear_trends(rows)
    rows = [
        {
            **r,
            **_flat(trends[r["channel"]]),
            **_wear_flat(wear[r["channel"]]),
            "warning_damping_ratio": warning,
        }
        for r in rows
    ]
    # no rows at all (no steady span of MIN_SPAN_S anywhere): each run's fit.json says why
    words = [_words(ch, t) + _wear_words(wear[ch]) for ch, t in trends.items()]
    return tables.make_table("stability", rows), words


def _words(channel: str, t: dict) -> str:
    if t["critical_speed_kmh"] is None:
        return f"channel {channel!r}: no critical speed: {t['margin_reason']}"
    lo, hi = t["critical_speed_ci95_kmh"]
    text = f"channel {channel!r}: critical speed {t['critical_speed_kmh']:.0f} km/h (95 % {lo:.0f}-{hi:.0f})"
    return text + f", damping below the warning level from {t['warning_speed_kmh']:.0f} km/h"


def _wear_words(w: WearTrend) -> str:
    if w.damping_per_1000km is None:
        return ""
    lo, hi = w.damping_per_1000km_ci95
    text = f"; damping {w.damping_per_1000km:+.2g} per 1000 km (95 % {lo:+.2g} to {hi:+.2g})"
    if not w.significant:
        return text + ": no significant change with mileage"
    if w.critical_speed_kmh is None:
        return text + f"; {w.reason}"
    c_lo, c_hi = w.critical_speed_ci95_kmh
    return (
        text + f", critical speed at {w.at_mileage_km:.0f} km: {w.critical_speed_kmh:.0f} km/h "
        f"(95 % {c_lo:.0f}-{c_hi:.0f})"
    )
