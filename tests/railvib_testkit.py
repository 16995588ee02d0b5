"""Test helpers shared across the suite: configs written to tmp_path (import as railvib_testkit).

The config's vehicle and converter are :func:`model.seed.example_vehicle` and
:func:`model.seed.example_converter` written out with the config's key names
(:func:`config_tables`, :func:`config_toml`), so the TOML the tests read and
the parameter objects the model tests build come from one definition.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from model.params import DEFAULT_WHEEL_RADIUS_M, EquipmentParams, ModeParams, VehicleParams
from model.seed import EXAMPLE_CONVERTER_MOUNT_COUNT, example_converter, example_vehicle

G0 = 9.80665

#: The kit's lateral diamond mode (8.5 Hz, 3 %), the mode of :data:`VEHICLE`.
DIAMOND = ModeParams("diamond", "lateral", 1, 8.5, 0.03)

#: The ``[vehicle]`` keys that are :class:`~model.params.VehicleParams` fields of the same name.
_VEHICLE_KEYS = (
    "carbody_mass_kg",
    "carbody_length_m",
    "bogie_centre_distance_m",
    "wheelbase_m",
    "bogie_mass_kg",
    "bogie_pitch_inertia_kg_m2",
    "wheelset_mass_kg",
    "primary_vertical_stiffness_n_per_m",
    "primary_vertical_damping_ns_per_m",
    "secondary_vertical_stiffness_n_per_m",
    "secondary_vertical_damping_ns_per_m",
    "secondary_lateral_stiffness_n_per_m",
    "secondary_lateral_damping_ns_per_m",
)
_OPTIONAL_VEHICLE_KEYS = ("carbody_pitch_inertia_kg_m2", "carbody_yaw_inertia_kg_m2")
_MODE_KEYS = ("name", "direction", "order", "frequency_hz", "damping_ratio")
#: Optional ``[[equipment]]`` keys as ``(key, EquipmentParams field, config default)``.
_OPTIONAL_EQUIPMENT_KEYS = (
    ("pitch_inertia_kg_m2", "pitch_inertia_kg_m2", None),
    ("yaw_inertia_kg_m2", "yaw_inertia_kg_m2", None),
    ("mount_damping_ratio", "damping_ratio", 0.1),
    ("excitation", "excitation", "none"),
    ("excitation_frequency_hz", "excitation_frequency_hz", None),
    ("design_mode", "design_mode", None),
)


def vehicle_table(vehicle: VehicleParams) -> dict:
    """The config's ``[vehicle]`` table (with its ``modes`` list) of ``vehicle``."""
    if vehicle.wheel_radius_m != DEFAULT_WHEEL_RADIUS_M:
        raise ValueError("wheel_radius_m is a [simulate] key, not a [vehicle] one")
    table = {k: getattr(vehicle, k) for k in _VEHICLE_KEYS}
    table |= {k: getattr(vehicle, k) for k in _OPTIONAL_VEHICLE_KEYS if getattr(vehicle, k)}
    if vehicle.modes:
        table["modes"] = [{k: getattr(m, k) for k in _MODE_KEYS} for m in vehicle.modes]
    return table


def equipment_table(eq: EquipmentParams, mount_count: int = EXAMPLE_CONVERTER_MOUNT_COUNT) -> dict:
    """The config's ``[[equipment]]`` entry of ``eq`` on ``mount_count`` equal mounts.

    Optional keys are written only where ``eq`` differs from the config's default.
    """
    if eq.rigid or eq.inner is not None:
        raise ValueError(f"equipment {eq.name!r}: rigid and two-stage have no config keys")
    per_mount = eq.vertical_stiffness_n_per_m / mount_count / 1e3
    table = {
        "name": eq.name,
        "mass_kg": eq.mass_kg,
        "position_m": eq.position_m,
        "length_m": eq.length_m,
        "mount_count": mount_count,
        "mount_stiffness_n_per_mm": per_mount,
    }
    if eq.lateral_stiffness_n_per_m != eq.vertical_stiffness_n_per_m:
        table["lateral_mount_stiffness_n_per_mm"] = eq.lateral_stiffness_n_per_m / mount_count / 1e3
    for key, attr, default in _OPTIONAL_EQUIPMENT_KEYS:
        if getattr(eq, attr) != default:
            table[key] = getattr(eq, attr)
    return table


def config_tables(
    vehicle: VehicleParams | None = None, equipment: tuple[EquipmentParams, ...] = ()
) -> dict:
    """``{"vehicle": ..., "equipment": [...]}`` as the config's parsed TOML (tables left out when empty)."""
    tables: dict = {}
    if vehicle is not None:
        tables["vehicle"] = vehicle_table(vehicle)
    if equipment:
        tables["equipment"] = [equipment_table(e) for e in equipment]
    return tables


def _toml_table(header: str, table: dict) -> str:
    """``header`` and one ``key = value`` line a scalar of ``table`` (strings quoted)."""
    lines = [header]
    for k, v in table.items():
        lines.append(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"')
    return "\n".join(lines) + "\n"


def config_toml(
    vehicle: VehicleParams | None = None, equipment: tuple[EquipmentParams, ...] = ()
) -> str:
    """:func:`config_tables` as TOML text: ``[vehicle]``, ``[[vehicle.modes]]``, ``[[equipment]]``."""
    parts = []
    tables = config_tables(vehicle, equipment)
    if "vehicle" in tables:
        scalars = {k: v for k, v in tables["vehicle"].items() if k != "modes"}
        parts.append(_toml_table("[vehicle]", scalars))
        parts += [_toml_table("[[vehicle.modes]]", m) for m in tables["vehicle"].get("modes", [])]
    parts += [_toml_table("[[equipment]]", e) for e in tables.get("equipment", [])]
    return "\n" + "\n".join(parts)


#: The suite's config head: the example vehicle with :data:`DIAMOND` and the
#: converter carrying electromagnetic excitation.
VEHICLE = config_toml(
    example_vehicle(modes=(DIAMOND,)), (example_converter(excitation="electromagnetic"),)
)


def channel_toml(name, source, role, unit, **kw) -> str:
    fields = {"name": name, "source": source, "role": role, "unit": unit, **kw}
    return _toml_table("[[channels]]", fields)


def write_config(path: Path, channels: str, extra: str = "") -> Path:
    path.write_text(textwrap.dedent(VEHICLE) + extra + "\n" + channels)
    return path


def process_argv(runs, cfg: Path, out: Path, *flags: str) -> list[str]:
    """``main``'s argv for ``railvib process RUN... --config CFG --out OUT FLAGS...``."""
    runs = [runs] if isinstance(runs, str | Path) else runs
    return ["process", *map(str, runs), "--config", str(cfg), "--out", str(out), *flags]


def one_error_line(capsys) -> str:
    """The captured stderr, asserted to be one ``railvib: error: ...`` line."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("railvib: error: "), err
    return err[0]


def force_unresolved_first_pass(monkeypatch, mode: str = "diamond") -> list[float]:
    """Make ``fit_run``'s first mode pass report every mode ``unresolved`` (the vehicle left at
    the config's modes) and record the frequency of ``mode`` each mount-line form is built on.

    Returns the list the frequencies are appended to, one per
    :func:`pipeline.fit.mount_lines.base_motion_corrections` call.
    """
    import pipeline.fit.stage as stage

    built: list[float] = []
    corrections, modes = stage.base_motion_corrections, stage.mode_fits

    def spy(run, cfg, vehicle, equipment, fits):
        built.append(next(m.frequency_hz for m in vehicle.modes if m.name == mode))
        return corrections(run, cfg, vehicle, equipment, fits)

    def first_pass_unresolved(run, vehicle, equipment, fits, *rest):
        rows, skipped, vehicle_id, eq_id = modes(run, vehicle, equipment, fits, *rest)
        if rest:  # a later pass (it gets the earlier rows): as fitted
            return rows, skipped, vehicle_id, eq_id
        return [{**r, "status": "unresolved"} for r in rows], skipped, vehicle, equipment

    monkeypatch.setattr(stage, "base_motion_corrections", spy)
    monkeypatch.setattr(stage, "mode_fits", first_pass_unresolved)
    return built


def open_bound(x: float | None) -> bool:
    """An interval bound the fit left open: null in ``fit.json``, NaN (not finite) in process."""
    return x is None or not math.isfinite(x)


def covers(ci: list, truth: float) -> bool:
    """Whether the interval ``ci`` holds ``truth`` (an open bound holds every value on its side)."""
    lo, hi = ci
    return (open_bound(lo) or lo <= truth) and (open_bound(hi) or truth <= hi)
