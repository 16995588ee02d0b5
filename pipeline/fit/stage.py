"""The identification stage: equipment suspensions, car-body modes, model vs measurement, ``fit.json``.

It also writes ``frame_csd.npz`` (:mod:`pipeline.fit.frame_csd`), the frame
cross-spectral matrix ``railvib tune`` needs.

:func:`fit_run` identifies one run's parameters in two passes, at times three:

1. the equipment suspensions (:mod:`pipeline.fit.equipment`), then the
   car-body modes with the equipment at those suspensions
   (:mod:`pipeline.fit.modes`);
2. when a direction has ``[[vehicle.modes]]`` and bogie-frame inputs, the
   suspensions again (on the identified modes, a mode the first pass could not
   identify at the config's values) with the flexible car body's motion at the mount lines
   (:func:`pipeline.fit.mount_lines.base_motion_corrections`), and the modes with them;
3. only when the second pass identified a mode the first held at the config's value
   (:func:`identified_modes`), the second pass again on it;

then compares the identified model, driven by the measured bogie frames,
with every channel (:mod:`pipeline.fit.validation`). The array-level
methods, estimator and confidence intervals are in :mod:`model.identify`;
the stage's choices (bands, resolutions, shortest event) are in the modules
above. Without an analysis result the hunting frequency is the bogie frames'
PSD peak in the hunting band.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from model.identify import rounded
from model.identify.estimate import SegmentError
from pipeline.analysis.en14363 import psd_peak_frequency
from pipeline.analysis.hunting import HuntingEvent
from pipeline.analysis.stage import AnalysisResult
from pipeline.config import Config
from pipeline.context import RunContext
from pipeline.fit.equipment import MIN_EVENT_S, USABLE_STATUSES, equipment_fits
from pipeline.fit.frame_csd import write_frame_csd
from pipeline.fit.modes import mode_fits
from pipeline.fit.mount_lines import base_motion_corrections
from pipeline.fit.polarity import polarity_issues
from pipeline.fit.validation import model_vs_measurement
from pipeline.params import model_params
from pipeline.tables import FIT_JSON, write_json_atomic
from pipeline.types import Run
from pipeline.wide.quality import add_issues, unreliable_channels


def fit_stage(ctx: RunContext) -> RunContext:
    """Identify the run's parameters, write ``fit.json`` and return the context with ``fit``."""
    fit = fit_run(ctx.run, ctx.cfg, ctx.analysis)
    write_json_atomic(fit, Path(ctx.out_dir) / FIT_JSON)
    if ctx.cfg.vehicle is not None:  # what `railvib tune` drives the identified model with
        write_frame_csd(ctx.run, ctx.cfg, *model_params(ctx.cfg), Path(ctx.out_dir))
    tables = ctx.tables
    issues = polarity_issues(fit)
    if issues and "quality" in tables:  # said where a --no-report user looks, per channel
        tables = {**tables, "quality": add_issues(tables["quality"], issues)}
    return ctx.with_stage("fit", fit=fit, tables=tables)


def fit_run(run: Run, cfg: Config, analysis: AnalysisResult | None = None) -> dict:
    """The ``fit.json`` content of one run (floats rounded to 4 significant digits).

    Parameters
    ----------
    run : Run
        Channels at the analysis rate (SI, NaN gaps).
    cfg : Config
        The parsed config.
    analysis : pipeline.analysis.stage.AnalysisResult, optional
        Its ``events`` and ``hunting_frequency_hz``; without it the hunting
        frequency is the bogie frames' PSD peak in the hunting band.
    """
    events = list(analysis.events) if analysis is not None else []
    hunting_hz, source = _hunting_frequency(run, cfg, analysis)
    out: dict[str, object] = {
        "run": run.name,
        "hunting_frequency_hz": hunting_hz,
        "hunting_frequency_source": source,
        "equipment": [],
        "carbody_modes": [],
        "skipped": [],
        "run_info": {**_run_info(run, events), **(getattr(analysis, "stability", None) or {})},
        "method": _method(cfg),
    }
    if analysis is not None and getattr(analysis, "hunting_margin", None):
        out["hunting_margin"] = dict(analysis.hunting_margin)
    if cfg.vehicle is None:
        out["skipped"] = [{"reason": "no [vehicle] table in the config: nothing identified"}]
        return rounded(out)
    vehicle, equipment = model_params(cfg)
    args = (run, cfg, vehicle, equipment, events, hunting_hz)
    rows, skipped, identified = equipment_fits(*args)
    try:
        modes, mskipped, vehicle_id, eq_id = mode_fits(run, vehicle, equipment, identified)
        held: set[str] | None = None  # the modes the last mount-line form was built on
        for _ in range(2):  # the second pass; a third only as identified_modes says
            if held is not None and not identified_modes(modes) - held:
                break
            corrections = base_motion_corrections(run, cfg, vehicle_id, eq_id, identified)
            if not corrections:  # no direction with modes and bogie frames: sdof stays
                break
            held = identified_modes(modes)
            rows, skipped, identified = equipment_fits(*args, corrections, identified)
            modes, mskipped, vehicle_id, eq_id = mode_fits(
                run, vehicle, equipment, identified, modes
            )
    except SegmentError as exc:  # NaN gaps or a dead channel: no mode fit, said why
        modes, mskipped, vehicle_id = [], [{"reason": f"no car-body mode fit: {exc}"}], vehicle
    clipped = unreliable_channels(run)
    mark_unreliable(rows, clipped)
    mark_unreliable(modes, clipped)
    out["equipment"], out["carbody_modes"] = rows, modes
    out["skipped"] = skipped + mskipped
    out["model_vs_measurement"] = model_vs_measurement(run, cfg, vehicle_id, equipment, identified)
    return rounded(out)


def identified_modes(rows: list[dict]) -> set[str]:
    """Names of the ``carbody_modes`` rows whose estimate the identified vehicle carries.

    A mode fit of another status (``unresolved``: its damping or frequency
    interval too wide) leaves the config's nominal mode in the identified
    vehicle, and with it in the mount-line form's model of the car body's
    motion at the lines. When the second pass identifies a mode the first
    could not (the ``sdof`` suspensions' error was what blurred it), the
    mount-line form was built on the nominal mode: a mode 6 % off in
    frequency near a box at the node puts a smooth error into the lines'
    motion that the fitted node shift takes up, and the suspension damping
    with it (+4 to +7 % on railvib's own simulator, whose node is the
    model's). :func:`fit_run` then builds the form again on the identified
    mode and fits once more (a third pass, only then).
    """
    return {r["name"] for r in rows if r.get("status") in USABLE_STATUSES}


def _method(cfg: Config) -> dict:
    """``fit.json``'s ``method``: how the fits were made, in words."""
    return {
        "band_hz": list(cfg.analysis.band_hz),
        "estimator": "H1 = S_xy/S_xx, S_xy = mean(conj(X) Y); multiple-input H1 for the modes",
        "ci95": "the larger of the Jacobian interval of whitened residuals (per-bin error "
        "covariance, inter-bin correlation of the Hann window, residual variance scaled, Student t) "
        "and a delete-one-block jackknife over time blocks of Welch segments; mode intervals add "
        "the identified equipment's uncertainty, propagated; the model is the H1 the Welch "
        "window expects (resolution bias modelled); unresolvable parameters get null bounds",
        "nrmse": "sqrt(sum coh |H_model - H|^2 / sum coh |H|^2) over the fitted bins",
        "min_event_s": MIN_EVENT_S,
    }


def _hunting_frequency(
    run: Run, cfg: Config, analysis: AnalysisResult | None
) -> tuple[float | None, str]:
    """The run's hunting frequency (Hz, or None) and where it comes from."""
    if analysis is not None:
        f = analysis.hunting_frequency_hz
        return (f, "events") if f is not None else (None, "no hunting events")
    frames = run.select(role="bogie_frame", direction="lateral")
    peaks = [psd_peak_frequency(c.samples, c.rate_hz, cfg.analysis.hunting.band_hz) for c in frames]
    peaks = [p for p in peaks if math.isfinite(p)]
    if not peaks:
        return None, "no bogie_frame lateral channel"
    return float(np.median(peaks)), "spectral_peak (no analysis stage)"


def _run_info(run: Run, events: list[HuntingEvent]) -> dict:
    """``fit.json``'s ``run_info``: date (UTC), duration (s), events, km and mean km/h."""
    start = run.start_utc
    info: dict[str, object] = {
        "date": start.isoformat(timespec="seconds") if start is not None else None,
        "duration_s": run.t_end_s,
        "n_events": len(events),
    }
    pos = run.select(role="position")
    spd = run.select(role="speed")
    if pos:
        x = pos[0].samples[np.isfinite(pos[0].samples)]
        info["position_km_start"] = float(x[0] / 1000) if x.size else None
        info["position_km_end"] = float(x[-1] / 1000) if x.size else None
    if spd:
        v = spd[0].samples[np.isfinite(spd[0].samples)]
        info["mean_speed_kmh"] = float(v.mean() * 3.6) if v.size else None
    return info


def mark_unreliable(rows: list[dict], clipped: Mapping[str, str]) -> None:
    """Mark each fit row that used a clipped channel: ``unreliable`` holds the reasons.

    A suspension row names its ``carbody_channel`` and ``channel``, a car-body
    mode row its ``inputs`` (bogie-frame groups) and ``outputs``; the fit is
    kept, not dropped (``clipped``: :func:`pipeline.wide.quality.unreliable_channels`).
    """
    for row in rows:
        inputs = [c for group in row.get("inputs") or () for c in group]
        used = [
            row.get("carbody_channel"),
            row.get("channel"),
            *inputs,
            *(row.get("outputs") or ()),
        ]
        why = list(dict.fromkeys(clipped[c] for c in used if isinstance(c, str) and c in clipped))
        if why:
            row["unreliable"] = "; ".join(why)
