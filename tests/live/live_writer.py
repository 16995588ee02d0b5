"""A logger stand-in: writes a seeded multi-rate run into an MCAP file in real time (or faster).

Run as a separate process (``python tests/live/live_writer.py OUT.mcap --speed 5 ...``):
the file is written in place (no temporary name), in ``--chunk-size`` zstd
chunks, flushed after every message, with no summary or footer until the end.
``--log LOG.json`` records, every time the file grew, the wall time just after
the flush and the run time of the newest sample in the file (for latency).

Faults: ``--pause-at S --pause-s P`` (stop writing for P wall seconds at run
time S), ``--kill-at S`` (at run time S write half of the next write call, then
SIGKILL itself: killed in the middle of a chunk), ``--late-topic KEY --late-topic-at S``
(that sensor's topic, e.g. ``bf1``, is announced and written only from run time S),
``--no-footer`` (stop after the data, like a logger that lost power at the end).
For the benchmark: ``--events-every S`` (bogie 1 hunts for 4 s in every S seconds
instead of :data:`EVENTS`) and ``--wait-for PATH`` (write the header, then
wait until PATH exists before the data: a watcher started and ready first).

The run (:func:`signals`): bogie frames 1 and 2 lateral at 2 kHz, an axle box
lateral at 5 kHz, the car body lateral at 2 kHz, speed and position at 10 Hz.
Bogie 1 hunts twice (:data:`EVENTS`); bogie 2 has a near miss (:data:`NEAR_MISS`,
0.75 of the 8 m/s^2 threshold); bogie 1 takes a single impact (:data:`IMPACT`).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

import numpy as np

G = 9.80665
RATES = {"bf1": 2000.0, "bf2": 2000.0, "ab1": 5000.0, "cb": 2000.0}
TOPICS = {
    "bf1": "/bogie1/frame/accel",
    "bf2": "/bogie2/frame/accel",
    "ab1": "/bogie1/axlebox1/accel",
    "cb": "/carbody/floor/accel",
}
SPEED_TOPIC = "/vehicle/odom"
SPEED_KMH = 250.0
#: (start s, end s, frequency Hz, amplitude m/s^2) of bogie 1's hunting events
EVENTS = ((4.0, 8.0, 7.0, 11.0), (14.0, 18.0, 6.5, 12.0))
#: bogie 2: 5 s of sustained oscillation below the threshold (0.75 x 8 m/s^2)
NEAR_MISS = (5.0, 10.0, 7.0, 6.0)
#: bogie 1: a single impact at 11 s, 14 m/s^2, ringing at 9 Hz with 8 % damping
IMPACT = (11.0, 14.0, 9.0, 0.08)
BATCH_S = 0.1

CHANNELS_TOML = """
[[channels]]
name = "bf1_lat"
source = "/bogie1/frame/accel:y"
role = "bogie_frame"
direction = "lateral"
unit = "m/s^2"
bogie = 1
range = 100.0

[[channels]]
name = "bf2_lat"
source = "/bogie2/frame/accel:y"
role = "bogie_frame"
direction = "lateral"
unit = "m/s^2"
bogie = 2
range = 100.0

[[channels]]
name = "ab1_lat"
source = "/bogie1/axlebox1/accel:y"
role = "axle_box"
direction = "lateral"
unit = "m/s^2"
bogie = 1
range = 500.0

[[channels]]
name = "cb_lat"
source = "/carbody/floor/accel:y"
role = "car_body"
direction = "lateral"
unit = "m/s^2"
position_m = 12.0
range = 20.0

[[channels]]
name = "speed"
source = "/vehicle/odom:speed_kmh"
role = "speed"
unit = "km/h"

[[channels]]
name = "position"
source = "/vehicle/odom:position_km"
role = "position"
unit = "km"
"""


def _burst(
    t: np.ndarray, t0: float, t1: float, f: float, a: float, ramp: float = 0.5
) -> np.ndarray:
    env = np.clip(np.minimum(t - t0, t1 - t) / ramp, 0.0, 1.0)
    return a * env * np.sin(2 * np.pi * f * (t - t0))


def periodic_events(seconds: float, every_s: float) -> tuple:
    """Hunting of 4 s from 2 s into every ``every_s`` seconds, 6.5-7.5 Hz, 11 m/s^2."""
    n = int((seconds - 2.0) // every_s)
    return tuple(
        (2.0 + k * every_s, 6.0 + k * every_s, 6.5 + 0.1 * (k % 10), 11.0) for k in range(n)
    )


def signals(seconds: float, seed: int = 1, events: tuple = EVENTS) -> dict[str, np.ndarray]:
    """Samples of every channel (m/s^2; ``speed`` km/h, ``position`` km at 10 Hz)."""
    rng = np.random.default_rng(seed)
    out = {}
    for key, rate in RATES.items():
        t = np.arange(int(round(seconds * rate))) / rate
        x = 0.3 * rng.standard_normal(t.size)
        if key in ("bf1", "ab1"):
            for ev in events:
                x += _burst(t, *ev) * (0.6 if key == "ab1" else 1.0)
            t_i, a_i, f_i, z = IMPACT
            tau = np.clip(t - t_i, 0.0, None)
            x += np.where(t >= t_i, a_i * np.exp(-z * 2 * np.pi * f_i * tau), 0.0) * np.sin(
                2 * np.pi * f_i * tau
            )
        if key == "bf2":
            x += _burst(t, *NEAR_MISS)
        out[key] = x
    n_slow = int(round(seconds * 10))
    out["t_slow"] = np.arange(n_slow) / 10.0
    out["speed"] = np.full(n_slow, SPEED_KMH)
    out["position"] = 100.0 + SPEED_KMH / 3600.0 * out["t_slow"]
    return out


class _KillingFile:
    """A file whose next write after :meth:`arm` is cut in half, then the process dies."""

    def __init__(self, fh) -> None:
        self.fh = fh
        self.armed = False

    def arm(self) -> None:
        self.armed = True

    def write(self, data) -> int:
        if self.armed and len(data) > 16:
            self.fh.write(bytes(data[: len(data) // 2]))
            self.fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        return self.fh.write(data)

    def tell(self) -> int:
        return self.fh.tell()

    def flush(self) -> None:
        self.fh.flush()


def _messages(sig: dict, late: str | None, late_at: float | None):
    """(run time of the newest sample, topic key, payload) in time order."""
    recs = []
    for key, rate in RATES.items():
        step = int(round(BATCH_S * rate))
        for i0 in range(0, sig[key].size, step):
            t0 = i0 / rate
            if key == late and late_at is not None and t0 < late_at:
                continue
            chunk = sig[key][i0 : i0 + step]
            msg = {"t0_ns": int(round(t0 * 1e9)), "rate_hz": rate, "y": chunk.tolist()}
            recs.append((t0 + (chunk.size - 1) / rate, key, msg))
    for t, v, p in zip(sig["t_slow"], sig["speed"], sig["position"], strict=True):
        sec, nsec = divmod(int(round(t * 1e9)), 10**9)
        msg = {"header": {"stamp": {"sec": sec, "nanosec": nsec}}, "speed_kmh": v, "position_km": p}
        recs.append((float(t), "odom", msg))
    recs.sort(key=lambda r: r[0])
    return recs


def write_live(args: argparse.Namespace) -> None:
    from mcap.writer import CompressionType, Writer

    events = periodic_events(args.seconds, args.events_every) if args.events_every else EVENTS
    sig = signals(args.seconds, args.seed, events)
    log: list[tuple[float, float]] = []
    with open(args.out, "wb") as raw:
        fh = _KillingFile(raw)
        w = Writer(fh, chunk_size=args.chunk_size, compression=CompressionType.ZSTD)
        w.start(profile="", library="railvib live_writer")
        schema = w.register_schema("railvib.Batch", "jsonschema", b"{}")
        chans = {}
        for key, topic in [*TOPICS.items(), ("odom", SPEED_TOPIC)]:
            if key == args.late_topic and args.late_topic_at is not None:
                continue
            chans[key] = w.register_channel(topic, "json", schema)
        raw.flush()
        while args.wait_for and not os.path.exists(args.wait_for):
            time.sleep(0.01)
        start = time.time()
        paused = False
        size = raw.tell()
        for t_new, key, msg in _messages(sig, args.late_topic, args.late_topic_at):
            if args.pause_at is not None and not paused and t_new >= args.pause_at:
                paused = True
                time.sleep(args.pause_s)
                start += args.pause_s
            if args.kill_at is not None and t_new >= args.kill_at:
                fh.arm()
            wait = start + t_new / args.speed - time.time()
            if wait > 0:
                time.sleep(wait)
            if key not in chans:
                chans[key] = w.register_channel(TOPICS[key], "json", schema)
            t_ns = int(round(t_new * 1e9))
            w.add_message(
                chans[key], log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns
            )
            raw.flush()
            if raw.tell() != size:
                size = raw.tell()
                log.append((time.time(), t_new))
        if not args.no_footer:
            w.finish()
            raw.flush()
            log.append((time.time(), args.seconds))
    if args.log:
        with open(args.log, "w") as f:
            json.dump(log, f)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--chunk-size", type=int, default=64 * 1024)
    p.add_argument("--log")
    p.add_argument("--pause-at", type=float)
    p.add_argument("--pause-s", type=float, default=0.0)
    p.add_argument("--kill-at", type=float)
    p.add_argument("--late-topic", choices=sorted(RATES))
    p.add_argument("--late-topic-at", type=float)
    p.add_argument("--no-footer", action="store_true")
    p.add_argument("--events-every", type=float)
    p.add_argument("--wait-for")
    write_live(p.parse_args(argv))


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(__file__))
    main()
