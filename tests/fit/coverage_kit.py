"""Seeded hard runs from the project's simulator for the interval coverage test.

Each seed draws one scenario (independently of the code under test):
sensor noise 0.03-0.09 m/s^2 and frame excitation 0.25-0.5 m/s^2 (SNR),
length 50-80 s, a hunting profile (none, one event, two events and a near
miss, or a *speed ramp*: hunting at frequencies stepping up 7.2 -> 8.0 Hz as
the speed would rise, the simulator's speed being constant), the diamond mode
at 8.0-9.0 Hz (close to or away from the hunting), and the converter at the
car body's centre or near the diamond mode's node (free-free first bending:
nodes at 0.224 L from each end).

The test seeds are 1..N; the method was developed on seeds 1000-1015.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import msgspec
import numpy as np

from model.excitation import HuntingSpec
from model.simulate import simulate_run
from pipeline.commands.simulate import sensor_specs, simulation_settings
from pipeline.config import Config, load_config
from pipeline.dsp.decimate import decimate
from pipeline.params import model_params
from pipeline.types import Channel, Run

CONFIG = Path(__file__).resolve().parents[2] / "data" / "sample" / "campaign.toml"
#: Analysis rate of the simulated channels, Hz (the fits use 0.5-15 Hz).
RATE = 200.0
#: The sample car body's length, m, and the diamond mode's node nearest the converter's side.
NODE_M = 0.224 * 25.5


@dataclass(frozen=True)
class Case:
    """One simulated run and its truth."""

    seed: int
    scenario: dict
    run: Run
    truth: dict


def scenario(seed: int) -> dict:
    """The scenario of ``seed`` (a dict of plain values, drawn from its own generator)."""
    rng = np.random.default_rng([seed, 16])
    dur = float(rng.choice([50.0, 65.0, 80.0]))
    profile = ["none", "one", "two_and_miss", "ramp"][seed % 4]
    hunt_hz = float(rng.uniform(7.2, 7.9))
    return dict(
        duration_s=dur,
        noise_ms2=float(rng.uniform(0.03, 0.09)),
        frame_rms_ms2=float(rng.uniform(0.25, 0.5)),
        profile=profile,
        hunting_hz=hunt_hz,
        mode_hz=float(rng.choice([8.0, 8.5, 9.0])),
        position_m=float(rng.choice([12.0, 12.0, NODE_M + rng.uniform(0.5, 1.5)])),
    )


def hunting_episodes(sc: dict) -> tuple[HuntingSpec, ...]:
    """The scenario's hunting episodes."""
    d, f = sc["duration_s"], sc["hunting_hz"]
    if sc["profile"] == "one":
        return (HuntingSpec(0.3 * d, 0.5 * d, f, 9.8, 1, 1.5),)
    if sc["profile"] == "two_and_miss":
        return (
            HuntingSpec(0.15 * d, 0.3 * d, f, 9.8, 1, 1.5),
            HuntingSpec(0.5 * d, 0.65 * d, 1.02 * f, 9.8, None, 1.5),
            HuntingSpec(0.8 * d, 0.84 * d, f, 4.0, 1, 1.0),
        )
    if sc["profile"] == "ramp":
        steps = np.linspace(7.2, 8.0, 5)
        w = d / steps.size
        return tuple(
            HuntingSpec(i * w, (i + 1) * w, float(fi), 3.0 + 1.2 * i, 1, 0.5 * w)
            for i, fi in enumerate(steps)
        )
    return ()


def config() -> Config:
    return load_config(CONFIG)


def simulate_case(seed: int, cfg: Config) -> Case:
    """Simulate seed ``seed``'s scenario: the lateral bogie-frame, car-body and equipment channels."""
    sc = scenario(seed)
    vehicle, equipment = model_params(cfg)
    modes = tuple(
        replace(m, frequency_hz=sc["mode_hz"]) if m.name == "diamond" else m for m in vehicle.modes
    )
    vehicle = replace(vehicle, modes=modes)
    equipment = tuple(
        replace(e, position_m=sc["position_m"]) if e.name == "converter" else e for e in equipment
    )
    sensors = [
        s
        for s in sensor_specs(cfg)
        if s.direction == "lateral" and s.role in ("bogie_frame", "car_body", "equipment")
    ]
    sensors = [replace(s, position_m=sc["position_m"]) if s.at_equipment else s for s in sensors]
    st = replace(
        simulation_settings(cfg, sc["duration_s"], seed),
        noise_ms2=sc["noise_ms2"],
        frame_rms_ms2=sc["frame_rms_ms2"],
        hunting=hunting_episodes(sc),
    )
    sim = simulate_run(vehicle, equipment, sensors, st)
    chans = {}
    for c in sim.channels:
        cc = cfg.channel(c.name)
        pos = sc["position_m"] if cc.at_equipment else cc.position_m
        chans[c.name] = Channel(
            c.name,
            cc.role,
            decimate(c.samples * cc.to_si, c.rate_hz, RATE),
            RATE,
            direction=cc.direction,
            bogie=cc.bogie,
            equipment=cc.equipment,
            at_equipment=cc.at_equipment,
            position_m=pos,
        )
    return Case(seed, sc, Run(f"cov{seed}", "simulated", chans), sim.truth)


def config_for(cfg: Config, case: Case) -> Config:
    """``cfg`` with the case's converter position (the engineer knows where it is mounted)."""
    pos = case.scenario["position_m"]
    eqs = [
        msgspec.structs.replace(e, position_m=pos) if e.name == "converter" else e
        for e in cfg.equipment
    ]
    return msgspec.structs.replace(cfg, equipment=eqs)


def estimates(fit: dict, truth: dict) -> list[tuple[str, float, list, float, str]]:
    """``(parameter, value, ci95, truth, status)`` of the converter's lateral fit and the diamond mode."""
    eq = next(e for e in fit["equipment"] if e["name"] == "converter")
    t_eq = truth["equipment"][0]["lateral"]
    md = next(m for m in fit["carbody_modes"] if m["name"] == "diamond")
    t_md = next(m for m in truth["carbody_modes"] if m["name"] == "diamond")
    return [
        ("suspension_frequency", eq["suspension_frequency_hz"],
         eq["suspension_frequency_ci95_hz"], t_eq["nominal_frequency_hz"], eq["status"]),
        ("suspension_damping", eq["damping_ratio"], eq["damping_ratio_ci95"],
         t_eq["damping_ratio"], eq["status"]),
        ("mode_frequency", md["frequency_hz"], md["frequency_ci95_hz"], t_md["frequency_hz"],
         md["status"]),
        ("mode_damping", md["damping_ratio"], md["damping_ratio_ci95"], t_md["damping_ratio"],
         md["status"]),
    ]  # fmt: skip
