"""The bogie's kinematic (hunting) mode from ambient response: frequency and damping ratio.

Output-only, from one lateral bogie-frame (or axle-box) acceleration span in
which the speed is steady and no hunting event occurs (``docs/hunting.md``
§9.1 gives the method, its assumptions and its sources).

Model
    Near the kinematic frequency the span's PSD is a second-order resonance on
    a smooth background,
    ``S(f) = A / ((1 - r^2)^2 + (2 zeta r)^2) + B (f / f_n)^p``, ``r = f / f_n``
    (the response of a lightly damped mode to broadband track irregularity,
    plus whatever else the frame carries, taken as a power law across the
    fit band).
Estimate
    The Welch PSD of the span (the one Welch kernel, ``bin_width_hz`` of
    ``[analysis]``) is fitted with the PSD the Welch window *expects* from the
    model, ``E[S](f_k) = sum K(delta) S(f_k + delta)`` with ``K`` Hann's
    spectral kernel (:func:`model.identify.leakage.window_kernel`: the
    resolution bias modelled, so a peak a few bins wide is not read as extra
    damping), by least squares on ``log S`` (a Welch estimate's relative
    scatter is the same at every level). The fit band is
    ``f_peak (1 +- FIT_HALF_WIDTH)``, ``f_peak`` the highest bin in the search
    band, refitted once over ``f_n (1 +- max(FIT_HALF_WIDTH, 5 zeta))``.
Intervals
    A delete-one-block jackknife over :data:`N_BLOCKS` consecutive blocks of
    Welch segments: each block left out in turn, the model refitted; the
    jackknife standard error, Student t with ``N_BLOCKS - 1`` degrees of
    freedom; the damping ratio's interval on ``log zeta`` (positive bounds).
Status
    ``ok``; ``too_short`` (fewer than :data:`MIN_SEGMENTS` Welch segments);
    ``non_stationary`` (the blocks' power in the fit band differs more than
    :data:`MAX_POWER_RATIO` times); ``unresolved`` (no peak above the
    background by :data:`MIN_PEAK_TO_BACKGROUND`, a half-power bandwidth
    under half a bin, a damping ratio at a bound of its range, or a fit that
    failed); with the reason in words.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from model.identify.leakage import SUBBINS, window_kernel
from pipeline.dsp.welch import block_periodogram_sums

#: Welch segments a span needs: 11, what 60 s hold (10 s segments at 0.1 Hz, half overlapping),
#: the shortest span :mod:`pipeline.analysis.hunting_margin` and the live watch estimate
MIN_SEGMENTS = 11
#: evaluations one least-squares fit may take: a resolved mode converges in a few tens (99 % of
#: the tests' fits in 55 or fewer); a spectrum without one wanders (1000, 0.5 s a fit, 6-min run)
MAX_NFEV = 200
#: consecutive blocks of segments of the jackknife
N_BLOCKS = 8
#: fit band half-width, as a fraction of the peak frequency
FIT_HALF_WIDTH = 0.3
#: the largest block-to-block ratio of the power in the fit band of a stationary span
MAX_POWER_RATIO = 4.0
#: the resonance's peak over the background at f_n, at least (a ratio of densities)
MIN_PEAK_TO_BACKGROUND = 2.0
#: the damping ratio's range in the fit
ZETA_RANGE = (1e-3, 0.6)
#: bound of the fit's log levels (densities between e^-200 and e^200)
LOG_RANGE = 200.0
#: 97.5 % points of Student's t, by degrees of freedom (N_BLOCKS - 1 = 7 is used)
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306}


@dataclass(frozen=True)
class ModeEstimate:
    """The kinematic mode of one span.

    ``frequency_hz`` (Hz) and ``damping_ratio`` (of critical) with their 95 %
    intervals ``(lo, hi)`` and the damping ratio's jackknife standard error
    ``damping_se``; ``peak_to_background`` the resonance's density over the
    background's at ``f_n``; all None unless ``status`` is ``ok`` (``reason``
    then None) - except the point values of an ``unresolved`` fit, kept for
    inspection. ``n_segments``: Welch segments used.
    """

    status: str
    reason: str | None
    n_segments: int
    frequency_hz: float | None = None
    frequency_ci95_hz: tuple[float, float] | None = None
    damping_ratio: float | None = None
    damping_ratio_ci95: tuple[float, float] | None = None
    damping_se: float | None = None
    peak_to_background: float | None = None


def resonance_psd(theta: np.ndarray, f_hz: np.ndarray, jac: bool = False):
    """The model density at ``f_hz`` for ``theta = (log A, f_n, log zeta, log B, p)``.

    With ``jac``, also its derivatives by ``theta`` (a trailing axis of 5).
    """
    log_a, fn, log_z, log_b, p = theta
    r = f_hz / fn
    zeta2 = np.exp(2 * log_z)
    den = (1 - r**2) ** 2 + 4 * zeta2 * r**2
    res = np.exp(log_a) / den
    bg = np.exp(log_b) * r**p
    if not jac:
        return res + bg
    d_den_dr = -4 * r * (1 - r**2) + 8 * zeta2 * r
    d_fn = res / den * d_den_dr * r / fn - bg * p / fn
    d = [res, d_fn, -res / den * 8 * zeta2 * r**2, bg, bg * np.log(r)]
    return res + bg, np.stack(d, axis=-1)


def expected_welch(theta: np.ndarray, f_hz: np.ndarray, bin_width_hz: float) -> np.ndarray:
    """What the Welch estimate expects at its bins ``f_hz``: the model smoothed by Hann's kernel."""
    return _expected(theta, f_hz, bin_width_hz)[0]


def _expected(theta: np.ndarray, f_hz: np.ndarray, bw: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expected_welch` and its derivatives by ``theta``, ``(n_bins, 5)``."""
    kernel = window_kernel()
    reach = (kernel.size - 1) // 2
    delta = np.arange(-reach, reach + 1) / SUBBINS * bw
    fine = np.abs(f_hz[:, None] + delta[None, :])
    s, d = resonance_psd(theta, fine, jac=True)
    return s @ kernel, np.einsum("nkp,k->np", d, kernel)


def _fit(
    f: np.ndarray, p: np.ndarray, bw: float, starts: list[np.ndarray]
) -> tuple[np.ndarray, float] | None:
    """Least squares of ``log p`` on :func:`expected_welch`; the best of ``starts``, or None.

    The starts are tried in the order of their initial cost; a start whose
    fit runs out of :data:`MAX_NFEV` evaluations ends the search (a spectrum
    without a resonance the model settles on: the others would wander too).
    """
    from scipy import optimize

    lo = np.array([-LOG_RANGE, f[0], math.log(ZETA_RANGE[0]), -LOG_RANGE, -8.0])
    hi = np.array([LOG_RANGE, f[-1], math.log(ZETA_RANGE[1]), LOG_RANGE, 8.0])
    logp = np.log(p)

    def resid(theta: np.ndarray) -> np.ndarray:
        return np.log(_expected(theta, f, bw)[0]) - logp

    def jac(theta: np.ndarray) -> np.ndarray:
        e, d = _expected(theta, f, bw)
        return d / e[:, None]

    best: tuple[np.ndarray, float] | None = None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        starts = [np.clip(x0, lo + 1e-9, hi - 1e-9) for x0 in starts]
        starts.sort(key=lambda x0: float(np.nansum(resid(x0) ** 2)))  # the likeliest first
        for x0 in starts:
            try:
                sol = optimize.least_squares(
                    resid, x0, jac=jac, bounds=(lo, hi), x_scale="jac", max_nfev=MAX_NFEV
                )
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                continue
            if sol.status == 0:  # the evaluations ran out: no resonance the model settles on
                break
            if np.isfinite(sol.cost) and (best is None or sol.cost < best[1]):
                best = (sol.x, float(sol.cost))
    return best


def _starts(f: np.ndarray, p: np.ndarray, f_peak: float) -> list[np.ndarray]:
    """Initial parameters: the peak at ``f_peak``, a few damping ratios, the band's low level."""
    bg = float(np.quantile(p, 0.1))
    top = float(p.max())
    out = []
    for z in (0.02, 0.06, 0.15):
        a = max(top - bg, top * 1e-3) * (2 * z) ** 2
        out.append(np.array([math.log(a), f_peak, math.log(z), math.log(bg), 0.0]))
    return out


def _band(f: np.ndarray, centre: float, half: float, search: tuple[float, float]) -> np.ndarray:
    lo, hi = max(centre * (1 - half), search[0]), min(centre * (1 + half), search[1])
    return (f >= lo) & (f <= hi) & (f > 0)


def _fit_span(
    f: np.ndarray, psd: np.ndarray, bw: float, search: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The two-pass fit of one PSD: ``(theta, fit-band mask)``, or None (no bins, no fit)."""
    insearch = (f >= search[0]) & (f <= search[1]) & (psd > 0)
    if insearch.sum() < 5:
        return None
    smooth = np.convolve(psd, np.ones(3) / 3, mode="same")
    f_peak = float(f[insearch][np.argmax(smooth[insearch])])
    sel = _band(f, f_peak, FIT_HALF_WIDTH, search) & (psd > 0)
    if sel.sum() < 8:
        return None
    got = _fit(f[sel], psd[sel], bw, _starts(f[sel], psd[sel], f_peak))
    if got is None:
        return None
    theta = got[0]
    half = max(FIT_HALF_WIDTH, 5 * math.exp(theta[2]))
    sel = _band(f, theta[1], half, search) & (psd > 0)
    if sel.sum() < 8:
        return None
    again = _fit(f[sel], psd[sel], bw, [theta])
    return (again[0], sel) if again is not None else None


def _jackknife(
    sums: np.ndarray, counts: np.ndarray, f: np.ndarray, bw: float, theta: np.ndarray
) -> np.ndarray | None:
    """Delete-one-block estimates of ``(f_n, log zeta)``; None when a refit fails.

    ``sums``: each block's sum of periodograms over the fit band's bins ``f``; ``counts``: its
    segments.
    """
    total, n = sums.sum(axis=0), int(counts.sum())
    out = []
    for s, c in zip(sums, counts, strict=True):
        part = (total - s) / (n - c)
        got = _fit(f, part, bw, [theta])
        if got is None:
            return None
        out.append((got[0][1], got[0][2]))
    return np.array(out)


def _interval(est: float, reps: np.ndarray) -> tuple[float, float, float]:
    """Jackknife standard error and the t interval ``(se, lo, hi)`` about ``est``."""
    b = reps.size
    se = math.sqrt((b - 1) / b * float(np.sum((reps - reps.mean()) ** 2)))
    t = T975.get(b - 1, 1.96)
    return se, est - t * se, est + t * se


def _unresolved(theta: np.ndarray, ratio: float, bw: float) -> str | None:
    """Why the fitted resonance is not a resolved mode, or None."""
    zeta, fn = math.exp(theta[2]), float(theta[1])
    if ratio < MIN_PEAK_TO_BACKGROUND:
        return f"no peak above the background (peak/background {ratio:.3g} < {MIN_PEAK_TO_BACKGROUND:g})"
    if 2 * zeta * fn < 0.5 * bw:
        return (
            f"half-power bandwidth {2 * zeta * fn:.3g} Hz is under half a bin ({bw:g} Hz): "
            "damping not resolved"
        )
    if not (ZETA_RANGE[0] * 1.01 < zeta < ZETA_RANGE[1] * 0.99):
        return f"damping ratio at the bound of its range {list(ZETA_RANGE)}"
    return None


def estimate_mode(
    x: np.ndarray, fs: float, search_hz: tuple[float, float], bin_width_hz: float
) -> ModeEstimate:
    """The kinematic mode of one steady span ``x`` (m/s^2, NaN gaps) sampled at ``fs`` Hz.

    ``search_hz``: where the mode's peak is looked for (Hz). Module docstring:
    model, fit, intervals, statuses.
    """
    f, sums, counts = block_periodogram_sums(x, fs=fs, bin_width_hz=bin_width_hz, n_blocks=N_BLOCKS)
    n = int(counts.sum())
    bw = float(f[1] - f[0])
    if n < MIN_SEGMENTS:
        return ModeEstimate("too_short", f"{n} Welch segments, fewer than {MIN_SEGMENTS}", n)
    fitted = _fit_span(f, sums.sum(axis=0) / n, bw, search_hz)
    if fitted is None:
        return ModeEstimate("unresolved", f"no fit in {list(search_hz)} Hz", n)
    theta, sel = fitted
    power = sums[:, sel].sum(axis=1) / (counts * np.count_nonzero(sel))
    if power.max() > MAX_POWER_RATIO * power.min():
        why = f"block power in the fit band varies {power.max() / power.min():.3g}x"
        return ModeEstimate("non_stationary", why, n)
    fn, zeta = float(theta[1]), math.exp(theta[2])
    ratio = float(math.exp(theta[0] - theta[3]) / (2 * zeta) ** 2)
    point = {"frequency_hz": fn, "damping_ratio": zeta, "peak_to_background": ratio}
    why = _unresolved(theta, ratio, bw)
    reps = _jackknife(sums[:, sel], counts, f[sel], bw, theta) if why is None else None
    if why is None and reps is None:
        why = "a jackknife refit failed"
    if why is not None or reps is None:
        return ModeEstimate("unresolved", why, n, **point)
    _, f_lo, f_hi = _interval(fn, reps[:, 0])
    se_log, z_lo, z_hi = _interval(theta[2], reps[:, 1])
    return ModeEstimate(
        "ok",
        None,
        n,
        frequency_ci95_hz=(f_lo, f_hi),
        damping_ratio_ci95=(math.exp(z_lo), math.exp(z_hi)),
        damping_se=zeta * se_log,
        **point,
    )
