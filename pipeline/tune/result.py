"""``tune.json``: per equipment and direction, the current, optimum, robust and rule mounts.

Each mount gives its frequency (Hz), damping ratio, total stiffness and
stiffness per mount (N/mm, ``k = m (2 pi f)^2``), and the predicted indices:
the pooled weighted floor rms (m/s^2) and per floor channel its weighted rms,
``nmv_term`` (``6 a_w``: this direction's term of EN 12299's ``N_MV = 6
sqrt(a_x^2 + a_y^2 + a_z^2)``, with the rms of the stationary prediction
standing for the 95th percentile of the 5 s values) and Sperling's ``Wz``
(:func:`sperling_from_psd`); the equipment's rms acceleration (m/s^2); the
mount's rms and peak (:data:`~pipeline.tune.search.PEAK_FACTOR` x rms)
relative displacement (mm). The **improvement** is ``1 - rms(mount) /
rms(current)`` in %, with its range over the scenarios and the current
mount's own 95 % intervals (the identification's uncertainty propagated; the
excitation's estimation error is not included).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from model.design import design_equipment
from model.params import EquipmentParams
from model.tune import predict_mounts
from pipeline.analysis.comfort import SPERLING_BAND_HZ, SPERLING_WINDOW_S, sperling_factor
from pipeline.tune.cases import Case
from pipeline.tune.search import (
    PEAK_FACTOR,
    WEIGHTING,
    ZETA_RANGE,
    Limits,
    Predictor,
    binding,
    contour,
    limits,
    on_grid,
    optimise,
)


def sperling_from_psd(
    freqs_hz: np.ndarray, psd: np.ndarray, direction: str, window_s: float = SPERLING_WINDOW_S
) -> float:
    """Expected Sperling ``Wz`` of a stationary Gaussian acceleration with one-sided PSD ``psd``.

    The 5 s window's amplitude spectrum ``a_k`` (cm/s^2) at ``f_k = k / T`` in
    0.5-40 Hz (within the PSD's frequencies) has ``E[a_k^2] = 2 S(f_k) / T``
    and, Rayleigh-distributed, ``E[a_k^3] = (3 sqrt(pi) / 4) E[a_k^2]^1.5``;
    ``Wz = (sum 0.896^10 E[a_k^3] F(f_k) / f_k)^0.1`` (leakage ignored).
    """
    lo = max(SPERLING_BAND_HZ[0], float(freqs_hz[0]))
    hi = min(SPERLING_BAND_HZ[1], float(freqs_hz[-1]))
    fk = np.arange(math.ceil(lo * window_s), math.floor(hi * window_s) + 1) / window_s
    if fk.size == 0:
        return math.nan
    m2 = 2.0 * np.interp(fk, freqs_hz, psd) / window_s * 1e4  # (cm/s^2)^2
    a3 = 0.75 * math.sqrt(math.pi) * m2**1.5
    return float(np.sum(0.896**10 * a3 * sperling_factor(fk, direction) / fk) ** 0.1)


def _channel_sperling(pred: Predictor, f: float, z: float) -> dict[str, float]:
    """Each floor channel's expected Sperling Wz for the mount ``(f, z)``, identified model."""
    out: dict[str, list] = {}
    for c, split in zip(pred.cases, pred.splits[0], strict=True):
        w2 = np.ones((len(c.floor), c.freqs_hz.size))
        p = predict_mounts(split, c.freqs_hz, c.csd, w2, np.array([f]), np.array([z]), True)
        for j, fl in enumerate(c.floor):
            wz = sperling_from_psd(c.freqs_hz, p.floor_psd[0, :, j], pred.direction)
            out.setdefault(fl["channel"], []).append((c.duration_s, wz))
    return {k: sum(d * w for d, w in v) / sum(d for d, _ in v) for k, v in out.items()}


def mount_entry(pred: Predictor, f: float, z: float, mount_count: int | None) -> dict:
    """One mount's parameters and predicted indices (identified model; module docstring)."""
    pooled = pred(np.array([f]), np.array([z]), [0])
    k = pred.mass_kg * (2 * math.pi * f) ** 2
    wz = _channel_sperling(pred, f, z)
    floor = [
        {
            "channel": ch,
            "weighted_rms_ms2": math.sqrt(ms[0, 0]),
            "nmv_term": 6.0 * math.sqrt(ms[0, 0]),
            "sperling_wz": wz.get(ch),
        }
        for ch, ms in pooled.channel_ms.items()
    ]
    stroke = float(pooled.stroke_rms[0, 0])
    return {
        "frequency_hz": f,
        "damping_ratio": z,
        "stiffness_n_per_mm": k / 1000.0,
        "stiffness_per_mount_n_per_mm": k / 1000.0 / mount_count if mount_count else None,
        "floor_weighted_rms_ms2": float(pooled.floor_rms[0, 0]),
        "nmv_term": 6.0 * float(pooled.floor_rms[0, 0]),
        "floor": floor,
        "equipment_rms_ms2": float(pooled.equipment_rms[0, 0]),
        "stroke_rms_mm": 1000.0 * stroke,
        "stroke_peak_mm": 1000.0 * PEAK_FACTOR * stroke,
    }


def current_mount(cases: Sequence[Case]) -> tuple[tuple[float, float], tuple[tuple, tuple]]:
    """The current mount pooled over the runs: duration-weighted identified values and intervals.

    An interval bound is pooled only when every run has it (else None: unbounded).
    """
    t = sum(c.duration_s for c in cases)

    def mean(vals: list) -> float | None:
        if any(v is None for v in vals):
            return None
        return sum(c.duration_s * v for c, v in zip(cases, vals, strict=True)) / t

    f0 = mean([c.current[0] for c in cases])
    z0 = mean([c.current[1] for c in cases])
    ci = tuple(tuple(mean([c.current_ci[i][j] for c in cases]) for j in range(2)) for i in range(2))
    return (f0, z0), ci


def improvement(
    pred: Predictor, current: tuple, current_ci: tuple, f: float, z: float
) -> tuple[float, list[float]]:
    """``(improvement %, [low, high] %)`` of mount ``(f, z)`` over the current one (module docstring).

    The current mount's corners: frequency x damping interval bounds; an
    interval with a null bound is not varied (the other one still is).
    """
    f0, z0 = current
    (flo, fhi), (zlo, zhi) = current_ci
    fs = [f0] if flo is None or fhi is None else [flo, fhi]  # an unbounded interval: not varied
    zs = [z0] if zlo is None or zhi is None else [zlo, zhi]
    cur = [(f0, z0)] + [(a, b) for a in fs for b in zs if (a, b) != (f0, z0)]
    new = pred(np.array([f]), np.array([z])).floor_rms[:, 0]
    base = pred(np.array([c[0] for c in cur]), np.array([c[1] for c in cur]))
    ratios = [1.0 - new[s] / base.floor_rms[s, 0] for s in range(pred.n_scen)]
    ratios += [1.0 - new[0] / base.floor_rms[0, j] for j in range(1, len(cur))]
    centre = 1.0 - new[0] / base.floor_rms[0, 0]
    return 100.0 * centre, [100.0 * min(ratios), 100.0 * max(ratios)]


def _rule(design, cases: Sequence[Case], direction: str, current_z: float) -> dict:
    """The seed's rule for the equipment's type: frequency and damping, or what is missing."""
    if design.type in ("B", "C") and design.direction != direction:
        return {"missing": f"type {design.type}'s rule applies in its design direction"}
    if design.type == "B":
        if design.den_hartog_frequency_hz is None:
            return {"missing": "type B without a car-body mode: no Den Hartog tuning"}
        return {
            "rule": "Den Hartog on the identified design mode (type B)",
            "frequency_hz": design.den_hartog_frequency_hz,
            "damping_ratio": design.den_hartog_damping_ratio,
        }
    if design.type == "C":
        hunt = [(c.duration_s, c.hunting_hz) for c in cases if c.hunting_hz]
        if not hunt:
            return {"missing": "no hunting frequency identified (too little hunting)"}
        f = sum(d * h for d, h in hunt) / sum(d for d, _ in hunt)
        return {"rule": "the hunting frequency (type C)", "frequency_hz": f, "damping_ratio": None}
    return {
        "rule": f"type {design.type} recommended frequency",
        "frequency_hz": design.recommended_frequency_hz,
        "damping_ratio": current_z,
    }


def tune_entry(
    cases: Sequence[Case],
    eq: EquipmentParams,
    direction: str,
    lim_cfg: dict,
    robust: bool = True,
) -> dict:
    """The ``tune.json`` entry of equipment ``eq`` in ``direction`` pooled over ``cases``.

    ``robust=False`` leaves the robust optimum out (``{"missing": ...}``: the
    reports' quicker form; ``railvib tune`` computes it).
    """
    pred = Predictor(cases, eq.name, direction)
    first = cases[0]
    sc = first.scenarios[0]
    current_eq = next(e for e in sc.equipment if e.name == eq.name)
    design = design_equipment(sc.vehicle, current_eq)
    lim = limits(design.design_range_hz, direction, lim_cfg)
    count = lim_cfg.get("mount_count")
    (f0, z0), ci = current_mount(cases)
    out = {
        "equipment": eq.name,
        "direction": direction,
        "runs": [c.run for c in cases],
        "type": design.type,
        "theory": design.theory,
        "weighting": WEIGHTING[direction],
        "limits": _limits_json(lim),
        "current": mount_entry(pred, f0, z0, count),
    }
    at_grid = on_grid(pred, lim, robust)  # one batched solve for the contour and both searches
    out["contour"] = contour(at_grid, lim)
    for key, minimax in (("optimum", False), ("robust", True)):
        if minimax and not robust:
            out[key] = {"missing": "not computed here (railvib tune computes it)"}
            continue
        f, z, val = optimise(pred, lim, minimax, at_grid)
        if not math.isfinite(val):
            out[key] = {"missing": "no mount within the limits (stroke exceeded everywhere)"}
            continue
        entry = mount_entry(pred, f, z, count)
        every = pred(np.array([f]), np.array([z]))  # all scenarios
        # the stroke the search held: the identified model's, or the worst scenario's (minimax)
        stroke = float(every.stroke_rms.max()) if minimax else entry["stroke_rms_mm"] / 1000.0
        entry["binding"] = binding(f, z, stroke, lim)
        entry["worst_case_floor_rms_ms2"] = float(every.floor_rms.max())
        entry["improvement_pct"], entry["improvement_ci_pct"] = improvement(
            pred, (f0, z0), ci, f, z
        )
        out[key] = entry
    rule = _rule(design, cases, direction, z0)
    if "frequency_hz" in rule:
        z_rule = rule["damping_ratio"] if rule["damping_ratio"] is not None else ZETA_RANGE[0]
        rule.update(mount_entry(pred, rule["frequency_hz"], z_rule, count))
        rule["improvement_pct"], rule["improvement_ci_pct"] = improvement(
            pred, (f0, z0), ci, rule["frequency_hz"], z_rule
        )
    out["rule"] = rule
    out["scenarios"] = [s.label for s in first.scenarios]
    out["assumed"] = sorted({a for c in cases for a in c.assumed})
    return out


def _limits_json(lim: Limits) -> dict:
    return {
        "frequency_hz": [lim.f_lo, lim.f_hi],
        "frequency_low_from": lim.f_lo_from,
        "frequency_high_from": lim.f_hi_from,
        "damping_ratio": [lim.z_lo, lim.z_hi],
        "stroke_mm": lim.stroke_m * 1000.0 if lim.stroke_m is not None else None,
    }
