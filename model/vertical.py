"""The seed's generalized vertical model (Section II, Eq. 1-20, errata 3-4).

Degrees of freedom (10 + 2N + m): car-body bounce, pitch and m vertical modes;
bounce and pitch of two bogies; bounce of four wheelsets; bounce and pitch of
N equipment (plus 2 per two-stage functional mass). Inputs: the track
irregularity under each wheelset, ``track1.z`` ... ``track4.z`` (m, positive
downwards like every ``z``). Wheelset ``j`` meets the rail through the Hertz
contact of Eq. 9, linearised here about the static wheel load (its nonlinear
form, loss of contact included, is used by :mod:`model.simulate`); with
``contact="rigid"`` the wheelsets follow the track exactly (the seed's
"no wheel jump" hypothesis) and are inputs instead of DOFs.

Geometry: bogie centres at ``L/2 -+ bogie_centre_distance/2``, wheelsets at
``+-wheelbase/2`` about their bogie centre, wheelset 1 leading. Output points:
those of :mod:`model.carbody` plus ``bogie1``, ``bogie2`` (frame centres) and
``wheelset1`` ... ``wheelset4``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from .assembly import ForceInput, HertzContact, LinearModel, RigidBody, SpringDamper, assemble
from .carbody import Parts, add_equipment, carbody_beam
from .params import EquipmentParams, VehicleParams

G0 = 9.80665  # standard gravity, m/s^2


def hertz_constant(wheel_radius_m: float) -> float:
    """Hertz contact constant ``G = 3.86 R^-0.115 1e-8`` of Eq. 9, m/N^(2/3)."""
    return 3.86 * wheel_radius_m**-0.115 * 1e-8


def static_wheelset_loads(
    vehicle: VehicleParams, equipment: Sequence[EquipmentParams]
) -> tuple[float, ...]:
    """Static load of each wheelset (both wheels), N, from statics (lever rule).

    The car body with its equipment rests on the two bogies (statically
    determinate); each bogie shares its load and weight equally between its
    wheelsets, which add their own weight.
    """
    masses = [vehicle.carbody_mass_kg] + [e.total_mass_kg for e in equipment]
    xs = [vehicle.carbody_length_m / 2] + [e.position_m for e in equipment]
    total = sum(masses)
    x_g = sum(m * x for m, x in zip(masses, xs, strict=True)) / total
    b1, b2 = vehicle.bogie_x
    r2 = total * G0 * (x_g - b1) / (b2 - b1)
    r1 = total * G0 - r2
    per = [(r + vehicle.bogie_mass_kg * G0) / 2 + vehicle.wheelset_mass_kg * G0 for r in (r1, r2)]
    return (per[0], per[0], per[1], per[1])


def _running_gear(
    vehicle: VehicleParams, cb, contact: str, loads, parts: Parts
) -> list[HertzContact]:
    contacts = []
    xw = vehicle.wheelset_x
    bogies = [
        RigidBody(f"bogie{i + 1}", x, vehicle.bogie_mass_kg, vehicle.bogie_pitch_inertia_kg_m2)
        for i, x in enumerate(vehicle.bogie_x)
    ]
    parts.bodies += bogies
    g_const = hertz_constant(vehicle.wheel_radius_m)
    for i, bogie in enumerate(bogies):
        x = vehicle.bogie_x[i]
        parts.elements.append(
            SpringDamper(
                bogie.point(x),
                cb.point(x),
                vehicle.secondary_vertical_stiffness_n_per_m,
                vehicle.secondary_vertical_damping_ns_per_m,
                "secondary",
            )
        )
        parts.points[f"bogie{i + 1}"] = bogie.point(x)
    for j, x in enumerate(xw, start=1):
        track = RigidBody(f"track{j}", x, 0.0, prescribed=True)
        parts.bodies.append(track)
        if contact == "rigid":
            wheel = track
        else:
            wheel = RigidBody(f"wheelset{j}", x, vehicle.wheelset_mass_kg)
            parts.bodies.append(wheel)
            hc = HertzContact(
                f"contact{j}", wheel.point(x) - track.point(x), loads[j - 1], g_const, f"contact{j}"
            )
            contacts.append(hc)
            parts.elements.append(
                SpringDamper(wheel.point(x), track.point(x), hc.stiffness_n_per_m, 0.0, "hertz")
            )
            parts.forces.append(ForceInput(hc.force_name, wheel.point(x)))
        bogie = bogies[0 if j <= 2 else 1]
        parts.elements.append(
            SpringDamper(
                wheel.point(x),
                bogie.point(x),
                vehicle.primary_vertical_stiffness_n_per_m,
                vehicle.primary_vertical_damping_ns_per_m,
                "primary",
            )
        )
        parts.points[f"wheelset{j}"] = wheel.point(x)
    return contacts


def vertical_model(
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams] = (),
    *,
    contact: Literal["hertz", "rigid"] = "hertz",
) -> LinearModel:
    """Assemble the generalized vertical model.

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle; its ``vertical`` modes are the car body's flexible modes.
    equipment : sequence of EquipmentParams
        Suspended equipment (any number, rigid, elastic or two-stage).
    contact : {"hertz", "rigid"}
        Linearised Hertz contact with wheelset DOFs (default), or wheelsets that
        follow the track exactly.

    Returns
    -------
    LinearModel
        Inputs ``track1.z`` ... ``track4.z`` (m); forces ``<equipment>.force``
        (N, downwards positive) and, with Hertz contact, ``contact1`` ...
        ``contact4`` (N on the wheelset, for the simulator's nonlinear residual).
    """
    if contact not in ("hertz", "rigid"):
        raise ValueError(f"{contact=} must be 'hertz' or 'rigid'")
    cb = carbody_beam(vehicle, "vertical")
    parts = Parts(bodies=[cb])
    parts.points["carbody_centre"] = cb.point(vehicle.carbody_length_m / 2)
    loads = static_wheelset_loads(vehicle, equipment)
    contacts = _running_gear(vehicle, cb, contact, loads, parts)
    for eq in equipment:
        add_equipment(cb, eq, "vertical", parts)
    return assemble(
        parts.bodies,
        parts.elements,
        inertias=parts.inertias,
        forces=parts.forces,
        points=parts.points,
        contacts=contacts,
    )
