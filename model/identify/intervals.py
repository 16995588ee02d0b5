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

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .estimate import resampled
from .fitting import Problem, make_problem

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


def half_widths(
    prob: Problem,
    theta: np.ndarray,
    cov: np.ndarray,
    dof: int,
    nuisance: Nuisance | None = None,
) -> tuple[np.ndarray, str]:
    """95 % half-widths of ``theta`` (log parameters) and the terms that made them.

    The larger of the Jacobian interval (Student t on ``dof``) and the block
    jackknife's (Student t on ``K - 1``), per parameter; with ``nuisance``, the
    propagated term added in quadrature (``1.96`` sigma).
    """
    from scipy import stats

    deriv = model_derivative(prob.predict, theta)
    half = float(stats.t.ppf(0.975, dof)) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    basis = "Jacobian"
    jk, k = jackknife_cov(prob, theta, deriv)
    if jk is not None:
        half = np.maximum(half, float(stats.t.ppf(0.975, k - 1)) * np.sqrt(np.diag(jk)))
        basis = f"max(Jacobian, jackknife over {k} time blocks)"
    if nuisance is not None:
        n_deriv, n_cov = nuisance(theta)
        if n_cov.size:
            extra = np.diag(propagated_cov(prob, deriv, n_deriv, n_cov))
            half = np.sqrt(half**2 + 1.96**2 * np.maximum(extra, 0.0))
            basis += " + identified equipment propagated"
    return half, basis


#: Widest 95 % half-width (log) at which a frequency counts as resolved (+-10 %).
MAX_FREQUENCY_HALF = float(np.log(1.10))
#: Widest 95 % half-width (log) at which a damping ratio counts as resolved (a factor 2).
MAX_DAMPING_HALF = float(np.log(2.0))
#: Statuses whose estimate sits at a bound of the search: its interval is open.
AT_BOUND = ("at_bound", "damping_at_bound")


def resolved(
    status: str, theta: np.ndarray, half: np.ndarray, band_hz: tuple[float, float]
) -> tuple[str, np.ndarray]:
    """The status and half-widths after the checks of what the data cannot resolve.

    ``unresolved`` (both intervals open, ``inf``) when the frequency's 95 %
    interval is wider than +-10 % or the damping's than a factor 2 (a mode at a
    node of every sensor, too little coherence), or when the half-power
    bandwidth ``2 zeta f`` exceeds the fitted band (``band_too_narrow``: the
    damping is open). At a bound the bounded parameter's interval is open
    (``at_bound``: both, ``damping_at_bound``: the damping).
    """
    half = np.array(half, dtype=float)
    f, zeta = np.exp(theta)
    if status == "at_bound":
        return status, np.full(2, np.inf)
    if status == "damping_at_bound":
        half[1] = np.inf
        return status, half
    if status not in ("ok", "low_coherence", "resolution_limited"):
        return status, half
    if half[0] > MAX_FREQUENCY_HALF or half[1] > MAX_DAMPING_HALF:
        return "unresolved", np.full(2, np.inf)
    if 2 * zeta * f > band_hz[1] - band_hz[0]:
        half[1] = np.inf
        return "band_too_narrow", half
    return status, half
