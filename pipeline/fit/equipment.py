"""Equipment suspension fits, per run and per hunting event, and their design verdicts.

**Equipment suspension**, per equipment and direction (lateral, vertical)
with an equipment channel and its car-body partner
(:func:`pipeline.analysis.coupling.equipment_pairs`, the project's pairing
rule: the ``car_body`` channel ``at_equipment`` in the same direction, the
first by name): the transmissibility car body -> equipment (H1,
``conj(X) Y``, X the car body) fitted with the two-mount-line model's
base-excited translation over ``[f0/2, 2 f0]`` about the ``|H1|`` peak, in the
``[analysis] band_hz``; resolution refined to the identified damping (at least
15 Welch segments). For the whole run (``event`` 0) and for each hunting event
of at least :data:`MIN_EVENT_S` seconds (at least 7 segments, resolution no
coarser than 0.5 Hz: a shorter event cannot resolve a 10 %-damped 7 Hz
mount). No resonance in the band (``|H1|`` never above 1.3: a rigid or stiff
mount) gives ``status = "above_band"``, a null frequency and, as the first
element of the interval, the 95 % lower bound.

**Design verdict**: :func:`model.design.design_equipment` for type, theory and
range; the identified frequency against that range, its drift from the
nominal (mounts) in %, and the seed's advice for the identified frequency.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from model.design import EquipmentDesign, design_equipment
from model.identify import FitResult, identify_suspension
from model.identify.estimate import SegmentError
from model.identify.intervals import ci_components
from model.identify.mounts import MOUNT_LAWS, MountForm
from model.params import EquipmentParams, VehicleParams
from pipeline.analysis.coupling import EquipmentPair, equipment_pairs
from pipeline.analysis.hunting import HuntingEvent
from pipeline.config import Config
from pipeline.fit.alignment import aligned, time_slice
from pipeline.fit.curves import transmissibility_curve
from pipeline.fit.polarity import PolarityCheck, polarity_check
from pipeline.types import Run

#: Directions with a suspension fit (and a car-body mode model).
DIRECTIONS = ("lateral", "vertical")
#: Shortest hunting event that gets its own suspension fit, s.
MIN_EVENT_S = 8.0
#: Welch segments an event's suspension fit must average.
EVENT_MIN_SEGMENTS = 7
#: Coarsest resolution of an event's suspension fit (and of the model comparison), Hz.
EVENT_MAX_BIN_WIDTH_HZ = 0.5
#: Fit statuses whose frequency and damping the later fits build on.
USABLE_STATUSES = ("ok", "resolution_limited", "damping_at_bound")

#: Fits by (equipment name, direction).
Fits = dict[tuple[str, str], FitResult]


def suspension_pairs(run: Run, name: str) -> tuple[list[EquipmentPair], list[dict]]:
    """The channel pairs equipment ``name`` is fitted on, and ``fit.json``'s skipped entries.

    The first pair (by equipment-channel name) per direction of :data:`DIRECTIONS`,
    lateral first.
    """
    pairs, unpaired = equipment_pairs(run)
    mine = [p for p in pairs if p.equipment.equipment == name and p.direction in DIRECTIONS]
    alone = [c for c in unpaired if c.equipment == name and c.direction in DIRECTIONS]
    if not mine and not alone:
        return [], [{"equipment": name, "reason": "no equipment channel"}]
    chosen, skipped = [], []
    for d in DIRECTIONS:
        first = next((p for p in mine if p.direction == d), None)
        if first is not None:
            chosen.append(first)
        elif any(c.direction == d for c in alone):
            reason = f"no car_body {d} channel with at_equipment = {name!r}"
            skipped.append({"equipment": name, "direction": d, "reason": reason})
    return chosen, skipped


def equipment_fits(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    events: list[HuntingEvent],
    hunting_hz: float | None,
    corrections: dict[tuple[str, str], MountForm] | None = None,
    earlier: Fits | None = None,
) -> tuple[list[dict], list[dict], Fits]:
    """Entries of ``fit.json``'s ``equipment``, the skipped ones, and the fits by (name, direction).

    Parameters
    ----------
    run : Run
        Channels at the analysis rate (SI, NaN gaps).
    cfg : Config
        The parsed config (``[analysis] band_hz``).
    vehicle, equipment
        The config's model parameters (:func:`pipeline.params.model_params`).
    events : list of HuntingEvent
        The run's hunting events (one fit each when long enough).
    hunting_hz : float or None
        The run's hunting frequency, Hz (for the detuning).
    corrections : dict, optional
        ``corrections[(name, direction)]`` is the ``"mount_lines"`` model form
        (:class:`model.identify.mounts.MountForm`; none: ``"sdof"``, the car-body
        sensor's motion as the base).
    earlier : Fits, optional
        The fits of a first pass: each whole-run fit starts at its result.
    """
    rows, skipped, fits = [], [], {}
    if not equipment:
        skipped.append({"equipment": None, "reason": "no [[equipment]] in the config"})
    band = tuple(cfg.analysis.band_hz)
    for eq in equipment:
        pairs, why = suspension_pairs(run, eq.name)
        skipped += why
        for pair in pairs:
            d, cb, ch = pair.direction, pair.car_body, pair.equipment
            frames = run.select(role="bogie_frame", direction=d)
            (x, y, *refs), fs, t0 = aligned([cb, ch, *frames])
            form = (corrections or {}).get((eq.name, d)) or MountForm()
            first = (earlier or {}).get((eq.name, d))
            warm = None
            if first is not None and first.status in USABLE_STATUSES:
                warm = (np.log([first.frequency_hz, first.damping_ratio]), first.bin_width_hz)
            try:
                fit = identify_suspension(
                    x, y, fs, band, references=refs, warm=warm, form=form, laws=MOUNT_LAWS
                )
            except SegmentError as exc:  # gaps or a dead channel: skipped, with the reason
                reason = f"{cb.name!r} with {ch.name!r}: {exc} (NaN gaps or a dead channel)"
                skipped.append({"equipment": eq.name, "direction": d, "reason": reason})
                continue
            polarity = _polarity(x, y, fs, cfg, eq, d, fit)
            if polarity.suspect:  # not usable by the later fits, nor reported as identified
                fit = replace(fit, status="polarity_suspect")
            fits[(eq.name, d)] = fit
            row = _equipment_row(vehicle, eq, d, fit, hunting_hz)
            row.update(channel=ch.name, carbody_channel=cb.name)
            row["base_motion"] = (
                "mount-line motion (identified model)" if form.name != "sdof" else "car-body sensor"
            )
            row["node_shift_m"] = (
                float(fit.nuisance[0])
                if fit.model_form == "mount_lines_shifted" and fit.nuisance.size
                else None
            )
            row["events"], row["events_skipped"] = _event_fits(
                [x, y, *refs], fs, t0, band, events, form
            )
            row["estimator"] = _estimator(frames)
            row["transmissibility"] = transmissibility_curve(fit)
            if polarity.suspect:
                _mark_polarity_suspect(row, polarity.as_json(cb.name, ch.name))
            rows.append(row)
    return rows, skipped, fits


def _polarity(
    x: np.ndarray,
    y: np.ndarray,
    fs: float,
    cfg: Config,
    eq: EquipmentParams,
    direction: str,
    fit: FitResult,
) -> PolarityCheck:
    """The pair's polarity check, below the lower of the nominal and fitted suspension."""
    f_s = eq.nominal_frequency_hz(direction)
    if fit.status in USABLE_STATUSES and math.isfinite(fit.frequency_hz):
        f_s = min(f_s, fit.frequency_hz)
    band_lo = cfg.analysis.band_hz[0]
    return polarity_check(x, y, fs, band_lo, f_s, cfg.analysis.bin_width_hz)


def _mark_polarity_suspect(row: dict, evidence: dict) -> None:
    """Null a polarity-suspect row's identified values and say why (in place, a new row)."""
    cb, ch = evidence["channels"]
    row.update(
        suspension_frequency_hz=None,
        suspension_frequency_ci95_hz=[None, None],
        damping_ratio=None,
        damping_ratio_ci95=[None, None],
        within_design=None,
        drift_from_nominal_pct=None,
        detuning_from_hunting_pct=None,
        polarity=evidence,
        advice=(
            f"The {row['direction']} transmissibility '{cb}' -> '{ch}' is inverted below the "
            f"suspension (phase {evidence['phase_deg']:.0f} deg): one of the two sensors is mounted "
            "the other way round. Check it and set invert = true on that channel; the "
            "suspension is not reported until then."
        ),
    )
    # the measured curve stays (it shows the inverted phase); the meaningless fit does not
    curve = row.get("transmissibility") or {}
    row["transmissibility"] = {k: v for k, v in curve.items() if not k.startswith("model_")}
    row["events_skipped"] = row["events_skipped"] + [
        {"event": e["event"], "reason": "polarity suspect"} for e in row["events"]
    ]
    row["events"] = []


def _event_fits(
    arrays: list[np.ndarray],
    fs: float,
    t0: float,
    band: tuple[float, float],
    events: list[HuntingEvent],
    form: MountForm | None = None,
) -> tuple[list[dict], list[dict]]:
    """Suspension fits of aligned ``[car body, equipment]`` per event, and the skipped events."""
    done, skipped = [], []
    for ev in events:
        if ev.duration_s < MIN_EVENT_S:
            skipped.append({"event": ev.event, "reason": f"shorter than {MIN_EVENT_S:g} s"})
            continue
        x, y, *refs = time_slice(arrays, fs, t0, ev.t_start_s, ev.t_end_s)
        try:
            fit = identify_suspension(
                x,
                y,
                fs,
                band,
                min_segments=EVENT_MIN_SEGMENTS,
                max_bin_width_hz=EVENT_MAX_BIN_WIDTH_HZ,
                references=refs,
                form=form,
                laws=MOUNT_LAWS,
            )
        except SegmentError as exc:
            skipped.append({"event": ev.event, "reason": f"{exc} (NaN gaps)"})
            continue
        if fit.status == "too_short":
            skipped.append({"event": ev.event, "reason": "too few gap-free samples"})
            continue
        entry = {"event": ev.event, "t_start_s": ev.t_start_s, "t_end_s": ev.t_end_s}
        entry.update(_suspension_values(fit))
        done.append(entry)
    return done, skipped


def _estimator(frames: list) -> str:
    """``fit.json``'s ``estimator`` of a suspension fit."""
    if not frames:
        return "H1 (car body -> equipment)"
    names = ", ".join(c.name for c in frames)
    return f"reference (bogie frames {names}): a^H S_rr^-1 S_ry / a^H S_rr^-1 a, a = S_rx"


def _suspension_values(fit: FitResult) -> dict:
    """The contract's suspension keys; a null frequency with its lower bound when above the band."""
    out = {
        "suspension_frequency_hz": fit.frequency_hz,
        "suspension_frequency_ci95_hz": list(fit.frequency_ci95_hz),
        "damping_ratio": fit.damping_ratio,
        "damping_ratio_ci95": list(fit.damping_ratio_ci95),
        "nrmse": fit.nrmse,
        "status": fit.status,
        "ci_basis": fit.ci_basis,
        "model_form": fit.model_form,
        "mount_law": dict(fit.mount_law),
        "model_forms": dict(fit.form_weights),
        "ci_components": ci_components(fit),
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


def identified_equipment(
    equipment: tuple[EquipmentParams, ...], fits: Fits, direction: str
) -> list[EquipmentParams]:
    """The equipment with the suspensions identified in ``direction`` (nominal where not)."""
    out = []
    for eq in equipment:
        fit = fits.get((eq.name, direction))
        if fit is not None and fit.status in USABLE_STATUSES:
            eq = replace(
                eq.with_frequency(fit.frequency_hz, direction), damping_ratio=fit.damping_ratio
            )
        out.append(eq)
    return out


# --------------------------------------------------------------------------- design verdict


def _equipment_row(
    vehicle: VehicleParams,
    eq: EquipmentParams,
    direction: str,
    fit: FitResult,
    hunting_hz: float | None,
) -> dict:
    """The suspension values with the design verdict, drift (%), detuning (%) and advice."""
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


def _design_applies(design: EquipmentDesign, direction: str) -> bool:
    """Whether a design range speaks of ``direction``.

    Isolation (A) and a stiff mount (D) hold in every direction; a damped DVA (B)
    is tuned to its design mode and an undamped DVA (C) to the lateral bogie
    hunting, so their ranges say nothing of another direction.
    """
    return design.type in ("A", "D") or design.direction == direction


def _design_advice(vehicle: VehicleParams, eq: EquipmentParams, direction: str) -> str:
    """The design's advice, worded for the ``direction`` suspension."""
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
    """Advice on the identified suspension (Hz), its drift from ``nominal`` (Hz) and its design."""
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
