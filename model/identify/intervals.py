"""Confidence intervals of a fit: Jacobian, block jackknife, propagated nuisance parameters.

Part of :mod:`model.identify` (its docstring states the conventions and the
choice). All covariances are of the log parameters ``(ln f, ln zeta)``.

- :func:`model_derivative`: ``d h_model / d theta`` by central differences
  (the model's, not the whitened residuals', so any weighting reuses it).
- :func:`jackknife_cov`: delete-one-block jackknife over ``K`` contiguous
  groups of Welch segments (time blocks), each replicate refitted by one
  Gauss-Newton step from the full fit with its own re-estimated H1, error
  covariance and weights (Efron & Tibshirani, *An Introduction to the
  Bootstrap*, 1993, ch. 11; Kunsch 1989 for blocks of dependent data):
  ``cov = (K - 1) / K sum (theta_k - mean)(theta_k - mean)^T``.
- :func:`propagated_cov`: the first-order effect of nuisance parameters
  ``phi`` with covariance ``C_phi`` (the identified equipment in a car-body
  mode fit): ``A C_phi A^T``, ``A = -(J^T J)^-1 J^T J_phi``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

from .estimate import resampled
from .fitting import FitResult, Problem, make_problem

#: Time blocks of the jackknife (fewer when the estimate has under two segments per block).
JACKKNIFE_BLOCKS = 8
#: Fewest blocks for a jackknife; below it the Jacobian interval stands alone.
MIN_JACKKNIFE_BLOCKS = 4
#: Central-difference step in log parameters.
STEP = 1e-4


def model_derivative(predict: Callable[[np.ndarray], np.ndarray], theta: np.ndarray) -> np.ndarray:
    """``(p, nf, q)`` complex derivative of ``predict`` at ``theta`` (central differences)."""
    out = []
    for i in range(theta.size):
        d = np.zeros_like(theta)
        d[i] = STEP
        out.append((predict(theta + d) - predict(theta - d)) / (2 * STEP))
    return np.stack(out)


def _whitened_jacobian(prob: Problem, deriv: np.ndarray) -> np.ndarray:
    """``(m, p)`` real Jacobian of ``prob``'s whitened residuals from the model derivative."""
    return np.stack([prob.whiten(d) for d in deriv], axis=1)


def jackknife_cov(
    prob: Problem, theta: np.ndarray, deriv: np.ndarray, blocks: int = JACKKNIFE_BLOCKS
) -> tuple[np.ndarray | None, int]:
    """Delete-one-block jackknife covariance of ``theta`` and the blocks used (module docstring).

    ``prob``'s estimates must carry their segment spectra; ``(None, 0)`` when
    they do not or have fewer than ``2 *`` :data:`MIN_JACKKNIFE_BLOCKS` segments.
    """
    n = min(e.segments.shape[0] for e in prob.estimates)
    k = min(blocks, n // 2)
    if k < MIN_JACKKNIFE_BLOCKS:
        return None, 0
    model = prob.predict(theta)
    reps = []
    for b in range(k):
        ests = []
        for e in prob.estimates:
            keep = np.ones(e.segments.shape[0], bool)
            keep[np.array_split(np.arange(e.segments.shape[0]), k)[b]] = False
            r = resampled(e, keep)
            # a bin the replicate cannot estimate keeps the full estimate (and its weight)
            bad = ~np.isfinite(r.h).all(axis=1)
            ests.append(replace(r, h=np.where(bad[:, None], e.h, r.h), cov=np.where(
                bad[:, None, None], e.cov, r.cov)))  # fmt: skip
        sub = make_problem(ests, prob.predict)
        jac = _whitened_jacobian(sub, deriv)
        res = sub.whiten(model - sub.measured)
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        reps.append(theta + step)
    reps = np.array(reps)
    dev = reps - reps.mean(axis=0)
    return (k - 1) / k * (dev.T @ dev), k


def propagated_cov(
    prob: Problem,
    deriv: np.ndarray,
    nuisance_deriv: np.ndarray,
    nuisance_cov: np.ndarray,
) -> np.ndarray:
    """``A C_phi A^T`` (module docstring) for nuisance derivatives ``(r, nf, q)`` and ``C_phi (r, r)``."""
    jac = _whitened_jacobian(prob, deriv)
    jphi = _whitened_jacobian(prob, nuisance_deriv)
    a = -np.linalg.pinv(jac.T @ jac) @ (jac.T @ jphi)
    return a @ nuisance_cov @ a.T


#: ``nuisance(theta) -> (derivative (r, nf, q), covariance (r, r))`` of a fit's nuisance parameters.
Nuisance = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _row_bins(prob: Problem) -> list[np.ndarray]:
    """Per contiguous sequence of whitened residual rows (an estimate's real or imaginary parts), the row indices.

    Within a sequence consecutive rows are consecutive bins (``q`` rows per bin).
    """
    out, start = [], 0
    for est in prob.estimates:
        n = est.h.size
        out += [np.arange(start, start + n), np.arange(start + n, start + 2 * n)]
        start += 2 * n
    return out


def lack_of_fit_cov(prob: Problem, theta: np.ndarray, deriv: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West (HAC) sandwich covariance: residuals correlated along frequency inflate it.

    ``(J^T J)^-1 S (J^T J)^-1``, ``S = sum_seq sum_|l|<=L w_l sum_i g_i g_(i+l)^T``,
    ``g_i = J_i r_i``, Bartlett weights ``w_l = 1 - |l| / (L + 1)`` (Newey and
    West, *Econometrica* 55, 1987). With white residuals it is the usual
    ``s^2 (J^T J)^-1``; a model that misses the measurement's shape leaves
    residuals that run in long same-signed stretches along frequency, and the
    sandwich grows with that structure (the fit has fewer independent bins than
    it counts). Lags within an estimate's real (imaginary) sequence only.
    """
    jac = _whitened_jacobian(prob, deriv)
    res = prob.residuals(theta)
    g = jac * res[:, None]
    meat = np.zeros((jac.shape[1], jac.shape[1]))
    for rows in _row_bins(prob):
        gs = g[rows]
        meat += gs.T @ gs
        for lag in range(1, lags + 1):
            w = 1.0 - lag / (lags + 1.0)
            c = gs[:-lag].T @ gs[lag:]
            meat += w * (c + c.T)
    bread = np.linalg.pinv(jac.T @ jac)
    return bread @ meat @ bread * res.size / max(res.size - theta.size, 1)


def group_jackknife_cov(
    prob: Problem, theta: np.ndarray, deriv: np.ndarray, groups: list[np.ndarray]
) -> np.ndarray:
    """Linearised delete-one-group jackknife over groups of residual rows (e.g. one output each)."""
    jac = _whitened_jacobian(prob, deriv)
    res = prob.residuals(theta)
    reps = []
    for rows in groups:
        keep = np.ones(res.size, bool)
        keep[rows] = False
        step, *_ = np.linalg.lstsq(jac[keep], -res[keep], rcond=None)
        reps.append(theta + step)
    reps = np.array(reps)
    dev = reps - reps.mean(axis=0)
    k = len(groups)
    return (k - 1) / k * (dev.T @ dev)


#: Contiguous frequency blocks of the band jackknife.
BAND_BLOCKS = 6


def band_rows(prob: Problem, blocks: int = BAND_BLOCKS) -> list[np.ndarray]:
    """The whitened residual rows in each of ``blocks`` contiguous frequency bands (every estimate)."""
    freqs = []
    for est in prob.estimates:
        f = np.repeat(est.freqs_hz, est.h.shape[1])  # rows of a bin: one per input column
        freqs += [f, f]  # real parts, then imaginary parts
    row_f = np.concatenate(freqs)
    edges = np.quantile(row_f, np.linspace(0, 1, blocks + 1))
    idx = np.clip(np.searchsorted(edges, row_f, side="right") - 1, 0, blocks - 1)
    return [np.nonzero(idx == b)[0] for b in range(blocks) if np.any(idx == b)]


#: Fewest lags (bins) of the lack-of-fit sandwich: the Hann window's inter-bin correlation and beyond.
LACK_OF_FIT_LAGS = 4


def lack_of_fit_lags(prob: Problem, theta: np.ndarray) -> int:
    """Lags of the sandwich: the half-power bandwidth ``2 zeta f`` in bins (a misfit of the
    resonance's shape runs over about that many), at least :data:`LACK_OF_FIT_LAGS`,
    at most a third of the shortest estimate's bins."""
    f, zeta = np.exp(theta[:2])
    bins = 2 * zeta * f / prob.estimates[0].bin_width_hz
    most = max(LACK_OF_FIT_LAGS, min(e.freqs_hz.size for e in prob.estimates) // 3)
    return int(np.clip(round(bins), LACK_OF_FIT_LAGS, most))


def half_widths(
    prob: Problem,
    theta: np.ndarray,
    cov: np.ndarray,
    dof: int,
    nuisance: Nuisance | None = None,
) -> tuple[np.ndarray, str, dict[str, np.ndarray], np.ndarray]:
    """95 % half-widths of ``theta`` (log), their basis, each term's, and the variance inflation.

    The largest of the Jacobian interval (``noise``: Student t on ``dof``),
    the lack-of-fit sandwich (``lack_of_fit``, :func:`lack_of_fit_cov`), the
    block jackknife over time (``time_jackknife``, Student t on ``K - 1``) and
    the delete-one-band jackknife over :data:`BAND_BLOCKS` contiguous frequency
    bands (``band_jackknife``: a model whose form misses the measurement's
    shape fits one part of the band with other parameters than another; the
    bands' errors are nearly independent, so with a right model it estimates
    the noise's variance: it enters a parameter's half-width only where its
    variance exceeds the Jacobian's by the 95 % quantile of ``F(B - 1, dof)``,
    more spread than the noise explains, and is recorded in any case); with ``nuisance``, the
    propagated term (``propagated``) added in quadrature (``1.96`` sigma).

    The inflation (:func:`variance_inflation`) is, per parameter, the
    largest variance of the terms used over the noise model's, at least 1:
    the penalty of a nuisance in :func:`form_weights`.
    """
    from scipy import stats

    deriv = model_derivative(prob.predict, theta)
    sd = lambda c: np.sqrt(np.maximum(np.diag(c), 0.0))  # noqa: E731
    t95 = lambda n: float(stats.t.ppf(0.975, n))  # noqa: E731
    # each term used: its standard deviations (for the inflation) and its 95 % quantile
    sds = {"noise": sd(cov)}
    sds["lack_of_fit"] = sd(lack_of_fit_cov(prob, theta, deriv, lack_of_fit_lags(prob, theta)))
    quantile = {"noise": t95(dof), "lack_of_fit": t95(dof)}
    jk, k = jackknife_cov(prob, theta, deriv)
    if jk is not None:
        sds["time_jackknife"], quantile["time_jackknife"] = sd(jk), t95(k - 1)
    groups, band_sd = band_rows(prob), None
    if len(groups) >= MIN_JACKKNIFE_BLOCKS:
        band_sd = sd(group_jackknife_cov(prob, theta, deriv, groups))
        quantile["band_jackknife"] = t95(len(groups) - 1)
        gate = float(stats.f.ppf(0.95, len(groups) - 1, max(dof, 1)))
        evident = band_sd**2 > gate * sds["noise"] ** 2  # more spread than the noise explains
        sds["band_jackknife"] = np.where(evident, band_sd, 0.0)
    parts = {name: quantile[name] * s for name, s in sds.items()}
    half = np.max(np.stack(list(parts.values())), axis=0)
    if band_sd is not None:  # recorded whether or not it entered the half-width
        parts["band_jackknife"] = quantile["band_jackknife"] * band_sd
    basis = "max(" + ", ".join(parts) + ")"
    if nuisance is not None:
        n_deriv, n_cov = nuisance(theta)
        if n_cov.size:
            extra = 1.96 * sd(propagated_cov(prob, deriv, n_deriv, n_cov))
            parts["propagated"] = extra
            half = np.sqrt(half**2 + extra**2)
            basis += " + identified equipment propagated"
    return half, basis, parts, variance_inflation(sds)


def variance_inflation(sds: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per parameter, the largest variance of an interval's terms over the noise model's, at least 1.

    Parameters
    ----------
    sds : mapping of str to numpy.ndarray
        Each term's standard deviations of the parameters (log), without its
        quantile: ``noise`` (the Jacobian's, ``s^2 (J^T J)^-1``) and the
        robust estimates of the estimator's spread used in the interval (the
        lack-of-fit sandwich, the time jackknife, the band jackknife where its
        F gate passed, else 0).

    Returns
    -------
    numpy.ndarray
        ``max_t sd_t^2 / sd_noise^2`` over every term, the noise model's too
        (so at least 1: never sharper than the noise model); 1 where the
        noise model's variance is 0; NaN where a term is
        NaN (:func:`form_weights` then counts the parameter as 1). For a
        parameter uncorrelated with the others this is its term of
        Takeuchi's ``tr(J^-1 K)``.
    """
    noise_var = np.asarray(sds["noise"], float) ** 2
    var = np.max(np.stack([np.asarray(v, float) for v in sds.values()]), axis=0) ** 2
    return np.where(noise_var > 0, var / np.where(noise_var > 0, noise_var, 1.0), 1.0)


#: Widest 95 % half-width (log) at which a frequency counts as resolved (+-10 %).
MAX_FREQUENCY_HALF = float(np.log(1.10))
#: Widest 95 % half-width (log) at which a damping ratio counts as resolved (a factor 2).
MAX_DAMPING_HALF = float(np.log(2.0))
#: Statuses whose estimate sits at a bound of the search: its interval is open.
AT_BOUND = ("at_bound", "damping_at_bound")


def resolved(
    status: str,
    theta: np.ndarray,
    half: np.ndarray,
    band_hz: tuple[float, float],
    data: np.ndarray | None = None,
) -> tuple[str, np.ndarray]:
    """The status and half-widths after the checks of what the data cannot resolve.

    ``unresolved`` (both intervals open, ``inf``) when the frequency's 95 %
    interval of the data terms (``data``, :func:`data_half`; default ``half``)
    is wider than +-10 % or the damping's than a factor 2 (a mode at a
    node of every sensor, too little coherence), or when the half-power
    bandwidth ``2 zeta f`` exceeds the fitted band (``band_too_narrow``: the
    damping is open). At a bound the bounded parameter's interval is open
    (``at_bound``: both, ``damping_at_bound``: the damping).
    """
    half = np.array(half, dtype=float)
    f, zeta = np.exp(theta[:2])
    if status == "at_bound":
        return status, np.full(2, np.inf)
    if status == "damping_at_bound":
        half[1] = np.inf
        return status, half
    if status not in ("ok", "low_coherence", "resolution_limited"):
        return status, half
    check = half if data is None else np.asarray(data, dtype=float)
    if check[0] > MAX_FREQUENCY_HALF or check[1] > MAX_DAMPING_HALF:
        return "unresolved", np.full(2, np.inf)
    if 2 * zeta * f > band_hz[1] - band_hz[0]:
        half[1] = np.inf
        return "band_too_narrow", half
    return status, half


#: Statuses whose fits an average over model forms may use.
AVERAGED_STATUSES = ("ok", "resolution_limited", "damping_at_bound", "low_coherence")


def form_weights(fits: Mapping[str, FitResult]) -> dict[str, float]:
    """Evidence weights of fits of one estimate under different model forms.

    ``w_i ~ exp(-C_i / 2)``, ``C = chi2 / s2_min + 2 k``, with ``chi2 = 2 cost``
    the whitened residuals' sum of squares, ``s2_min`` the best fit's
    residual variance, floored at 1 (never sharper than the noise model; the
    error scale the data show), and ``k`` the fitted parameters: 2 for
    ``(ln f, ln zeta)`` in every form, plus each nuisance charged its
    variance inflation (:attr:`FitResult.nuisance_penalty`,
    :func:`variance_inflation`; its count when not known) instead of
    Akaike's 1. A penalty motivated by Takeuchi's criterion (TIC, penalty
    ``tr(J^-1 K)``): a nuisance that the data's own spread (lack of fit, time
    and band jackknife) shows to be far less determined than the noise model
    says costs that much more. It is not the full TIC (the largest of
    several estimates, floored at 1, marginal per parameter), and it exceeds
    1 even where the noise model holds: the band jackknife is not corrected
    for leverage, so a nuisance that one band alone determines (the node
    shift, near the mode) counts as poorly determined (docs: identification
    §3). Akaike weights: Burnham and Anderson, *Model Selection and
    Multimodel Inference*, 2002, sec. 2.9; TIC: Takeuchi 1976, discussed
    there too.
    """
    usable = {k: f for k, f in fits.items() if math.isfinite(f.cost)}
    if not usable:
        return {}
    best = min(usable.values(), key=lambda f: f.cost)
    scale = max(best.chi2_reduced, 1.0) if math.isfinite(best.chi2_reduced) else 1.0
    log_w = {k: -(f.cost - best.cost) / scale - _penalty(f) for k, f in usable.items()}
    # relative to the heaviest: a large penalty on the lowest cost cannot underflow all to 0/0
    top = max(log_w.values())
    raw = {k: math.exp(v - top) for k, v in log_w.items()}
    total = sum(raw.values())
    return {k: v / total for k, v in raw.items()}


def _penalty(fit: FitResult) -> float:
    """The nuisances' share of ``k`` in :func:`form_weights`."""
    return fit.nuisance.size if math.isnan(fit.nuisance_penalty) else fit.nuisance_penalty


def average_forms(fits: Mapping[str, FitResult]) -> FitResult:
    """One result from fits under several model forms (mount laws, node shift): Bayesian model averaging.

    ``theta = sum w_i theta_i`` in ``(ln f, ln zeta)``; the half-width is
    ``sqrt(within^2 + between^2)``, ``within = sum w_i half_i`` and ``between =
    1.96 sqrt(sum w_i (theta_i - theta)^2)`` (the spread between the forms,
    component ``model_form``; Hoeting et al., "Bayesian model averaging",
    *Statist. Sci.* 14, 1999). Weights: :func:`form_weights`, recorded summed per
    mount law (``mount_law``) and per model form (``form_weights``). The curves,
    the status and the nuisances are the heaviest form's; a form whose fit
    failed is left out.
    """
    ok = {k: f for k, f in fits.items() if f.status in AVERAGED_STATUSES}
    if len(ok) < 2:
        return next(iter(ok.values()), next(iter(fits.values())))
    w = form_weights(ok)
    best = ok[max(w, key=w.get)]
    thetas = {k: np.log([f.frequency_hz, f.damping_ratio]) for k, f in ok.items()}
    theta = sum(w[k] * thetas[k] for k in w)
    halves = {k: _half_of(f) for k, f in ok.items()}
    within = sum(w[k] * halves[k] for k in w)
    between = 1.96 * np.sqrt(sum(w[k] * (thetas[k] - theta) ** 2 for k in w))
    half = np.sqrt(within**2 + between**2)
    parts = {
        name: sum(w[k] * ok[k].components.get(name, np.zeros(2)) for k in w)
        for name in best.components
    }
    parts["model_form"] = between
    lo, hi = np.exp(theta - half), np.exp(theta + half)
    open_ = ~np.isfinite(half)
    cov_log = best.cov_log  # the data terms' (fitting.make_result): what is propagated
    return replace(
        best,
        frequency_hz=float(np.exp(theta[0])),
        damping_ratio=float(np.exp(theta[1])),
        frequency_ci95_hz=_bounds(lo[0], hi[0], open_[0]),
        damping_ratio_ci95=_bounds(lo[1], hi[1], open_[1]),
        components=parts,
        mount_law=_marginal(w, {k: f.mount_law or {k: 1.0} for k, f in ok.items()}),
        form_weights=_marginal(w, {k: {f.model_form: 1.0} for k, f in ok.items()}),
        cov_log=cov_log,
        ci_basis=best.ci_basis + f" + spread between model forms ({'; '.join(w)})",
    )


def _marginal(
    w: Mapping[str, float], labels: Mapping[str, Mapping[str, float]]
) -> dict[str, float]:
    """The weights ``w`` summed by label (each fit's labels weighted, e.g. its mount law)."""
    out: dict[str, float] = {}
    for k, wk in w.items():
        for label, share in labels[k].items():
            out[label] = out.get(label, 0.0) + wk * share
    return out


def _half_of(fit: FitResult) -> np.ndarray:
    """A fit's 95 % half-widths in ``(ln f, ln zeta)`` from its interval (inf where open)."""
    out = []
    for lo, hi in (fit.frequency_ci95_hz, fit.damping_ratio_ci95):
        ok = math.isfinite(lo) and math.isfinite(hi) and lo > 0
        out.append(0.5 * math.log(hi / lo) if ok else math.inf)
    return np.array(out)


def _bounds(lo: float, hi: float, open_: bool) -> tuple[float, float]:
    return (math.nan, math.nan) if open_ else (float(lo), float(hi))


def ci_components(fit: FitResult) -> dict[str, dict[str, list[float]]]:
    """``fit.json``'s ``ci_components``: each term's 95 % interval of the frequency and the damping.

    ``{term: {"frequency_hz": [lo, hi], "damping_ratio": [lo, hi]}}``, each
    ``exp(ln value -+ half)`` about the reported value (NaN where open); the
    reported interval combines them (:func:`half_widths`, :func:`average_forms`).
    """
    out = {}
    centre = np.log([fit.frequency_hz, fit.damping_ratio])
    for name, half in fit.components.items():
        h = np.asarray(half, float)
        h = np.where(np.isfinite(h), h, np.nan)  # an open term: NaN bounds (null in fit.json)
        with np.errstate(over="ignore"):  # a half-width past exp's range is an open bound too
            lo, hi = np.exp(centre - h), np.exp(centre + h)
        lo, hi = np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)
        out[name] = {
            "frequency_hz": [float(lo[0]), float(hi[0])],
            "damping_ratio": [float(lo[1]), float(hi[1])],
        }
    return out
