"""Channels on one time grid, and spans of it, for the fits.

The fits need their inputs and outputs sample for sample: :func:`aligned`
puts channels on the grid of the first one over their common span, and
:func:`time_slice` cuts a span (a hunting event) out of the aligned arrays.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.errors import InputError
from pipeline.types import Channel


def aligned(channels: list[Channel]) -> tuple[list[np.ndarray], float, float]:
    """The channels on a common grid: ``(arrays, rate_hz, t0_s)`` over their common span.

    Channels at the first channel's rate are cut to the common span; others are
    linearly interpolated onto its grid (NaN outside their own span).

    Parameters
    ----------
    channels : list of Channel
        At least one; the first sets the rate.

    Returns
    -------
    arrays : list of numpy.ndarray
        One per channel, equal lengths, the channels' units (SI).
    rate_hz : float
        The grid's sample rate, Hz.
    t0_s : float
        Time of the first sample, s since the start of the run.

    Raises
    ------
    InputError
        No channels, or channels that do not overlap in time.
    """
    if not channels:
        raise InputError("no channels to align")
    fs = channels[0].rate_hz
    t0 = max(c.t0_s for c in channels)
    t1 = min(c.t_end_s for c in channels)
    n = int(math.floor((t1 - t0) * fs + 1e-9)) + 1
    if n < 2:
        names = ", ".join(c.name for c in channels)
        raise InputError(f"channels {names} do not overlap in time")
    times = t0 + np.arange(n) / fs
    out = []
    for c in channels:
        if math.isclose(c.rate_hz, fs):
            i0 = int(round((t0 - c.t0_s) * fs))
            out.append(np.asarray(c.samples[i0 : i0 + n], dtype=float))
        else:
            out.append(np.interp(times, c.times_s, c.samples, left=np.nan, right=np.nan))
    return out, fs, t0


def time_slice(
    arrays: list[np.ndarray], fs: float, t0: float, a: float, b: float
) -> list[np.ndarray]:
    """The samples of aligned ``arrays`` from ``a`` to ``b`` (s, both included, clipped at 0).

    ``fs`` (Hz) and ``t0`` (s) are the grid of :func:`aligned`.
    """
    i0, i1 = max(0, int(round((a - t0) * fs))), max(0, int(round((b - t0) * fs)) + 1)
    return [x[i0:i1] for x in arrays]
