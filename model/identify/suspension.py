"""Equipment suspension: the base-excited 1-DOF transmissibility fitted to the measured H1.

Part of :mod:`model.identify` (its docstring states the conventions).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import lru_cache

import numpy as np

from ..assembly import LinearModel, Point
from ..carbody import carbody_beam, carbody_point
from ..params import Direction, EquipmentParams, VehicleParams
from .estimate import LOW_COHERENCE, FrfEstimate, reference_frf, usable_bins, welch_frf
from .fitting import (
    MAX_BIN_WIDTH_HZ,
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
from .intervals import average_forms, half_widths, resolved
from .leakage import window_smoothers
from .modes import frame_responses
from .mounts import NODE_SHIFT_BOUND_M, MountForm, Shifted, transmissibility

#: |H1| must exceed this somewhere in the band for a suspension resonance to be sought there.
MIN_AMPLIFICATION = 1.3


def base_transmissibility(
    freqs_hz: np.ndarray | float, frequency_hz: float, damping_ratio: float
) -> np.ndarray:
    """Complex transmissibility of a mass on its mounts from a moving base.

    ``T = (k + i w c) / (k - w^2 m + i w c) = (1 + 2 i zeta r) / (1 - r^2 + 2 i zeta r)``,
    ``r = f / frequency_hz``: the equipment's centre-of-gravity motion over the
    base (car body) motion at the mounts, displacement or acceleration alike.
    This is the contract's two-mount-line equipment on a locally rigid car body:
    with the mount lines symmetric about the centre of gravity the lateral
    (vertical) translation decouples from yaw (pitch), so the translation at the
    centre of gravity sees exactly this 1-DOF ratio (checked against
    :func:`model.lateral.lateral_model` in the tests). Phase positive = leads.
    """
    return transmissibility(freqs_hz, frequency_hz, damping_ratio, "viscous")


def _peak_guess(est: FrfEstimate, usable: np.ndarray) -> tuple[float, float]:
    """``(frequency, |H|)`` of the largest 3-bin-smoothed ``|H1|`` among usable bins."""
    mag = np.where(usable, np.abs(np.nan_to_num(est.h[:, 0])), 0.0)
    smooth = np.convolve(mag, np.ones(3) / 3, mode="same")
    k = int(np.argmax(smooth))
    return float(est.freqs_hz[k]), float(smooth[k])


def fit_transmissibility(
    est: FrfEstimate,
    correction: Callable[[np.ndarray], np.ndarray] | None = None,
    start: np.ndarray | None = None,
    intervals: bool = True,
    form: MountForm | None = None,
) -> FitResult:
    """Fit the suspension's model ``form`` (default the 1-DOF viscous one) to a single-input estimate.

    The fit band is ``[f0 / 2, 2 f0]`` about the peak ``f0`` of ``|H1|``; when
    ``|H1|`` never exceeds :data:`MIN_AMPLIFICATION` (no resonance in the
    estimate's band: a rigid or stiff mount) every usable bin is fitted with
    the frequency free up to 10x the band's top, and the result is flagged
    ``above_band`` when it lands above it. Bins with coherence under
    :data:`~model.identify.estimate.MIN_COHERENCE` are left out. ``start``
    (``(ln f, ln zeta)``, e.g. a coarser pass's result) replaces the three
    damping starts by one. ``correction(f)`` (a complex factor on the 1-DOF
    model) is the ``"sdof"`` form's base-motion ratio; ``form``
    (:class:`~model.identify.mounts.MountForm`) the mount law and the mount
    lines' motion. Intervals: :func:`model.identify.intervals.half_widths`
    (``intervals=False``: the Jacobian's alone, for the passes of
    :func:`~model.identify.fitting.refine_resolution`).
    """
    form = form or MountForm(mean_ratio=correction)
    usable = usable_bins(est)
    if usable.sum() < 6:
        return failed_fit("low_coherence")
    f_top = float(est.freqs_hz[usable].max())
    f0, peak = _peak_guess(est, usable)
    rigid = peak < MIN_AMPLIFICATION
    if rigid:
        sel, f0, f_max = usable, 2.0 * f_top, 10.0 * f_top
    else:
        sel = usable & (est.freqs_hz >= f0 / 2) & (est.freqs_hz <= 2 * f0)
        f_max = 2.0 * f_top
    if sel.sum() < 6:
        return failed_fit("low_coherence")
    sub = est.select(sel)
    fine_hz, (smooth,) = window_smoothers([est], [sub])
    response = form.response(fine_hz)
    prob = make_problem([sub], lambda th: smooth(response(*np.exp(th[:2]), *th[2:])[:, None]))
    extra = form.n_nuisance  # the node shift (m), when the form has one
    lower = np.concatenate([np.log([0.25 * float(sub.freqs_hz.min()), ZETA_BOUNDS[0]]),
                            np.full(extra, -NODE_SHIFT_BOUND_M)])  # fmt: skip
    upper = np.concatenate([np.log([f_max, ZETA_BOUNDS[1]]), np.full(extra, NODE_SHIFT_BOUND_M)])
    starts = [np.log([f0, z]) for z in (0.03, 0.1, 0.3)] if start is None else [start]
    starts = [np.concatenate([x0[:2], np.zeros(extra)]) for x0 in starts]
    theta, cov, s2, dof = solve(prob, starts, lower, upper)
    status = _status(theta, lower, upper, sub, f_top)
    half, basis, parts, inflation = (
        half_widths(prob, theta, cov, dof) if intervals else (None, "Jacobian", {}, None)
    )
    if (
        half is not None and status != "above_band"
    ):  # above the band the interval's lower end is the answer
        band = (sub.freqs_hz.min(), sub.freqs_hz.max())
        status, half = resolved(status, theta, half, band, data_half(parts))
    fit = make_result(prob, theta, cov, s2, dof, status, half, basis, parts, form.name)
    penalty = math.nan if inflation is None else float(np.sum(inflation[2:]))
    return replace(fit, mount_law={form.law: 1.0}, nuisance_penalty=penalty)


def _status(
    theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, sub: FrfEstimate, f_top: float
) -> str:
    f, zeta = np.exp(theta[:2])
    if f > f_top:
        return "above_band"
    if f < float(sub.freqs_hz.min()):
        return "below_band"
    if np.median(sub.coherence) < LOW_COHERENCE:
        return "low_coherence"
    if theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        return "damping_at_bound"
    return "ok"


def identify_suspension(
    base: np.ndarray,
    equipment: np.ndarray,
    fs: float,
    band_hz: tuple[float, float],
    *,
    min_segments: int = MIN_SEGMENTS,
    max_bin_width_hz: float = MAX_BIN_WIDTH_HZ,
    correction: Callable[[np.ndarray], np.ndarray] | None = None,
    references: Sequence[np.ndarray] = (),
    warm: tuple[np.ndarray, float] | None = None,
    form: MountForm | None = None,
    laws: Sequence[str] = ("viscous",),
) -> FitResult:
    """Suspension frequency and damping of an equipment from time histories.

    Parameters
    ----------
    base : numpy.ndarray
        Car-body acceleration at the equipment's mounts (input), m/s^2; NaN = gap.
    equipment : numpy.ndarray
        Equipment acceleration in the same direction (output), m/s^2.
    fs : float
        Sample rate of both, Hz.
    band_hz : (float, float)
        Analysis band, Hz (e.g. 0.5-15).
    min_segments : int
        Welch segments the estimate must average; fixes the finest resolution.
    max_bin_width_hz : float
        Coarsest resolution, Hz.
    correction : callable, optional
        ``correction(freqs_hz)``: complex factor on the model, e.g. the
        :func:`base_motion_ratio` of a flexible car body.
    references : sequence of numpy.ndarray, optional
        Signals that drive the car body but carry neither sensor's noise (the
        bogie frames, same grid): the response is then estimated through them
        (:func:`~model.identify.estimate.reference_frf`), free of the bias the
        car-body sensor's noise gives H1.
    warm : (numpy.ndarray, float), optional
        ``(theta, bin_width_hz)`` of an earlier fit of the same pair: start there.
    form : MountForm, optional
        The model form (:mod:`~model.identify.mounts`); default ``"sdof"`` with ``correction``.
        A form with a node shift (``shifted``) is fitted with it and, at the
        same resolution, without it (:func:`_without_shift`); both enter the average.
    laws : sequence of str
        Mount laws fitted (each of :data:`~model.identify.mounts.MOUNT_LAWS`); with
        several, the result is their average weighted by the evidence
        (:func:`~model.identify.intervals.average_forms`), its interval widened
        by their spread.

    Returns
    -------
    FitResult
        See :func:`fit_transmissibility`. The resolution is refined (at most three
        passes) until the half-power bandwidth ``2 zeta f`` spans about
        :data:`BINS_PER_BANDWIDTH` bins, so the Hann window's smoothing does not
        bias the damping; when the record is too short for that, ``status`` is
        ``resolution_limited`` (the damping is then overestimated). ``failed``
        with ``status="too_short"`` when not even ``max_bin_width_hz`` gives
        ``min_segments`` segments.
    """
    n = min(np.size(base), np.size(equipment), *(np.size(r) for r in references))
    refs = [np.asarray(r, dtype=float)[:n] for r in references]
    form = form or MountForm(mean_ratio=correction)

    @lru_cache(maxsize=4)  # the last pass is solved again with the full intervals
    def estimate(bw: float) -> FrfEstimate:
        if refs:
            return reference_frf(refs, base[:n], equipment[:n], fs, bw, band_hz)
        return welch_frf([base[:n]], equipment[:n], fs, bw, band_hz)

    start_bw, start = (0.1, None) if warm is None else (warm[1], warm[0])
    fits = {}
    for law in laws:
        fits[law] = refine_resolution(
            lambda bw, start, full, law=law: fit_transmissibility(
                estimate(bw), None, start, full, form.with_law(law)
            ),
            n,
            fs,
            min_segments=min_segments,
            max_bin_width_hz=max_bin_width_hz,
            start_bin_width_hz=start_bw,
            start=start,
        )
        first = fits[law]
        if first.status in ("ok", "resolution_limited", "damping_at_bound"):
            start_bw, start = first.bin_width_hz, np.log([first.frequency_hz, first.damping_ratio])
        if form.shifted is not None and math.isfinite(first.frequency_hz):
            fits[f"{law}, no node shift"] = _without_shift(estimate, first, form.with_law(law))
    return average_forms(fits)


def _without_shift(
    estimate: Callable[[float], FrfEstimate], shifted: FitResult, form: MountForm
) -> FitResult:
    """``form`` without its node shift, fitted where the shifted fit ended (its estimate and status).

    The two enter the average over model forms
    (:func:`~model.identify.intervals.average_forms`): the shift costs its
    variance inflation (:func:`~model.identify.intervals.form_weights`; its
    correlation with ``f_n`` widens the interval), and its weight says how
    much the data show the model's node is wrong.
    """
    warm = np.log([shifted.frequency_hz, shifted.damping_ratio])
    plain = fit_transmissibility(
        estimate(shifted.bin_width_hz), None, warm, True, replace(form, shifted=None)
    )
    if plain.status == "ok" and shifted.status == "resolution_limited":
        plain = replace(plain, status="resolution_limited")
    return plain


def mount_line_point(vehicle: VehicleParams, eq: EquipmentParams, direction: Direction) -> Point:
    """The mean car-body displacement over an equipment's two mount lines (``x +- length/2``)."""
    half = eq.length_m / 2
    front = carbody_point(vehicle, eq.position_m - half, direction)
    back = carbody_point(vehicle, eq.position_m + half, direction)
    return (front + back) * 0.5


def base_motion_ratio(
    model: LinearModel,
    freqs_hz: np.ndarray,
    s_in: np.ndarray,
    inputs: Sequence[str],
    sensor: str | Point,
    mounts: Point,
) -> np.ndarray:
    """Factor between the equipment's true base motion and the car-body sensor, as H1 sees it.

    The equipment's translation follows the *mean* car-body motion over its
    mount lines, ``g``; the car-body sensor (at the centre of gravity) reads
    ``c``. A flexible car body makes them differ (a free-free mode's
    curvature: a few % for a 3 m equipment on a 25 m car body). With the
    bogie-frame inputs' cross-spectral matrix ``s_in`` (``(nf, q, q)``), the
    measured H1 (car body -> equipment) is ``T(f)`` times
    ``sum conj(c_a) g_b S_ab / sum conj(c_a) c_b S_ab``, returned ``(nf,)``.
    """
    c = frame_responses(model, freqs_hz, inputs, [sensor])[:, 0, :]
    g = frame_responses(model, freqs_hz, inputs, [mounts])[:, 0, :]
    return _weighted_ratio(c, g, s_in)


def _weighted_ratio(c: np.ndarray, g: np.ndarray, s_in: np.ndarray) -> np.ndarray:
    """``sum conj(c_a) g_b S_ab / sum conj(c_a) c_b S_ab`` per frequency (1 where it is 0/0)."""
    num = np.einsum("fa,fb,fab->f", np.conj(c), g, s_in)
    den = np.einsum("fa,fb,fab->f", np.conj(c), c, s_in)
    return np.where(np.abs(den) > 0, num / np.where(den == 0, 1, den), 1.0)


def shifted_line_ratios(
    model: LinearModel,
    vehicle: VehicleParams,
    eq: EquipmentParams,
    direction: Direction,
    inputs: Sequence[str],
    sensor_m: float,
    s_in: Callable[[np.ndarray], np.ndarray],
) -> Shifted:
    """The ``"mount_lines"`` ratios as functions of the modes' node shift (:mod:`.mounts`).

    ``B_mean`` and ``B_diff`` (:func:`base_motion_ratio` of the lines' mean and of
    their difference over ``2a``, to the car-body sensor at ``sensor_m``) with
    the car body's flexible mode shapes at the sensor and at the lines read at
    ``x - delta`` (the rigid motion at ``x``; ``x`` from the front end, so a
    positive ``delta_m`` moves the nodes towards the rear end): the model's response of each
    car-body coordinate to each frame is computed once per frequency grid,
    the ratios per shift from it. ``s_in(freqs_hz)`` gives the frames'
    cross-spectral matrix ``(nf, q, q)``.
    """
    beam = carbody_beam(vehicle, direction)
    modal = {beam.mode_coordinate(m) for m in beam.modes}
    keys = list(beam.point(eq.position_m).terms)
    x_lines = (eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2)

    def on(freqs_hz: np.ndarray) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
        s = s_in(freqs_hz)
        resp = frame_responses(model, freqs_hz, inputs, [Point({k: 1.0}) for k in keys])

        def at(x_m: float, delta_m: float) -> np.ndarray:
            rigid, shifted = beam.point(x_m).terms, beam.point(x_m - delta_m).terms
            coef = np.array([shifted[k] if k in modal else rigid[k] for k in keys])
            return np.einsum("k,fkq->fq", coef, resp)

        def ratios(delta_m: float) -> tuple[np.ndarray, np.ndarray]:
            c = at(sensor_m, delta_m)
            w1, w2 = at(x_lines[0], delta_m), at(x_lines[1], delta_m)
            return (
                _weighted_ratio(c, 0.5 * (w1 + w2), s),
                _weighted_ratio(c, (w2 - w1) / eq.length_m, s),
            )

        return ratios

    return on
