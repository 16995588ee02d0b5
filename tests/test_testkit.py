"""The test kit's config is the model's example vehicle and converter, written out."""

from __future__ import annotations

from railvib_testkit import DIAMOND, write_config

from model.seed import example_converter, example_vehicle
from pipeline.config import load_config
from pipeline.params import model_params


def test_kit_config_reads_back_as_the_example_vehicle_and_converter(tmp_path):
    vehicle, (conv,) = model_params(load_config(write_config(tmp_path / "c.toml", "")))
    assert vehicle == example_vehicle(modes=(DIAMOND,))
    # the config's default electromagnetic excitation frequency is 50 Hz
    assert conv == example_converter(excitation="electromagnetic", excitation_frequency_hz=50.0)
