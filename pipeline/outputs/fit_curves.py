"""Fitted and measured curves the report and the recording show: transmissibility, model vs measurement.

Transmissibility is ``H1 = S_xy / S_xx`` with ``S_xy = conj(X) Y``
(:mod:`model.spectral`), x the car body at the equipment's mounts and y the
equipment: its phase is the equipment's relative to the car body, negative
when the equipment lags. The model curve is the fit's own (from ``fit.json``)
or the 1-DOF :func:`model.identify.base_transmissibility` of the identified
frequency and damping.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from model.identify import base_transmissibility
from pipeline.analysis.coupling import aligned, equipment_pairs
from pipeline.context import RunContext
from pipeline.dsp.gaps import longest_run
from pipeline.dsp.welch import welch
from pipeline.types import Channel

MIN_TRANSMISSIBILITY_SAMPLES = 64  # shortest common stretch given a transmissibility
#: half-overlapping segments at least, so the coherence means something
TRANSMISSIBILITY_SEGMENTS = 7


# --- transmissibility ----------------------------------------------------------------------


@dataclass(frozen=True)
class Transmissibility:
    """Measured and model transmissibility of one equipment against the car body.

    ``magnitude`` is ``|H1|`` (equipment over car body), ``phase_deg`` its
    phase (negative: the equipment lags), ``coherence`` in [0, 1]; the
    ``model_*`` curves are on their own grid ``model_freqs_hz``.
    """

    equipment: str
    direction: str
    freqs_hz: np.ndarray
    magnitude: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray | None
    model_freqs_hz: np.ndarray | None = None
    model_magnitude: np.ndarray | None = None
    model_phase_deg: np.ndarray | None = None
    model_label: str = ""


def _common_stretch(cb: Channel, eq: Channel) -> tuple[np.ndarray, np.ndarray]:
    """Both channels' samples over their longest common stretch where both are finite."""
    x, y = aligned(cb, eq, -math.inf, math.inf)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return x[:0], y[:0]
    i0, i1 = longest_run(ok)
    return x[i0:i1], y[i0:i1]


def measured_transmissibility(
    cb: Channel, eq: Channel, bin_width_hz: float, max_hz: float
) -> Transmissibility | None:
    """H1 of equipment over car body (``S_xy / S_xx``, ``S_xy = conj(X) Y``) with coherence.

    Parameters
    ----------
    cb, eq : Channel
        The car body at the equipment's mounts (x) and the equipment (y).
    bin_width_hz : float
        Grid spacing, Hz (segments shortened so the stretch holds
        :data:`TRANSMISSIBILITY_SEGMENTS`).
    max_hz : float
        Highest frequency kept, Hz (0 Hz is dropped).

    Returns
    -------
    Transmissibility or None
        On the longest stretch where both are finite; None when the rates
        differ or the stretch is shorter than :data:`MIN_TRANSMISSIBILITY_SAMPLES`.
    """
    if abs(cb.rate_hz - eq.rate_hz) > 1e-9 * cb.rate_hz:
        return None
    x, y = _common_stretch(cb, eq)
    if x.size < MIN_TRANSMISSIBILITY_SAMPLES:
        return None
    est = welch(
        x, y, fs=cb.rate_hz, bin_width_hz=bin_width_hz, min_segments=TRANSMISSIBILITY_SEGMENTS
    )
    if est.n_segments == 0 or est.syy is None or est.sxy is None:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        h = est.sxy / est.sxx
        coh = np.abs(est.sxy) ** 2 / (est.sxx * est.syy)
    sel = (est.freqs_hz > 0) & (est.freqs_hz <= max_hz)
    return Transmissibility(
        eq.equipment or eq.name,
        eq.direction or "",
        est.freqs_hz[sel],
        np.abs(h[sel]),
        np.degrees(np.angle(h[sel])),
        coh[sel],
    )


def fit_entry(fit: Mapping | None, equipment: str, direction: str) -> dict | None:
    """The ``fit.json`` equipment entry of ``equipment`` in ``direction`` (None when absent)."""
    if not fit:
        return None
    for e in fit.get("equipment") or []:
        if e.get("name") == equipment and e.get("direction", direction) == direction:
            return e
    return None


def _curves(entry: Mapping) -> Mapping:
    """The ``transmissibility`` curves of a ``fit.json`` equipment entry (empty when none)."""
    curves = entry.get("transmissibility")
    return curves if isinstance(curves, Mapping) else {}


def _array(curves: Mapping, key: str) -> np.ndarray | None:
    v = curves.get(key)
    return None if v is None else np.asarray(v, dtype=float)


def fit_transmissibility(entry: Mapping) -> Transmissibility | None:
    """The measured curves a ``fit.json`` entry carries, or None.

    ``entry["transmissibility"]`` holds ``frequency_hz``, ``measured_ratio``,
    ``measured_phase_deg`` and ``coherence`` (the fit stage's thinned H1).
    """
    curves = _curves(entry)
    f, mag = _array(curves, "frequency_hz"), _array(curves, "measured_ratio")
    if f is None or mag is None:
        return None
    ph = _array(curves, "measured_phase_deg")
    return Transmissibility(
        entry.get("name", ""),
        entry.get("direction", ""),
        f,
        mag,
        ph if ph is not None else np.full(f.size, np.nan),
        _array(curves, "coherence"),
    )


def with_model(tr: Transmissibility, entry: Mapping | None) -> Transmissibility:
    """``tr`` with the fitted model overlaid.

    The fit's own model curve when the entry carries one (``transmissibility``
    with ``frequency_hz``, ``model_ratio`` and ``model_phase_deg``); otherwise
    :func:`model.identify.base_transmissibility` of the identified
    ``suspension_frequency_hz`` and ``damping_ratio`` on ``tr``'s grid;
    ``tr`` unchanged when the entry has neither.
    """
    if not entry:
        return tr
    curves = _curves(entry)
    f, mag = _array(curves, "frequency_hz"), _array(curves, "model_ratio")
    if f is not None and mag is not None:
        ph = _array(curves, "model_phase_deg")
        return replace(
            tr, model_freqs_hz=f, model_magnitude=mag, model_phase_deg=ph, model_label="fit model"
        )
    fn, zeta = entry.get("suspension_frequency_hz"), entry.get("damping_ratio")
    if fn is None or zeta is None or not (fn > 0):
        return tr
    h = base_transmissibility(tr.freqs_hz, float(fn), float(zeta))
    return replace(
        tr,
        model_freqs_hz=tr.freqs_hz,
        model_magnitude=np.abs(h),
        model_phase_deg=np.degrees(np.angle(h)),
        model_label=f"1-DOF fit: {fn:.2f} Hz, zeta {zeta:.3f}",
    )


def transmissibilities(ctx: RunContext) -> list[Transmissibility]:
    """Measured transmissibility of every (car body, equipment) pair, with the fitted model.

    Pairs by :func:`pipeline.analysis.coupling.equipment_pairs`. Curves carried
    in ``fit.json`` (``equipment[i].transmissibility``) win over the ones
    estimated here from the whole run (at twice the analysis bin width, up to
    ``max(2 * band high, 20)`` Hz).
    """
    out = []
    an = ctx.cfg.analysis
    hi = max(2 * an.band_hz[1], 20.0)
    pairs, _ = equipment_pairs(ctx.run)
    for pair in pairs:
        entry = fit_entry(ctx.fit, pair.equipment_name, pair.direction)
        tr = fit_transmissibility(entry) if entry else None
        if tr is None:
            tr = measured_transmissibility(pair.car_body, pair.equipment, 2 * an.bin_width_hz, hi)
        if tr is not None:
            out.append(with_model(tr, entry))
    return out


# --- model against measurement -------------------------------------------------------------


@dataclass(frozen=True)
class ModelComparison:
    """A measured and a model PSD of one channel ((m/s^2)^2/Hz against Hz) and the agreement."""

    name: str
    direction: str
    freqs_hz: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    metrics: dict


def _comparison(direction: str, row: Mapping) -> ModelComparison | None:
    c = row.get("curves") or {}
    f, m, y = c.get("frequency_hz"), c.get("measured_psd"), c.get("model_psd")
    if f is None or m is None or y is None:
        return None
    return ModelComparison(
        str(row.get("channel", "?")),
        direction,
        np.asarray(f, float),
        np.asarray(m, float),
        np.asarray(y, float),
        {k: v for k, v in row.items() if k != "curves"},
    )


def model_comparisons(fit: Mapping | None) -> list[ModelComparison]:
    """Model-vs-measurement spectra from ``fit["model_vs_measurement"]``.

    The fit stage's shape: per direction a mapping with ``channels``, each
    with ``channel``, ``curves`` (``frequency_hz``, ``measured_psd``,
    ``model_psd``) and agreement metrics (``level_error_db``, ``rms_ratio``,
    ``phase_error_deg``); a direction may instead hold ``skipped``. Empty when
    the fit has none.
    """
    src = (fit or {}).get("model_vs_measurement")
    if not isinstance(src, Mapping):
        return []
    out = []
    for direction, block in src.items():
        rows = block.get("channels") if isinstance(block, Mapping) else None
        for row in rows or []:
            item = _comparison(str(direction), row)
            if item is not None:
                out.append(item)
    return out


def model_skipped(fit: Mapping | None) -> list[str]:
    """Directions the model comparison skipped, with the reason."""
    src = (fit or {}).get("model_vs_measurement")
    if not isinstance(src, Mapping):
        return []
    return [
        f"{d}: {b['skipped']}" for d, b in src.items() if isinstance(b, Mapping) and "skipped" in b
    ]
