"""The seed paper's numerical examples as data (Figures 6 and 7, the DVA and field examples).

The seed gives only some of the parameters of its examples; the rest are the
contract's example vehicle (25.5 m car body, 19 m bogie centres, 2.7 m wheelbase),
stated in each function. Plotting lives in the command layer.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import spectral
from .dva import optimum_suspension
from .frf import frf
from .lateral import lateral_model
from .params import EquipmentParams, ModeParams, VehicleParams
from .vertical import vertical_model

#: Bogie-frame lateral acceleration amplitude of Figure 6's hunting, m/s^2 (the seed does
#: not give it; 1 m/s^2 puts the 11 Hz case near the seed's 0.23 m/s^2).
FIG6_HUNTING_ACCEL_MS2 = 1.0


#: Mass of the contract's example converter (the seed's field-test converter), kg.
EXAMPLE_CONVERTER_MASS_KG = 3155.0
#: Its mount count.
EXAMPLE_CONVERTER_MOUNT_COUNT = 14
#: Vertical (and lateral) stiffness of one of its mounts, N/mm.
EXAMPLE_CONVERTER_MOUNT_STIFFNESS_N_PER_MM = 412.0


def example_vehicle(
    carbody_mass_kg: float = 30000.0,
    modes: tuple[ModeParams, ...] = (),
    **overrides: float,
) -> VehicleParams:
    """The contract's example vehicle: 25.5 m car body, 19 m bogie centres, 2.7 m wheelbase.

    Parameters
    ----------
    carbody_mass_kg : float
        Car-body mass without the equipment, kg (the contract's 30 t; the seed's
        examples use 28.8 t, see :func:`seed_vehicle`).
    modes : tuple of ModeParams
        Flexible car-body modes; none by default (a rigid car body).
    **overrides : float
        Any other :class:`~model.params.VehicleParams` field, replacing the
        example's value (e.g. ``secondary_lateral_damping_ns_per_m``).

    Returns
    -------
    VehicleParams
        Car body 25.5 m long with bogie centres 19.0 m apart and a 2.7 m
        wheelbase; bogie 2600 kg and 1800 kg m^2 in pitch; wheelset 1900 kg;
        primary suspension 2.4e6 N/m and 3.0e4 N s/m per wheelset; secondary
        suspension per bogie 0.7e6 N/m and 4.0e4 N s/m vertically, 0.36e6 N/m
        and 4.0e4 N s/m laterally. Car-body inertias and wheel radius are the
        model's defaults unless overridden.
    """
    params: dict = dict(
        carbody_length_m=25.5,
        bogie_centre_distance_m=19.0,
        wheelbase_m=2.7,
        bogie_mass_kg=2600.0,
        bogie_pitch_inertia_kg_m2=1800.0,
        wheelset_mass_kg=1900.0,
        primary_vertical_stiffness_n_per_m=2.4e6,
        primary_vertical_damping_ns_per_m=3.0e4,
        secondary_vertical_stiffness_n_per_m=0.7e6,
        secondary_vertical_damping_ns_per_m=4.0e4,
        secondary_lateral_stiffness_n_per_m=0.36e6,
        secondary_lateral_damping_ns_per_m=4.0e4,
    )
    params.update(overrides)
    return VehicleParams(carbody_mass_kg=carbody_mass_kg, modes=tuple(modes), **params)


def example_converter(
    frequency_hz: float | None = None,
    *,
    name: str = "converter",
    mass_kg: float = EXAMPLE_CONVERTER_MASS_KG,
    position_m: float = 12.0,
    length_m: float = 3.0,
    mount_count: int = EXAMPLE_CONVERTER_MOUNT_COUNT,
    mount_stiffness_n_per_mm: float = EXAMPLE_CONVERTER_MOUNT_STIFFNESS_N_PER_MM,
    damping_ratio: float = 0.1,
    **overrides,
) -> EquipmentParams:
    """The contract's example converter (the seed's field test): 3155 kg on 14 mounts of 412 N/mm.

    Parameters
    ----------
    frequency_hz : float or None
        Retune the mounts (both directions) to this suspension frequency, Hz;
        ``None`` keeps the mounts' own ``sqrt(n k / m) / (2 pi)`` (6.8 Hz).
    name : str
        Equipment name.
    mass_kg : float
        Mass, kg.
    position_m : float
        Centre of gravity from the car body's front end, m.
    length_m : float
        Distance between the front and back mount lines, m.
    mount_count : int
        Number of mounts.
    mount_stiffness_n_per_mm : float
        Stiffness of one mount, vertical and lateral, N/mm; the total is
        ``mount_count * mount_stiffness_n_per_mm * 1e3`` N/m.
    damping_ratio : float
        Mount damping ratio.
    **overrides
        Any other :class:`~model.params.EquipmentParams` field (e.g.
        ``excitation``, ``rigid``, ``inner``). The excitation defaults to
        ``"none"``; the contract's config gives the converter
        ``excitation = "electromagnetic"``.

    Returns
    -------
    EquipmentParams
    """
    k = mount_count * mount_stiffness_n_per_mm * 1e3
    eq = EquipmentParams(name, mass_kg, position_m, length_m, k, k, damping_ratio, **overrides)
    return eq.with_frequency(frequency_hz) if frequency_hz is not None else eq


def seed_vehicle(
    carbody_mass_kg: float = 28800.0, modes: tuple[ModeParams, ...] = ()
) -> VehicleParams:
    """The example vehicle with the seed's 28.8 t car body (other values: the contract's example)."""
    return example_vehicle(carbody_mass_kg, modes)


def field_converter_frequency_hz(
    mounts: int = EXAMPLE_CONVERTER_MOUNT_COUNT,
    stiffness_n_per_mm: float = EXAMPLE_CONVERTER_MOUNT_STIFFNESS_N_PER_MM,
    mass_kg: float = EXAMPLE_CONVERTER_MASS_KG,
) -> float:
    """The field-test converter's suspension frequency ``sqrt(n k / m) / (2 pi)`` (6.8 Hz)."""
    return math.sqrt(mounts * stiffness_n_per_mm * 1e3 / mass_kg) / (2 * math.pi)


def damped_dva_example() -> tuple[float, float, float]:
    """``(frequency_hz, damping_ratio, mu_eff)``: 12 Hz mode, 4 t at the centre of 28.8 t (~9.95 Hz)."""
    return optimum_suspension(12.0, 4000.0, 28800.0, 25.5 / 2, 25.5, order=1)


def figure6_vehicle(secondary_damping_ratio: float = 0.2) -> VehicleParams:
    """Figure 6's vehicle: 28.8 t, lateral diamond mode 8.5 Hz (2 %), 20 % secondary damping.

    The secondary lateral damping per bogie gives ``secondary_damping_ratio`` on
    the car body's lateral bounce with the 2.6 t equipment: ``c = zeta sqrt(2 k M)``.
    """
    v = seed_vehicle(modes=(ModeParams("diamond", "lateral", 1, 8.5, 0.02),))
    total = v.carbody_mass_kg + 2600.0
    c = secondary_damping_ratio * math.sqrt(2 * v.secondary_lateral_stiffness_n_per_m * total)
    return replace(v, secondary_lateral_damping_ns_per_m=c)


def figure6_equipment(frequency_hz: float) -> EquipmentParams:
    """Figure 6's equipment: 2.6 t at the car-body centre, 1 % damping, tuned to ``frequency_hz``."""
    eq = EquipmentParams("equipment", 2600.0, 25.5 / 2, 2.0, 1.0, 1.0, damping_ratio=0.01)
    return eq.with_frequency(frequency_hz)


def figure6_response(
    freqs_hz: np.ndarray, tuning_hz: float, hunting_accel_ms2: float = FIG6_HUNTING_ACCEL_MS2
) -> np.ndarray:
    """Car-body centre lateral acceleration amplitude (m/s^2) under in-phase bogie hunting.

    Both bogie frames move laterally in phase with acceleration amplitude
    ``hunting_accel_ms2`` at each frequency of ``freqs_hz``; the result is the
    steady-state amplitude at the car-body centre for the equipment tuned to
    ``tuning_hz``. At 7 Hz this is Figure 6's comparison.
    """
    f = np.asarray(freqs_hz, dtype=float)
    model = lateral_model(figure6_vehicle(), [figure6_equipment(tuning_hz)])
    h = frf(
        model, f, {"bogie1.y": 1.0, "bogie2.y": 1.0}, ["carbody_centre"], quantity="acceleration"
    )[:, 0]
    return np.abs(h) * hunting_accel_ms2 / np.abs(2 * np.pi * f) ** 2


def figure7_vehicle() -> VehicleParams:
    """Figure 7's vehicle: 28.8 t with a 10 Hz first vertical bending mode, 2 % damping.

    With the 4 t equipment rigidly at the centre the mode drops to
    ``10 / sqrt(1 + mu Y^2) ~ 9.1 Hz``, the seed's "around 9 Hz".
    """
    return seed_vehicle(modes=(ModeParams("bending", "vertical", 1, 10.0, 0.02),))


def figure7_equipment(frequency_hz: float | None, damping_ratio: float = 0.1) -> EquipmentParams:
    """Figure 7's 4 t equipment at the centre: rigid (``None``) or elastic at ``frequency_hz``."""
    eq = EquipmentParams("equipment", 4000.0, 25.5 / 2, 2.0, 1.0, 1.0, damping_ratio=damping_ratio)
    if frequency_hz is None:
        return replace(eq, rigid=True)
    return eq.with_frequency(frequency_hz)


def figure7_response(
    freqs_hz: np.ndarray, frequency_hz: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """``(|car body centre|, |equipment|)`` displacement magnification, in-phase wheelsets (m/m)."""
    model = vertical_model(figure7_vehicle(), [figure7_equipment(frequency_hz)])
    exc = {f"track{j}.z": 1.0 for j in range(1, 5)}
    h = frf(model, freqs_hz, exc, ["carbody_centre", "equipment_equipment"])
    return np.abs(h[:, 0]), np.abs(h[:, 1])


def figure6_spectrum(
    tuning_hz: float,
    hunting_hz: float = 7.0,
    hunting_accel_ms2: float = FIG6_HUNTING_ACCEL_MS2,
    duration_s: float = 40.0,
    fs_hz: float = 200.0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Figure 6 as the seed shows it: the amplitude spectrum of the car-body acceleration.

    Both bogie frames hunt in phase at ``hunting_hz`` (lateral acceleration
    amplitude ``hunting_accel_ms2``) on top of weak broadband frame motion
    (0.02 m/s^2 rms, 0.5-20 Hz); the lateral model is simulated for
    ``duration_s`` and the car-body centre's acceleration analysed with a Hann
    window (amplitude-corrected, so a sine of amplitude A reads A).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Frequencies (Hz) and amplitudes (m/s^2).
    """
    from .excitation import HuntingSpec, broadband_motion, hunting_motion
    from .timeresp import Inputs, linear_response

    model = lateral_model(figure6_vehicle(), [figure6_equipment(tuning_hz)])
    t = np.arange(round(duration_s * fs_hz)) / fs_hz
    hunt = hunting_motion(
        t, HuntingSpec(0.0, duration_s + 10.0, hunting_hz, hunting_accel_ms2, ramp_s=0.0), 0.0
    )
    noise = broadband_motion(t.size, fs_hz, 0.02, (0.5, 20.0), np.random.default_rng(seed))
    m = hunt + noise
    u = np.stack([m.d, m.d], axis=1)
    inputs = Inputs(
        u,
        np.stack([m.v, m.v], axis=1),
        np.stack([m.a, m.a], axis=1),
        np.zeros((t.size, len(model.forces))),
    )
    _, acc = linear_response(model, 1 / fs_hz, inputs, ["carbody_centre"])
    x = acc[t.size // 4 :, 0]  # skip the start transient
    # one Hann segment over the whole record; sqrt(2 PSD ENBW) reads a sine's amplitude
    est = spectral.welch(x, fs=fs_hz, bin_width_hz=fs_hz / x.size)
    enbw = spectral.enbw_hz(spectral.window(x.size), fs_hz)
    return est.freqs_hz, np.sqrt(2.0 * est.sxx * enbw)
