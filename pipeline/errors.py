"""The error vocabulary of railvib.

:class:`InputError` is bad input (a file, a channel, a config key): the CLI
prints ``railvib: error: <message>`` and exits 2. Anything else escaping a
command is an internal error (exit 1). Messages name the file, channel or key
at fault and, where there is one, the value and what was expected.
"""

from __future__ import annotations

import math

import numpy as np


class InputError(Exception):
    """Bad input or usage: exit 2 with one line naming the file, channel or key."""


class ConfigError(InputError):
    """A config file that does not parse or validate."""


class IngestError(InputError):
    """A data file that cannot be read as a run."""


def check_option(name: str, value: object, allowed: tuple[object, ...]) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise InputError(f"{name}={value!r} must be one of {', '.join(map(repr, allowed))}")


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
