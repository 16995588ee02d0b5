"""Car-body mode fits.

**Car-body modes**, per ``[[vehicle.modes]]`` entry with bogie-frame and
car-body channels in its direction: the coupled model's response from the
bogie frames (per bogie the mean of its frame channels in that direction,
:mod:`pipeline.fit.frames`) to every car-body channel with a known position
(``at_equipment`` or ``position_m``), with the equipment at their identified
suspensions, fitted jointly; with both bogies measured a two-input H1 (2x2
input matrix per bin); prior, start and bounds from the mode's config entry.
``frequency_hz`` is the bare car body's mode, the ``[[vehicle.modes]]``
parameter, not the coupled peak.

The flexible car body's motion at the equipment's mount lines, for the
second suspension pass, is :mod:`pipeline.fit.mount_lines`'.
"""

from __future__ import annotations

import numpy as np

from model.identify import (
    FitResult,
    identify_mode,
    with_mode,
)
from model.identify.intervals import ci_components
from model.identify.modes import EQUIPMENT_SCALES, n_rotations, with_rotation
from model.params import EquipmentParams, ModeParams, VehicleParams
from pipeline.fit.equipment import (
    USABLE_STATUSES,
    Fits,
    identified_equipment,
)
from pipeline.fit.frames import (
    FrameInputs,
    frame_inputs,
    output_point,
    positioned_car_body,
)
from pipeline.types import Channel, Run


def mode_fits(
    run: Run,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: Fits,
    earlier: list[dict] | None = None,
) -> tuple[list[dict], list[dict], VehicleParams, tuple[EquipmentParams, ...]]:
    """``carbody_modes`` entries, the skipped modes, the vehicle with the identified modes,
    and the equipment with the rotation (yaw, pitch) the mode fits identified.

    Each mode is fitted with the modes identified before it in place
    (``[[vehicle.modes]]`` order) and the equipment at the suspensions of ``fits``;
    ``earlier`` (the rows of a first pass) warm-starts each mode at its result.
    """
    warm = _warm_starts(earlier or [])
    rows, skipped, current = [], [], vehicle
    if not vehicle.modes:
        skipped.append({"mode": None, "reason": "no [[vehicle.modes]] in the config"})
    for mode in vehicle.modes:
        d = mode.direction
        cbs = positioned_car_body(run, vehicle, d)
        if not cbs:
            reason = f"no car_body {d} channel with a position (at_equipment or position_m)"
            skipped.append({"mode": mode.name, "direction": d, "reason": reason})
            continue
        setup = frame_inputs(run, d, cbs)
        if isinstance(setup, str):
            skipped.append({"mode": mode.name, "direction": d, "reason": setup})
            continue
        fit = identify_mode(
            setup.inputs,
            setup.extra,
            setup.fs,
            [output_point(vehicle, c, d) for c in cbs],
            current,
            identified_equipment(equipment, fits, d),
            mode.name,
            setup.input_names,
            equipment_cov={
                k[0]: f.cov_log
                for k, f in fits.items()
                if k[1] == d and f.status in USABLE_STATUSES
            },
            warm=warm.get(mode.name),
            laws={
                k[0]: max(f.mount_law, key=f.mount_law.get)
                for k, f in fits.items()
                if k[1] == d and f.mount_law
            },
        )
        if fit.status in USABLE_STATUSES:
            current = with_mode(current, mode.name, fit.frequency_hz, fit.damping_ratio)
            equipment = _with_identified_rotation(equipment, fit, d)
        rows.append(_mode_row(mode, fit, setup, cbs))
    return rows, skipped, current, equipment


def _with_identified_rotation(
    equipment: tuple[EquipmentParams, ...], fit: FitResult, direction: str
) -> tuple[EquipmentParams, ...]:
    """The equipment with the rotation scales a mode fit identified (its last nuisance parameters)."""
    n_eq = n_rotations(equipment)
    if n_eq == 0 or not EQUIPMENT_SCALES or fit.nuisance.size < n_eq:
        return equipment
    scales = np.exp(fit.nuisance[-n_eq:])
    return tuple(with_rotation(equipment, direction, scales))


def _warm_starts(rows: list[dict]) -> dict[str, tuple[np.ndarray, float]]:
    """``(ln f, ln zeta)`` and bin width of each identified mode of earlier rows, by name."""
    out = {}
    for r in rows:
        if r["status"] in USABLE_STATUSES and r["frequency_hz"] and r["damping_ratio"]:
            theta = np.log([r["frequency_hz"], r["damping_ratio"]])
            out[r["name"]] = (theta, float(r["bin_width_hz"]))
    return out


def _mode_row(mode: ModeParams, fit: FitResult, setup: FrameInputs, cbs: list[Channel]) -> dict:
    """One ``carbody_modes`` entry: the fit, its prior, and the channels it used."""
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
        "inputs": setup.input_channels,
        "outputs": [c.name for c in cbs],
        "chi2_reduced": fit.chi2_reduced,
        "bin_width_hz": fit.bin_width_hz,
        "fit_band_hz": list(fit.band_hz),
        "ci_basis": fit.ci_basis,
        "model_form": fit.model_form,
        "model_form_reason": fit.form_reason or None,
        "ci_components": ci_components(fit),
    }
    if len(setup.input_names) == 1:
        row["note"] = "one bogie measured: the other bogie's contribution counts as noise"
    return row
