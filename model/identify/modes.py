"""Car-body flexible modes identified from the measured bogie-frame inputs.

Part of :mod:`model.identify` (its docstring states the conventions); the
model it fits is :mod:`~model.identify.mode_model`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy import linalg

from ..assembly import Point
from ..params import EquipmentParams, VehicleParams
from .estimate import LOW_COHERENCE, FrfEstimate, usable_bins, welch_frf
from .fitting import (
    MIN_SEGMENTS,
    FitResult,
    data_half,
    failed_fit,
    make_problem,
    make_result,
    refine_resolution,
    solve,
)
from .intervals import STEP, Nuisance, half_widths, resolved
from .mode_model import (  # noqa: F401 (re-exported: the mode model's public names)
    EQUIPMENT_SCALES,
    SHAPE_BOUNDS,
    ModeData,
    frame_input_model,
    frame_responses,
    frame_responses_with_laws,
    mode_bounds,
    mode_model,
    n_rotations,
    split_mode_term,
    with_mode,
    with_rotation,
)
from .projection import Projected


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
    data = ModeData(fulls, subs, outs, vehicle, equipment, prior, inputs, laws)
    solved = {scaled: _solve_mode(data, start, scaled) for scaled in (False, True)}
    scaled = _select_form(solved)
    fit = _form_result(data, solved, scaled, (lo, hi), intervals, equipment_cov)
    if fit.status == "unresolved":  # see _form_result
        other = _form_result(data, solved, not scaled, (lo, hi), intervals, equipment_cov)
        if other.status != "unresolved":
            return replace(other, form_reason="other_form_unresolved")
    return replace(fit, form_reason="lower_bic")


def _form_result(
    data: ModeData,
    solved: Mapping[bool, tuple],
    scaled: bool,
    band_hz: tuple[float, float],
    intervals: bool,
    equipment_cov: Mapping[str, np.ndarray] | None,
) -> FitResult:
    """The :class:`FitResult` of one of the two solved forms (``scaled`` or not).

    :func:`fit_mode` reports the form :func:`_select_form` picks, unless that
    form's data terms cannot resolve the mode (``unresolved``: the damping's
    interval wider than a factor 2 or the frequency's than 10 %) and the
    other form's can. A form that cannot resolve the mode has spent the
    resonance's shape on its nuisance parameters: on railvib's own simulator,
    with a hunting line on the mode (development seed 27's first pass), the
    scaled form's scales took up the line's structure (its BIC the lower)
    and read the damping 80 % low and the frequency 2.4 % high, unresolved,
    where the fixed shape read them +16 % and +0.8 % (the run's final fit,
    on the mount-line suspensions: +10.8 % and +0.17 %). The frequency's ``model_form`` term (:func:`form_spread`)
    spans the two forms either way.
    """
    prob, theta, cov, s2, dof, lower, upper = solved[scaled]
    coherence = np.concatenate([s.coherence for s in data.subs])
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
    nuisance = _equipment_nuisance(data, equipment_cov or {}, scaled)
    half, basis, parts, _ = half_widths(prob, theta, cov, dof, nuisance)
    parts["model_form"] = np.zeros(half.size)
    parts["model_form"][:2] = form_spread(solved)
    half = np.sqrt(half**2 + parts["model_form"] ** 2)
    basis += " + spread between the model forms (frequency)"
    status, half = resolved(status, theta, half, band_hz, data_half(parts))
    return make_result(prob, theta, cov, s2, dof, status, half, basis, parts, form)


def _solve_mode(data: ModeData, start: np.ndarray | None, scaled: bool) -> tuple:
    """One form's least-squares solution: ``(prob, theta, cov, s2, dof, lower, upper)``.

    ``scaled``: with the shape scales per output and each equipment's rotation
    scale (:func:`~model.identify.mode_model.mode_model`), the shape scales eliminated
    by variable projection (:mod:`~model.identify.projection`: the search runs
    over the frequency, the damping and the equipment's scales); else
    ``(ln f, ln zeta)`` alone. ``cov`` is over the full ``theta``, zero in the
    eliminated scales' rows.
    """
    prior, inputs = data.prior, data.inputs
    predict, split, static = mode_model(data, shapes=scaled)
    prob = make_problem(data.subs, predict)
    n_shape = len(data.outputs) if scaled else 0
    n_eq = n_rotations(data.equipment) if scaled and EQUIPMENT_SCALES else 0
    n_col = 1 + len(inputs)  # per output: the mode's term, the higher modes' per input
    n_lin = n_shape * n_col
    lower, upper = mode_bounds(prior, n_shape, n_eq, len(inputs) if scaled else 0)
    nl = np.r_[0, 1, 2 + n_lin : lower.size]  # the parameters searched over
    z0 = max(prior.damping_ratio, 0.01)
    nuis = np.zeros(nl.size - 2)
    starts = [
        np.concatenate([np.log([prior.frequency_hz, z]), nuis]) for z in sorted({z0, 0.02, 0.08})
    ]
    if start is not None:
        starts = [np.concatenate([start[:2], nuis]) if start.size != lower.size else start[nl]]
    if not n_shape:
        return (prob, *solve(prob, starts, lower, upper), lower, upper)
    lo_b = np.tile(np.r_[SHAPE_BOUNDS[0], np.full(n_col - 1, -np.inf)], (n_shape, 1))
    hi_b = np.tile(np.r_[SHAPE_BOUNDS[1], np.full(n_col - 1, np.inf)], (n_shape, 1))
    proj = Projected(prob, split, lo_b, hi_b, static)
    phi, cov_nl, s2, dof = solve(proj, starts, lower[nl], upper[nl], n_linear=n_lin)
    theta = np.empty(lower.size)
    theta[nl] = phi
    betas = proj.solution(phi)[1]  # (n_out, n_col)
    theta[2 : 2 + n_shape] = np.log(betas[:, 0])
    theta[2 + n_shape : 2 + n_lin] = betas[:, 1:].ravel()
    cov = np.zeros((lower.size, lower.size))
    cov[np.ix_(nl, nl)] = cov_nl
    return prob, theta, cov, s2, dof, lower, upper


def form_spread(solved: Mapping[bool, tuple]) -> np.ndarray:
    """The ``model_form`` term: 95 % half-widths of ``(ln f, ln zeta)`` from the spread
    between the two forms' solutions, the frequency's alone (the damping's 0).

    ``0.98 |ln f_scaled - ln f_plain|``: the between-forms term of
    :func:`~model.identify.intervals.average_forms`, ``1.96 sqrt(sum w_i
    (theta_i - mean)^2)``, with the two forms weighted equally whichever the
    BIC reports. Both forms carry the model's coupling of the equipment and
    the secondary suspension to the mode (the uniform beam's shape there, the
    equipment's mounts as identified); where the car body's real mass
    distribution makes that coupling wrong, the frequency moves with how
    the rest is represented (fixed or scaled), and no data term sees it
    (every band, output and time block agrees on the same biased value).
    The damping's term is 0: the fixed shape reads the resonance's height
    as damping, a known error of that form (+30 % on the independent
    simulator) and not a plausible alternative value; its model-form error
    is the band jackknife's (:func:`~model.identify.intervals.half_widths`).
    """
    f_plain, f_scaled = (float(solved[k][1][0]) for k in (False, True))
    return np.array([0.98 * abs(f_scaled - f_plain), 0.0])


def _select_form(solved: Mapping[bool, tuple]) -> bool:
    """The form with the lower BIC, ``chi2 / s2 + k ln m`` (``s2`` the richer form's residual
    variance, ``k`` the parameters, ``m`` the residuals).

    The scales and the higher modes' terms cost their parameters' worth of
    resolution (the damping is then read from the resonance's width alone);
    they are kept only when the data show the model's shape, coupling or
    band background is wrong. Schwarz's criterion (*Ann. Statist.* 6, 1978)
    rather than Akaike's: with Akaike's ``2 k`` the scaled form's 15 or so
    parameters were taken on runs of railvib's own simulator, whose model is
    exact, and cost accuracy there (one damping 72 % low).
    """
    s2 = max(float(solved[max(solved)][3]), 1e-12)  # the richer form's residual variance
    bic = {}
    for scaled, (prob, theta, *_rest) in solved.items():
        res = prob.residuals(theta)
        bic[scaled] = float(np.sum(res**2)) / s2 + theta.size * np.log(res.size)
    return min(bic, key=bic.get)


def _equipment_nuisance(
    data: ModeData, equipment_cov: Mapping[str, np.ndarray], shapes: bool = True
) -> Nuisance:
    """The mode model's derivative in each equipment's ``(ln f, ln zeta)``, with their covariance."""
    d, equipment = data.prior.direction, data.equipment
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
        predict = mode_model(replace(data, equipment=eqs), shapes=shapes)[0]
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
