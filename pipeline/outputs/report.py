"""Self-contained HTML reports: one per run (``DIR/RUN/report.html``) and one per campaign.

:class:`ReportBuilder` collects sections of figures, tables and text (the
idea is MNE-Python's ``Report.add_figure(fig, title, *, caption, section)``)
and renders them through the Jinja template ``pipeline/templates/report.html.j2``.
Figures are embedded as base64 PNG, so the page opens offline and has no
external resource at all.

A run report holds: the overview (speed, position, frame lateral
acceleration, hunting shaded), the table of *every* hunting event, the
detailed per-event figures (the seed's Figures 9, 10 and 13) for the
:data:`MAX_DETAIL_EVENTS` strongest events (largest ``peak_ms2``; the others
are in the table and shaded in the overview, which keeps a report of a run
with hundreds of events at a few MB), coupling and transmissibility with the
fitted model, model against measurement, comfort, identified parameters with
their confidence intervals, design verdicts, raw-rate spectra, data quality,
the resolved config and the provenance (each channel's processing steps,
package versions, stages run). A section whose stage did not run says
"not computed".
"""

from __future__ import annotations

import base64
import datetime as _dt
import io
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
from jinja2 import Environment, FileSystemLoader, select_autoescape

from model.roles import TRACK_ROLES
from pipeline.campaign import campaign_trend, complete_run_dirs, read_run_dir
from pipeline.context import RunContext
from pipeline.outputs import figures as rf
from pipeline.tables import write_bytes_atomic
from pipeline.versions import package_versions, railvib_version

MAX_DETAIL_EVENTS = 10  # events drawn in detail; every event is in the events table
FIG_DPI = 72  # PNG resolution of embedded figures
MAX_TABLE_ROWS = 2000  # rows shown per table (the Parquet tables have them all)
TEMPLATES = Path(__file__).parent / "templates"
NOT_COMPUTED = "not computed"


# --- builder -------------------------------------------------------------------------------


@dataclass
class _Section:
    id: str
    title: str
    items: list[dict] = field(default_factory=list)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


@dataclass(frozen=True)
class Link:
    """A table cell linking to a relative path (never an external URL)."""

    text: str
    href: str


def _cell(v: object) -> dict:
    if isinstance(v, Link):
        return {"text": v.text, "href": v.href}
    return {"text": format_value(v), "href": None}


def format_value(v: object) -> str:
    """A table cell: 4 significant digits for floats, ``-`` for null, lists in brackets."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        return f"{v:.4g}"
    if isinstance(v, Link):
        return v.text
    if isinstance(v, list | tuple):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


class ReportBuilder:
    """Sections of figures, tables and text, rendered to one self-contained HTML page.

    Parameters
    ----------
    title : str
        Page title.
    subtitle : str
        A line under the title.
    dpi : int
        Resolution of embedded PNG figures.
    """

    def __init__(self, title: str, subtitle: str = "", dpi: int = FIG_DPI) -> None:
        self.title = title
        self.subtitle = subtitle
        self.dpi = dpi
        self._sections: dict[str, _Section] = {}
        self.n_figures = 0

    def add_section(self, title: str) -> _Section:
        """The section called ``title``, created (in order of first use) when new."""
        if title not in self._sections:
            self._sections[title] = _Section(_slug(title), title)
        return self._sections[title]

    def _add(self, section: str, item: dict) -> None:
        sec = self.add_section(section)
        item.setdefault("id", f"{sec.id}-{len(sec.items)}")
        sec.items.append(item)

    def add_text(self, text: str, *, section: str) -> None:
        """A paragraph."""
        self._add(section, {"kind": "text", "text": text})

    def add_missing(self, what: str, *, section: str, why: str = "") -> None:
        """A visible "not computed" note for ``what``."""
        text = f"{what}: {NOT_COMPUTED}" + (f" ({why})" if why else "")
        self._add(section, {"kind": "missing", "text": text})

    def add_figure(self, fig, title: str, *, caption: str = "", section: str) -> None:
        """Embed a matplotlib figure as a base64 PNG (the figure is then released)."""
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=self.dpi)
        fig.clear()
        png = base64.b64encode(buf.getvalue()).decode("ascii")
        self._add(section, {"kind": "figure", "title": title, "caption": caption, "png": png})
        self.n_figures += 1

    def add_table(
        self,
        rows: pa.Table | Sequence[Mapping] | None,
        title: str,
        *,
        section: str,
        columns: Sequence[str] | None = None,
        caption: str = "",
        empty_text: str = "no rows",
        row_class: object = None,
        name: str = "",
    ) -> None:
        """A table of ``rows`` (a pyarrow table or mappings) with ``columns`` (default: all).

        ``row_class`` maps a row to a CSS class (``good``/``bad``) or None; at most
        :data:`MAX_TABLE_ROWS` rows are shown, and the caption says so.
        """
        title = "" if title == section else title  # the section heading says it already
        data = rows.to_pylist() if isinstance(rows, pa.Table) else list(rows or [])
        cols = list(columns) if columns else (list(data[0]) if data else [])
        shown = data[:MAX_TABLE_ROWS]
        if len(data) > len(shown):
            caption = f"{caption} First {len(shown)} of {len(data)} rows.".strip()
        align = ["" if shown and _numeric(shown[0].get(c)) else "text" for c in cols]
        self._add(
            section,
            {
                "kind": "table",
                "title": title,
                "name": name or _slug(title),
                "columns": cols,
                "align": align,
                "rows": [[_cell(r.get(c)) for c in cols] for r in shown],
                "row_classes": [(row_class(r) if row_class else "") or "" for r in shown],
                "caption": caption,
                "empty_text": empty_text,
            },
        )

    def add_pre(self, text: str, title: str = "", *, section: str) -> None:
        """Preformatted text (JSON, logs)."""
        self._add(section, {"kind": "pre", "title": title, "text": text})

    def add_list(self, values: Iterable[str], title: str = "", *, section: str) -> None:
        """An ordered list (a channel's processing steps)."""
        self._add(section, {"kind": "list", "title": title, "entries": list(values)})

    def render(self) -> str:
        """The whole page as HTML."""
        env = Environment(
            loader=FileSystemLoader(str(TEMPLATES)), autoescape=select_autoescape(["html", "j2"])
        )
        return env.get_template("report.html.j2").render(
            title=self.title,
            subtitle=self.subtitle,
            sections=list(self._sections.values()),
            version=railvib_version(),
            created=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        )


def _numeric(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


# --- the run report ------------------------------------------------------------------------

S_SUMMARY = "Summary"
S_OVERVIEW = "Overview"
S_EVENTS = "Hunting events"
S_COUPLING = "Coupling and transmissibility"
S_FIT = "Identified parameters and design"
S_MODEL = "Model vs measurement"
S_COMFORT = "Comfort"
S_WIDE = "Raw-rate spectra"
S_QUALITY = "Data quality"
S_CONFIG = "Configuration"
S_PROV = "Provenance"

EVENT_COLUMNS = (
    "event",
    "bogie",
    "channel",
    "criterion",
    "t_start_s",
    "t_end_s",
    "duration_s",
    "frequency_hz",
    "peak_ms2",
    "rms_ms2",
    "n_cycles",
    "speed_kmh",
    "position_km",
)


def build_run_report(ctx: RunContext, max_detail_events: int = MAX_DETAIL_EVENTS) -> str:
    """The run's report as one self-contained HTML page.

    Parameters
    ----------
    ctx : RunContext
        Whatever the stages so far produced; missing results give "not computed" notes.
    max_detail_events : int
        Events drawn in detail (the strongest); all are listed.
    """
    b = ReportBuilder(f"railvib run report: {ctx.name}", _subtitle(ctx))
    events = rf.event_rows(ctx.tables)
    _summary(b, ctx, events)
    _overview(b, ctx, events or [])
    _events(b, ctx, events, max_detail_events)
    _coupling(b, ctx)
    _identification(b, ctx)
    _model(b, ctx)
    _comfort(b, ctx)
    _wide(b, ctx)
    _quality(b, ctx)
    _config(b, ctx)
    _provenance(b, ctx)
    return b.render()


def _subtitle(ctx: RunContext) -> str:
    run = ctx.run
    return f"source {run.source}; {len(run.channels)} channels; {run.t_end_s:.1f} s"


def _summary(b: ReportBuilder, ctx: RunContext, events: list[dict] | None) -> None:
    run = ctx.run
    rows = [
        {"item": "run", "value": ctx.name},
        {"item": "source", "value": run.source},
        {"item": "config", "value": ctx.config_path},
        {"item": "duration (s)", "value": run.t_end_s},
        {"item": "channels", "value": ", ".join(run.channels)},
        {"item": "hunting events", "value": NOT_COMPUTED if events is None else len(events)},
    ]
    if ctx.fit and ctx.fit.get("hunting_frequency_hz") is not None:
        rows.append({"item": "hunting frequency (Hz)", "value": ctx.fit["hunting_frequency_hz"]})
    for track in TRACK_ROLES:
        chs = rf.channels_of(run, track)
        if chs:
            x = chs[0].samples
            scale = 3.6 if track == "speed" else 1e-3
            unit = "km/h" if track == "speed" else "km"
            lo, hi = _finite_range(x)
            if lo is not None:
                rows.append({"item": f"{track} ({unit})", "value": [lo * scale, hi * scale]})
    rows.append({"item": "stages", "value": ", ".join(ctx.stages)})
    b.add_table(rows, "", section=S_SUMMARY, columns=("item", "value"), name="summary")
    for issue in run.issues:
        b.add_text(f"Run issue: {issue}", section=S_SUMMARY)
    for p in _problems(ctx):
        b.add_text(f"Analysis note: {p}", section=S_SUMMARY)


def _finite_range(x) -> tuple[float | None, float | None]:
    import numpy as np

    ok = x[np.isfinite(x)]
    return (float(ok.min()), float(ok.max())) if ok.size else (None, None)


def _problems(ctx: RunContext) -> list[str]:
    out: list[str] = []
    for key in ("problems", "issues", "notes"):
        val = getattr(ctx.analysis, key, None) if ctx.analysis is not None else None
        if isinstance(val, list | tuple):
            out += [str(v) for v in val]
        fval = ctx.fit.get(key) if ctx.fit else None
        if isinstance(fval, list | tuple):
            out += [str(v) for v in fval]
    return out


def _band(ctx: RunContext) -> tuple[float, float]:
    return tuple(ctx.cfg.analysis.band_hz)  # type: ignore[return-value]


def _overview(b: ReportBuilder, ctx: RunContext, events: list[dict]) -> None:
    fig = rf.overview_figure(ctx.run, ctx.wide.envelopes, events, _band(ctx))
    lo, hi = _band(ctx)
    b.add_figure(
        fig,
        "Speed, position and bogie-frame lateral acceleration",
        caption=(
            f"Grey band: min/max of the raw-rate samples per {rf.OVERVIEW_BINS}-bin pixel column; "
            f"line: the analysis lane band-passed {lo:g}-{hi:g} Hz (zero-phase); "
            "shaded: hunting events."
        ),
        section=S_OVERVIEW,
    )


def _events(b: ReportBuilder, ctx: RunContext, events: list[dict] | None, n_detail: int) -> None:
    if events is None:
        b.add_missing("Hunting detection", section=S_EVENTS, why="the analysis stage did not run")
        return
    crit = ctx.cfg.analysis.hunting
    b.add_text(
        f"Criterion {crit.criterion}: band {crit.band_hz[0]:g}-{crit.band_hz[1]:g} Hz, "
        f"threshold {crit.peak_threshold_ms2:g} m/s², {crit.consecutive_peaks} consecutive cycles.",
        section=S_EVENTS,
    )
    b.add_table(
        events,
        f"All {len(events)} hunting event(s)",
        section=S_EVENTS,
        columns=EVENT_COLUMNS,
        empty_text="No hunting event in this run.",
        name="events",
    )
    if not events:
        return
    detail = rf.detail_events(events, n_detail)
    if len(detail) < len(events):
        b.add_text(
            f"Detailed figures for the {len(detail)} strongest of {len(events)} events "
            f"(largest peak); every event is in the table above and shaded in the overview.",
            section=S_EVENTS,
        )
    peaks = rf.table_rows(ctx.tables, "peaks") or []
    for ev in detail:
        spectra = _event_spectra(ctx, ev)
        ev_peaks = [p for p in peaks if p["event"] == ev["event"]]
        fig = rf.event_figure(ctx.run, ctx.wide.envelopes, ev, _band(ctx), spectra, ev_peaks)
        b.add_figure(
            fig,
            f"Event {ev['event']}",
            caption=(
                "Left: the event (shaded) with the raw-rate envelope of the frame; middle: a "
                f"{rf.ZOOM_S:g} s zoom at the frame's largest peak; right: sine-equivalent "
                "amplitude spectra over the event with the ranked peaks of peaks.parquet."
            ),
            section=S_EVENTS,
        )


def _event_spectra(ctx: RunContext, ev: Mapping) -> dict[str, rf.AmplitudeSpectrum]:
    out = {}
    for ch in ctx.run:
        if ch.role in TRACK_ROLES:
            continue
        sp = rf.event_spectrum(
            ctx.analysis,
            ch,
            int(ev["event"]),
            ev["t_start_s"],
            ev["t_end_s"],
            ctx.cfg.analysis.bin_width_hz,
        )
        if sp is not None:
            out[ch.name] = sp
    return out


def transmissibilities(ctx: RunContext) -> list[rf.Transmissibility]:
    """Measured transmissibility of every (car body, equipment) pair, with the fitted model.

    Curves carried in ``fit.json`` (``equipment[i].transmissibility``) win over
    the ones estimated here from the whole run.
    """
    out = []
    hi = max(2 * ctx.cfg.analysis.band_hz[1], 20.0)
    for cb, eq in rf.equipment_pairs(ctx.run):
        entry = rf.fit_entry(ctx.fit, eq.equipment or "", eq.direction or "")
        tr = rf.fit_transmissibility(entry) if entry else None
        if tr is None:
            tr = rf.measured_transmissibility(cb, eq, ctx.cfg.analysis.bin_width_hz * 2, hi)
        if tr is not None:
            out.append(rf.with_model(tr, entry))
    return out


def _coupling(b: ReportBuilder, ctx: RunContext) -> None:
    rows = rf.table_rows(ctx.tables, "coupling")
    trs = transmissibilities(ctx)
    if trs:
        b.add_figure(
            rf.transmissibility_figure(trs, rows or []),
            "Transmissibility: equipment over car body",
            caption=(
                "H1 = S_xy/S_xx with S_xy = conj(X)·Y over the whole run (x: car body at the "
                "mounts, y: equipment); phase negative where the equipment lags. Dashed: the "
                "fitted model (1-DOF base-excited mount from the identified frequency and "
                "damping, unless the fit supplies its own curve). Dots: coupling.parquet (filled: whole run, open: events)."
            ),
            section=S_COUPLING,
        )
    else:
        b.add_missing(
            "Transmissibility", section=S_COUPLING, why="no car body / equipment channel pair"
        )
    if rows is None:
        b.add_missing("Coupling table", section=S_COUPLING, why="the analysis stage did not run")
    else:
        b.add_table(
            rows,
            "Coupling (event 0 = whole run)",
            section=S_COUPLING,
            columns=[c for c in rf_cols("coupling") if c != "run"],
            empty_text="No coupling rows.",
            name="coupling",
        )


def rf_cols(name: str) -> list[str]:
    """Column names of contract table ``name``."""
    from pipeline.tables import SCHEMAS

    return SCHEMAS[name].names


FIT_COLUMNS = (
    "name",
    "direction",
    "suspension_frequency_hz",
    "suspension_frequency_ci95_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nominal_frequency_hz",
    "nrmse",
    "status",
)
MODE_COLUMNS = (
    "name",
    "direction",
    "frequency_hz",
    "frequency_ci95_hz",
    "prior_frequency_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nrmse",
    "status",
)
DESIGN_COLUMNS = (
    "name",
    "direction",
    "type",
    "theory",
    "design_range_hz",
    "suspension_frequency_hz",
    "nominal_frequency_hz",
    "within_design",
    "advice",
)
EVENT_FIT_COLUMNS = (
    "name",
    "direction",
    "event",
    "t_start_s",
    "t_end_s",
    "suspension_frequency_hz",
    "suspension_frequency_ci95_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nrmse",
    "status",
)


def _verdict_class(r: Mapping) -> str:
    w = r.get("within_design")
    return "" if w is None else ("good" if w else "bad")


def _identification(b: ReportBuilder, ctx: RunContext) -> None:
    fit = ctx.fit
    if not fit:
        b.add_missing("Identification (fit.json)", section=S_FIT, why="the fit stage did not run")
        return
    eq = list(fit.get("equipment") or [])
    modes = list(fit.get("carbody_modes") or [])
    b.add_table(
        eq,
        "Equipment suspension (95 % confidence intervals)",
        section=S_FIT,
        columns=FIT_COLUMNS,
        empty_text="No equipment identified.",
        name="fit-equipment",
    )
    b.add_table(
        modes,
        "Car-body flexible modes (95 % confidence intervals)",
        section=S_FIT,
        columns=MODE_COLUMNS,
        empty_text="No car-body mode identified.",
        name="fit-modes",
    )
    b.add_table(
        eq,
        "Design verdicts",
        section=S_FIT,
        columns=DESIGN_COLUMNS,
        caption="Type A-D and design range per the seed's Tables 1-2 as corrected (DESIGN.md errata 5-7).",
        empty_text="No equipment to judge.",
        row_class=_verdict_class,
        name="design",
    )
    per_event = [
        dict(ev, name=e.get("name"), direction=e.get("direction"))
        for e in eq
        for ev in e.get("events") or []
    ]
    if per_event:
        b.add_table(
            per_event,
            "Equipment suspension per hunting event",
            section=S_FIT,
            columns=EVENT_FIT_COLUMNS,
            name="fit-events",
        )
    skipped = list(fit.get("skipped") or [])
    skipped += [dict(s, name=e.get("name")) for e in eq for s in e.get("events_skipped") or []]
    if skipped:
        cols = list(dict.fromkeys(k for r in skipped for k in r))
        b.add_table(skipped, "Not identified", section=S_FIT, columns=cols, name="fit-skipped")
    big = ("equipment", "carbody_modes", "model_vs_measurement", "skipped")
    extras = {k: v for k, v in fit.items() if k not in big}
    if extras:
        b.add_pre(json.dumps(extras, indent=2, default=str), "Other fit results", section=S_FIT)


MODEL_COLUMNS = (
    "channel",
    "direction",
    "role",
    "reference",
    "level_error_db",
    "rms_ratio",
    "phase_error_deg",
)


def _model(b: ReportBuilder, ctx: RunContext) -> None:
    items = rf.model_comparisons(ctx.fit)
    for note in rf.model_skipped(ctx.fit):
        b.add_text(f"Skipped: {note}", section=S_MODEL)
    if not items:
        why = "the fit stage did not run" if not ctx.fit else "no comparison in fit.json"
        b.add_missing("Model vs measurement", section=S_MODEL, why=why)
        return
    b.add_figure(
        rf.model_comparison_figure(items),
        "The identified model driven by the measured bogie frames, against the measurement",
        caption="Solid: measured PSD; dashed: the generalized vehicle model's prediction.",
        section=S_MODEL,
    )
    rows = [dict(it.metrics, channel=it.name, direction=it.direction) for it in items]
    b.add_table(
        rows,
        "Agreement",
        section=S_MODEL,
        columns=MODEL_COLUMNS,
        caption=(
            "level_error_db: coherence-weighted rms of 10 log10(model/measured); rms_ratio: "
            "band rms predicted over measured; phase_error_deg: rms phase difference to the "
            "reference."
        ),
        name="model",
    )


def _comfort(b: ReportBuilder, ctx: RunContext) -> None:
    rows = rf.table_rows(ctx.tables, "comfort")
    if rows is None:
        b.add_missing("Comfort", section=S_COMFORT, why="the analysis stage did not run")
        return
    if rows:
        b.add_figure(
            rf.comfort_figure(rows),
            "Ride comfort over the run",
            caption=(
                f"Sperling Wz per {ctx.cfg.analysis.sperling_window_s:g} s window reported per "
                f"block, EN 12299 N_MV per {ctx.cfg.analysis.comfort_block_s:g} s block "
                "(where the three floor directions are measured)."
            ),
            section=S_COMFORT,
        )
    b.add_table(
        rows,
        "Comfort rows",
        section=S_COMFORT,
        columns=[c for c in rf_cols("comfort") if c != "run"],
        empty_text="No comfort rows (no car-body channel).",
        name="comfort",
    )


def _wide(b: ReportBuilder, ctx: RunContext) -> None:
    if not ctx.wide.spectra:
        b.add_missing("Raw-rate spectra", section=S_WIDE, why="no acceleration channel")
        return
    b.add_figure(
        rf.wide_spectra_figure(ctx.wide.spectra, ctx.run),
        "Welch PSD of each channel at its raw rate",
        caption=(
            f"Whole run, {ctx.cfg.analysis.wide_bin_width_hz:g} Hz bins: electromagnetic lines "
            "(49-50 Hz) and the axle boxes' band above the analysis lane."
        ),
        section=S_WIDE,
    )


def _quality(b: ReportBuilder, ctx: RunContext) -> None:
    rows = rf.table_rows(ctx.tables, "quality") or []
    b.add_table(
        rows,
        "Per-channel data quality",
        section=S_QUALITY,
        columns=[c for c in rf_cols("quality") if c != "run"],
        empty_text="No channel.",
        row_class=lambda r: "bad" if r.get("issues") else "",
        name="quality",
    )


def _config(b: ReportBuilder, ctx: RunContext) -> None:
    dumped = ctx.cfg.model_dump(mode="json")
    b.add_pre(
        json.dumps(dumped, indent=2), f"Resolved config ({ctx.config_path})", section=S_CONFIG
    )


def _provenance(b: ReportBuilder, ctx: RunContext) -> None:
    from pipeline.types import Run

    run = getattr(ctx.analysis, "run", None)
    run = run if isinstance(run, Run) else ctx.run
    for ch in run:
        b.add_list(
            ch.provenance or ["(no steps recorded)"], f"{ch.name} ({ch.role})", section=S_PROV
        )
    versions = [{"package": k, "version": v} for k, v in package_versions().items()]
    b.add_table(versions, "Package versions", section=S_PROV, columns=("package", "version"))
    b.add_text(f"Stages run: {', '.join(ctx.stages) or '-'}.", section=S_PROV)


def write_report_stage(ctx: RunContext) -> RunContext:
    """The ``report`` stage: write ``ctx.out_dir / "report.html"`` atomically."""
    html = build_run_report(ctx)
    write_bytes_atomic(html.encode("utf-8"), ctx.out_dir / "report.html")
    return ctx.with_stage("report")


# --- the campaign report -------------------------------------------------------------------


def campaign_trend_points(out_dir: Path, runs: Sequence[dict]) -> list[dict]:
    """Identified suspension frequencies per (equipment, direction) per run, for the trend figure.

    From :func:`pipeline.campaign.campaign_trend`, the table the campaign layer builds.
    """
    names = [r["name"] for r in runs if r.get("fit.json")]
    rows = campaign_trend(out_dir, names).to_pylist()
    return [_trend_point(row) for row in rows]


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


def _run_summary(r: dict) -> dict:
    ev = r["tables"].get("events")
    cm = r["tables"].get("comfort")
    fit = r.get("fit.json") or {}
    man = r.get("run.json") or {}
    peak = max((e["peak_ms2"] or 0.0 for e in ev.to_pylist()), default=None) if ev else None
    wz = [c["sperling_wz"] for c in cm.to_pylist() if c["sperling_wz"] is not None] if cm else []
    return {
        "run": r["name"],
        "status": man.get("status", "-"),
        "report": Link(f"{r['name']}/report.html", f"{r['name']}/report.html"),
        "events": ev.num_rows if ev is not None else None,
        "max_peak_ms2": peak,
        "hunting_frequency_hz": fit.get("hunting_frequency_hz"),
        "max_sperling_wz": max(wz) if wz else None,
        "stages": ", ".join(man.get("stages", [])),
    }


def build_campaign_report(out_dir: Path, run_names: Sequence[str] | None = None) -> str:
    """The campaign report of the complete run folders under ``out_dir``.

    Parameters
    ----------
    out_dir : pathlib.Path
        The ``process --out`` directory (``DIR/<run>/run.json`` marks a complete run).
    run_names : sequence of str, optional
        Runs in the order to show; other complete runs follow in name order.
    """
    out_dir = Path(out_dir)
    dirs = complete_run_dirs(out_dir)
    order = list(run_names or [])
    dirs.sort(key=lambda d: (order.index(d.name) if d.name in order else len(order), d.name))
    runs = [read_run_dir(d) for d in dirs]
    b = ReportBuilder("railvib campaign report", f"{out_dir.resolve()}; {len(runs)} run(s)")
    sec = "Runs"
    b.add_table(
        [_run_summary(r) for r in runs],
        "Runs",
        section=sec,
        caption="Per-run reports are in each run's folder (relative links).",
        empty_text="No complete run.",
        name="runs",
    )
    _campaign_trend(b, out_dir, runs)
    _campaign_table(b, runs, "events", "Hunting events", EVENT_COLUMNS)
    _campaign_coupling(b, runs)
    _campaign_comfort(b, runs)
    _campaign_design(b, runs)
    _campaign_table(b, runs, "quality", "Data quality", rf_cols("quality"), only_issues=True)
    b.add_table(
        [{"package": k, "version": v} for k, v in package_versions().items()],
        "Package versions",
        section="Provenance",
    )
    return b.render()


def _campaign_trend(b: ReportBuilder, out_dir: Path, runs: Sequence[dict]) -> None:
    sec = "Suspension frequency trend"
    pts = campaign_trend_points(out_dir, runs)
    if [p for p in pts if p.get("frequency_hz") is not None]:
        b.add_figure(
            rf.trend_figure(pts),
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
        columns=(
            "run",
            "series",
            "frequency_hz",
            "ci95_hz",
            "design_range_hz",
            "within_design",
            "status",
        ),
        empty_text="No fit.json in any run.",
        row_class=_verdict_class,
        name="trend",
    )


def _campaign_comfort(b: ReportBuilder, runs: Sequence[dict]) -> None:
    rows = []
    for r in runs:
        tab = r["tables"].get("comfort")
        by: dict[str, list[dict]] = {}
        for row in tab.to_pylist() if tab is not None else []:
            by.setdefault(row["channel"], []).append(row)
        for ch, rr in by.items():
            wz = [x["sperling_wz"] for x in rr if x["sperling_wz"] is not None]
            nmv = [x["nmv"] for x in rr if x["nmv"] is not None]
            rows.append(
                {
                    "run": r["name"],
                    "channel": ch,
                    "blocks": len(rr),
                    "mean_sperling_wz": sum(wz) / len(wz) if wz else None,
                    "max_sperling_wz": max(wz) if wz else None,
                    "max_nmv": max(nmv) if nmv else None,
                }
            )
    b.add_table(
        rows,
        "Comfort per run and channel",
        section="Comfort",
        name="comfort",
        empty_text="No comfort rows.",
    )


def _campaign_coupling(b: ReportBuilder, runs: Sequence[dict]) -> None:
    rows = []
    for r in runs:
        tab = r["tables"].get("coupling")
        for row in tab.to_pylist() if tab is not None else []:
            if row["event"] == 0 and row["label"] == "hunting":
                rows.append(row)
    cols = [c for c in rf_cols("coupling") if c not in ("event", "label")]
    b.add_table(
        rows,
        "Equipment against car body at the hunting frequency (whole run)",
        section="Coupling at hunting",
        columns=cols,
        empty_text="No hunting coupling row.",
        name="coupling",
    )


def _campaign_table(
    b: ReportBuilder,
    runs: Sequence[dict],
    name: str,
    title: str,
    columns: Sequence[str],
    only_issues: bool = False,
) -> None:
    rows = []
    for r in runs:
        tab = r["tables"].get(name)
        for row in tab.to_pylist() if tab is not None else []:
            rows.append(dict(row, run=r["name"]))
    if only_issues:
        rows = [r for r in rows if r.get("issues")]
    cols = ["run", *[c for c in columns if c != "run"]]
    empty = "No channel with an issue." if only_issues else "No rows."
    b.add_table(rows, title, section=title, columns=cols, empty_text=empty, name=name)


def _campaign_design(b: ReportBuilder, runs: Sequence[dict]) -> None:
    rows = []
    for r in runs:
        for e in (r.get("fit.json") or {}).get("equipment") or []:
            rows.append(dict(e, run=r["name"]))
    b.add_table(
        rows,
        "Design verdicts per run",
        section="Design verdicts",
        columns=("run", *DESIGN_COLUMNS),
        empty_text="No identification results.",
        row_class=_verdict_class,
        name="design",
    )


def write_campaign_report(out_dir: Path, run_names: Sequence[str] | None = None) -> Path:
    """Write ``out_dir / "report.html"`` (atomically) from the per-run folders; returns its path."""
    html = build_campaign_report(Path(out_dir), run_names)
    return write_bytes_atomic(html.encode("utf-8"), Path(out_dir) / "report.html")
