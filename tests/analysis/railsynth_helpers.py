"""Synthetic runs with known truth for the analysis tests (seeded, small)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.types import Channel, Run

FS = 500.0


@dataclass(frozen=True)
class Episode:
    t_start_s: float
    t_end_s: float
    frequency_hz: float
    amplitude_ms2: float
    ramp_s: float = 0.2


def envelope(t: np.ndarray, ep: Episode) -> np.ndarray:
    """Amplitude envelope: cosine ramps of ``ramp_s`` inside [t_start, t_end]."""
    up = np.clip((t - ep.t_start_s) / ep.ramp_s, 0, 1)
    down = np.clip((ep.t_end_s - t) / ep.ramp_s, 0, 1)
    return ep.amplitude_ms2 * 0.5 * (1 - np.cos(np.pi * np.minimum(up, down)))


def frame_signal(
    duration_s: float,
    episodes: list[Episode],
    rng: np.random.Generator,
    noise_ms2: float = 0.5,
    fs: float = FS,
) -> np.ndarray:
    """Bogie-frame lateral acceleration: hunting episodes (with a 3rd harmonic) in noise."""
    t = np.arange(int(round(duration_s * fs))) / fs
    x = noise_ms2 * rng.normal(size=t.size)
    for ep in episodes:
        env = envelope(t, ep)
        ph = 2 * np.pi * ep.frequency_hz * (t - ep.t_start_s)
        x += env * (np.sin(ph) + 0.15 * np.sin(3 * ph))
    return x


def impact(x: np.ndarray, t_s: float, peak_ms2: float, width_s: float = 0.005, fs: float = FS):
    """Add a half-sine shock (a rail joint) of ``peak_ms2`` at ``t_s``."""
    n = max(2, int(round(width_s * fs)))
    i = int(round(t_s * fs))
    y = x.copy()
    y[i : i + n] += peak_ms2 * np.sin(np.pi * np.arange(n) / n)
    return y


def track_channels(duration_s: float, speed_kmh: float, start_km: float, rate: float = 10.0):
    t = np.arange(int(round(duration_s * rate))) / rate
    v = np.full(t.size, speed_kmh / 3.6)
    return (
        Channel("speed", "speed", v, rate),
        Channel("pos", "position", start_km * 1000 + v * t, rate),
    )


def base_excited_response(
    base: np.ndarray, fn_hz: float, zeta: float, fs: float = FS
) -> np.ndarray:
    """Absolute acceleration of a 1-DOF mass on a spring-damper over a moving base.

    Transmissibility ``T(s) = (2 zeta wn s + wn^2) / (s^2 + 2 zeta wn s + wn^2)``
    applied to the base acceleration (linear, so acceleration in gives acceleration out).
    """
    wn = 2 * np.pi * fn_hz
    b, a = [2 * zeta * wn, wn**2], [1, 2 * zeta * wn, wn**2]
    sysd = signal.cont2discrete((b, a), 1 / fs, method="bilinear")
    num = np.squeeze(sysd[0])
    return signal.lfilter(num, sysd[1], base)


def transmissibility(f_hz: float, fn_hz: float, zeta: float) -> complex:
    s = 2j * np.pi * f_hz
    wn = 2 * np.pi * fn_hz
    return (2 * zeta * wn * s + wn**2) / (s**2 + 2 * zeta * wn * s + wn**2)


def make_run(channels: list[Channel], name: str = "synthetic") -> Run:
    return Run(name=name, source="<synthetic>", channels={c.name: c for c in channels})
