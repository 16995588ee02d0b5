"""Mount tuning: the car body's predicted response as a function of one equipment's mount.

The identified car body with its equipment on the secondary suspension
(:func:`model.lateral.carbody_on_frames`, the bogie frames as prescribed
inputs) is linear in the tuned equipment's total mount stiffness ``k`` (N/m)
and damping ``c`` (N s/m): ``K = K0 + k P``, ``C = C0 + c P`` with ``P`` the
pattern of its two mount lines (half of ``k`` and ``c`` on each line), of
low rank ``r`` (2 for a rigid equipment's two lines). For every candidate
``(k, c)`` the responses to each bogie frame follow per frequency from one
``n x n`` solve shared by all candidates and an ``r x r`` one each (the
Woodbury identity, :func:`_responses`), and driven by the measured frame
cross-spectral matrix ``S_in`` (``S_cd = mean(conj(X_c) X_d)``,
acceleration, (m/s^2)^2/Hz) they give each output's PSD ``S_a = sum_cd conj(h_ac) h_ad S_cd``
(:func:`model.identify.predicted_csd`'s convention). Responses of a
displacement input are m/m, the same as (m/s^2)/(m/s^2), so the outputs are
accelerations; the mounts' relative displacement is the relative
acceleration divided by ``w^2``.

Outputs: the car-body floor points asked for (weighted by the caller's
``|W(f)|^2``), the equipment's centre of gravity (unweighted acceleration),
and the relative displacement car body minus equipment at each mount line
(the larger of the two lines' mean squares). A frequency ``f_n`` and damping
ratio ``zeta`` of the mount are ``k = m (2 pi f_n)^2`` and ``c = 2 zeta
sqrt(k m)`` with ``m`` the equipment's total mass (the mount convention of
:mod:`model.params`). Viscous mounts only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .assembly import Point
from .carbody import carbody_point, equipment_body
from .lateral import carbody_on_frames
from .params import Direction, EquipmentParams, VehicleParams

#: candidate mounts solved at once (bounds the batched arrays' memory)
CHUNK = 64


@dataclass(frozen=True)
class MountSplit:
    """The model with one equipment's mount factored out (module docstring).

    Attributes
    ----------
    M, K0, C0, P : numpy.ndarray
        ``(n, n)`` mass, stiffness and damping without the tuned mount, and the
        mount's pattern (per N/m of stiffness or N s/m of damping).
    B0, B1 : numpy.ndarray
        ``(n, q)`` input coupling: generalised force ``(B0 + i w B1) u``.
    rq, ru : numpy.ndarray
        ``(n_out, n)`` and ``(n_out, q)`` output rows (floor points, the
        equipment, the two mount lines' relative displacement).
    n_floor : int
        Number of floor outputs (the first rows).
    mass_kg : float
        Total mass of the tuned equipment, kg.
    """

    M: np.ndarray
    K0: np.ndarray
    C0: np.ndarray
    P: np.ndarray
    B0: np.ndarray
    B1: np.ndarray
    rq: np.ndarray
    ru: np.ndarray
    n_floor: int
    mass_kg: float


@dataclass(frozen=True)
class MountPrediction:
    """Predicted responses of candidate mounts (one row per candidate).

    Attributes
    ----------
    floor_ms : numpy.ndarray
        ``(nk, n_floor)`` weighted mean square acceleration of each floor point, (m/s^2)^2.
    equipment_ms : numpy.ndarray
        ``(nk,)`` mean square acceleration of the equipment's centre of gravity, (m/s^2)^2.
    stroke_ms : numpy.ndarray
        ``(nk,)`` mean square relative displacement car body - equipment, the
        larger of the two mount lines, m^2.
    floor_psd : numpy.ndarray or None
        ``(nk, nf, n_floor)`` unweighted floor acceleration PSDs, (m/s^2)^2/Hz (on request).
    """

    floor_ms: np.ndarray
    equipment_ms: np.ndarray
    stroke_ms: np.ndarray
    floor_psd: np.ndarray | None = None


def tuned(eq: EquipmentParams, direction: Direction) -> EquipmentParams:
    """Check that ``eq`` has a mount to tune in ``direction``; return it."""
    if eq.rigid:
        raise ValueError(f"equipment {eq.name!r} is rigidly fastened: no mount to tune")
    return eq


def mount_split(
    vehicle: VehicleParams,
    equipment: Sequence[EquipmentParams],
    direction: Direction,
    name: str,
    inputs: Sequence[str],
    floor: Sequence[Point],
) -> MountSplit:
    """Factor equipment ``name``'s mount out of the frame-input model of ``direction``.

    Parameters
    ----------
    vehicle, equipment
        The (identified) model parameters; the other equipment keep their mounts.
    direction : {"lateral", "vertical"}
        Direction of the model and of the tuned mount.
    name : str
        The equipment to tune.
    inputs : sequence of str
        The model inputs driven, in the order of the cross-spectral matrix
        (``bogie1.y``, ``bogie2.y`` or ``.z``).
    floor : sequence of Point
        Car-body floor points (e.g. :func:`model.carbody.carbody_point`).
    """
    eq = tuned(next(e for e in equipment if e.name == name), direction)
    k = eq.stiffness(direction)
    model = carbody_on_frames(vehicle, equipment, direction)
    f_n = eq.nominal_frequency_hz(direction)
    stiffer = [
        e.with_frequency(f_n * math.sqrt(2.0), direction) if e.name == name else e
        for e in equipment
    ]
    p = (carbody_on_frames(vehicle, stiffer, direction).K - model.K) / k
    bare = [replace(e, damping_ratio=0.0) if e.name == name else e for e in equipment]
    c0 = carbody_on_frames(vehicle, bare, direction).C
    body = equipment_body(eq, direction)
    lines = [
        carbody_point(vehicle, x, direction) - body.point(x)
        for x in (eq.position_m - eq.length_m / 2, eq.position_m + eq.length_m / 2)
    ]
    outputs = [*floor, model.points[f"equipment_{name}"], *lines]
    idx = [model.inputs.index(n) for n in inputs]
    rq, ru = model.rows(outputs)
    return MountSplit(
        M=model.M,
        K0=model.K - k * p,
        C0=c0,
        P=p,
        B0=model.Ku[:, idx],
        B1=model.Cu[:, idx],
        rq=rq,
        ru=ru[:, idx],
        n_floor=len(floor),
        mass_kg=eq.total_mass_kg,
    )


def mount_values(
    mass_kg: float, frequency_hz: np.ndarray, damping_ratio: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(k, c)``: total stiffness ``m (2 pi f)^2`` (N/m) and damping ``2 zeta sqrt(k m)`` (N s/m)."""
    k = mass_kg * (2 * np.pi * np.asarray(frequency_hz, dtype=float)) ** 2
    return k, 2.0 * np.asarray(damping_ratio, dtype=float) * np.sqrt(k * mass_kg)


def _low_rank(p: np.ndarray, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """``(U, lam)`` with ``P = U diag(lam) U^T`` (symmetric ``P``; eigenvalues below ``rtol`` dropped)."""
    lam, vec = np.linalg.eigh(0.5 * (p + p.T))
    keep = np.abs(lam) > rtol * max(float(np.abs(lam).max()), 1e-300)
    return vec[:, keep], lam[keep]


def mount_base(split: MountSplit, freqs_hz: np.ndarray) -> tuple[np.ndarray, ...]:
    """The candidate-independent part of :func:`predict_mounts` at ``freqs_hz`` (Hz).

    Pass it to :func:`predict_mounts` as ``base`` to skip its ``n x n`` solves
    when the same split and frequencies are evaluated repeatedly (a search).

    ``(o_r, o_u, lr, lu)``: outputs of ``A_R`` and ``A_U`` (``(nf, n_out, q)``,
    ``(nf, n_out, r)``), ``L U^T A_R`` and ``L U^T A_U`` (``(nf, r, q)``, ``(nf, r, r)``).
    """
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    u, lam = _low_rank(split.P)
    base = split.K0[None] - (w**2)[:, None, None] * split.M[None] + 1j * w[:, None, None] * split.C0
    rhs = split.B0[None] + 1j * w[:, None, None] * split.B1[None]
    q = rhs.shape[2]
    a = np.linalg.solve(base, np.concatenate([rhs, np.broadcast_to(u, (w.size, *u.shape))], 2))
    lt = lam[None, :, None] * np.einsum("nr,fnx->frx", u, a)  # L U^T [A_R, A_U]
    out = np.einsum("on,fnx->fox", split.rq, a)
    return out[:, :, :q] + split.ru[None], out[:, :, q:], lt[:, :, :q], lt[:, :, q:]


def _responses(base: tuple[np.ndarray, ...], w: np.ndarray, k: np.ndarray, c: np.ndarray):
    """``(nk, nf, n_out, q)`` responses of candidates ``k``, ``c`` (``base``: :func:`mount_base` at ``w``).

    The mount is a low-rank change of the dynamic stiffness: with ``D0 =
    K0 - w^2 M + i w C0``, ``P = U L U^T`` and ``s = k + i w c``, the
    Woodbury identity gives ``(D0 + s P)^-1 R = A_R - s A_U (I + s L U^T
    A_U)^-1 L U^T A_R`` with ``A_X = D0^-1 X``: one ``n x n`` solve per
    frequency for all candidates, then an ``r x r`` one each (``r = rank P``).
    """
    o_r, o_u, lr, lu = base
    s = k[:, None] + 1j * w[None, :] * c[:, None]  # (nk, nf)
    small = np.eye(lu.shape[1])[None, None] + s[..., None, None] * lu[None]
    y = np.linalg.solve(small, np.broadcast_to(lr, (k.size, *lr.shape)))  # (nk, nf, r, q)
    h = np.empty((k.size, *o_r.shape), dtype=complex)
    for j in range(o_r.shape[2]):  # r, q are 1-4: elementwise sums beat batched tiny products
        corr = sum(o_u[None, :, :, i] * y[:, :, i, j, None] for i in range(y.shape[2]))
        h[..., j] = o_r[None, :, :, j] - s[..., None] * corr
    return h


def predict_mounts(
    split: MountSplit,
    freqs_hz: np.ndarray,
    s_in: np.ndarray,
    floor_weight2: np.ndarray,
    frequency_hz: np.ndarray,
    damping_ratio: np.ndarray,
    keep_psd: bool = False,
    base: tuple[np.ndarray, ...] | None = None,
) -> MountPrediction:
    """Predicted responses of candidate mounts driven by the frame cross-spectral matrix.

    Parameters
    ----------
    split : MountSplit
        From :func:`mount_split`.
    freqs_hz : numpy.ndarray
        ``(nf,)`` equally spaced frequencies of ``s_in``, Hz (> 0).
    s_in : numpy.ndarray
        ``(nf, q, q)`` one-sided frame acceleration cross-spectral matrix, (m/s^2)^2/Hz.
    floor_weight2 : numpy.ndarray
        ``(n_floor, nf)`` squared weighting magnitude ``|W(f)|^2`` of each floor output.
    frequency_hz, damping_ratio : numpy.ndarray
        ``(nk,)`` candidate mount frequencies (Hz) and damping ratios.
    keep_psd : bool
        Also return the unweighted floor PSDs.
    base : tuple, optional
        :func:`mount_base` of ``split`` at ``freqs_hz`` (computed here when None).
    """
    f = np.asarray(freqs_hz, dtype=float)
    w, df = 2 * np.pi * f, float(f[1] - f[0]) if f.size > 1 else 1.0
    k, c = mount_values(split.mass_kg, np.atleast_1d(frequency_hz), np.atleast_1d(damping_ratio))
    nfl = split.n_floor
    parts = []
    base = mount_base(split, f) if base is None else base
    for i in range(0, k.size, CHUNK):
        h = _responses(base, w, k[i : i + CHUNK], c[i : i + CHUNK])
        q = range(h.shape[3])
        parts.append(
            sum(
                (np.conj(h[..., c]) * h[..., d] * s_in[None, :, c, d, None]).real
                for c in q
                for d in q
            )
        )
    psd = np.concatenate(parts, axis=0)  # (nk, nf, n_out), (m/s^2)^2/Hz
    floor_ms = np.einsum("kfa,af->ka", psd[:, :, :nfl], floor_weight2) * df
    stroke = psd[:, :, nfl + 1 :] / (w[None, :, None] ** 4)
    return MountPrediction(
        floor_ms=floor_ms,
        equipment_ms=psd[:, :, nfl].sum(axis=1) * df,
        stroke_ms=stroke.sum(axis=1).max(axis=1) * df,
        floor_psd=psd[:, :, :nfl] if keep_psd else None,
    )


def static_deflection_min_hz(max_deflection_m: float, g: float = 9.80665) -> float:
    """Lowest vertical mount frequency whose static deflection ``g / (2 pi f)^2`` is at most ``max_deflection_m``, Hz."""
    return math.sqrt(g / max_deflection_m) / (2 * math.pi)
