"""The campaign report, ``DIR/report.html``: every complete run of a ``process --out`` folder.

The run folders are read through :mod:`pipeline.results` (the views
``railvib query`` and notebooks read) and :func:`pipeline.campaign.trend_table`
(the identified suspension frequencies run after run), never re-parsed here.
The page holds one summary row per run linking to its own report (a relative
link), the suspension-frequency trend with its design ranges, every run's
hunting events, the running-stability diagnostics (:mod:`pipeline.outputs.campaign_stability`),
the hunting hot spots along the line (:mod:`pipeline.outputs.campaign_hotspots`),
the coupling at the hunting frequency, comfort per run and
channel, the design verdicts, the mount tuning with the runs' excitation pooled
(:mod:`pipeline.outputs.tune_figure`), the channels with a data-quality issue and the
package versions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from pipeline.campaign import trend_table
from pipeline.fit.frame_csd import FRAME_CSD
from pipeline.outputs.builder import Link, ReportBuilder
from pipeline.outputs.campaign_figures import trend_figure
from pipeline.outputs.campaign_hotspots import add_hotspots
from pipeline.outputs.campaign_stability import add_damping, add_stability
from pipeline.outputs.report_columns import (
    DESIGN_COLUMNS,
    EVENT_COLUMNS,
    TREND_COLUMNS,
    table_columns,
    verdict_class,
)
from pipeline.outputs.tune_figure import add_tune_section, tune_doc
from pipeline.results import Results
from pipeline.results.folders import current_run_dirs
from pipeline.tables import write_bytes_atomic
from pipeline.versions import package_versions

#: per run: events, the strongest frame peak, the largest Sperling Wz, with the manifest's status
RUN_SUMMARY_SQL = """
WITH e AS (SELECT run, count(*) AS events, max(coalesce(peak_ms2, 0.0)) AS max_peak_ms2
           FROM events GROUP BY run),
     c AS (SELECT run, max(sperling_wz) AS max_sperling_wz FROM comfort GROUP BY run)
SELECT r.run, r.status, r.hunting_frequency_hz, r.stages, e.events, e.max_peak_ms2,
       c.max_sperling_wz
FROM runs r LEFT JOIN e USING (run) LEFT JOIN c USING (run)
"""
#: per run and channel: blocks, mean and largest Sperling Wz, largest N_MV
COMFORT_SQL = """
SELECT run, channel, count(*) AS blocks, avg(sperling_wz) AS mean_sperling_wz,
       max(sperling_wz) AS max_sperling_wz, max(nmv) AS max_nmv
FROM comfort GROUP BY run, channel
"""


def write_campaign_report(out_dir: Path, run_names: Sequence[str] | None = None) -> Path:
    """Write ``out_dir / "report.html"`` (atomically) from the per-run folders; returns its path."""
    html = build_campaign_report(Path(out_dir), run_names)
    return write_bytes_atomic(html.encode("utf-8"), Path(out_dir) / "report.html")


def build_campaign_report(out_dir: Path, run_names: Sequence[str] | None = None) -> str:
    """The campaign report of the current run folders under ``out_dir`` (stale ones left out).

    Parameters
    ----------
    out_dir : pathlib.Path
        The ``process --out`` directory (``DIR/<run>/run.json`` marks a complete run).
    run_names : sequence of str, optional
        Runs in the order to show; other complete runs follow in name order.
    """
    out_dir = Path(out_dir)
    dirs = current_run_dirs(out_dir)
    order = list(run_names or [])
    dirs.sort(key=lambda d: (order.index(d.name) if d.name in order else len(order), d.name))
    with Results(dirs) as res:
        b = ReportBuilder("railvib campaign report", f"{out_dir.resolve()}; {len(dirs)} run(s)")
        b.add_table(
            run_summaries(res),
            "Runs",
            section="Runs",
            caption="Per-run reports are in each run's folder (relative links).",
            empty_text="No complete run.",
            name="runs",
        )
        _trend(b, res)
        _all_rows(b, res, "events", "Hunting events", EVENT_COLUMNS)
        add_stability(b, res)
        add_damping(b, out_dir)
        add_hotspots(b, out_dir)
        _coupling(b, res)
        _comfort(b, res)
        _design(b, res)
        _tuning(b, dirs)
        _all_rows(b, res, "quality", "Data quality", table_columns("quality", ()), only_issues=True)
    b.add_table(
        [{"package": k, "version": v} for k, v in package_versions().items()],
        "Package versions",
        section="Provenance",
    )
    return b.render()


def _tuning(b: ReportBuilder, dirs: Sequence[Path]) -> None:
    """The mount tuning with every run's excitation pooled (runs without ``frame_csd.npz`` left out).

    With one such run there is nothing to pool: the section points to its
    report instead of computing the same map again.
    """
    usable = [d for d in dirs if (d / FRAME_CSD).is_file()]
    doc: dict | None = None
    if not usable:
        why = f"no run folder has {FRAME_CSD}"
    elif len(usable) == 1:  # nothing to pool: the same map is in the run's own report
        why = f"one run with {FRAME_CSD}: its mount tuning is in {usable[0].name}/report.html"
    else:
        doc, why = tune_doc(usable)
    add_tune_section(b, doc, "Mount tuning (runs pooled)", why)


def run_summaries(res: Results) -> list[dict]:
    """One row per run: status, link to its report, events, strongest peak, hunting, comfort."""
    rows = res.in_run_order(res.query(RUN_SUMMARY_SQL).to_pylist())
    return [
        {
            "run": r["run"],
            "status": r["status"] or "-",
            "report": Link(f"{r['run']}/report.html", f"{r['run']}/report.html"),
            "events": r["events"] or 0,
            "max_peak_ms2": r["max_peak_ms2"],
            "hunting_frequency_hz": r["hunting_frequency_hz"],
            "max_sperling_wz": r["max_sperling_wz"],
            "stages": r["stages"],
        }
        for r in rows
    ]


def campaign_trend_points(res: Results) -> list[dict]:
    """Identified suspension frequencies per (equipment, direction) per run, for the trend figure.

    From :func:`pipeline.campaign.trend_table` (the table the campaign layer
    builds) over the runs of ``res``; frequencies in Hz.
    """
    return [_trend_point(row) for row in trend_table(res).to_pylist()]


def _trend_point(row: Mapping) -> dict:
    lo, hi = row.get("ci95_low_hz"), row.get("ci95_high_hz")
    dlo, dhi = row.get("design_low_hz"), row.get("design_high_hz")
    return {
        "run": row["run"],
        "series": f"{row.get('equipment')} {row.get('direction') or ''}".strip(),
        "frequency_hz": row.get("suspension_frequency_hz"),
        "ci95_hz": [lo, hi] if lo is not None and hi is not None else None,
        "design_range_hz": [dlo, dhi] if dlo is not None else None,
        "within_design": row.get("within_design"),
        "status": row.get("status"),
    }


def _trend(b: ReportBuilder, res: Results) -> None:
    sec = "Suspension frequency trend"
    pts = campaign_trend_points(res)
    if [p for p in pts if p.get("frequency_hz") is not None]:
        b.add_figure(
            trend_figure(pts),
            "Identified suspension frequency per equipment and run",
            caption="Error bars: 95 % confidence interval; shaded: the equipment's design range.",
            section=sec,
        )
    else:
        b.add_missing(
            "Campaign trend", section=sec, why="no run has identified suspension frequencies"
        )
    b.add_table(
        pts,
        "Trend points",
        section=sec,
        columns=TREND_COLUMNS,
        empty_text="No fit.json in any run.",
        row_class=verdict_class,
        name="trend",
    )


def _comfort(b: ReportBuilder, res: Results) -> None:
    b.add_table(
        res.in_run_order(res.query(COMFORT_SQL).to_pylist(), "channel"),
        "Comfort per run and channel",
        section="Comfort",
        name="comfort",
        empty_text="No comfort rows.",
    )


def _coupling(b: ReportBuilder, res: Results) -> None:
    rows = [
        row
        for row in res.table("coupling").to_pylist()
        if row["event"] == 0 and row["label"] == "hunting"
    ]
    b.add_table(
        rows,
        "Equipment against car body at the hunting frequency (whole run)",
        section="Coupling at hunting",
        columns=table_columns("coupling", ("event", "label")),
        empty_text="No hunting coupling row.",
        name="coupling",
    )


def _all_rows(
    b: ReportBuilder,
    res: Results,
    name: str,
    title: str,
    columns: Sequence[str],
    only_issues: bool = False,
) -> None:
    """Every run's rows of table ``name`` in one table (only rows with issues if ``only_issues``)."""
    rows = res.table(name).to_pylist()
    if only_issues:
        rows = [r for r in rows if r.get("issues")]
    cols = ["run", *[c for c in columns if c != "run"]]
    empty = "No channel with an issue." if only_issues else "No rows."
    b.add_table(rows, title, section=title, columns=cols, empty_text=empty, name=name)


def _design(b: ReportBuilder, res: Results) -> None:
    rows = [_design_row(f) for f in res.table("fits").to_pylist()]
    b.add_table(
        rows,
        "Design verdicts per run",
        section="Design verdicts",
        columns=("run", *DESIGN_COLUMNS),
        empty_text="No identification results.",
        row_class=verdict_class,
        name="design",
    )


def _design_row(fit: Mapping) -> dict:
    """A ``fits`` row with its design range as ``[lo, hi]`` (None without one)."""
    lo, hi = fit.get("design_range_lo_hz"), fit.get("design_range_hi_hz")
    return {**fit, "design_range_hz": [lo, hi] if lo is not None else None}
