"""Model against measurement: level, rms and phase agreement; JSON-ready rounding.

Part of :mod:`model.identify` (its docstring states the conventions).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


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
