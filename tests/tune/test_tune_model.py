"""``model.tune``: the factored mount gives the assembled model's spectra; relative displacement."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from model.carbody import carbody_point, equipment_body
from model.identify import frame_input_model, frame_responses, predicted_csd
from model.params import EquipmentParams, ModeParams
from model.seed import example_vehicle
from model.tune import mount_split, predict_mounts

FREQS = np.arange(1, 300) * 0.1


def _csd(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(FREQS.size, 2, 2)) + 1j * rng.normal(size=(FREQS.size, 2, 2))
    return np.einsum("fac,fbc->fab", np.conj(a), a)  # Hermitian, positive semi-definite


@pytest.mark.parametrize("direction", ["lateral", "vertical"])
def test_factored_mount_matches_the_assembled_model(direction: str, rng) -> None:
    modes = (
        ModeParams("diamond", "lateral", 1, 8.5, 0.03),
        ModeParams("bending", "vertical", 1, 10.0, 0.04),
    )
    v = example_vehicle(28800.0, modes=modes)
    other = EquipmentParams("battery", 1400.0, 4.5, 1.6, 2.2e6, 2.2e6, damping_ratio=0.05)
    box = EquipmentParams("box", 3000.0, 13.0, 2.5, 1.0, 1.0, damping_ratio=0.1)
    s_in = _csd(rng)
    axis = "y" if direction == "lateral" else "z"
    inputs = [f"bogie1.{axis}", f"bogie2.{axis}"]
    floor = [carbody_point(v, x, direction) for x in (3.0, 12.75)]
    split = mount_split(v, [other, box.with_frequency(9.0)], direction, "box", inputs, floor)
    cand = [(6.5, 0.02), (8.0, 0.2)]
    p = predict_mounts(
        split,
        FREQS,
        s_in,
        np.ones((2, FREQS.size)),
        np.array([c[0] for c in cand]),
        np.array([c[1] for c in cand]),
        keep_psd=True,
    )
    for i, (f, z) in enumerate(cand):
        eq = replace(box.with_frequency(f), damping_ratio=z)
        rel = [
            carbody_point(v, x, direction) - equipment_body(eq, direction).point(x)
            for x in (eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2)
        ]
        model = frame_input_model(v, [other, eq], direction)
        h = frame_responses(model, FREQS, inputs, [*floor, "equipment_box", *rel])
        s_out = predicted_csd(h, s_in)[0]
        np.testing.assert_allclose(p.floor_psd[i], s_out[:, [0, 1], [0, 1]].real, rtol=1e-8)
        df = FREQS[1] - FREQS[0]
        assert p.equipment_ms[i] == pytest.approx(s_out[:, 2, 2].real.sum() * df, rel=1e-8)
        # relative displacement from relative acceleration: / w^4 in the PSD
        lines = [(s_out[:, j, j].real / (2 * np.pi * FREQS) ** 4).sum() * df for j in (3, 4)]
        assert abs(lines[0] / lines[1] - 1) > 0.01  # the two lines differ here
        assert p.stroke_ms[i] == pytest.approx(max(lines), rel=1e-8)  # the larger mount line


def test_a_rigid_equipment_has_no_mount_to_tune() -> None:
    v = example_vehicle(28800.0)
    eq = replace(EquipmentParams("box", 500.0, 5.0, 1.0, 1e6, 1e6), rigid=True)
    with pytest.raises(ValueError, match="rigidly fastened"):
        mount_split(v, [eq], "lateral", "box", ["bogie1.y"], [carbody_point(v, 5.0, "lateral")])
