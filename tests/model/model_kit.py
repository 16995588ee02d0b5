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
    mass: float | None = None,
    x: float | None = None,
    f_hz: float | None = None,
    **over,
) -> EquipmentParams:
    """The example converter named ``name``, with ``mass`` (kg) at ``x`` (m) when given.

    ``f_hz`` retunes its mounts; ``over`` sets any other :func:`model.seed.example_converter`
    argument or :class:`~model.params.EquipmentParams` field.
    """
    if mass is not None:
        over["mass_kg"] = mass
    if x is not None:
        over["position_m"] = x
    return example_converter(f_hz, name=name, **over)
