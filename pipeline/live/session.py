"""One watch: follow a run as it is written, feed the causal lane, decide and print alarms.

:class:`Watch` polls its follower (:mod:`pipeline.live.mcap_follow` or
:mod:`pipeline.live.csv_follow`) every :data:`POLL_S` seconds; the blocks of
each poll go through the channel's :class:`~pipeline.live.lane.LiveChannel`,
and the lateral bogie-frame and axle-box channels (the offline criterion's
channels, :data:`~pipeline.analysis.hunting.HUNTING_ROLES`) through a
:class:`~pipeline.live.lane.CausalBandpass` and a
:class:`~pipeline.live.alarms.PeakCountWatch` (``uic515``/``gbt5599``), or a
:class:`~pipeline.live.rms_watch.RmsWatch` (``en14363``, its own band-pass
about the section's ``f0``); ``both`` runs one of each. Every decision is handed to
``emit`` at once. The watch ends at the MCAP footer, after ``idle_timeout_s``
without growth, or on SIGINT (KeyboardInterrupt), whichever comes first.

Run time is counted from the first sample the watch sees (the offline lane
counts from the earliest first sample of any channel; a logger starts its
channels together, so the two agree unless a channel's first samples are
written after another channel's later ones).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pipeline.analysis.en14363 import en14363_limit_ms2
from pipeline.analysis.hunting import HUNTING_ROLES, PEAK_COUNT_CRITERIA
from pipeline.analysis.stability import wheel_geometry
from pipeline.config import Config
from pipeline.io.base import Block
from pipeline.live.alarms import Decision, PeakCountWatch
from pipeline.live.damping_watch import DampingWatch
from pipeline.live.lane import CausalBandpass, LiveChannel, TrackTail
from pipeline.live.rms_watch import RmsWatch

#: seconds between polls of a file that has not grown (an empty poll is one fstat and a read)
POLL_S = 0.02


@dataclass
class WatchSummary:
    """How a watch ended and what it saw."""

    ended_by: str  # "footer", "idle timeout", "interrupted"
    alarms: int = 0
    run_time_s: float = 0.0
    bytes_read: int = 0
    unseen_topics: list[str] = field(default_factory=list)


def live_criteria(criterion: str) -> tuple[str, ...]:
    """The criteria judged live: those of ``process`` (``both``: uic515 and en14363)."""
    return ("uic515", "en14363") if criterion == "both" else (criterion,)


def en14363_limit(cfg: Config) -> float | None:
    """The en14363 rms limit, m/s^2, as ``process`` takes it; None without a bogie mass."""
    hcfg = cfg.analysis.hunting
    if hcfg.en14363_limit_ms2:
        return float(hcfg.en14363_limit_ms2)
    mass_t = cfg.vehicle.stability_bogie_mass_t if cfg.vehicle is not None else None
    return en14363_limit_ms2(mass_t) if mass_t is not None else None


def warm_up(band_hz: tuple[float, float] = (0.5, 10.0)) -> None:
    """Import and build what the lane needs now, not when the first data arrive.

    scipy.signal's first import costs about a second (several on a busy
    machine), and each first call (a window, a filter design, the frequency
    refinement) imports more; paid during the watch they would delay the
    first alarms. Two seconds of a 7 Hz oscillation through both criteria
    take every path an alarm takes.
    """
    import mcap.stream_reader  # noqa: F401  (the follower's chunk reader: ~50 ms, and lz4)
    import scipy.optimize  # noqa: F401  (the damping estimate's least squares, at its first check)

    from pipeline.config import HuntingConfig
    from pipeline.dsp.decimate import StreamDecimator

    StreamDecimator(2000.0, 500.0).process(np.zeros(64))
    t = np.arange(1000) / 500.0
    x = 10.0 * np.sin(2 * np.pi * 7.0 * t)
    hcfg = HuntingConfig()
    bp = CausalBandpass(band_hz, 500.0)
    PeakCountWatch(hcfg, 500.0, 0.0, bp.group_delay_s).feed(bp.process(x))
    RmsWatch(hcfg, 1.0, 500.0, 0.0, 0.0).feed(x)


class _Detector:
    """Band-pass and peak count (or en14363 rolling rms) of one channel and criterion."""

    def __init__(
        self,
        lane: LiveChannel,
        cfg: Config,
        criterion: str,
        run_t0_ns: int,
        first: int,
        speed: TrackTail | None = None,
    ) -> None:
        hcfg = cfg.analysis.hunting
        self.criterion = criterion
        self.said_problem = False
        if criterion not in PEAK_COUNT_CRITERIA:
            t0 = float(lane.time_s(first, run_t0_ns))
            self.rms = RmsWatch(hcfg, en14363_limit(cfg), lane.rate_hz, t0, lane.delay_s, speed)
            return
        self.rms = None
        self.bp = CausalBandpass(tuple(hcfg.band_hz), lane.rate_hz)
        t0 = float(lane.time_s(first, run_t0_ns))
        dec = lane.delay_s
        self.watch = PeakCountWatch(
            hcfg, lane.rate_hz, t0, lambda f: dec + self.bp.group_delay_s(f)
        )

    def feed(self, y: np.ndarray) -> list[Decision]:
        if self.rms is not None:
            return self.rms.feed(y)
        return self.watch.feed(self.bp.process(y))

    def close(self) -> list[Decision]:
        """What the end of the run decides (an open event ends there, as offline)."""
        if self.rms is not None:
            return self.rms.close()
        d = self.watch.close()
        return [] if d is None else [d]


class Watch:
    """Follow one run and decide its hunting alarms as its data arrive.

    Parameters
    ----------
    follower : object
        ``poll() -> list[Block]``, ``ended``, ``bytes_read``, ``close()``, ``unseen_topics()``.
    cfg : Config
        The validated config.
    run : str
        The run's name (in every alarm line).
    emit : callable
        Called with each alarm or clear as a dict (the JSON line's fields).
    status : callable, optional
        Called with a one-line progress text about twice a second.
    """

    def __init__(self, follower, cfg: Config, run: str, emit: Callable[[dict], None], status=None):
        self.follower = follower
        self.cfg = cfg
        self.run = run
        self.emit = emit
        self.status = status
        self.lanes = {c.name: LiveChannel(c, cfg.analysis.rate_hz) for c in cfg.channels}
        self.criteria = live_criteria(cfg.analysis.hunting.criterion)
        if en14363_limit(cfg) is None:  # process cannot judge it either (no bogie mass)
            self.criteria = tuple(c for c in self.criteria if c != "en14363")
        self.detectors: dict[str, list[_Detector]] = {}
        self.damping: dict[str, DampingWatch] = {}
        self.tracks: dict[str, TrackTail] = {}
        for role in ("speed", "position"):
            first = next((c for c in cfg.channels if c.role == role), None)
            if first is not None:
                self.tracks[first.name] = TrackTail()
        self.run_t0_ns: int | None = None
        self.newest_s = 0.0
        self.n_alarms = 0
        self.listeners: list = []

    def add_listener(self, listener) -> None:
        """Also hand ``listener.samples(channel, t_s, y)`` and ``listener.decision(line)`` on."""
        self.listeners.append(listener)

    def run_until_end(self, idle_timeout_s: float, ready=None) -> WatchSummary:
        """Poll until the footer, ``idle_timeout_s`` without growth, or SIGINT.

        ``ready()`` is called once everything is imported and built, just before the first poll.
        """
        warm_up(tuple(self.cfg.analysis.hunting.band_hz))
        last_growth = time.monotonic()
        last_status = 0.0
        seen = self.follower.bytes_read
        ended_by = "idle timeout"
        try:
            if ready is not None:
                ready()
            while True:
                self.process(self.follower.poll())
                now = time.monotonic()
                if self.follower.bytes_read != seen:
                    seen, last_growth = self.follower.bytes_read, now
                if self.status is not None and now - last_status > 0.5:
                    last_status = now
                    self.status(self._status_text(now - last_growth))
                if self.follower.ended:
                    ended_by = "footer"
                    break
                if now - last_growth > idle_timeout_s:
                    break
                time.sleep(POLL_S)
        except KeyboardInterrupt:
            ended_by = "interrupted"
        self._finish()
        return WatchSummary(
            ended_by,
            self.n_alarms,
            self.newest_s,
            self.follower.bytes_read,
            self.follower.unseen_topics(),
        )

    def _status_text(self, idle_s: float) -> str:
        return (
            f"{self.run}: run time {self.newest_s:8.1f} s | file idle {idle_s:4.1f} s | "
            f"{self.follower.bytes_read / 1e6:8.1f} MB | alarms {self.n_alarms}"
        )

    def process(self, blocks: list[Block]) -> None:
        """Feed one poll's blocks through the lane and the detectors."""
        if blocks and self.run_t0_ns is None:
            self.run_t0_ns = int(min(b.t_ns[0] for b in blocks if b.t_ns.size))
        # speed and position first: an alarm decided in this poll takes them at its t_s
        for blk in sorted(blocks, key=lambda b: b.channel not in self.tracks):
            lane = self.lanes[blk.channel]
            if blk.channel in self.tracks and blk.t_ns.size:
                # the raw samples: the grid waits for RATE_PROBE samples to measure a scalar
                # channel's rate (25 s at 10 Hz), an alarm needs the speed now
                raw = -blk.values if lane.cfg.invert else blk.values
                self.tracks[blk.channel].add((blk.t_ns - self.run_t0_ns) / 1e9, raw)
            n_before = lane.n_out
            y = lane.feed(blk)
            self._consume(lane, n_before, y)

    def _finish(self) -> None:
        for lane in self.lanes.values():
            n_before = lane.n_out
            self._consume(lane, n_before, lane.finish())
        for name, dets in self.detectors.items():
            for det in dets:
                for d in det.close():
                    self._say(self.lanes[name], det.criterion, d)

    def _consume(self, lane: LiveChannel, n_before: int, y: np.ndarray) -> None:
        if y.size == 0 or self.run_t0_ns is None:
            return
        t_new = float(lane.time_s(lane.n_out - 1, self.run_t0_ns))
        self.newest_s = max(self.newest_s, t_new)
        name = lane.cfg.name
        if self.listeners:
            t_s = lane.time_s(np.arange(n_before, lane.n_out), self.run_t0_ns) - lane.delay_s
            for listener in self.listeners:
                listener.samples(name, t_s, y)
        if lane.cfg.role not in HUNTING_ROLES or lane.cfg.direction != "lateral":
            return
        if name not in self.detectors:
            self.detectors[name] = [
                _Detector(lane, self.cfg, c, self.run_t0_ns, n_before, self._speed_tail())
                for c in self.criteria
            ]
            t0 = float(lane.time_s(n_before, self.run_t0_ns)) - lane.delay_s
            geom = wheel_geometry(self.cfg)
            self.damping[name] = DampingWatch(self.cfg, lane.rate_hz, t0, self._speed_tail(), geom)
        for d in self.damping[name].feed(y):  # a warning from the running damping estimate
            self._say(lane, "damping", d)
        for det in self.detectors[name]:
            for d in det.feed(y):
                self._say(lane, det.criterion, d)
            if det.rms is not None and det.rms.problem and not det.said_problem:
                det.said_problem = True  # as process notes it: this band is not judged
                print(
                    f"railvib watch: channel {name!r}: en14363: {det.rms.problem}", file=sys.stderr
                )

    def _speed_tail(self) -> TrackTail | None:
        c = next((c for c in self.cfg.channels if c.role == "speed"), None)
        return self.tracks.get(c.name) if c is not None else None

    def _say(self, lane: LiveChannel, criterion: str, d: Decision) -> None:
        c = lane.cfg
        line = {
            "state": d.state,
            "run": self.run,
            "bogie": c.bogie,
            "channel": c.name,
            "role": c.role,
            "criterion": criterion,
            "t_s": _r(d.t_s, 3),
            "t_start_s": _r(d.t_start_s, 3),
            "t_end_s": _r(d.t_end_s, 3),
            "frequency_hz": _r(d.frequency_hz, 3),
            "peak_ms2": _r(d.peak_ms2, 3),
            "threshold_ms2": self.cfg.analysis.hunting.peak_threshold_ms2,
            "n_cycles": d.n_cycles,
            "speed_kmh": self._track("speed", d.t_s, 3.6),
            "position_km": self._track("position", d.t_s, 1e-3),
            "wall_time_utc": datetime.now(UTC).isoformat(timespec="milliseconds")[:-6] + "Z",
        }
        line.update(d.extra)
        if d.state == "alarm":
            self.n_alarms += 1
        self.emit(line)
        for listener in self.listeners:
            listener.decision(line)

    def _track(self, role: str, t_s: float, scale: float) -> float | None:
        for c in self.cfg.channels:
            if c.role == role and c.name in self.tracks:
                v = self.tracks[c.name].at(t_s)
                if v is None:
                    return None
                return _r(abs(v) * scale if role == "speed" else v * scale, 3)
        return None


def _r(x: float | None, nd: int) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), nd)


def run_name(path: Path, cfg: Config) -> str:
    """The run's name, as ``process`` names it: ``[run] name``, else the file stem or folder."""
    return cfg.run_name or (path.stem if path.is_file() else path.name)


def stderr_status(text: str) -> None:
    """Overwrite the status line on a terminal's stderr."""
    sys.stderr.write("\r" + text + "\x1b[K")
    sys.stderr.flush()
