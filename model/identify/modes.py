"""Car-body flexible modes identified from the measured bogie-frame inputs.

Part of :mod:`model.identify` (its docstring states the conventions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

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
    keep = [(s, o) for s, o in zip(subs, outputs, strict=True) if s.freqs_hz.size >= 6]
    if not keep:
        return failed_fit("low_coherence", (lo, hi))
    subs, outs = [k[0] for k in keep], [k[1] for k in keep]
    predict = _mode_predictor(subs, outs, vehicle, equipment, prior, inputs)
    prob = make_problem(subs, predict)
    lower = np.log([0.5 * prior.frequency_hz, ZETA_BOUNDS[0]])
    upper = np.log([2.0 * prior.frequency_hz, ZETA_BOUNDS[1]])
    z0 = max(prior.damping_ratio, 0.01)
    starts = [np.log([prior.frequency_hz, z]) for z in sorted({z0, 0.02, 0.08})]
    theta, cov, s2, dof = solve(prob, starts, lower, upper)
    coherence = np.concatenate([s.coherence for s in subs])
    status = "ok"
    if theta[0] <= lower[0] + 1e-3 or theta[0] >= upper[0] - 1e-3:
        status = "at_bound"
    elif np.median(coherence) < LOW_COHERENCE:
        status = "low_coherence"
    elif theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        status = "damping_at_bound"
    return make_result(prob, theta, cov, s2, dof, status)


def _mode_predictor(
    subs: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    prior: ModeParams,
    inputs: Sequence[str],
) -> Callable[[np.ndarray], np.ndarray]:
    def predict(theta: np.ndarray) -> np.ndarray:
        f, zeta = np.exp(theta)
        model = frame_input_model(
            with_mode(vehicle, prior.name, f, zeta), equipment, prior.direction
        )
        parts = [
            frame_responses(model, s.freqs_hz, inputs, [o])[:, 0, :]
            for s, o in zip(subs, outputs, strict=True)
        ]
        return np.concatenate(parts)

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
) -> FitResult:
    """:func:`fit_mode` on time histories, with the resolution refined as in :func:`refine_resolution`.

    ``inputs`` are the bogie-frame accelerations (``q`` of them, in the order of
    ``input_names``), ``outputs`` the car-body accelerations at ``points``; all
    at ``fs`` Hz and of equal length (NaN = gap).
    """
    n = min(np.size(x) for x in [*inputs, *outputs])
    prior = next((m for m in vehicle.modes if m.name == mode), None)
    if prior is None:
        raise ValueError(f"mode {mode!r} is not one of the vehicle's modes")
    lo, hi = band_hz or (0.6 * prior.frequency_hz, 1.5 * prior.frequency_hz)
    xs = [np.asarray(x, dtype=float)[:n] for x in inputs]

    def fit_at(bw: float) -> FitResult:
        ests = [welch_frf(xs, np.asarray(y, dtype=float)[:n], fs, bw, (lo, hi)) for y in outputs]
        return fit_mode(ests, points, vehicle, equipment, mode, input_names, band_hz=(lo, hi))

    return refine_resolution(fit_at, n, fs, min_segments=min_segments)
