"""argparse value types shared by the commands: numbers with their bounds, in one place."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(
    what: str, *, minimum: float = 0.0, strict: bool = False, finite: bool = True
) -> Callable[[str], float]:
    """An argparse ``type`` for a number ``>= minimum`` (``> minimum`` when ``strict``).

    Parameters
    ----------
    what : str
        What the number is, for the error (``"seconds"``, ``"a speed factor"``).
    minimum : float
        The lower bound.
    strict : bool
        The bound itself is refused (a positive number: ``minimum=0, strict=True``).
    finite : bool
        Infinity is refused (``--lock-timeout inf`` waits for ever, so it allows it).

    NaN is always refused.
    """
    sign = ">" if strict else ">="
    bound = f"{what} {sign} {minimum:g}" + (", finite" if finite else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {bound}, got {text!r}") from None
        ok = value > minimum if strict else value >= minimum  # False for NaN
        if not ok or (finite and not math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {bound}, got {text!r}")
        return value

    return parse
