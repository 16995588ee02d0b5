"""Benchmark of the vehicle model: FRF and time simulation against plain numpy baselines.

Run as ``python bench/bench_model.py``. Prints, for each case, our time, the
baseline's time measured in the same run, and their ratio (ours / baseline;
below 1 is faster), plus the largest difference between the two results.

1. FRF of the vertical model with 3 equipment and 3 vertical modes at 2000
   frequencies: ``model.frf.frf`` (one eigendecomposition, then a sum over
   poles) against one batched ``numpy.linalg.solve`` of ``K - w^2 M + i w C``.
2. 60 s of simulation at 2 kHz:
   (a) the lateral model (linear): ``model.timeresp.linear_response``
   (exact discretisation, modal recursions in ``lfilter``) against a plain
   Python loop ``x = Ad x + B0 w[k] + B1 w[k+1]`` with the same matrices;
   (b) the vertical model with nonlinear Hertz wheelsets:
   ``model.timeresp.hertz_response`` (vectorised fixed point, stepper
   fallback) against the plain explicit stepper (``method="step"``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from model.excitation import HuntingSpec, broadband_motion, hunting_motion  # noqa: E402
from model.frf import frf  # noqa: E402
from model.lateral import lateral_model  # noqa: E402
from model.params import EquipmentParams, ModeParams, VehicleParams  # noqa: E402
from model.seed import example_converter, example_vehicle  # noqa: E402
from model.timeresp import Inputs, discretize, hertz_response, linear_response  # noqa: E402
from model.track import irregularity_profile  # noqa: E402
from model.vertical import vertical_model  # noqa: E402


def vehicle() -> VehicleParams:
    modes = (
        ModeParams("b1", "vertical", 1, 10.0, 0.02),
        ModeParams("b2", "vertical", 2, 18.0, 0.02),
        ModeParams("b3", "vertical", 3, 27.0, 0.02),
        ModeParams("diamond", "lateral", 1, 8.5, 0.03),
    )
    return example_vehicle(modes=modes)


def equipment() -> list[EquipmentParams]:
    return [
        example_converter(name=n, mass_kg=m, position_m=x, length_m=2.5)
        for n, m, x in (
            ("converter", 3155.0, 9.0),
            ("trafo", 4000.0, 13.0),
            ("battery", 1400.0, 20.0),
        )
    ]


def timed(fn, repeat: int = 1):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def report(name: str, ours: float, base: float, diff: float) -> None:
    print(
        f"{name:<48s} ours {ours * 1e3:9.1f} ms   baseline {base * 1e3:9.1f} ms   "
        f"ratio {ours / base:6.3f}   max rel diff {diff:.1e}"
    )


def bench_frf() -> None:
    model = vertical_model(vehicle(), equipment())
    assert model.n_dofs == 10 + 2 * 3 + 3
    freqs = np.linspace(0.1, 50.0, 2000)
    exc = {f"track{j}.z": 1.0 for j in range(1, 5)}
    outs = ["carbody_centre", "equipment_converter", "equipment_trafo", "equipment_battery"]
    rq, ru = model.rows(outs)
    u = np.ones(4)

    def baseline():
        w = 2 * np.pi * freqs
        dyn = model.K - w[:, None, None] ** 2 * model.M + 1j * w[:, None, None] * model.C
        rhs = (model.Ku @ u)[None, :] + 1j * w[:, None] * (model.Cu @ u)[None, :]
        return np.linalg.solve(dyn, rhs[..., None])[..., 0] @ rq.T + ru @ u

    t_base, h_base = timed(baseline, 5)
    t_ours, h_ours = timed(lambda: frf(model, freqs, exc, outs), 5)
    report(
        "FRF vertical, 3 equipment, 3 modes, 2000 f",
        t_ours,
        t_base,
        float(np.max(np.abs(h_ours - h_base)) / np.max(np.abs(h_base))),
    )


def lateral_inputs(model, fs: float, n: int) -> Inputs:
    t = np.arange(n) / fs
    rng = np.random.default_rng(0)
    cols = []
    for b in (1, 2):
        m = broadband_motion(n, fs, 0.5, (0.5, 20.0), rng) + hunting_motion(
            t, HuntingSpec(10, 40, 7.6, 9.0, b), 0.3 * b
        )
        cols.append(m)
    stack = lambda k: np.stack([getattr(m, k) for m in cols], axis=1)  # noqa: E731
    return Inputs(stack("d"), stack("v"), stack("a"), np.zeros((n, len(model.forces))))


def bench_lateral(fs: float = 2000.0, duration: float = 60.0) -> None:
    model = lateral_model(vehicle(), equipment())
    n = round(fs * duration)
    inp = lateral_inputs(model, fs, n)
    outs = ["carbody_centre", "equipment_converter"]
    rq, ru = model.rows(outs)

    def baseline():
        d = discretize(model, 1 / fs)
        w = np.hstack([inp.u, inp.udot, inp.f])
        x = np.zeros(d.Ad.shape[0])
        y = np.zeros((n, len(outs)))
        nd = model.n_dofs
        for k in range(n - 1):
            x = d.Ad @ x + d.B0 @ w[k] + d.B1 @ w[k + 1]
            y[k + 1] = rq @ x[:nd]
        return y + inp.u @ ru.T

    t_base, y_base = timed(baseline)
    t_ours, (y_ours, _) = timed(lambda: linear_response(model, 1 / fs, inp, outs))
    report(
        "60 s at 2 kHz, lateral model (linear)",
        t_ours,
        t_base,
        float(np.max(np.abs(y_ours - y_base)) / np.max(np.abs(y_base))),
    )


def bench_vertical(fs: float = 2000.0, duration: float = 60.0) -> None:
    model = vertical_model(vehicle(), equipment())
    n = round(fs * duration)
    v = 250 / 3.6
    t = np.arange(n) / fs
    prof = irregularity_profile(v * duration + 40.0, v / fs / 2, np.random.default_rng(1))
    grid = np.arange(prof.size) * (v / fs / 2)
    xw = np.array(vehicle().wheelset_x)
    fade = np.clip(t / 2.0, 0.0, 1.0)
    u = np.stack([fade * np.interp(v * t + (xw[-1] - x) + 5.0, grid, prof) for x in xw], axis=1)
    ud = np.gradient(u, 1 / fs, axis=0)
    inp = Inputs(u, ud, np.gradient(ud, 1 / fs, axis=0), np.zeros((n, len(model.forces))))
    outs = ["carbody_centre", "equipment_trafo", "wheelset1"]
    t_base, (_, a_base, _) = timed(lambda: hertz_response(model, 1 / fs, inp, outs, method="step"))
    t_ours, (_, a_ours, _) = timed(lambda: hertz_response(model, 1 / fs, inp, outs))
    report(
        "60 s at 2 kHz, vertical model (Hertz contact)",
        t_ours,
        t_base,
        float(np.max(np.abs(a_ours - a_base)) / np.max(np.abs(a_base))),
    )


def main() -> None:
    print(f"railvib model benchmark (numpy {np.__version__})")
    bench_frf()
    bench_lateral()
    bench_vertical()


if __name__ == "__main__":
    main()
