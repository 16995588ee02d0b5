"""Car body - equipment coupling: transmissibility, amplitude ratio, phase, coherence.

For an equipment ``E`` and a direction ``d``, the car-body channel is the
``car_body`` channel with ``at_equipment == E`` and direction ``d`` (the first
by name when there are several) and the equipment channel the ``equipment``
channel with ``equipment == E`` and direction ``d``. With ``x`` the car body
and ``y`` the equipment, Welch auto and cross spectra (Hann, 50 % overlap,
segments with a gap in either channel skipped; grid and resolution as in
:mod:`pipeline.analysis.spectra`) give, at a frequency ``f``:

* ``H1 = S_xy / S_xx`` (the transmissibility, car body to equipment), with
  scipy's ``csd`` convention ``S_xy = conj(X) * Y``;
* ``ratio = |H1|`` (equipment over car body; unbiased by noise on the equipment);
* ``phase_deg = angle(H1)`` in (-180, 180]: the phase of the equipment relative
  to the car body; negative when the equipment lags (``y(t) = x(t - tau)``
  gives ``-360 f tau``);
* ``coherence = |S_xy|^2 / (S_xx S_yy)``;
* ``cb_amplitude_ms2``, ``equipment_amplitude_ms2``: sine-equivalent amplitudes
  of each channel's PSD around ``f`` (:func:`pipeline.analysis.spectra.band_amplitude`).

Values are read at the grid bin nearest ``f``. Frequencies evaluated: the
hunting frequency (the event's, or for ``event`` 0 the run's) labelled
``hunting``, then each dominant peak of the car-body and equipment spectra
with its label (``suspension``, ``carbody_mode``, ``hunting``) or ``peak``;
frequencies closer than twice the resolution to one already listed are
dropped. With a single Welch segment the coherence is 1 by construction;
event spectra use ``[analysis] min_event_segments`` (3) segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.analysis.spectra import band_amplitude
from pipeline.dsp.welch import welch
from pipeline.types import Channel, Run


@dataclass(frozen=True)
class CrossSpectrum:
    """Welch auto and cross spectra of a car-body (x) and an equipment (y) channel."""

    freqs_hz: np.ndarray
    sxx: np.ndarray
    syy: np.ndarray
    sxy: np.ndarray
    n_segments: int
    resolution_hz: float


@dataclass(frozen=True)
class Coupling:
    """One row of ``coupling.parquet`` (see the module docstring for the definitions)."""

    equipment: str
    direction: str
    event: int
    label: str
    frequency_hz: float
    cb_amplitude_ms2: float
    equipment_amplitude_ms2: float
    ratio: float
    phase_deg: float
    coherence: float


def cross_spectrum(
    x: np.ndarray, y: np.ndarray, fs: float, bin_width_hz: float, min_segments: int = 1
) -> CrossSpectrum:
    """Welch ``S_xx``, ``S_yy``, ``S_xy = conj(X) Y`` (densities per Hz) of equal-length arrays."""
    est = welch(x, y, fs=fs, bin_width_hz=bin_width_hz, min_segments=min_segments)
    return CrossSpectrum(est.freqs_hz, est.sxx, est.syy, est.sxy, est.n_segments, est.resolution_hz)  # type: ignore[arg-type]


def wrap_phase_deg(phase_deg: float) -> float:
    """Phase in (-180, 180] degrees."""
    p = math.fmod(phase_deg, 360.0)
    if p <= -180.0:
        p += 360.0
    elif p > 180.0:
        p -= 360.0
    return p


def coupling_at(
    cs: CrossSpectrum, f_hz: float, equipment: str, direction: str, event: int, label: str
) -> Coupling:
    """Coupling values at the bin nearest ``f_hz``."""
    k = int(np.argmin(np.abs(cs.freqs_hz - f_hz)))
    sxx, syy, sxy = cs.sxx[k], cs.syy[k], cs.sxy[k]
    ok = cs.n_segments > 0 and sxx > 0 and syy > 0
    h1 = sxy / sxx if ok else complex(math.nan, math.nan)
    return Coupling(
        equipment=equipment,
        direction=direction,
        event=event,
        label=label,
        frequency_hz=float(cs.freqs_hz[k]),
        cb_amplitude_ms2=band_amplitude(cs.freqs_hz, cs.sxx, cs.freqs_hz[k], cs.resolution_hz),
        equipment_amplitude_ms2=band_amplitude(
            cs.freqs_hz, cs.syy, cs.freqs_hz[k], cs.resolution_hz
        ),
        ratio=float(abs(h1)),
        phase_deg=wrap_phase_deg(math.degrees(np.angle(h1))) if ok else math.nan,
        coherence=float(abs(sxy) ** 2 / (sxx * syy)) if ok else math.nan,
    )


@dataclass(frozen=True)
class EquipmentPair:
    """An equipment channel and the car-body channel measured at its mounts, same direction."""

    car_body: Channel
    equipment: Channel

    @property
    def equipment_name(self) -> str:
        """The equipment's name (``[[equipment]] name``)."""
        return self.equipment.equipment or self.equipment.name

    @property
    def direction(self) -> str:
        """The pair's direction (``lateral``, ``vertical`` or ``longitudinal``)."""
        return self.equipment.direction or ""


def equipment_pairs(run: Run) -> tuple[list[EquipmentPair], list[Channel]]:
    """The pairing rule of the whole project: each equipment channel with its car body.

    The car-body partner of an ``equipment`` channel is the ``car_body``
    channel with the same ``direction`` and ``at_equipment`` equal to the
    channel's ``equipment`` (the first by name when there are several). The
    coupling table, the fit and the report's figures all pair by this rule.

    Returns
    -------
    pairs : list of EquipmentPair
        In equipment-channel name order.
    unpaired : list of Channel
        Equipment channels without a partner.
    """
    pairs, unpaired = [], []
    for eq in run.select(role="equipment"):
        cbs = run.select(role="car_body", direction=eq.direction, at_equipment=eq.equipment)
        if cbs:
            pairs.append(EquipmentPair(cbs[0], eq))
        else:
            unpaired.append(eq)
    return pairs, unpaired


def coupling_pairs(run: Run) -> tuple[list[EquipmentPair], list[str]]:
    """The pairs the coupling table can use (same rate), and a problem for each other channel."""
    pairs, unpaired = equipment_pairs(run)
    problems = {
        eq.name: f"equipment channel {eq.name!r}: no car_body channel with at_equipment="
        f"{eq.equipment!r} and direction {eq.direction!r}; no coupling"
        for eq in unpaired
    }
    usable = []
    for pair in pairs:
        cb, eq = pair.car_body, pair.equipment
        if abs(cb.rate_hz - eq.rate_hz) > 1e-9 * cb.rate_hz:
            problems[eq.name] = (
                f"channels {cb.name!r} ({cb.rate_hz:g} Hz) and {eq.name!r} ({eq.rate_hz:g} Hz) "
                "have different rates; no coupling"
            )
        else:
            usable.append(pair)
    return usable, [problems[name] for name in sorted(problems)]


def aligned(cb: Channel, eq: Channel, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples of both channels on their common time span within ``[t0, t1]``."""
    a = cb.slice_time(max(t0, cb.t0_s, eq.t0_s), min(t1, cb.t_end_s, eq.t_end_s))
    b = eq.slice_time(a.t0_s, a.t_end_s)
    n = min(a.n_samples, b.n_samples)
    return a.samples[:n], b.samples[:n]


def frequency_list(
    hunting_hz: float | None, peaks: list[tuple[str, float]], min_sep_hz: float
) -> list[tuple[str, float]]:
    """``(label, frequency)`` to evaluate: hunting first, then peaks, near-duplicates dropped."""
    out: list[tuple[str, float]] = []
    if hunting_hz is not None and math.isfinite(hunting_hz):
        out.append(("hunting", hunting_hz))
    for label, f in peaks:
        if all(abs(f - g) >= min_sep_hz for _, g in out):
            out.append((label, f))
    return out
