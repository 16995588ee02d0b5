"""The campaign layer: what the per-run output folders add up to.

A ``process`` output root holds one folder per run (``DIR/<run>/``, complete
when it has its :data:`MANIFEST`) and the campaign tables at ``DIR/``, the
union of the per-run tables. This module is the one place that reads run
folders back: the campaign tables, the trend of identified suspension
frequencies across runs, and the folders the campaign report shows.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa

from pipeline import tables
from pipeline.errors import InputError
from pipeline.tables import FIT_JSON, MANIFEST, read_table


def complete_run_dirs(out: Path, exclude: Sequence[str] = ()) -> list[Path]:
    """The complete run folders under ``out`` (hidden staging folders aside), by name."""
    skip = set(exclude)
    return sorted(
        p.parent
        for p in Path(out).glob(f"*/{MANIFEST}")
        if not p.parent.name.startswith(".") and p.parent.name not in skip
    )


def rebuild_campaign_tables(out: Path, exclude: Sequence[str] = ()) -> list[str]:
    """Campaign tables at ``out``: the union of the per-run tables of every complete run.

    Runs named in ``exclude`` (those that failed in this call, whose folders
    still hold an earlier result) are left out, so the campaign tables never mix
    a stale result with this call's. Returns the names of the runs included.
    """
    run_dirs = complete_run_dirs(out, exclude)
    for tname in tables.TABLE_NAMES:
        parts = [
            tables.read_table(d / f"{tname}.parquet", tname)
            for d in run_dirs
            if (d / f"{tname}.parquet").exists()
        ]
        tables.write_table(tables.concat_tables(tname, parts), out / f"{tname}.parquet")
    return [d.name for d in run_dirs]


def read_run_dir(d: Path) -> dict:
    """A run folder's tables (by name), ``fit.json`` and ``run.json`` (None where unreadable)."""
    out: dict = {"name": d.name, "tables": {}}
    for t in ("events", "quality", "comfort", "coupling", "peaks"):
        p = d / f"{t}.parquet"
        if p.exists():
            out["tables"][t] = read_table(p, t)
    for f in ("fit.json", "run.json"):
        p = d / f
        try:
            out[f] = json.loads(p.read_text()) if p.exists() else None
        except (OSError, ValueError):
            out[f] = None
    return out


TREND_SCHEMA = pa.schema(
    [
        ("run", pa.string()),
        ("run_index", pa.int64()),
        ("date", pa.string()),
        ("mileage_km", pa.float64()),
        ("position_km_start", pa.float64()),
        ("position_km_end", pa.float64()),
        ("equipment", pa.string()),
        ("direction", pa.string()),
        ("event", pa.int64()),
        ("suspension_frequency_hz", pa.float64()),
        ("ci95_low_hz", pa.float64()),
        ("ci95_high_hz", pa.float64()),
        ("damping_ratio", pa.float64()),
        ("nominal_frequency_hz", pa.float64()),
        ("drift_from_nominal_pct", pa.float64()),
        ("design_low_hz", pa.float64()),
        ("design_high_hz", pa.float64()),
        ("within_design", pa.bool_()),
        ("flagged", pa.bool_()),
        ("status", pa.string()),
    ]
)


def read_fit(path: str | Path) -> dict:
    """A run's ``fit.json``.

    Raises
    ------
    InputError
        The file is missing or is not a JSON object.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{p}: no such file (was the run processed?)") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: not a readable fit.json ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{p}: fit.json must hold a JSON object")
    return doc


def campaign_trend(
    out_dir: str | Path,
    run_names: list[str] | None = None,
    run_info: dict[str, dict] | None = None,
    *,
    events: bool = False,
) -> pa.Table:
    """Identified suspension frequency per equipment, direction and run, in campaign order.

    Parameters
    ----------
    out_dir : path
        The ``process`` output root (``out_dir/<run>/fit.json``).
    run_names : list of str, optional
        Runs in campaign order; default every run folder with a ``fit.json``, by name.
    run_info : dict, optional
        Per run, ``date`` (ISO string) and ``mileage_km`` to put on the rows (the
        run files carry neither); ``position_km_*`` come from each ``fit.json``.
    events : bool
        Also one row per hunting-event fit (``event`` >= 1); ``event`` 0 is the whole run.

    Returns
    -------
    pyarrow.Table
        :data:`TREND_SCHEMA`; ``flagged`` is true where the identified frequency
        is outside its design range (``within_design`` false), or its 95 % lower
        bound is above the range for a stiff mount.
    """
    root = Path(out_dir)
    if run_names is None:
        run_names = sorted(
            p.parent.name for p in root.glob(f"*/{FIT_JSON}") if not p.parent.name.startswith(".")
        )
    rows: list[dict] = []
    for i, name in enumerate(run_names):
        doc = read_fit(root / name / FIT_JSON)
        info = {**(doc.get("run_info") or {}), **((run_info or {}).get(name) or {})}
        for eq in doc.get("equipment") or []:
            if not isinstance(eq, dict):
                continue
            base = _trend_base(name, i, info, eq)
            rows.append({**base, **_trend_values(eq, 0, base)})
            if events:
                rows += [
                    {**base, **_trend_values(ev, ev.get("event", 0), base)}
                    for ev in eq.get("events", [])
                ]
    return pa.Table.from_pylist(rows, schema=TREND_SCHEMA)


def _trend_base(name: str, index: int, info: dict, eq: dict) -> dict:
    rng = list(eq.get("design_range_hz") or []) + [None, None]
    lo, hi = rng[0], rng[1]
    return {
        "run": name,
        "run_index": index,
        "date": info.get("date"),
        "mileage_km": info.get("mileage_km"),
        "position_km_start": info.get("position_km_start"),
        "position_km_end": info.get("position_km_end"),
        "equipment": eq.get("name"),
        "direction": eq.get("direction"),
        "nominal_frequency_hz": eq.get("nominal_frequency_hz"),
        "design_low_hz": lo,
        "design_high_hz": hi,
    }


def _trend_values(entry: dict, event: int, base: dict) -> dict:
    ci = entry.get("suspension_frequency_ci95_hz") or [None, None]
    f, nominal = entry.get("suspension_frequency_hz"), base.get("nominal_frequency_hz")
    lo, hi = base.get("design_low_hz"), base.get("design_high_hz")
    within = entry.get("within_design")
    if event != 0:
        within = None if (f is None or lo is None) else bool(lo <= f and (hi is None or f <= hi))
    return {
        "event": int(event),
        "suspension_frequency_hz": f,
        "ci95_low_hz": ci[0],
        "ci95_high_hz": ci[1],
        "damping_ratio": entry.get("damping_ratio"),
        "drift_from_nominal_pct": (100 * (f / nominal - 1)) if (f and nominal) else None,
        "within_design": within,
        "flagged": within is False,
        "status": entry.get("status"),
    }
