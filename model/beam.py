"""Free-free Euler-Bernoulli beam: roots and mode shapes (seed Eq. 15, errata 1).

The roots ``l_i`` solve ``cosh(l) cos(l) = 1`` (``l_i ~ (2i + 1) pi / 2``), and

    Y_i(x) = cosh(b x) + cos(b x) - s_i (sinh(b x) + sin(b x)),   b = l_i / L,
    s_i = (cosh l_i - cos l_i) / (sinh l_i - sin l_i),

whose mean square over ``[0, L]`` is exactly 1, so the modal mass of every mode
is the beam's mass ``rho A L`` (the car body's ``m_c``). The end value is
``Y_i(0) = 2``; the shapes are evaluated in a form that stays accurate for high
orders (no cancellation of large ``cosh`` and ``sinh``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq


def _freq_eq(lam: float) -> float:
    # cos(l) - 1/cosh(l): same roots as cosh(l)cos(l) - 1, bounded for large l
    return math.cos(lam) - 1.0 / math.cosh(lam)


def free_free_roots(n: int) -> np.ndarray:
    """The first ``n`` positive roots of ``cosh(l) cos(l) = 1`` (rigid-body root 0 excluded).

    Parameters
    ----------
    n : int
        Number of roots, >= 0.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` float64 roots, accurate to ~1e-13: 4.7300407, 7.8532046, 10.9956078, ...
    """
    if n < 0:
        raise ValueError(f"{n=} must be >= 0")
    return _roots(n).copy()


@lru_cache(maxsize=64)
def _roots(n: int) -> np.ndarray:
    """:func:`free_free_roots`, computed once per ``n`` (every model assembly evaluates shapes)."""
    roots = np.empty(n)
    for i in range(1, n + 1):
        guess = (2 * i + 1) * math.pi / 2
        # the root lies within +-pi/4 of the guess (it converges to it exponentially)
        roots[i - 1] = brentq(_freq_eq, guess - math.pi / 4, guess + math.pi / 4, xtol=1e-15)
    roots.flags.writeable = False  # shared by every caller
    return roots


def _sigma_terms(lam: float) -> tuple[float, float]:
    """``(s, 1 - s)`` of Eq. 15, with ``1 - s`` computed without cancellation."""
    den = math.sinh(lam) - math.sin(lam)
    # 1 - s = (sinh l - cosh l - sin l + cos l) / den, with sinh - cosh = -exp(-l) exactly
    one_minus_s = (-math.exp(-lam) - math.sin(lam) + math.cos(lam)) / den
    return 1.0 - one_minus_s, one_minus_s


def mode_shape(order: int, x: np.ndarray | float, length: float) -> np.ndarray:
    """Free-free mode shape ``Y_order(x)`` of Eq. 15, mean square 1 over ``[0, length]``.

    Parameters
    ----------
    order : int
        Mode number ``i >= 1`` (1 = first bending, nodes near 0.224 L and 0.776 L).
    x : array_like
        Positions from the front end, m (``0 <= x <= length``).
    length : float
        Beam length, m.

    Returns
    -------
    numpy.ndarray
        Dimensionless shape values, same shape as ``x``; ``Y(0) = 2``.
    """
    if order < 1:
        raise ValueError(f"{order=} must be >= 1")
    lam = float(_roots(order)[-1])
    s, oms = _sigma_terms(lam)
    u = lam * np.asarray(x, dtype=float) / length
    # cosh(u) - s sinh(u) = (1 - s) e^u / 2 + (1 + s) e^-u / 2  (stable for large u)
    hyper = 0.5 * oms * np.exp(u) + 0.5 * (1.0 + s) * np.exp(-u)
    return hyper + np.cos(u) - s * np.sin(u)
