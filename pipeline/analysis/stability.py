"""Running-stability diagnostics of hunting events: equivalent conicity and the stability margin.

Equivalent conicity (Klingel's free wheelset, inverted)
    A free wheelset of conicity ``lambda``, rolling radius ``r0`` and contact
    half distance ``b0`` sways with the kinematic wavelength
    ``L = 2 pi sqrt(r0 b0 / lambda)``, so at speed ``v`` it hunts at
    ``f = v / L``. From a measured hunting frequency ``f`` at speed ``v``:
    ``lambda = r0 b0 (2 pi f / v)^2`` and ``L = v / f``. The bogie's
    suspension makes the real wavelength longer than Klingel's, so the value is
    the conicity a free wheelset would need (a trend indicator: wheel wear
    raises it), not a wheel-rail measurement.
Stability margin
    Per run, from its hunting events and its speed channel: the lowest speed at
    which hunting occurred (the minimum of the speed over every event's span)
    and the highest speed run without it (the maximum outside every event's
    span). Null without a speed channel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipeline.config import CONTACT_HALF_DISTANCE_M, WHEEL_RADIUS_M, Config
from pipeline.types import Channel

#: below this speed (m/s) no conicity is computed (the formula divides by v^2)
MIN_SPEED_MS = 1.0


def wheel_geometry(cfg: Config) -> tuple[float, float]:
    """``(r0, b0)`` in m for the equivalent conicity: ``[vehicle]`` or the defaults."""
    if cfg.vehicle is None:
        return WHEEL_RADIUS_M, CONTACT_HALF_DISTANCE_M
    return cfg.vehicle.wheel_radius_m, cfg.vehicle.contact_half_distance_m


def equivalent_conicity(
    frequency_hz: float | None, speed_ms: float | None, r0_m: float, b0_m: float
) -> float | None:
    """``r0 b0 (2 pi f / v)^2`` (dimensionless), None without a frequency or a speed."""
    if frequency_hz is None or speed_ms is None or not math.isfinite(frequency_hz):
        return None
    if not (math.isfinite(speed_ms) and abs(speed_ms) >= MIN_SPEED_MS):
        return None
    return r0_m * b0_m * (2.0 * math.pi * frequency_hz / abs(speed_ms)) ** 2


def kinematic_wavelength_m(frequency_hz: float | None, speed_ms: float | None) -> float | None:
    """``v / f``, m; None without a frequency or a speed."""
    if frequency_hz is None or speed_ms is None or not math.isfinite(frequency_hz):
        return None
    if not (math.isfinite(speed_ms) and abs(speed_ms) >= MIN_SPEED_MS and frequency_hz > 0):
        return None
    return abs(speed_ms) / frequency_hz


def klingel_frequency_hz(
    speed_ms: np.ndarray | float, conicity: float, r0_m: float, b0_m: float
) -> np.ndarray:
    """Klingel's hunting frequency ``v / (2 pi) sqrt(lambda / (r0 b0))``, Hz (iso-conicity lines)."""
    return (
        np.abs(np.asarray(speed_ms, dtype=float))
        / (2 * math.pi)
        * math.sqrt(conicity / (r0_m * b0_m))
    )


def stability_margin(
    spans_s: Sequence[tuple[float, float]], speed: Channel | None
) -> dict[str, float | None]:
    """Lowest speed with hunting and highest speed without, km/h.

    Parameters
    ----------
    spans_s : sequence of (float, float)
        ``(t_start_s, t_end_s)`` of the run's hunting events.
    speed : Channel or None
        The speed channel (m/s); None gives nulls.

    Returns
    -------
    dict
        ``lowest_hunting_speed_kmh`` (null without events) and
        ``highest_stable_speed_kmh`` (null when every speed sample is in an event).
    """
    out: dict[str, float | None] = {
        "lowest_hunting_speed_kmh": None,
        "highest_stable_speed_kmh": None,
    }
    if speed is None:
        return out
    t, v = speed.times_s, np.abs(speed.samples)
    ok = np.isfinite(v)
    inside = np.zeros(t.size, dtype=bool)
    lows: list[float] = []
    for t0, t1 in spans_s:
        within = (t >= t0) & (t <= t1)
        inside |= within
        vals = [float(x) for x in v[within & ok]]
        if ok.any():  # the ends, interpolated: a low-rate speed may have no sample inside
            ends = np.interp([t0, t1], t[ok], v[ok], left=np.nan, right=np.nan)
            vals += [float(x) for x in ends if math.isfinite(x)]
        if vals:
            lows.append(min(vals))
    if lows:
        out["lowest_hunting_speed_kmh"] = min(lows) * 3.6
    stable = v[~inside & ok]
    if stable.size:
        out["highest_stable_speed_kmh"] = float(stable.max()) * 3.6
    return out
