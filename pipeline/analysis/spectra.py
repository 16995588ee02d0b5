"""Welch spectra of the analysis lane, dominant peaks and their labels.

Spectra are one-sided PSDs in (m/s^2)^2/Hz on a grid of ``bin_width_hz``
(``[analysis] bin_width_hz``, default 0.1 Hz): Hann segments with 50 %
overlap, mean removed, segments touching a gap skipped. For a stretch too
short for ``min_segments`` segments of ``rate / bin_width`` samples (an
event), the segment is shortened to give ``min_segments`` segments and
zero-padded to the same grid, so the *resolution* (:attr:`Spectrum.resolution_hz`,
``rate / nperseg``) is coarser than the grid spacing; both are recorded.

Peak amplitude: the amplitude of the sine with the same power as the peak,
``sqrt(2 * integral of the PSD over the Hann main lobe +-2 resolution)``; a
sine of amplitude A gives A. Peaks are local maxima of ``10 log10(PSD)``
inside ``[analysis] band_hz`` with a prominence of at least
``peak_prominence_db`` (6 dB) and an amplitude of at least
:data:`MIN_RELATIVE_AMPLITUDE` (10 %) of the largest one (a short event's
3-segment PSD scatters by several dB, so prominence alone would list noise),
at most ``peak_count`` per spectrum, ranked by amplitude; the frequency is refined by a parabola through the log-PSD of the
three bins around the maximum.

Labels: a peak within ``max(label_tolerance_hz, 2 * resolution)`` of a known
frequency gets the nearest one's label: ``hunting`` (the run's or event's
hunting frequency; every acceleration channel), ``suspension`` (an equipment's
mount frequency in the channel's direction, ``sqrt(k / m) / (2 pi)`` with the
vertical or lateral mount stiffness; car-body channels: every equipment,
equipment channels: their own), ``carbody_mode`` (a ``[[vehicle.modes]]``
frequency in the channel's direction; car-body and equipment channels).
Otherwise the label is null.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.config import Config, EquipmentConfig
from pipeline.dsp.welch import welch
from pipeline.types import Channel

MAIN_LOBE_RESOLUTIONS = 2.0  # Hann main lobe half-width in resolution units
MIN_RELATIVE_AMPLITUDE = 0.1  # a dominant peak has at least this fraction of the largest one


@dataclass(frozen=True)
class Spectrum:
    """A Welch PSD of one channel over the whole run (``event`` 0) or one event.

    ``psd`` in (m/s^2)^2/Hz at ``freqs_hz``; ``resolution_hz`` is ``rate / nperseg``.
    """

    channel: str
    event: int
    t_start_s: float
    t_end_s: float
    freqs_hz: np.ndarray
    psd: np.ndarray
    n_segments: int
    resolution_hz: float


@dataclass(frozen=True)
class Peak:
    """A dominant spectral peak: frequency (Hz), sine-equivalent amplitude (m/s^2), label."""

    rank: int
    frequency_hz: float
    amplitude_ms2: float
    label: str | None


def welch_psd(
    x: np.ndarray, fs: float, bin_width_hz: float, min_segments: int = 1
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Welch PSD of ``x`` with gap segments skipped (:func:`model.spectral.welch`).

    Returns
    -------
    freqs_hz, psd : numpy.ndarray
        Grid and one-sided density, (unit)^2/Hz; all NaN when no segment is usable.
    n_segments : int
        Segments averaged.
    resolution_hz : float
        ``fs / nperseg``.
    """
    est = welch(x, fs=fs, bin_width_hz=bin_width_hz, min_segments=min_segments)
    return est.freqs_hz, est.sxx, est.n_segments, est.resolution_hz


def channel_spectrum(
    ch: Channel, event: int, bin_width_hz: float, min_segments: int = 1
) -> Spectrum:
    """:class:`Spectrum` of a whole channel or an event's slice of it."""
    f, p, n, res = welch_psd(ch.samples, ch.rate_hz, bin_width_hz, min_segments)
    return Spectrum(ch.name, event, ch.t0_s, ch.t_end_s, f, p, n, res)


def band_amplitude(freqs: np.ndarray, psd: np.ndarray, f_hz: float, resolution_hz: float) -> float:
    """Sine-equivalent amplitude ``sqrt(2 * integral of psd over f_hz +- 2 resolution)``."""
    if not (math.isfinite(f_hz) and math.isfinite(resolution_hz)):
        return math.nan
    df = freqs[1] - freqs[0]
    lobe = np.abs(freqs - f_hz) <= MAIN_LOBE_RESOLUTIONS * resolution_hz + 1e-9
    return float(math.sqrt(2.0 * np.sum(psd[lobe]) * df)) if lobe.any() else math.nan


def _refine(freqs: np.ndarray, logp: np.ndarray, k: int) -> float:
    if k <= 0 or k >= freqs.size - 1:
        return float(freqs[k])
    a, b, c = logp[k - 1], logp[k], logp[k + 1]
    den = a - 2 * b + c
    shift = 0.5 * (a - c) / den if den < 0 else 0.0
    return float(freqs[k] + np.clip(shift, -0.5, 0.5) * (freqs[1] - freqs[0]))


def pick_peaks(
    spec: Spectrum,
    band_hz: tuple[float, float],
    count: int,
    prominence_db: float,
    candidates: Sequence[tuple[str, float]] = (),
    tolerance_hz: float = 0.3,
) -> list[Peak]:
    """The ``count`` largest prominent peaks of ``spec`` in ``band_hz``, labelled."""
    f, p = spec.freqs_hz, spec.psd
    if spec.n_segments == 0 or not np.isfinite(p).all():
        return []
    logp = 10 * np.log10(np.maximum(p, np.max(p) * 1e-30 + 1e-300))
    band = np.flatnonzero((f >= band_hz[0]) & (f <= band_hz[1]))
    if band.size < 3:
        return []
    dist = max(1, int(round(spec.resolution_hz / (f[1] - f[0]))))
    idx, _ = signal.find_peaks(logp[band], prominence=prominence_db, distance=dist)
    ks = band[idx]
    freqs = [_refine(f, logp, int(k)) for k in ks]
    amps = [band_amplitude(f, p, float(f[k]), spec.resolution_hz) for k in ks]
    order = [i for i in np.argsort(amps)[::-1] if amps[i] >= MIN_RELATIVE_AMPLITUDE * max(amps)]
    order = order[:count]
    tol = max(tolerance_hz, 2 * spec.resolution_hz)
    return [
        Peak(r, freqs[i], amps[i], label_frequency(freqs[i], candidates, tol))
        for r, i in enumerate(order, start=1)
    ]


def label_frequency(
    f_hz: float, candidates: Sequence[tuple[str, float]], tol_hz: float
) -> str | None:
    """Label of the candidate nearest to ``f_hz`` within ``tol_hz``; None if there is none."""
    best, dist = None, tol_hz
    for label, fc in candidates:
        d = abs(f_hz - fc)
        if d <= dist:
            best, dist = label, d
    return best


def suspension_frequency_hz(eq: EquipmentConfig, direction: str | None) -> float | None:
    """An equipment's mount frequency ``sqrt(k / m) / (2 pi)`` in ``direction``, Hz."""
    if direction == "vertical":
        return eq.nominal_frequency_hz
    if direction == "lateral":
        return math.sqrt(eq.lateral_stiffness_n_per_m / eq.mass_kg) / (2 * math.pi)
    return None


def label_candidates(ch: Channel, cfg: Config, hunting_hz: float | None) -> list[tuple[str, float]]:
    """Known frequencies a peak of ``ch`` may be labelled with (see the module docstring)."""
    out: list[tuple[str, float]] = []
    if hunting_hz is not None and math.isfinite(hunting_hz):
        out.append(("hunting", hunting_hz))
    if ch.role not in ("car_body", "equipment"):
        return out
    for eq in cfg.equipment:
        if ch.role == "equipment" and ch.equipment != eq.name:
            continue
        fs = suspension_frequency_hz(eq, ch.direction)
        if fs is not None:
            out.append(("suspension", fs))
    if cfg.vehicle is not None:
        out += [
            ("carbody_mode", m.frequency_hz)
            for m in cfg.vehicle.modes
            if m.direction == ch.direction
        ]
    return out
