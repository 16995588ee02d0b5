"""Benchmark of the analysis lane: cost per hour of data, relative to one sosfiltfilt pass.

Run ``python bench/bench_analysis.py [--minutes M] [--repeat R]``. It builds a
seeded synthetic run at the analysis rate (two bogie frames with hunting
episodes, car-body floor in three directions at the converter, the
converter, speed and position), times :func:`pipeline.analysis.stage.analyse_run`
and, in the same process, one ``sosfiltfilt`` pass (the default 0.5-15 Hz
4th-order Butterworth band-pass) over the same acceleration channels, and
prints the analysis cost in seconds per hour of data and as a ratio to the
filter pass. Best of ``--repeat`` runs for both.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from railvib_testkit import DIAMOND, config_tables  # noqa: E402

from model.seed import example_converter, example_vehicle  # noqa: E402
from pipeline.analysis.stage import analyse_run  # noqa: E402
from pipeline.config import Config, parse_config  # noqa: E402
from pipeline.dsp.filters import bandpass_sos  # noqa: E402
from pipeline.types import Channel, Run  # noqa: E402

FS = 500.0


def make_config() -> Config:
    diamond = replace(DIAMOND, damping_ratio=0.05)
    tables = config_tables(example_vehicle(modes=(diamond,)), (example_converter(),))
    return parse_config({**tables, "analysis": {"hunting": {"criterion": "both"}}})


def make_run(minutes: float, seed: int = 0) -> Run:
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * FS)
    t = np.arange(n) / FS
    noise = signal.butter(2, [0.5, 40.0], btype="bandpass", fs=FS, output="sos")
    hunt = np.zeros(n)
    for start in np.arange(60.0, minutes * 60 - 30, 120.0):  # a 15 s episode every 2 min
        on = (t >= start) & (t < start + 15)
        hunt[on] = 11.0 * np.sin(2 * np.pi * 7.6 * (t[on] - start))

    def frame() -> np.ndarray:
        return hunt + 0.5 * rng.normal(size=n)

    cb = 0.05 * hunt + 0.3 * signal.sosfilt(noise, rng.normal(size=n))
    wn, z = 2 * np.pi * 6.8, 0.1
    bz, az = signal.bilinear([2 * z * wn, wn**2], [1, 2 * z * wn, wn**2], FS)
    kw = {"at_equipment": "converter", "position_m": 12.0}
    v = np.full(int(minutes * 60 * 10), 250 / 3.6)
    chans = [
        Channel("bf1_lat", "bogie_frame", frame(), FS, direction="lateral", bogie=1),
        Channel("bf2_lat", "bogie_frame", frame(), FS, direction="lateral", bogie=2),
        Channel("cb_lat", "car_body", cb, FS, direction="lateral", **kw),
        Channel(
            "cb_vert",
            "car_body",
            0.3 * signal.sosfilt(noise, rng.normal(size=n)),
            FS,
            direction="vertical",
            **kw,
        ),
        Channel(
            "cb_long",
            "car_body",
            0.1 * signal.sosfilt(noise, rng.normal(size=n)),
            FS,
            direction="longitudinal",
            **kw,
        ),
        Channel(
            "eq_lat",
            "equipment",
            signal.lfilter(bz, az, cb),
            FS,
            direction="lateral",
            equipment="converter",
        ),
        Channel("speed", "speed", v, 10.0),
        Channel("pos", "position", np.cumsum(v) / 10.0, 10.0),
    ]
    return Run("bench", "<synthetic>", {c.name: c for c in chans})


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="synthetic run length (min)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = make_config()
    run = make_run(args.minutes)
    accel = [c.samples for c in run if c.role != "speed" and c.role != "position"]
    sos = bandpass_sos(cfg.analysis.band_hz, FS)
    t_filt = _best(lambda: [signal.sosfiltfilt(sos, x) for x in accel], args.repeat)
    res = analyse_run(run, cfg)
    t_an = _best(lambda: analyse_run(run, cfg), args.repeat)
    hours = args.minutes / 60
    print(
        f"synthetic run: {args.minutes:g} min, {len(accel)} acceleration channels at {FS:g} Hz, "
        f"{len(res.events)} events, {res.tables['coupling'].num_rows} coupling rows"
    )
    print(f"one sosfiltfilt pass : {t_filt:8.3f} s  ({t_filt / hours:8.2f} s per hour of data)")
    print(f"analyse_run          : {t_an:8.3f} s  ({t_an / hours:8.2f} s per hour of data)")
    print(f"ratio analyse_run / sosfiltfilt pass: {t_an / t_filt:.1f}")


if __name__ == "__main__":
    main()
