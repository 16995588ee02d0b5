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
    failed_fit,
    make_problem,
    make_result,
    refine_resolution,
    solve,
)
from .intervals import STEP, Nuisance, half_widths, resolved
from .leakage import window_smoothers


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
    predict = _mode_predictor(fulls, subs, outs, vehicle, equipment, prior, inputs)
    prob = make_problem(subs, predict)
    lower = np.log([0.5 * prior.frequency_hz, ZETA_BOUNDS[0]])
    upper = np.log([2.0 * prior.frequency_hz, ZETA_BOUNDS[1]])
    z0 = max(prior.damping_ratio, 0.01)
    starts = [np.log([prior.frequency_hz, z]) for z in sorted({z0, 0.02, 0.08})]
    theta, cov, s2, dof = solve(prob, starts if start is None else [start], lower, upper)
    coherence = np.concatenate([s.coherence for s in subs])
    status = "ok"
    if theta[0] <= lower[0] + 1e-3 or theta[0] >= upper[0] - 1e-3:
        status = "at_bound"
    elif np.median(coherence) < LOW_COHERENCE:
        status = "low_coherence"
    elif theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        status = "damping_at_bound"
    if not intervals:
        return make_result(prob, theta, cov, s2, dof, status)
    nuisance = _equipment_nuisance(
        fulls, subs, outs, vehicle, equipment, prior, inputs, equipment_cov or {}
    )
    half, basis = half_widths(prob, theta, cov, dof, nuisance)
    status, half = resolved(status, theta, half, (lo, hi))
    return make_result(prob, theta, cov, s2, dof, status, half, basis)


def _equipment_nuisance(
    fulls: Sequence[FrfEstimate],
    subs: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    prior: ModeParams,
    inputs: Sequence[str],
    equipment_cov: Mapping[str, np.ndarray],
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
        return _mode_predictor(fulls, subs, outputs, vehicle, eqs, prior, inputs)(theta)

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
) -> Callable[[np.ndarray], np.ndarray]:
    """``theta -> E[H1]`` stacked over the estimates (:mod:`~model.identify.leakage`)."""
    fine_hz, smooth = window_smoothers(fulls, subs)

    def predict(theta: np.ndarray) -> np.ndarray:
        f, zeta = np.exp(theta)
        model = frame_input_model(
            with_mode(vehicle, prior.name, f, zeta), equipment, prior.direction
        )
        h = frame_responses(model, fine_hz, inputs, list(outputs))  # (n_fine, n_out, q)
        return np.concatenate([sm(h[:, j, :]) for j, sm in enumerate(smooth)])

    return predict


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
        )

    if warm is None:
        return refine_resolution(fit_at, n, fs, min_segments=min_segments)
    return refine_resolution(
        fit_at, n, fs, min_segments=min_segments, start=warm[0], start_bin_width_hz=warm[1]
    )
