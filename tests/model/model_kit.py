"""Vehicle parameters shared by the model tests (the contract's example vehicle).

A module of its own (not conftest) so its import name is unique in the suite.
"""

from __future__ import annotations

from model.params import EquipmentParams, ModeParams, VehicleParams


def make_vehicle(modes: tuple[ModeParams, ...] = (), **over: float) -> VehicleParams:
    base = dict(
        carbody_mass_kg=30000.0,
        carbody_length_m=25.5,
        bogie_centre_distance_m=19.0,
        wheelbase_m=2.7,
        bogie_mass_kg=2600.0,
        bogie_pitch_inertia_kg_m2=1800.0,
        wheelset_mass_kg=1900.0,
        primary_vertical_stiffness_n_per_m=2.4e6,
        primary_vertical_damping_ns_per_m=3.0e4,
        secondary_vertical_stiffness_n_per_m=0.7e6,
        secondary_vertical_damping_ns_per_m=4.0e4,
        secondary_lateral_stiffness_n_per_m=0.36e6,
        secondary_lateral_damping_ns_per_m=4.0e4,
    )
    base.update(over)
    return VehicleParams(modes=modes, **base)


def make_equipment(
    name: str = "converter",
    mass: float = 3155.0,
    x: float = 12.0,
    f_hz: float | None = None,
    **over,
) -> EquipmentParams:
    k = 14 * 412e3
    eq = EquipmentParams(name, mass, x, 3.0, k, k, over.pop("damping_ratio", 0.1), **over)
    return eq.with_frequency(f_hz) if f_hz is not None else eq
