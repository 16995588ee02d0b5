"""Strict checks of the MCAP fields the reader takes: batch timing, header stamps, samples.

A decoded message comes from a logger, a bridge or a hand-written script; its
fields are checked before they size an array or time a sample. Each check
raises :class:`FieldError` naming the field (a dotted path) and what was
wrong; the reader adds the file and the topic. The rules:

- ``t0_ns`` (time of a batch's first sample, ns): an integer within int64
  (not a bool, a float, a string or null);
- ``rate_hz`` (samples per second of a batch): a finite real number within
  [:data:`MIN_RATE_HZ`, :data:`MAX_RATE_HZ`] (not a bool, a string or null);
- a batch's last sample time ``t0_ns + (n - 1) * 1e9 / rate_hz`` within int64;
- ``header.stamp`` (or ``timestamp``), when present: an object with integer
  ``sec`` and ``nanosec`` (or ``nsec``/``nanos``) parts;
- samples: numbers or null (a missing sample, NaN); booleans, strings and
  nested arrays are refused, never read as 1.0 or "1.5".
"""

from __future__ import annotations

import math
import numbers

import numpy as np

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
MIN_RATE_HZ = 1e-6  # one sample in 11.6 days: slower is not a batch of samples
MAX_RATE_HZ = 1e9  # one sample per ns: the times' own resolution


#: What an absent field reads as (distinct from a JSON null).
MISSING = object()


class FieldError(Exception):
    """A message field that cannot be read: ``field`` (dotted path) and ``reason``."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"field {field!r} {reason}")
        self.field = field
        self.reason = reason


def describe(value: object) -> str:
    """How a bad value is described: ``null``, ``a bool``, ``a string 'x'``, ``a float 1.5``."""
    if value is None:
        return "null"
    if isinstance(value, bool | np.bool_):
        return f"a bool ({value})"
    if isinstance(value, str | bytes):
        return f"a string ({str(value)[:40]!r})"
    if isinstance(value, list | tuple | dict):
        return f"a {type(value).__name__}"
    return f"{value!r:.40}"


def is_integer(value: object) -> bool:
    """True for Python and numpy integers, False for bools."""
    if type(value) is int:  # the common case, without the slow ABC check
        return True
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def is_real(value: object) -> bool:
    """True for Python and numpy integers and floats, False for bools."""
    if type(value) is float or type(value) is int:  # the common cases, without the ABC check
        return True
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def check_t0_ns(value: object, field: str = "t0_ns") -> int:
    """A batch's ``t0_ns``, ns; :class:`FieldError` unless an integer within int64."""
    if type(value) is not int and not is_integer(value):  # the type test first: fast
        raise FieldError(field, f"must be an integer number of ns, got {describe(value)}")
    t0 = int(value)
    if not INT64_MIN <= t0 <= INT64_MAX:
        raise FieldError(field, f"= {t0} is beyond the int64 range of ns times")
    return t0


def check_rate_hz(value: object, field: str = "rate_hz") -> float:
    """A batch's ``rate_hz``, Hz; :class:`FieldError` unless finite and in range."""
    if type(value) is not float and not is_real(value):  # the type test first: fast
        raise FieldError(field, f"must be a number of samples per second, got {describe(value)}")
    rate = float(value)
    if not math.isfinite(rate) or not MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
        raise FieldError(
            field, f"= {rate:g} must be positive, between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz"
        )
    return rate


def check_batch_end(t0: int, rate: float, n: int, field: str = "t0_ns") -> None:
    """:class:`FieldError` when a batch of ``n`` samples would end beyond int64 ns."""
    end = t0 + max(n - 1, 0) * 1e9 / rate
    if not INT64_MIN <= end <= INT64_MAX:
        raise FieldError(field, f"= {t0} with {n} samples at {rate:g} Hz ends beyond int64 ns")


def check_stamp(stamp: object, field: str, sec: object, nsec: object) -> int:
    """A ``header.stamp`` of parts ``sec``, ``nsec`` (:data:`MISSING` when absent), as ns."""
    if stamp is None:
        raise FieldError(field, "is null (expected sec and nanosec)")
    for part, value in (("sec", sec), ("nanosec", nsec)):
        if value is MISSING:
            raise FieldError(f"{field}.{part}", "is missing")
        if not is_integer(value):
            raise FieldError(f"{field}.{part}", f"must be an integer, got {describe(value)}")
    t = int(sec) * 1_000_000_000 + int(nsec)
    if not INT64_MIN <= t <= INT64_MAX:
        raise FieldError(field, f"= {t} ns is beyond the int64 range")
    return t


def check_scalar(value: object, field: str) -> float:
    """A scalar sample as float; null is a missing sample (NaN); bools and strings refused."""
    if value is None:
        return math.nan
    if not is_real(value):
        raise FieldError(field, f"must be a number, got {describe(value)}")
    try:
        return float(value)
    except OverflowError:  # an integer beyond the float range
        raise FieldError(field, f"= {value:.40} is beyond the float range") from None


_JSON_SAMPLES = list[float | None]  # what msgspec.convert checks a JSON array against


def check_samples(value: object, field: str) -> np.ndarray:
    """A batch's samples as float64 (null as NaN); :class:`FieldError` on any other element.

    JSON arrays (lists) are checked by :func:`msgspec.convert`, C speed and
    strict (a bool is not a number); protobuf and CDR sequences are typed by
    their schema and need only their dtype checked.
    """
    if isinstance(value, list):
        import msgspec

        try:
            items = msgspec.convert(value, _JSON_SAMPLES, strict=True)
        except msgspec.ValidationError as exc:
            where = str(exc).rpartition(" - at `$")[2].rstrip("`")
            what = str(exc).partition(" - at ")[0]
            raise FieldError(f"{field}{where}", f"holds a non-number: {what}") from None
        return np.asarray(items, dtype=np.float64)
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise FieldError(field, f"must be a 1-D array of numbers, got shape {arr.shape}")
    if arr.dtype.kind not in "fiu":
        raise FieldError(field, f"must hold numbers, got {arr.dtype} elements")
    return arr.astype(np.float64, copy=False)
