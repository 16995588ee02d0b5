"""The TOML config of the contract, parsed once into typed, validated objects.

Every table is a frozen :class:`msgspec.Struct` that forbids unknown fields,
so a typo is an error that names the key. :func:`load_config` turns any parse
or validation error into one :class:`~pipeline.errors.ConfigError` line naming
the file, the key (dotted, with list indices such as ``equipment[1].mass_kg``),
the value and what was expected (:mod:`pipeline.config_errors`). msgspec, not a
heavier validation library, because every command pays the config's import and
build before it reads a byte (about 0.3 s less per process, measured).

Units follow the key names (``_kg``, ``_m``, ``_n_per_m``, ``_n_per_mm``,
``_hz``). Precedence, where a value can also come from the command line:
command-line flag > config file > default.
"""

from __future__ import annotations

import math
import tomllib
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta, field

from model.roles import ACCEL_ROLES, BOGIE_ROLES, Role, SensorDirection
from pipeline.config_errors import KeyValueError, format_validation_error
from pipeline.errors import ConfigError

# TOML is typed and the conversion is strict: a number key takes an integer or a
# float (never a string or a boolean), an integer key only an integer. Every
# number must also be finite, which :meth:`_Strict.__post_init__` checks.
Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Ratio = Annotated[float, Meta(ge=0, lt=1)]
BogieNumber = Literal[1, 2]


def _bounded(lo: float, hi: float) -> object:
    """A real in ``[lo, hi]``: a value that sizes an array, an FFT or a loop."""
    return Annotated[float, Meta(ge=lo, le=hi)]


#: Bounds of the values that size arrays, FFTs and loops (docs/config.md, "Bounds").
MAX_MASS_KG = 1e6  # 1000 t: above any rail vehicle; larger overflows the model's matrices
MAX_INERTIA_KG_M2 = 1e9
BIN_WIDTH_HZ = (1e-3, 10.0)  # a 0.001 Hz bin is a 1000 s segment (500 k samples at 500 Hz)
WIDE_BIN_WIDTH_HZ = (1e-2, 100.0)  # a 0.01 Hz bin is 1 M samples at 10 kHz
COMFORT_BLOCK_S = (5.0, 86400.0)  # EN 12299 builds its blocks from 5 s intervals
SPERLING_WINDOW_S = (1.0, 3600.0)
Mass = Annotated[float, Meta(gt=0, le=MAX_MASS_KG)]
Inertia = Annotated[float, Meta(gt=0, le=MAX_INERTIA_KG_M2)]
BinWidth = _bounded(*BIN_WIDTH_HZ)
WideBinWidth = _bounded(*WIDE_BIN_WIDTH_HZ)
ComfortBlock = _bounded(*COMFORT_BLOCK_S)
SperlingWindow = _bounded(*SPERLING_WINDOW_S)
ModeOrder = Annotated[int, Meta(ge=1, le=20)]
PeakCount = Annotated[int, Meta(ge=1, le=50)]
AtLeastOne = Annotated[int, Meta(ge=1)]
AtLeastTwo = Annotated[int, Meta(ge=2)]

G0 = 9.80665  # standard gravity, m/s^2

#: Default excitation frequency of each equipment excitation kind, Hz.
DEFAULT_EXCITATION_HZ = {"electromagnetic": 50.0, "rotating": 20.0, "impact": 20.0}


def _not_finite(v: object) -> bool:
    if isinstance(v, float):
        return not math.isfinite(v)
    return isinstance(v, tuple) and any(isinstance(x, float) and not math.isfinite(x) for x in v)


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A config table: unknown keys refused, immutable, keyword-only."""

    def __post_init__(self) -> None:
        for name in self.__struct_fields__:
            v = getattr(self, name)
            if _not_finite(v):
                if isinstance(v, tuple):
                    raise KeyValueError(name, list(v), "finite numbers")
                raise KeyValueError(name, v, "a finite number")
        self._check()

    def _check(self) -> None:
        """The table's checks across its keys (ValueError, or KeyValueError naming the key)."""


def run_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a run folder (None when it can).

    One rule for ``[run] name`` and for a name taken from a file or directory:
    not empty, no path separator or ``:``, no control character (a newline
    would end up in a folder name and in every table's ``run`` column), and no
    leading ``.`` (a hidden folder, and the prefix of railvib's staging folders).
    """
    if not name.strip():
        return "expected a plain run name (it is empty)"
    if any(c in name for c in "/\\:"):
        return "expected a plain run name (no path separators or ':')"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "expected a plain run name (no control characters such as a newline or a tab)"
    if name.startswith("."):
        return "expected a plain run name (not starting with '.': that is a hidden folder)"
    return None


class RunTable(_Strict, kw_only=True):
    name: str | None = None

    def _check(self) -> None:
        why = None if self.name is None else run_name_problem(self.name)
        if why is not None:
            raise KeyValueError("name", self.name, why.removeprefix("expected "))


class ModeConfig(_Strict, kw_only=True):
    """A flexible car-body mode with a free-free Euler-Bernoulli shape."""

    name: str
    direction: Literal["lateral", "vertical"]
    order: ModeOrder
    frequency_hz: Positive
    damping_ratio: Ratio


#: defaults of ``[vehicle] wheel_radius_m`` and ``contact_half_distance_m`` (standard gauge)
WHEEL_RADIUS_M = 0.46
CONTACT_HALF_DISTANCE_M = 0.7465


class VehicleConfig(_Strict, kw_only=True):
    """Vehicle parameters; distances are full distances (see docs/model.md, "Geometry")."""

    carbody_mass_kg: Mass
    carbody_length_m: Positive
    carbody_pitch_inertia_kg_m2: Inertia | None = None
    carbody_yaw_inertia_kg_m2: Inertia | None = None
    bogie_centre_distance_m: Positive
    wheelbase_m: Positive
    bogie_mass_kg: Mass
    bogie_pitch_inertia_kg_m2: Inertia
    wheelset_mass_kg: Mass
    primary_vertical_stiffness_n_per_m: Positive
    primary_vertical_damping_ns_per_m: NonNegative
    secondary_vertical_stiffness_n_per_m: Positive
    secondary_vertical_damping_ns_per_m: NonNegative
    secondary_lateral_stiffness_n_per_m: Positive
    secondary_lateral_damping_ns_per_m: NonNegative
    bogie_mass_t_for_stability: Positive | None = None
    wheel_radius_m: Positive = WHEEL_RADIUS_M  # nominal rolling radius r0 (equivalent conicity)
    contact_half_distance_m: Positive = CONTACT_HALF_DISTANCE_M  # b0, half the contact spacing
    modes: list[ModeConfig] = field(default_factory=list)

    def _check(self) -> None:
        if self.bogie_centre_distance_m >= self.carbody_length_m:
            raise ValueError(
                f"bogie_centre_distance_m={self.bogie_centre_distance_m} must be less than "
                f"carbody_length_m={self.carbody_length_m}"
            )
        if self.wheelbase_m >= self.bogie_centre_distance_m:
            raise ValueError(
                f"wheelbase_m={self.wheelbase_m} must be less than "
                f"bogie_centre_distance_m={self.bogie_centre_distance_m}"
            )
        names = [m.name for m in self.modes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate mode name {sorted(dup)[0]!r} in [[vehicle.modes]]")

    @property
    def stability_bogie_mass_t(self) -> float:
        """Bogie mass in t for the EN 14363 limit (12 - m_b/5)/2."""
        return self.bogie_mass_t_for_stability or self.bogie_mass_kg / 1000.0


class EquipmentConfig(_Strict, kw_only=True):
    """One piece of car-body suspended equipment on front and back mount lines."""

    name: str
    mass_kg: Mass
    position_m: NonNegative
    length_m: Positive
    pitch_inertia_kg_m2: Inertia | None = None
    yaw_inertia_kg_m2: Inertia | None = None
    mount_count: AtLeastOne
    mount_stiffness_n_per_mm: Positive
    lateral_mount_stiffness_n_per_mm: Positive | None = None
    mount_damping_ratio: Ratio = 0.1
    excitation: Literal["none", "electromagnetic", "rotating", "impact"] = "none"
    excitation_frequency_hz: Positive | None = None
    design_mode: str | None = None

    @property
    def vertical_stiffness_n_per_m(self) -> float:
        """Total vertical mount stiffness, N/m."""
        return self.mount_count * self.mount_stiffness_n_per_mm * 1e3

    @property
    def lateral_stiffness_n_per_m(self) -> float:
        """Total lateral mount stiffness, N/m; default the vertical one."""
        per = self.lateral_mount_stiffness_n_per_mm or self.mount_stiffness_n_per_mm
        return self.mount_count * per * 1e3

    @property
    def nominal_frequency_hz(self) -> float:
        """Vertical suspension frequency sqrt(k/m)/(2 pi) from the mounts, Hz."""
        return math.sqrt(self.vertical_stiffness_n_per_m / self.mass_kg) / (2 * math.pi)

    @property
    def excitation_hz(self) -> float | None:
        """Excitation frequency, Hz (the kind's default when not given); None without one."""
        if self.excitation == "none":
            return None
        return self.excitation_frequency_hz or DEFAULT_EXCITATION_HZ[self.excitation]


AccelUnit = Literal["g", "m/s^2"]
_UNITS_BY_ROLE = {
    "bogie_frame": ("g", "m/s^2"),
    "axle_box": ("g", "m/s^2"),
    "car_body": ("g", "m/s^2"),
    "equipment": ("g", "m/s^2"),
    "seat": ("g", "m/s^2"),
    "speed": ("km/h", "m/s"),
    "position": ("km", "m"),
}

#: Factor from each accepted unit to SI.
TO_SI = {"g": G0, "m/s^2": 1.0, "km/h": 1 / 3.6, "m/s": 1.0, "km": 1000.0, "m": 1.0}


class ChannelConfig(_Strict, kw_only=True):
    """A channel: where it is in the file, what it measures, in which unit."""

    name: str
    source: str
    role: Role
    direction: SensorDirection | None = None
    unit: Literal["g", "m/s^2", "km/h", "m/s", "km", "m"]
    position_m: NonNegative | None = None
    at_equipment: str | None = None
    bogie: BogieNumber | None = None
    equipment: str | None = None
    range: Positive | None = None
    invert: bool = False  # the sensor is mounted the other way round: samples negated
    seat_part: Literal["pan", "back"] | None = None  # seat channels: EN 12299 N_VA
    # MATLAB/TDMS runs: the variable (or channel) holding this channel's time, s
    time_source: str | None = None
    # nominal rate, Hz, where the file gives no time for the channel (samples from t = 0)
    rate_hz: Positive | None = None

    def _check(self) -> None:
        if self.unit not in _UNITS_BY_ROLE[self.role]:
            raise ValueError(
                f"unit={self.unit!r} is not a unit of role {self.role!r} "
                f"(expected one of {_UNITS_BY_ROLE[self.role]})"
            )
        accel = self.role in ACCEL_ROLES
        if accel and self.direction is None:
            raise ValueError(f"direction is required for a {self.role} channel")
        if not accel and self.direction is not None:
            raise ValueError(f"direction is for accelerations only, not role {self.role!r}")
        if self.role in BOGIE_ROLES and self.bogie is None:
            raise ValueError(f"bogie (1 or 2) is required for a {self.role} channel")
        if (self.role == "seat") != (self.seat_part is not None):
            raise ValueError(
                "seat_part (pan or back) is required for a seat channel, and only there"
            )
        if self.role == "equipment" and not self.equipment:
            raise ValueError(
                "equipment (the equipment's name) is required for an equipment channel"
            )

    @property
    def to_si(self) -> float:
        """Factor from the channel's unit to SI."""
        return TO_SI[self.unit]


class InputConfig(_Strict, kw_only=True):
    time_column: str | None = None


class HuntingConfig(_Strict, kw_only=True):
    criterion: Literal["uic515", "gbt5599", "en14363", "both"] = "uic515"
    count: Literal["cycles", "peaks"] = (
        "cycles"  # consecutive_peaks counts cycles or half-cycle peaks
    )
    band_hz: tuple[Positive, Positive] = (0.5, 10.0)
    peak_threshold_ms2: Positive = 8.0
    consecutive_peaks: AtLeastTwo = 6
    merge_gap_s: NonNegative = 2.0
    en14363_window_m: Positive = 100.0
    en14363_window_s: Positive = 2.0
    en14363_f0_hz: Positive | None = None  # instability frequency; default: the PSD peak in band_hz
    en14363_limit_ms2: Positive | None = None  # default (12 - m_bogie/5)/2, m in t

    def _check(self) -> None:
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz={list(self.band_hz)} must be [low, high] with low < high")


class AnalysisConfig(_Strict, kw_only=True):
    band_hz: tuple[Positive, Positive] = (0.5, 15.0)
    rate_hz: Positive = 500.0  # divides 1/2/2.5/5/10 kHz; see pipeline.dsp.decimate
    bin_width_hz: BinWidth = 0.1
    wide_bin_width_hz: WideBinWidth = 0.25  # raw-rate (wide-band) Welch PSD bin width
    peak_count: PeakCount = 5  # peaks per channel in peaks.parquet
    peak_prominence_db: Positive = 6.0  # minimum PSD peak prominence
    label_tolerance_hz: Positive = 0.3  # a peak within this of a known frequency gets its label
    min_event_segments: AtLeastOne = 3  # Welch segments per event spectrum
    comfort_block_s: ComfortBlock = 300.0  # EN 12299 evaluation block
    sperling_window_s: SperlingWindow = 5.0  # GB/T 5599-2019; 18 for the classic evaluation
    hunting: HuntingConfig = field(default_factory=HuntingConfig)

    def _check(self) -> None:
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz={list(self.band_hz)} must be [low, high] with low < high")
        for key, band in (("band_hz", self.band_hz), ("hunting.band_hz", self.hunting.band_hz)):
            if band[1] >= self.rate_hz / 2:
                raise ValueError(
                    f"{key} upper edge {band[1]} Hz must be below the analysis "
                    f"Nyquist frequency rate_hz/2 = {self.rate_hz / 2} Hz"
                )


class HuntingEpisode(_Strict, kw_only=True):
    """A simulated hunting episode of one bogie (or both), with ramped onset and end."""

    t_start_s: NonNegative
    t_end_s: Positive
    frequency_hz: Positive
    amplitude_ms2: Positive
    bogie: BogieNumber | None = None  # None: both
    ramp_s: NonNegative = 1.0

    def _check(self) -> None:
        if self.t_end_s <= self.t_start_s:
            raise ValueError(f"t_end_s={self.t_end_s} must be after t_start_s={self.t_start_s}")


class SimulateConfig(_Strict, kw_only=True):
    """Optional ``[simulate]`` table for ``railvib simulate`` (a railvib extension)."""

    speed_kmh: Positive = 250.0
    start_km: float = 0.0
    start_utc: datetime = datetime(2024, 1, 1, tzinfo=UTC)  # the logger clock at t = 0 (MCAP)
    hunting: list[HuntingEpisode] = field(default_factory=list)
    noise_ms2: NonNegative = 0.05
    frame_rms_ms2: NonNegative = 0.5  # broadband bogie-frame lateral acceleration, rms
    frame_band_hz: tuple[Positive, Positive] = (0.5, 20.0)
    electromagnetic_ms2: NonNegative = 0.5  # equipment acceleration amplitude it causes
    rotating_ms2: NonNegative = 0.3  # "rotating"/"impact" equipment, at excitation_hz
    axle_box_noise_ms2: NonNegative = 1.0  # extra broadband on lateral axle boxes, rms
    longitudinal_rms_ms2: NonNegative = 0.1
    track_wavelengths_m: tuple[Positive, Positive] = (1.0, 120.0)
    wheel_radius_m: Positive = 0.43  # Hertz constant G of Eq. 9

    def _check(self) -> None:
        for key in ("frame_band_hz", "track_wavelengths_m"):
            lo, hi = getattr(self, key)
            if lo >= hi:
                raise ValueError(f"{key}={[lo, hi]} must be [low, high] with low < high")


class Config(_Strict, kw_only=True):
    """The whole config file."""

    run: RunTable = field(default_factory=RunTable)
    vehicle: VehicleConfig | None = None
    equipment: list[EquipmentConfig] = field(default_factory=list)
    channels: list[ChannelConfig] = field(default_factory=list)
    input: InputConfig = field(default_factory=InputConfig)
    analysis: AnalysisConfig = field(default_factory=AnalysisConfig)
    simulate: SimulateConfig = field(default_factory=SimulateConfig)

    def _check(self) -> None:
        names = [e.name for e in self.equipment]
        for i, e in enumerate(self.equipment):
            if e.name in names[:i]:
                raise KeyValueError(f"equipment[{i}].name", e.name, "a unique equipment name")
            if self.vehicle is not None:
                half = e.length_m / 2
                if not (half <= e.position_m <= self.vehicle.carbody_length_m - half):
                    raise KeyValueError(
                        f"equipment[{i}].position_m",
                        e.position_m,
                        f"a position with both mount lines on the car body "
                        f"({half:g} to {self.vehicle.carbody_length_m - half:g} m for "
                        f"length_m={e.length_m:g})",
                    )
            if e.design_mode is not None and self.vehicle is not None:
                if e.design_mode not in {m.name for m in self.vehicle.modes}:
                    raise KeyValueError(
                        f"equipment[{i}].design_mode", e.design_mode, "a name in [[vehicle.modes]]"
                    )
        cnames = [c.name for c in self.channels]
        sources = [c.source for c in self.channels]
        for i, c in enumerate(self.channels):
            if c.name in cnames[:i]:
                raise KeyValueError(f"channels[{i}].name", c.name, "a unique channel name")
            if c.source in sources[:i]:  # one signal reported as two sensors is silently wrong
                other = cnames[sources.index(c.source)]
                raise KeyValueError(
                    f"channels[{i}].source",
                    c.source,
                    f"a source of its own (channel {c.name!r} and channel {other!r} both read it)",
                )
            for key in ("at_equipment", "equipment"):
                ref = getattr(c, key)
                if ref is not None and ref not in names:
                    raise KeyValueError(f"channels[{i}].{key}", ref, "the name of an [[equipment]]")
            if c.position_m is not None and self.vehicle is not None:
                if c.position_m > self.vehicle.carbody_length_m:
                    raise KeyValueError(
                        f"channels[{i}].position_m",
                        c.position_m,
                        f"a position on the car body (0 to {self.vehicle.carbody_length_m:g} m)",
                    )

    @property
    def run_name(self) -> str | None:
        return self.run.name

    def channel(self, name: str) -> ChannelConfig:
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(name)

    def equipment_by_name(self, name: str) -> EquipmentConfig:
        for e in self.equipment:
            if e.name == name:
                return e
        raise KeyError(name)


def parse_config(data: dict, path: str = "<config>") -> Config:
    """Validate a config mapping (as read from TOML) into a :class:`Config`."""
    try:
        return msgspec.convert(data, Config)
    except msgspec.ValidationError as err:
        raise ConfigError(format_validation_error(path, err, data, Config)) from None


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file.

    Raises
    ------
    ConfigError
        The file is missing, is not TOML, or does not validate; the message names
        the file and the key.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read config: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, str(p))
