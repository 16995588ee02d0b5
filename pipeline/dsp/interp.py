"""Irregular samples onto a regular grid: local cubic (4-point Lagrange) interpolation.

Phones and loggers without a hardware clock stamp their samples irregularly;
the wide lane needs them on a regular grid. Linear interpolation between
neighbours is a low-pass: at the midpoint between samples ``h`` apart its gain
is ``cos(pi f h)``, 0.44 dB down at ``f h = 0.1`` (50 Hz of a 500 Hz stream).
The cubic through the four samples around each grid point (Lagrange on the
actual, irregular sample times) is exact for polynomials up to degree 3; its
midpoint gain on a regular stream is ``(9 cos(pi f h) - cos(3 pi f h)) / 8``,
within :data:`VALID_LOSS_DB` up to ``f h =`` :data:`CUBIC_VALID_FRACTION`
(0.135 against linear's 0.048): the band the quality table states as valid.

Next to a gap (an interval wider than ``max_step`` nominal intervals, which
stays a gap) and at the ends of what is known, the cubic's outer nodes are
missing and the interval is interpolated linearly.
"""

from __future__ import annotations

import numpy as np

#: Loss at the edge of the band called valid, dB.
VALID_LOSS_DB = 0.1
#: ``f * h`` at which the cubic's worst-case (midpoint) loss reaches :data:`VALID_LOSS_DB`.
CUBIC_VALID_FRACTION = 0.1351
#: The same for linear interpolation (``cos(pi f h)``).
LINEAR_VALID_FRACTION = 0.0482


def cubic_at(k: np.ndarray, v: np.ndarray, g: np.ndarray, max_step: float) -> np.ndarray:
    """Values at positions ``g`` of the samples ``v`` at increasing positions ``k``.

    Parameters
    ----------
    k, v : numpy.ndarray
        Sample positions (in grid intervals, strictly increasing) and values.
    g : numpy.ndarray
        Where to interpolate, within ``[k[0], k[-1]]``.
    max_step : float
        An interval wider than this is a gap: the grid points inside it are NaN.

    Returns
    -------
    numpy.ndarray
        Cubic through the four samples around each point, linear where the
        outer ones are missing or beyond a gap, NaN strictly inside a gap (a
        sample at either end of a gap keeps its value).
    """
    n = k.size
    j = np.clip(np.searchsorted(k, g, side="right") - 1, 0, max(n - 2, 0))
    if n < 2:
        return np.where(g == k[0], v[0], np.nan) if n else np.full(g.size, np.nan)
    h = np.diff(k)
    wide = h > max_step
    x0, x1 = k[j], k[j + 1]
    lin = v[j] + (v[j + 1] - v[j]) * ((g - x0) / (x1 - x0))
    # a point on either end of a gap is a sample, not the gap (the last node ends its interval)
    out = np.where(wide[j] & (g != x0) & (g != x1), np.nan, lin)
    # the cubic where both outer nodes exist and no interval of the four is a gap
    ok = (j >= 1) & (j + 2 <= n - 1)
    ok &= ~wide[np.clip(j - 1, 0, n - 2)] & ~wide[j] & ~wide[np.clip(j + 1, 0, n - 2)]
    if ok.any():
        jj, x = j[ok], g[ok]
        nodes = [k[jj - 1], k[jj], k[jj + 1], k[jj + 2]]
        vals = [v[jj - 1], v[jj], v[jj + 1], v[jj + 2]]
        acc = np.zeros(x.size)
        for a in range(4):
            w = np.ones(x.size)
            for b in range(4):
                if b != a:
                    w *= (x - nodes[b]) / (nodes[a] - nodes[b])
            acc += w * vals[a]
        out[ok] = acc
    return out


def valid_band_hz(steps_s: np.ndarray) -> float:
    """The band the cubic keeps within :data:`VALID_LOSS_DB`, for samples ``steps_s`` apart, Hz.

    Taken at the median step: half the intervals are shorter (better), half
    longer.
    """
    h = float(np.median(steps_s)) if steps_s.size else np.nan
    return CUBIC_VALID_FRACTION / h if h > 0 else np.nan
