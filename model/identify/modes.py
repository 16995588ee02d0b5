"""Car-body flexible modes identified from the measured bogie-frame inputs.

Part of :mod:`model.identify` (its docstring states the conventions).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy import linalg

from ..assembly import LinearModel, Point
from ..frf import frf
from ..lateral import carbody_on_frames
from ..params import Direction, EquipmentParams, ModeParams, VehicleParams
from .estimate import LOW_COHERENCE, FrfEstimate, usable_bins, welch_frf
from .fitting import (
    MIN_SEGMENTS,
    ZETA_BOUNDS,
    FitResult,
    data_half,
    failed_fit,
    make_problem,
    make_result,
    refine_resolution,
    solve,
)
from .intervals import STEP, Nuisance, half_widths, resolved
from .leakage import window_smoothers
from .mounts import stiffness_ratio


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


def fit_mode(
    estimates: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    mode: str,
    inputs: Sequence[str],
    *,
    band_hz: tuple[float, float] | None = None,
    start: np.ndarray | None = None,
    equipment_cov: Mapping[str, np.ndarray] | None = None,
    intervals: bool = True,
    laws: Mapping[str, str] | None = None,
) -> FitResult:
    """Frequency and damping ratio of car-body mode ``mode`` from bogie-frame-to-car-body responses.

    Parameters
    ----------
    estimates : sequence of FrfEstimate
        One (multiple-input) H1 estimate per car-body output, its inputs in the
        order of ``inputs``.
    outputs : sequence of str or Point
        The model point of each estimate's output (e.g. ``"carbody_at_converter"``).
    vehicle : VehicleParams
        The vehicle; ``mode``'s frequency and damping are the prior and start.
    equipment : sequence of EquipmentParams
        The equipment, with their identified suspensions.
    mode : str
        Name of the mode fitted (its direction picks the model).
    inputs : sequence of str
        Model inputs of the estimates' columns, e.g. ``("bogie1.y", "bogie2.y")``.
    band_hz : (float, float), optional
        Bins fitted; default ``[0.6, 1.5]`` x the prior frequency.
    start : numpy.ndarray, optional
        ``(ln f, ln zeta)`` to start from alone (a coarser pass's result).
    equipment_cov : mapping, optional
        Per equipment name, the ``(2, 2)`` covariance of its identified
        ``(ln f, ln zeta)`` in the mode's direction: propagated into the
        intervals (:func:`model.identify.intervals.propagated_cov`).
    intervals : bool
        False: the Jacobian intervals alone (the passes of
        :func:`~model.identify.fitting.refine_resolution`).
    laws : mapping, optional
        Per equipment name, its mount law (:data:`~model.identify.mounts.MOUNT_LAWS`;
        default ``"viscous"``): a hysteretic mount's stiffness is complex and
        frequency-dependent in the model (:func:`frame_responses_with_laws`).

    Returns
    -------
    FitResult
        ``frequency_hz`` is the bare car body's mode (the ``[[vehicle.modes]]``
        parameter, not the coupled peak); ``measured``/``model`` are
        ``(nf_total, q)`` stacked over the estimates. Bounds: frequency
        ``[0.5, 2]`` x the prior, damping :data:`ZETA_BOUNDS`.
    """
    prior = next((m for m in vehicle.modes if m.name == mode), None)
    if prior is None:
        raise ValueError(f"mode {mode!r} is not one of the vehicle's modes")
    lo, hi = band_hz or (0.6 * prior.frequency_hz, 1.5 * prior.frequency_hz)
    subs = [e.select(usable_bins(e) & (e.freqs_hz >= lo) & (e.freqs_hz <= hi)) for e in estimates]
    keep = [
        (s, o, e) for s, o, e in zip(subs, outputs, estimates, strict=True) if s.freqs_hz.size >= 6
    ]
    if not keep:
        return failed_fit("low_coherence", (lo, hi))
    subs, outs, fulls = [k[0] for k in keep], [k[1] for k in keep], [k[2] for k in keep]
    laws = dict(laws or {})
    args = (fulls, subs, outs, vehicle, equipment, prior, inputs, laws)
    solved = {scaled: _solve_mode(args, start, scaled) for scaled in (False, True)}
    scaled = _select_form(solved)
    prob, theta, cov, s2, dof, lower, upper = solved[scaled]
    coherence = np.concatenate([s.coherence for s in subs])
    status = "ok"
    if theta[0] <= lower[0] + 1e-3 or theta[0] >= upper[0] - 1e-3:
        status = "at_bound"
    elif np.median(coherence) < LOW_COHERENCE:
        status = "low_coherence"
    elif theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        status = "damping_at_bound"
    form = "carbody_modal_scaled" if scaled else "carbody_modal"
    if not intervals:
        return make_result(prob, theta, cov, s2, dof, status, model_form=form)
    nuisance = _equipment_nuisance(*args, equipment_cov or {}, scaled)
    half, basis, parts = half_widths(prob, theta, cov, dof, nuisance)
    status, half = resolved(status, theta, half, (lo, hi), data_half(parts))
    return make_result(prob, theta, cov, s2, dof, status, half, basis, parts, form)


def _solve_mode(args: tuple, start: np.ndarray | None, scaled: bool) -> tuple:
    """One form's least-squares solution: ``(prob, theta, cov, s2, dof, lower, upper)``.

    ``scaled``: with the shape scales per output and each equipment's rotation
    and coupling scales (:func:`_mode_predictor`); else ``(ln f, ln zeta)`` alone.
    """
    fulls, subs, outs, vehicle, equipment, prior, inputs, laws = args
    prob = make_problem(subs, _mode_predictor(*args, shapes=scaled))
    n_eq = _n_rotations(equipment) if scaled and EQUIPMENT_SCALES else 0
    lower, upper = _bounds(prior, len(outs) if scaled else 0, n_eq)
    z0 = max(prior.damping_ratio, 0.01)
    nuis = np.zeros(lower.size - 2)
    starts = [
        np.concatenate([np.log([prior.frequency_hz, z]), nuis]) for z in sorted({z0, 0.02, 0.08})
    ]
    if start is not None:
        starts = [np.concatenate([start[:2], nuis]) if start.size != lower.size else start]
    return (prob, *solve(prob, starts, lower, upper), lower, upper)


def _select_form(solved: Mapping[bool, tuple]) -> bool:
    """The form with the lower AIC, ``chi2 / s2 + 2 k`` (``s2`` the richer form's residual variance).

    The scales cost their parameters' worth of resolution (the damping is then
    read from the resonance's width alone); they are kept only when the data
    show the model's shape or coupling is wrong (Akaike, *IEEE Trans. Autom.
    Control* 19, 1974).
    """
    s2 = max(float(solved[max(solved)][3]), 1e-12)  # the richer form's residual variance
    aic = {}
    for scaled, (prob, theta, *_rest) in solved.items():
        chi2 = float(np.sum(prob.residuals(theta) ** 2))
        aic[scaled] = chi2 / s2 + 2 * theta.size
    return min(aic, key=aic.get)


def _equipment_nuisance(
    fulls: Sequence[FrfEstimate],
    subs: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    prior: ModeParams,
    inputs: Sequence[str],
    laws: Mapping[str, str],
    equipment_cov: Mapping[str, np.ndarray],
    shapes: bool = True,
) -> Nuisance:
    """The mode model's derivative in each equipment's ``(ln f, ln zeta)``, with their covariance."""
    d = prior.direction
    names = [e.name for e in equipment if np.shape(equipment_cov.get(e.name, ())) == (2, 2)]

    def perturbed(theta: np.ndarray, name: str, which: int, sign: float) -> np.ndarray:
        step = np.exp(sign * STEP)
        eqs = [
            e
            if e.name != name
            else (
                e.with_frequency(e.nominal_frequency_hz(d) * step, d)
                if which == 0
                else replace(e, damping_ratio=e.damping_ratio * step)
            )
            for e in equipment
        ]
        predict = _mode_predictor(fulls, subs, outputs, vehicle, eqs, prior, inputs, laws, shapes)
        return predict(theta)

    def nuisance(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        derivs = [
            (perturbed(theta, n, i, 1.0) - perturbed(theta, n, i, -1.0)) / (2 * STEP)
            for n in names
            for i in (0, 1)
        ]
        if not derivs:
            return np.empty(0), np.empty((0, 0))
        cov = linalg.block_diag(*[np.asarray(equipment_cov[n], float) for n in names])
        return np.stack(derivs), cov

    return nuisance


def _mode_predictor(
    fulls: Sequence[FrfEstimate],
    subs: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    prior: ModeParams,
    inputs: Sequence[str],
    laws: Mapping[str, str],
    shapes: bool = True,
) -> Callable[[np.ndarray], np.ndarray]:
    """``theta -> E[H1]`` stacked over the estimates (:mod:`~model.identify.leakage`).

    ``theta = (ln f, ln zeta, ln s_1, ..., ln s_J, ln rho_1, ..., ln rho_E)``:
    ``s_j`` scales the mode's term at output ``j`` (the shape value there times
    the bogies'), so the damping is read from the resonance's width and not
    from its height, which a mode shape that is not the uniform beam's gets
    wrong; ``rho_e`` scales equipment ``e``'s rotation frequency on its two
    mount lines (near a node the mode's slope drives that rotation and the two
    tune against each other). A ``theta`` of two entries holds both at 1.
    """
    fine_hz, smooth = window_smoothers(fulls, subs)
    n_out = len(smooth)
    n_shape = n_out if shapes else 0
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
    # the output points depend on positions and shapes only, not on the fitted values
    rigid, modal = split_mode_term(
        frame_input_model(vehicle, equipment, prior.direction), outputs, prior.name
    )

    def parts(key: tuple) -> tuple[np.ndarray, np.ndarray]:
        if key not in cache:
            veh = with_mode(vehicle, prior.name, key[0], key[1])
            n_eq = len(key[2:]) // 2
            eqs = (
                with_rotation(equipment, prior.direction, key[2 : 2 + n_eq], key[2 + n_eq :])
                if n_eq
                else equipment
            )
            h = frame_responses_with_laws(
                veh, eqs, prior.direction, laws, fine_hz, inputs, rigid + modal
            )  # (n_fine, 2 n_out, q)
            cache.clear()
            cache[key] = (h[:, : len(rigid)], h[:, len(rigid) :])
        return cache[key]

    def predict(theta: np.ndarray) -> np.ndarray:
        ex = np.exp(theta)
        rigid, modal = parts(tuple(float(x) for x in (*ex[:2], *ex[2 + n_shape :])))
        scale = ex[2 : 2 + n_out] if theta.size > 2 and n_shape else np.ones(n_out)
        h = rigid + scale[None, :, None] * modal
        return np.concatenate([sm(h[:, j, :]) for j, sm in enumerate(smooth)])

    return predict


#: Fit each equipment's rotation and coupling scales (:func:`_mode_predictor`).
EQUIPMENT_SCALES = True
#: Bounds of the mode's shape scale at each output (a shape within a factor 2 of the beam's).
SHAPE_BOUNDS = (0.5, 2.0)
#: Bounds of each equipment's rotation (yaw, pitch) frequency over the config's (its inertia and
#: the mounts' rotational stiffness are rarely known; near a node it tunes against the mode).
ROTATION_BOUNDS = (0.6, 1.5)
#: Bounds of each equipment's coupling to the car body over the model's (its mass and mounts
#: scaled together: the mode shape's value at the equipment, squared, over the modal mass).
COUPLING_BOUNDS = (0.7, 1.4)


def _n_rotations(equipment: Sequence[EquipmentParams]) -> int:
    return sum(1 for e in equipment if not e.rigid)


def _bounds(prior: ModeParams, n_out: int, n_eq: int) -> tuple[np.ndarray, np.ndarray]:
    """Log bounds of ``(f, zeta, s_1..s_J, rho_1..rho_E, c_1..c_E)`` (:func:`_mode_predictor`)."""
    lower = [0.5 * prior.frequency_hz, ZETA_BOUNDS[0], *[SHAPE_BOUNDS[0]] * n_out]
    upper = [2.0 * prior.frequency_hz, ZETA_BOUNDS[1], *[SHAPE_BOUNDS[1]] * n_out]
    lower += [ROTATION_BOUNDS[0]] * n_eq + [COUPLING_BOUNDS[0]] * n_eq
    upper += [ROTATION_BOUNDS[1]] * n_eq + [COUPLING_BOUNDS[1]] * n_eq
    return np.log(lower), np.log(upper)


def with_rotation(
    equipment: Sequence[EquipmentParams],
    direction: Direction,
    scales: Sequence[float],
    coupling: Sequence[float] | None = None,
) -> list[EquipmentParams]:
    """The (non-rigid) equipment with rotation frequencies times ``scales`` and couplings times ``coupling``.

    The rotation scale divides the rotation's inertia by its square; the
    coupling scales mass, inertias and mount stiffness together (the
    suspension's frequencies and damping ratio unchanged, its force on the car
    body times the scale).
    """
    out, i = [], 0
    for e in equipment:
        if not e.rigid:
            c = 1.0 if coupling is None else float(coupling[i])
            yaw, pitch = e.yaw_inertia * c, e.pitch_inertia * c
            if direction == "lateral":
                yaw /= scales[i] ** 2
            else:
                pitch /= scales[i] ** 2
            e = replace(
                e,
                mass_kg=e.mass_kg * c,
                yaw_inertia_kg_m2=yaw,
                pitch_inertia_kg_m2=pitch,
                vertical_stiffness_n_per_m=e.vertical_stiffness_n_per_m * c,
                lateral_stiffness_n_per_m=e.lateral_stiffness_n_per_m * c,
            )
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


def identify_mode(
    inputs: Sequence[np.ndarray],
    outputs: Sequence[np.ndarray],
    fs: float,
    points: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    mode: str,
    input_names: Sequence[str],
    *,
    band_hz: tuple[float, float] | None = None,
    min_segments: int = MIN_SEGMENTS,
    equipment_cov: Mapping[str, np.ndarray] | None = None,
    warm: tuple[np.ndarray, float] | None = None,
    laws: Mapping[str, str] | None = None,
) -> FitResult:
    """:func:`fit_mode` on time histories, with the resolution refined as in :func:`refine_resolution`.

    ``inputs`` are the bogie-frame accelerations (``q`` of them, in the order of
    ``input_names``), ``outputs`` the car-body accelerations at ``points``; all
    at ``fs`` Hz and of equal length (NaN = gap). ``equipment_cov`` as in :func:`fit_mode`;
    ``warm = (theta, bin_width_hz)`` of an earlier fit starts there (one solve, not a search).
    """
    n = min(np.size(x) for x in [*inputs, *outputs])
    prior = next((m for m in vehicle.modes if m.name == mode), None)
    if prior is None:
        raise ValueError(f"mode {mode!r} is not one of the vehicle's modes")
    lo, hi = band_hz or (0.6 * prior.frequency_hz, 1.5 * prior.frequency_hz)
    xs = [np.asarray(x, dtype=float)[:n] for x in inputs]

    @lru_cache(maxsize=4)  # the last pass is solved again with the full intervals
    def estimates(bw: float) -> list[FrfEstimate]:
        return [welch_frf(xs, np.asarray(y, dtype=float)[:n], fs, bw, (lo, hi)) for y in outputs]

    def fit_at(bw: float, start: np.ndarray | None, full: bool) -> FitResult:
        ests = estimates(bw)
        return fit_mode(
            ests,
            points,
            vehicle,
            equipment,
            mode,
            input_names,
            band_hz=(lo, hi),
            start=start,
            equipment_cov=equipment_cov,
            intervals=full,
            laws=laws,
        )

    start, start_bw = (None, 0.1) if warm is None else warm
    fit = refine_resolution(
        fit_at, n, fs, min_segments=min_segments, start=start, start_bin_width_hz=start_bw
    )
    if not fit.model_form.startswith("carbody_modal"):  # a record too short for any fit
        fit = replace(fit, model_form="carbody_modal")
    return fit
