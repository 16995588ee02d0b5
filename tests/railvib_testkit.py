"""Test helpers shared across the suite: configs written to tmp_path (import as railvib_testkit)."""

from __future__ import annotations

import textwrap
from pathlib import Path

G0 = 9.80665

VEHICLE = """
[vehicle]
carbody_mass_kg = 30000.0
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
name = "converter"
mass_kg = 3155.0
position_m = 12.0
length_m = 3.0
mount_count = 14
mount_stiffness_n_per_mm = 412.0
excitation = "electromagnetic"
"""


def channel_toml(name, source, role, unit, **kw) -> str:
    lines = [
        "[[channels]]",
        f'name = "{name}"',
        f'source = "{source}"',
        f'role = "{role}"',
        f'unit = "{unit}"',
    ]
    for k, v in kw.items():
        lines.append(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"')
    return "\n".join(lines) + "\n"


def write_config(path: Path, channels: str, extra: str = "") -> Path:
    path.write_text(textwrap.dedent(VEHICLE) + extra + "\n" + channels)
    return path
