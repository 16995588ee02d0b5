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
