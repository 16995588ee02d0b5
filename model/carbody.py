"""Pieces shared by the vertical and lateral models: the car body and its equipment.

Coordinate names: the car body is ``carbody`` with ``carbody.z``/``carbody.theta``
(vertical) or ``carbody.y``/``carbody.psi`` (lateral) and one modal coordinate
``carbody.q_<mode>`` per flexible mode of that direction. Equipment ``E`` is
``E.z``/``E.theta`` (``E.y``/``E.psi``), its two-stage functional mass
``E/inner.*``; its external force input is ``E.force`` (N, along the positive
displacement). Output points of both models: ``carbody_centre``,
``carbody_at_<E>`` (car body at E's centre of gravity), ``equipment_<E>``
(E's centre of gravity; the functional mass for a two-stage mount).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .assembly import FlexibleBeam, ForceInput, Inertia, Point, RigidBody, SpringDamper
from .params import Direction, EquipmentParams, VehicleParams, mount_damping

_AXES = {"vertical": ("z", "theta"), "lateral": ("y", "psi")}


@dataclass
class Parts:
    """Bodies, elements, inertias, forces and points collected by the builders."""

    bodies: list = field(default_factory=list)
    elements: list = field(default_factory=list)
    inertias: list = field(default_factory=list)
    forces: list = field(default_factory=list)
    points: dict = field(default_factory=dict)


def carbody_beam(vehicle: VehicleParams, direction: Direction) -> FlexibleBeam:
    """The car body as a free-free beam with the flexible modes of ``direction``."""
    t, r = _AXES[direction]
    inertia = vehicle.pitch_inertia if direction == "vertical" else vehicle.yaw_inertia
    return FlexibleBeam(
        "carbody",
        vehicle.carbody_length_m,
        vehicle.carbody_mass_kg,
        inertia,
        vehicle.modes_in(direction),
        translation=t,
        rotation=r,
    )


def carbody_point(vehicle: VehicleParams, x_m: float, direction: Direction) -> Point:
    """The car body's displacement at ``x_m`` (m from the front end) in either model."""
    return carbody_beam(vehicle, direction).point(x_m)


def equipment_body(eq: EquipmentParams, direction: Direction) -> RigidBody:
    """Equipment ``eq`` as a rigid body (translation + pitch or yaw) at its centre of gravity."""
    t, r = _AXES[direction]
    inertia = eq.pitch_inertia if direction == "vertical" else eq.yaw_inertia
    return RigidBody(eq.name, eq.position_m, eq.mass_kg, inertia, translation=t, rotation=r)


def equipment_point(eq: EquipmentParams, x_m: float, direction: Direction) -> Point:
    """A point at ``x_m`` on the equipment (on the functional mass for a two-stage mount)."""
    if eq.inner is not None:
        return _inner_body(eq, direction).point(x_m)
    return equipment_body(eq, direction).point(x_m)


def _inner_body(eq: EquipmentParams, direction: Direction) -> RigidBody:
    t, r = _AXES[direction]
    inner = eq.inner
    inertia = inner.pitch_inertia if direction == "vertical" else inner.yaw_inertia
    return RigidBody(
        f"{eq.name}/inner", eq.position_m, inner.mass_kg, inertia, translation=t, rotation=r
    )


def _rigid_equipment(cb: FlexibleBeam, eq: EquipmentParams, parts: Parts) -> None:
    """A rigidly fastened equipment: its mass follows the car body at its two mounts."""
    xf, xb = eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2
    pf, pb = cb.point(xf), cb.point(xb)
    centre = (pf + pb) * 0.5
    rotation = (pb - pf) * (1.0 / eq.length_m)
    parts.inertias += [Inertia(centre, eq.total_mass_kg), Inertia(rotation, eq.pitch_inertia)]
    parts.forces.append(ForceInput(f"{eq.name}.force", centre))
    parts.points[f"equipment_{eq.name}"] = centre


def add_equipment(
    cb: FlexibleBeam, eq: EquipmentParams, direction: Direction, parts: Parts
) -> None:
    """Add ``eq`` on two mount lines at ``+-length/2`` (half the mount stiffness on each).

    A two-stage mount adds the functional mass on the frame in the same way;
    a rigid one adds the mass to the car body (see :func:`_rigid_equipment`).
    """
    parts.points[f"carbody_at_{eq.name}"] = cb.point(eq.position_m)
    if eq.rigid:
        _rigid_equipment(cb, eq, parts)
        return
    body = equipment_body(eq, direction)
    parts.bodies.append(body)
    k, c = eq.stiffness(direction), eq.damping(direction)
    for x in (eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2):
        parts.elements.append(
            SpringDamper(cb.point(x), body.point(x), k / 2, c / 2, f"{eq.name}.mount")
        )
    top = body
    if eq.inner is not None:
        top = _inner_body(eq, direction)
        parts.bodies.append(top)
        ki = (
            eq.inner.vertical_stiffness_n_per_m
            if direction == "vertical"
            else eq.inner.lateral_stiffness_n_per_m
        )
        ci = mount_damping(eq.inner.damping_ratio, ki, eq.inner.mass_kg)
        for x in (eq.position_m - eq.inner.length_m / 2, eq.position_m + eq.inner.length_m / 2):
            parts.elements.append(
                SpringDamper(body.point(x), top.point(x), ki / 2, ci / 2, f"{eq.name}.inner")
            )
        parts.points[f"equipment_{eq.name}_frame"] = body.point(eq.position_m)
    parts.forces.append(ForceInput(f"{eq.name}.force", top.point(eq.position_m)))
    parts.points[f"equipment_{eq.name}"] = top.point(eq.position_m)
