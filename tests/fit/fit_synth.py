"""Synthetic records with known truth for the identification tests (seeded, small).

Responses are synthesised in the frequency domain (the FFT of the whole record
times the known complex response, back-transformed): exact for the periodic
record at every DFT frequency, so the tests measure the estimator and not a
discretisation error.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from model.identify import base_transmissibility, frame_input_model, frame_responses
from model.params import EquipmentParams, ModeParams, VehicleParams
from model.seed import example_converter, example_vehicle

FS = 100.0


def broadband(n: int, rng: np.random.Generator, fs: float = FS, band=(0.3, 30.0)) -> np.ndarray:
    """Band-limited Gaussian noise (2nd-order Butterworth band-pass of white noise), unit-ish rms."""
    sos = signal.butter(2, band, btype="bandpass", fs=fs, output="sos")
    x = signal.sosfilt(sos, rng.normal(size=n))
    return x / np.std(x)


def apply_response(x: np.ndarray, h_of_f, fs: float = FS) -> np.ndarray:
    """``x`` filtered by the complex response ``h_of_f(freqs_hz)`` (circular, exact)."""
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    return np.fft.irfft(np.fft.rfft(x) * h_of_f(f), n=x.size)


def equipment_record(
    seed: int,
    fn_hz: float,
    zeta: float,
    duration_s: float,
    noise: float = 0.3,
    input_noise: float = 0.01,
    fs: float = FS,
) -> tuple[np.ndarray, np.ndarray]:
    """``(car body, equipment)`` accelerations: base-excited 1-DOF on broadband base motion.

    Output noise is ``noise`` x the base rms, white; the car-body sensor has
    ``input_noise`` x its rms.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * fs))
    base = broadband(n, rng, fs)
    eq = apply_response(base, lambda f: base_transmissibility(f, fn_hz, zeta), fs)
    return base + input_noise * rng.normal(size=n), eq + noise * rng.normal(size=n)


def vehicle_with_mode(mode_hz: float = 8.5, mode_zeta: float = 0.03) -> VehicleParams:
    """The contract's example vehicle with a lateral diamond mode."""
    return example_vehicle(modes=(ModeParams("diamond", "lateral", 1, mode_hz, mode_zeta),))


def converter(f_hz: float = 6.8, zeta: float = 0.1) -> EquipmentParams:
    """The seed's converter: 3155 kg at 12 m on 14 mounts, tuned to ``f_hz``."""
    return example_converter(f_hz, damping_ratio=zeta)


def mode_record(
    seed: int,
    vehicle: VehicleParams,
    equipment: list[EquipmentParams],
    duration_s: float,
    outputs: list[str],
    noise: float = 0.2,
    fs: float = FS,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``([bogie1, bogie2], outputs)``: two independent broadband frame inputs through the model."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * fs))
    frames = [broadband(n, rng, fs), broadband(n, rng, fs)]
    model = frame_input_model(vehicle, equipment, "lateral")
    f = np.fft.rfftfreq(n, 1.0 / fs)
    h = frame_responses(model, f, ["bogie1.y", "bogie2.y"], outputs)
    spec = [np.fft.rfft(x) for x in frames]
    outs = []
    for j in range(len(outputs)):
        y = np.fft.irfft(h[:, j, 0] * spec[0] + h[:, j, 1] * spec[1], n=n)
        outs.append(y + noise * np.std(y) * rng.normal(size=n))
    return frames, outs


def mount_record(h_of_f, seed: int = 3, duration_s: float = 300.0) -> tuple[np.ndarray, np.ndarray]:
    """``(car-body sensor, equipment)`` records: broadband base motion through ``h_of_f``.

    Sensor noise 0.01 on the base and 0.2 on the equipment (the base has unit rms).
    """
    rng = np.random.default_rng(seed)
    n = int(duration_s * FS)
    base = broadband(n, rng)
    eq = apply_response(base, h_of_f)
    return base + 0.01 * rng.normal(size=n), eq + 0.2 * rng.normal(size=n)


def near_node_lines():
    """A 1.8 t box 0.35 m from the diamond mode's node, its sensor 1.2 m away across the node.

    Returns ``(vehicle, eq, model, inputs, s_in, sensor_m, shifted)``: the
    lateral frame-input model, the frames' cross-spectral matrix function
    (partly coherent bogies, a delayed common part) and the mount lines'
    ratios as functions of the node shift
    (:func:`model.identify.suspension.shifted_line_ratios`).
    """
    from model.identify.suspension import shifted_line_ratios

    vehicle = vehicle_with_mode(8.0, 0.03)
    node = 0.2242 * vehicle.carbody_length_m  # the free-free beam's first node, 0.2242 L
    eq = example_converter(6.5, mass_kg=1800.0, position_m=node + 0.35, length_m=2.4)
    model = frame_input_model(vehicle, [eq], "lateral")
    inputs = ["bogie1.y", "bogie2.y"]

    def s_in(f: np.ndarray) -> np.ndarray:
        s = np.empty((f.size, 2, 2), complex)
        s[:, 0, 0] = s[:, 1, 1] = 1.0
        s[:, 0, 1] = 0.6 * np.exp(-2j * np.pi * f * 0.08)
        s[:, 1, 0] = np.conj(s[:, 0, 1])
        return s

    sensor = node - 0.85
    shifted = shifted_line_ratios(model, vehicle, eq, "lateral", inputs, sensor, s_in)
    return vehicle, eq, model, inputs, s_in, sensor, shifted
