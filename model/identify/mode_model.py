"""The car-body model a mode fit evaluates: bogie frames as inputs, its forms and nuisance scales.

Part of :mod:`model.identify` (its docstring states the conventions); the
fit itself is :mod:`~model.identify.modes`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..assembly import LinearModel, Point
from ..frf import frf
from ..lateral import SECONDARY_FIELDS, carbody_on_frames
from ..params import Direction, EquipmentParams, ModeParams, VehicleParams
from .estimate import FrfEstimate
from .fitting import ZETA_BOUNDS
from .leakage import window_smoothers
from .mounts import stiffness_ratio
from .projection import Split


def frame_input_model(
    vehicle: VehicleParams, equipment: Sequence[EquipmentParams], direction: Direction
) -> LinearModel:
    """The car body with its equipment on the secondary suspension, bogie frames as inputs.

    Lateral: :func:`model.lateral.lateral_model` (inputs ``bogie1.y``,
    ``bogie2.y``). Vertical: the same assembly with the secondary vertical
    stiffness and damping to prescribed bogie-frame bounces ``bogie1.z``,
    ``bogie2.z`` at the bogie centres (the measured frames replace the running
    gear below them). Output points as in :mod:`model.carbody`.
    """
    return carbody_on_frames(vehicle, equipment, direction)


def with_mode(
    vehicle: VehicleParams, name: str, frequency_hz: float, damping_ratio: float
) -> VehicleParams:
    """A copy of ``vehicle`` whose mode ``name`` has the given frequency and damping ratio."""
    names = [m.name for m in vehicle.modes]
    if name not in names:
        raise ValueError(f"mode {name!r} is not one of the vehicle's modes {names}")
    modes = tuple(
        replace(m, frequency_hz=frequency_hz, damping_ratio=damping_ratio) if m.name == name else m
        for m in vehicle.modes
    )
    return replace(vehicle, modes=modes)


def frame_responses(
    model: LinearModel,
    freqs_hz: np.ndarray,
    inputs: Sequence[str],
    outputs: Sequence[str | Point],
) -> np.ndarray:
    """Responses ``(nf, n_out, q)`` of ``outputs`` to unit motion of each input (m/m = (m/s^2)/(m/s^2))."""
    cols = [frf(model, freqs_hz, {name: 1.0}, outputs) for name in inputs]
    return np.stack(cols, axis=2)


def frame_responses_with_laws(
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    direction: Direction,
    laws: Mapping[str, str],
    freqs_hz: np.ndarray,
    inputs: Sequence[str],
    outputs: Sequence[str | Point],
) -> np.ndarray:
    """:func:`frame_responses` of :func:`frame_input_model` with each equipment's mount law.

    A ``"hysteretic"`` equipment's mounts have the complex stiffness
    ``k* = k_n r^s (1 + 2 i zeta)`` (:func:`~model.identify.mounts.stiffness_ratio`)
    at every frequency instead of a spring and a dashpot: the model is
    assembled with those mounts undamped, their stiffness matrix found as the
    difference with the mounts twice as stiff, and the system solved per
    frequency with ``K(f) = K + sum (k*/k_n - 1) K_mounts``. One batched
    direct solve per frequency for all inputs (one assembly with viscous
    mounts; the same responses as :func:`frame_responses`).
    """
    hyst = [e for e in equipment if laws.get(e.name, "viscous") == "hysteretic" and not e.rigid]
    bare = [replace(e, damping_ratio=0.0) if e in hyst else e for e in equipment]
    base = frame_input_model(vehicle, bare, direction)
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    dyn = base.K[None] - (w**2)[:, None, None] * base.M[None] + 1j * w[:, None, None] * base.C[None]
    dyn = dyn.astype(complex)
    for e in hyst:
        f_n = e.nominal_frequency_hz(direction)
        stiffer = [
            x.with_frequency(f_n * np.sqrt(2.0), direction) if x.name == e.name else x for x in bare
        ]
        d_k = frame_input_model(vehicle, stiffer, direction).K - base.K
        kappa = stiffness_ratio(np.asarray(freqs_hz) / f_n, e.damping_ratio, "hysteretic")
        dyn += (kappa - 1.0)[:, None, None] * d_k[None]
    rq, ru = base.rows(outputs)
    vecs = [base.input_vector({name: 1.0}) for name in inputs]  # every input in one solve
    b0 = np.stack([base.Ku @ u + base.F @ f for u, f in vecs], axis=1)  # (n, q)
    b1 = np.stack([base.Cu @ u for u, _ in vecs], axis=1)
    q = np.linalg.solve(dyn, b0[None] + 1j * w[:, None, None] * b1[None])  # (nf, n, q)
    direct = np.stack([ru @ u for u, _ in vecs], axis=1)  # (n_out, q)
    return np.einsum("on,fnq->foq", rq, q) + direct[None]


@dataclass(frozen=True)
class ModeData:
    """What a mode fit's model is evaluated on (:func:`mode_model`).

    Attributes
    ----------
    fulls : sequence of FrfEstimate
        Each output's H1 estimate over all its bins (the window smoothing's support).
    subs : sequence of FrfEstimate
        The same estimates restricted to the bins fitted.
    outputs : sequence of str or Point
        The model point of each estimate's output.
    vehicle : VehicleParams
        The vehicle; its mode ``prior.name`` is replaced by the fitted values.
    equipment : sequence of EquipmentParams
        The equipment, with their identified suspensions.
    prior : ModeParams
        The mode fitted (its name, direction, order and prior frequency).
    inputs : sequence of str
        Model inputs of the estimates' columns (bogie-frame motions).
    laws : mapping of str to str
        Per equipment name, its mount law (default ``"viscous"``).
    """

    fulls: Sequence[FrfEstimate]
    subs: Sequence[FrfEstimate]
    outputs: Sequence[str | Point]
    vehicle: VehicleParams
    equipment: Sequence[EquipmentParams]
    prior: ModeParams
    inputs: Sequence[str]
    laws: Mapping[str, str]


def mode_model(
    data: ModeData, shapes: bool = True
) -> tuple[Callable[[np.ndarray], np.ndarray], Split, tuple[np.ndarray, ...]]:
    """``theta -> E[H1]`` stacked over ``data``'s estimates (:mod:`~model.identify.leakage`), split, columns.

    ``theta = (ln f, ln zeta, ln s_1..s_J, b_11..b_Jq, ln sigma, ln rho_1..rho_E)``:
    ``s_j`` scales the mode's term at output ``j`` (the shape value there times
    the bogies'), so the damping is read from the resonance's width and not
    from its height, which a mode shape that is not the uniform beam's gets
    wrong; ``b_jb`` is the higher modes' quasi-static response at output ``j``
    to input ``b`` (:func:`higher_modes`: the model carries only the
    configured modes, a real car body has more, and their response in the band
    is smooth but not zero); ``sigma`` scales the secondary dampers in the
    mode's direction (:func:`with_secondary_damping`: at the mode their force
    ``i w c`` is several times the springs', it sets the rigid body's
    response in the band and adds about as much damping to the coupled mode
    as the car body's own, so a config's rate 10 % off moved the identified
    frequency by 0.1-0.6 % and the damping by up to 15 %); ``rho_e`` scales equipment ``e``'s rotation
    frequency on its two mount lines (near a node the mode's slope drives that
    rotation and the two tune against each other; :func:`with_rotation`). The
    equipment's coupling to the mode (its mass and mounts) is the config's and
    its identified suspension's, not scaled: a free coupling scale traded
    against the frequency (``docs/identification.md`` §4). A ``theta`` of two entries holds the scales at 1
    and the ``b`` at 0 (``shapes=False``: that form alone). The prediction is
    linear in the ``s_j`` and ``b``: the split
    (:data:`~model.identify.projection.Split`) takes ``theta`` without them
    and gives the prediction without the mode's term and that term (at every
    output); the columns are the higher modes' terms, which do not depend on
    ``theta`` (one per input, at every output).
    """
    vehicle, equipment, prior, inputs = data.vehicle, data.equipment, data.prior, data.inputs
    fine_hz, smooth = window_smoothers(data.fulls, data.subs)
    n_out = len(smooth)
    n_shape = n_out if shapes else 0
    bg = higher_modes(vehicle, prior, fine_hz, len(inputs)) if shapes else []
    n_bg = n_out * len(bg)
    n_sec = 1 if shapes else 0  # the secondary dampers' scale (scaled form)
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
    # the output points depend on positions and shapes only, not on the fitted values
    rigid, modal = split_mode_term(
        frame_input_model(vehicle, equipment, prior.direction), data.outputs, prior.name
    )

    def parts(key: tuple) -> tuple[np.ndarray, np.ndarray]:
        if key not in cache:
            veh = with_mode(vehicle, prior.name, key[0], key[1])
            rest = key[2:]
            if n_sec and rest:
                veh = with_secondary_damping(veh, prior.direction, rest[0])
                rest = rest[1:]
            eqs = with_rotation(equipment, prior.direction, rest) if rest else equipment
            h = frame_responses_with_laws(
                veh, eqs, prior.direction, data.laws, fine_hz, inputs, rigid + modal
            )  # (n_fine, 2 n_out, q)
            cache.clear()
            cache[key] = (h[:, : len(rigid)], h[:, len(rigid) :])
        return cache[key]

    # the background's columns do not depend on theta: smoothed once per output
    bg_smooth = [[sm(c) for c in bg] for sm in smooth]

    def predict(theta: np.ndarray) -> np.ndarray:
        ex = np.exp(theta)
        rigid, modal = parts(tuple(float(x) for x in (*ex[:2], *ex[2 + n_shape + n_bg :])))
        scale = ex[2 : 2 + n_out] if theta.size > 2 and n_shape else np.ones(n_out)
        h = rigid + scale[None, :, None] * modal
        out = [sm(h[:, j, :]) for j, sm in enumerate(smooth)]
        if n_bg and theta.size > 2:
            b = np.asarray(theta[2 + n_shape : 2 + n_shape + n_bg]).reshape(n_out, len(bg))
            out = [
                o + sum(bk * c for bk, c in zip(b[j], bg_smooth[j], strict=True))
                for j, o in enumerate(out)
            ]
        return np.concatenate(out)

    def split(phi: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        rigid, modal = parts(tuple(float(x) for x in np.exp(phi)))
        base = np.concatenate([sm(rigid[:, j, :]) for j, sm in enumerate(smooth)])
        return base, [np.concatenate([sm(modal[:, j, :]) for j, sm in enumerate(smooth)])]

    static = tuple(np.concatenate([b[k] for b in bg_smooth]) for k in range(len(bg)))
    return predict, split, static


#: Bounds of the secondary dampers' scale in the scaled form (:func:`mode_model`).
SECONDARY_BOUNDS = (0.7, 1.4)


def with_secondary_damping(vehicle: VehicleParams, direction: str, scale: float) -> VehicleParams:
    """``vehicle`` with its secondary dampers in ``direction`` times ``scale`` (both bogies)."""
    c_key = SECONDARY_FIELDS[direction][2]
    return replace(vehicle, **{c_key: getattr(vehicle, c_key) * scale})


def higher_modes(
    vehicle: VehicleParams, prior: ModeParams, freqs_hz: np.ndarray, n_inputs: int
) -> list[np.ndarray]:
    """Per input, the frequency shape of the higher modes' response to that input.

    Above the mode fitted the car body has further bending modes (the model
    carries only the configured ones); in the fitted band they respond
    quasi-statically to the secondary suspension's force, ``(k + i w c)``
    times the bogie frame's motion, through ``1 / (1 - (f / f_+)^2)``, ``f_+``
    the next free-free beam order's frequency (``(lambda_(n+1) / lambda_n)^2``
    times the prior's). Their amplitude at each output (each mode's shape
    there and at the bogie) is what the fit leaves free.

    Parameters
    ----------
    vehicle : VehicleParams
        Its secondary suspension per bogie in ``prior``'s direction (N/m, N s/m).
    prior : ModeParams
        The mode fitted (its order and prior frequency).
    freqs_hz : numpy.ndarray
        Frequencies, Hz.
    n_inputs : int
        Bogie-frame inputs.

    Returns
    -------
    list of numpy.ndarray
        One ``(nf, n_inputs)`` complex array per input, nonzero in its own
        column: ``(k + i w c) / (k + w_n c) / (1 - (f / f_+)^2)`` (1 at low
        frequency without damping; dimensionless).
    """
    from ..beam import free_free_roots

    lam = free_free_roots(prior.order + 1)
    f_next = prior.frequency_hz * (lam[-1] / lam[-2]) ** 2
    _, k_key, c_key = SECONDARY_FIELDS[prior.direction]
    k, c = getattr(vehicle, k_key), getattr(vehicle, c_key)
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    norm = (k + 2 * np.pi * prior.frequency_hz * c) or 1.0
    g = (k + 1j * w * c) / norm / (1 - (np.asarray(freqs_hz) / f_next) ** 2)
    out = []
    for b in range(n_inputs):
        col = np.zeros((w.size, n_inputs), complex)
        col[:, b] = g
        out.append(col)
    return out


#: Fit each equipment's rotation scale (:func:`mode_model`).
EQUIPMENT_SCALES = True
#: Bounds of the mode's shape scale at each output (a shape within a factor 2 of the beam's).
SHAPE_BOUNDS = (0.5, 2.0)
#: Bounds of each equipment's rotation (yaw, pitch) frequency over the config's (its inertia and
#: the mounts' rotational stiffness are rarely known; near a node it tunes against the mode).
ROTATION_BOUNDS = (0.6, 1.5)
#: (A coupling scale per equipment, its mass and mounts together within 0.7-1.4, was fitted
#: beside it until it was found to trade against the mode's frequency: docs/identification.md §4.)


def n_rotations(equipment: Sequence[EquipmentParams]) -> int:
    return sum(1 for e in equipment if not e.rigid)


def mode_bounds(
    prior: ModeParams, n_out: int, n_eq: int, n_inputs: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``theta`` (:func:`mode_model`): log ``(f, zeta, s_1..s_J)``, the higher modes'
    coefficients ``b`` (``n_out * n_inputs`` of them, unbounded, not logs), log ``sigma`` (with
    ``n_out``), log ``rho``."""
    lower = [0.5 * prior.frequency_hz, ZETA_BOUNDS[0], *[SHAPE_BOUNDS[0]] * n_out]
    upper = [2.0 * prior.frequency_hz, ZETA_BOUNDS[1], *[SHAPE_BOUNDS[1]] * n_out]
    if n_out:  # the secondary dampers' scale
        lower, upper = lower + [SECONDARY_BOUNDS[0]], upper + [SECONDARY_BOUNDS[1]]
    lower += [ROTATION_BOUNDS[0]] * n_eq
    upper += [ROTATION_BOUNDS[1]] * n_eq
    n_b = n_out * n_inputs
    lower, upper = np.log(lower), np.log(upper)
    at = 2 + n_out
    return np.insert(lower, at, np.full(n_b, -np.inf)), np.insert(upper, at, np.full(n_b, np.inf))


def with_rotation(
    equipment: Sequence[EquipmentParams],
    direction: Direction,
    scales: Sequence[float],
) -> list[EquipmentParams]:
    """The (non-rigid) equipment with rotation frequencies times ``scales``.

    The rotation scale divides the rotation's inertia by its square.
    """
    out, i = [], 0
    for e in equipment:
        if not e.rigid:
            yaw, pitch = e.yaw_inertia, e.pitch_inertia
            if direction == "lateral":
                yaw /= scales[i] ** 2
            else:
                pitch /= scales[i] ** 2
            e = replace(e, yaw_inertia_kg_m2=yaw, pitch_inertia_kg_m2=pitch)
            i += 1
        out.append(e)
    return out


def split_mode_term(
    model: LinearModel, outputs: Sequence[str | Point], mode: str
) -> tuple[list[Point], list[Point]]:
    """Each output point without the mode's coordinate, and the mode's coordinate term alone."""
    coord = f"carbody.q_{mode}"
    pts = [model.points[p] if isinstance(p, str) else p for p in outputs]
    rigid = [Point({k: v for k, v in p.terms.items() if k != coord}) for p in pts]
    modal = [Point({coord: p.terms.get(coord, 0.0)}) for p in pts]
    return rigid, modal
