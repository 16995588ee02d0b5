"""The assembled vertical model against the seed's Eq. 1-20 written out for N = 1, m = 1.

The reference below is a direct transcription of the equations of motion (with
errata 3-4: L_w half the wheelbase, L_b half the bogie-centre distance, arms
about the car-body centre, a point moves ``z + (x - x_ref) theta``), coded as a
generalised-force function and linearised by unit perturbations. It shares no
code with ``model.assembly`` except the beam's mode shape.
"""

from __future__ import annotations

import numpy as np
import pytest
from model_kit import make_equipment

from model.beam import mode_shape
from model.frf import frf
from model.vertical import hertz_constant, static_wheelset_loads, vertical_model

G0 = 9.80665


def seed_forces(v, eq, mode, z, zd, zt, ztd):
    """Right-hand sides of Eq. 1-8, 16-20 (forces, N; moments, N m) at state (z, zd)."""
    zc, thc, q, zb1, thb1, zb2, thb2, zw1, zw2, zw3, zw4, ze, the = z
    d = dict(
        zip(
            [
                "zc",
                "thc",
                "q",
                "zb1",
                "thb1",
                "zb2",
                "thb2",
                "zw1",
                "zw2",
                "zw3",
                "zw4",
                "ze",
                "the",
            ],
            zd,
            strict=True,
        )
    )
    L, Lw, Lb = v.carbody_length_m, v.wheelbase_m / 2, v.bogie_centre_distance_m / 2
    x1, x2 = L / 2 - Lb, L / 2 + Lb
    kp, cp = v.primary_vertical_stiffness_n_per_m, v.primary_vertical_damping_ns_per_m
    ks, cs = v.secondary_vertical_stiffness_n_per_m, v.secondary_vertical_damping_ns_per_m
    Y = lambda x: float(mode_shape(mode.order, x, L))  # noqa: E731
    zx = lambda x: zc + (x - L / 2) * thc + Y(x) * q  # noqa: E731  Eq. 14
    zxd = lambda x: d["zc"] + (x - L / 2) * d["thc"] + Y(x) * d["q"]  # noqa: E731
    # Eq. 12: air-spring forces on the car body
    Fs = [
        -ks * (zx(x1) - zb1) - cs * (zxd(x1) - d["zb1"]),
        -ks * (zx(x2) - zb2) - cs * (zxd(x2) - d["zb2"]),
    ]
    # Eq. 13: mount forces on the car body at the front/back mount lines
    ke, ce = eq.vertical_stiffness_n_per_m / 2, eq.damping("vertical") / 2
    xm = [eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2]
    Fe = [
        -ke * (zx(x) - ze - (x - eq.position_m) * the)
        - ce * (zxd(x) - d["ze"] - (x - eq.position_m) * d["the"])
        for x in xm
    ]
    w = 2 * np.pi * mode.frequency_hz
    mc = v.carbody_mass_kg
    f = np.zeros(13)
    f[0] = sum(Fs) + sum(Fe)  # Eq. 17
    f[1] = (
        Fs[0] * (x1 - L / 2)
        + Fs[1] * (x2 - L / 2)
        + sum(F * (x - L / 2) for F, x in zip(Fe, xm, strict=True))
    )  # Eq. 18
    f[2] = mc * (
        Y(x1) * Fs[0] / mc
        + Y(x2) * Fs[1] / mc
        + sum(Y(x) * F / mc for F, x in zip(Fe, xm, strict=True))
        - 2 * mode.damping_ratio * w * d["q"]
        - w**2 * q
    )  # Eq. 16 times m_c
    # Eq. 1-4 (bogie 1: wheelsets 1, 2 at x_b -+ L_w, so the pitch arm signs follow z + (x - x_b) theta)
    for i, (zb, thb, za, zb_, Fsj) in enumerate(
        [(zb1, thb1, zw1, zw2, Fs[0]), (zb2, thb2, zw3, zw4, Fs[1])]
    ):
        zbd, thbd = d[f"zb{i + 1}"], d[f"thb{i + 1}"]
        zad, zbd_ = d[f"zw{2 * i + 1}"], d[f"zw{2 * i + 2}"]
        f[3 + 2 * i] = -cp * (2 * zbd - zad - zbd_) - kp * (2 * zb - za - zb_) - Fsj
        f[4 + 2 * i] = -cp * Lw * (2 * Lw * thbd + zad - zbd_) - kp * Lw * (2 * Lw * thb + za - zb_)
    # Eq. 5-8 with Eq. 9 linearised about the static wheel load: 2 p_j -> k_H (z_w - z_t)
    loads = static_wheelset_loads(v, [eq])
    G = hertz_constant(v.wheel_radius_m)
    for j in range(4):
        zb, thb = (zb1, thb1) if j < 2 else (zb2, thb2)
        zbd, thbd = (d["zb1"], d["thb1"]) if j < 2 else (d["zb2"], d["thb2"])
        sgn = -1.0 if j % 2 == 0 else 1.0  # leading wheelset of each bogie at x_b - L_w
        zw, zwd = z[7 + j], zd[7 + j]
        k_h = 2 * 1.5 * (loads[j] / 2) ** (1 / 3) / G  # d(2p)/d(delta) = 3 P0^(1/3) / G
        f[7 + j] = (
            -cp * (zwd - zbd - sgn * Lw * thbd)
            - kp * (zw - zb - sgn * Lw * thb)
            - k_h * (zw - zt[j])
        )
    f[11] = -sum(Fe)  # Eq. 19
    f[12] = -sum(F * (x - eq.position_m) for F, x in zip(Fe, xm, strict=True))  # Eq. 20
    return f


def seed_matrices(v, eq, mode):
    n = 13
    z0, t0 = np.zeros(n), np.zeros(4)
    K = np.column_stack([-seed_forces(v, eq, mode, e, z0, t0, t0) for e in np.eye(n)])
    C = np.column_stack([-seed_forces(v, eq, mode, z0, e, t0, t0) for e in np.eye(n)])
    Ku = np.column_stack([seed_forces(v, eq, mode, z0, z0, e, t0) for e in np.eye(4)])
    M = np.diag(
        [
            v.carbody_mass_kg,
            v.pitch_inertia,
            v.carbody_mass_kg,
            v.bogie_mass_kg,
            v.bogie_pitch_inertia_kg_m2,
        ]
        * 1
        + [v.bogie_mass_kg, v.bogie_pitch_inertia_kg_m2]
        + [v.wheelset_mass_kg] * 4
        + [eq.mass_kg, eq.pitch_inertia]
    )
    return M, C, K, Ku


@pytest.fixture
def case(vehicle):
    eq = make_equipment(x=9.0, damping_ratio=0.15)
    mode = vehicle.modes_in("vertical")[0]
    return vehicle, eq, mode


def test_eigenvalues_match_seed_equations(case):
    v, eq, mode = case
    M, C, K, _ = seed_matrices(v, eq, mode)
    model = vertical_model(v, [eq])
    assert model.n_dofs == 13
    n = 13
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    ref = np.sort_complex(np.linalg.eigvals(A))
    from model.assembly import state_matrix

    got = np.sort_complex(np.linalg.eigvals(state_matrix(model)))
    np.testing.assert_allclose(np.abs(got), np.abs(ref), rtol=1e-9)
    np.testing.assert_allclose(got.real, ref.real, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_frf_matches_seed_equations(case):
    v, eq, mode = case
    M, C, K, Ku = seed_matrices(v, eq, mode)
    freqs = np.linspace(0.3, 40.0, 400)
    w = 2 * np.pi * freqs
    u = np.ones(4)
    q = np.linalg.solve(
        K[None] - w[:, None, None] ** 2 * M + 1j * w[:, None, None] * C, (Ku @ u)[None, :, None]
    )[..., 0]
    L = v.carbody_length_m
    Yc, Ye = mode_shape(1, L / 2, L), mode_shape(1, eq.position_m, L)
    ref_centre = q[:, 0] + Yc * q[:, 2]
    ref_at_eq = q[:, 0] + (eq.position_m - L / 2) * q[:, 1] + Ye * q[:, 2]
    model = vertical_model(v, [eq])
    h = frf(
        model,
        freqs,
        {f"track{j}.z": 1.0 for j in range(1, 5)},
        ["carbody_centre", "carbody_at_converter", "equipment_converter"],
    )
    np.testing.assert_allclose(h[:, 0], ref_centre, rtol=1e-7)
    np.testing.assert_allclose(h[:, 1], ref_at_eq, rtol=1e-7)
    np.testing.assert_allclose(h[:, 2], q[:, 11], rtol=1e-7)


def test_static_loads_sum_to_weight(case):
    v, eq, _ = case
    loads = static_wheelset_loads(v, [eq])
    total = (v.carbody_mass_kg + eq.mass_kg + 2 * v.bogie_mass_kg + 4 * v.wheelset_mass_kg) * G0
    assert sum(loads) == pytest.approx(total, rel=1e-12)
    assert loads[0] > loads[2]  # equipment forward of the centre loads bogie 1 more
