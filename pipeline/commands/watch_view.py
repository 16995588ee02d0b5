"""``railvib watch --viewer | --connect ADDR``: the live lane and the alarms streamed to Rerun.

The entity paths and colours are the run recording's (:mod:`pipeline.outputs.recording`:
``/bogie/<channel>``, ``/carbody/<channel>``, ``/equipment/<eq>/<channel>``,
``/track/speed_kmh``, ``/track/position_km`` on the ``time`` timeline, s of
the run), so a live session and the finished run's ``recording.rrd`` look
alike. Samples are sent with ``send_columns`` (never a per-sample ``log``),
each channel min/max-binned to :data:`BIN_S` (two points per bin, so peaks
survive) and sent at most every :data:`SEND_S` seconds of wall time. Each
alarm is a ``TextLog`` on ``/events/log`` (level WARN, the clear INFO) and
opens a highlighted range on ``/events/hunting/<channel>`` (a 0/1 step
series, like the recording's), which its clear closes.

It lives in :mod:`pipeline.commands` because the entity paths belong to the
outputs layer, above :mod:`pipeline.live`.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.config import Config
from pipeline.outputs.recording import TIMELINE, entity_of
from pipeline.outputs.style import EVENT_SHADE, VIEWER_ROLE_COLORS, rgb
from pipeline.types import Channel

BIN_S = 0.02  # min/max bin of the streamed lane, s (100 points per second per channel)
SEND_S = 0.2  # wall seconds between sends


def _entity(cfg_ch) -> str:
    ch = Channel(
        name=cfg_ch.name,
        role=cfg_ch.role,
        samples=np.empty(0),
        rate_hz=1.0,
        t0_s=0.0,
        direction=cfg_ch.direction,
        bogie=cfg_ch.bogie,
        equipment=cfg_ch.equipment,
    )
    return entity_of(ch)


class LiveView:
    """A Rerun stream of one watch: ``samples(channel, t_s, y)`` and ``decision(line)``.

    Parameters
    ----------
    run : str
        The run's name (the recording's application id is ``railvib``).
    cfg : Config
        The channels (entity paths, roles, colours).
    spawn : bool
        Start a viewer and stream to it.
    connect : str, optional
        Address of a running viewer (``rerun+http://HOST:PORT/proxy``).
    save : path, optional
        Write the stream to an ``.rrd`` file instead (tests, offline replays).
    """

    def __init__(self, run: str, cfg: Config, spawn: bool = False, connect=None, save=None):
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream("railvib", recording_id=f"railvib-watch-{run}")
        if save is not None:
            self.rec.save(str(save))
        elif connect:
            self.rec.connect_grpc(connect)
        elif spawn:
            self.rec.spawn()
        self.entities = {c.name: _entity(c) for c in cfg.channels}
        self.scale = {
            c.name: {"speed": 3.6, "position": 1e-3}.get(c.role, 1.0) for c in cfg.channels
        }
        for c in cfg.channels:
            color = rgb(VIEWER_ROLE_COLORS.get(c.role, "#cccccc"))
            self.rec.log(
                self.entities[c.name], rr.SeriesLines(colors=[color], names=[c.name]), static=True
            )
        self._pending: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._last_send = 0.0

    def samples(self, channel: str, t_s: np.ndarray, y: np.ndarray) -> None:
        """Queue the new analysis-lane samples of ``channel`` (SI units, run time in s)."""
        self._pending.setdefault(channel, []).append((np.asarray(t_s), np.asarray(y)))
        if time.monotonic() - self._last_send >= SEND_S:
            self.flush()

    def flush(self) -> None:
        """Send everything queued, one ``send_columns`` per channel."""
        rr = self.rr
        for name, parts in self._pending.items():
            t = np.concatenate([p[0] for p in parts])
            y = np.concatenate([p[1] for p in parts]) * self.scale[name]
            t, y = _minmax(t, y, BIN_S)
            if t.size:
                self.rec.send_columns(
                    self.entities[name],
                    indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                    columns=rr.Scalars.columns(scalars=y),
                )
        self._pending.clear()
        self._last_send = time.monotonic()

    def decision(self, line: dict) -> None:
        """An alarm or clear line: a log entry and the edge of a highlighted range (a warning: the entry)."""
        rr = self.rr
        if line["state"] == "warning":  # the running damping estimate: a log entry only
            text = (
                f"WARNING {line['channel']}: kinematic-mode damping {line['damping_ratio']} "
                f"< {line['warning_damping_ratio']} at {line['frequency_hz']} Hz"
            )
            self.rec.send_columns(
                "/events/log",
                indexes=[rr.TimeColumn(TIMELINE, duration=[line["t_s"]])],
                columns=rr.TextLog.columns(text=[text], level=["WARN"]),
            )
            return
        alarm = line["state"] == "alarm"
        text = (
            f"{line['state'].upper()} {line['channel']} {line['criterion']}: "
            f"{line['frequency_hz']} Hz, peak {line['peak_ms2']} m/s^2, "
            f"{line['n_cycles']} cycles"
            + (f", {line['speed_kmh']} km/h" if line.get("speed_kmh") is not None else "")
        )
        self.rec.send_columns(
            "/events/log",
            indexes=[rr.TimeColumn(TIMELINE, duration=[line["t_s"]])],
            columns=rr.TextLog.columns(text=[text], level=["WARN" if alarm else "INFO"]),
        )
        ent = f"/events/hunting/{line['channel']}"
        if alarm:
            self.rec.log(
                ent,
                rr.SeriesLines(colors=[rgb(EVENT_SHADE)], names=[f"hunting {line['channel']}"]),
                static=True,
            )
        edge = line["t_start_s"] if alarm else line["t_end_s"]
        steps = [0.0, 1.0] if alarm else [1.0, 0.0]
        self.rec.send_columns(
            ent,
            indexes=[rr.TimeColumn(TIMELINE, duration=[edge, edge])],
            columns=rr.Scalars.columns(scalars=steps),
        )

    def close(self) -> None:
        self.flush()
        self.rec.flush()


def _minmax(t: np.ndarray, y: np.ndarray, bin_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Two points per ``bin_s`` bin: the minimum and the maximum, at their own times."""
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 4:
        return t, y
    b = np.floor(t / bin_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    stops = np.r_[starts[1:], y.size]
    picks = []
    for s, e in zip(starts, stops, strict=True):
        seg = y[s:e]
        picks += [s + int(np.argmin(seg)), s + int(np.argmax(seg))]
    idx = np.unique(np.asarray(picks))
    return t[idx], y[idx]
