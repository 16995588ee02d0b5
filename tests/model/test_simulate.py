"""Time response, Hertz contact, excitations, track and the run simulator."""

from __future__ import annotations

import numpy as np
import pytest
from model_kit import make_equipment

from model.excitation import HuntingSpec, broadband_motion, envelope, hunting_motion
from model.frf import frf
from model.lateral import lateral_model
from model.simulate import SensorSpec, SimulationSettings, simulate_run
from model.timeresp import (
    Inputs,
    discretize,
    hertz_response,
    linear_response,
    propagate,
    propagate_loop,
)
from model.track import german_vertical_psd, irregularity_profile
from model.vertical import vertical_model


def sine_inputs(model, names, fs, dur, f0, amp):
    t = np.arange(round(dur * fs)) / fs
    w = 2 * np.pi * f0
    ramp = np.clip(t / 2.0, 0, 1)  # slow start keeps the transient small
    u = np.zeros((t.size, len(model.inputs)))
    for n in names:
        u[:, model.inputs.index(n)] = amp * ramp * np.sin(w * t)
    ud = np.gradient(u, 1 / fs, axis=0)
    return t, Inputs(u, ud, np.gradient(ud, 1 / fs, axis=0), np.zeros((t.size, len(model.forces))))


def amplitude_at(x, fs, f0):
    n = x.size
    k = round(f0 * n / fs)
    return 2 * np.abs(np.fft.rfft(x)[k]) / n


def test_linear_steady_state_matches_frf(vehicle):
    model = lateral_model(vehicle, [make_equipment()])
    fs, f0 = 2000.0, 7.5
    t, inp = sine_inputs(model, ["bogie1.y"], fs, 24.0, f0, 1e-3)
    _, acc = linear_response(model, 1 / fs, inp, ["carbody_centre", "equipment_converter"])
    h = frf(
        model,
        [f0],
        {"bogie1.y": 1e-3},
        ["carbody_centre", "equipment_converter"],
        quantity="acceleration",
    )[0]
    tail = acc[-round(16 * fs) :]
    got = [amplitude_at(tail[:, i], fs, f0) for i in range(2)]
    np.testing.assert_allclose(got, np.abs(h), rtol=2e-3)


def test_modal_propagation_equals_plain_loop(vehicle):
    model = vertical_model(vehicle, [make_equipment()])
    disc = discretize(model, 1 / 5000.0)
    h = np.random.default_rng(0).normal(size=(3000, disc.Ad.shape[0]))
    np.testing.assert_allclose(
        propagate(disc.Ad, h), propagate_loop(disc.Ad, h), atol=1e-9 * np.abs(h).max()
    )


def test_hertz_fixed_point_equals_stepper_and_linear_limit(vehicle):
    model = vertical_model(vehicle, [make_equipment()])
    fs = 5000.0
    _, inp = sine_inputs(model, [f"track{j}.z" for j in range(1, 5)], fs, 3.0, 9.0, 1e-3)
    out = ["carbody_centre", "wheelset1"]
    d_a, a_a, r_a = hertz_response(model, 1 / fs, inp, out, method="picard")
    d_s, a_s, r_s = hertz_response(model, 1 / fs, inp, out, method="step")
    np.testing.assert_allclose(r_a, r_s, atol=0.05)  # N, against preloads of ~80 kN
    np.testing.assert_allclose(a_a, a_s, atol=1e-4)
    # small motion: the nonlinear response is the linearised one
    _, a_lin = linear_response(model, 1 / fs, inp, out)
    assert np.max(np.abs(a_s - a_lin)) < 0.02 * np.max(np.abs(a_lin))


def test_hertz_loss_of_contact_is_handled(vehicle):
    # a 1.5 mm, 0.4 m long dip under wheelset 1 only: the wheel leaves the rail, then lands
    model = vertical_model(vehicle, [make_equipment()])
    fs, v = 5000.0, 250 / 3.6
    t = np.arange(round(0.6 * fs)) / fs
    s = v * (t - 0.2)
    dip = np.where((s > 0) & (s < 0.4), 0.75e-3 * (1 - np.cos(2 * np.pi * s / 0.4)), 0.0)
    u = np.zeros((t.size, 4))
    u[:, 0] = dip
    ud = np.gradient(u, 1 / fs, axis=0)
    inp = Inputs(u, ud, np.gradient(ud, 1 / fs, axis=0), np.zeros((t.size, len(model.forces))))
    c = model.contacts[0]
    d, _, r = hertz_response(model, 1 / fs, inp, [c.gap])
    lost = d[:, 0] + c.static_compression_m <= 0
    assert lost.any()  # the contact opens
    force = c.force(d[:, 0])
    assert np.all(force[lost] == 0) and np.isfinite(r).all()
    assert force.max() > c.preload_n  # and the landing loads it beyond the static load
    assert abs(force[-1] - c.preload_n) < 0.2 * c.preload_n  # settling back


def test_track_profile_variance_matches_psd():
    rng = np.random.default_rng(7)
    ds, band = 0.05, (1.0, 120.0)
    z = irregularity_profile(40000.0, ds, rng, band)
    w = np.linspace(2 * np.pi / band[1], 2 * np.pi / band[0], 200001)
    expected = np.trapezoid(german_vertical_psd(w), w)
    assert z.var() == pytest.approx(expected, rel=0.1)
    assert 1e-3 < z.std() < 5e-3  # a few mm on low-disturbance high-speed track


def test_hunting_motion_plateau_and_ramps():
    t = np.arange(0, 12, 1 / 2000)
    spec = HuntingSpec(2.0, 10.0, 7.6, 9.0, ramp_s=1.5)
    m = hunting_motion(t, spec, 0.4)
    plateau = (t > 3.6) & (t < 8.4)
    assert np.abs(m.a[plateau]).max() == pytest.approx(9.0, rel=1e-3)
    assert np.abs(m.a[t < 2.0]).max() == 0 and np.abs(m.a[t > 10.0]).max() == 0
    np.testing.assert_allclose(np.gradient(m.v, t)[1:-1], m.a[1:-1], atol=0.01 * 9.0)
    e, de, _ = envelope(t, 2.0, 10.0, 1.5)
    assert e.max() == 1.0 and np.all((e >= 0) & (e <= 1))
    np.testing.assert_allclose(np.gradient(e, t)[1:-1], de[1:-1], atol=2e-3)


def test_broadband_motion_rms_and_band():
    m = broadband_motion(40000, 2000.0, 0.5, (0.5, 20.0), np.random.default_rng(1))
    assert m.a.std() == pytest.approx(0.5, rel=1e-9)
    spec = np.abs(np.fft.rfft(m.a)) ** 2
    f = np.fft.rfftfreq(m.a.size, 1 / 2000.0)
    assert spec[f > 21].sum() < 1e-20 * spec.sum() + 1e-12


SENSORS = [
    SensorSpec("bf1", "bogie_frame", "lateral", bogie=1, unit_scale=9.80665, range=10.0),
    SensorSpec("bf2", "bogie_frame", "lateral", bogie=2),
    SensorSpec("cb", "car_body", "lateral", at_equipment="converter"),
    SensorSpec("eq", "equipment", "lateral", equipment="converter", range=0.5),
    SensorSpec("cbv", "car_body", "vertical", position_m=12.0),
    SensorSpec("ab1", "axle_box", "vertical", bogie=1),
    SensorSpec("eqv", "equipment", "vertical", equipment="converter"),
    SensorSpec("v", "speed", unit_scale=1 / 3.6),
    SensorSpec("x", "position", unit_scale=1000.0),
]


@pytest.fixture(scope="module")
def short_run():
    from model_kit import make_vehicle

    from model.params import ModeParams

    v = make_vehicle(
        (ModeParams("diamond", "lateral", 1, 8.5, 0.03), ModeParams("b", "vertical", 1, 11.0, 0.05))
    )
    eq = make_equipment(excitation="electromagnetic")
    st = SimulationSettings(
        8.0,
        hunting=(HuntingSpec(2.0, 7.0, 7.6, 9.0, bogie=1, ramp_s=1.0),),
        seed=5,
        start_km=10.0,
        preroll_s=3.0,
    )
    return simulate_run(v, [eq], SENSORS, st), st


def test_simulated_run_rates_units_and_truth(short_run):
    run, st = short_run
    ch = {c.name: c for c in run.channels}
    assert [c.name for c in run.channels] == [s.name for s in SENSORS]
    assert ch["bf1"].rate_hz == 2000 and ch["ab1"].rate_hz == 5000 and ch["v"].rate_hz == 10
    assert (
        ch["bf1"].samples.size == 16000
        and ch["ab1"].samples.size == 40000
        and ch["x"].samples.size == 80
    )
    # bogie 1 hunts at 9 m/s^2 (0.92 g in its g unit); bogie 2 does not
    t = np.arange(16000) / 2000
    plateau = (t > 3.2) & (t < 5.8)
    assert amplitude_at(ch["bf1"].samples[plateau][:5000], 2000, 7.6) * 9.80665 == pytest.approx(
        9.0, rel=0.08
    )
    assert np.abs(ch["bf2"].samples).max() < 3.0
    assert np.abs(ch["eq"].samples).max() <= 0.5  # clipped at its range
    assert np.allclose(ch["v"].samples, 250.0) and ch["x"].samples[0] == pytest.approx(10.0)
    truth = run.truth
    assert truth["seed"] == 5 and truth["speed_kmh"] == 250.0
    (ep,) = truth["hunting"]
    assert ep["bogie"] == 1 and ep["frequency_hz"] == 7.6 and ep["amplitude_ms2"] == 9.0
    eq = truth["equipment"][0]
    assert eq["lateral"]["nominal_frequency_hz"] == pytest.approx(6.805, abs=1e-3)
    assert 5.5 < eq["lateral"]["coupled_frequency_hz"] < 7.5
    assert {m["name"] for m in truth["carbody_modes"]} == {"diamond", "b"}
    assert truth["track"]["contact_loss_fraction"] == 0.0
    assert {e["direction"] for e in truth["excitations"]} == {"lateral", "vertical"}


def test_simulated_equipment_shows_49hz_line_and_is_reproducible(short_run):
    run, st = short_run
    ch = {c.name: c.samples for c in run.channels}
    # the equipment carries 0.5 m/s^2 at 49 Hz and 0.25 m/s^2 at 98 Hz; isolation keeps it
    # off the car body (transmissibility ~0.04 at 49 Hz for a 6.8 Hz mount, times m_e/m_c)
    assert amplitude_at(ch["eqv"][-8000:], 2000, 49.0) == pytest.approx(0.5, rel=0.1)
    assert amplitude_at(ch["eqv"][-8000:], 2000, 98.0) == pytest.approx(0.25, rel=0.1)
    assert amplitude_at(ch["cbv"][-8000:], 2000, 49.0) < 0.02
    from model_kit import make_vehicle

    from model.params import ModeParams

    v = make_vehicle(
        (ModeParams("diamond", "lateral", 1, 8.5, 0.03), ModeParams("b", "vertical", 1, 11.0, 0.05))
    )
    again = simulate_run(v, [make_equipment(excitation="electromagnetic")], SENSORS[:3], st)
    np.testing.assert_allclose(
        again.channels[2].samples, run.channels[2].samples, rtol=1e-9, atol=1e-12
    )
