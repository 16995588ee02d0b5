"""Simulated runs with known parameters for the ``tune`` tests (seeded; lateral only, no noise).

The truth is the simulator itself (:func:`model.simulate.simulate_run`): the
same seed gives the same bogie-frame motion for every mount, so a sweep of
the mount with the simulator measures the car body's weighted floor rms of
each mount from its time series (Wd weighting, ``pipeline.analysis.weighting.weight``),
independently of the frequency-domain predictor under test.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from model.excitation import HuntingSpec
from model.identify import csd_matrix
from model.params import EquipmentParams, ModeParams, VehicleParams
from model.seed import example_vehicle
from model.simulate import SensorSpec, SimulationSettings, simulate_run
from pipeline.analysis.weighting import weight
from pipeline.tune.cases import Case, Scenario

FS = 2000.0
DURATION_S = 60.0
#: floor sensor positions, m from the front end (centre and over each bogie's inner side)
FLOOR_M = (12.75, 4.0, 21.5)
SEED = 3
#: the frame's broadband lateral motion, Hz (above the car body's rigid-body modes)
FRAME_BAND_HZ = (4.0, 20.0)


def vehicle() -> VehicleParams:
    """28.8 t, 25.5 m car body with a lateral diamond mode at 8.5 Hz, 3 %."""
    return example_vehicle(28800.0, modes=(ModeParams("diamond", "lateral", 1, 8.5, 0.03),))


def sensors() -> list[SensorSpec]:
    """Both bogie frames and the floor points, lateral."""
    out = [SensorSpec(f"bf{b}", "bogie_frame", "lateral", bogie=b) for b in (1, 2)]
    return out + [
        SensorSpec(f"cb{i}", "car_body", "lateral", position_m=x) for i, x in enumerate(FLOOR_M)
    ]


def simulate(
    eq: EquipmentParams, f_hz: float, zeta: float, hunting: tuple[HuntingSpec, ...]
) -> dict[str, np.ndarray]:
    """Channels (m/s^2) of the run with ``eq``'s lateral mount at ``f_hz`` and ``zeta``."""
    e = replace(eq.with_frequency(f_hz, "lateral"), damping_ratio=zeta)
    settings = SimulationSettings(
        duration_s=DURATION_S,
        noise_ms2=0.0,
        seed=SEED,
        hunting=hunting,
        frame_band_hz=FRAME_BAND_HZ,
    )
    run = simulate_run(vehicle(), [e], sensors(), settings)
    return {c.name: c.samples for c in run.channels}


def simulated_rms(channels: dict[str, np.ndarray]) -> float:
    """Weighted (Wd) floor rms over the floor channels, m/s^2 (first second left out)."""
    ms = [
        np.mean(weight(channels[f"cb{i}"], FS, "Wd")[int(FS) :] ** 2) for i in range(len(FLOOR_M))
    ]
    return float(np.sqrt(np.mean(ms)))


def truth_case(
    eq: EquipmentParams, channels: dict[str, np.ndarray], hunting_hz: float | None
) -> Case:
    """The tuning case of the known model, the frame CSD estimated from the simulated frames.

    Scenarios: the truth, then the corners of a +-1 % frequency, +-0.5 % damping
    interval of the diamond mode.
    """
    v = vehicle()
    freqs, s, _ = csd_matrix([channels["bf1"], channels["bf2"]], FS, 0.1, (0.5, 30.0))
    scen = [Scenario("identified", v, (eq,))]
    for fm in (8.5 * 0.99, 8.5 * 1.01):
        for zm in (0.025, 0.035):
            mode = ModeParams("diamond", "lateral", 1, fm, zm)
            scen.append(Scenario(f"{fm:.3f} Hz {zm}", replace(v, modes=(mode,)), (eq,)))
    return Case(
        run="sim",
        freqs_hz=freqs,
        csd=s,
        inputs=["bogie1.y", "bogie2.y"],
        floor=[{"channel": f"cb{i}", "position_m": x} for i, x in enumerate(FLOOR_M)],
        duration_s=DURATION_S,
        scenarios=scen,
        current=(eq.nominal_frequency_hz("lateral"), eq.damping_ratio),
        current_ci=((None, None), (None, None)),
        hunting_hz=hunting_hz,
        assumed=[],
    )


def parabola_minimum(x: np.ndarray, y: np.ndarray) -> float:
    """The vertex of the parabola through the sweep's lowest point and its two neighbours."""
    i = int(np.argmin(y))
    assert 0 < i < len(y) - 1, f"the simulated minimum is at the sweep's edge: {x[i]:.3f} Hz"
    a, b, _ = np.polyfit(x[i - 1 : i + 2], y[i - 1 : i + 2], 2)
    return float(-b / (2 * a))


#: a lateral-only campaign config of :func:`vehicle` with one equipment ``box`` and the
#: floor sensors at :data:`FLOOR_M` (format: equipment, simulate and channel tables)
CONFIG = """\
[vehicle]
carbody_mass_kg = 28800.0
carbody_length_m = 25.5
bogie_centre_distance_m = 19.0
wheelbase_m = 2.7
bogie_mass_kg = 2600.0
bogie_pitch_inertia_kg_m2 = 1800.0
wheelset_mass_kg = 1900.0
primary_vertical_stiffness_n_per_m = 2.4e6
primary_vertical_damping_ns_per_m = 3.0e4
secondary_vertical_stiffness_n_per_m = 0.7e6
secondary_vertical_damping_ns_per_m = 4.0e4
secondary_lateral_stiffness_n_per_m = 0.36e6
secondary_lateral_damping_ns_per_m = 4.0e4

[[vehicle.modes]]
name = "diamond"
direction = "lateral"
order = 1
frequency_hz = 8.5
damping_ratio = 0.03

[[equipment]]
name = "box"
mass_kg = {mass_kg}
position_m = {position_m}
length_m = {length_m}
mount_count = {mount_count}
mount_stiffness_n_per_mm = {stiffness_n_per_mm:.6g}
mount_damping_ratio = {damping_ratio}

[simulate]
noise_ms2 = 0.005
frame_band_hz = [{band_lo}, {band_hi}]
{hunting}
[[channels]]
name = "bf1_lat"
source = "/bf1:y"
role = "bogie_frame"
direction = "lateral"
unit = "m/s^2"
bogie = 1

[[channels]]
name = "bf2_lat"
source = "/bf2:y"
role = "bogie_frame"
direction = "lateral"
unit = "m/s^2"
bogie = 2
{floor}
[[channels]]
name = "eq_box_lat"
source = "/eq/box:y"
role = "equipment"
direction = "lateral"
unit = "m/s^2"
equipment = "box"
"""

#: a floor channel of :data:`CONFIG` (the one at the equipment names it)
FLOOR_CHANNEL = """
[[channels]]
name = "cb{i}_lat"
source = "/cb/{i}:y"
role = "car_body"
direction = "lateral"
unit = "m/s^2"
position_m = {x}
{at}"""

#: the hunting episode of :data:`CONFIG` (whole run, both bogies) and a peak count that sees it
HUNTING = """
[[simulate.hunting]]
t_start_s = {t0}
t_end_s = {t1}
frequency_hz = {f}
amplitude_ms2 = {a}
ramp_s = {ramp}

[analysis.hunting]
peak_threshold_ms2 = {threshold}
"""


def config_text(
    eq: EquipmentParams, hunting: tuple[HuntingSpec, ...] = (), mount_count: int = 8
) -> str:
    """:data:`CONFIG` with ``eq`` (mass, position, length, lateral mount) and ``hunting``.

    The floor channel at ``eq``'s position (one of :data:`FLOOR_M`) is its
    ``at_equipment`` channel; with hunting, the peak count's threshold is half
    the episode's amplitude so the analysis finds it.
    """
    floor = "".join(
        FLOOR_CHANNEL.format(i=i, x=x, at='at_equipment = "box"\n' if x == eq.position_m else "")
        for i, x in enumerate(FLOOR_M)
    )
    hunt = "".join(
        HUNTING.format(
            t0=h.t_start_s,
            t1=h.t_end_s,
            f=h.frequency_hz,
            a=h.amplitude_ms2,
            ramp=h.ramp_s,
            threshold=h.amplitude_ms2 / 2,
        )
        for h in hunting
    )
    return CONFIG.format(
        mass_kg=eq.mass_kg,
        position_m=eq.position_m,
        length_m=eq.length_m,
        mount_count=mount_count,
        stiffness_n_per_mm=eq.lateral_stiffness_n_per_m / mount_count / 1000.0,
        damping_ratio=eq.damping_ratio,
        band_lo=FRAME_BAND_HZ[0],
        band_hi=FRAME_BAND_HZ[1],
        hunting=hunt,
        floor=floor,
    )
