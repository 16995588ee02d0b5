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
residuals ``E[H1]_model - H_measured`` whitened per bin by the error covariance
above (so low-coherence bins weigh little) and along frequency by the
inter-bin correlation (Cholesky factor of its Toeplitz matrix), with
``scipy.optimize.least_squares`` over bounded ``(ln f, ln zeta)``;
``E[H1]_model`` is the model smoothed by the window as a Welch estimate sees
it (:mod:`~model.identify.leakage`). The 95 % intervals
(:mod:`~model.identify.intervals`) are the larger of the Jacobian interval
(``s^2 (J^T J)^-1``, ``s^2`` the whitened residual variance, Student t on
``m - p``) and a linearised delete-one-block jackknife over time blocks of
Welch segments, plus (modes) the identified equipment's uncertainty
propagated; ``exp`` of the interval in log parameters (positive,
asymmetric); null bounds where the data cannot resolve the parameter.
``nrmse`` is the coherence-weighted relative error
``sqrt(sum gamma^2 |H_model - H|^2 / sum gamma^2 |H|^2)`` over the fit bins.

Sub-modules: :mod:`~model.identify.estimate` (H1, reference and CSD estimates),
:mod:`~model.identify.fitting` (the generic fit),
:mod:`~model.identify.leakage` (the window's resolution bias),
:mod:`~model.identify.intervals` (the intervals),
:mod:`~model.identify.suspension` (equipment), :mod:`~model.identify.modes`
(car-body modes), :mod:`~model.identify.validation` (model vs measurement).
"""

from .estimate import (
    LOW_COHERENCE,
    MAX_INPUT_CONDITION,
    MIN_COHERENCE,
    SIGMA_FLOOR,
    FrfEstimate,
    csd_matrix,
    finest_bin_width,
    predicted_csd,
    reference_frf,
    usable_bins,
    welch_frf,
    window_bin_correlation,
)
from .fitting import (
    BINS_PER_BANDWIDTH,
    MAX_BIN_WIDTH_HZ,
    MIN_SEGMENTS,
    ZETA_BOUNDS,
    FitResult,
    Problem,
    failed_fit,
    make_problem,
    make_result,
    refine_resolution,
    solve,
)
from .modes import fit_mode, frame_input_model, frame_responses, identify_mode, with_mode
from .suspension import (
    MIN_AMPLIFICATION,
    base_motion_ratio,
    base_transmissibility,
    fit_transmissibility,
    identify_suspension,
    mount_line_point,
)
from .validation import rounded, validation_metrics

__all__ = [
    "BINS_PER_BANDWIDTH",
    "FitResult",
    "FrfEstimate",
    "LOW_COHERENCE",
    "MAX_BIN_WIDTH_HZ",
    "MAX_INPUT_CONDITION",
    "MIN_AMPLIFICATION",
    "MIN_COHERENCE",
    "MIN_SEGMENTS",
    "Problem",
    "SIGMA_FLOOR",
    "ZETA_BOUNDS",
    "base_motion_ratio",
    "base_transmissibility",
    "csd_matrix",
    "failed_fit",
    "finest_bin_width",
    "fit_mode",
    "fit_transmissibility",
    "frame_input_model",
    "frame_responses",
    "identify_mode",
    "identify_suspension",
    "make_problem",
    "make_result",
    "mount_line_point",
    "predicted_csd",
    "reference_frf",
    "refine_resolution",
    "rounded",
    "solve",
    "usable_bins",
    "validation_metrics",
    "welch_frf",
    "window_bin_correlation",
    "with_mode",
]
