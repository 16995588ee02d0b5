"""``fit.json``, ``run.json`` and ``tune.json`` flattened into rows: the ``fits``, ``event_fits``, ``modes``, ``runs`` and ``tune`` views.

One row per run, equipment and direction (``fits``, the whole-run fit), per
hunting-event fit (``event_fits``), per car-body mode (``modes``) and per run
(``runs``: the manifest with the date, duration and position of ``fit.json``'s
``run_info`` where the manifest lacks them), and per equipment, direction and
mount of a ``railvib tune`` result written into the run folder (``tune``). An interval ``[lo, hi]`` becomes
two columns; a missing value or a short interval is null, never dropped.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.errors import InputError
from pipeline.results.schema import JSON_VIEWS, json_schema
from pipeline.tables import FIT_JSON, MANIFEST, TUNE_JSON

if TYPE_CHECKING:
    import pyarrow as pa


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


def read_manifest(path: Path) -> dict:
    """A run's ``run.json`` ({} when absent).

    Raises
    ------
    InputError
        The file exists but is not a JSON object.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable {MANIFEST} ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: {MANIFEST} must hold a JSON object")
    return doc


def _pair(value: object) -> tuple[object, object]:
    """``(lo, hi)`` of an interval; None for what is missing."""
    v = list(value) if isinstance(value, list | tuple) else []
    v += [None, None]
    return v[0], v[1]


def _entries(doc: dict, key: str) -> list[dict]:
    return [e for e in (doc.get(key) or []) if isinstance(e, dict)]


def _suspension(entry: dict) -> dict:
    """The identified suspension of a ``fit.json`` equipment or event entry."""
    f_lo, f_hi = _pair(entry.get("suspension_frequency_ci95_hz"))
    d_lo, d_hi = _pair(entry.get("damping_ratio_ci95"))
    return {
        "suspension_frequency_hz": entry.get("suspension_frequency_hz"),
        "suspension_frequency_ci95_lo_hz": f_lo,
        "suspension_frequency_ci95_hi_hz": f_hi,
        "damping_ratio": entry.get("damping_ratio"),
        "damping_ratio_ci95_lo": d_lo,
        "damping_ratio_ci95_hi": d_hi,
        "nrmse": entry.get("nrmse"),
        "status": entry.get("status"),
    }


def fit_rows(run: str, doc: dict) -> dict[str, list[dict]]:
    """Rows of ``fits``, ``event_fits`` and ``modes`` from one run's ``fit.json``."""
    fits, events, modes = [], [], []
    for eq in _entries(doc, "equipment"):
        key = {"run": run, "name": eq.get("name"), "direction": eq.get("direction")}
        lo, hi = _pair(eq.get("design_range_hz"))
        fits.append(
            {
                **key,
                **_suspension(eq),
                **{k: eq.get(k) for k in ("nominal_frequency_hz", "drift_from_nominal_pct")},
                **{k: eq.get(k) for k in ("type", "theory", "within_design")},
                **{k: eq.get(k) for k in ("channel", "carbody_channel", "advice")},
                "design_range_lo_hz": lo,
                "design_range_hi_hz": hi,
            }
        )
        events += [
            {**key, **_suspension(ev), **{k: ev.get(k) for k in ("event", "t_start_s", "t_end_s")}}
            for ev in _entries(eq, "events")
        ]
    for m in _entries(doc, "carbody_modes"):
        f_lo, f_hi = _pair(m.get("frequency_ci95_hz"))
        d_lo, d_hi = _pair(m.get("damping_ratio_ci95"))
        keys = ("name", "direction", "frequency_hz", "damping_ratio", "nrmse", "status")
        modes.append(
            {
                "run": run,
                **{k: m.get(k) for k in (*keys, "prior_frequency_hz", "prior_damping_ratio")},
                "frequency_ci95_lo_hz": f_lo,
                "frequency_ci95_hi_hz": f_hi,
                "damping_ratio_ci95_lo": d_lo,
                "damping_ratio_ci95_hi": d_hi,
            }
        )
    return {"fits": fits, "event_fits": events, "modes": modes}


def _date(text: object) -> datetime | None:
    """An ISO date-time as an aware datetime (naive ones are UTC); None when absent or unreadable."""
    if not isinstance(text, str):
        return None
    try:
        d = datetime.fromisoformat(text)
    except ValueError:
        return None
    return d if d.tzinfo is not None else d.replace(tzinfo=UTC)


def margin_fields(margin: object) -> dict:
    """The ``runs`` view's ``hunting_margin_*`` fields of ``fit.json``'s ``hunting_margin`` (nulls without)."""
    m = margin if isinstance(margin, dict) else {}
    lo, hi = _pair(m.get("damping_ratio_ci95"))
    keys = ("status", "damping_ratio", "frequency_hz", "speed_kmh", "below_warning")
    return {
        **{f"hunting_margin_{k}": m.get(k) for k in keys},
        "hunting_margin_damping_ci95_lo": lo,
        "hunting_margin_damping_ci95_hi": hi,
        "hunting_margin_critical_speed_kmh": m.get("critical_speed_kmh"),
    }


def run_row(run_dir: Path, manifest: dict, fit: dict) -> dict:
    """One row of ``runs`` from a run folder's manifest and ``fit.json``'s ``run_info``."""
    info = fit.get("run_info") if isinstance(fit.get("run_info"), dict) else {}
    merged = {**info, **{k: v for k, v in manifest.items() if v is not None}}
    row = {k: merged.get(k) for k in ("duration_s", "source", "status", "railvib_version")}
    row |= {k: merged.get(k) for k in ("python", "input_hash", "n_events", "mean_speed_kmh")}
    row |= {k: info.get(k) for k in ("position_km_start", "position_km_end")}
    row["mileage_km"] = manifest.get("mileage_km")  # [run] mileage_km when it was processed
    row |= {k: info.get(k) for k in ("lowest_hunting_speed_kmh", "highest_stable_speed_kmh")}
    row |= margin_fields(fit.get("hunting_margin"))
    return {
        **row,
        "run": run_dir.name,
        "date": _date(merged.get("date")),
        "stages": ", ".join(map(str, manifest.get("stages") or [])),
        "issues": "; ".join(map(str, manifest.get("issues") or [])),
        "problems": "; ".join(map(str, manifest.get("problems") or [])),
        "hunting_frequency_hz": fit.get("hunting_frequency_hz"),
        "path": str(run_dir),
    }


def json_view_tables(run_dirs: Sequence[Path]) -> dict[str, pa.Table]:
    """The ``fits``, ``event_fits``, ``modes`` and ``runs`` tables of ``run_dirs``, in order.

    A run folder without ``fit.json`` has no fit rows (its ``runs`` row says
    what its manifest says).

    Raises
    ------
    InputError
        A ``fit.json`` or ``run.json`` that is not a JSON object.
    """
    rows: dict[str, list[dict]] = {name: [] for name in JSON_VIEWS}
    for d in run_dirs:
        fit = read_fit(d / FIT_JSON) if (d / FIT_JSON).exists() else {}
        for view, part in fit_rows(d.name, fit).items():
            rows[view] += part
        rows["runs"].append(run_row(d, read_manifest(d / MANIFEST), fit))
        if (d / TUNE_JSON).exists():
            rows["tune"] += tune_rows(d.name, read_json_object(d / TUNE_JSON))
    return {v: _table(rows[v], json_schema(v)) for v in JSON_VIEWS}


def read_json_object(path: Path) -> dict:
    """A JSON object file; :class:`InputError` naming it otherwise."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: must hold a JSON object")
    return doc


_MOUNT_KEYS = (
    "frequency_hz",
    "damping_ratio",
    "stiffness_n_per_mm",
    "stiffness_per_mount_n_per_mm",
    "floor_weighted_rms_ms2",
    "nmv_term",
    "equipment_rms_ms2",
    "stroke_peak_mm",
    "improvement_pct",
)


def tune_rows(run: str, doc: dict) -> list[dict]:
    """Rows of the ``tune`` view from a run folder's ``tune.json``."""
    out = []
    for e in _entries(doc, "results"):
        key = {"run": run, "name": e.get("equipment"), "direction": e.get("direction")}
        pooled = ", ".join(map(str, e.get("runs") or []))
        for mount in ("current", "optimum", "robust", "rule"):
            m = e.get(mount) if isinstance(e.get(mount), dict) else {}
            lo, hi = _pair(m.get("improvement_ci_pct"))
            out.append(
                {
                    **key,
                    "mount": mount,
                    "type": e.get("type"),
                    **{k: m.get(k) for k in _MOUNT_KEYS},
                    "improvement_ci95_lo_pct": lo,
                    "improvement_ci95_hi_pct": hi,
                    "binding": "; ".join(map(str, m.get("binding") or [])) or None,
                    "rule": m.get("rule") if mount == "rule" else None,
                    "runs_pooled": pooled,
                    "missing": m.get("missing"),
                }
            )
    for m in _entries(doc, "missing"):
        key = {"run": run, "name": m.get("equipment"), "direction": m.get("direction")}
        why = "; ".join(map(str, m.get("reasons") or []))
        out.append({**key, "runs_pooled": ", ".join(map(str, m.get("runs") or [])), "missing": why})
    return out


def _table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    """Rows as a table of ``schema``; a value of the wrong JSON type is an error naming its run."""
    import pyarrow as pa

    try:
        return pa.Table.from_pylist(rows, schema=schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        bad = next((r for r in rows if not _fits(r, schema)), {})
        where = Path(str(bad.get("path") or bad.get("run") or "?"))
        raise InputError(
            f"{where}: {FIT_JSON} or {MANIFEST}: a value of the wrong type ({exc})"
        ) from None


def _fits(row: dict, schema: pa.Schema) -> bool:
    import pyarrow as pa

    try:
        pa.Table.from_pylist([row], schema=schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return False
    return True
