"""Identification of suspension and car-body mode parameters from measured spectra.

Arrays in, frozen results out; no file I/O and no ``pipeline`` import.

Conventions
-----------
Cross spectra follow scipy's ``csd``: ``S_xy = mean(conj(X) * Y)`` over Welch
segments (Hann, 50 % overlap, mean removed, a segment with a non-finite sample
skipped), so ``angle(S_xy) < 0`` when ``y`` lags ``x``. A frequency response
``H`` is output over input (acceleration over acceleration, which for a linear
model equals displacement over displacement) in the ``e^{+i w t}`` convention of
:mod:`model.frf`: a positive phase means the output leads.

Estimator
---------
:func:`welch_frf` is the multiple-input H1 estimator: per frequency it solves
``S_xx H = S_xy`` with ``S_xx`` the ``(q, q)`` input cross-spectral matrix
(``q = 1`` gives the ordinary ``H1 = S_xy / S_xx``). The estimate's complex
error covariance is ``S_nn / (n - q) * S_xx^-1`` (``S_nn = S_yy (1 - gamma^2)``
the output noise left unexplained by the inputs, ``n`` the segments,
``gamma^2`` the multiple coherence); its inter-bin correlation at lag ``l`` is
``|sum w^2 exp(2 pi i l n / N)|^2 / (sum w^2)^2`` (4/9, 1/36 for Hann).

Fits and confidence intervals
-----------------------------
Every fit (:func:`fit_transmissibility`, :func:`fit_mode`) minimises complex
residuals ``H_model - H_measured`` whitened per bin by the error covariance
above (so low-coherence bins weigh little) and along frequency by the
inter-bin correlation (Cholesky factor of its Toeplitz matrix), with
``scipy.optimize.least_squares`` over bounded ``(ln f, ln zeta)``. The 95 %
intervals are Jacobian-based: ``cov = s^2 (J^T J)^-1`` with ``s^2`` the
residual variance of the whitened residuals (their sum of squares over
``m - p``, which also absorbs any misscaling of the weights, e.g. from Welch
segment overlap), a Student-t quantile on ``m - p`` degrees of freedom, and
``exp`` of the interval in log parameters (so intervals are positive and
asymmetric). ``nrmse`` is the coherence-weighted relative error
``sqrt(sum gamma^2 |H_model - H|^2 / sum gamma^2 |H|^2)`` over the fit bins.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import linalg, optimize, signal, stats

from .assembly import LinearModel, Point
from .carbody import carbody_point
from .frf import frf
from .lateral import carbody_on_frames
from .params import Direction, EquipmentParams, ModeParams, VehicleParams

#: Floor of a bin's error standard deviation relative to its |H|: caps the weight of bins
#: where a line (hunting) dominates the input and the coherence is nearly 1.
SIGMA_FLOOR = 5e-3
#: |H1| must exceed this somewhere in the band for a suspension resonance to be sought there.
MIN_AMPLIFICATION = 1.3
#: Bins with a (multiple) coherence below this are left out of a fit.
MIN_COHERENCE = 0.1
#: A fit whose median coherence is below this is flagged ``low_coherence``.
LOW_COHERENCE = 0.5
#: Damping ratio bounds of every fit.
ZETA_BOUNDS = (0.002, 0.6)
#: Segments a Welch estimate must average (whole-run suspension fits).
MIN_SEGMENTS = 15
#: Target half-power bandwidth ``2 zeta f`` in bins when the resolution is refined.
BINS_PER_BANDWIDTH = 16.0
#: Coarsest bin width used by the suspension fit, Hz.
MAX_BIN_WIDTH_HZ = 0.25
#: Condition number of the input matrix above which a bin is dropped (inputs too coherent).
MAX_INPUT_CONDITION = 1e4


# --------------------------------------------------------------------------- spectra


@dataclass(frozen=True)
class FrfEstimate:
    """A multiple-input H1 estimate on the bins of a band.

    Attributes
    ----------
    freqs_hz : numpy.ndarray
        ``(nf,)`` bin frequencies, Hz.
    h : numpy.ndarray
        ``(nf, q)`` complex output-over-input responses (see the module docstring).
    coherence : numpy.ndarray
        ``(nf,)`` ordinary (``q = 1``) or multiple coherence, in [0, 1].
    cov : numpy.ndarray
        ``(nf, q, q)`` complex error covariance of ``h`` per bin.
    s_in : numpy.ndarray
        ``(nf, q, q)`` input cross-spectral density matrix ``mean(conj(X_a) X_b)``, unit^2/Hz.
    s_out : numpy.ndarray
        ``(nf,)`` output PSD, unit^2/Hz.
    s_in_out : numpy.ndarray
        ``(nf, q)`` cross spectra ``mean(conj(X_a) Y)``, unit^2/Hz.
    n_segments : int
        Welch segments averaged.
    bin_width_hz : float
        Frequency resolution, Hz.
    bin_correlation : tuple of float
        Correlation of the estimate's errors between bins at lags 0, 1, 2, ...
    """

    freqs_hz: np.ndarray
    h: np.ndarray
    coherence: np.ndarray
    cov: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray
    s_in_out: np.ndarray
    n_segments: int
    bin_width_hz: float
    bin_correlation: tuple[float, ...] = (1.0,)

    def select(self, mask: np.ndarray) -> FrfEstimate:
        """The estimate on the bins where ``mask`` is true."""
        return replace(
            self,
            freqs_hz=self.freqs_hz[mask],
            h=self.h[mask],
            coherence=self.coherence[mask],
            cov=self.cov[mask],
            s_in=self.s_in[mask],
            s_out=self.s_out[mask],
            s_in_out=self.s_in_out[mask],
        )

    @property
    def bin_index(self) -> np.ndarray:
        """Integer bin numbers (frequency / bin width), for the inter-bin correlation."""
        return np.rint(self.freqs_hz / self.bin_width_hz).astype(int)


def segment_length(fs: float, bin_width_hz: float) -> int:
    """Welch segment length ``round(fs / bin_width_hz)`` (at least 8 samples)."""
    if not (fs > 0 and bin_width_hz > 0):
        raise ValueError(f"{fs=} and {bin_width_hz=} must be positive")
    return max(8, int(round(fs / bin_width_hz)))


def finest_bin_width(n_samples: int, fs: float, min_segments: int) -> float:
    """Finest bin width (Hz) that still gives ``min_segments`` 50 %-overlap segments."""
    nperseg = max(8, (2 * n_samples) // (min_segments + 1))
    return fs / nperseg


def window_bin_correlation(window: np.ndarray, max_lag: int = 4) -> tuple[float, ...]:
    """Correlation of H1 errors between bins at lags ``0..max_lag`` for a data window.

    ``|sum w^2 exp(2 pi i l n / N)|^2 / (sum w^2)^2``: for white input and
    noise, the windowed DFTs of adjacent bins correlate with ``rho(l)`` each,
    their product (the H1 error) with ``|rho(l)|^2``. Hann: 1, 4/9, 1/36, 0.
    """
    w2 = np.asarray(window, dtype=float) ** 2
    n = np.arange(w2.size)
    rho = [
        abs(np.sum(w2 * np.exp(2j * np.pi * lag * n / w2.size))) / w2.sum()
        for lag in range(max_lag + 1)
    ]
    out = [float(r**2) for r in rho]
    while len(out) > 1 and out[-1] < 1e-6:
        out.pop()
    return tuple(out)


def _segment_ffts(
    channels: Sequence[np.ndarray], fs: float, nperseg: int, band_hz: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Windowed FFTs ``(n_seg, n_ch, nf)`` in ``band_hz``, their frequencies, the window, density scale."""
    data = np.vstack([np.asarray(c, dtype=float) for c in channels])
    if data.shape[1] < nperseg:
        raise ValueError(f"need at least nperseg={nperseg} samples, got {data.shape[1]}")
    window = signal.get_window("hann", nperseg)
    step = nperseg - nperseg // 2
    segs = sliding_window_view(data, nperseg, axis=1)[:, ::step]  # (n_ch, n_seg, nperseg)
    ok = np.isfinite(segs).all(axis=(0, 2))
    segs = segs[:, ok]
    freqs = np.fft.rfftfreq(nperseg, 1.0 / fs)
    keep = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    spec = np.fft.rfft((segs - segs.mean(axis=2, keepdims=True)) * window, axis=2)[..., keep]
    scale = 2.0 / (fs * float(np.sum(window**2)))
    return np.transpose(spec, (1, 0, 2)), freqs[keep], window, scale


def welch_frf(
    inputs: Sequence[np.ndarray],
    output: np.ndarray,
    fs: float,
    bin_width_hz: float,
    band_hz: tuple[float, float],
) -> FrfEstimate:
    """Multiple-input H1 estimate of ``output`` over ``inputs`` in ``band_hz``.

    Parameters
    ----------
    inputs : sequence of numpy.ndarray
        ``q >= 1`` input time histories (same length and rate as ``output``; NaN = gap).
    output : numpy.ndarray
        Output time history.
    fs : float
        Sample rate, Hz.
    bin_width_hz : float
        Frequency resolution, Hz (segment ``round(fs / bin_width_hz)`` samples).
    band_hz : (float, float)
        Bins kept, Hz.

    Returns
    -------
    FrfEstimate
        With the error covariance of the module docstring. Bins whose input
        matrix is singular have NaN responses and zero coherence.
    """
    nperseg = segment_length(fs, bin_width_hz)
    spec, freqs, window, scale = _segment_ffts([*inputs, output], fs, nperseg, band_hz)
    n, q = spec.shape[0], len(inputs)
    if n <= q:
        raise ValueError(f"only {n} gap-free Welch segments of {nperseg} samples; need > {q}")
    x, y = spec[:, :q, :], spec[:, q, :]
    s_in = np.einsum("iaf,ibf->fab", np.conj(x), x) / n * scale
    s_io = np.einsum("iaf,if->fa", np.conj(x), y) / n * scale
    s_out = np.mean(np.abs(y) ** 2, axis=0) * scale
    good = np.linalg.cond(s_in) < MAX_INPUT_CONDITION
    eye = np.broadcast_to(np.eye(q), s_in.shape)
    s_inv = np.linalg.inv(np.where(good[:, None, None], s_in, eye))
    h = np.einsum("fab,fb->fa", s_inv, s_io)
    explained = np.real(np.einsum("fa,fa->f", np.conj(s_io), h))
    coh = np.clip(explained / np.maximum(s_out, 1e-300), 0.0, 1.0)
    s_nn = np.maximum(s_out - explained, 0.0) * n / (n - q)
    floor = (SIGMA_FLOOR * np.nan_to_num(np.abs(h)).max(axis=1, initial=0.0)) ** 2
    cov = (s_nn / n)[:, None, None] * s_inv + floor[:, None, None] * np.eye(q)
    h = np.where(good[:, None], h, np.nan)
    coh = np.where(good, coh, 0.0)
    return FrfEstimate(
        freqs, h, coh, cov, s_in, s_out, s_io, n, fs / nperseg, window_bin_correlation(window)
    )


# --------------------------------------------------------------------------- generic fit


@dataclass(frozen=True)
class FitResult:
    """A frequency and damping ratio identified from a measured response.

    Attributes
    ----------
    frequency_hz, damping_ratio : float
        Identified values (NaN when the fit failed).
    frequency_ci95_hz, damping_ratio_ci95 : (float, float)
        95 % confidence intervals (module docstring).
    nrmse : float
        Coherence-weighted normalised rms error of the fit.
    chi2_reduced : float
        Residual variance of the whitened residuals (about 1 when the error model holds).
    status : str
        ``ok``, ``above_band`` (no resonance below the band's top: a rigid or stiff
        mount; ``frequency_hz`` is then a weak estimate and
        ``frequency_ci95_hz[0]`` a lower bound), ``below_band``,
        ``low_coherence``, ``damping_at_bound``, ``failed``.
    band_hz : (float, float)
        Band of the bins fitted, Hz.
    n_bins, n_segments : int
        Bins fitted and Welch segments averaged.
    bin_width_hz : float
        Resolution of the estimate fitted, Hz.
    freqs_hz, measured, model, coherence : numpy.ndarray
        The fitted curves: ``(nf,)`` or ``(nf, k)`` complex responses.
    """

    frequency_hz: float
    damping_ratio: float
    frequency_ci95_hz: tuple[float, float]
    damping_ratio_ci95: tuple[float, float]
    nrmse: float
    chi2_reduced: float
    status: str
    band_hz: tuple[float, float]
    n_bins: int
    n_segments: int
    bin_width_hz: float
    freqs_hz: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    measured: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    model: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    coherence: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))


def _frequency_whitener(bins: np.ndarray, rho: Sequence[float]) -> np.ndarray:
    """Banded lower Cholesky factor (``scipy.linalg.solve_banded`` layout) of the inter-bin correlation.

    The correlation of bins ``i, j`` is ``rho[|bin_i - bin_j|]`` (zero beyond
    ``len(rho)``), a banded matrix whose factor has the same band.
    """
    width = max(1, len(rho))
    table = np.zeros(width + 1)
    table[: len(rho)] = rho
    n = bins.size
    ab = np.zeros((width, n))
    band = np.zeros((width, n))  # upper band form: band[width - 1 + i - j, j] = R[i, j]
    for d in range(width):
        lags = np.abs(bins[d:] - bins[: n - d]) if d else np.zeros(n, dtype=int)
        band[width - 1 - d, d:] = table[np.minimum(lags, width)]
    upper = linalg.cholesky_banded(band, lower=False)
    for d in range(width):  # lower factor L = U^T in the solve_banded (d, 0) layout
        ab[d, : n - d] = upper[width - 1 - d, d:]
    return ab


def _bin_whiteners(cov: np.ndarray) -> np.ndarray:
    """Inverse Cholesky factors ``(nf, q, q)`` of per-bin error covariances (scaled to unit variance)."""
    chol = np.linalg.cholesky(cov / 2.0)  # real and imaginary parts each carry half
    return np.linalg.inv(chol)


@dataclass(frozen=True)
class _Problem:
    """Whitened complex residuals of a model ``h(theta) (nf, k, q)`` against estimates."""

    estimates: tuple[FrfEstimate, ...]
    predict: Callable[[np.ndarray], np.ndarray]  # theta -> (nf_total, q) stacked over estimates
    w_bin: np.ndarray  # (nf_total, q, q)
    w_freq: tuple[np.ndarray, ...]  # Cholesky factors per estimate
    measured: np.ndarray  # (nf_total, q)

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        err = self.predict(theta) - self.measured
        e = np.einsum("fab,fb->fa", self.w_bin, err)
        out, start = [], 0
        for ab in self.w_freq:
            stop = start + ab.shape[1]
            block = linalg.solve_banded((ab.shape[0] - 1, 0), ab, e[start:stop])
            out += [block.real.ravel(), block.imag.ravel()]
            start = stop
        return np.concatenate(out)


def _problem(estimates: Sequence[FrfEstimate], predict: Callable) -> _Problem:
    return _Problem(
        estimates=tuple(estimates),
        predict=predict,
        w_bin=np.concatenate([_bin_whiteners(e.cov) for e in estimates]),
        w_freq=tuple(_frequency_whitener(e.bin_index, e.bin_correlation) for e in estimates),
        measured=np.concatenate([e.h for e in estimates]),
    )


def _solve(
    prob: _Problem, starts: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Best of several bounded least-squares starts: ``(theta, cov, s2, dof)`` in log parameters."""
    best = None
    for x0 in starts:
        x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
        sol = optimize.least_squares(prob.residuals, x0, bounds=(lower, upper), x_scale=0.1)
        if best is None or sol.cost < best.cost:
            best = sol
    m, p = best.fun.size, best.x.size
    dof = max(m - p, 1)
    s2 = 2.0 * best.cost / dof
    jtj = best.jac.T @ best.jac
    cov = s2 * np.linalg.pinv(jtj)
    return best.x, cov, s2, dof


def _result(
    prob: _Problem,
    theta: np.ndarray,
    cov: np.ndarray,
    s2: float,
    dof: int,
    status: str,
) -> FitResult:
    t = float(stats.t.ppf(0.975, dof))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    lo, hi = np.exp(np.clip(theta - t * se, -700, 700)), np.exp(np.clip(theta + t * se, -700, 700))
    model = prob.predict(theta)
    coh = np.concatenate([e.coherence for e in prob.estimates])
    freqs = np.concatenate([e.freqs_hz for e in prob.estimates])
    num = np.sum(coh[:, None] * np.abs(model - prob.measured) ** 2)
    den = np.sum(coh[:, None] * np.abs(prob.measured) ** 2)
    return FitResult(
        frequency_hz=float(np.exp(theta[0])),
        damping_ratio=float(np.exp(theta[1])),
        frequency_ci95_hz=(float(lo[0]), float(hi[0])),
        damping_ratio_ci95=(float(lo[1]), float(hi[1])),
        nrmse=float(math.sqrt(num / den)) if den > 0 else math.nan,
        chi2_reduced=float(s2),
        status=status,
        band_hz=(float(freqs.min()), float(freqs.max())),
        n_bins=int(freqs.size),
        n_segments=int(min(e.n_segments for e in prob.estimates)),
        bin_width_hz=float(prob.estimates[0].bin_width_hz),
        freqs_hz=freqs,
        measured=prob.measured,
        model=model,
        coherence=coh,
    )


def failed_fit(
    reason: str = "failed", band_hz: tuple[float, float] = (math.nan, math.nan)
) -> FitResult:
    """A :class:`FitResult` of NaNs with ``status`` set to ``reason``."""
    nan2 = (math.nan, math.nan)
    return FitResult(
        math.nan, math.nan, nan2, nan2, math.nan, math.nan, reason, band_hz, 0, 0, math.nan
    )


# --------------------------------------------------------------------------- equipment suspension


def base_transmissibility(
    freqs_hz: np.ndarray | float, frequency_hz: float, damping_ratio: float
) -> np.ndarray:
    """Complex transmissibility of a mass on its mounts from a moving base.

    ``T = (k + i w c) / (k - w^2 m + i w c) = (1 + 2 i zeta r) / (1 - r^2 + 2 i zeta r)``,
    ``r = f / frequency_hz``: the equipment's centre-of-gravity motion over the
    base (car body) motion at the mounts, displacement or acceleration alike.
    This is the contract's two-mount-line equipment on a locally rigid car body:
    with the mount lines symmetric about the centre of gravity the lateral
    (vertical) translation decouples from yaw (pitch), so the translation at the
    centre of gravity sees exactly this 1-DOF ratio (checked against
    :func:`model.lateral.lateral_model` in the tests). Phase positive = leads.
    """
    r = np.asarray(freqs_hz, dtype=float) / frequency_hz
    num = 1.0 + 2j * damping_ratio * r
    return num / (1.0 - r**2 + 2j * damping_ratio * r)


def _usable(est: FrfEstimate) -> np.ndarray:
    return (est.coherence >= MIN_COHERENCE) & np.isfinite(est.h).all(axis=1)


def _peak_guess(est: FrfEstimate, usable: np.ndarray) -> tuple[float, float]:
    """``(frequency, |H|)`` of the largest 3-bin-smoothed ``|H1|`` among usable bins."""
    mag = np.where(usable, np.abs(np.nan_to_num(est.h[:, 0])), 0.0)
    smooth = np.convolve(mag, np.ones(3) / 3, mode="same")
    k = int(np.argmax(smooth))
    return float(est.freqs_hz[k]), float(smooth[k])


def fit_transmissibility(
    est: FrfEstimate, correction: Callable[[np.ndarray], np.ndarray] | None = None
) -> FitResult:
    """Fit :func:`base_transmissibility` to a single-input H1 estimate (car body to equipment).

    The fit band is ``[f0 / 2, 2 f0]`` about the peak ``f0`` of ``|H1|``; when
    ``|H1|`` never exceeds :data:`MIN_AMPLIFICATION` (no resonance in the
    estimate's band: a rigid or stiff mount) every usable bin is fitted with
    the frequency free up to 10x the band's top, and the result is flagged
    ``above_band`` when it lands above it. Bins with coherence under
    :data:`MIN_COHERENCE` are left out.
    """
    usable = _usable(est)
    if usable.sum() < 6:
        return failed_fit("low_coherence")
    f_top = float(est.freqs_hz[usable].max())
    f0, peak = _peak_guess(est, usable)
    rigid = peak < MIN_AMPLIFICATION
    if rigid:
        sel, f0, f_max = usable, 2.0 * f_top, 10.0 * f_top
    else:
        sel = usable & (est.freqs_hz >= f0 / 2) & (est.freqs_hz <= 2 * f0)
        f_max = 2.0 * f_top
    if sel.sum() < 6:
        return failed_fit("low_coherence")
    sub = est.select(sel)
    corr = np.ones(sub.freqs_hz.size) if correction is None else correction(sub.freqs_hz)
    prob = _problem(
        [sub], lambda th: (corr * base_transmissibility(sub.freqs_hz, *np.exp(th)))[:, None]
    )
    lower = np.log([0.25 * float(sub.freqs_hz.min()), ZETA_BOUNDS[0]])
    upper = np.log([f_max, ZETA_BOUNDS[1]])
    starts = [np.log([f0, z]) for z in (0.03, 0.1, 0.3)]
    theta, cov, s2, dof = _solve(prob, starts, lower, upper)
    status = _status(theta, lower, upper, sub, f_top)
    return _result(prob, theta, cov, s2, dof, status)


def _status(
    theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, sub: FrfEstimate, f_top: float
) -> str:
    f, zeta = np.exp(theta)
    if f > f_top:
        return "above_band"
    if f < float(sub.freqs_hz.min()):
        return "below_band"
    if np.median(sub.coherence) < LOW_COHERENCE:
        return "low_coherence"
    if theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        return "damping_at_bound"
    return "ok"


def identify_suspension(
    base: np.ndarray,
    equipment: np.ndarray,
    fs: float,
    band_hz: tuple[float, float],
    *,
    min_segments: int = MIN_SEGMENTS,
    max_bin_width_hz: float = MAX_BIN_WIDTH_HZ,
    correction: Callable[[np.ndarray], np.ndarray] | None = None,
) -> FitResult:
    """Suspension frequency and damping of an equipment from time histories.

    Parameters
    ----------
    base : numpy.ndarray
        Car-body acceleration at the equipment's mounts (input), m/s^2; NaN = gap.
    equipment : numpy.ndarray
        Equipment acceleration in the same direction (output), m/s^2.
    fs : float
        Sample rate of both, Hz.
    band_hz : (float, float)
        Analysis band, Hz (e.g. 0.5-15).
    min_segments : int
        Welch segments the estimate must average; fixes the finest resolution.
    max_bin_width_hz : float
        Coarsest resolution, Hz.
    correction : callable, optional
        ``correction(freqs_hz)``: complex factor on the model, e.g. the
        :func:`base_motion_ratio` of a flexible car body.

    Returns
    -------
    FitResult
        See :func:`fit_transmissibility`. The resolution is refined (at most three
        passes) until the half-power bandwidth ``2 zeta f`` spans about
        :data:`BINS_PER_BANDWIDTH` bins, so the Hann window's smoothing does not
        bias the damping; when the record is too short for that, ``status`` is
        ``resolution_limited`` (the damping is then overestimated). ``failed``
        with ``status="too_short"`` when not even ``max_bin_width_hz`` gives
        ``min_segments`` segments.
    """
    n = min(np.size(base), np.size(equipment))
    return refine_resolution(
        lambda bw: fit_transmissibility(
            welch_frf([base[:n]], equipment[:n], fs, bw, band_hz), correction
        ),
        n,
        fs,
        min_segments=min_segments,
        max_bin_width_hz=max_bin_width_hz,
    )


def refine_resolution(
    fit_at: Callable[[float], FitResult],
    n_samples: int,
    fs: float,
    *,
    min_segments: int = MIN_SEGMENTS,
    max_bin_width_hz: float = MAX_BIN_WIDTH_HZ,
    start_bin_width_hz: float = 0.1,
) -> FitResult:
    """Fit at a resolution matched to the identified damping (at most four passes).

    ``fit_at(bin_width_hz)`` estimates and fits; the next bin width is
    ``2 zeta f /`` :data:`BINS_PER_BANDWIDTH`, clipped to what ``n_samples``
    allow with ``min_segments`` segments and to ``max_bin_width_hz``, until it
    changes by less than 10 %. ``status`` becomes ``resolution_limited`` when
    the record is too short for the target resolution, ``too_short`` when not
    even ``max_bin_width_hz`` gives ``min_segments`` segments.
    """
    bw_min = finest_bin_width(n_samples, fs, min_segments)
    if bw_min > max_bin_width_hz:
        return failed_fit("too_short")
    bw = float(np.clip(start_bin_width_hz, bw_min, max_bin_width_hz))
    fit, target = failed_fit(), bw
    for _ in range(4):
        fit = fit_at(bw)
        if fit.status not in ("ok", "damping_at_bound"):
            return fit
        target = 2 * fit.damping_ratio * fit.frequency_hz / BINS_PER_BANDWIDTH
        new = float(np.clip(target, bw_min, max_bin_width_hz))
        if abs(math.log(new / bw)) < math.log(1.1):
            break
        bw = new
    if fit.status == "ok" and target < 0.8 * bw_min:
        fit = replace(fit, status="resolution_limited")
    return fit


# --------------------------------------------------------------------------- car-body modes


def frame_input_model(
    vehicle: VehicleParams, equipment: Sequence[EquipmentParams], direction: Direction
) -> LinearModel:
    """The car body with its equipment on the secondary suspension, bogie frames as inputs.

    Lateral: :func:`model.lateral.lateral_model` (inputs ``bogie1.y``,
    ``bogie2.y``). Vertical: the same assembly with the secondary vertical
    stiffness and damping to prescribed bogie-frame bounces ``bogie1.z``,
    ``bogie2.z`` at the bogie centres (the measured frames replace the running
    gear below them). Output points as in :mod:`model.carbody`.
    """
    return carbody_on_frames(vehicle, equipment, direction)


def with_mode(
    vehicle: VehicleParams, name: str, frequency_hz: float, damping_ratio: float
) -> VehicleParams:
    """A copy of ``vehicle`` whose mode ``name`` has the given frequency and damping ratio."""
    names = [m.name for m in vehicle.modes]
    if name not in names:
        raise ValueError(f"mode {name!r} is not one of the vehicle's modes {names}")
    modes = tuple(
        replace(m, frequency_hz=frequency_hz, damping_ratio=damping_ratio) if m.name == name else m
        for m in vehicle.modes
    )
    return replace(vehicle, modes=modes)


def frame_responses(
    model: LinearModel,
    freqs_hz: np.ndarray,
    inputs: Sequence[str],
    outputs: Sequence[str | Point],
) -> np.ndarray:
    """Responses ``(nf, n_out, q)`` of ``outputs`` to unit motion of each input (m/m = (m/s^2)/(m/s^2))."""
    cols = [frf(model, freqs_hz, {name: 1.0}, outputs) for name in inputs]
    return np.stack(cols, axis=2)


def fit_mode(
    estimates: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    mode: str,
    inputs: Sequence[str],
    *,
    band_hz: tuple[float, float] | None = None,
) -> FitResult:
    """Frequency and damping ratio of car-body mode ``mode`` from bogie-frame-to-car-body responses.

    Parameters
    ----------
    estimates : sequence of FrfEstimate
        One (multiple-input) H1 estimate per car-body output, its inputs in the
        order of ``inputs``.
    outputs : sequence of str or Point
        The model point of each estimate's output (e.g. ``"carbody_at_converter"``).
    vehicle : VehicleParams
        The vehicle; ``mode``'s frequency and damping are the prior and start.
    equipment : sequence of EquipmentParams
        The equipment, with their identified suspensions.
    mode : str
        Name of the mode fitted (its direction picks the model).
    inputs : sequence of str
        Model inputs of the estimates' columns, e.g. ``("bogie1.y", "bogie2.y")``.
    band_hz : (float, float), optional
        Bins fitted; default ``[0.6, 1.5]`` x the prior frequency.

    Returns
    -------
    FitResult
        ``frequency_hz`` is the bare car body's mode (the ``[[vehicle.modes]]``
        parameter, not the coupled peak); ``measured``/``model`` are
        ``(nf_total, q)`` stacked over the estimates. Bounds: frequency
        ``[0.5, 2]`` x the prior, damping :data:`ZETA_BOUNDS`.
    """
    prior = next((m for m in vehicle.modes if m.name == mode), None)
    if prior is None:
        raise ValueError(f"mode {mode!r} is not one of the vehicle's modes")
    lo, hi = band_hz or (0.6 * prior.frequency_hz, 1.5 * prior.frequency_hz)
    subs = [e.select(_usable(e) & (e.freqs_hz >= lo) & (e.freqs_hz <= hi)) for e in estimates]
    keep = [(s, o) for s, o in zip(subs, outputs, strict=True) if s.freqs_hz.size >= 6]
    if not keep:
        return failed_fit("low_coherence", (lo, hi))
    subs, outs = [k[0] for k in keep], [k[1] for k in keep]
    predict = _mode_predictor(subs, outs, vehicle, equipment, prior, inputs)
    prob = _problem(subs, predict)
    lower = np.log([0.5 * prior.frequency_hz, ZETA_BOUNDS[0]])
    upper = np.log([2.0 * prior.frequency_hz, ZETA_BOUNDS[1]])
    z0 = max(prior.damping_ratio, 0.01)
    starts = [np.log([prior.frequency_hz, z]) for z in sorted({z0, 0.02, 0.08})]
    theta, cov, s2, dof = _solve(prob, starts, lower, upper)
    coherence = np.concatenate([s.coherence for s in subs])
    status = "ok"
    if theta[0] <= lower[0] + 1e-3 or theta[0] >= upper[0] - 1e-3:
        status = "at_bound"
    elif np.median(coherence) < LOW_COHERENCE:
        status = "low_coherence"
    elif theta[1] <= lower[1] + 1e-3 or theta[1] >= upper[1] - 1e-3:
        status = "damping_at_bound"
    return _result(prob, theta, cov, s2, dof, status)


def _mode_predictor(
    subs: Sequence[FrfEstimate],
    outputs: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    prior: ModeParams,
    inputs: Sequence[str],
) -> Callable[[np.ndarray], np.ndarray]:
    def predict(theta: np.ndarray) -> np.ndarray:
        f, zeta = np.exp(theta)
        model = frame_input_model(
            with_mode(vehicle, prior.name, f, zeta), equipment, prior.direction
        )
        parts = [
            frame_responses(model, s.freqs_hz, inputs, [o])[:, 0, :]
            for s, o in zip(subs, outputs, strict=True)
        ]
        return np.concatenate(parts)

    return predict


# --------------------------------------------------------------------------- model vs measurement


def csd_matrix(
    channels: Sequence[np.ndarray], fs: float, bin_width_hz: float, band_hz: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, int]:
    """Welch cross-spectral density matrix of several channels.

    Returns
    -------
    freqs_hz : numpy.ndarray
        ``(nf,)`` Hz.
    s : numpy.ndarray
        ``(nf, n, n)`` one-sided densities ``S_ab = mean(conj(X_a) X_b)``, unit^2/Hz
        (segments with a gap in any channel skipped).
    n_segments : int
    """
    nperseg = segment_length(fs, bin_width_hz)
    spec, freqs, _, scale = _segment_ffts(channels, fs, nperseg, band_hz)
    if spec.shape[0] == 0:
        raise ValueError("no gap-free Welch segment in the channels")
    s = np.einsum("iaf,ibf->fab", np.conj(spec), spec) / spec.shape[0] * scale
    return freqs, s, int(spec.shape[0])


def predicted_csd(h: np.ndarray, s_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Output spectra of a linear model driven by inputs with cross-spectral matrix ``s_in``.

    Parameters
    ----------
    h : numpy.ndarray
        ``(nf, n_out, q)`` model responses (outputs over inputs).
    s_in : numpy.ndarray
        ``(nf, q, q)`` input cross-spectral matrix ``mean(conj(X_a) X_b)``.

    Returns
    -------
    s_out : numpy.ndarray
        ``(nf, n_out, n_out)``: ``S_ab = sum_cd conj(h_ac) h_bd S_in,cd``.
    s_in_out : numpy.ndarray
        ``(nf, q, n_out)``: ``S_{x_c y_a} = sum_d S_in,cd h_ad``.
    """
    s_out = np.einsum("fac,fbd,fcd->fab", np.conj(h), h, s_in)
    s_io = np.einsum("fcd,fad->fca", s_in, h)
    return s_out, s_io


def validation_metrics(
    psd_measured: np.ndarray,
    psd_model: np.ndarray,
    cross_measured: np.ndarray | None = None,
    cross_model: np.ndarray | None = None,
    coherence: np.ndarray | None = None,
) -> dict[str, float]:
    """Agreement of a predicted spectrum with a measured one (equal frequency bins).

    Returns
    -------
    dict
        ``level_error_db``: rms over the bins of ``10 log10(psd_model / psd_measured)``,
        weighted by ``coherence`` (so bins where the measurement is noise count little);
        ``rms_ratio``: ``sqrt(sum psd_model / sum psd_measured)`` (band rms,
        predicted over measured); ``phase_error_deg`` (with cross spectra): rms
        of the wrapped phase difference of the cross spectra to a reference,
        weighted by ``coherence`` (the measured coherence with the reference),
        NaN without them.
    """
    pm, pp = np.asarray(psd_measured, float), np.asarray(psd_model, float)
    ok = (pm > 0) & (pp > 0) & np.isfinite(pm) & np.isfinite(pp)
    w = np.ones(pm.size) if coherence is None else np.nan_to_num(np.asarray(coherence, float))
    out = {"level_error_db": math.nan, "rms_ratio": math.nan, "phase_error_deg": math.nan}
    if ok.any() and w[ok].sum() > 0:
        err = (10 * np.log10(pp[ok] / pm[ok])) ** 2
        out["level_error_db"] = float(np.sqrt(np.sum(w[ok] * err) / w[ok].sum()))
        out["rms_ratio"] = float(math.sqrt(pp[ok].sum() / pm[ok].sum()))
    if cross_measured is not None and cross_model is not None:
        d = np.angle(np.asarray(cross_model) * np.conj(np.asarray(cross_measured)))
        if w.sum() > 0:
            out["phase_error_deg"] = float(np.degrees(np.sqrt(np.sum(w * d**2) / w.sum())))
    return out


def rounded(obj: object, digits: int = 4) -> object:
    """``obj`` with every float rounded to ``digits`` significant digits, inf as NaN (for JSON)."""
    if isinstance(obj, float | np.floating):
        x = float(obj)
        if not math.isfinite(x):
            return math.nan  # JSON writers turn NaN into null; inf has no JSON form
        return x if x == 0 else float(f"{x:.{digits}g}")
    if isinstance(obj, np.ndarray):
        return [rounded(v, digits) for v in obj.tolist()]
    if isinstance(obj, Mapping):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [rounded(v, digits) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def identify_mode(
    inputs: Sequence[np.ndarray],
    outputs: Sequence[np.ndarray],
    fs: float,
    points: Sequence[str | Point],
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    mode: str,
    input_names: Sequence[str],
    *,
    band_hz: tuple[float, float] | None = None,
    min_segments: int = MIN_SEGMENTS,
) -> FitResult:
    """:func:`fit_mode` on time histories, with the resolution refined as in :func:`refine_resolution`.

    ``inputs`` are the bogie-frame accelerations (``q`` of them, in the order of
    ``input_names``), ``outputs`` the car-body accelerations at ``points``; all
    at ``fs`` Hz and of equal length (NaN = gap).
    """
    n = min(np.size(x) for x in [*inputs, *outputs])
    prior = next((m for m in vehicle.modes if m.name == mode), None)
    if prior is None:
        raise ValueError(f"mode {mode!r} is not one of the vehicle's modes")
    lo, hi = band_hz or (0.6 * prior.frequency_hz, 1.5 * prior.frequency_hz)
    xs = [np.asarray(x, dtype=float)[:n] for x in inputs]

    def fit_at(bw: float) -> FitResult:
        ests = [welch_frf(xs, np.asarray(y, dtype=float)[:n], fs, bw, (lo, hi)) for y in outputs]
        return fit_mode(ests, points, vehicle, equipment, mode, input_names, band_hz=(lo, hi))

    return refine_resolution(fit_at, n, fs, min_segments=min_segments)


def mount_line_point(vehicle: VehicleParams, eq: EquipmentParams, direction: Direction) -> Point:
    """The mean car-body displacement over an equipment's two mount lines (``x +- length/2``)."""
    half = eq.length_m / 2
    front = carbody_point(vehicle, eq.position_m - half, direction)
    back = carbody_point(vehicle, eq.position_m + half, direction)
    return (front + back) * 0.5


def base_motion_ratio(
    model: LinearModel,
    freqs_hz: np.ndarray,
    s_in: np.ndarray,
    inputs: Sequence[str],
    sensor: str | Point,
    mounts: Point,
) -> np.ndarray:
    """Factor between the equipment's true base motion and the car-body sensor, as H1 sees it.

    The equipment's translation follows the *mean* car-body motion over its
    mount lines, ``g``; the car-body sensor (at the centre of gravity) reads
    ``c``. A flexible car body makes them differ (a free-free mode's
    curvature: a few % for a 3 m equipment on a 25 m car body). With the
    bogie-frame inputs' cross-spectral matrix ``s_in`` (``(nf, q, q)``), the
    measured H1 (car body -> equipment) is ``T(f)`` times
    ``sum conj(c_a) g_b S_ab / sum conj(c_a) c_b S_ab``, returned ``(nf,)``.
    """
    c = frame_responses(model, freqs_hz, inputs, [sensor])[:, 0, :]
    g = frame_responses(model, freqs_hz, inputs, [mounts])[:, 0, :]
    num = np.einsum("fa,fb,fab->f", np.conj(c), g, s_in)
    den = np.einsum("fa,fb,fab->f", np.conj(c), c, s_in)
    return np.where(np.abs(den) > 0, num / np.where(den == 0, 1, den), 1.0)
