"""A fitted direction is judged only against a design that speaks of it."""

from __future__ import annotations

from pathlib import Path

from model.design import design as design_all
from pipeline.config import load_config
from pipeline.fit.equipment import _design_advice, _design_applies
from pipeline.params import model_params

SAMPLE = Path(__file__).resolve().parents[2] / "data" / "sample" / "campaign.toml"


def test_isolation_applies_in_every_direction_and_names_it():
    vehicle, equipment = model_params(load_config(SAMPLE))
    conv = next(e for e in equipment if e.name == "converter")
    d = next(x for x in design_all(vehicle, equipment) if x.name == "converter")
    assert d.type == "A" and d.direction == "lateral"
    assert _design_applies(d, "vertical")
    assert "the vertical suspension" in _design_advice(vehicle, conv, "vertical")


def test_dva_designs_do_not_judge_the_other_direction():
    from dataclasses import replace

    vehicle, equipment = model_params(load_config(SAMPLE))
    battery = next(e for e in equipment if e.name == "battery")
    d = next(x for x in design_all(vehicle, equipment) if x.name == "battery")
    assert d.type == "C" and d.direction == "lateral"
    assert not _design_applies(d, "vertical")
    assert "no design range applies to the vertical suspension" in _design_advice(
        vehicle, battery, "vertical"
    )
    assert _design_applies(replace(d, type="B"), "lateral")
