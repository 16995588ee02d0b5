"""The assembly mechanism: closed forms, rigid limit, passivity, FRF evaluations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from model_kit import make_equipment, make_vehicle

from model.assembly import ForceInput, Point, RigidBody, SpringDamper, assemble
from model.frf import frf
from model.lateral import lateral_model
from model.params import InnerStage, ModeParams
from model.vertical import vertical_model


def two_dof(m1=100.0, m2=20.0, k1=4.0e5, k2=1.0e5, c1=0.0, c2=0.0):
    b1 = RigidBody("m1", 0.0, m1)
    b2 = RigidBody("m2", 0.0, m2)
    base = RigidBody("base", 0.0, 0.0, prescribed=True)
    els = [
        SpringDamper(b1.point(0), base.point(0), k1, c1),
        SpringDamper(b2.point(0), b1.point(0), k2, c2),
    ]
    return assemble(
        [b1, b2, base],
        els,
        forces=[ForceInput("f1", b1.point(0))],
        points={"m1": b1.point(0), "m2": b2.point(0)},
    )


def test_two_dof_eigenfrequencies_closed_form():
    m1, m2, k1, k2 = 100.0, 20.0, 4.0e5, 1.0e5
    model = two_dof(m1, m2, k1, k2, c1=1e-6)
    a, b, c = m1 * m2, -(m1 * k2 + m2 * (k1 + k2)), k1 * k2
    w2 = np.sort(np.roots([a, b, c]).real)
    f, _ = model.eigen()
    np.testing.assert_allclose(f, np.sqrt(w2) / (2 * np.pi), rtol=1e-9)


def test_two_dof_base_transmissibility_and_undamped_absorber():
    m1, m2, k1, k2 = 100.0, 20.0, 4.0e5, 1.0e5
    model = two_dof(m1, m2, k1, k2)
    fa = math.sqrt(k2 / m2) / (2 * np.pi)  # absorber frequency: m1 stands still
    h = frf(model, [0.0, fa], {"base.z": 1.0}, ["m1", "m2"], method="direct")
    np.testing.assert_allclose(h[0], [1.0, 1.0], atol=1e-12)  # static: follows the base
    assert abs(h[1, 0]) < 1e-9
    assert abs(h[1, 1]) == pytest.approx(k1 / k2, rel=1e-9)  # absorber force balances k1 * u


def test_point_algebra():
    p = Point({"a": 1.0, "b": 2.0})
    q = Point({"b": 0.5, "c": -1.0})
    d = p - q * 2
    assert dict(d.terms) == {"a": 1.0, "b": 1.0, "c": 2.0}
    with pytest.raises(ValueError, match="unknown coordinate"):
        assemble([RigidBody("x", 0.0, 1.0)], [SpringDamper(Point({"y.z": 1.0}), None, 1.0)])


def test_vertical_dof_count_and_names(vehicle):
    eqs = [make_equipment("a", x=8.0), make_equipment("b", x=12.0), make_equipment("c", x=17.0)]
    modes = vehicle.modes + (
        ModeParams("b2", "vertical", 2, 16.0, 0.02),
        ModeParams("b3", "vertical", 3, 25.0, 0.02),
    )
    v = make_vehicle(modes)
    m = vertical_model(v, eqs)
    assert m.n_dofs == 10 + 2 * 3 + 3
    assert m.inputs == ("track1.z", "track2.z", "track3.z", "track4.z")
    assert vertical_model(v, eqs, contact="rigid").n_dofs == 6 + 2 * 3 + 3
    two = make_equipment("t", inner=InnerStage(1000.0, 1.5, 2e6, 2e6, 0.1))
    assert vertical_model(v, [two]).n_dofs == 10 + 4 + 3


def test_rigid_limit_equals_mass_added_at_mounts(vehicle):
    rigid = vertical_model(vehicle, [make_equipment(x=12.75, rigid=True)], contact="rigid")
    stiff = vertical_model(vehicle, [make_equipment(x=12.75, f_hz=3000.0)], contact="rigid")
    f_r, _ = rigid.eigen()
    f_s, _ = stiff.eigen()
    np.testing.assert_allclose(f_s[: len(f_r)], f_r, rtol=2e-5)
    fr = np.linspace(0.5, 20, 200)
    exc = {f"track{j}.z": 1.0 for j in range(1, 5)}
    out = ["carbody_centre", "equipment_converter"]
    np.testing.assert_allclose(frf(stiff, fr, exc, out), frf(rigid, fr, exc, out), rtol=1e-4)


@pytest.mark.parametrize("build", ["vertical", "lateral"])
def test_passivity_power_in_equals_dissipated(vehicle, build):
    eq = make_equipment(x=12.0, damping_ratio=0.2)
    model = vertical_model(vehicle, [eq]) if build == "vertical" else lateral_model(vehicle, [eq])
    assert (
        np.allclose(model.C, model.C.T)
        and np.linalg.eigvalsh(model.C).min() > -1e-6 * np.abs(model.C).max()
    )
    rng = np.random.default_rng(4)
    freqs = rng.uniform(0.2, 60.0, 50)
    w = 2 * np.pi * freqs
    dof_points = [Point({d: 1.0}) for d in model.dofs]
    q = frf(model, freqs, {"converter.force": 1.0}, dof_points, method="direct")
    x_f = frf(model, freqs, {"converter.force": 1.0}, ["equipment_converter"])[:, 0]
    p_in = 0.5 * np.real(1j * w * x_f)  # mean power of a unit force, W
    p_diss = 0.5 * w**2 * np.real(np.einsum("fi,ij,fj->f", q.conj(), model.C, q))
    assert np.all(p_in > 0)
    np.testing.assert_allclose(p_in, p_diss, rtol=1e-8)


def test_modal_and_direct_frf_agree(vehicle):
    model = vertical_model(vehicle, [make_equipment()])
    fr = np.linspace(0.1, 200, 3000)
    exc = {"track1.z": 1.0, "track3.z": 0.5j, "converter.force": 1e-4}
    out = ["carbody_centre", "equipment_converter", "bogie2", "wheelset3"]
    hm = frf(model, fr, exc, out, method="modal")
    hd = frf(model, fr, exc, out, method="direct")
    np.testing.assert_allclose(hm, hd, rtol=1e-5, atol=1e-12)


def test_hertz_and_rigid_wheelsets_agree_in_band(vehicle):
    # the contact resonance is ~190 Hz, so below 20 Hz the wheelsets follow the rail
    eq = [make_equipment()]
    fr = np.linspace(0.5, 20, 300)
    exc = {f"track{j}.z": 1.0 for j in range(1, 5)}
    out = ["carbody_centre", "equipment_converter"]
    h = frf(vertical_model(vehicle, eq), fr, exc, out)
    hr = frf(vertical_model(vehicle, eq, contact="rigid"), fr, exc, out)
    np.testing.assert_allclose(np.abs(h), np.abs(hr), rtol=0.02)


def test_static_gain_is_unity(vehicle):
    # a uniform rail displacement moves every body rigidly by the same amount
    model = vertical_model(vehicle, [make_equipment()])
    h = frf(model, [0.0], {f"track{j}.z": 1.0 for j in range(1, 5)}, list(model.points))
    np.testing.assert_allclose(h, 1.0, atol=1e-9)
    lat = lateral_model(vehicle, [make_equipment()])
    h = frf(lat, [0.0], {"bogie1.y": 1.0, "bogie2.y": 1.0}, list(lat.points))
    np.testing.assert_allclose(h, 1.0, atol=1e-9)


def test_unknown_excitation_name(vehicle):
    with pytest.raises(KeyError, match="unknown excitation"):
        frf(lateral_model(vehicle), [1.0], {"bogie3.y": 1.0}, ["carbody_centre"])


def test_response_helpers_match_frf(vehicle):
    from model.carbody import carbody_point
    from model.response import lateral_frf, vertical_frf

    eq = [make_equipment()]
    fr = np.linspace(0.5, 15, 50)
    lat = lateral_frf(vehicle, eq, fr, bogies={1: 1.0, 2: 1.0})
    assert list(lat) == ["carbody_centre", "carbody_at_converter", "equipment_converter"]
    ref = frf(
        lateral_model(vehicle, eq), fr, {"bogie1.y": 1.0, "bogie2.y": 1.0}, ["equipment_converter"]
    )
    np.testing.assert_allclose(lat["equipment_converter"], ref[:, 0])
    pt = vertical_frf(vehicle, eq, fr, outputs=[carbody_point(vehicle, 12.0, "vertical")])
    full = vertical_frf(vehicle, eq, fr)
    np.testing.assert_allclose(pt["point0"], full["carbody_at_converter"])
