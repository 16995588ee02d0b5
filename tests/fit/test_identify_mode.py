"""Car-body flexible mode identification from two bogie-frame inputs (model.identify)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fit_synth import FS, broadband, converter, mode_record, vehicle_with_mode

from model.identify import (
    csd_matrix,
    frame_input_model,
    frame_responses,
    identify_mode,
    predicted_csd,
    validation_metrics,
    welch_frf,
)
from model.params import ModeParams

INPUTS = ["bogie1.y", "bogie2.y"]
OUT = ["carbody_at_converter"]
SEEDS = range(10)
CASES = [(7.0, 0.02, 400.0), (9.0, 0.05, 300.0), (12.0, 0.08, 200.0)]


@pytest.mark.parametrize(("fm", "zm", "duration"), CASES)
def test_mode_recovery_and_ci_coverage(fm, zm, duration):
    """Prior 8.5 Hz / 3 %: frequency within 2 %, damping within 20 % (or 0.01), CIs >= 80 %."""
    eq = [converter(6.8, 0.1)]
    prior = vehicle_with_mode(8.5, 0.03)
    f_hits = z_hits = 0
    for seed in SEEDS:
        frames, outs = mode_record(seed, vehicle_with_mode(fm, zm), eq, duration, OUT)
        fit = identify_mode(frames, outs, FS, OUT, prior, eq, "diamond", INPUTS)
        # 400 s give 15 segments down to 0.02 Hz bins, coarser than 2 zeta f / 16 = 0.0175 Hz
        # for the true 7 Hz / 2 %: resolution_limited is right whenever the fit finds zeta < 2.3 %
        assert fit.status in ("ok", "resolution_limited"), fit.status
        assert abs(fit.frequency_hz / fm - 1) < 0.02
        assert abs(fit.damping_ratio - zm) < max(0.2 * zm, 0.01)
        f_hits += fit.frequency_ci95_hz[0] <= fm <= fit.frequency_ci95_hz[1]
        z_hits += fit.damping_ratio_ci95[0] <= zm <= fit.damping_ratio_ci95[1]
    assert f_hits >= 0.8 * len(SEEDS)
    assert z_hits >= 0.8 * len(SEEDS)


def test_two_outputs_are_fitted_jointly():
    eq = [converter(6.8, 0.1)]
    outs_names = ["carbody_at_converter", "carbody_centre"]
    frames, outs = mode_record(3, vehicle_with_mode(9.5, 0.04), eq, 300.0, outs_names)
    fit = identify_mode(
        frames, outs, FS, outs_names, vehicle_with_mode(8.5, 0.03), eq, "diamond", INPUTS
    )
    assert abs(fit.frequency_hz / 9.5 - 1) < 0.01
    assert fit.measured.shape == fit.model.shape


def test_vertical_frame_input_model_has_the_bending_mode_lowered_by_the_equipment():
    """Vertical model on bogie-frame inputs: the bending mode is the model's highest car-body pole."""
    veh = replace(vehicle_with_mode(), modes=(ModeParams("bending", "vertical", 1, 10.0, 0.02),))
    freqs, _ = frame_input_model(veh, [], "vertical").eigen()
    assert np.isclose(
        freqs.max(), np.sqrt(10.0**2 + 0.0), rtol=0.02
    )  # secondary adds little at 10 Hz
    h = frame_responses(
        frame_input_model(veh, [], "vertical"), np.array([0.01]), ["bogie1.z"], ["carbody_centre"]
    )
    assert abs(h[0, 0, 0] - 0.5) < 0.01  # static: half the car body on each bogie


def test_model_driven_by_measured_inputs_predicts_measured_spectra(rng):
    """predicted_csd of the true model with the measured input matrix matches the measured output PSD."""
    veh, eq = vehicle_with_mode(9.0, 0.04), [converter(6.8, 0.1)]
    outs = ["carbody_at_converter", "equipment_converter"]
    frames, ys = mode_record(5, veh, eq, 300.0, outs, noise=0.0)
    freqs, s, _ = csd_matrix([*frames, *ys], FS, 0.2, (0.5, 15.0))
    h = frame_responses(frame_input_model(veh, eq, "lateral"), freqs, INPUTS, outs)
    s_out, s_io = predicted_csd(h, s[:, :2, :2])
    for j in range(2):
        m = validation_metrics(
            s[:, 2 + j, 2 + j].real, s_out[:, j, j].real, s[:, 0, 2 + j], s_io[:, 0, j]
        )
        assert m["level_error_db"] < 0.5
        assert abs(m["rms_ratio"] - 1) < 0.02
        assert m["phase_error_deg"] < 3.0
    # the seed's opposite phase: the equipment against the car body above its suspension frequency
    cross = s_out[:, 0, 1]
    assert np.all(np.abs(np.angle(cross[(freqs > 8.0) & (freqs < 10)])) > np.radians(120))


def test_single_bogie_input_leaves_the_other_bogie_as_noise(rng):
    """One-bogie H1 cannot explain the other bogie's contribution: multiple coherence drops."""
    eq = [converter(6.8, 0.1)]
    frames, outs = mode_record(1, vehicle_with_mode(9.0, 0.04), eq, 200.0, OUT, noise=0.0)
    both = welch_frf(frames, outs[0], FS, 0.2, (6.0, 12.0))
    one = welch_frf(frames[:1], outs[0], FS, 0.2, (6.0, 12.0))
    assert np.median(both.coherence) > 0.98
    assert np.median(one.coherence) < 0.9


def test_broadband_helper_is_unit_rms(rng):
    assert abs(np.std(broadband(10000, rng)) - 1) < 1e-9


def test_responses_with_laws_match_the_models_frf_for_viscous_mounts():
    """frame_responses_with_laws (one batched direct solve) equals frame_responses (model.frf)."""
    from model.identify.modes import frame_responses_with_laws

    veh, eq = vehicle_with_mode(8.5, 0.03), [converter(6.8, 0.1)]
    f = np.linspace(0.5, 15.0, 60)
    outs = ["carbody_at_converter", "carbody_centre", "equipment_converter"]
    ref = frame_responses(frame_input_model(veh, eq, "lateral"), f, INPUTS, outs)
    got = frame_responses_with_laws(veh, eq, "lateral", {}, f, INPUTS, outs)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
