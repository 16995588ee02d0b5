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
    mount_line_point,
    with_mode,
)
from model.params import EquipmentParams, ModeParams, VehicleParams
from pipeline.config import Config
from pipeline.fit.equipment import (
    DIRECTIONS,
    USABLE_STATUSES,
    BaseMotionFactor,
    Fits,
    identified_equipment,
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
) -> tuple[list[dict], list[dict], VehicleParams]:
    """Entries of ``carbody_modes``, the skipped modes, and the vehicle with the identified modes.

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
        )
        if fit.status in USABLE_STATUSES:
            current = with_mode(current, mode.name, fit.frequency_hz, fit.damping_ratio)
        rows.append(_mode_row(mode, fit, setup, cbs))
    return rows, skipped, current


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
    }
    if len(setup.input_names) == 1:
        row["note"] = "one bogie measured: the other bogie's contribution counts as noise"
    return row


def base_motion_corrections(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: Fits,
) -> dict[tuple[str, str], BaseMotionFactor]:
    """Base-motion factors per identified (equipment, direction) with bogie-frame inputs.

    The identified model (modes and equipment of the first pass) gives the mean
    car-body motion over the mount lines against the car body at the equipment,
    weighted by the measured bogie-frame cross-spectral matrix (whole run).
    Directions without a mode in ``vehicle`` or without bogie frames get none.
    """
    out: dict[tuple[str, str], BaseMotionFactor] = {}
    by_name = {e.name: e for e in equipment}
    for d in DIRECTIONS:
        keys = [k for k, f in fits.items() if k[1] == d and f.status in USABLE_STATUSES]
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
            mounts = mount_line_point(vehicle, by_name[name], d)
            out[(name, d)] = _ratio_fn(model, freqs, s_in, setup.input_names, name, mounts)
    return out


def _ratio_fn(
    model: LinearModel,
    freqs: np.ndarray,
    s_in: np.ndarray,
    inputs: list[str],
    name: str,
    mounts: Point,
) -> BaseMotionFactor:
    """The base-motion factor of equipment ``name`` at any frequencies (Hz).

    ``s_in`` (``(nf, q, q)`` at ``freqs``) is interpolated linearly, real and
    imaginary parts apart, onto the frequencies asked for.
    """

    def ratio(f: np.ndarray) -> np.ndarray:
        s = np.empty((f.size, *s_in.shape[1:]), dtype=complex)
        for a in range(s_in.shape[1]):
            for b in range(s_in.shape[2]):
                s[:, a, b] = np.interp(f, freqs, s_in[:, a, b].real) + 1j * np.interp(
                    f, freqs, s_in[:, a, b].imag
                )
        return base_motion_ratio(model, f, s, inputs, f"carbody_at_{name}", mounts)

    return ratio
