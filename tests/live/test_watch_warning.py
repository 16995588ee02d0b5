"""``railvib watch`` warns from the running kinematic-mode damping before the first alarm.

The run (written here): a bogie-frame lateral response of a mode at Klingel's frequency
(280 km/h, conicity 0.15: 8.2 Hz) to white noise, its damping ratio drifting from 0.10 to
zero at 200 s and below (the bogie becoming unstable), the growing oscillation saturating at
12 m/s^2 (tanh): the peak count alarms once it has grown; the damping estimate sees it coming.
"""

from __future__ import annotations

import json
import math

import numpy as np
from railvib_testkit import channel_toml, write_config

from pipeline.commands.cli import main
from pipeline.io.mcap.writer import ArraySeries, write_mcap_run

RATE = 1000.0
V_KMH = 280.0
FN = V_KMH / 3.6 / (2 * math.pi) * math.sqrt(0.15 / (0.46 * 0.7465))
CHANNELS = channel_toml(
    "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "m/s^2", direction="lateral", bogie=1
) + channel_toml("speed", "/vehicle/odom:v", "speed", "m/s")


def _zeta(t: np.ndarray) -> np.ndarray:
    return np.maximum(0.10 * (1 - t / 200.0), -0.03)


def _drifting_run(path, duration_s: float = 240.0, seed: int = 5):
    """x'' + 2 zeta(t) w x' + w^2 x = w^2 n(t), semi-implicit Euler at 1 kHz, then saturated."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE)
    dt, w = 1 / RATE, 2 * math.pi * FN
    c = 2 * _zeta(np.arange(n) * dt) * w
    force = w * w * rng.normal(size=n)
    x = np.empty(n)
    pos = vel = 0.0
    for i in range(n):
        vel += dt * (force[i] - c[i] * vel - w * w * pos)
        pos += dt * vel
        x[i] = pos
    x *= 0.5 / x[: int(60 * RATE)].std()  # 0.5 m/s^2 rms at the start
    y = 12.0 * np.tanh(x / 12.0) + 0.1 * rng.normal(size=n)
    series = [
        ArraySeries("/bogie1/frame/accel", {"y": y}, RATE),
        ArraySeries("/vehicle/odom", {"v": np.full(int(duration_s * 10), V_KMH / 3.6)}, 10.0),
    ]
    return write_mcap_run(path, series)


def test_watch_warns_before_the_first_alarm(tmp_path, capsys):
    run = _drifting_run(tmp_path / "drift.mcap")
    cfg = write_config(tmp_path / "c.toml", CHANNELS)
    assert main(["watch", str(run), "--config", str(cfg)]) == 0
    lines = [json.loads(ln) for ln in capsys.readouterr().out.splitlines()]
    states = [ln["state"] for ln in lines]
    assert "alarm" in states and "warning" in states
    first_alarm = next(ln for ln in lines if ln["state"] == "alarm")
    warning = next(ln for ln in lines if ln["state"] == "warning")
    assert states.index("warning") < states.index("alarm")
    assert warning["t_s"] < first_alarm["t_s"] - 20.0  # well before: seconds to act
    assert warning["criterion"] == "damping" and warning["warning_damping_ratio"] == 0.05
    assert warning["damping_ratio"] < 0.05
    assert abs(warning["frequency_hz"] - FN) < 0.2
    # the true damping averaged over the estimate's window is near the level when it warns
    t = np.linspace(warning["t_start_s"], warning["t_end_s"], 200)
    assert 0.02 < float(np.mean(_zeta(t))) < 0.07


def test_one_warning_until_the_damping_recovers():
    """A damping held below the level gives one ``warning``, not one every 10 s; an estimate
    back above it re-arms the watch (the mode here at 6 Hz, no speed channel)."""
    from pipeline.config import parse_config
    from pipeline.live.damping_watch import DampingWatch

    fs, rng = 40.0, np.random.default_rng(3)

    def ambient(zeta: float) -> np.ndarray:  # 150 s of a 6 Hz mode's response to white noise
        f = np.fft.rfftfreq(int(150 * fs), 1 / fs) / 6.0
        y = np.fft.irfft(np.fft.rfft(rng.normal(size=f.size * 2 - 2)) / (1 - f**2 + 2j * zeta * f))
        return y / y.std() + 0.3 * rng.normal(size=y.size)

    low, high = ambient(0.02), ambient(0.12)
    watch = DampingWatch(parse_config({}), fs, 0.0, None, (0.46, 0.75))
    got = watch.feed(low)  # estimates at 60, 70, ..., 150 s: all about 0.02
    assert [d.state for d in got] == ["warning"]
    assert got[0].extra["damping_ratio"] < 0.05
    assert watch.feed(high) == []  # the 90 s window fills with 0.12: no warning
    assert watch.below is False
    assert [d.state for d in watch.feed(low)] == ["warning"]  # below again: a new warning


def test_the_window_starts_after_a_speed_change():
    """200 km/h (damping 0.12), then 250 km/h (0.02) from 100 s: the warning comes from 60 s
    at the new speed, not from a window straddling the step (the mode's frequency moves with
    the speed)."""
    from pipeline.config import parse_config
    from pipeline.live.damping_watch import DampingWatch
    from pipeline.live.lane import TrackTail

    fs, rng = 40.0, np.random.default_rng(8)
    r = np.fft.rfftfreq(int(100 * fs), 1 / fs) / 6.0
    y = np.concatenate(
        [
            np.fft.irfft(np.fft.rfft(rng.normal(size=4000)) / (1 - r**2 + 2j * z * r))
            for z in (0.12, 0.02)
        ]
    )
    speed = TrackTail()
    t = np.arange(0.0, 200.0, 0.1)
    speed.add(t, np.where(t < 100.0, 200.0, 250.0) / 3.6)
    got = DampingWatch(parse_config({}), fs, 0.0, speed, (0.46, 0.75)).feed(y / y.std())
    assert [d.state for d in got] == ["warning"]
    assert got[0].t_start_s >= 100.0 and got[0].t_s >= 160.0
