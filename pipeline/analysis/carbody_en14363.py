"""EN 14363 car-body running-behaviour values per speed section, with the margin to each limit.

Per car-body lateral and vertical channel, the floor acceleration band-passed
0.4-10 Hz (``ÿ*``, ``z̈*``), cut into the run's speed sections
(:func:`pipeline.analysis.en14363.speed_sections`: a new section where the
speed moves by more than 10 %; without a speed channel the run is one section).
Per section: the rms, the 0.15 % and 99.85 % percentiles, the statistical
maximum ``max(|p0.15|, |p99.85|)`` and their margins to the limits
(``[analysis] en14363_carbody_max_ms2`` and ``en14363_carbody_rms_ms2``,
lateral then vertical; defaults in ``docs/comfort.md`` §7 with their source).
A positive margin is inside the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.analysis.comfort import is_short
from pipeline.analysis.en14363 import interp_channel, speed_sections
from pipeline.config import Config
from pipeline.dsp.filters import bandpass
from pipeline.errors import InputError
from pipeline.types import Channel, Run

#: EN 14363 car-body acceleration band, Hz
EN14363_BAND_HZ = (0.4, 10.0)
#: highest band-pass edge, as a fraction of the Nyquist frequency, on a record that cuts the band
EN14363_NYQUIST_FRACTION = 0.9
EN14363_PERCENTILES = (0.15, 99.85)
#: samples per chunk of a section's statistics (a section can be the whole run)
STATS_CHUNK = 1 << 16


@dataclass(frozen=True)
class SectionStats:
    """Rms, 0.15 % and 99.85 % percentiles (m/s^2) of a section's finite samples."""

    rms: float
    p_lo: float
    p_hi: float


def _interp_sorted(part: np.ndarray, offset: int, pos: float) -> float:
    """``np.percentile``'s linear interpolation at sorted position ``pos`` from ``part``.

    ``part`` holds the sorted values of positions ``offset ... offset + part.size - 1``.
    """
    i = min(int(np.floor(pos)) - offset, part.size - 1)
    j = min(i + 1, part.size - 1)
    frac = pos - np.floor(pos)
    return float(part[i] + frac * (part[j] - part[i]))


def section_stats(x: np.ndarray, chunk: int = STATS_CHUNK) -> SectionStats | None:
    """:class:`SectionStats` of the finite samples of ``x``, in memory of a chunk, not of ``x``.

    The sum of squares and the ``m`` smallest and ``m`` largest values so far
    (``m`` more than 0.15 % of ``x``), merged chunk by chunk, are kept: the exact percentiles
    (``np.percentile``'s linear interpolation) lie among them. None without a
    finite sample.
    """
    m = int(np.ceil(x.size * EN14363_PERCENTILES[0] / 100.0)) + 2
    n, ss = 0, 0.0
    lo = hi = np.empty(0)
    for s in range(0, x.size, chunk):
        c = x[s : s + chunk]
        c = np.asarray(c[np.isfinite(c)], dtype=np.float64)
        if c.size == 0:
            continue
        n, ss = n + c.size, ss + float(np.dot(c, c))
        # the m smallest and largest so far, merged chunk by chunk: m values each (kept per
        # chunk they were m a chunk, a number growing with the square of the section's length)
        lo, hi = np.concatenate((lo, c)), np.concatenate((hi, c))
        k = min(m, lo.size)
        lo = np.partition(lo, k - 1)[:k]
        hi = np.partition(hi, hi.size - k)[hi.size - k :]
    if n == 0:
        return None
    lo, hi = np.sort(lo), np.sort(hi)
    pos_lo, pos_hi = ((n - 1) * p / 100.0 for p in EN14363_PERCENTILES)
    return SectionStats(
        math.sqrt(ss / n), _interp_sorted(lo, 0, pos_lo), _interp_sorted(hi, n - hi.size, pos_hi)
    )


def _band(ch: Channel) -> tuple[float, float, bool]:
    lo, hi = EN14363_BAND_HZ
    limited = hi >= ch.rate_hz / 2
    return lo, (min(hi, EN14363_NYQUIST_FRACTION * ch.rate_hz / 2) if limited else hi), limited


def _section_row(st: SectionStats, limits: tuple[float, float], v_kmh: float | None) -> dict:
    """The row values of one section's statistics ``st`` (m/s^2) and its limits."""
    p_lo, p_hi, rms = st.p_lo, st.p_hi, st.rms
    peak = max(abs(p_lo), abs(p_hi))
    max_lim, rms_lim = limits
    return {
        "rms_ms2": rms,
        "p0_15_ms2": p_lo,
        "p99_85_ms2": p_hi,
        "max_ms2": peak,
        "max_limit_ms2": max_lim,
        "max_margin_ms2": max_lim - peak,
        "rms_limit_ms2": rms_lim,
        "rms_margin_ms2": rms_lim - rms,
        "speed_kmh": v_kmh,
    }


def _mean_speed_kmh(speed: Channel | None, t0: float, t1: float) -> float | None:
    if speed is None:
        return None
    v = np.abs(interp_channel(speed, np.linspace(t0, t1, 64)))
    return float(np.nanmean(v)) * 3.6 if np.isfinite(v).any() else None


def carbody_rows(run: Run, cfg: Config, problems: list[str]) -> list[dict[str, object]]:
    """The ``carbody_en14363`` rows of ``run``: per car-body lateral/vertical channel and speed section."""
    speeds = run.select(role="speed")
    speed = speeds[0] if speeds else None
    run_t0 = min(run.recorded_start_s, min(c.t0_s for c in run))
    rows = []
    for ch in run.select(role="car_body"):
        if ch.direction not in ("lateral", "vertical"):
            continue
        # sections first: the channel's float64 times are freed before the band-pass is made
        sections = speed_sections(ch.times_s, speed)
        lo, upper, limited = _band(ch)
        try:
            bp = bandpass(ch.samples, ch.rate_hz, (lo, upper))
        except InputError as exc:  # no part of the band below the Nyquist frequency
            problems.append(f"channel {ch.name!r}: no EN 14363 car-body values: {exc}")
            continue
        if limited:
            problems.append(
                f"channel {ch.name!r}: EN 14363 car-body values over {lo:g}-{upper:.3g} Hz "
                f"only (rate {ch.rate_hz:g} Hz): a lower bound"
            )
        k = 0 if ch.direction == "lateral" else 1
        limits = (cfg.analysis.en14363_carbody_max_ms2[k], cfg.analysis.en14363_carbody_rms_ms2[k])
        for number, (i0, i1) in enumerate(sections, start=1):
            st = section_stats(bp[i0:i1])
            if st is None:
                continue
            t0, t1 = ch.t0_s + i0 / ch.rate_hz, ch.t0_s + (i1 - 1) / ch.rate_hz
            row = _section_row(st, limits, _mean_speed_kmh(speed, t0, t1))
            # the section's nominal span in run time: the first starts with the run, the
            # last ends with it (the analysis lane starts and ends a few ms inside)
            start = run_t0 if number == 1 else t0
            end = run.recorded_end_s if number == len(sections) else ch.t0_s + i1 / ch.rate_hz
            rows.append(
                {
                    "run": run.name,
                    "channel": ch.name,
                    "direction": ch.direction,
                    "t_start_s": t0,
                    "t_end_s": t1,
                    **row,
                    "short_block": is_short(end - start, ch.rate_hz),
                    "band_limited": limited,
                    "upper_band_hz": upper,
                    "section": number,
                }
            )
        del bp  # not held while the next channel's band-pass is made
    return rows
