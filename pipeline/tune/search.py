"""The mount search: pooled prediction over runs and scenarios, grid and local optimisation.

**Objective**: the car body's weighted floor rms, ``sqrt(sum_r T_r ms_r /
sum_r T_r)`` over the runs ``r`` (``T_r`` the record's duration, ``ms_r``
the mean over its floor channels of the weighted mean square: Wd lateral, Wb
vertical, the EN 12299 floor weightings). The **optimum** minimises it for
the identified model; the **robust optimum** minimises its largest value over
the scenarios (:mod:`pipeline.tune.cases`: the corners of the modes' 95 %
intervals), a minimax design.

**Limits**: the mount frequency within the equipment's design range (types
A-D, :func:`model.design.design_equipment`; an open upper bound is taken as
twice the lower one), vertically at least the frequency of the largest
static deflection (``max_static_deflection_mm``, 10 mm: 4.98 Hz); damping
ratio within :data:`ZETA_RANGE`; with ``mount_stroke_mm`` the peak relative
displacement (:data:`PEAK_FACTOR` x rms, the larger mount line, in every
scenario the objective looks at) at most the stroke. **Search**: a
:data:`GRID` grid (geometric in both), then Nelder-Mead from its best
feasible point in ``(log f, log zeta)`` within the bounds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from model.carbody import carbody_point
from model.tune import (
    MountSplit,
    mount_base,
    mount_split,
    predict_mounts,
    static_deflection_min_hz,
)
from pipeline.analysis.weighting import weighting_response
from pipeline.tune.cases import Case

#: searched mount damping ratios (1 %: the seed's "undamped" absorber; 30 %: stiff rubber)
ZETA_RANGE = (0.01, 0.30)
#: grid points in frequency and damping
GRID = (33, 12)
#: peak over rms of the mount's relative displacement (Gaussian: exceeded 0.3 % of the time)
PEAK_FACTOR = 3.0
#: floor weighting by direction (EN 12299 floor: Wd lateral, Wb vertical)
WEIGHTING = {"lateral": "Wd", "vertical": "Wb"}
#: a result within this fraction of a bound is said to bind there
BIND_TOL = 0.005


@dataclass(frozen=True)
class Limits:
    """Search bounds: frequency (Hz) and damping ratio, the stroke (m, None: not checked)."""

    f_lo: float
    f_hi: float
    z_lo: float
    z_hi: float
    stroke_m: float | None
    f_lo_from: str
    f_hi_from: str


def limits(
    design_range: Sequence[float | None], direction: str, lim: dict, zeta=ZETA_RANGE
) -> Limits:
    """The :class:`Limits` of an equipment from its design range and ``frame_csd.npz`` limits."""
    lo, hi = float(design_range[0]), design_range[1]
    hi_from = "design range"
    if hi is None:
        hi, hi_from = 2.0 * lo, "twice the open design range's lower bound"
    lo_from = "design range"
    if direction == "vertical":
        f_static = static_deflection_min_hz(lim["max_static_deflection_mm"] / 1000.0)
        if f_static > lo:
            lo, lo_from = f_static, f"static deflection {lim['max_static_deflection_mm']:g} mm"
    stroke = lim.get("mount_stroke_mm")
    return Limits(
        lo, max(float(hi), lo), *zeta, stroke / 1000.0 if stroke else None, lo_from, hi_from
    )


@dataclass(frozen=True)
class Pooled:
    """Predictions of candidate mounts, pooled over runs, per scenario.

    ``floor_rms``, ``equipment_rms`` (m/s^2) and ``stroke_rms`` (m) are ``(n_scen, nk)``;
    ``channel_ms`` maps a floor channel to its ``(n_scen, nk)`` pooled weighted mean square.
    """

    floor_rms: np.ndarray
    equipment_rms: np.ndarray
    stroke_rms: np.ndarray
    channel_ms: dict[str, np.ndarray]


class Predictor:
    """The pooled prediction of one equipment and direction over the runs' cases."""

    def __init__(self, cases: Sequence[Case], name: str, direction: str) -> None:
        self.cases, self.name, self.direction = list(cases), name, direction
        self.n_scen = max(len(c.scenarios) for c in self.cases)
        self.splits: list[list[MountSplit]] = [
            [self._split(c, min(s, len(c.scenarios) - 1)) for c in self.cases]
            for s in range(self.n_scen)
        ]
        self.bases = [
            [mount_base(sp, c.freqs_hz) for sp, c in zip(row, self.cases, strict=True)]
            for row in self.splits
        ]
        w = WEIGHTING[direction]
        self.weights2 = [np.abs(weighting_response(w, c.freqs_hz)) ** 2 for c in self.cases]
        self.mass_kg = self.splits[0][0].mass_kg

    def _split(self, c: Case, s: int) -> MountSplit:
        sc = c.scenarios[s]
        floor = [carbody_point(sc.vehicle, f["position_m"], self.direction) for f in c.floor]
        return mount_split(sc.vehicle, sc.equipment, self.direction, self.name, c.inputs, floor)

    def __call__(self, freq_hz: np.ndarray, zeta: np.ndarray, scen: Sequence[int] | None = None):
        """:class:`Pooled` of candidates ``(freq_hz, zeta)`` for scenarios ``scen`` (default all)."""
        scen = range(self.n_scen) if scen is None else scen
        total = sum(c.duration_s for c in self.cases)
        rows = {"floor": [], "eq": [], "stroke": []}
        chans: dict[str, list] = {}
        for s in scen:
            fl, eq, st = 0.0, 0.0, 0.0
            per: dict[str, list] = {}
            parts = zip(self.cases, self.splits[s], self.bases[s], self.weights2, strict=True)
            for c, split, base, w2 in parts:
                w2 = np.tile(w2, (len(c.floor), 1))
                p = predict_mounts(split, c.freqs_hz, c.csd, w2, freq_hz, zeta, base=base)
                share = c.duration_s / total
                fl = fl + share * p.floor_ms.mean(axis=1)
                eq = eq + share * p.equipment_ms
                st = np.maximum(st, p.stroke_ms)
                for j, f in enumerate(c.floor):
                    per.setdefault(f["channel"], []).append((c.duration_s, p.floor_ms[:, j]))
            rows["floor"].append(np.sqrt(fl))
            rows["eq"].append(np.sqrt(eq))
            rows["stroke"].append(np.sqrt(st))
            for ch, parts in per.items():
                t = sum(d for d, _ in parts)
                chans.setdefault(ch, []).append(sum(d * m for d, m in parts) / t)
        return Pooled(
            np.array(rows["floor"]),
            np.array(rows["eq"]),
            np.array(rows["stroke"]),
            {k: np.array(v) for k, v in chans.items()},
        )


def _objective(pooled: Pooled, lim: Limits) -> np.ndarray:
    """Largest floor rms over the scenarios asked for; inf where the stroke is exceeded."""
    obj = pooled.floor_rms.max(axis=0)
    if lim.stroke_m is not None:
        over = PEAK_FACTOR * pooled.stroke_rms.max(axis=0) > lim.stroke_m
        obj = np.where(over, np.inf, obj)
    return obj


def grid(lim: Limits) -> tuple[np.ndarray, np.ndarray]:
    """The search grid's frequencies (Hz) and damping ratios (geometric, :data:`GRID`)."""
    return np.geomspace(lim.f_lo, lim.f_hi, GRID[0]), np.geomspace(lim.z_lo, lim.z_hi, GRID[1])


def on_grid(pred: Predictor, lim: Limits, robust: bool) -> Pooled:
    """:class:`Pooled` over the search grid (frequency-major), all scenarios or the identified one."""
    fg, zg = grid(lim)
    ff, zz = (a.ravel() for a in np.meshgrid(fg, zg, indexing="ij"))
    return pred(ff, zz, None if robust else [0])


def contour(pooled: Pooled, lim: Limits) -> dict:
    """The identified model's floor rms over the search grid (``[damping][frequency]``).

    ``pooled``: :func:`on_grid`'s (its first scenario is the identified model).
    """
    fg, zg = grid(lim)
    rms = pooled.floor_rms[0].reshape(fg.size, zg.size).T
    return {"frequency_hz": fg, "damping_ratio": zg, "floor_weighted_rms_ms2": rms}


def optimise(
    pred: Predictor, lim: Limits, robust: bool, at_grid: Pooled
) -> tuple[float, float, float]:
    """``(frequency_hz, damping_ratio, objective)`` of the optimum (``robust``: minimax).

    ``at_grid``: :func:`on_grid`'s prediction, with every scenario when ``robust``
    (else only its first, the identified model, is used).
    """
    from scipy.optimize import minimize

    scen = None if robust else [0]
    fg, zg = grid(lim)
    ff, zz = (a.ravel() for a in np.meshgrid(fg, zg, indexing="ij"))
    obj = _objective(at_grid if robust else _first(at_grid), lim)
    best = int(np.argmin(obj))
    if not math.isfinite(obj[best]):
        return math.nan, math.nan, math.inf
    bounds = [(math.log(lim.f_lo), math.log(lim.f_hi)), (math.log(lim.z_lo), math.log(lim.z_hi))]

    def fun(x: np.ndarray) -> float:
        f, z = np.exp(np.clip(x, [b[0] for b in bounds], [b[1] for b in bounds]))
        return float(_objective(pred(np.array([f]), np.array([z]), scen), lim)[0])

    x0 = np.log([ff[best], zz[best]])
    res = minimize(
        fun, x0, method="Nelder-Mead", bounds=bounds, options={"xatol": 1e-4, "fatol": 1e-9}
    )
    x = res.x if res.fun <= obj[best] else x0
    f, z = np.exp(np.clip(x, [b[0] for b in bounds], [b[1] for b in bounds]))
    return float(f), float(z), float(min(res.fun, obj[best]))


def _first(pooled: Pooled) -> Pooled:
    """The identified model's row of a :class:`Pooled`."""
    return Pooled(
        pooled.floor_rms[:1],
        pooled.equipment_rms[:1],
        pooled.stroke_rms[:1],
        {k: v[:1] for k, v in pooled.channel_ms.items()},
    )


def binding(f: float, z: float, stroke_rms_m: float, lim: Limits) -> list[str]:
    """The limits the mount ``(f, z)`` sits on (within :data:`BIND_TOL`)."""
    out = []
    if f <= lim.f_lo * (1 + BIND_TOL):
        out.append(f"frequency >= {lim.f_lo:.3g} Hz ({lim.f_lo_from})")
    if f >= lim.f_hi * (1 - BIND_TOL):
        out.append(f"frequency <= {lim.f_hi:.3g} Hz ({lim.f_hi_from})")
    if z <= lim.z_lo * (1 + BIND_TOL):
        out.append(f"damping ratio >= {lim.z_lo:g}")
    if z >= lim.z_hi * (1 - BIND_TOL):
        out.append(f"damping ratio <= {lim.z_hi:g}")
    if lim.stroke_m is not None and PEAK_FACTOR * stroke_rms_m >= lim.stroke_m * (1 - 0.02):
        out.append(f"stroke: peak relative displacement <= {lim.stroke_m * 1000:g} mm")
    return out
