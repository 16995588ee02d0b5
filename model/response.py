"""One-call frequency responses of the vertical and lateral models from parameters.

For code that fits or compares (identification, model-vs-measurement): build
the model from :mod:`model.params` objects and evaluate the contract's outputs
(or any named/explicit points) in one call. Conventions as in :mod:`model.frf`
(``e^{+i w t}``; positive phase = the output leads the input).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .assembly import Point
from .frf import Quantity, contract_outputs, excitation_vector, frf
from .lateral import lateral_model
from .params import EquipmentParams, VehicleParams
from .vertical import vertical_model


def _evaluate(model, equipment, freqs_hz, excitation, outputs, quantity) -> dict[str, np.ndarray]:
    names = (
        contract_outputs(model, [e.name for e in equipment]) if outputs is None else list(outputs)
    )
    pts = [model.points[o] if isinstance(o, str) else o for o in names]
    h = frf(model, freqs_hz, excitation, pts, quantity=quantity)
    keys = [o if isinstance(o, str) else f"point{i}" for i, o in enumerate(names)]
    return {k: h[:, i] for i, k in enumerate(keys)}


def lateral_frf(
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    freqs_hz: np.ndarray | Sequence[float],
    *,
    bogies: Mapping[int, complex] | None = None,
    outputs: Sequence[str | Point] | None = None,
    quantity: Quantity = "displacement",
) -> dict[str, np.ndarray]:
    """Lateral response to bogie-frame lateral motion, per output (complex, per unit input).

    Parameters
    ----------
    vehicle, equipment
        Model parameters (the vehicle's ``lateral`` modes are used).
    freqs_hz : array_like
        Frequencies, Hz.
    bogies : mapping of bogie number to complex amplitude, optional
        Frame displacement amplitudes (m); default ``{1: 1.0}``. ``{1: 1, 2: 1}``
        is in-phase hunting, ``{1: 1, 2: -1}`` anti-phase (yaw).
    outputs : sequence of str or Point, optional
        Default the contract's outputs: ``carbody_centre``, ``carbody_at_<E>``,
        ``equipment_<E>``. A :class:`Point` (e.g. from
        :func:`model.carbody.carbody_point`) is returned as ``point<i>``.
    quantity : {"displacement", "velocity", "acceleration"}
        Output quantity per unit input displacement.
    """
    model = lateral_model(vehicle, equipment)
    exc = {f"bogie{b}.y": a for b, a in (bogies or {1: 1.0}).items()}
    return _evaluate(model, equipment, freqs_hz, exc, outputs, quantity)


def vertical_frf(
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    freqs_hz: np.ndarray | Sequence[float],
    *,
    excitation: str | Mapping[str, complex] = "wheelsets-in-phase",
    outputs: Sequence[str | Point] | None = None,
    quantity: Quantity = "displacement",
    contact: str = "hertz",
) -> dict[str, np.ndarray]:
    """Vertical response to track displacement under the wheelsets, per output.

    ``excitation`` is ``"wheelsets-in-phase"`` or a mapping of ``track<j>.z`` (m)
    and force names to complex amplitudes; other arguments as :func:`lateral_frf`.
    """
    model = vertical_model(vehicle, equipment, contact=contact)
    exc = excitation_vector(model, excitation) if isinstance(excitation, str) else dict(excitation)
    return _evaluate(model, equipment, freqs_hz, exc, outputs, quantity)
