"""Time response of a :class:`~model.assembly.LinearModel`: exact discretisation and stepping.

Choices (for speed without loss of accuracy):

- The linear part is discretised *exactly* for inputs that vary linearly
  between samples (first-order hold, matrix exponential of the augmented
  system, as ``scipy.signal.lsim`` does); inputs held over a step (zero-order
  hold) are supported for forces computed inside a stepper.
- The recursion ``x[k+1] = Ad x[k] + h[k]`` is run in the eigenbasis of ``Ad``,
  where it decouples into first-order complex recursions evaluated with
  ``scipy.signal.lfilter`` (compiled loop), i.e. no Python loop over time;
  a plain loop is the fallback when the eigenvectors are ill-conditioned.
- The nonlinear Hertz contacts (:class:`~model.assembly.HertzContact`) are
  linearised about their preload inside ``K``; :func:`hertz_response` steps
  the exact discrete linear system in a small loop and applies the nonlinear
  *residual* force (``P_lin - P_hertz``, loss of contact included) as a
  zero-order-hold force, explicitly. The step must resolve the contact
  resonance (``w_c dt`` well below 2; ~0.25 at 5 kHz). Only the residual is
  recorded in the loop; the full response is then recomputed vectorised.

State ``x = [q, q']``; input vector ``w = [u, u', f]`` (prescribed displacements,
their velocities, forces).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

from .assembly import LinearModel, Point, state_matrix

MAX_CONDITION = 1e8


@dataclass(frozen=True)
class Discrete:
    """``x[k+1] = Ad x[k] + B0 w[k] + B1 w[k+1] + Bz z[k]`` at step ``dt`` (s)."""

    Ad: np.ndarray
    B0: np.ndarray
    B1: np.ndarray
    Bz: np.ndarray
    dt: float


def input_matrix(model: LinearModel, columns: np.ndarray) -> np.ndarray:
    """``[0; M^-1 columns]``: first-order input matrix of generalised-force columns."""
    n = model.n_dofs
    return np.vstack([np.zeros((n, columns.shape[1])), np.linalg.solve(model.M, columns)])


def discretize(model: LinearModel, dt: float, zoh_forces: Sequence[str] = ()) -> Discrete:
    """Exact discretisation: FOH for ``w = [u, u', f]``, ZOH for the forces named in ``zoh_forces``.

    Forces listed in ``zoh_forces`` are removed from ``w``'s force block only in
    the sense that their FOH columns are not used by :func:`linear_response`
    when a ZOH input ``z`` is given for them.
    """
    a = state_matrix(model)
    b = input_matrix(model, np.hstack([model.Ku, model.Cu, model.F]))
    idx = [model.forces.index(name) for name in zoh_forces]
    bz = input_matrix(model, model.F[:, idx]) if idx else np.zeros((a.shape[0], 0))
    ns, m, mz = a.shape[0], b.shape[1], bz.shape[1]
    big = np.zeros((ns + 2 * m + mz, ns + 2 * m + mz))
    big[:ns, :ns] = a * dt
    big[:ns, ns : ns + m] = b * dt
    big[ns : ns + m, ns + m : ns + 2 * m] = np.eye(m)
    big[:ns, ns + 2 * m :] = bz * dt
    e = expm(big)
    ad, g1, g2, gz = (
        e[:ns, :ns],
        e[:ns, ns : ns + m],
        e[:ns, ns + m : ns + 2 * m],
        e[:ns, ns + 2 * m :],
    )
    return Discrete(ad, g1 - g2, g2, gz, dt)


class Propagator:
    """Runs ``x[k+1] = Ad x[k] + B v[k]`` from rest in the eigenbasis of ``Ad``.

    The recursion decouples into first-order complex recursions, evaluated with
    ``scipy.signal.lfilter``; only one of each complex-conjugate pair is
    computed. ``ok`` is False when ``Ad``'s eigenvectors are ill-conditioned
    (use :func:`propagate_loop` then).
    """

    def __init__(self, ad: np.ndarray) -> None:
        lam, vec = np.linalg.eig(ad)
        self.ok = bool(np.linalg.cond(vec) <= MAX_CONDITION)
        keep = lam.imag >= 0  # conjugate partners give the conjugate recursion
        self.lam, self.vec = lam[keep], vec[:, keep]
        self.weight = np.where(np.abs(lam[keep].imag) > 0, 2.0, 1.0)
        self.vinv = np.linalg.inv(vec)[keep] if self.ok else None

    def outputs(self, b: np.ndarray, v: np.ndarray, c: np.ndarray) -> np.ndarray:
        """``c x[k]`` ``(N, n_out)`` for ``x[k+1] = Ad x[k] + b v[k]``, ``v`` ``(N, m)``."""
        hz = (self.vinv @ b) @ np.ascontiguousarray(v[:-1].T, dtype=complex)  # (modes, N-1)
        z = np.zeros((hz.shape[0], v.shape[0]), dtype=complex)
        for i, li in enumerate(self.lam):
            z[i, 1:] = lfilter([1.0], [1.0, -li], hz[i])
        cv = (c @ self.vec) * self.weight
        return (cv @ z).real.T


def propagate(ad: np.ndarray, h: np.ndarray) -> np.ndarray:
    """States of ``x[k+1] = Ad x[k] + h[k]`` from ``x[0] = 0``: ``(N, ns)`` for ``h`` ``(N, ns)``.

    ``h[N-1]`` is unused. Uses :class:`Propagator`, or a plain loop when ``Ad``'s
    eigenvectors are ill-conditioned.
    """
    prop = Propagator(ad)
    if not prop.ok:
        return propagate_loop(ad, h)
    eye = np.eye(ad.shape[0])
    return prop.outputs(eye, h, eye)


def propagate_loop(ad: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Reference implementation of :func:`propagate` with a Python loop."""
    x = np.zeros_like(h, dtype=float)
    for k in range(h.shape[0] - 1):
        x[k + 1] = ad @ x[k] + h[k]
    return x


def _output_rows(model: LinearModel, rq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State rows of the output displacements ``[Rq, 0]`` and accelerations ``Rq M^-1 [-K, -C]``."""
    minv = np.linalg.solve(model.M, np.eye(model.n_dofs))
    disp = np.hstack([rq, np.zeros_like(rq)])
    acc = rq @ minv @ np.hstack([-model.K, -model.C])
    return disp, acc, rq @ minv


def _outputs(
    model, prop, ad, h, inputs: Inputs, f: np.ndarray, rq, ru
) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and acceleration of output rows, propagating only those rows."""
    disp_rows, acc_rows, rq_minv = _output_rows(model, rq)
    rows = np.vstack([disp_rows, acc_rows])
    if prop is not None and prop.ok:
        y = prop.outputs(np.eye(ad.shape[0]), h, rows)
    else:
        y = propagate_loop(ad, h) @ rows.T
    k = rq.shape[0]
    gen = inputs.u @ model.Ku.T + inputs.udot @ model.Cu.T + f @ model.F.T
    disp = y[:, :k] + inputs.u @ ru.T
    acc = y[:, k:] + gen @ rq_minv.T + inputs.uddot @ ru.T
    return disp, acc


@dataclass(frozen=True)
class Inputs:
    """Input histories at ``N`` samples: ``u``, ``udot``, ``uddot`` ``(N, p)``, ``f`` ``(N, nf)``."""

    u: np.ndarray
    udot: np.ndarray
    uddot: np.ndarray
    f: np.ndarray

    @staticmethod
    def zeros(model: LinearModel, n: int) -> Inputs:
        """All-zero inputs of ``n`` samples."""
        p, nf = len(model.inputs), len(model.forces)
        return Inputs(np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, nf)))


def linear_response(
    model: LinearModel,
    dt: float,
    inputs: Inputs,
    outputs: Sequence[str | Point],
    *,
    disc: Discrete | None = None,
    zoh: np.ndarray | None = None,
    zoh_forces: Sequence[str] = (),
    prop: Propagator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Response from rest: ``(displacement, acceleration)`` of ``outputs``, each ``(N, n_out)``.

    Parameters
    ----------
    model : LinearModel
        The model.
    dt : float
        Sample interval, s.
    inputs : Inputs
        Prescribed displacements (m), velocities (m/s), accelerations (m/s^2) and
        forces (N), linear between samples.
    outputs : sequence of str or Point
        Output points (m, m/s^2 in the returned arrays).
    disc : Discrete, optional
        A :func:`discretize` result for ``dt`` and ``zoh_forces`` (computed when absent).
    zoh, zoh_forces : optional
        ``(N, mz)`` forces held over each step, and the names of the forces they
        act as (in addition to ``inputs.f``).
    prop : Propagator, optional
        A :class:`Propagator` of ``disc.Ad`` to reuse.
    """
    disc = disc or discretize(model, dt, zoh_forces)
    w = np.hstack([inputs.u, inputs.udot, inputs.f])
    h = np.zeros((w.shape[0], disc.Ad.shape[0]))
    h[:-1] = w[:-1] @ disc.B0.T + w[1:] @ disc.B1.T
    f = inputs.f
    if zoh is not None:
        h += zoh @ disc.Bz.T
        f = f.copy()
        f[:, [model.forces.index(nm) for nm in zoh_forces]] += zoh
    rq, ru = model.rows(outputs)
    return _outputs(model, prop or Propagator(disc.Ad), disc.Ad, h, inputs, f, rq, ru)


@dataclass(frozen=True)
class _Contacts:
    """Vectorised constants of a model's Hertz contacts."""

    cg: np.ndarray  # (nc, 2n) gap rows over the state
    ru: np.ndarray  # (nc, p) gap rows over the inputs
    d0: np.ndarray
    p0: np.ndarray
    k: np.ndarray
    scale: np.ndarray

    @staticmethod
    def of(model: LinearModel) -> _Contacts:
        cs = model.contacts
        rq, ru = model.rows([c.gap for c in cs])
        return _Contacts(
            np.hstack([rq, np.zeros_like(rq)]),
            ru,
            np.array([c.static_compression_m for c in cs]),
            np.array([c.preload_n for c in cs]),
            np.array([c.stiffness_n_per_m for c in cs]),
            np.array([c.wheels / c.g_const**1.5 for c in cs]),
        )

    def residual(self, gap: np.ndarray) -> np.ndarray:
        """Linearised minus Hertz force on the wheelset (N, down positive) at ``gap`` (m)."""
        d = np.maximum(self.d0 + gap, 0.0)
        return self.k * gap - self.scale * d * np.sqrt(d) + self.p0


def _residual_loop(disc: Discrete, h: np.ndarray, gap_u: np.ndarray, con: _Contacts) -> np.ndarray:
    """Step the discrete system and return the contact residual forces ``(N, nc)``, N."""
    ad, bz, cg = disc.Ad, disc.Bz, con.cg
    k, d0, p0, scale = con.k, con.d0, con.p0, con.scale
    x = np.zeros(ad.shape[0])
    r = np.zeros((h.shape[0], cg.shape[0]))
    for i in range(h.shape[0] - 1):
        gap = cg @ x + gap_u[i]
        ri = k * gap - scale * np.maximum(d0 + gap, 0.0) ** 1.5 + p0
        r[i] = ri
        x = ad @ x + h[i] + bz @ ri
    r[-1] = con.residual(cg @ x + gap_u[-1])
    return r


def _residual_picard(disc, prop, h, gap_u, con, max_iter, tol_n, memory=4) -> np.ndarray | None:
    """Fixed point of the same discrete equations by whole-record iteration, or None.

    ``gap = gap_lin + G r`` with ``G`` the (strictly causal) gap response to the
    residual; solves ``r = R(gap_lin + G r)`` by Anderson-accelerated fixed-point
    iteration (``memory`` previous iterates) until the change is below ``tol_n`` (N).
    Returns None when the iteration stops contracting (loss of contact, impacts).
    """
    eye = np.eye(disc.Ad.shape[0])
    gap_lin = prop.outputs(eye, h, con.cg) + gap_u
    g_map = lambda r: con.residual(gap_lin + prop.outputs(disc.Bz, r, con.cg))  # noqa: E731
    r = con.residual(gap_lin)
    hist_f, hist_g, last_f, last_g = [], [], None, None
    best = np.inf
    for _ in range(max_iter):
        g = g_map(r)
        f = g - r
        change = float(np.max(np.abs(f), initial=0.0))
        if change < tol_n:
            return g
        if not np.isfinite(change) or change > 10 * best:
            return None
        best = min(best, change)
        if last_f is not None:
            hist_f.append((f - last_f).ravel())
            hist_g.append((g - last_g).ravel())
            hist_f, hist_g = hist_f[-memory:], hist_g[-memory:]
        last_f, last_g = f, g
        if hist_f:
            df = np.stack(hist_f, axis=1)
            gamma = np.linalg.lstsq(df, f.ravel(), rcond=None)[0]
            r = g - (np.stack(hist_g, axis=1) @ gamma).reshape(g.shape)
        else:
            r = g
    return None


def hertz_response(
    model: LinearModel,
    dt: float,
    inputs: Inputs,
    outputs: Sequence[str | Point],
    *,
    method: str = "auto",
    max_iter: int = 30,
    tol_n: float = 0.01,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Response with the nonlinear Hertz contacts: ``(displacement, acceleration, residual)``.

    The discrete equations ``x[k+1] = Ad x[k] + h[k] + Bz r[k]``,
    ``r[k] = R(gap(x[k]))`` are solved either by stepping (``method="step"``, a
    small Python loop) or, with ``"auto"``, first by whole-record fixed-point
    iteration (vectorised, Anderson-accelerated, to ``tol_n`` newtons; converges in a few
    iterations while the contact stays near its preload) with the stepper as
    the fallback (loss of contact, strong nonlinearity). ``residual`` ``(N, nc)``
    is the nonlinear correction force on each wheelset (N, down positive); the
    contact is lost where ``static compression + gap <= 0``. The contact force
    inputs of ``inputs.f`` must be zero (they carry the residual).
    """
    if method not in ("auto", "step", "picard"):
        raise ValueError(f"{method=} must be 'auto', 'step' or 'picard'")
    names = [c.force_name for c in model.contacts]
    disc = discretize(model, dt, zoh_forces=names)
    w = np.hstack([inputs.u, inputs.udot, inputs.f])
    h = np.zeros((w.shape[0], disc.Ad.shape[0]))
    h[:-1] = w[:-1] @ disc.B0.T + w[1:] @ disc.B1.T
    con = _Contacts.of(model)
    gap_u = inputs.u @ con.ru.T
    r, prop = None, Propagator(disc.Ad)
    if method != "step":
        if prop.ok:
            r = _residual_picard(disc, prop, h, gap_u, con, max_iter, tol_n)
        if r is None and method == "picard":
            raise RuntimeError("fixed-point iteration of the Hertz contacts did not converge")
    if r is None:
        r = _residual_loop(disc, h, gap_u, con)
    disp, acc = linear_response(
        model, dt, inputs, outputs, disc=disc, zoh=r, zoh_forces=names, prop=prop
    )
    return disp, acc, r
