"""The campaign layer: what the per-run output folders add up to.

A ``process`` output root holds one folder per run (``DIR/<run>/``, complete
when it has its :data:`MANIFEST`) and the campaign tables at ``DIR/``, the
union of the per-run tables. Both the campaign tables and the trend of
identified suspension frequencies across runs and the hunting hot spots
(:mod:`pipeline.hotspots`) are built from
:mod:`pipeline.results` (the layer ``railvib query`` and the campaign report
read too), so every consumer sees the same rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pyarrow as pa

from pipeline import tables
from pipeline.config import Config, parse_config
from pipeline.errors import InputError
from pipeline.hotspots import GEOJSON_FILES, Hotspots, build_hotspots
from pipeline.hotspots.geojson import dumps
from pipeline.outdir import campaign_generation, publish_generation
from pipeline.results import Results
from pipeline.results.fitdocs import read_fit, read_manifest
from pipeline.results.folders import complete_run_dirs, stale_in, stale_runs
from pipeline.stability_table import stability_table
from pipeline.tables import FIT_JSON, MANIFEST

__all__ = [
    "TREND_SCHEMA",
    "campaign_generation",
    "campaign_hotspots",
    "campaign_table",
    "campaign_trend",
    "complete_run_dirs",
    "conform",
    "read_fit",
    "rebuild_campaign_tables",
    "trend_table",
    "union_table",
]


def rebuild_campaign_tables(
    out: Path,
    exclude: Sequence[str] | Mapping[str, str] = (),
    fresh: Sequence[str] = (),
    cfg: Config | None = None,
    notes: list[str] | None = None,
) -> list[str]:
    """Campaign tables at ``out``: the union of the per-run tables of every current run.

    Runs named in ``exclude`` (those that failed in this call, whose folders
    still hold an earlier result; a mapping gives each one's message) are left
    out, and so are the runs an earlier call left out for that reason that are
    not in ``fresh`` (done or skipped in this call) and unchanged since, so the
    campaign tables never mix a stale result with current ones. The generation
    lists them as stale (:func:`pipeline.results.folders.stale_runs`), which
    ``railvib query`` and ``open_results`` follow. Rows come run by run, in
    name order. ``stability`` (:mod:`pipeline.stability_table`) holds every
    run's kinematic-mode estimates and the campaign's margin per channel; its
    margins in words are appended to ``notes`` too. The hot spots (:func:`campaign_hotspots`, with ``cfg``'s
    ``[campaign]``; the defaults without ``cfg``) are built from the union,
    with their GeoJSON where GPS places them. The tables are one new
    generation, switched to in one step (:mod:`pipeline.outdir`); a GeoJSON
    file an earlier generation had and this one has not is removed. Returns
    the names of the runs included; the hot spots' notes in words (events not
    placed on the line, sections that are not hot spots) are appended to
    ``notes`` where given.
    """
    failed = dict(exclude) if isinstance(exclude, Mapping) else dict.fromkeys(exclude, "")
    stale = stale_runs(out, failed, fresh)
    run_dirs = complete_run_dirs(out, [*failed, *(e["run"] for e in stale)])
    union = {t: union_table(run_dirs, t) for t in tables.TABLE_NAMES}
    spots = campaign_hotspots(run_dirs, union, cfg)
    stability, margins = stability_table(run_dirs, cfg)
    if notes is not None:
        notes += [f"hot spots: {n}" for n in spots.notes]
        notes += [f"stability: {n}" for n in margins]
    campaign = {**spots.tables, "stability": stability}
    names = [f"{t}.parquet" for t in (*tables.TABLE_NAMES, *campaign)]

    def write(folder: Path) -> None:
        for tname, table in (*union.items(), *campaign.items()):
            tables.write_table(table, folder / f"{tname}.parquet")
        for fname, doc in spots.geojson.items():
            tables.write_bytes_atomic(dumps(doc), folder / fname)

    publish_generation(Path(out), run_dirs, write, [*names, *spots.geojson], stale)
    for fname in set(GEOJSON_FILES) - set(spots.geojson):
        gone = Path(out) / fname
        if gone.is_symlink() or gone.exists():
            gone.unlink()
    return [d.name for d in run_dirs]


def campaign_hotspots(
    run_dirs: Sequence[Path], union: Mapping[str, pa.Table], cfg: Config | None = None
) -> Hotspots:
    """The hot spots of ``run_dirs`` from their union ``events`` and ``track`` tables.

    Dates and mileages come from the ``runs`` view (``run.json``, ``fit.json``;
    the mileage is each run's ``[run] mileage_km`` as it was processed, so a
    later call with another config does not change it), problems from
    ``run.json``, never from the runs' data. ``cfg`` None: the ``[campaign]`` defaults.
    """
    with Results(run_dirs) as res:
        runs = res.table("runs").select(["run", "date", "mileage_km"]).to_pylist()
    for run, d in zip(runs, run_dirs, strict=True):
        run["problems"] = list(read_manifest(Path(d) / MANIFEST).get("problems") or [])
    return build_hotspots(union["events"], union["track"], runs, cfg or parse_config({}))


def campaign_table(out: str | Path, name: str) -> pa.Table:
    """Campaign table ``name`` (``hotspots``, ``passes``, ...) of the output root ``out``.

    The current generation's file, conformed to its schema; an empty table
    when there is none (a folder processed before the table existed).
    """
    import pyarrow.parquet as pq

    gen = campaign_generation(out)
    path = Path(gen["path"]) / f"{name}.parquet" if gen is not None else None
    if path is None or not path.is_file():
        return tables.empty_table(name)
    # ParquetFile: read_table would import pyarrow.dataset (0.1-0.3 s), which nothing else needs
    return conform(pq.ParquetFile(path).read(), name)


def union_table(run_dirs: Sequence[Path], name: str) -> pa.Table:
    """Campaign table ``name``: each run folder's ``name.parquet``, conformed, in run order.

    The same rows, columns and order as the ``name`` view of
    :class:`~pipeline.results.Results` over ``run_dirs`` (each file's rows as
    it holds them), read with pyarrow alone: ``process`` already has it loaded,
    and DuckDB's import would cost more than the tables take to read.

    Raises
    ------
    InputError
        A run's table that is not readable Parquet, naming the file.
    """
    import pyarrow.parquet as pq

    parts = []
    for d in run_dirs:
        path = Path(d) / f"{name}.parquet"
        if not path.is_file():  # a run written before the table existed
            continue
        try:
            parts.append(conform(pq.ParquetFile(path).read(), name))
        except (pa.ArrowException, OSError) as exc:  # OSError: unreadable or gone meanwhile
            raise InputError(
                f"{path}: not a readable table: {' '.join(str(exc).split())}"
            ) from None
    return pa.concat_tables(parts) if parts else tables.empty_table(name)


def conform(table: pa.Table, name: str) -> pa.Table:
    """``table`` with exactly the columns of :data:`pipeline.tables.SCHEMAS` ``[name]``.

    A column the schema has and ``table`` lacks (runs written before it existed)
    is null; a column the schema does not know is left out.
    """
    schema = tables.SCHEMAS[name]
    names = set(table.column_names)
    # a column already of its type is kept as it is (a cast would import pyarrow.compute)
    cols = [
        (c if (c := table.column(f.name)).type == f.type else c.cast(f.type))
        if f.name in names
        else pa.nulls(table.num_rows, f.type)
        for f in schema
    ]
    return pa.Table.from_arrays(cols, schema=schema)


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


def campaign_trend(
    out_dir: str | Path,
    run_names: list[str] | None = None,
    run_info: dict[str, dict] | None = None,
    *,
    events: bool = False,
) -> pa.Table:
    """Identified suspension frequency per equipment, direction and run, in campaign order.

    Built from :func:`trend_table` over the run folders (a run without
    ``fit.json`` has no rows).

    Parameters
    ----------
    out_dir : path
        The ``process`` output root (``out_dir/<run>/fit.json``).
    run_names : list of str, optional
        Runs in campaign order; default every run folder with a ``fit.json``, by name.
    run_info : dict, optional
        Per run, ``date`` (ISO string) and ``mileage_km`` to put on the rows,
        winning over the run's own (``run.json``: its date, and its ``[run]
        mileage_km`` as it was processed);
        ``position_km_*`` come from each ``fit.json``.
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
        stale = stale_in(root)  # a failed run's earlier result is not current
        run_names = sorted(
            p.parent.name
            for p in root.glob(f"*/{FIT_JSON}")
            if not p.parent.name.startswith(".") and p.parent.name not in stale
        )
    with Results([root / n for n in run_names]) as res:
        return trend_table(res, run_info, events=events)


def trend_table(
    res: Results, run_info: dict[str, dict] | None = None, *, events: bool = False
) -> pa.Table:
    """:func:`campaign_trend` of the runs of ``res`` (their ``fits``, ``event_fits`` and ``runs`` views)."""
    index = {n: i for i, n in enumerate(res.runs)}
    info = {
        r["run"]: _run_fields(r, (run_info or {}).get(r["run"]) or {})
        for r in res.table("runs").to_pylist()
    }
    per_event: dict[tuple, list[dict]] = {}
    if events:
        for ev in res.table("event_fits").to_pylist():
            per_event.setdefault((ev["run"], ev["name"], ev["direction"]), []).append(ev)
    rows: list[dict] = []
    for fit in res.table("fits").to_pylist():
        base = _trend_base(fit, index[fit["run"]], info[fit["run"]])
        rows.append({**base, **_trend_values(fit, 0, base)})
        rows += [
            {**base, **_trend_values(ev, ev["event"] or 0, base)}
            for ev in per_event.get((fit["run"], fit["name"], fit["direction"]), [])
        ]
    return pa.Table.from_pylist(rows, schema=TREND_SCHEMA)


def _run_fields(run: dict, extra: dict) -> dict:
    """Date (ISO text), position and mileage of a ``runs`` row, ``extra`` winning."""
    date = run.get("date")
    own = {
        "date": date.isoformat() if date is not None else None,
        "position_km_start": run.get("position_km_start"),
        "position_km_end": run.get("position_km_end"),
        "mileage_km": run.get("mileage_km"),
    }
    return {**own, **extra}


def _trend_base(fit: dict, index: int, info: dict) -> dict:
    return {
        "run": fit["run"],
        "run_index": index,
        "date": info.get("date"),
        "mileage_km": info.get("mileage_km"),
        "position_km_start": info.get("position_km_start"),
        "position_km_end": info.get("position_km_end"),
        "equipment": fit.get("name"),
        "direction": fit.get("direction"),
        "nominal_frequency_hz": fit.get("nominal_frequency_hz"),
        "design_low_hz": fit.get("design_range_lo_hz"),
        "design_high_hz": fit.get("design_range_hi_hz"),
    }


def _trend_values(entry: dict, event: int, base: dict) -> dict:
    f, nominal = entry.get("suspension_frequency_hz"), base.get("nominal_frequency_hz")
    lo, hi = base.get("design_low_hz"), base.get("design_high_hz")
    within = entry.get("within_design")
    if event != 0:
        within = None if (f is None or lo is None) else bool(lo <= f and (hi is None or f <= hi))
    return {
        "event": int(event),
        "suspension_frequency_hz": f,
        "ci95_low_hz": entry.get("suspension_frequency_ci95_lo_hz"),
        "ci95_high_hz": entry.get("suspension_frequency_ci95_hi_hz"),
        "damping_ratio": entry.get("damping_ratio"),
        "drift_from_nominal_pct": (100 * (f / nominal - 1)) if (f and nominal) else None,
        "within_design": within,
        "flagged": within is False,
        "status": entry.get("status"),
    }
