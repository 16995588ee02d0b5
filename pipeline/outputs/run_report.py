"""The run report, ``DIR/RUN/report.html``: one self-contained page per run.

It holds: the overview (speed, position, frame lateral acceleration, hunting
shaded), the table of *every* hunting event, the detailed per-event figures
(the seed's Figures 9, 10 and 13) for the :data:`MAX_DETAIL_EVENTS` strongest
events (largest ``peak_ms2``; the others are in the table and shaded in the
overview, which keeps a report of a run with hundreds of events at a few MB),
coupling and transmissibility with the fitted model, model against
measurement, the mount tuning (:mod:`pipeline.tune`'s colour map, without the
robust optimum), comfort, identified parameters with their confidence intervals,
design verdicts, raw-rate spectra, data quality, the resolved config and the
provenance (each channel's processing steps, package versions, stages run).
A section whose stage did not run says "not computed".

Pages are built with :class:`pipeline.outputs.builder.ReportBuilder`, figures
drawn by :mod:`pipeline.outputs.figures` from :mod:`pipeline.outputs.figure_data`.
"""

from __future__ import annotations

import json

import msgspec
import numpy as np

from model.roles import TRACK_ROLES
from pipeline.context import RunContext
from pipeline.outputs import figure_data as fd
from pipeline.outputs import figures
from pipeline.outputs import fit_curves as fc
from pipeline.outputs.builder import NOT_COMPUTED, ReportBuilder
from pipeline.outputs.drawing import OVERVIEW_BINS
from pipeline.outputs.fit_scatter import interval_figure
from pipeline.outputs.report_columns import (
    DESIGN_COLUMNS,
    EVENT_COLUMNS,
    EVENT_FIT_COLUMNS,
    FIT_COLUMNS,
    MODE_COLUMNS,
    MODEL_COLUMNS,
    table_columns,
    verdict_class,
)
from pipeline.outputs.tune_figure import add_tune_section, tune_doc
from pipeline.tables import write_bytes_atomic
from pipeline.versions import package_versions

MAX_DETAIL_EVENTS = 10  # events drawn in detail; every event is in the events table
#: where the design rules (types A-D, design ranges, the errata applied) are written down
DESIGN_RULES = "docs/design-rules.md"

S_SUMMARY = "Summary"
S_OVERVIEW = "Overview"
S_EVENTS = "Hunting events"
S_COUPLING = "Coupling and transmissibility"
S_FIT = "Identified parameters and design"
S_MODEL = "Model vs measurement"
S_TUNE = "Mount tuning"
S_COMFORT = "Comfort"
S_WIDE = "Raw-rate spectra"
S_QUALITY = "Data quality"
S_CONFIG = "Configuration"
S_PROV = "Provenance"

#: the keys of ``fit.json`` shown as tables; the others are shown as JSON
FIT_TABLE_KEYS = ("equipment", "carbody_modes", "model_vs_measurement", "skipped")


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
    events = fd.event_rows(ctx.tables)
    _summary(b, ctx, events)
    _overview(b, ctx, events or [])
    _events(b, ctx, events, max_detail_events)
    _coupling(b, ctx)
    _identification(b, ctx)
    _model(b, ctx)
    _tuning(b, ctx)
    _comfort(b, ctx)
    _wide(b, ctx)
    _quality(b, ctx)
    _config(b, ctx)
    _provenance(b, ctx)
    return b.render()


def write_report_stage(ctx: RunContext) -> RunContext:
    """The ``report`` stage: write ``ctx.out_dir / "report.html"`` atomically."""
    html = build_run_report(ctx)
    write_bytes_atomic(html.encode("utf-8"), ctx.out_dir / "report.html")
    return ctx.with_stage("report")


def _subtitle(ctx: RunContext) -> str:
    run = ctx.run
    return f"source {run.source}; {len(run.channels)} channels; {run.t_end_s:.1f} s"


def _band(ctx: RunContext) -> tuple[float, float]:
    lo, hi = ctx.cfg.analysis.band_hz
    return float(lo), float(hi)


def _finite_range(x: np.ndarray) -> tuple[float, float] | None:
    ok = x[np.isfinite(x)]
    return (float(ok.min()), float(ok.max())) if ok.size else None


def _track_rows(ctx: RunContext) -> list[dict]:
    """Summary rows of the speed (km/h) and position (km) ranges."""
    rows = []
    for track in TRACK_ROLES:
        chs = ctx.run.select(role=track)
        span = _finite_range(chs[0].samples) if chs else None
        if span is not None:
            scale, unit = {"speed": (3.6, "km/h"), "position": (1e-3, "km")}.get(
                track, (1.0, "deg")
            )
            rows.append({"item": f"{track} ({unit})", "value": [span[0] * scale, span[1] * scale]})
    return rows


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
    rows += _track_rows(ctx)
    rows.append({"item": "stages", "value": ", ".join(ctx.stages)})
    b.add_table(rows, "", section=S_SUMMARY, columns=("item", "value"), name="summary")
    for issue in run.issues:
        b.add_text(f"Run issue: {issue}", section=S_SUMMARY)
    for p in ctx.analysis.problems if ctx.analysis is not None else ():
        b.add_text(f"Analysis note: {p}", section=S_SUMMARY)


def _overview(b: ReportBuilder, ctx: RunContext, events: list[dict]) -> None:
    lo, hi = _band(ctx)
    b.add_figure(
        figures.overview_figure(ctx.run, ctx.wide.envelopes, events, (lo, hi)),
        "Speed, position and bogie-frame lateral acceleration",
        caption=(
            f"Grey band: min/max of the raw-rate samples per {OVERVIEW_BINS}-bin pixel column; "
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
    if events:
        _event_details(b, ctx, events, n_detail)


def _event_details(b: ReportBuilder, ctx: RunContext, events: list[dict], n_detail: int) -> None:
    """The detailed figures of the ``n_detail`` strongest events."""
    detail = fd.detail_events(events, n_detail)
    if len(detail) < len(events):
        b.add_text(
            f"Detailed figures for the {len(detail)} strongest of {len(events)} events "
            f"(largest peak); every event is in the table above and shaded in the overview.",
            section=S_EVENTS,
        )
    peaks = fd.table_rows(ctx.tables, "peaks") or []
    for ev in detail:
        spectra = fd.event_spectra(ctx, ev)
        ev_peaks = [p for p in peaks if p["event"] == ev["event"]]
        fig = figures.event_figure(ctx.run, ctx.wide.envelopes, ev, _band(ctx), spectra, ev_peaks)
        b.add_figure(
            fig,
            f"Event {ev['event']}",
            caption=(
                "Left: the event (shaded) with the raw-rate envelope of the frame; middle: a "
                f"{figures.ZOOM_S:g} s zoom at the frame's largest peak; right: sine-equivalent "
                "amplitude spectra over the event with the ranked peaks of peaks.parquet."
            ),
            section=S_EVENTS,
        )


def _coupling(b: ReportBuilder, ctx: RunContext) -> None:
    rows = fd.table_rows(ctx.tables, "coupling")
    trs = fc.transmissibilities(ctx)
    if trs:
        b.add_figure(
            figures.transmissibility_figure(trs, rows or []),
            "Transmissibility: equipment over car body",
            caption=(
                "H1 = S_xy/S_xx with S_xy = conj(X)·Y over the whole run (x: car body at the "
                "mounts, y: equipment); phase negative where the equipment lags. Dashed: the "
                "fitted model (1-DOF base-excited mount from the identified frequency and "
                "damping, unless the fit supplies its own curve). Dots: coupling.parquet "
                "(filled: whole run, open: events)."
            ),
            section=S_COUPLING,
        )
    else:
        b.add_missing(
            "Transmissibility", section=S_COUPLING, why="no car body / equipment channel pair"
        )
    if rows is None:
        b.add_missing("Coupling table", section=S_COUPLING, why="the analysis stage did not run")
        return
    b.add_table(
        rows,
        "Coupling (event 0 = whole run)",
        section=S_COUPLING,
        columns=table_columns("coupling"),
        empty_text="No coupling rows.",
        name="coupling",
    )


def _identification(b: ReportBuilder, ctx: RunContext) -> None:
    fit = ctx.fit
    if not fit:
        b.add_missing("Identification (fit.json)", section=S_FIT, why="the fit stage did not run")
        return
    eq = list(fit.get("equipment") or [])
    _fit_tables(b, eq, list(fit.get("carbody_modes") or []))
    _fit_per_event(b, eq)
    skipped = list(fit.get("skipped") or [])
    skipped += [dict(s, name=e.get("name")) for e in eq for s in e.get("events_skipped") or []]
    if skipped:
        cols = list(dict.fromkeys(k for r in skipped for k in r))
        b.add_table(skipped, "Not identified", section=S_FIT, columns=cols, name="fit-skipped")
    extras = {k: v for k, v in fit.items() if k not in FIT_TABLE_KEYS}
    if extras:
        b.add_pre(json.dumps(extras, indent=2, default=str), "Other fit results", section=S_FIT)


def _fit_tables(b: ReportBuilder, eq: list[dict], modes: list[dict]) -> None:
    """The identified equipment suspensions, car-body modes and design verdicts."""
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
        caption=(
            "Type A-D and design range per the seed's Tables 1-2 as corrected "
            f"({DESIGN_RULES}, errata 5-7)."
        ),
        empty_text="No equipment to judge.",
        row_class=verdict_class,
        name="design",
    )


def _fit_per_event(b: ReportBuilder, eq: list[dict]) -> None:
    """Each equipment's suspension identified per hunting event, when the fit made any."""
    per_event = [
        dict(ev, name=e.get("name"), direction=e.get("direction"))
        for e in eq
        for ev in e.get("events") or []
    ]
    fig = interval_figure(eq)
    if fig is not None:
        b.add_figure(
            fig,
            "Suspension per hunting event and the whole-run interval",
            caption="Points: each event's estimate with its 95 % interval; line and band: the "
            "whole-run estimate and its 95 % interval. Scatter wider than the band points to "
            "model-form error or a suspension that changes during the run.",
            section=S_FIT,
        )
    if per_event:
        b.add_table(
            per_event,
            "Equipment suspension per hunting event",
            section=S_FIT,
            columns=EVENT_FIT_COLUMNS,
            name="fit-events",
        )


def _model(b: ReportBuilder, ctx: RunContext) -> None:
    items = fc.model_comparisons(ctx.fit)
    for note in fc.model_skipped(ctx.fit):
        b.add_text(f"Skipped: {note}", section=S_MODEL)
    if not items:
        why = "the fit stage did not run" if not ctx.fit else "no comparison in fit.json"
        b.add_missing("Model vs measurement", section=S_MODEL, why=why)
        return
    b.add_figure(
        figures.model_comparison_figure(items),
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


def _tuning(b: ReportBuilder, ctx: RunContext) -> None:
    """The mount that would ride best on this run (:mod:`pipeline.tune`, without the robust optimum)."""
    doc, why = None, "the fit stage did not run"
    if ctx.fit and ctx.cfg.vehicle is None:
        why = "no [vehicle] table in the config"
    elif ctx.fit:
        doc, why = tune_doc([ctx.out_dir])
    add_tune_section(b, doc, S_TUNE, why)


def _comfort(b: ReportBuilder, ctx: RunContext) -> None:
    rows = fd.table_rows(ctx.tables, "comfort")
    if rows is None:
        b.add_missing("Comfort", section=S_COMFORT, why="the analysis stage did not run")
        return
    if rows:
        b.add_figure(
            figures.comfort_figure(rows),
            "Ride comfort over the run",
            caption=(
                f"Sperling Wz per {ctx.cfg.analysis.sperling_window_s:g} s window reported per "
                f"block, EN 12299 N_MV and N_VD per {ctx.cfg.analysis.comfort_block_s:g} s "
                "block (where the three floor directions are measured), N_VA where a seat is "
                "measured; the first floor location or seat of each is drawn."
            ),
            section=S_COMFORT,
        )
    for text in comfort_notes(rows):
        b.add_text(text, section=S_COMFORT)
    b.add_table(
        rows,
        "Comfort rows",
        section=S_COMFORT,
        columns=table_columns("comfort"),
        empty_text="No comfort rows (no car-body channel).",
        name="comfort",
    )
    _comfort_cc(b, ctx)


def comfort_notes(rows: list[dict]) -> list[str]:
    """What a reader must know before quoting the comfort values (shocks, band, block length)."""
    out = []
    shocks = sorted({r["channel"] for r in rows if r.get("note") and "shocks" in r["note"]})
    if shocks:
        out.append(
            "Shocks must be assessed apart from the rms values on "
            + ", ".join(shocks)
            + " (crest factor above 9 or MTVV/a_w above 1.5, ISO 2631-1 6.2.1 and 6.3.3): "
            "the rms understates their effect."
        )
    limited = sorted({r["channel"] for r in rows if r.get("band_limited")})
    if limited:
        top = min(r["upper_band_hz"] for r in rows if r.get("band_limited"))
        out.append(
            f"Band-limited: the sample rate of {', '.join(limited)} cuts the comfort band at "
            f"{top:g} Hz; their Sperling, a_w, N_MV, N_VD and N_VA values are lower bounds."
        )
    if any(r.get("short_block") for r in rows):
        out.append(
            "Some evaluation blocks are shorter than EN 12299's 5 min (short_block): their "
            "N_MV, N_VD and N_VA rest on fewer 5 s values than the standard asks for."
        )
    return out


def _comfort_cc(b: ReportBuilder, ctx: RunContext) -> None:
    got = fd.cc_series(ctx.tables, ctx.run)
    if got is not None:
        b.add_figure(
            figures.comfort_cc_figure(*got),
            "EN 12299 continuous comfort Cc",
            caption=(
                "Rms of the weighted floor acceleration over the trailing 5 s, every 1 s "
                "(Wd longitudinal and lateral, Wb vertical); comfort_cc.parquet."
            ),
            section=S_COMFORT,
        )
    b.add_table(
        fd.table_rows(ctx.tables, "carbody_en14363"),
        "EN 14363 car-body accelerations",
        section=S_COMFORT,
        columns=table_columns("carbody_en14363"),
        caption=(
            "ÿ* (lateral) and z̈* (vertical): floor acceleration band-passed 0.4-10 Hz, "
            "rms and 0.15 % / 99.85 % percentiles per block; carbody_en14363.parquet."
        ),
        empty_text="No car-body lateral or vertical channel.",
        name="carbody_en14363",
    )


def _wide(b: ReportBuilder, ctx: RunContext) -> None:
    if not ctx.wide.spectra:
        b.add_missing("Raw-rate spectra", section=S_WIDE, why="no acceleration channel")
        return
    b.add_figure(
        figures.wide_spectra_figure(ctx.wide.spectra, ctx.run),
        "Welch PSD of each channel at its raw rate",
        caption=(
            f"Whole run, {ctx.cfg.analysis.wide_bin_width_hz:g} Hz bins: electromagnetic lines "
            "(49-50 Hz) and the axle boxes' band above the analysis lane."
        ),
        section=S_WIDE,
    )


def _quality(b: ReportBuilder, ctx: RunContext) -> None:
    b.add_table(
        fd.table_rows(ctx.tables, "quality") or [],
        "Per-channel data quality",
        section=S_QUALITY,
        columns=table_columns("quality"),
        empty_text="No channel.",
        row_class=lambda r: "bad" if r.get("issues") else "",
        name="quality",
    )


def _config(b: ReportBuilder, ctx: RunContext) -> None:
    dumped = msgspec.to_builtins(ctx.cfg)
    b.add_pre(
        json.dumps(dumped, indent=2), f"Resolved config ({ctx.config_path})", section=S_CONFIG
    )


def _provenance(b: ReportBuilder, ctx: RunContext) -> None:
    for ch in ctx.run:
        b.add_list(
            ch.provenance or ["(no steps recorded)"], f"{ch.name} ({ch.role})", section=S_PROV
        )
    versions = [{"package": k, "version": v} for k, v in package_versions().items()]
    b.add_table(versions, "Package versions", section=S_PROV, columns=("package", "version"))
    b.add_text(f"Stages run: {', '.join(ctx.stages) or '-'}.", section=S_PROV)
