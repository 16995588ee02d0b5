"""Vehicle parameters shared by the model tests (the contract's example vehicle).

Thin wrappers of :func:`model.seed.example_vehicle` and
:func:`model.seed.example_converter` with the short names the model tests use.
A module of its own (not conftest) so its import name is unique in the suite.
"""

from __future__ import annotations

from model.params import EquipmentParams, ModeParams, VehicleParams
from model.seed import example_converter, example_vehicle


def make_vehicle(modes: tuple[ModeParams, ...] = (), **over: float) -> VehicleParams:
    """The example vehicle with ``modes``; ``over`` replaces any of its values."""
    return example_vehicle(modes=modes, **over)


def make_equipment(
    name: str = "converter",
    mass: float = 3155.0,
    x: float = 12.0,
    f_hz: float | None = None,
    **over,
) -> EquipmentParams:
    """The example converter's mounts under ``mass`` at ``x``, retuned to ``f_hz`` if given."""
    return example_converter(f_hz, name=name, mass_kg=mass, position_m=x, **over)
