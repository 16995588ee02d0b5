"""Vertical track irregularity as a stationary random process (for :mod:`model.simulate`).

The spectrum is the German high-speed track spectrum of low disturbance
(vertical profile), widely used for high-speed vehicle simulation:

    S(W) = A W_c^2 / ((W^2 + W_r^2)(W^2 + W_c^2)),
    A = 4.032e-7 m rad, W_c = 0.8246 rad/m, W_r = 0.0206 rad/m,

a one-sided PSD in m^2/(rad/m) of the spatial frequency ``W`` (rad/m). The
profile is synthesised on a regular grid by inverse FFT with random phases and
exact amplitudes ``sqrt(2 S dW)`` per bin between two wavelengths.
"""

from __future__ import annotations

import numpy as np

GERMAN_LOW_VERTICAL = {"a": 4.032e-7, "omega_c": 0.8246, "omega_r": 0.0206}
#: Wavelength band synthesised by default, m.
DEFAULT_WAVELENGTHS_M = (1.0, 120.0)


def german_vertical_psd(
    omega: np.ndarray, a: float = 4.032e-7, omega_c: float = 0.8246, omega_r: float = 0.0206
) -> np.ndarray:
    """One-sided PSD of the vertical profile, m^2/(rad/m), at spatial frequency ``omega`` (rad/m)."""
    w2 = np.asarray(omega, dtype=float) ** 2
    return a * omega_c**2 / ((w2 + omega_r**2) * (w2 + omega_c**2))


def irregularity_profile(
    length_m: float,
    ds_m: float,
    rng: np.random.Generator,
    wavelengths_m: tuple[float, float] = DEFAULT_WAVELENGTHS_M,
) -> np.ndarray:
    """A random vertical profile ``z(s)`` on the grid ``s = ds * arange(n)`` (m, down positive).

    Parameters
    ----------
    length_m : float
        Length of track to synthesise, m.
    ds_m : float
        Grid step, m (below half the shortest wavelength).
    rng : numpy.random.Generator
        Source of the random phases.
    wavelengths_m : (float, float)
        Shortest and longest wavelength kept, m.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` profile with ``n = ceil(length/ds) + 1``, zero mean.
    """
    lo, hi = wavelengths_m
    if not 0 < 2 * ds_m < lo < hi:
        raise ValueError(
            f"need 0 < 2*ds_m < shortest < longest wavelength, got {ds_m=}, {wavelengths_m=}"
        )
    n = int(np.ceil(length_m / ds_m)) + 1
    n_fft = int(2 ** np.ceil(np.log2(max(n, 2 * hi / ds_m))))
    k = np.arange(n_fft // 2 + 1)
    d_omega = 2 * np.pi / (n_fft * ds_m)
    omega = k * d_omega
    band = (omega >= 2 * np.pi / hi) & (omega <= 2 * np.pi / lo)
    amp = np.where(band, np.sqrt(2 * german_vertical_psd(omega) * d_omega), 0.0)
    spec = 0.5 * n_fft * amp * np.exp(2j * np.pi * rng.random(k.size))
    return np.fft.irfft(spec, n_fft)[:n]
