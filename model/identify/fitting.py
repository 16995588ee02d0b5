"""The generic bounded least-squares fit of a frequency and a damping ratio, and its intervals.

Part of :mod:`model.identify` (its docstring states the conventions).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy import linalg, optimize, stats

from .estimate import FrfEstimate, finest_bin_width

#: Damping ratio bounds of every fit.
ZETA_BOUNDS = (0.002, 0.6)


#: Segments a Welch estimate must average (whole-run suspension fits).
MIN_SEGMENTS = 15


#: Target half-power bandwidth ``2 zeta f`` in bins when the resolution is refined.
BINS_PER_BANDWIDTH = 16.0


#: Coarsest bin width used by the suspension fit, Hz.
MAX_BIN_WIDTH_HZ = 0.25


@dataclass(frozen=True)
class FitResult:
    """A frequency and damping ratio identified from a measured response.

    Attributes
    ----------
    frequency_hz, damping_ratio : float
        Identified values (NaN when the fit failed).
    frequency_ci95_hz, damping_ratio_ci95 : (float, float)
        95 % confidence intervals (module docstring).
    nrmse : float
        Coherence-weighted normalised rms error of the fit.
    chi2_reduced : float
        Residual variance of the whitened residuals (about 1 when the error model holds).
    status : str
        ``ok``, ``above_band`` (no resonance below the band's top: a rigid or stiff
        mount; ``frequency_hz`` is then a weak estimate and
        ``frequency_ci95_hz[0]`` a lower bound), ``below_band``,
        ``low_coherence``, ``damping_at_bound``, ``failed``.
    band_hz : (float, float)
        Band of the bins fitted, Hz.
    n_bins, n_segments : int
        Bins fitted and Welch segments averaged.
    bin_width_hz : float
        Resolution of the estimate fitted, Hz.
    freqs_hz, measured, model, coherence : numpy.ndarray
        The fitted curves: ``(nf,)`` or ``(nf, k)`` complex responses.
    ci_basis : str
        Which terms made the intervals (:mod:`~model.identify.intervals`).
    cov_log : numpy.ndarray
        ``(2, 2)`` covariance of ``(ln f, ln zeta)`` behind the intervals
        (``(half-width / 1.96)^2`` on the diagonal), for propagation; empty when failed.
    components : mapping of str to numpy.ndarray
        Each term of the intervals (:func:`~model.identify.intervals.half_widths`):
        its 95 % half-widths of ``(ln f, ln zeta)``.
    model_form : str
        ``"sdof"``, ``"mount_lines"`` (:mod:`~model.identify.mounts`) or ``"carbody_modal"`` (modes).
    mount_law : mapping of str to float
        The weight of each mount law the result averages (suspensions; empty for modes).
    form_weights : mapping of str to float
        The weight of each model form (``model_form``) the result averages
        (suspensions; empty for modes and single fits).
    cost : float
        Half the sum of squared whitened residuals at the solution.
    nuisance : numpy.ndarray
        The fit's further (log) parameters beyond ``(ln f, ln zeta)`` (modes: shape
        and rotation scales, :func:`model.identify.modes.fit_mode`).
    form_reason : str
        Why ``model_form`` was reported where there was a choice (modes:
        ``"lower_bic"``, or ``"other_form_unresolved"`` when the lower-BIC form
        could not resolve the mode and this one could; empty otherwise).
    nuisance_penalty : float
        The nuisances' penalty in a comparison of model forms: the sum of
        their variance inflations
        (:func:`~model.identify.intervals.variance_inflation`, a
        Takeuchi-motivated count); NaN when the intervals were not computed
        (their count is then used).
    """

    frequency_hz: float
    damping_ratio: float
    frequency_ci95_hz: tuple[float, float]
    damping_ratio_ci95: tuple[float, float]
    nrmse: float
    chi2_reduced: float
    status: str
    band_hz: tuple[float, float]
    n_bins: int
    n_segments: int
    bin_width_hz: float
    freqs_hz: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    measured: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    model: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    coherence: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    ci_basis: str = "jacobian"
    cov_log: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    components: Mapping[str, np.ndarray] = field(repr=False, default_factory=dict)
    model_form: str = "sdof"
    mount_law: Mapping[str, float] = field(default_factory=dict)
    form_weights: Mapping[str, float] = field(default_factory=dict)
    cost: float = math.nan
    nuisance: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    nuisance_penalty: float = math.nan
    form_reason: str = ""


def _frequency_whitener(bins: np.ndarray, rho: Sequence[float]) -> np.ndarray:
    """Banded lower Cholesky factor (``scipy.linalg.solve_banded`` layout) of the inter-bin correlation.

    The correlation of bins ``i, j`` is ``rho[|bin_i - bin_j|]`` (zero beyond
    ``len(rho)``), a banded matrix whose factor has the same band.
    """
    width = max(1, len(rho))
    table = np.zeros(width + 1)
    table[: len(rho)] = rho
    n = bins.size
    ab = np.zeros((width, n))
    band = np.zeros((width, n))  # upper band form: band[width - 1 + i - j, j] = R[i, j]
    for d in range(width):
        lags = np.abs(bins[d:] - bins[: n - d]) if d else np.zeros(n, dtype=int)
        band[width - 1 - d, d:] = table[np.minimum(lags, width)]
    upper = linalg.cholesky_banded(band, lower=False)
    for d in range(width):  # lower factor L = U^T in the solve_banded (d, 0) layout
        ab[d, : n - d] = upper[width - 1 - d, d:]
    return ab


def _bin_whiteners(cov: np.ndarray) -> np.ndarray:
    """Inverse Cholesky factors ``(nf, q, q)`` of per-bin error covariances (scaled to unit variance)."""
    chol = np.linalg.cholesky(cov / 2.0)  # real and imaginary parts each carry half
    return np.linalg.inv(chol)


@dataclass(frozen=True)
class Problem:
    """Whitened complex residuals of a model ``h(theta) (nf, k, q)`` against estimates."""

    estimates: tuple[FrfEstimate, ...]
    predict: Callable[[np.ndarray], np.ndarray]  # theta -> (nf_total, q) stacked over estimates
    w_bin: np.ndarray  # (nf_total, q, q)
    w_freq: tuple[np.ndarray, ...]  # Cholesky factors per estimate
    measured: np.ndarray  # (nf_total, q)

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        return self.whiten(self.predict(theta) - self.measured)

    def whiten(self, err: np.ndarray) -> np.ndarray:
        """Whitened real residual vector of complex errors ``(nf_total, q)`` on the problem's bins."""
        e = np.einsum("fab,fb->fa", self.w_bin, err)
        out, start = [], 0
        for ab in self.w_freq:
            stop = start + ab.shape[1]
            block = linalg.solve_banded((ab.shape[0] - 1, 0), ab, e[start:stop])
            out += [block.real.ravel(), block.imag.ravel()]
            start = stop
        return np.concatenate(out)


def make_problem(estimates: Sequence[FrfEstimate], predict: Callable) -> Problem:
    return Problem(
        estimates=tuple(estimates),
        predict=predict,
        w_bin=np.concatenate([_bin_whiteners(e.cov) for e in estimates]),
        w_freq=tuple(_frequency_whitener(e.bin_index, e.bin_correlation) for e in estimates),
        measured=np.concatenate([e.h for e in estimates]),
    )


class Residuals(Protocol):
    """Anything with whitened residuals at ``theta`` (a :class:`Problem`, a
    :class:`~model.identify.projection.Projected`)."""

    def residuals(self, theta: np.ndarray) -> np.ndarray: ...


def solve(
    prob: Residuals,
    starts: Sequence[np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    n_linear: int = 0,
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Bounded least squares from the best of several starts: ``(theta, cov, s2, dof)`` (log).

    The starts are ranked by their cost and only the best is iterated (one
    solve, not one per start: the costs differ by orders of magnitude between
    a damping start in the right decade and one outside it). ``n_linear``:
    coefficients ``prob`` eliminates per evaluation (variable projection,
    :class:`~model.identify.projection.Projected`); they count against the
    residual variance's degrees of freedom, ``m - p - n_linear``, and ``cov``
    is then the projected problem's (``theta``'s marginal covariance with the
    coefficients free, to first order).
    """
    starts = [np.clip(x0, lower + 1e-9, upper - 1e-9) for x0 in starts]
    costs = [float(np.sum(prob.residuals(x0) ** 2)) if len(starts) > 1 else 0.0 for x0 in starts]
    x0 = starts[int(np.argmin(costs))]
    best = optimize.least_squares(
        prob.residuals, x0, bounds=(lower, upper), x_scale=0.1, xtol=1e-6, ftol=1e-6
    )
    m, p = best.fun.size, best.x.size
    dof = max(m - p - n_linear, 1)
    s2 = 2.0 * best.cost / dof
    jtj = best.jac.T @ best.jac
    cov = s2 * np.linalg.pinv(jtj)
    return best.x, cov, s2, dof


#: Interval terms that measure what the data resolve (noise, its structure over time and
#: frequency, the identified equipment's); the others (:data:`MODEL_FORM_TERMS`) widen an
#: interval but do not open it.
DATA_TERMS = ("noise", "lack_of_fit", "time_jackknife")
#: Interval terms of the model's form: the spread over frequency bands and between forms.
MODEL_FORM_TERMS = ("band_jackknife", "model_form")


def data_half(parts: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """The half-widths of the data terms alone (:data:`DATA_TERMS`, ``propagated`` in quadrature)."""
    terms = [np.asarray(parts[k], float) for k in DATA_TERMS if k in parts]
    if not terms:
        return None
    half = np.max(np.stack(terms), axis=0)
    if "propagated" in parts:
        half = np.sqrt(half**2 + np.asarray(parts["propagated"], float) ** 2)
    return half


def make_result(
    prob: Problem,
    theta: np.ndarray,
    cov: np.ndarray,
    s2: float,
    dof: int,
    status: str,
    half: np.ndarray | None = None,
    basis: str = "jacobian",
    components: Mapping[str, np.ndarray] | None = None,
    model_form: str = "sdof",
) -> FitResult:
    """The :class:`FitResult` at ``theta``; 95 % half-widths ``half`` (log) or Student t on ``cov``."""
    model = prob.predict(theta)
    cost = 0.5 * float(np.sum(prob.whiten(model - prob.measured) ** 2))
    nuisance = np.array(theta[2:], dtype=float)
    theta, cov = theta[:2], cov[:2, :2]  # (ln f, ln zeta); further parameters are nuisances
    if half is None:
        half = float(stats.t.ppf(0.975, dof)) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    half = np.asarray(half, dtype=float)[:2]
    open_ = ~np.isfinite(half)  # an interval the data cannot bound: null bounds
    lo = np.where(open_, np.nan, np.exp(np.clip(theta - half, -700, 700)))
    hi = np.where(open_, np.nan, np.exp(np.clip(theta + half, -700, 700)))
    # propagated into other fits (the mode's): the data terms' spread, not the model-form terms'
    stat = data_half({k: np.asarray(v, float)[:2] for k, v in (components or {}).items()})
    stat = half if stat is None else np.where(np.isfinite(half), np.minimum(stat, half), half)
    cov_log = cov.copy()
    cov_log[np.diag_indices(2)] = np.maximum(np.diag(cov), (np.where(open_, 0, stat) / 1.96) ** 2)
    coh = np.concatenate([e.coherence for e in prob.estimates])
    freqs = np.concatenate([e.freqs_hz for e in prob.estimates])
    num = np.sum(coh[:, None] * np.abs(model - prob.measured) ** 2)
    den = np.sum(coh[:, None] * np.abs(prob.measured) ** 2)
    return FitResult(
        frequency_hz=float(np.exp(theta[0])),
        damping_ratio=float(np.exp(theta[1])),
        frequency_ci95_hz=(float(lo[0]), float(hi[0])),
        damping_ratio_ci95=(float(lo[1]), float(hi[1])),
        nrmse=float(math.sqrt(num / den)) if den > 0 else math.nan,
        chi2_reduced=float(s2),
        status=status,
        band_hz=(float(freqs.min()), float(freqs.max())),
        n_bins=int(freqs.size),
        n_segments=int(min(e.n_segments for e in prob.estimates)),
        bin_width_hz=float(prob.estimates[0].bin_width_hz),
        freqs_hz=freqs,
        measured=prob.measured,
        model=model,
        coherence=coh,
        ci_basis=basis,
        cov_log=cov_log,
        components={k: np.asarray(v, float)[:2] for k, v in (components or {}).items()},
        model_form=model_form,
        cost=cost,
        nuisance=nuisance,
    )


def failed_fit(
    reason: str = "failed", band_hz: tuple[float, float] = (math.nan, math.nan)
) -> FitResult:
    """A :class:`FitResult` of NaNs with ``status`` set to ``reason``."""
    nan2 = (math.nan, math.nan)
    return FitResult(
        math.nan, math.nan, nan2, nan2, math.nan, math.nan, reason, band_hz, 0, 0, math.nan
    )


def refine_resolution(
    fit_at: Callable[[float, np.ndarray | None, bool], FitResult],
    n_samples: int,
    fs: float,
    *,
    min_segments: int = MIN_SEGMENTS,
    max_bin_width_hz: float = MAX_BIN_WIDTH_HZ,
    start_bin_width_hz: float = 0.1,
    start: np.ndarray | None = None,
) -> FitResult:
    """Fit at a resolution matched to the identified damping (at most four passes).

    ``fit_at(bin_width_hz, start, intervals)`` estimates and fits, ``start``
    the previous pass's ``(ln f, ln zeta)`` (None on the first: the fit's own
    multi-start), so a refinement costs one warm-started solve; the next bin
    width is ``2 zeta f /`` :data:`BINS_PER_BANDWIDTH`, clipped to what
    ``n_samples`` allow with ``min_segments`` segments and to
    ``max_bin_width_hz``, until it changes by less than 10 %. The passes use
    the Jacobian intervals; the last is solved again from its own solution
    with ``intervals=True`` (the full intervals of
    :mod:`~model.identify.intervals`, computed once). ``start`` (with
    ``start_bin_width_hz``) warm-starts the first pass too, e.g. from an
    earlier fit of the same run. ``status`` becomes ``resolution_limited``
    when the record is too short for the target resolution, ``too_short``
    when not even ``max_bin_width_hz`` gives ``min_segments`` segments.
    """
    bw_min = finest_bin_width(n_samples, fs, min_segments)
    if bw_min > max_bin_width_hz:
        return failed_fit("too_short")
    bw = float(np.clip(start_bin_width_hz, bw_min, max_bin_width_hz))
    fit, target = failed_fit(), bw
    for _ in range(4):
        fit = fit_at(bw, start, False)
        if fit.status not in ("ok", "damping_at_bound"):
            break
        target = 2 * fit.damping_ratio * fit.frequency_hz / BINS_PER_BANDWIDTH
        new = float(np.clip(target, bw_min, max_bin_width_hz))
        if abs(math.log(new / bw)) < math.log(1.1):
            break
        bw, start = new, np.log([fit.frequency_hz, fit.damping_ratio])
    if math.isfinite(fit.frequency_hz) and math.isfinite(fit.damping_ratio):
        fit = fit_at(bw, np.log([fit.frequency_hz, fit.damping_ratio]), True)
    if fit.status == "ok" and target < 0.8 * bw_min:
        fit = replace(fit, status="resolution_limited")
    return fit
