"""Excitation histories for the run simulator: bogie hunting, broadband frame motion, forces.

All functions return displacement, velocity and acceleration together so the
three are consistent (the models need ``u`` and ``u'``; the bogie-frame sensors
read ``u''``). Times in s, displacements in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HuntingSpec:
    """A hunting episode: ramped sinusoidal lateral frame motion.

    The frame's lateral *acceleration* amplitude on the plateau is
    ``amplitude_ms2``; it ramps up over ``ramp_s`` from ``t_start_s`` and down over
    ``ramp_s`` to ``t_end_s`` (raised-cosine ramps). ``bogie`` None: both bogies.
    """

    t_start_s: float
    t_end_s: float
    frequency_hz: float
    amplitude_ms2: float
    bogie: int | None = None
    ramp_s: float = 1.0


@dataclass(frozen=True)
class Motion:
    """Displacement (m), velocity (m/s) and acceleration (m/s^2) on a time grid."""

    d: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def __add__(self, other: Motion) -> Motion:
        return Motion(self.d + other.d, self.v + other.v, self.a + other.a)

    @staticmethod
    def zeros(n: int) -> Motion:
        """A motion of ``n`` zero samples."""
        return Motion(np.zeros(n), np.zeros(n), np.zeros(n))


def envelope(
    t: np.ndarray, t0: float, t1: float, ramp: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raised-cosine plateau envelope ``e`` (0 to 1 and back) and its two time derivatives."""
    ramp = min(ramp, 0.5 * (t1 - t0))
    e, de, dde = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    e[(t >= t0 + ramp) & (t <= t1 - ramp)] = 1.0
    if ramp <= 0:
        e[(t >= t0) & (t <= t1)] = 1.0
        return e, de, dde
    w = np.pi / ramp
    for start, sign in ((t0, 1.0), (t1 - ramp, -1.0)):
        m = (t >= start) & (t < start + ramp)
        ph = w * (t[m] - start)
        e[m] = 0.5 * (1 - sign * np.cos(ph))
        de[m] = 0.5 * w * np.sin(ph) * sign
        dde[m] = 0.5 * w**2 * np.cos(ph) * sign
    return e, de, dde


def hunting_motion(t: np.ndarray, spec: HuntingSpec, phase_rad: float) -> Motion:
    """Lateral frame motion of one episode: ``d = -(A/w^2) e(t) sin(w t + phase)``.

    On the plateau the acceleration is ``A sin(w t + phase)`` exactly; velocity and
    acceleration include the envelope's derivatives.
    """
    w = 2 * np.pi * spec.frequency_hz
    e, de, dde = envelope(t, spec.t_start_s, spec.t_end_s, spec.ramp_s)
    s, c = np.sin(w * t + phase_rad), np.cos(w * t + phase_rad)
    k = -spec.amplitude_ms2 / w**2
    return Motion(
        k * e * s, k * (de * s + w * e * c), k * (dde * s + 2 * w * de * c - w**2 * e * s)
    )


def broadband_motion(
    n: int, fs: float, rms_ms2: float, band_hz: tuple[float, float], rng: np.random.Generator
) -> Motion:
    """Gaussian random motion whose acceleration is flat in ``band_hz`` with rms ``rms_ms2``.

    Synthesised in the frequency domain (random phases, exact band), so the
    displacement and velocity are the exact integrals of the acceleration.
    """
    f = np.fft.rfftfreq(n, 1 / fs)
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    spec = np.where(band, rng.normal(size=f.size) + 1j * rng.normal(size=f.size), 0.0)
    a = np.fft.irfft(spec, n)
    scale = rms_ms2 / max(np.std(a), 1e-300)
    spec = spec * scale
    jw = 2j * np.pi * np.where(band, f, 1.0)
    return Motion(np.fft.irfft(spec / jw**2, n), np.fft.irfft(spec / jw, n), np.fft.irfft(spec, n))


def harmonic_force(
    t: np.ndarray,
    amplitude_n: float,
    freqs_hz: tuple[float, ...],
    rel_amplitudes: tuple[float, ...],
    phases: np.ndarray,
) -> np.ndarray:
    """Sum of sines ``F sum_i a_i sin(2 pi f_i t + phi_i)``, N."""
    out = np.zeros_like(t)
    for f, a, ph in zip(freqs_hz, rel_amplitudes, phases, strict=True):
        out += amplitude_n * a * np.sin(2 * np.pi * f * t + ph)
    return out
