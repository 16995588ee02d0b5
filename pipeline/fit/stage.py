"""The identification stage: equipment suspensions, car-body modes, model vs measurement, ``fit.json``.

What is fitted (the array-level methods, estimator and confidence intervals
are in :mod:`model.identify`; the numbers below are this stage's choices):

**Equipment suspension**, per equipment and direction (lateral, vertical)
that has an ``equipment`` channel and a ``car_body`` channel ``at_equipment``
in the same direction: the transmissibility car body -> equipment (H1,
``conj(X) Y``, X the car body) fitted with the two-mount-line model's
base-excited translation over ``[f0/2, 2 f0]`` about the ``|H1|`` peak, in the
``[analysis] band_hz``; resolution refined to the identified damping (at least
15 Welch segments). For the whole run (``event`` 0) and for each hunting event
of at least :data:`MIN_EVENT_S` seconds (at least 7 segments, resolution no
coarser than 0.5 Hz: a shorter event cannot resolve a 10 %-damped 7 Hz
mount). No resonance in the band (``|H1|`` never above 1.3: a rigid or stiff
mount) gives ``status = "above_band"``, a null frequency and, as the first
element of the interval, the 95 % lower bound.

**Car-body modes**, per ``[[vehicle.modes]]`` entry with bogie-frame and
car-body channels in its direction: the coupled model's response from the
bogie frames (per bogie the mean of its frame channels in that direction) to
every car-body channel with a known position (``at_equipment`` or
``position_m``), with the equipment at their identified suspensions, fitted
jointly; with both bogies measured a two-input H1 (2x2 input matrix per bin);
prior, start and bounds from the mode's config entry. ``frequency_hz`` is the
bare car body's mode, the ``[[vehicle.modes]]`` parameter, not the coupled
peak.

**Model vs measurement**, per direction with bogie-frame channels: the
identified model driven by the measured bogie-frame cross-spectral matrix
predicts every car-body and equipment channel's PSD and its cross spectrum
with a reference (bogie 1's frame for the car body; the car body at the
equipment for the equipment, the seed's phase). Metrics per channel
(:func:`model.identify.validation_metrics`): ``level_error_db`` (rms dB error
of the PSD over the band), ``rms_ratio`` (band rms predicted / measured),
``phase_error_deg`` (coherence-weighted rms phase error of the cross spectrum).

**Design verdict**: :func:`model.design.design_equipment` for type, theory and
range; the identified frequency against that range, its drift from the
nominal (mounts) in %, and the seed's advice for the identified frequency.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from model.carbody import carbody_point
from model.design import design_equipment
from model.identify import (
    FitResult,
    base_motion_ratio,
    csd_matrix,
    finest_bin_width,
    frame_input_model,
    frame_responses,
    identify_mode,
    identify_suspension,
    mount_line_point,
    predicted_csd,
    rounded,
    validation_metrics,
    with_mode,
)
from model.params import EquipmentParams, VehicleParams
from pipeline.analysis.hunting import psd_peak_frequency
from pipeline.config import Config
from pipeline.context import RunContext
from pipeline.errors import InputError
from pipeline.params import model_params
from pipeline.tables import FIT_JSON, write_json_atomic
from pipeline.types import Channel, Run

#: Shortest hunting event that gets its own suspension fit, s.
MIN_EVENT_S = 8.0
EVENT_MIN_SEGMENTS = 7
EVENT_MAX_BIN_WIDTH_HZ = 0.5
#: Most points of a curve written to fit.json.
CURVE_POINTS = 400
DIRECTIONS = ("lateral", "vertical")
#: Welch segments of the cross-spectral matrices (model vs measurement, base-motion factor).
MIN_CSD_SEGMENTS = 15


# --------------------------------------------------------------------------- the stage


def fit_stage(ctx: RunContext) -> RunContext:
    """Identify the run's parameters, write ``fit.json`` and return the context with ``fit``."""
    fit = fit_run(ctx.run, ctx.cfg, ctx.analysis)
    write_json_atomic(fit, Path(ctx.out_dir) / FIT_JSON)
    return ctx.with_stage("fit", fit=fit)


def fit_run(run: Run, cfg: Config, analysis: Any = None) -> dict:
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
    events = list(getattr(analysis, "events", ()) or ())
    hunting_hz, source = _hunting_frequency(run, cfg, analysis)
    out: dict[str, Any] = {
        "run": run.name,
        "hunting_frequency_hz": hunting_hz,
        "hunting_frequency_source": source,
        "equipment": [],
        "carbody_modes": [],
        "skipped": [],
        "run_info": _run_info(run, events),
        "method": _method(cfg),
    }
    if cfg.vehicle is None:
        out["skipped"] = [{"reason": "no [vehicle] table in the config: nothing identified"}]
        return rounded(out)
    vehicle, equipment = model_params(cfg)
    args = (run, cfg, vehicle, equipment, events, hunting_hz)
    rows, skipped, identified = _equipment_fits(*args)
    modes, mskipped, vehicle_id = _mode_fits(run, vehicle, equipment, identified)
    corrections = _corrections(run, cfg, vehicle_id, equipment, identified)
    if corrections:  # second pass: the flexible car body's motion at the mount lines
        rows, skipped, identified = _equipment_fits(*args, corrections)
        modes, mskipped, vehicle_id = _mode_fits(run, vehicle, equipment, identified)
    out["equipment"], out["carbody_modes"] = rows, modes
    out["skipped"] = skipped + mskipped
    out["model_vs_measurement"] = _model_vs_measurement(run, cfg, vehicle_id, equipment, identified)
    return rounded(out)


def _method(cfg: Config) -> dict:
    return {
        "band_hz": list(cfg.analysis.band_hz),
        "estimator": "H1 = S_xy/S_xx, S_xy = mean(conj(X) Y); multiple-input H1 for the modes",
        "ci95": "Jacobian of whitened residuals (per-bin error covariance, inter-bin correlation "
        "of the Hann window), residual variance scaled, Student t",
        "nrmse": "sqrt(sum coh |H_model - H|^2 / sum coh |H|^2) over the fitted bins",
        "min_event_s": MIN_EVENT_S,
    }


# --------------------------------------------------------------------------- channels


def aligned(channels: list[Channel]) -> tuple[list[np.ndarray], float, float]:
    """The channels on a common grid: ``(arrays, rate_hz, t0_s)`` over their common span.

    Channels at the first channel's rate are cut to the common span; others are
    linearly interpolated onto its grid.
    """
    if not channels:
        raise InputError("no channels to align")
    fs = channels[0].rate_hz
    t0 = max(c.t0_s for c in channels)
    t1 = min(c.t_end_s for c in channels)
    n = int(math.floor((t1 - t0) * fs + 1e-9)) + 1
    if n < 2:
        names = ", ".join(c.name for c in channels)
        raise InputError(f"channels {names} do not overlap in time")
    times = t0 + np.arange(n) / fs
    out = []
    for c in channels:
        if math.isclose(c.rate_hz, fs):
            i0 = int(round((t0 - c.t0_s) * fs))
            out.append(np.asarray(c.samples[i0 : i0 + n], dtype=float))
        else:
            out.append(np.interp(times, c.times_s, c.samples, left=np.nan, right=np.nan))
    return out, fs, t0


def _slice(arrays: list[np.ndarray], fs: float, t0: float, a: float, b: float) -> list[np.ndarray]:
    i0, i1 = max(0, int(round((a - t0) * fs))), max(0, int(round((b - t0) * fs)) + 1)
    return [x[i0:i1] for x in arrays]


def _hunting_frequency(run: Run, cfg: Config, analysis: Any) -> tuple[float | None, str]:
    if analysis is not None:
        f = getattr(analysis, "hunting_frequency_hz", None)
        return (f, "events") if f is not None else (None, "no hunting events")
    frames = run.select(role="bogie_frame", direction="lateral")
    peaks = [psd_peak_frequency(c.samples, c.rate_hz, cfg.analysis.hunting.band_hz) for c in frames]
    peaks = [p for p in peaks if math.isfinite(p)]
    if not peaks:
        return None, "no bogie_frame lateral channel"
    return float(np.median(peaks)), "spectral_peak (no analysis stage)"


def _run_info(run: Run, events: list) -> dict:
    start = run.start_utc
    info: dict[str, Any] = {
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


# --------------------------------------------------------------------------- equipment


def _pairs(run: Run, name: str) -> tuple[list[tuple[str, Channel, Channel]], list[dict]]:
    """``(direction, car body, equipment)`` channel pairs of an equipment, and what is missing."""
    pairs, skipped = [], []
    eq_channels = [
        c for c in run.select(role="equipment", equipment=name) if c.direction in DIRECTIONS
    ]
    if not eq_channels:
        return [], [{"equipment": name, "reason": "no equipment channel"}]
    for d in DIRECTIONS:
        eqs = [c for c in eq_channels if c.direction == d]
        if not eqs:
            continue
        cbs = run.select(role="car_body", direction=d, at_equipment=name)
        if not cbs:
            skipped.append(
                {
                    "equipment": name,
                    "direction": d,
                    "reason": f"no car_body {d} channel with at_equipment = {name!r}",
                }
            )
            continue
        pairs.append((d, cbs[0], eqs[0]))
    return pairs, skipped


def _equipment_fits(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    events: list,
    hunting_hz: float | None,
    corrections: dict | None = None,
) -> tuple[list[dict], list[dict], dict[tuple[str, str], FitResult]]:
    """Entries of ``fit.json``'s ``equipment``, the skipped ones, and the fits by (name, direction).

    ``corrections[(name, direction)]`` is the base-motion factor of
    :func:`model.identify.base_motion_ratio` (none: a locally rigid car body).
    """
    rows, skipped, fits = [], [], {}
    if not equipment:
        skipped.append({"equipment": None, "reason": "no [[equipment]] in the config"})
    band = tuple(cfg.analysis.band_hz)
    for eq in equipment:
        pairs, why = _pairs(run, eq.name)
        skipped += why
        for d, cb, ch in pairs:
            (x, y), fs, t0 = aligned([cb, ch])
            corr = (corrections or {}).get((eq.name, d))
            fit = identify_suspension(x, y, fs, band, correction=corr)
            fits[(eq.name, d)] = fit
            row = _equipment_row(vehicle, eq, d, fit, hunting_hz)
            row.update(channel=ch.name, carbody_channel=cb.name)
            row["base_motion"] = "mount-line mean (identified model)" if corr else "car-body sensor"
            row["events"], row["events_skipped"] = _event_fits([x, y], fs, t0, band, events, corr)
            row["transmissibility"] = _curve(fit)
            rows.append(row)
    return rows, skipped, fits


def _event_fits(
    arrays: list[np.ndarray], fs: float, t0: float, band: tuple, events: list, corr=None
) -> tuple[list[dict], list[dict]]:
    done, skipped = [], []
    for ev in events:
        if ev.duration_s < MIN_EVENT_S:
            skipped.append({"event": ev.event, "reason": f"shorter than {MIN_EVENT_S:g} s"})
            continue
        x, y = _slice(arrays, fs, t0, ev.t_start_s, ev.t_end_s)
        fit = identify_suspension(
            x,
            y,
            fs,
            band,
            min_segments=EVENT_MIN_SEGMENTS,
            max_bin_width_hz=EVENT_MAX_BIN_WIDTH_HZ,
            correction=corr,
        )
        if fit.status == "too_short":
            skipped.append({"event": ev.event, "reason": "too few gap-free samples"})
            continue
        entry = {"event": ev.event, "t_start_s": ev.t_start_s, "t_end_s": ev.t_end_s}
        entry.update(_suspension_values(fit))
        done.append(entry)
    return done, skipped


def _suspension_values(fit: FitResult) -> dict:
    """The contract's suspension keys; a null frequency with its lower bound when above the band."""
    out = {
        "suspension_frequency_hz": fit.frequency_hz,
        "suspension_frequency_ci95_hz": list(fit.frequency_ci95_hz),
        "damping_ratio": fit.damping_ratio,
        "damping_ratio_ci95": list(fit.damping_ratio_ci95),
        "nrmse": fit.nrmse,
        "status": fit.status,
    }
    if fit.status == "above_band":
        out["suspension_frequency_hz"] = None
        out["suspension_frequency_ci95_hz"] = [fit.frequency_ci95_hz[0], None]
        out["damping_ratio"], out["damping_ratio_ci95"] = None, [None, None]
        out["note"] = (
            f"no suspension resonance below {fit.band_hz[1]:.1f} Hz (rigid or stiff mount); "
            "the interval's first value is a 95 % lower bound"
        )
    return out


def _equipment_row(
    vehicle: VehicleParams,
    eq: EquipmentParams,
    direction: str,
    fit: FitResult,
    hunting_hz: float | None,
) -> dict:
    nominal = eq.nominal_frequency_hz(direction)
    design = design_equipment(vehicle, eq)
    lo, hi = design.design_range_hz
    row = {"name": eq.name, "direction": direction, **_suspension_values(fit)}
    f = row["suspension_frequency_hz"]
    applies = _design_applies(design, direction)
    row.update(
        nominal_frequency_hz=nominal,
        type=design.type,
        theory=design.theory,
        design_range_hz=[lo, hi],
        design_direction=design.direction,
        within_design=_within(fit, lo, hi) if applies else None,
        drift_from_nominal_pct=(100.0 * (f / nominal - 1.0)) if f else None,
        detuning_from_hunting_pct=(100.0 * (f / hunting_hz - 1.0)) if f and hunting_hz else None,
        chi2_reduced=fit.chi2_reduced,
        bin_width_hz=fit.bin_width_hz,
        n_segments=fit.n_segments,
        fit_band_hz=list(fit.band_hz),
        advice=_advice(vehicle, eq, direction, fit, nominal),
    )
    return row


def _design_applies(design, direction: str) -> bool:
    """Whether a design range speaks of ``direction``.

    Isolation (A) and a stiff mount (D) hold in every direction; a damped DVA (B)
    is tuned to its design mode and an undamped DVA (C) to the lateral bogie
    hunting, so their ranges say nothing of another direction.
    """
    return design.type in ("A", "D") or design.direction == direction


def _design_advice(vehicle: VehicleParams, eq: EquipmentParams, direction: str) -> str:
    design = design_equipment(vehicle, eq)
    if not _design_applies(design, direction):
        return (
            f"Type {design.type} ({design.theory}) is designed in the {design.direction} "
            f"direction; no design range applies to the {direction} suspension."
        )
    return design.advice.replace(
        f"the {design.direction} suspension", f"the {direction} suspension"
    )


def _within(fit: FitResult, lo: float, hi: float | None) -> bool | None:
    """Identified frequency inside ``[lo, hi]``; above the band only its lower bound is known."""
    if fit.status in ("failed", "low_coherence", "too_short") or not math.isfinite(
        fit.frequency_hz
    ):
        return None
    if fit.status == "above_band":
        bound = fit.frequency_ci95_hz[0]
        if hi is not None and bound > hi:
            return False
        return True if (hi is None and bound >= lo) else None
    return bool(lo <= fit.frequency_hz and (hi is None or fit.frequency_hz <= hi))


def _advice(
    vehicle: VehicleParams, eq: EquipmentParams, direction: str, fit: FitResult, nominal: float
) -> str:
    if fit.status == "above_band":
        return (
            f"The {direction} mount shows no resonance in the band: a rigid or stiff connection "
            f"(at least {fit.frequency_ci95_hz[0]:.1f} Hz). "
            + _design_advice(vehicle, eq, direction)
        )
    if not math.isfinite(fit.frequency_hz):
        return f"The {direction} suspension could not be identified ({fit.status})."
    f = fit.frequency_hz
    head = (
        f"Identified {direction} suspension {f:.2f} Hz, {100 * (f / nominal - 1):+.1f} % from the "
        f"nominal {nominal:.2f} Hz of the mounts. "
    )
    return head + _design_advice(vehicle, eq.with_frequency(f), direction)


def _curve(fit: FitResult) -> dict:
    """Measured and fitted transmissibility, at most :data:`CURVE_POINTS` points."""
    if fit.freqs_hz.size == 0:
        return {}
    idx = _thin(fit.freqs_hz.size)
    meas, mod = fit.measured[idx, 0], fit.model[idx, 0]
    return {
        "frequency_hz": fit.freqs_hz[idx],
        "measured_ratio": np.abs(meas),
        "measured_phase_deg": np.degrees(np.angle(meas)),
        "model_ratio": np.abs(mod),
        "model_phase_deg": np.degrees(np.angle(mod)),
        "coherence": fit.coherence[idx],
    }


def _thin(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, CURVE_POINTS)).round().astype(int))


# --------------------------------------------------------------------------- car-body modes

_AXIS = {"lateral": "y", "vertical": "z"}
_USABLE = ("ok", "resolution_limited", "damping_at_bound")


def identified_equipment(
    equipment: tuple[EquipmentParams, ...], fits: dict[tuple[str, str], FitResult], direction: str
) -> list[EquipmentParams]:
    """The equipment with the suspensions identified in ``direction`` (nominal where not)."""
    out = []
    for eq in equipment:
        fit = fits.get((eq.name, direction))
        if fit is not None and fit.status in _USABLE:
            eq = replace(
                eq.with_frequency(fit.frequency_hz, direction), damping_ratio=fit.damping_ratio
            )
        out.append(eq)
    return out


def _output_point(vehicle: VehicleParams, ch: Channel, direction: str):
    if ch.at_equipment:
        return f"carbody_at_{ch.at_equipment}"
    if ch.position_m is not None:
        return carbody_point(vehicle, ch.position_m, direction)
    return None


def _frame_setup(run: Run, vehicle: VehicleParams, direction: str, extra: list[Channel]):
    """Aligned bogie-frame inputs (mean per bogie) and ``extra`` channels; or a reason string."""
    frames = run.select(role="bogie_frame", direction=direction)
    bogies = sorted({c.bogie for c in frames if c.bogie in (1, 2)})
    if not bogies:
        return f"no bogie_frame {direction} channel"
    groups = [[c for c in frames if c.bogie == b] for b in bogies]
    flat = [c for g in groups for c in g]
    arrays, fs, _ = aligned(flat + extra)
    inputs, i = [], 0
    for g in groups:
        inputs.append(np.mean(np.vstack(arrays[i : i + len(g)]), axis=0))
        i += len(g)
    return {
        "inputs": inputs,
        "extra": arrays[len(flat) :],
        "fs": fs,
        "input_names": [f"bogie{b}.{_AXIS[direction]}" for b in bogies],
        "input_channels": [[c.name for c in g] for g in groups],
    }


def _mode_fits(
    run: Run,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: dict[tuple[str, str], FitResult],
) -> tuple[list[dict], list[dict], VehicleParams]:
    """Entries of ``carbody_modes``, the skipped modes, and the vehicle with the identified modes."""
    rows, skipped, current = [], [], vehicle
    if not vehicle.modes:
        skipped.append({"mode": None, "reason": "no [[vehicle.modes]] in the config"})
    for mode in vehicle.modes:
        d = mode.direction
        cbs = [c for c in run.select(role="car_body", direction=d) if _output_point(vehicle, c, d)]
        if not cbs:
            reason = f"no car_body {d} channel with a position (at_equipment or position_m)"
            skipped.append({"mode": mode.name, "direction": d, "reason": reason})
            continue
        setup = _frame_setup(run, vehicle, d, cbs)
        if isinstance(setup, str):
            skipped.append({"mode": mode.name, "direction": d, "reason": setup})
            continue
        eqs = identified_equipment(equipment, fits, d)
        points = [_output_point(vehicle, c, d) for c in cbs]
        fit = identify_mode(
            setup["inputs"],
            setup["extra"],
            setup["fs"],
            points,
            current,
            eqs,
            mode.name,
            setup["input_names"],
        )
        if fit.status in _USABLE:
            current = with_mode(current, mode.name, fit.frequency_hz, fit.damping_ratio)
        rows.append(_mode_row(mode, fit, setup, cbs))
    return rows, skipped, current


def _mode_row(mode, fit: FitResult, setup: dict, cbs: list[Channel]) -> dict:
    row = {
        "name": mode.name,
        "direction": mode.direction,
        "frequency_hz": fit.frequency_hz,
        "frequency_ci95_hz": list(fit.frequency_ci95_hz),
        "damping_ratio": fit.damping_ratio,
        "damping_ratio_ci95": list(fit.damping_ratio_ci95),
        "nrmse": fit.nrmse,
        "status": fit.status,
        "prior_frequency_hz": mode.frequency_hz,
        "prior_damping_ratio": mode.damping_ratio,
        "inputs": setup["input_channels"],
        "outputs": [c.name for c in cbs],
        "chi2_reduced": fit.chi2_reduced,
        "bin_width_hz": fit.bin_width_hz,
        "fit_band_hz": list(fit.band_hz),
    }
    if len(setup["input_names"]) == 1:
        row["note"] = "one bogie measured: the other bogie's contribution counts as noise"
    return row


def _corrections(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: dict[tuple[str, str], FitResult],
) -> dict:
    """Base-motion factors per identified (equipment, direction) with bogie-frame inputs.

    The identified model (modes and equipment of the first pass) gives the mean
    car-body motion over the mount lines against the car body at the equipment,
    weighted by the measured bogie-frame cross-spectral matrix (whole run).
    """
    out: dict = {}
    by_name = {e.name: e for e in equipment}
    for d in DIRECTIONS:
        keys = [k for k, f in fits.items() if k[1] == d and f.status in _USABLE]
        if not keys or not vehicle.modes_in(d):
            continue
        setup = _frame_setup(run, vehicle, d, [])
        if isinstance(setup, str):
            continue
        n = setup["inputs"][0].size
        bw = max(0.05, finest_bin_width(n, setup["fs"], MIN_CSD_SEGMENTS))
        freqs, s_in, _ = csd_matrix(setup["inputs"], setup["fs"], bw, tuple(cfg.analysis.band_hz))
        model = frame_input_model(vehicle, identified_equipment(equipment, fits, d), d)
        for name, _ in keys:
            mounts = mount_line_point(vehicle, by_name[name], d)
            out[(name, d)] = _ratio_fn(model, freqs, s_in, setup["input_names"], name, mounts)
    return out


def _ratio_fn(model, freqs, s_in, inputs, name, mounts):
    def ratio(f: np.ndarray) -> np.ndarray:
        s = np.empty((f.size, *s_in.shape[1:]), dtype=complex)
        for a in range(s_in.shape[1]):
            for b in range(s_in.shape[2]):
                s[:, a, b] = np.interp(f, freqs, s_in[:, a, b].real) + 1j * np.interp(
                    f, freqs, s_in[:, a, b].imag
                )
        return base_motion_ratio(model, f, s, inputs, f"carbody_at_{name}", mounts)

    return ratio


# --------------------------------------------------------------------------- model vs measurement


def _model_vs_measurement(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: dict[tuple[str, str], FitResult],
) -> dict:
    """Per direction: the identified model driven by the measured frames against every channel."""
    out: dict[str, Any] = {}
    for d in DIRECTIONS:
        cbs = [c for c in run.select(role="car_body", direction=d) if _output_point(vehicle, c, d)]
        names = {e.name for e in equipment}
        eqs = [c for c in run.select(role="equipment", direction=d) if c.equipment in names]
        if not cbs and not eqs:
            continue
        setup = _frame_setup(run, vehicle, d, cbs + eqs)
        if isinstance(setup, str):
            out[d] = {"skipped": setup}
            continue
        out[d] = _compare(
            setup, cfg, vehicle, identified_equipment(equipment, fits, d), cbs, eqs, d
        )
    return out


def _compare(setup, cfg, vehicle, eq_params, cbs, eqs, d) -> dict:
    q, fs = len(setup["inputs"]), setup["fs"]
    n = setup["inputs"][0].size
    bw = max(0.1, finest_bin_width(n, fs, MIN_CSD_SEGMENTS))
    if bw > EVENT_MAX_BIN_WIDTH_HZ:
        return {"skipped": "record too short for a spectral comparison"}
    freqs, s, nseg = csd_matrix(
        [*setup["inputs"], *setup["extra"]], fs, bw, tuple(cfg.analysis.band_hz)
    )
    channels = cbs + eqs
    points = [_output_point(vehicle, c, d) for c in cbs] + [f"equipment_{c.equipment}" for c in eqs]
    h = frame_responses(
        frame_input_model(vehicle, eq_params, d), freqs, setup["input_names"], points
    )
    s_out, s_io = predicted_csd(h, s[:, :q, :q])
    rows = []
    for j, ch in enumerate(channels):
        ref = _reference(ch, cbs)
        if ref is None:
            meas_x, mod_x, sref, ref_name = (
                s[:, 0, q + j],
                s_io[:, 0, j],
                s[:, 0, 0],
                "+".join(setup["input_channels"][0]),
            )
        else:
            meas_x, mod_x = s[:, q + ref, q + j], s_out[:, ref, j]
            sref, ref_name = s[:, q + ref, q + ref], cbs[ref].name
        psd_m, psd_p = s[:, q + j, q + j].real, s_out[:, j, j].real
        coh = np.abs(meas_x) ** 2 / np.maximum(sref.real * psd_m, 1e-300)
        metrics = validation_metrics(psd_m, psd_p, meas_x, mod_x, coh)
        idx = _thin(freqs.size)
        curves = {
            "frequency_hz": freqs[idx],
            "measured_psd": psd_m[idx],
            "model_psd": psd_p[idx],
            "measured_phase_deg": np.degrees(np.angle(meas_x[idx])),
            "model_phase_deg": np.degrees(np.angle(mod_x[idx])),
            "coherence": coh[idx],
        }
        rows.append(
            {
                "channel": ch.name,
                "role": ch.role,
                "reference": ref_name,
                **metrics,
                "curves": curves,
            }
        )
    return {
        "inputs": setup["input_channels"],
        "bin_width_hz": bw,
        "n_segments": nseg,
        "channels": rows,
    }


def _reference(ch: Channel, cbs: list[Channel]) -> int | None:
    """Index in ``cbs`` of the car body at an equipment channel's equipment (None: bogie 1)."""
    if ch.role != "equipment":
        return None
    for i, c in enumerate(cbs):
        if c.at_equipment == ch.equipment:
            return i
    return None
