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


def check_rate(name: str, value: float) -> float:
    """``value`` as a positive finite rate in Hz; :class:`InputError` naming ``name`` otherwise."""
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name}={value!r} must be a positive finite rate in Hz")
    return v
