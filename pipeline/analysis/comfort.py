"""Ride comfort: ISO 2631-1 / EN 12299 frequency weightings, Sperling Wz, EN 12299 N_MV.

Weightings
----------
Each weighting is the product of analogue second-order sections (ISO 2631-1
Annex A; EN 12299 for Wb and Wp), with ``p = j 2 pi f`` and ``w_i = 2 pi f_i``:

* band limit, high-pass ``p^2 / (p^2 + p w1/Q1 + w1^2)`` (absent when ``f1 = 0``);
* band limit, low-pass ``w2^2 / (p^2 + p w2/Q1 + w2^2)``, ``Q1 = 1/sqrt(2)``;
* acceleration-velocity transition ``(1 + p/w3) / (1 + p/(Q4 w4) + p^2/w4^2)``;
* upward step ``G (p^2 + p w5/Q5 + w5^2) / (p^2 + p w6/Q6 + w6^2)``.

========  =====  =====  =====  =====  ====  =====  ====  =====  ====  =====
name      f1     f2     f3     f4     Q4    f5     Q5    f6     Q6    G
========  =====  =====  =====  =====  ====  =====  ====  =====  ====  =====
Wb        0.4    100    16     16     0.63  2.5    0.8   4.0    0.8   1.024
Wc        0.4    100    8      8      0.63  -      -     -      -     1
Wd        0.4    100    2      2      0.63  -      -     -      -     1
Wk        0.4    100    12.5   12.5   0.63  2.37   0.91  3.35   0.91  1
Wp        0      100    2      2      0.63  -      -     -      -     1
========  =====  =====  =====  =====  ====  =====  ====  =====  ====  =====

Wb's ``G = 1.024`` is EN 12299's ``K = 0.4`` written on the step's
high-frequency side (``K (f6/f5)^2``): Wb is 0.4 at low frequency and peaks at
1.056 near 8 Hz. Wk reproduces ISO 2631-1 Table 3 (0.482 at 1 Hz, 1.054 at
6.3 Hz, 0.132 at 80 Hz) and Wd its Table 3 (1.011 at 1 Hz, 0.100 at 20 Hz);
the tests check both tables. Wp follows the EN 12299 definition used for the
lateral acceleration of P_DE/P_CT (Wd without the 0.4 Hz high-pass); its
parameters were taken from a common implementation, not checked against the
standard's own table.

Digital filters: the band-limiting sections are mapped with the bilinear
transform pre-warped at their own corner (``f1``, ``f2``: the corners are exact);
the transition and step sections (corners at most 16 Hz) with the matched-z
transform (poles and zeros at ``exp(s / fs)``, DC gain kept), which avoids the
bilinear transform's droop of their high-frequency asymptotes. At 500 Hz the
digital magnitude is within 0.01 dB of the analogue one to 10 Hz, 0.15 dB to
40 Hz and 0.65 dB to 100 Hz (inside ISO 8041's +-1 dB; checked in the tests).
The upper band limit (100 Hz) must be below the Nyquist frequency:
``fs > 200 Hz``; 250 Hz works but is off by up to 2.8 dB near 80 Hz.

Sperling
--------
Per window (default 5 s, GB/T 5599-2019; the classic evaluation uses ~18 s,
``window_s=18``), the mean-removed record's amplitude spectrum ``a_k`` (cm/s^2,
rectangular window, ``a_k = 2 |X_k| / N``) over 0.5-40 Hz gives
``Wz = (sum_k 0.896^10 a_k^3 F(f_k) / f_k)^(1/10)``, the classic single-sine
``Wz = 0.896 (a^3 F(f) / f)^(1/10)`` summed as ``(sum Wz_k^10)^(1/10)``. The
correction ``F(f)`` is Sperling's piecewise one: vertical ``0.325 f^2``
(0.5-5.9 Hz), ``400 / f^2`` (5.9-20 Hz), 1 above; lateral ``0.8 f^2``
(0.5-5.4 Hz), ``650 / f^2`` (5.4-26 Hz), 1 above. The record's index is the mean
of its windows' values (windows with a gap are skipped).

N_MV
----
EN 12299 simplified method: ``N_MV = 6 sqrt(a_xWd95^2 + a_yWd95^2 + a_zWb95^2)``,
each term the 95th percentile of the 5 s rms values of the weighted floor
acceleration (x longitudinal and y lateral with Wd, z vertical with Wb) over
the evaluation block (EN 12299: 5 min).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.dsp.gaps import finite_runs
from pipeline.errors import InputError, check_option

Q_BAND = 1 / math.sqrt(2)
SPERLING_BAND_HZ = (0.5, 40.0)
SPERLING_WINDOW_S = 5.0  # GB/T 5599-2019
SPERLING_CLASSIC_WINDOW_S = 18.0
NMV_WINDOW_S = 5.0
NMV_PERCENTILE = 95.0


@dataclass(frozen=True)
class Weighting:
    """Parameters of a frequency weighting (frequencies in Hz); see the module docstring."""

    name: str
    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None
    gain: float = 1.0


WEIGHTINGS: dict[str, Weighting] = {
    "Wb": Weighting("Wb", 0.4, 100.0, 16.0, 16.0, 0.63, 2.5, 0.8, 4.0, 0.8, 0.4 * (4.0 / 2.5) ** 2),
    "Wc": Weighting("Wc", 0.4, 100.0, 8.0, 8.0, 0.63),
    "Wd": Weighting("Wd", 0.4, 100.0, 2.0, 2.0, 0.63),
    "Wk": Weighting("Wk", 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wp": Weighting("Wp", 0.0, 100.0, 2.0, 2.0, 0.63),
}


def _w(f: float) -> float:
    return 2 * math.pi * f


def _analog_sections(wt: Weighting) -> list[tuple[np.ndarray, np.ndarray, float, bool]]:
    """``(b, a, corner_hz, is_band_limit)`` per analogue section, descending powers of ``s``."""
    secs = []
    if wt.f1 > 0:
        w1 = _w(wt.f1)
        secs.append((np.array([1.0, 0, 0]), np.array([1.0, w1 / Q_BAND, w1**2]), wt.f1, True))
    w2 = _w(wt.f2)
    secs.append((np.array([0, 0, w2**2]), np.array([1.0, w2 / Q_BAND, w2**2]), wt.f2, True))
    w3, w4 = _w(wt.f3), _w(wt.f4)
    g_t = 1.0 if wt.f5 is not None else wt.gain
    secs.append(
        (
            g_t * np.array([0, 1 / w3, 1.0]),
            np.array([1 / w4**2, 1 / (wt.q4 * w4), 1.0]),
            wt.f4,
            False,
        )
    )
    if wt.f5 is not None:
        w5, w6 = _w(wt.f5), _w(wt.f6)  # type: ignore[arg-type]
        b = wt.gain * np.array([1.0, w5 / wt.q5, w5**2])  # type: ignore[operator]
        secs.append((b, np.array([1.0, w6 / wt.q6, w6**2]), float(wt.f6), False))  # type: ignore[operator, arg-type]
    return secs


def _bilinear_prewarped(b: np.ndarray, a: np.ndarray, f_hz: float, fs: float):
    fs_eff = _w(f_hz) / (2 * math.tan(math.pi * f_hz / fs))
    return signal.bilinear(b, a, fs_eff)


def _matched_z(b: np.ndarray, a: np.ndarray, fs: float):
    """Poles and zeros mapped by ``z = exp(s / fs)``, gain matched at DC."""
    bt = np.trim_zeros(b, "f")
    zd = np.exp(np.roots(bt) / fs) if bt.size > 1 else np.empty(0)
    pd = np.exp(np.roots(a) / fs)
    bz, az = np.real(np.poly(zd)), np.real(np.poly(pd))
    g = (np.polyval(b, 0) / np.polyval(a, 0)) / (np.polyval(bz, 1) / np.polyval(az, 1))
    return bz * g, az


def _get(name: str) -> Weighting:
    check_option("name", name, tuple(WEIGHTINGS))
    return WEIGHTINGS[name]


def weighting_response(name: str, f_hz: np.ndarray | float) -> np.ndarray:
    """Analogue (closed-form) complex response of weighting ``name`` at ``f_hz``."""
    p = 2j * np.pi * np.asarray(f_hz, dtype=np.float64)
    h = np.ones_like(p)
    for b, a, _, _ in _analog_sections(_get(name)):
        h = h * np.polyval(b, p) / np.polyval(a, p)
    return h


def weighting_sos(name: str, fs: float) -> np.ndarray:
    """Digital SOS of weighting ``name`` at ``fs`` (see the module docstring for the mapping).

    Raises
    ------
    InputError
        ``fs`` is not positive, or the 100 Hz band limit is at or above ``fs / 2``.
    """
    wt = _get(name)
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"fs={fs!r} must be a positive sample rate in Hz")
    if wt.f2 >= fs / 2:
        raise InputError(
            f"weighting {name} band limit f2={wt.f2:g} Hz is at or above the Nyquist "
            f"frequency {fs / 2:g} Hz of fs={fs:g} Hz; use fs > {2 * wt.f2:g} Hz"
        )
    rows = []
    for b, a, corner, band in _analog_sections(wt):
        bz, az = _bilinear_prewarped(b, a, corner, fs) if band else _matched_z(b, a, fs)
        bz, az = np.pad(bz, (0, 3 - bz.size)), np.pad(az, (0, 3 - az.size))
        rows.append(np.concatenate((bz / az[0], az / az[0])))
    return np.array(rows)


def weight(x: np.ndarray, fs: float, name: str) -> np.ndarray:
    """``x`` weighted by ``name`` (Wb, Wc, Wd, Wk, Wp), applied once, causally.

    As a meter does: a causal ``sosfilt`` starting from rest, so the output has
    the weighting's magnitude *and* phase. Each finite stretch of ``x`` is
    filtered on its own (the filter restarts from rest after a gap); gaps stay NaN.

    Parameters
    ----------
    x : numpy.ndarray
        1-D acceleration, m/s^2 (any unit: the weighting is dimensionless).
    fs : float
        Sample rate, Hz; must exceed 200 Hz (the 100 Hz band limit).
    name : str
        ``"Wb"``, ``"Wc"``, ``"Wd"``, ``"Wk"`` or ``"Wp"``.

    Returns
    -------
    numpy.ndarray
        The weighted acceleration, same shape and unit as ``x``.
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"x must be a 1-D array, got shape {arr.shape}")
    sos = weighting_sos(name, float(fs))
    out = np.full(arr.shape, np.nan)
    for a, b in finite_runs(arr):
        out[a:b] = signal.sosfilt(sos, arr[a:b])
    return out


# --------------------------------------------------------------------------- Sperling


def sperling_factor(f_hz: np.ndarray, direction: str) -> np.ndarray:
    """Sperling's frequency correction ``F(f)`` (dimensionless) for ``vertical`` or ``lateral``."""
    check_option("direction", direction, ("vertical", "lateral"))
    f = np.asarray(f_hz, dtype=np.float64)
    k_low, f_mid, k_mid, f_high = (
        (0.325, 5.9, 400.0, 20.0) if direction == "vertical" else (0.8, 5.4, 650.0, 26.0)
    )
    return np.where(f < f_mid, k_low * f**2, np.where(f < f_high, k_mid / f**2, 1.0))


def _window_samples(window_s: float, fs: float, what: str) -> int:
    if not (math.isfinite(window_s) and window_s > 0):
        raise InputError(f"{what}={window_s!r} must be a positive duration in s")
    n = int(round(window_s * fs))
    if n < 2:
        raise InputError(f"{what}={window_s:g} s is shorter than two samples at fs={fs:g} Hz")
    return n


def _windows(x: np.ndarray, n: int) -> np.ndarray:
    """Non-overlapping windows of ``n`` samples that contain no gap, as rows."""
    m = x.size // n
    w = x[: m * n].reshape(m, n)
    return w[np.isfinite(w).all(axis=1)]


def sperling_windows(
    x: np.ndarray, fs: float, direction: str, window_s: float = SPERLING_WINDOW_S
) -> np.ndarray:
    """Sperling Wz of each complete, gap-free window of ``window_s`` seconds.

    Parameters
    ----------
    x : numpy.ndarray
        Car-body acceleration, m/s^2.
    fs : float
        Sample rate, Hz (above 80 Hz, to reach 40 Hz).
    direction : str
        ``vertical`` or ``lateral``.
    window_s : float
        Window length, s (5 s GB/T 5599-2019; 18 s classic).
    """
    arr = np.asarray(x, dtype=np.float64)
    check_option("direction", direction, ("vertical", "lateral"))
    if SPERLING_BAND_HZ[1] >= fs / 2:
        raise InputError(f"fs={fs:g} Hz is too low for Sperling's 0.5-40 Hz band (need > 80 Hz)")
    n = _window_samples(window_s, fs, "window_s")
    w = _windows(arr, n)
    if w.shape[0] == 0:
        return np.empty(0)
    spec = np.fft.rfft(w - w.mean(axis=1, keepdims=True), axis=1)
    amp_cm = 100.0 * 2.0 * np.abs(spec) / n
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f >= SPERLING_BAND_HZ[0]) & (f <= SPERLING_BAND_HZ[1])
    g = 0.896**10 * sperling_factor(f[band], direction) / f[band]
    return np.sum(amp_cm[:, band] ** 3 * g, axis=1) ** 0.1


def sperling(
    x: np.ndarray, fs: float, direction: str, window_s: float = SPERLING_WINDOW_S
) -> float:
    """Sperling Wz of an acceleration record in m/s^2: the mean over its windows.

    See :func:`sperling_windows` and the module docstring (5 s windows by
    default, as GB/T 5599-2019; ``window_s=18`` for the classic evaluation).
    Returns NaN when the record has no complete gap-free window.
    """
    vals = sperling_windows(x, fs, direction, window_s)
    return float(np.mean(vals)) if vals.size else math.nan


# --------------------------------------------------------------------------- EN 12299


def weighted_rms_windows(
    x: np.ndarray, fs: float, name: str, window_s: float = NMV_WINDOW_S
) -> np.ndarray:
    """Rms of the ``name``-weighted ``x`` over consecutive ``window_s`` windows (gap-free ones)."""
    n = _window_samples(window_s, fs, "window_s")
    w = _windows(weight(x, fs, name), n)
    return np.sqrt(np.mean(w**2, axis=1)) if w.shape[0] else np.empty(0)


def nmv(
    ax: np.ndarray,
    ay: np.ndarray,
    az: np.ndarray,
    fs: float,
    window_s: float = NMV_WINDOW_S,
) -> float:
    """EN 12299 mean comfort N_MV (simplified method) of one floor location.

    Parameters
    ----------
    ax, ay, az : numpy.ndarray
        Floor accelerations, m/s^2: longitudinal (x), lateral (y), vertical (z),
        over the evaluation block (EN 12299: 5 min), same rate.
    fs : float
        Sample rate, Hz (> 200 Hz).
    window_s : float
        Rms window, s (EN 12299: 5 s).

    Returns
    -------
    float
        ``6 sqrt(P95(rms_Wd(ax))^2 + P95(rms_Wd(ay))^2 + P95(rms_Wb(az))^2)``;
        NaN when a direction has no complete gap-free window.
    """
    terms = []
    for arr, name in ((ax, "Wd"), (ay, "Wd"), (az, "Wb")):
        r = weighted_rms_windows(arr, fs, name, window_s)
        if r.size == 0:
            return math.nan
        terms.append(float(np.percentile(r, NMV_PERCENTILE)))
    return 6.0 * math.sqrt(sum(t * t for t in terms))
