"""The curves ``fit.json`` carries for the report: thinned to :data:`CURVE_POINTS` points.

Phases are in degrees, ``angle`` of the complex ratio (output over input);
ratios and PSDs are as measured or modelled (m/s^2 over m/s^2, (m/s^2)^2/Hz).
"""

from __future__ import annotations

import numpy as np

from model.identify import FitResult

#: Most points of a curve written to fit.json.
CURVE_POINTS = 400


def thin_indices(n: int) -> np.ndarray:
    """At most :data:`CURVE_POINTS` evenly spread, unique indices into ``n`` points, both ends kept."""
    return np.unique(np.linspace(0, n - 1, min(n, CURVE_POINTS)).round().astype(int))


def transmissibility_curve(fit: FitResult) -> dict:
    """Measured and fitted transmissibility of a suspension fit (``{}`` without bins)."""
    if fit.freqs_hz.size == 0:
        return {}
    idx = thin_indices(fit.freqs_hz.size)
    meas, mod = fit.measured[idx, 0], fit.model[idx, 0]
    return {
        "frequency_hz": fit.freqs_hz[idx],
        "measured_ratio": np.abs(meas),
        "measured_phase_deg": np.degrees(np.angle(meas)),
        "model_ratio": np.abs(mod),
        "model_phase_deg": np.degrees(np.angle(mod)),
        "coherence": fit.coherence[idx],
    }


def comparison_curves(
    freqs: np.ndarray,
    psd_measured: np.ndarray,
    psd_model: np.ndarray,
    cross_measured: np.ndarray,
    cross_model: np.ndarray,
    coherence: np.ndarray,
) -> dict:
    """A channel's measured and predicted PSD and cross-spectrum phase to its reference."""
    idx = thin_indices(freqs.size)
    return {
        "frequency_hz": freqs[idx],
        "measured_psd": psd_measured[idx],
        "model_psd": psd_model[idx],
        "measured_phase_deg": np.degrees(np.angle(cross_measured[idx])),
        "model_phase_deg": np.degrees(np.angle(cross_model[idx])),
        "coherence": coherence[idx],
    }
