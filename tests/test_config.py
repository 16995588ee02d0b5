"""Config: parsed once, every error names the key and the value."""

from __future__ import annotations

import copy
import datetime
import json
import math
import tomllib
from pathlib import Path

import pytest
from railvib_testkit import VEHICLE, channel_toml

from pipeline.config import G0, TO_SI, ConfigError, load_config, parse_config

BASE = tomllib.loads(
    VEHICLE
    + channel_toml(
        "cb_lat",
        "/cb:y",
        "car_body",
        "g",
        direction="lateral",
        at_equipment="converter",
        position_m=12.0,
    )
)


def _err(mutate) -> str:
    d = copy.deepcopy(BASE)
    mutate(d)
    with pytest.raises(ConfigError) as exc:
        parse_config(d, "c.toml")
    msg = str(exc.value)
    assert msg.startswith("c.toml: ") and "\n" not in msg
    return msg


def test_valid_config_defaults_and_derived_values():
    c = parse_config(copy.deepcopy(BASE))
    e = c.equipment[0]
    # the seed's field-test converter: 14 mounts x 412 N/mm under 3155 kg -> 6.8 Hz
    assert e.nominal_frequency_hz == pytest.approx(math.sqrt(14 * 412e3 / 3155) / (2 * math.pi))
    assert round(e.nominal_frequency_hz, 1) == 6.8
    assert e.excitation_hz == 50.0
    from pipeline.params import model_params

    vehicle, (conv,) = model_params(c)  # the model owns the inertia defaults
    assert conv.pitch_inertia == pytest.approx(3155 * 9 / 12)
    assert vehicle.pitch_inertia == pytest.approx(30000 * 25.5**2 / 12)
    assert c.vehicle.stability_bogie_mass_t == pytest.approx(2.6)
    assert (
        c.analysis.hunting.peak_threshold_ms2 == 8.0 and c.analysis.hunting.consecutive_peaks == 6
    )
    assert TO_SI["g"] == G0 == 9.80665 and TO_SI["km/h"] == pytest.approx(1 / 3.6)


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda d: d["vehicle"].update(carbody_mas_kg=1.0), "unknown key 'vehicle.carbody_mas_kg'"),
        (lambda d: d["vehicle"].update(carbody_mass_kg="heavy"), "vehicle.carbody_mass_kg='heavy'"),
        (
            lambda d: d["vehicle"].pop("wheelset_mass_kg"),
            "missing required key 'vehicle.wheelset_mass_kg'",
        ),
        (
            lambda d: d["equipment"][0].update(mass_kg=-3155.0),
            "equipment[0].mass_kg=-3155.0: expected a number >= 1",
        ),
        (
            lambda d: d["equipment"][0].update(position_m=25.0),
            "equipment[0].position_m=25.0: expected a position",
        ),
        (
            lambda d: d["channels"][0].update(at_equipment="convertor"),
            "channels[0].at_equipment='convertor'",
        ),
        (
            lambda d: d["channels"].append(dict(d["channels"][0])),
            "channels[1].name='cb_lat': expected a unique",
        ),
        (lambda d: d["channels"][0].update(role="carbody"), "channels[0].role='carbody'"),
        (
            lambda d: d["channels"][0].update(unit="km/h"),
            "unit='km/h' is not a unit of role 'car_body'",
        ),
        (lambda d: d["channels"][0].pop("direction"), "direction is required"),
        (lambda d: d["channels"][0].update(position_m=30.0), "channels[0].position_m=30.0"),
        (
            lambda d: d["vehicle"].update(bogie_centre_distance_m=30.0),
            "must be less than carbody_length_m",
        ),
        (
            lambda d: d["vehicle"]["modes"][0].update(damping_ratio=1.5),
            "vehicle.modes[0].damping_ratio=1.5",
        ),
        (
            lambda d: d["equipment"][0].update(design_mode="bending"),
            "equipment[0].design_mode='bending'",
        ),
        (
            lambda d: d.update(analysis={"band_hz": [15.0, 0.5]}),
            "band_hz=[15.0, 0.5] must be [low, high]",
        ),
        (
            lambda d: d.update(analysis={"hunting": {"criterion": "uic"}}),
            "analysis.hunting.criterion='uic'",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_errors_name_key_and_value(mutate, expected):
    assert expected in _err(mutate)


def test_typo_suggests_the_key():
    msg = _err(lambda d: d["vehicle"].update(wheelbase=d["vehicle"].pop("wheelbase_m")))
    assert "unknown key 'vehicle.wheelbase' (did you mean 'wheelbase_m'?)" in msg


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\ncarbody_mass_kg = 1")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_config(bad)


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (
            lambda d: d["equipment"][0].update(mount_count=True),
            "equipment[0].mount_count=True: expected an integer",
        ),
        (
            lambda d: d["equipment"][0].update(mass_kg="3155"),
            "equipment[0].mass_kg='3155': expected a number",
        ),
        (
            lambda d: d["vehicle"].update(wheelbase_m=False),
            "vehicle.wheelbase_m=False: expected a number",
        ),
        (
            lambda d: d.update(run={"name": "../../etc/evil"}),
            "run.name='../../etc/evil': expected a plain run name",
        ),
    ],
    ids=["bool-count", "string-mass", "bool-length", "path-in-run-name"],
)
def test_toml_types_are_not_coerced(mutate, expected):
    assert expected in _err(mutate)


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (
            lambda d: d["vehicle"].update(carbody_mass_kg=math.nan),
            "vehicle.carbody_mass_kg=nan: expected a finite number",
        ),
        (
            lambda d: d["vehicle"].update(carbody_mass_kg=2e6),
            "vehicle.carbody_mass_kg=2000000.0: expected a number <= 1e6",
        ),
        (
            lambda d: d.update(simulate={"speed_kmh": math.inf}),
            "simulate.speed_kmh=inf: expected a finite number",
        ),
        (
            lambda d: d.update(analysis={"band_hz": [0.5, math.inf]}),
            "analysis.band_hz[1]=inf: expected a finite number",
        ),
        (
            lambda d: d.update(analysis={"band_hz": [0.5]}),
            "analysis.band_hz=[0.5]: expected a list of length 2, got 1",
        ),
        (
            lambda d: d["equipment"][0].update(mount_count=14.0),
            "equipment[0].mount_count=14.0: expected an integer, got a number",
        ),
        (
            lambda d: d["vehicle"]["modes"][0].update(order=0),
            "vehicle.modes[0].order=0: expected an integer >= 1",
        ),
        (
            lambda d: d.update(analysis={"hunting": {"warning_damping_ratio": 1.5}}),
            "analysis.hunting.warning_damping_ratio=1.5: expected a number < 1",
        ),
        (
            lambda d: d.update(analysis={"hunting": {"warning_damping_ratio": -0.01}}),
            "analysis.hunting.warning_damping_ratio=-0.01: expected a number >= 0",
        ),
        (lambda d: d["channels"][0].update(bogie=3), "channels[0].bogie=3: expected one of 1, 2"),
        (
            lambda d: d["channels"][0].update(direction="up"),
            "channels[0].direction='up': expected one of 'lateral', 'longitudinal', 'vertical'",
        ),
        (lambda d: d.update(channels={}), "channels: expected a list, got a table"),
        (lambda d: d.update(bogus={}), "unknown key 'bogus'"),
        (lambda d: d["channels"][0].pop("source"), "missing required key 'channels[0].source'"),
        (
            lambda d: d.update(
                simulate={
                    "hunting": [
                        {"t_start_s": 5, "t_end_s": 2, "frequency_hz": 7, "amplitude_ms2": 1}
                    ]
                }
            ),
            "simulate.hunting[0]: t_end_s=2.0 must be after t_start_s=5.0",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_bounds_finiteness_and_choices(mutate, expected):
    """Each message says, in the config's words, what the key takes (docs/config.md, section 9)."""
    assert expected in _err(mutate)


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (
            lambda d: d["channels"][0].update(name=math.nan),
            "channels[0].name=nan: expected a string, got a number",
        ),
        (
            lambda d: d["equipment"][0].update(mount_count=math.nan),
            "equipment[0].mount_count=nan: expected an integer, got a number",
        ),
        (
            lambda d: d.update(analysis={"hunting": {"count": 3}}),
            "analysis.hunting.count=3: expected one of 'cycles', 'peaks'",
        ),
        (
            lambda d: d["channels"][0].update(bogie=math.inf),
            "channels[0].bogie=inf: expected one of",
        ),
        (
            lambda d: d.update(simulate={"start_utc": datetime.date(1979, 5, 27)}),
            "simulate.start_utc=1979-05-27: expected a date-time, got a date",
        ),
    ],
    ids=["nan-name", "nan-count", "int-choice", "inf-bogie", "date-only"],
)
def test_the_message_follows_what_the_key_takes(mutate, expected):
    assert expected in _err(mutate)


def test_an_exception_being_handled_does_not_leak_into_the_message():
    try:
        raise ValueError("unrelated")
    except ValueError:
        msg = _err(lambda d: d["vehicle"].update(carbody_mass_kg="heavy"))
    assert msg == "c.toml: vehicle.carbody_mass_kg='heavy': expected a number, got a string"


def test_a_typo_of_an_optional_key_gets_no_false_suggestion():
    # the suggestion comes only from required keys that are missing beside the unknown one
    msg = _err(lambda d: d["equipment"][0].update(mount_dampin_ratio=0.1))
    assert msg.endswith("unknown key 'equipment[0].mount_dampin_ratio'")


def test_tables_are_frozen_and_round_trip_to_builtins():
    import msgspec

    c = parse_config(copy.deepcopy(BASE))
    with pytest.raises(AttributeError):
        c.vehicle.carbody_mass_kg = 1.0
    dumped = json.loads(json.dumps(msgspec.to_builtins(c)))  # as the report prints it
    assert dumped["simulate"]["start_utc"] == "2024-01-01T00:00:00Z"
    assert dumped["analysis"]["band_hz"] == [0.5, 15.0]
    dumped["simulate"]["start_utc"] = c.simulate.start_utc  # TOML has date-times, JSON has not
    assert parse_config(dumped) == c  # what the report prints is the config, read back equal


def test_one_wheel_radius_default_for_conicity_and_hertz_contact() -> None:
    """One vehicle, one wheel: [vehicle] wheel_radius_m feeds the conicity and Eq. 9's G."""
    from model.params import DEFAULT_WHEEL_RADIUS_M
    from pipeline.config import load_config
    from pipeline.params import model_params

    sample = Path(__file__).parents[1] / "data" / "sample" / "campaign.toml"
    cfg = load_config(sample)
    vehicle, _ = model_params(cfg)
    assert cfg.vehicle.wheel_radius_m == DEFAULT_WHEEL_RADIUS_M == 0.46
    assert vehicle.wheel_radius_m == cfg.vehicle.wheel_radius_m  # the Hertz constant's wheel
    text = sample.read_text().replace("[vehicle]\n", "[vehicle]\nwheel_radius_m = 0.42\n", 1)
    other = parse_config(tomllib.loads(text))
    assert model_params(other)[0].wheel_radius_m == 0.42  # follows the vehicle's radius
