"""Frequency response of a :class:`~model.assembly.LinearModel`, vectorised over frequency.

For a harmonic excitation ``u = U e^{i w t}`` (prescribed displacements) and
``f = F0 e^{i w t}`` (forces), the DOFs respond with

    Q(w) = (K - w^2 M + i w C)^{-1} [(Ku + i w Cu) U + F F0]

and an output point ``p = Rq q + Ru u`` with ``P(w) = Rq Q + Ru U``. The
``e^{+i w t}`` convention fixes the sign of every phase: a positive phase means
the output *leads* the excitation. Two evaluations give the same numbers:

- ``"modal"``: one eigendecomposition of the first-order system, then a sum
  over poles per frequency (``O(n_freq * 2n * n_out)``, the default);
- ``"direct"``: one batched complex solve per frequency (``O(n_freq n^3)``),
  used automatically when the eigenvectors are ill-conditioned.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np

from .assembly import LinearModel, Point, state_matrix

Quantity = Literal["displacement", "velocity", "acceleration"]
_POWER = {"displacement": 0, "velocity": 1, "acceleration": 2}
#: Eigenvector condition number above which "auto" switches to the direct solve.
MAX_CONDITION = 1e8


def _rhs(model: LinearModel, u: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(b0, b1)`` with the generalised force ``b0 + i w b1``."""
    return model.Ku @ u + model.F @ f, model.Cu @ u


def frf_direct(
    model: LinearModel,
    freqs_hz: np.ndarray,
    u: np.ndarray,
    f: np.ndarray,
    rq: np.ndarray,
    ru: np.ndarray,
) -> np.ndarray:
    """Displacement response ``(n_freq, n_out)`` by batched solves (see module docstring)."""
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    b0, b1 = _rhs(model, u, f)
    dyn = (
        model.K[None]
        - (w**2)[:, None, None] * model.M[None]
        + 1j * w[:, None, None] * model.C[None]
    )
    rhs = b0[None, :] + 1j * w[:, None] * b1[None, :]
    q = np.linalg.solve(dyn, rhs[..., None])[..., 0]
    return q @ rq.T + (ru @ u)[None, :]


def _modal_parts(model: LinearModel, u: np.ndarray, f: np.ndarray, rq: np.ndarray):
    """Poles, output-mapped eigenvectors and modal loads; ``None`` if ill-conditioned."""
    n = model.n_dofs
    lam, vec = np.linalg.eig(state_matrix(model))
    if np.linalg.cond(vec) > MAX_CONDITION:
        return None
    b0, b1 = _rhs(model, u, f)
    zeros = np.zeros(n, dtype=complex)
    loads = np.stack(
        [np.concatenate([zeros, np.linalg.solve(model.M, b)]) for b in (b0, b1)], axis=1
    )
    g = np.linalg.solve(vec, loads)  # (2n, 2): modal loads of b0 and b1
    return lam, rq @ vec[:n], g


def frf_modal(
    model: LinearModel,
    freqs_hz: np.ndarray,
    u: np.ndarray,
    f: np.ndarray,
    rq: np.ndarray,
    ru: np.ndarray,
) -> np.ndarray | None:
    """Displacement response ``(n_freq, n_out)`` as a sum over poles; ``None`` if ill-conditioned."""
    parts = _modal_parts(model, u, f, rq)
    if parts is None:
        return None
    lam, cv, g = parts
    s = 2j * np.pi * np.asarray(freqs_hz, dtype=float)
    weights = (g[None, :, 0] + s[:, None] * g[None, :, 1]) / (s[:, None] - lam[None, :])
    # einsum, not BLAS: a threaded zgemv on these small shapes costs 20x more on a busy machine
    return np.einsum("fk,ok->fo", weights, cv) + (ru @ u)[None, :]


def frf(
    model: LinearModel,
    freqs_hz: np.ndarray | Sequence[float],
    excitation: Mapping[str, complex],
    outputs: Sequence[str | Point],
    *,
    quantity: Quantity = "displacement",
    method: Literal["auto", "modal", "direct"] = "auto",
) -> np.ndarray:
    """Complex frequency response of output points to a harmonic excitation.

    Parameters
    ----------
    model : LinearModel
        The model (e.g. from :func:`model.vertical.vertical_model`).
    freqs_hz : array_like
        Frequencies, Hz.
    excitation : mapping
        Complex amplitude of each excited input (m) or force (N) by name, e.g.
        ``{"bogie1.y": 1.0}`` or all four ``track<j>.z`` set to 1.
    outputs : sequence of str or Point
        Output point names (``model.points``) or points.
    quantity : {"displacement", "velocity", "acceleration"}
        Output quantity; velocity and acceleration are ``(i w)`` and ``-w^2`` times
        the displacement (m/s, m/s^2 per unit excitation).
    method : {"auto", "modal", "direct"}
        Evaluation (module docstring); ``"auto"`` is modal unless ill-conditioned.

    Returns
    -------
    numpy.ndarray
        ``(n_freq, n_out)`` complex responses per unit excitation (m/m for a
        displacement input: the contract's "output displacement over input
        displacement"), phase positive when the output leads.
    """
    freqs = np.asarray(freqs_hz, dtype=float)
    u, f = model.input_vector(excitation)
    rq, ru = model.rows(outputs)
    h = None
    if method in ("auto", "modal"):
        h = frf_modal(model, freqs, u, f, rq, ru)
        if h is None and method == "modal":
            raise np.linalg.LinAlgError("eigenvectors are ill-conditioned; use method='direct'")
    if h is None:
        h = frf_direct(model, freqs, u, f, rq, ru)
    return h * (2j * np.pi * freqs[:, None]) ** _POWER[quantity]


def magnitude_phase(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(|h|, phase in degrees in (-180, 180])`` of a complex response."""
    phase = np.degrees(np.angle(h))
    phase = np.where(phase <= -180.0, phase + 360.0, phase)
    return np.abs(h), phase


def excitation_vector(model: LinearModel, name: str) -> dict[str, float]:
    """The contract's named excitations as input amplitudes.

    ``wheelsets-in-phase`` (vertical: unit displacement under all four
    wheelsets), ``bogie1`` / ``bogie2`` (lateral: unit displacement of that
    bogie frame).
    """
    if name == "wheelsets-in-phase":
        names = [f"track{j}.z" for j in range(1, 5)]
    elif name in ("bogie1", "bogie2"):
        names = [f"{name}.y"]
    else:
        raise ValueError(f"excitation={name!r} must be wheelsets-in-phase, bogie1 or bogie2")
    missing = [n for n in names if n not in model.inputs]
    if missing:
        raise ValueError(
            f"excitation={name!r} needs input(s) {missing}, which this model does not have"
        )
    return {n: 1.0 for n in names}


def contract_outputs(model: LinearModel, equipment_names: Sequence[str]) -> list[str]:
    """The contract's output points: ``carbody_centre``, then per equipment the car body at it and it."""
    out = ["carbody_centre"]
    out += [f"carbody_at_{n}" for n in equipment_names]
    out += [f"equipment_{n}" for n in equipment_names]
    return [o for o in out if o in model.points]
