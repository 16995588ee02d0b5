"""The car body's higher modes above a fitted mode: their quasi-static term in its band.

Part of :mod:`model.identify` (its docstring states the conventions).

A car-body mode fitted in a band ``0.6-1.5`` x its frequency also sees the
modes above it, well below their resonances: each adds
``phi_k(x) phi_k(x_b) / (m omega_k^2)`` per unit force at the bogie ``x_b``
(a residual flexibility, nearly constant over the band). A model with the
fitted mode alone lacks it, and the fit moves the mode's frequency to make up
for the missing background (on the validation simulator's non-uniform car
body by -0.1 to -0.3 %). The next :data:`RESIDUAL_ORDERS` free-free beam
orders stand for them, at the uniform beam's frequency ratios
``(l_k / l_i)^2`` times the fitted mode's frequency; their shapes and ratios
are the uniform beam's, so their amplitude is fitted (:data:`RESIDUAL_BOUNDS`;
``carbody_modal_residual``, :func:`model.identify.modes.fit_mode`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from ..assembly import LinearModel, Point
from ..beam import free_free_roots
from ..params import ModeParams, VehicleParams

#: Higher beam orders added above a fitted mode (their quasi-static response in its band).
RESIDUAL_ORDERS = 2
#: Bounds of the residual modes' amplitude (1: the uniform beam's; 0: none).
RESIDUAL_BOUNDS = (-1.0, 4.0)


def with_residual_modes(vehicle: VehicleParams, name: str) -> VehicleParams:
    """``vehicle`` with the next :data:`RESIDUAL_ORDERS` beam orders above mode ``name`` (residual terms)."""
    mode = next(m for m in vehicle.modes if m.name == name)
    have = {m.order for m in vehicle.modes_in(mode.direction)}
    roots = free_free_roots(mode.order + RESIDUAL_ORDERS)
    extra = tuple(
        ModeParams(f"{name}_residual{k}", mode.direction, k,
                   mode.frequency_hz * (roots[k - 1] / roots[mode.order - 1]) ** 2,
                   mode.damping_ratio)
        for k in range(mode.order + 1, mode.order + RESIDUAL_ORDERS + 1)
        if k not in have
    )  # fmt: skip
    return replace(vehicle, modes=vehicle.modes + extra) if extra else vehicle


def residual_names(vehicle: VehicleParams, name: str) -> list[str]:
    """The residual modes :func:`with_residual_modes` added above mode ``name``."""
    return [m.name for m in vehicle.modes if m.name.startswith(f"{name}_residual")]


def split_mode_term(
    model: LinearModel, outputs: Sequence[str | Point], mode: str, residual: Sequence[str] = ()
) -> tuple[list[Point], list[Point], list[Point]]:
    """Each output point without the mode's (and ``residual`` modes') coordinates, the mode's
    coordinate term alone, and the ``residual`` modes' terms alone."""
    coord = f"carbody.q_{mode}"
    res = {f"carbody.q_{m}" for m in residual}
    pts = [model.points[p] if isinstance(p, str) else p for p in outputs]
    rigid = [Point({k: v for k, v in p.terms.items() if k != coord and k not in res}) for p in pts]
    modal = [Point({coord: p.terms.get(coord, 0.0)}) for p in pts]
    resid = [Point({k: v for k, v in p.terms.items() if k in res}) for p in pts]
    return rigid, modal, resid
