"""``warning`` lines: the kinematic mode's damping, estimated as the run goes, below the warning level.

One :class:`DampingWatch` per lateral bogie-frame or axle-box channel keeps
the last :data:`WINDOW_S` seconds of its analysis-lane samples. Every
:data:`UPDATE_S` seconds of run time, once :data:`MIN_WINDOW_S` of steady
running is held, it estimates the kinematic mode over the steady part
(the samples since the speed last moved more than 3 %, as
:mod:`pipeline.analysis.hunting_margin` cuts its spans) with
:func:`pipeline.analysis.kinematic.estimate_mode`. A resolved damping ratio
below ``[analysis.hunting] warning_damping_ratio`` gives one ``warning``
decision; another comes only after an estimate at or above the level. The
estimate needs no large amplitude, so the warning comes before the peak count
or the rolling rms can alarm on a run that drifts into hunting.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.analysis.hunting_margin import STEADY_SPEED_CHANGE, search_band
from pipeline.analysis.kinematic import estimate_mode
from pipeline.config import Config
from pipeline.live.alarms import Decision
from pipeline.live.lane import TrackTail

#: samples kept, s of run time
WINDOW_S = 90.0
#: the shortest steady stretch estimated, s
MIN_WINDOW_S = 60.0
#: run time between estimates, s
UPDATE_S = 10.0


class DampingWatch:
    """The running kinematic-mode damping of one channel (module docstring).

    Parameters
    ----------
    cfg : Config
        ``[analysis]`` (bin width, hunting band, warning level) and the wheel geometry.
    rate_hz : float
        Rate of the samples fed, Hz.
    t0_s : float
        Run time of fed sample 0, s.
    speed : TrackTail or None
        The speed channel's recent samples (m/s), for the steady stretch and the search band.
    geom : (float, float)
        ``(r0, b0)``, m.
    """

    def __init__(
        self,
        cfg: Config,
        rate_hz: float,
        t0_s: float,
        speed: TrackTail | None,
        geom: tuple[float, float],
    ) -> None:
        self.cfg, self.rate_hz, self.t0_s = cfg, float(rate_hz), float(t0_s)
        self.speed, self.geom = speed, geom
        self.level = cfg.analysis.hunting.warning_damping_ratio
        self.keep = int(round(WINDOW_S * self.rate_hz))
        self.buf = np.empty(0)
        self.n = 0  # samples fed
        self.next_s = self.t0_s + MIN_WINDOW_S
        self.below = False

    def feed(self, y: np.ndarray) -> list[Decision]:
        """Add the next samples (any number: a finished file comes in one block); the warnings."""
        y = np.asarray(y, dtype=float)
        out: list[Decision] = []
        while True:
            due = int(math.ceil((self.next_s - self.t0_s) * self.rate_hz)) - self.n
            k = min(max(due, 0), y.size)
            self.buf = np.concatenate([self.buf, y[:k]])[-self.keep :]
            self.n += k
            y = y[k:]
            if k < due:  # the samples ran out before the next estimate is due
                break
            out += self._check()
        return out

    def _check(self) -> list[Decision]:
        """The estimate at the newest sample, and a warning if it is one."""
        t_now = self.t0_s + self.n / self.rate_hz
        self.next_s = t_now + UPDATE_S
        t_from = max(self.t0_s + (self.n - self.buf.size) / self.rate_hz, self._steady_since(t_now))
        if t_now - t_from < MIN_WINDOW_S:
            return []
        x = self.buf[-int(round((t_now - t_from) * self.rate_hz)) :]
        v = self.speed.at(t_now) if self.speed is not None else None
        v_kmh = abs(v) * 3.6 if v is not None and math.isfinite(v) else None
        band = search_band(self.cfg, v_kmh, *self.geom)
        est = estimate_mode(x, self.rate_hz, band, self.cfg.analysis.bin_width_hz)
        if est.status != "ok" or est.damping_ratio is None:
            return []
        if est.damping_ratio >= self.level:
            self.below = False
            return []
        if self.below:
            return []
        self.below = True
        extra = {
            "criterion": "damping",
            "threshold_ms2": None,
            "damping_ratio": round(est.damping_ratio, 4),
            "damping_ratio_ci95": [round(b, 4) for b in est.damping_ratio_ci95 or ()],
            "warning_damping_ratio": self.level,
        }
        return [Decision("warning", t_now, t_from, t_now, math.nan, est.frequency_hz, 0, extra)]

    def _steady_since(self, t_now: float) -> float:
        """The earliest run time from which the speed stays within 3 % of its value now."""
        tail = self.speed
        if tail is None or not tail.t.size:
            return -math.inf
        ok = np.isfinite(tail.v)
        if not ok.any():
            return -math.inf
        grid = np.arange(t_now, t_now - WINDOW_S - 1.0, -1.0)
        v = np.abs(np.interp(grid, tail.t[ok], tail.v[ok]))
        off = np.abs(v - v[0]) > STEADY_SPEED_CHANGE * max(v[0], 1e-9)
        # the last steady second before the first one off (off[0] is False: grid[0] is now)
        return float(grid[np.argmax(off) - 1]) if off.any() else -math.inf
