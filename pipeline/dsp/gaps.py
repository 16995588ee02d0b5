"""Gaps: stretches of finite samples in arrays where NaN marks a gap.

Gaps are NaN samples on a regular grid. Nothing in railvib interpolates across
a gap: a decimator restarts after it, a Welch segment touching it is skipped
and counted, a band-pass filters each finite stretch separately.
"""

from __future__ import annotations

import numpy as np


def finite_runs(x: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, stop)`` of the finite stretches of ``x``.

    Parameters
    ----------
    x : numpy.ndarray
        1-D samples; NaN or inf marks a gap.

    Returns
    -------
    list of (int, int)
        The stretches in order; empty when ``x`` has no finite sample.
    """
    arr = np.asarray(x)
    if arr.dtype.kind != "f":  # a float32 lane is tested as it is, without a float64 copy
        arr = arr.astype(np.float64)
    return true_runs(np.isfinite(arr))


def runs_with_flag(ok: np.ndarray) -> list[tuple[int, int, bool]]:
    """All stretches of equal ``ok`` value as ``(start, stop, value)``."""
    if ok.size == 0:
        return []
    if ok.all():  # the usual block: one reduction instead of a diff of the whole mask
        return [(0, int(ok.size), True)]
    edges = np.flatnonzero(np.diff(ok.astype(np.int8))) + 1
    bounds = np.concatenate(([0], edges, [ok.size]))
    return [(int(a), int(b), bool(ok[a])) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the True stretches of a boolean array, in order."""
    return [(a, b) for a, b, flag in runs_with_flag(mask) if flag]


def longest_run(ok: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``ok`` (the first of equals; needs a True)."""
    return max(true_runs(ok), key=lambda r: r[1] - r[0])


def finite_stretch(x: np.ndarray) -> np.ndarray:
    """The longest run of finite samples of ``x`` (empty when none)."""
    ok = np.isfinite(x)
    if ok.all():
        return x
    if not ok.any():
        return x[:0]
    i0, i1 = longest_run(ok)
    return x[i0:i1]
