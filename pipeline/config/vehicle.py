"""The vehicle's tables: ``[run]``, ``[vehicle]`` with its ``[[vehicle.modes]]``, ``[[equipment]]``."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, get_args

from msgspec import Meta, field

from model.params import DEFAULT_EXCITATION_HZ, DEFAULT_WHEEL_RADIUS_M
from pipeline.config.base import (
    Damping,
    Frequency,
    Inertia,
    Length,
    Mass,
    MassT,
    ModeOrder,
    MountCount,
    MountStiffness,
    NonNegative,
    Positive,
    Ratio,
    Stiffness,
    Table,
    run_name_problem,
)
from pipeline.config_errors import KeyValueError

Travel = Literal["increasing", "decreasing"]
TRAVELS: tuple[str, ...] = get_args(Travel)
#: the ``[run]`` keys that take one value for every run or a table of values by run name
PER_RUN_KEYS = ("start_km", "km_offset", "mileage_km", "travel_direction")
#: their defaults where a per-run table leaves a run out
_PER_RUN_DEFAULTS = {"start_km": None, "km_offset": 0.0, "mileage_km": None}
_PER_RUN_DEFAULTS["travel_direction"] = "increasing"


def _per_run_problem(key: str, v: object) -> str | None:
    """What a per-run table's value of ``key`` should have been (None when it is fine)."""
    if key == "travel_direction":
        return None if v in TRAVELS else "one of 'increasing', 'decreasing'"
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return "a finite number"
    return "a mileage >= 0 km" if key == "mileage_km" and v < 0 else None


class RunTable(Table, kw_only=True):
    """``[run]``: the run's name and where it is on the line (docs/config.md).

    ``start_km``, ``km_offset``, ``mileage_km`` and ``travel_direction`` take
    one value for every run, or a table of values by run name
    (``start_km = {day1 = 412.0, day2 = 398.5}``); :meth:`for_run` reads either.
    """

    name: str | None = None
    start_km: float | dict[str, Any] | None = None  # position at t = 0 where speed is integrated
    km_offset: float | dict[str, Any] = 0.0  # added to the logger's position, km
    mileage_km: Annotated[float, Meta(ge=0)] | dict[str, Any] | None = None  # vehicle mileage
    travel_direction: Travel | dict[str, Any] = "increasing"  # of a speed-integrated position

    def _check(self) -> None:
        why = None if self.name is None else run_name_problem(self.name)
        if why is not None:
            raise KeyValueError("name", self.name, why.removeprefix("expected "))
        for key in PER_RUN_KEYS:
            value = getattr(self, key)
            for run, v in value.items() if isinstance(value, dict) else ():
                expected = _per_run_problem(key, v)
                if expected is not None:
                    raise KeyValueError(f"{key}.{run}", v, expected)

    def for_run(self, key: str, run: str) -> Any:
        """``[run] key`` for run ``run``: its own value in a per-run table, else the one value.

        A per-run table without ``run`` gives the key's default (None for
        ``start_km`` and ``mileage_km``, 0 for ``km_offset``, ``"increasing"``).
        """
        value = getattr(self, key)
        if isinstance(value, dict):
            value = value.get(run, _PER_RUN_DEFAULTS[key])
        return float(value) if isinstance(value, int | float) else value

    def per_run_names(self) -> set[str]:
        """Every run name a per-run table of ``[run]`` names."""
        return {n for k in PER_RUN_KEYS if isinstance(v := getattr(self, k), dict) for n in v}


class ModeConfig(Table, kw_only=True):
    """A flexible car-body mode with a free-free Euler-Bernoulli shape."""

    name: str
    direction: Literal["lateral", "vertical"]
    order: ModeOrder
    frequency_hz: Frequency
    damping_ratio: Ratio


#: defaults of ``[vehicle] wheel_radius_m`` (the model's one wheel-radius default) and
#: ``contact_half_distance_m`` (standard gauge)
WHEEL_RADIUS_M = DEFAULT_WHEEL_RADIUS_M
CONTACT_HALF_DISTANCE_M = 0.7465


class VehicleConfig(Table, kw_only=True):
    """Vehicle parameters; distances are full distances (see docs/model.md, "Geometry")."""

    carbody_mass_kg: Mass
    carbody_length_m: Length
    carbody_pitch_inertia_kg_m2: Inertia | None = None
    carbody_yaw_inertia_kg_m2: Inertia | None = None
    bogie_centre_distance_m: Length
    wheelbase_m: Length
    bogie_mass_kg: Mass
    bogie_pitch_inertia_kg_m2: Inertia
    wheelset_mass_kg: Mass
    primary_vertical_stiffness_n_per_m: Stiffness
    primary_vertical_damping_ns_per_m: Damping
    secondary_vertical_stiffness_n_per_m: Stiffness
    secondary_vertical_damping_ns_per_m: Damping
    secondary_lateral_stiffness_n_per_m: Stiffness
    secondary_lateral_damping_ns_per_m: Damping
    bogie_mass_t_for_stability: MassT | None = None
    wheel_radius_m: Length = WHEEL_RADIUS_M  # nominal rolling radius r0 (equivalent conicity)
    contact_half_distance_m: Length = CONTACT_HALF_DISTANCE_M  # b0, half the contact spacing
    modes: list[ModeConfig] = field(default_factory=list)

    def _check(self) -> None:
        if self.bogie_centre_distance_m >= self.carbody_length_m:
            raise ValueError(
                f"bogie_centre_distance_m={self.bogie_centre_distance_m} must be less than "
                f"carbody_length_m={self.carbody_length_m}"
            )
        if self.wheelbase_m >= self.bogie_centre_distance_m:
            raise ValueError(
                f"wheelbase_m={self.wheelbase_m} must be less than "
                f"bogie_centre_distance_m={self.bogie_centre_distance_m}"
            )
        names = [m.name for m in self.modes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate mode name {sorted(dup)[0]!r} in [[vehicle.modes]]")

    @property
    def stability_bogie_mass_t(self) -> float:
        """Bogie mass in t for the EN 14363 limit (12 - m_b/5)/2."""
        return self.bogie_mass_t_for_stability or self.bogie_mass_kg / 1000.0


class EquipmentConfig(Table, kw_only=True):
    """One piece of car-body suspended equipment on front and back mount lines."""

    name: str
    mass_kg: Mass
    position_m: NonNegative
    length_m: Length
    pitch_inertia_kg_m2: Inertia | None = None
    yaw_inertia_kg_m2: Inertia | None = None
    mount_count: MountCount
    mount_stiffness_n_per_mm: MountStiffness
    lateral_mount_stiffness_n_per_mm: MountStiffness | None = None
    mount_damping_ratio: Ratio = 0.1
    excitation: Literal["none", "electromagnetic", "rotating", "impact"] = "none"
    excitation_frequency_hz: Frequency | None = None
    design_mode: str | None = None
    max_static_deflection_mm: Positive = 10.0
    mount_stroke_mm: Positive | None = None

    @property
    def vertical_stiffness_n_per_m(self) -> float:
        """Total vertical mount stiffness, N/m."""
        return self.mount_count * self.mount_stiffness_n_per_mm * 1e3

    @property
    def lateral_stiffness_n_per_m(self) -> float:
        """Total lateral mount stiffness, N/m; default the vertical one."""
        per = self.lateral_mount_stiffness_n_per_mm or self.mount_stiffness_n_per_mm
        return self.mount_count * per * 1e3

    @property
    def nominal_frequency_hz(self) -> float:
        """Vertical suspension frequency sqrt(k/m)/(2 pi) from the mounts, Hz."""
        return math.sqrt(self.vertical_stiffness_n_per_m / self.mass_kg) / (2 * math.pi)

    @property
    def excitation_hz(self) -> float | None:
        """Excitation frequency, Hz (the kind's default when not given); None without one."""
        if self.excitation == "none":
            return None
        return self.excitation_frequency_hz or DEFAULT_EXCITATION_HZ[self.excitation]
