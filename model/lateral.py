"""The lateral model of the contract: car body lateral, yaw and lateral modes.

Degrees of freedom: car-body lateral ``carbody.y``, yaw ``carbody.psi`` and one
modal coordinate per lateral mode (the diamond mode, a free-free shape of its
``order``); lateral and yaw of each equipment on two mount lines at
``+-length/2`` (half the total lateral mount stiffness and damping on each).
The bogie frames are prescribed inputs ``bogie1.y`` and ``bogie2.y`` (m) acting
through the secondary lateral suspension at the bogie centres
``x = L/2 -+ bogie_centre_distance/2``. A point at ``x`` on the car body moves
``y + (x - L/2) psi + sum Y_i(x) q_i``.
"""

from __future__ import annotations

from collections.abc import Sequence

from .assembly import LinearModel, RigidBody, SpringDamper, assemble
from .carbody import Parts, add_equipment, carbody_beam
from .params import EquipmentParams, VehicleParams


def lateral_model(vehicle: VehicleParams, equipment: Sequence[EquipmentParams] = ()) -> LinearModel:
    """Assemble the lateral model.

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle; its ``lateral`` modes are the car body's flexible modes.
    equipment : sequence of EquipmentParams
        Suspended equipment.

    Returns
    -------
    LinearModel
        Inputs ``bogie1.y``, ``bogie2.y`` (m); forces ``<equipment>.force`` (N).
        Points ``carbody_centre``, ``carbody_at_<E>``, ``equipment_<E>``,
        ``bogie1``, ``bogie2``.
    """
    return carbody_on_frames(vehicle, equipment, "lateral")


#: Per direction, the frames' axis and the :class:`~model.params.VehicleParams` fields of the
#: secondary suspension per bogie in it (stiffness N/m, damping N s/m).
SECONDARY_FIELDS = {
    "lateral": ("y", "secondary_lateral_stiffness_n_per_m", "secondary_lateral_damping_ns_per_m"),
    "vertical": (
        "z",
        "secondary_vertical_stiffness_n_per_m",
        "secondary_vertical_damping_ns_per_m",
    ),
}


def carbody_on_frames(
    vehicle: VehicleParams, equipment: Sequence[EquipmentParams], direction: str
) -> LinearModel:
    """The car body and its equipment on the secondary suspension, bogie frames as inputs.

    Lateral, this is the contract's lateral model; vertical, the same assembly
    with the secondary vertical suspension to prescribed bogie-frame bounces
    (the measured frames replace the running gear below them). Inputs
    ``bogie1.<y|z>``, ``bogie2.<y|z>`` (m) at the bogie centres; points
    ``carbody_centre``, ``carbody_at_<E>``, ``equipment_<E>``, ``bogie1``, ``bogie2``.
    """
    axis, k_key, c_key = SECONDARY_FIELDS[direction]
    cb = carbody_beam(vehicle, direction)
    parts = Parts(bodies=[cb])
    parts.points["carbody_centre"] = cb.point(vehicle.carbody_length_m / 2)
    for i, x in enumerate(vehicle.bogie_x, start=1):
        frame = RigidBody(f"bogie{i}", x, 0.0, translation=axis, prescribed=True)
        parts.bodies.append(frame)
        parts.elements.append(
            SpringDamper(
                cb.point(x),
                frame.point(x),
                getattr(vehicle, k_key),
                getattr(vehicle, c_key),
                k_key.removesuffix("_stiffness_n_per_m"),
            )
        )
        parts.points[f"bogie{i}"] = frame.point(x)
    for eq in equipment:
        add_equipment(cb, eq, direction, parts)
    return assemble(
        parts.bodies,
        parts.elements,
        inertias=parts.inertias,
        forces=parts.forces,
        points=parts.points,
    )
