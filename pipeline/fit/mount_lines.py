"""The ``"mount_lines"`` model form of each identified suspension: the car body's motion at its two lines.

With the modes and suspensions of a first pass, the identified model gives
the car body's motion at an equipment's two mount lines against the
car-body sensor beside it, weighted by the measured bogie-frame
cross-spectral matrix (:func:`model.identify.base_motion_ratio`), as a
function of the node shift of the model's mode shapes
(:func:`model.identify.suspension.shifted_line_ratios`, fitted with the
suspension, :mod:`model.identify.mounts`); the suspension fits are then
repeated with that form.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from model.identify import csd_matrix, finest_bin_width, frame_input_model
from model.identify.mounts import MountForm, rotation_ratio
from model.identify.suspension import shifted_line_ratios
from model.params import EquipmentParams, VehicleParams
from pipeline.config import Config
from pipeline.fit.equipment import (
    DIRECTIONS,
    USABLE_STATUSES,
    Fits,
    identified_equipment,
    suspension_pairs,
)
from pipeline.fit.frames import MIN_CSD_SEGMENTS, frame_inputs
from pipeline.types import Run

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
    model (modes and equipment of the first pass) gives each mount line's
    car-body motion against the car-body sensor (at its ``position_m``, else
    at the equipment's centre of gravity), weighted by the measured
    bogie-frame cross-spectral matrix (whole run): the ratios of the lines'
    mean and difference to the sensor, functions of the modes' node shift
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
            sensor = eq.position_m if pair.car_body.position_m is None else pair.car_body.position_m
            shifted = shifted_line_ratios(
                model, vehicle, eq, d, setup.input_names, sensor, _interpolated(freqs, s_in)
            )
            arm = (
                0.0
                if pair.equipment.position_m is None
                else pair.equipment.position_m - eq.position_m
            )
            inertia = eq.yaw_inertia if d == "lateral" else eq.pitch_inertia
            out[(name, d)] = MountForm(
                mean_ratio=lambda f, s=shifted: s(f)(0.0)[0],
                diff_ratio=lambda f, s=shifted: s(f)(0.0)[1],
                arm_m=arm,
                rotation_ratio=rotation_ratio(eq.total_mass_kg, inertia, eq.length_m / 2),
                shifted=shifted,
            )
    return out


def _interpolated(freqs: np.ndarray, s_in: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``f -> s_in`` at ``f`` (Hz): the ``(nf, q, q)`` matrix interpolated linearly, real and
    imaginary parts apart."""

    def at(f: np.ndarray) -> np.ndarray:
        s = np.empty((f.size, *s_in.shape[1:]), dtype=complex)
        for a in range(s_in.shape[1]):
            for b in range(s_in.shape[2]):
                s[:, a, b] = np.interp(f, freqs, s_in[:, a, b].real) + 1j * np.interp(
                    f, freqs, s_in[:, a, b].imag
                )
        return s

    return at
