"""Central types of the pipeline: a :class:`Channel` and a :class:`Run`.

Both are frozen dataclasses: a stage returns a new object and never edits
its input. Derived values (``dt_s``, ``duration_s``, ``times_s``) are
properties so they cannot drift from the samples. Every processing step that
succeeds appends a line to the channel's ``provenance`` (the idea is ObsPy's
``Stats.processing``), which the report lists per channel.

Units are SI everywhere: accelerations in m/s^2, speed in m/s, position in m.
Times are seconds since the first sample of the run (the earliest channel).
Gaps in a channel are NaN samples on its regular time grid.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from types import MappingProxyType

import numpy as np

from model.roles import ROLES, SI_UNIT

EPOCH_2000_NS = 946_684_800_000_000_000  # 2000-01-01T00:00:00Z; earlier clocks are logger-relative


@dataclass(frozen=True)
class Channel:
    """One measured quantity on a regular time grid, in SI units.

    Parameters
    ----------
    name : str
        Channel name, unique in its run.
    role : str
        One of :data:`ROLES`.
    samples : numpy.ndarray
        Samples in SI units (:data:`SI_UNIT` of the role); NaN marks a gap.
        float32 samples stay float32 (the wide lane stores the analysis lane's
        accelerations so, see :data:`pipeline.wide.lane.LANE_DTYPE`); anything
        else is stored as float64. Read-only.
    rate_hz : float
        Sample rate in Hz.
    t0_s : float
        Time of the first sample, s since the start of the run.
    direction : str or None
        ``lateral``, ``vertical`` or ``longitudinal`` for accelerations.
    bogie : int or None
        Bogie number (1 front, 2 rear) for ``bogie_frame`` and ``axle_box``.
    equipment : str or None
        For ``equipment`` channels, the equipment's name.
    at_equipment : str or None
        For ``car_body`` channels, the equipment whose mounts the sensor sits at.
    position_m : float or None
        Sensor position from the car body's front end, m.
    seat_part : str or None
        For ``seat`` channels, ``pan`` or ``back`` (EN 12299 N_VA).
    lateral_position_m : float or None
        For ``car_body`` vertical channels, the lateral offset from the car
        body's centre line, m (positive along the y axis): two at one
        ``position_m`` give the roll rate (EN 12299 P_CT).
    range_si : float or None
        Sensor full scale in SI units; ``|x| >= range_si`` is clipped.
    valid_band_hz : float or None
        Highest frequency the samples represent when it is below the Nyquist
        frequency (held samples: half the rate the values change at), Hz;
        None: the Nyquist frequency. Indices above it are band-limited.
    source : str
        Where it came from (``TOPIC:FIELD`` or a CSV column).
    provenance : tuple of str
        What was done to the samples, in order.
    """

    name: str
    role: str
    samples: np.ndarray
    rate_hz: float
    t0_s: float = 0.0
    direction: str | None = None
    bogie: int | None = None
    equipment: str | None = None
    at_equipment: str | None = None
    position_m: float | None = None
    seat_part: str | None = None
    lateral_position_m: float | None = None
    range_si: float | None = None
    valid_band_hz: float | None = None
    source: str = ""
    provenance: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"{self.role=} must be one of {ROLES}")
        if not (self.rate_hz > 0 and np.isfinite(self.rate_hz)):
            raise ValueError(f"{self.rate_hz=} must be a positive finite rate")
        arr = np.asarray(self.samples)
        if arr.dtype != np.float32:  # float32 is kept: half the memory of a long lane
            arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim != 1:
            raise ValueError(f"samples of {self.name!r} must be 1-D, got shape {arr.shape}")
        arr.setflags(write=False)
        object.__setattr__(self, "samples", arr)

    @property
    def unit(self) -> str:
        """SI unit of the samples."""
        return SI_UNIT[self.role]

    @property
    def dt_s(self) -> float:
        """Sample interval, s."""
        return 1.0 / self.rate_hz

    @property
    def n_samples(self) -> int:
        return int(self.samples.size)

    @property
    def duration_s(self) -> float:
        """Span from the first to one interval past the last sample, s."""
        return self.n_samples / self.rate_hz

    @property
    def t_end_s(self) -> float:
        """Time of the last sample, s."""
        return self.t0_s + (self.n_samples - 1) / self.rate_hz

    @property
    def times_s(self) -> np.ndarray:
        """Sample times, s since the start of the run (one float64 array: built in place)."""
        t = np.arange(self.n_samples, dtype=np.float64)
        t /= self.rate_hz
        t += self.t0_s
        return t

    def evolve(self, step: str, **changes: object) -> Channel:
        """A new channel with ``changes`` applied and ``step`` appended to the provenance."""
        return replace(self, provenance=(*self.provenance, step), **changes)

    def slice_time(self, t_start_s: float, t_end_s: float) -> Channel:
        """The samples with ``t_start_s <= t <= t_end_s`` as a new channel."""
        i0 = max(0, int(np.ceil((t_start_s - self.t0_s) * self.rate_hz - 1e-9)))
        i1 = min(self.n_samples, int(np.floor((t_end_s - self.t0_s) * self.rate_hz + 1e-9)) + 1)
        i1 = max(i0, i1)
        return replace(self, samples=self.samples[i0:i1], t0_s=self.t0_s + i0 / self.rate_hz)


@dataclass(frozen=True)
class QualityRow:
    """Data-quality summary of one channel (a row of ``quality.parquet``)."""

    channel: str
    rate_hz: float
    n_samples: int
    t_start_s: float
    t_end_s: float
    gap_count: int = 0
    gap_total_s: float = 0.0
    nan_count: int = 0
    clipped_fraction: float = 0.0
    issues: tuple[str, ...] = ()


@dataclass(frozen=True)
class Run:
    """One on-track run: its channels by name, where it came from, its quality.

    Parameters
    ----------
    name : str
        Run name (file stem or directory name, or ``[run] name``).
    source : str
        Path of the file or directory read.
    channels : Mapping[str, Channel]
        Channels by name, all on the run's common time origin.
    quality : tuple of QualityRow
        One row per channel (see :mod:`pipeline.wide.quality`).
    issues : tuple of str
        Run-level issues (e.g. a salvaged truncated file).
    start_ns : int or None
        Time of the run's first sample on the file's own clock, ns (t = 0 s of
        every output). Loggers with a real-time clock write ns since the Unix
        epoch; see :attr:`start_utc`.
    """

    name: str
    source: str
    channels: Mapping[str, Channel] = field(default_factory=dict)
    quality: tuple[QualityRow, ...] = ()
    issues: tuple[str, ...] = ()
    start_ns: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", MappingProxyType(dict(self.channels)))

    def __iter__(self) -> Iterator[Channel]:
        return iter(self.channels.values())

    def __getitem__(self, name: str) -> Channel:
        return self.channels[name]

    def select(
        self,
        role: str | None = None,
        direction: str | None = None,
        **attrs: object,
    ) -> list[Channel]:
        """Channels matching ``role``, ``direction`` and attribute values, in name order."""
        out = []
        for ch in self.channels.values():
            if role is not None and ch.role != role:
                continue
            if direction is not None and ch.direction != direction:
                continue
            if any(getattr(ch, k) != v for k, v in attrs.items()):
                continue
            out.append(ch)
        return sorted(out, key=lambda c: c.name)

    def with_channels(self, channels: Mapping[str, Channel]) -> Run:
        """A new run with its channels replaced."""
        return replace(self, channels=channels)

    @property
    def start_utc(self) -> datetime | None:
        """The run's start as a UTC time, when the file's clock is an epoch clock (after 2000)."""
        if self.start_ns is None or self.start_ns < EPOCH_2000_NS:
            return None
        return datetime.fromtimestamp(self.start_ns / 1e9, tz=UTC)

    @property
    def t_end_s(self) -> float:
        """Latest sample time over all channels, s."""
        return max((c.t_end_s for c in self.channels.values()), default=0.0)

    @property
    def recorded_start_s(self) -> float:
        """The first *recorded* sample's time, s (the quality rows; else the channels' first)."""
        if self.quality:
            return min(q.t_start_s for q in self.quality)
        return min((c.t0_s for c in self.channels.values()), default=0.0)

    @property
    def recorded_end_s(self) -> float:
        """One sample interval past the last *recorded* sample, s (the raw rates' quality rows).

        The analysis lane ends a few ms earlier (its anti-alias filters' delay);
        without quality rows, one interval past :attr:`t_end_s` of the channels.
        """
        if self.quality:
            return max(q.t_end_s + 1.0 / q.rate_hz for q in self.quality)
        return max((c.t_end_s + 1.0 / c.rate_hz for c in self.channels.values()), default=0.0)
