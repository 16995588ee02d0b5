"""Argument checks of the signal-processing functions: messages name the parameter and the value."""

from __future__ import annotations

import math

import numpy as np

from pipeline.errors import InputError


def as_1d(name: str, x: object) -> np.ndarray:
    """``x`` as a 1-D float64 array; :class:`InputError` naming ``name`` otherwise."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def as_1d_lane(name: str, x: object) -> np.ndarray:
    """``x`` as a 1-D array: a 1-D float32 one as it is, else :func:`as_1d`'s float64.

    For callers that take the lane's float32 samples to float64 a chunk or a
    batch at a time rather than as one whole-record copy.
    """
    arr = np.asarray(x)
    return arr if arr.dtype == np.float32 and arr.ndim == 1 else as_1d(name, x)


def check_rate(name: str, value: float) -> float:
    """``value`` as a positive finite rate in Hz; :class:`InputError` naming ``name`` otherwise."""
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name}={value!r} must be a positive finite rate in Hz")
    return v
