"""Equipment suspension identification on records with known truth (model.identify)."""

from __future__ import annotations

import numpy as np
import pytest
from fit_synth import FS, apply_response, broadband, equipment_record

from model.frf import frf
from model.identify import (
    base_transmissibility,
    identify_suspension,
    welch_frf,
)
from model.lateral import lateral_model
from model.params import EquipmentParams
from model.seed import example_vehicle

BAND = (0.5, 15.0)
SEEDS = range(20)


def test_transmissibility_is_the_two_mount_line_model_on_a_rigid_car_body():
    """Equipment CG over car body at it, in the lateral model without flexible modes, is T(f)."""
    eq = EquipmentParams("e", 3155.0, 7.0, 3.0, 5.77e6, 5.77e6, 0.12)
    f = np.linspace(0.5, 20, 60)
    h = frf(
        lateral_model(example_vehicle(), [eq]),
        f,
        {"bogie1.y": 1.0},
        ["carbody_at_e", "equipment_e"],
    )
    t = base_transmissibility(f, eq.nominal_frequency_hz("lateral"), 0.12)
    np.testing.assert_allclose(h[:, 1] / h[:, 0], t, rtol=1e-9)


def test_h1_phase_sign_follows_scipy_csd_a_lagging_output_has_negative_phase(rng):
    x = broadband(60000, rng)
    tau = 0.01
    y = apply_response(x, lambda f: np.exp(-2j * np.pi * f * tau))
    est = welch_frf([x], y, FS, 0.25, BAND)
    np.testing.assert_allclose(np.angle(est.h[:, 0]), -2 * np.pi * est.freqs_hz * tau, atol=5e-3)
    assert est.coherence.min() > 0.99


def test_two_input_h1_separates_the_inputs(rng):
    """With two partially coherent inputs, the 2x2 solve recovers each path; one-at-a-time does not."""
    n = 60000
    common, a, b = broadband(n, rng), broadband(n, rng), broadband(n, rng)
    x1, x2 = common + 0.7 * a, common + 0.7 * b
    y = apply_response(x1, lambda f: 0.5 + 0 * f) + apply_response(x2, lambda f: -0.2j + 0 * f)
    y = y + 0.05 * rng.normal(size=n)
    est = welch_frf([x1, x2], y, FS, 0.25, BAND)
    np.testing.assert_allclose(est.h[:, 0], 0.5, atol=0.01)
    np.testing.assert_allclose(est.h[:, 1], -0.2j, atol=0.01)
    single = welch_frf([x1], y, FS, 0.25, BAND)
    assert np.abs(single.h[:, 0] - 0.5).mean() > 0.05


CASES = [(5.0, 0.01, 600.0), (6.8, 0.10, 300.0), (9.0, 0.03, 400.0), (12.0, 0.25, 200.0)]


@pytest.mark.parametrize(("fn", "zeta", "duration"), CASES)
def test_suspension_recovery_and_ci_coverage(fn, zeta, duration):
    """Frequency within 2 %, damping within 20 % (or 0.01), 95 % CIs hold the truth in >= 80 %."""
    f_hits = z_hits = 0
    for seed in SEEDS:
        cb, eq = equipment_record(seed, fn, zeta, duration)
        fit = identify_suspension(cb, eq, FS, BAND)
        assert fit.status in ("ok", "resolution_limited"), fit.status
        assert abs(fit.frequency_hz / fn - 1) < 0.02
        assert abs(fit.damping_ratio - zeta) < max(0.2 * zeta, 0.01)
        assert fit.nrmse < 0.3
        f_hits += fit.frequency_ci95_hz[0] <= fn <= fit.frequency_ci95_hz[1]
        z_hits += fit.damping_ratio_ci95[0] <= zeta <= fit.damping_ratio_ci95[1]
    assert f_hits >= 0.8 * len(SEEDS)
    assert z_hits >= 0.8 * len(SEEDS)


def test_rigid_mount_is_flagged_above_band(rng):
    """An equipment that follows the car body (T = 1) has no resonance in the band."""
    n = 30000
    cb = broadband(n, rng)
    eq = cb + 0.1 * rng.normal(size=n)
    fit = identify_suspension(cb, eq, FS, BAND)
    assert fit.status == "above_band"
    assert fit.frequency_ci95_hz[0] > BAND[1]


def test_stiff_mount_above_band_gives_a_lower_bound(rng):
    n = 30000
    cb = broadband(n, rng)
    eq = apply_response(cb, lambda f: base_transmissibility(f, 30.0, 0.1)) + 0.05 * rng.normal(
        size=n
    )
    fit = identify_suspension(cb, eq, FS, BAND)
    assert fit.status == "above_band"
    assert fit.frequency_ci95_hz[0] > 15.0


def test_short_record_is_too_short():
    cb, eq = equipment_record(0, 6.8, 0.1, 20.0)
    assert identify_suspension(cb, eq, FS, BAND).status == "too_short"


def test_gaps_are_skipped_not_fatal():
    cb, eq = equipment_record(1, 6.8, 0.1, 300.0)
    cb = cb.copy()
    cb[5000:5200] = np.nan
    fit = identify_suspension(cb, eq, FS, BAND)
    assert fit.status == "ok"
    assert abs(fit.frequency_hz / 6.8 - 1) < 0.02
