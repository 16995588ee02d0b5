"""Make the shipped sample campaign from the vehicle model (``python data/sample/make_sample.py``).

Three runs of the car in ``campaign.toml`` at 250 km/h, simulated by
``model.simulate`` (lateral and vertical models, Hertz wheel-rail contact,
German high-speed track irregularity, hunting episodes, 49/98 Hz
electromagnetic excitation of the converter, sensor noise and full scale):

- ``hd250_day1.mcap``: 60 s, JSON-batch MCAP, bogie 1 hunting at 7.6 Hz
  (the seed's Figure 9 case, ~1 g at the frame) from 15 s to 40 s;
- ``hd250_day2/``: 20 s, a CSV-directory run (one file per sample rate),
  bogie 2 hunting at 6.9 Hz from 6 s to 15 s; too short for identification
  (the fit says so), as a short stretch of a real campaign would be;
- ``hd250_day3.mcap``: 60 s, bogie 1 hunting at 7.2 Hz from 20 s to 38 s.

The converter's mounts stiffen from run to run (412, 430, 470 N/mm: rubber
ageing over the mileage), which the campaign trend of identified suspension
frequencies shows. Samples are stored as a logger would: rounded to 1e-4 of
the channel unit (1 mm/s^2 in g), which keeps the files small. Each run has a
``<run>.truth.json`` beside it with the parameters and episodes behind it.
"""

from __future__ import annotations

import copy
import json
import sys
import tomllib
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pipeline.commands.simulate import (
    csv_files,
    mcap_series,
    sensor_specs,
    simulation_settings,
    truth_path,
)
from pipeline.config import parse_config
from pipeline.io.csv.writer import write_csv_run
from pipeline.io.mcap.writer import write_mcap_run
from pipeline.params import model_params

HERE = Path(__file__).resolve().parent
DECIMALS = 4  # storage resolution: 1e-4 of the channel's unit (1 mm/s^2 in g)

RUNS = [
    {
        "out": "hd250_day1.mcap",
        "seed": 11,
        "duration_s": 60.0,
        "simulate": {
            "start_utc": datetime(2024, 3, 4, 9, 12, tzinfo=UTC),
            "start_km": 412.0,
            "hunting": [
                {
                    "t_start_s": 15.0,
                    "t_end_s": 40.0,
                    "frequency_hz": 7.6,
                    "amplitude_ms2": 9.8,
                    "bogie": 1,
                    "ramp_s": 1.5,
                }
            ],
        },
        "mount_stiffness_n_per_mm": 412.0,
    },
    {
        "out": "hd250_day2",
        "seed": 12,
        "duration_s": 20.0,
        "simulate": {
            "start_utc": datetime(2024, 6, 18, 14, 40, tzinfo=UTC),
            "start_km": 955.0,
            "hunting": [
                {
                    "t_start_s": 6.0,
                    "t_end_s": 15.0,
                    "frequency_hz": 6.9,
                    "amplitude_ms2": 10.5,
                    "bogie": 2,
                    "ramp_s": 1.0,
                }
            ],
        },
        "mount_stiffness_n_per_mm": 430.0,
    },
    {
        "out": "hd250_day3.mcap",
        "seed": 13,
        "duration_s": 60.0,
        "simulate": {
            "start_utc": datetime(2024, 10, 7, 7, 55, tzinfo=UTC),
            "start_km": 1630.0,
            "hunting": [
                {
                    "t_start_s": 20.0,
                    "t_end_s": 38.0,
                    "frequency_hz": 7.2,
                    "amplitude_ms2": 9.0,
                    "bogie": 1,
                    "ramp_s": 1.5,
                }
            ],
        },
        "mount_stiffness_n_per_mm": 470.0,
    },
]


def _config(base: dict, spec: dict):
    data = copy.deepcopy(base)
    data["simulate"] = {**data.get("simulate", {}), **spec["simulate"]}
    conv = next(e for e in data["equipment"] if e["name"] == "converter")
    conv["mount_stiffness_n_per_mm"] = spec["mount_stiffness_n_per_mm"]
    return parse_config(data, "campaign.toml")


def _stored(run):
    """The run as the logger stores it: samples rounded to the storage resolution."""
    chans = tuple(replace(c, samples=np.round(c.samples, DECIMALS)) for c in run.channels)
    return replace(run, channels=chans)


def make_run(base: dict, spec: dict) -> Path:
    from model.simulate import simulate_run

    cfg = _config(base, spec)
    vehicle, equipment = model_params(cfg, "campaign.toml")
    settings = simulation_settings(cfg, spec["duration_s"], spec["seed"])
    run = _stored(simulate_run(vehicle, equipment, sensor_specs(cfg), settings))
    out = HERE / spec["out"]
    if out.suffix == ".mcap":
        arrays, scalars = mcap_series(cfg, run)
        write_mcap_run(out, arrays, scalars, encoding="json")
    else:
        write_csv_run(out, csv_files(cfg, run))
    truth = dict(run.truth, storage_decimals=DECIMALS, output=out.name)
    truth_path(out).write_text(json.dumps(truth, indent=2) + "\n")
    return out


def main() -> int:
    base = tomllib.loads((HERE / "campaign.toml").read_text())
    for spec in RUNS:
        out = make_run(base, spec)
        size = sum(f.stat().st_size for f in out.rglob("*")) if out.is_dir() else out.stat().st_size
        print(f"{out.relative_to(HERE)}: {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
