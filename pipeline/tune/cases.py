"""Processed runs as tuning cases: the identified model, its intervals and the frame excitation.

A case is one run, one equipment and one direction. The model is the run's
config vehicle (``frame_csd.npz``) with the car-body modes of that direction
and every equipment suspension replaced by ``fit.json``'s identified values
(usable statuses only). The tuned equipment's identified mount is the
*current* mount. What the prediction needs and the run does not identify
(the frame excitation, a mode of the direction, the tuned mount) makes the
case *missing*, with the reason; another equipment without a usable fit
keeps its config mount, said in ``assumed``.

**Scenarios** (the identification's 95 % intervals): the identified model
first, then each corner of the modes' frequency x damping intervals of the
direction (4 for one mode; a null bound is not varied, its corners repeat
the identified value, so that every run has the same scenarios in the same
order to pool, and is said in ``assumed``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from model.params import EquipmentParams, VehicleParams
from pipeline.errors import InputError
from pipeline.fit.equipment import USABLE_STATUSES
from pipeline.fit.frame_csd import FRAME_CSD, read_frame_csd
from pipeline.results.fitdocs import read_json_object
from pipeline.tables import FIT_JSON


@dataclass(frozen=True)
class ProcessedRun:
    """A run folder's ``fit.json`` and ``frame_csd.npz``."""

    folder: Path
    fit: dict
    meta: dict
    vehicle: VehicleParams
    equipment: tuple[EquipmentParams, ...]
    arrays: dict


@dataclass(frozen=True)
class Scenario:
    """One parameter set of the identified model (``label``: which interval corner)."""

    label: str
    vehicle: VehicleParams
    equipment: tuple[EquipmentParams, ...]


@dataclass(frozen=True)
class Case:
    """One run's prediction inputs for one equipment and direction.

    ``current`` is the identified ``(frequency_hz, damping_ratio)`` of the
    tuned mount and ``current_ci`` its 95 % intervals ``((f_lo, f_hi),
    (z_lo, z_hi))`` (None entries: unbounded).
    """

    run: str
    freqs_hz: np.ndarray
    csd: np.ndarray
    inputs: list[str]
    floor: list[dict]
    duration_s: float
    scenarios: list[Scenario]
    current: tuple[float, float]
    current_ci: tuple[tuple, tuple]
    hunting_hz: float | None
    assumed: list[str]


def load_run(folder: str | Path) -> ProcessedRun:
    """Read a processed run folder; :class:`InputError` naming the file when it cannot be used."""
    folder = Path(folder)
    fit_path, csd_path = folder / FIT_JSON, folder / FRAME_CSD
    if not fit_path.is_file():
        raise InputError(f"{folder}: no {FIT_JSON}; not a processed run folder (railvib process)")
    fit = read_json_object(fit_path)
    if not csd_path.is_file():
        why = "; ".join(
            str(r.get("reason")) for r in fit.get("skipped") or [] if isinstance(r, dict)
        )
        if "[vehicle]" in why:
            raise InputError(f"{fit_path}: {why}; nothing to tune (add a [vehicle] and process)")
        raise InputError(
            f"{csd_path}: missing; the run was processed by a railvib without `tune` "
            "(process it again with --force)"
        )
    try:
        meta, vehicle, equipment, arrays = read_frame_csd(csd_path)
    except ValueError as exc:
        raise InputError(str(exc).replace("\n", " ")) from None
    return ProcessedRun(folder, fit, meta, vehicle, equipment, arrays)


def _usable(row: dict | None, fkey: str) -> bool:
    return bool(row) and row.get("status") in USABLE_STATUSES and row.get(fkey) is not None


def _suspension(fit: dict, name: str, d: str) -> dict | None:
    return next(
        (r for r in fit.get("equipment", []) if r.get("name") == name and r.get("direction") == d),
        None,
    )


def _identified_equipment(pr: ProcessedRun, d: str, assumed: list[str]) -> list[EquipmentParams]:
    out = []
    for e in pr.equipment:
        row = _suspension(pr.fit, e.name, d)
        if e.rigid or not _usable(row, "suspension_frequency_hz"):
            assumed.append(f"{e.name} ({d}): config mount (no usable suspension fit)")
            out.append(e)
            continue
        e = e.with_frequency(row["suspension_frequency_hz"], d)
        out.append(replace(e, damping_ratio=row["damping_ratio"]))
    return out


def _mode_rows(pr: ProcessedRun, d: str, missing: list[str]) -> list[tuple]:
    """``(mode, row)`` of the direction's modes; a missing entry for each one not identified."""
    rows = []
    for m in pr.vehicle.modes_in(d):
        row = next(
            (r for r in pr.fit.get("carbody_modes", []) if r.get("name") == m.name),
            None,
        )
        if not _usable(row, "frequency_hz") or row.get("damping_ratio") is None:
            why = row.get("status") if row else "not fitted"
            missing.append(f"car-body mode {m.name!r} ({d}) not identified ({why})")
        else:
            rows.append((m, row))
    return rows


def _bounds(row: dict, key: str, ci_key: str, label: str, assumed: list[str]) -> list[float]:
    lo, hi = (row.get(ci_key) or [None, None])[:2]
    if lo is None or hi is None:
        assumed.append(f"mode {row['name']!r}: {label} interval unbounded, not varied")
        return [row[key], row[key]]  # two entries all the same: runs' corners pair by position
    return [lo, hi]


def scenarios(
    pr: ProcessedRun, eqs: list[EquipmentParams], rows: list[tuple], assumed: list[str]
) -> list[Scenario]:
    """The identified model, then every corner of the modes' intervals (module docstring)."""
    centre = {m.name: (row["frequency_hz"], row["damping_ratio"]) for m, row in rows}
    axes = []
    for _, row in rows:
        fs = _bounds(row, "frequency_hz", "frequency_ci95_hz", "frequency", assumed)
        zs = _bounds(row, "damping_ratio", "damping_ratio_ci95", "damping", assumed)
        axes.append([(f, z) for f in fs for z in zs])
    out = [Scenario("identified", _with_modes(pr.vehicle, centre), tuple(eqs))]
    for combo in itertools.product(*axes):
        vals = {m.name: fz for (m, _), fz in zip(rows, combo, strict=True)}
        label = ", ".join(f"{n} {f:.4g} Hz {z:.3g}" for n, (f, z) in vals.items())
        out.append(Scenario(label, _with_modes(pr.vehicle, vals), tuple(eqs)))
    return out


def _with_modes(vehicle: VehicleParams, vals: dict) -> VehicleParams:
    modes = tuple(
        replace(m, frequency_hz=vals[m.name][0], damping_ratio=vals[m.name][1])
        if m.name in vals
        else m
        for m in vehicle.modes
    )
    return replace(vehicle, modes=modes)


def case(pr: ProcessedRun, name: str, d: str) -> Case | list[str]:
    """The tuning case of equipment ``name`` in direction ``d``, or the list of what is missing."""
    missing: list[str] = []
    entry = pr.meta["directions"].get(d, {"skipped": "not stored"})
    if "skipped" in entry:
        missing.append(f"frame excitation ({d}): {entry['skipped']}")
    row = _suspension(pr.fit, name, d)
    if not _usable(row, "suspension_frequency_hz"):
        why = row.get("status") if row else "no suspension fit"
        missing.append(f"current mount of {name!r} ({d}) not identified ({why})")
    rows = _mode_rows(pr, d, missing)
    if missing:
        return missing
    assumed = [
        f"car_body channel {ch!r} ({d}): no model position, not in the floor rms"
        for ch in entry.get("floor_left_out", [])
    ]
    eqs = _identified_equipment(pr, d, assumed)
    return Case(
        run=pr.fit.get("run") or pr.folder.name,
        freqs_hz=pr.arrays[f"{d}_freqs_hz"],
        csd=pr.arrays[f"{d}_csd"],
        inputs=list(entry["inputs"]),
        floor=list(entry["floor"]),
        duration_s=float(entry["duration_s"]),
        scenarios=scenarios(pr, eqs, rows, assumed),
        current=(row["suspension_frequency_hz"], row["damping_ratio"]),
        current_ci=(
            tuple(row.get("suspension_frequency_ci95_hz") or (None, None)),
            tuple(row.get("damping_ratio_ci95") or (None, None)),
        ),
        hunting_hz=pr.fit.get("hunting_frequency_hz"),
        assumed=[a for a in assumed if not a.startswith(f"{name} (")],
    )
