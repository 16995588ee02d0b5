"""Variable projection of the parameters a car-body mode model is linear in.

Part of :mod:`model.identify` (its docstring states the conventions).

A mode fit's prediction at output ``j`` is ``R_j(phi) + sum_l beta_jl C_jl(phi)``:
the rigid part ``R_j`` and, linear in ``beta``, the mode's term (its shape
scale ``s_j``, :func:`model.identify.modes.fit_mode`) and any further columns
(the higher modes' background). The weighted residual is then linear in
``beta`` for fixed nonlinear parameters ``phi`` (the mode's frequency and
damping, the equipment's scales), so the best ``beta`` is one small
least-squares solve per output and evaluation, and the search runs over
``phi`` alone (Golub and Pereyra, *SIAM J. Numer. Anal.* 10, 1973; *Inverse
Problems* 19, 2003). Each column's coefficient is held within its bounds
(projected onto them when the unconstrained solve leaves them).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .fitting import Problem

#: ``phi -> (rigid (nf_total, q), columns [(nf_total, q)])`` stacked over the estimates: column
#: ``k`` holds term ``k`` at every output, its coefficient one per output (estimate).
Split = Callable[[np.ndarray], tuple[np.ndarray, list[np.ndarray]]]


@dataclass(frozen=True)
class Projected:
    """The residuals of ``prob`` with each output's linear coefficients eliminated.

    ``split(phi)`` gives the rigid prediction and the columns that vary with
    ``phi``; ``static`` further columns that do not (whitened once);
    ``lower``/``upper`` ``(n_out, n_columns)`` the coefficients' bounds, the
    varying columns first.
    """

    prob: Problem
    split: Split
    lower: np.ndarray
    upper: np.ndarray
    static: tuple[np.ndarray, ...] = ()
    _white: list = field(default_factory=list, repr=False)

    def _rows(self) -> list[slice]:
        out, start = [], 0
        for e in self.prob.estimates:
            out.append(slice(start, start + 2 * e.h.size))
            start += 2 * e.h.size
        return out

    def solution(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residuals at ``phi`` with the best coefficients, and those ``(n_out, n_columns)``."""
        rigid, cols = self.split(phi)
        if not self._white:
            self._white.extend(self.prob.whiten(c) for c in self.static)
        white = [self.prob.whiten(c) for c in cols] + self._white
        res = self.prob.whiten(rigid - self.prob.measured)
        betas = np.zeros((len(self._rows()), len(white)))
        for j, rows in enumerate(self._rows()):
            a = np.stack([w[rows] for w in white], axis=1)
            betas[j] = _bounded_lstsq(a, -res[rows], self.lower[j], self.upper[j])
            res[rows] += a @ betas[j]
        return res, betas

    def residuals(self, phi: np.ndarray) -> np.ndarray:
        """Whitened residuals at ``phi`` with the best coefficients."""
        return self.solution(phi)[0]


def _bounded_lstsq(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``argmin |a x - b|`` within ``[lo, hi]``: the free solve, then the coefficients that leave
    their bounds held there and the others solved again (exact with one bounded coefficient).

    A column the output does not see (all zero: at a node) is held at its neutral value
    (1 for a scale, positive bounds; else 0).
    """
    gram, rhs = a.T @ a, a.T @ b
    x = np.where(lo > 0, np.clip(1.0, lo, hi), np.clip(0.0, lo, hi))
    free = np.diag(gram) > 0
    for _ in range(a.shape[1]):
        if not np.any(free):
            break
        held = ~free
        sol, *_ = np.linalg.lstsq(
            gram[np.ix_(free, free)], rhs[free] - gram[np.ix_(free, held)] @ x[held], rcond=None
        )
        x[free] = sol
        out = free & ((x < lo) | (x > hi))
        if not np.any(out):
            break
        x = np.clip(x, lo, hi)
        free &= ~out
    return x
