"""Fixtures of the model tests."""

from __future__ import annotations

import pytest
from model_kit import make_vehicle

from model.params import ModeParams, VehicleParams


@pytest.fixture
def vehicle() -> VehicleParams:
    return make_vehicle(
        (
            ModeParams("bending", "vertical", 1, 10.0, 0.02),
            ModeParams("diamond", "lateral", 1, 8.5, 0.03),
        )
    )
