"""Car-body mode fits, and the flexible car body's motion at the equipment's mount lines.

**Car-body modes**, per ``[[vehicle.modes]]`` entry with bogie-frame and
car-body channels in its direction: the coupled model's response from the
bogie frames (per bogie the mean of its frame channels in that direction,
:mod:`pipeline.fit.frames`) to every car-body channel with a known position
(``at_equipment`` or ``position_m``), with the equipment at their identified
suspensions, fitted jointly; with both bogies measured a two-input H1 (2x2
input matrix per bin); prior, start and bounds from the mode's config entry.
``frequency_hz`` is the bare car body's mode, the ``[[vehicle.modes]]``
parameter, not the coupled peak.

**Base-motion factors**: with the modes and suspensions of a first pass, the
identified model gives the mean car-body motion over an equipment's mount
lines against the car-body sensor at the equipment; the suspension fits are
then repeated with that factor on the model
(:func:`model.identify.base_motion_ratio`).
"""

from __future__ import annotations

import numpy as np

from model.assembly import LinearModel, Point
from model.identify import (
    FitResult,
    base_motion_ratio,
    csd_matrix,
    finest_bin_width,
    frame_input_model,
    identify_mode,
    with_mode,
)
from model.identify.intervals import ci_components
from model.identify.modes import EQUIPMENT_SCALES, with_rotation
from model.identify.mounts import MountForm, rotation_ratio
from model.identify.suspension import mount_line_points
from model.params import EquipmentParams, ModeParams, VehicleParams
from pipeline.config import Config
from pipeline.fit.equipment import (
    DIRECTIONS,
    USABLE_STATUSES,
    BaseMotionFactor,
    Fits,
    identified_equipment,
    suspension_pairs,
)
from pipeline.fit.frames import (
    MIN_CSD_SEGMENTS,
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
    n_eq = sum(1 for e in equipment if not e.rigid)
    if n_eq == 0 or not EQUIPMENT_SCALES or fit.nuisance.size < 2 * n_eq:
        return equipment
    scales = np.exp(fit.nuisance[-2 * n_eq : -n_eq])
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
        "ci_components": ci_components(fit),
    }
    if len(setup.input_names) == 1:
        row["note"] = "one bogie measured: the other bogie's contribution counts as noise"
    return row


#: First-pass suspension statuses refitted with the ``"mount_lines"`` form: the usable ones and
#: those the ``"sdof"`` form could not resolve (its base may be what was wrong; the identified
#: model then holds that equipment at its nominal suspension).
REFIT_STATUSES = (*USABLE_STATUSES, "low_coherence", "unresolved", "band_too_narrow")


def base_motion_corrections(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: Fits,
) -> dict[tuple[str, str], MountForm]:
    """The ``"mount_lines"`` model form per identified (equipment, direction) with bogie-frame inputs.

    Refitted: the first pass's fits of :data:`REFIT_STATUSES`. The identified
    model (modes and equipment of the first pass) gives each
    mount line's car-body motion against the car-body sensor (at its
    ``position_m``, else at the equipment's centre of gravity), weighted by the
    measured bogie-frame cross-spectral matrix (whole run): the ratios of the
    lines' mean and difference to the sensor
    (:class:`model.identify.mounts.MountForm`). Directions without a mode in
    ``vehicle`` or without bogie frames get none (the ``"sdof"`` form stays).
    """
    out: dict[tuple[str, str], MountForm] = {}
    by_name = {e.name: e for e in equipment}
    for d in DIRECTIONS:
        keys = [k for k, f in fits.items() if k[1] == d and f.status in REFIT_STATUSES]
        if not keys or not vehicle.modes_in(d):
            continue
        setup = frame_inputs(run, d, [])
        if isinstance(setup, str):
            continue
        n = setup.inputs[0].size
        bw = max(0.05, finest_bin_width(n, setup.fs, MIN_CSD_SEGMENTS))
        freqs, s_in, _ = csd_matrix(setup.inputs, setup.fs, bw, tuple(cfg.analysis.band_hz))
        model = frame_input_model(vehicle, identified_equipment(equipment, fits, d), d)
        for name, _ in keys:
            eq = by_name[name]
            pair = next(p for p in suspension_pairs(run, name)[0] if p.direction == d)
            sensor = output_point(vehicle, pair.car_body, d)
            lines = mount_line_points(vehicle, eq, d)
            ratio = _ratio_fn(model, freqs, s_in, setup.input_names, sensor)
            arm = (
                0.0
                if pair.equipment.position_m is None
                else pair.equipment.position_m - eq.position_m
            )
            inertia = eq.yaw_inertia if d == "lateral" else eq.pitch_inertia
            out[(name, d)] = MountForm(
                mean_ratio=ratio(lines[0]),
                diff_ratio=ratio(lines[1]),
                arm_m=arm,
                rotation_ratio=rotation_ratio(eq.total_mass_kg, inertia, eq.length_m / 2),
            )
    return out


def _ratio_fn(
    model: LinearModel,
    freqs: np.ndarray,
    s_in: np.ndarray,
    inputs: list[str],
    sensor: str | Point,
):
    """``point -> ratio(f)``: the base-motion ratio of a car-body point to ``sensor`` at any f (Hz).

    ``s_in`` (``(nf, q, q)`` at ``freqs``) is interpolated linearly, real and
    imaginary parts apart, onto the frequencies asked for.
    """

    def for_point(point: Point) -> BaseMotionFactor:
        def ratio(f: np.ndarray) -> np.ndarray:
            s = np.empty((f.size, *s_in.shape[1:]), dtype=complex)
            for a in range(s_in.shape[1]):
                for b in range(s_in.shape[2]):
                    s[:, a, b] = np.interp(f, freqs, s_in[:, a, b].real) + 1j * np.interp(
                        f, freqs, s_in[:, a, b].imag
                    )
            return base_motion_ratio(model, f, s, inputs, sensor, point)

        return ratio

    return for_point
