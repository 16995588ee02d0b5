"""The analysis lane for one run: hunting, spectra and peaks, coupling, comfort.

:func:`analyse_run` takes a :class:`~pipeline.types.Run` whose acceleration
channels are at the analysis rate (SI units, NaN gaps; speed and position may
be at a low rate) and returns an :class:`AnalysisResult` with the contract
tables ``events``, ``peaks``, ``coupling`` and ``comfort`` (same columns when
empty) and the spectra the report needs. What cannot be computed (a band edge
above a channel's Nyquist frequency, a missing car-body partner, no bogie
mass for EN 14363) is recorded in :attr:`AnalysisResult.problems`, never
silently substituted.

Windows: ``event`` 0 is the whole run; event ``n`` is the span of hunting
event ``n`` (any bogie, any criterion), applied to every channel.

Comfort: the ``comfort``, ``comfort_cc`` and ``carbody_en14363`` tables come
from :func:`pipeline.analysis.comfort_stage.comfort_tables` (each channel
weighted once over its whole length, then cut into EN 12299 blocks).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np
import pyarrow as pa

from model.roles import ACCEL_ROLES
from pipeline.analysis import coupling, spectra
from pipeline.analysis.comfort_stage import comfort_tables
from pipeline.analysis.hunting import HuntingEvent, detect_hunting, run_hunting_frequency
from pipeline.analysis.hunting_margin import hunting_margin
from pipeline.analysis.line import Line, run_line, track_rows
from pipeline.analysis.stability import (
    equivalent_conicity,
    kinematic_wavelength_m,
    stability_margin,
    wheel_geometry,
)
from pipeline.config import Config
from pipeline.tables import make_table
from pipeline.types import Channel, Run
from pipeline.wide.quality import unreliable_channels


@dataclass(frozen=True)
class Window:
    """An analysis window: ``event`` 0 the whole run, else a hunting event's span (s)."""

    event: int
    t_start_s: float
    t_end_s: float
    hunting_hz: float | None


@dataclass(frozen=True)
class AnalysisResult:
    """Everything the analysis lane found in one run.

    Attributes
    ----------
    run : str
        Run name.
    events : tuple of HuntingEvent
        The bogie-frame events (the analysis windows), numbered 1.. in start order.
    axle_box_events : tuple of HuntingEvent
        The lateral axle-box events, numbered on after the bogie-frame events.
    stability : Mapping[str, float or None]
        ``lowest_hunting_speed_kmh`` and ``highest_stable_speed_kmh`` over all
        events (:func:`pipeline.analysis.stability.stability_margin`).
    hunting_margin : Mapping[str, object]
        The kinematic mode per steady span and the run's margin
        (:func:`pipeline.analysis.hunting_margin.hunting_margin`; ``fit.json``).
    hunting_frequency_hz : float or None
        Duration-weighted mean event frequency, Hz; None without events.
    windows : tuple of Window
        Event 0 (whole run) and one per event.
    spectra : Mapping[(channel, event), Spectrum]
        PSD of every acceleration channel per window.
    peaks : Mapping[(channel, event), tuple of Peak]
        Dominant labelled peaks of each spectrum.
    couplings : tuple of Coupling
        Rows of the coupling table.
    tables : Mapping[str, pyarrow.Table]
        ``events``, ``peaks``, ``coupling``, ``comfort`` (contract schemas).
    problems : tuple of str
        What could not be computed, and why.
    """

    run: str
    events: tuple[HuntingEvent, ...]
    hunting_frequency_hz: float | None
    windows: tuple[Window, ...]
    spectra: Mapping[tuple[str, int], spectra.Spectrum]
    peaks: Mapping[tuple[str, int], tuple[spectra.Peak, ...]]
    couplings: tuple[coupling.Coupling, ...]
    tables: Mapping[str, pa.Table] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    axle_box_events: tuple[HuntingEvent, ...] = ()
    stability: Mapping[str, float | None] = field(default_factory=dict)
    hunting_margin: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("spectra", "peaks", "tables", "stability", "hunting_margin"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))


def _windows(run: Run, events: list[HuntingEvent], hunting_hz: float | None) -> list[Window]:
    t0 = min((c.t0_s for c in run), default=0.0)
    out = [Window(0, t0, run.t_end_s, hunting_hz)]
    out += [Window(e.event, e.t_start_s, e.t_end_s, e.frequency_hz) for e in events]
    return out


def _accel_channels(run: Run) -> list[Channel]:
    return [c for c in sorted(run, key=lambda c: c.name) if c.role in ACCEL_ROLES]


def _spectra_and_peaks(run: Run, cfg: Config, windows: list[Window], problems: list[str]):
    an = cfg.analysis
    specs: dict[tuple[str, int], spectra.Spectrum] = {}
    peaks: dict[tuple[str, int], tuple[spectra.Peak, ...]] = {}
    for ch in _accel_channels(run):
        if an.band_hz[1] >= ch.rate_hz / 2:
            problems.append(
                f"channel {ch.name!r}: analysis.band_hz upper edge {an.band_hz[1]:g} Hz is at "
                f"or above its Nyquist frequency {ch.rate_hz / 2:g} Hz; no spectra"
            )
            continue
        for w in windows:
            part = ch if w.event == 0 else ch.slice_time(w.t_start_s, w.t_end_s)
            nmin = 1 if w.event == 0 else an.min_event_segments
            sp = spectra.channel_spectrum(part, w.event, an.bin_width_hz, nmin)
            if w.event == 0 and sp.n_segments == 0:
                problems.append(_no_segment(ch, an.bin_width_hz))
            specs[(ch.name, w.event)] = sp
            cands = spectra.label_candidates(ch, cfg, w.hunting_hz)
            peaks[(ch.name, w.event)] = tuple(
                spectra.pick_peaks(
                    sp,
                    an.band_hz,
                    an.peak_count,
                    an.peak_prominence_db,
                    cands,
                    an.label_tolerance_hz,
                )
            )
    return specs, peaks


def _no_segment(ch: Channel, bin_width_hz: float) -> str:
    """The problem of a channel without one whole-run Welch segment (dead, or gaps throughout)."""
    from pipeline.dsp.gaps import finite_runs

    longest = max((b - a for a, b in finite_runs(ch.samples)), default=0) / ch.rate_hz
    if longest == 0:
        return (
            f"channel {ch.name!r}: no usable segment: no finite sample on the analysis lane "
            "(a dead channel, or gaps throughout)"
        )
    return (
        f"channel {ch.name!r}: no whole-run spectrum: its longest gap-free stretch, "
        f"{longest:.3g} s, is shorter than one Welch segment ({1 / bin_width_hz:.3g} s at "
        f"bin_width_hz={bin_width_hz:g})"
    )


def _couplings(
    run: Run,
    cfg: Config,
    windows: list[Window],
    peaks: Mapping[tuple[str, int], tuple[spectra.Peak, ...]],
    problems: list[str],
) -> list[coupling.Coupling]:
    an = cfg.analysis
    pairs, issues = coupling.coupling_pairs(run)
    problems += issues
    rows: list[coupling.Coupling] = []
    for cb, eq in ((p.car_body, p.equipment) for p in pairs):
        for w in windows:
            x, y = coupling.aligned(cb, eq, w.t_start_s, w.t_end_s)
            nmin = 1 if w.event == 0 else an.min_event_segments
            cs = coupling.cross_spectrum(x, y, cb.rate_hz, an.bin_width_hz, nmin)
            if cs.n_segments == 0:
                continue
            found = [*peaks.get((cb.name, w.event), ()), *peaks.get((eq.name, w.event), ())]
            found.sort(key=lambda p: -p.amplitude_ms2)
            plist = [(p.label or "peak", p.frequency_hz) for p in found]
            for label, f in coupling.frequency_list(w.hunting_hz, plist, 2 * cs.resolution_hz):
                rows.append(
                    coupling.coupling_at(
                        cs, f, eq.equipment or eq.name, eq.direction or "", w.event, label
                    )
                )
    return rows


def _nan_to_none(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else v


def _conicity_columns(e: HuntingEvent, r0: float, b0: float) -> dict[str, float | None]:
    v = e.speed_kmh / 3.6 if e.speed_kmh is not None else None
    return {
        "equivalent_conicity": equivalent_conicity(e.frequency_hz, v, r0, b0),
        "kinematic_wavelength_m": kinematic_wavelength_m(e.frequency_hz, v),
    }


def _event_rows(
    run: Run, events: list[HuntingEvent], cfg: Config, line: Line
) -> list[dict[str, object]]:
    r0, b0 = wheel_geometry(cfg)
    clipped = unreliable_channels(run)
    return [
        {
            "run": run.name,
            "event": e.event,
            "bogie": e.bogie,
            "channel": e.channel,
            "t_start_s": e.t_start_s,
            "t_end_s": e.t_end_s,
            "duration_s": e.duration_s,
            "frequency_hz": _nan_to_none(e.frequency_hz),
            "peak_ms2": _nan_to_none(e.peak_ms2),
            "rms_ms2": _nan_to_none(e.rms_ms2),
            "n_cycles": e.n_cycles,
            "criterion": e.criterion,
            "speed_kmh": e.speed_kmh,
            "position_km": e.position_km,
            **_conicity_columns(e, r0, b0),
            "role": e.role,
            "band_low_hz": e.band_low_hz,
            "band_high_hz": e.band_high_hz,
            "f0_hz": e.f0_hz,
            "band_clipped": e.band_clipped,
            "non_standard": e.non_standard,
            "unreliable": clipped.get(e.channel),
            **line.event_columns(e.t_start_s, e.t_end_s),
        }
        for e in events
    ]


def _peak_rows(run: Run, peaks: Mapping[tuple[str, int], tuple[spectra.Peak, ...]]):
    return [
        {
            "run": run.name,
            "event": ev,
            "channel": ch,
            "rank": p.rank,
            "frequency_hz": p.frequency_hz,
            "amplitude_ms2": p.amplitude_ms2,
            "label": p.label,
        }
        for (ch, ev), ps in sorted(peaks.items(), key=lambda kv: (kv[0][1], kv[0][0]))
        for p in ps
    ]


def _coupling_rows(run: Run, rows: list[coupling.Coupling]) -> list[dict[str, object]]:
    keys = ("equipment", "direction", "event", "label", "frequency_hz", "cb_amplitude_ms2")
    keys += ("equipment_amplitude_ms2", "ratio", "phase_deg", "coherence")
    clipped = unreliable_channels(run)
    pairs, _ = coupling.coupling_pairs(run)
    why = {
        (p.equipment.equipment or p.equipment.name, p.equipment.direction or ""): "; ".join(
            clipped[c.name] for c in (p.car_body, p.equipment) if c.name in clipped
        )
        for p in pairs
    }
    out = []
    for r in rows:
        d: dict[str, object] = {"run": run.name}
        for k in keys:
            v = getattr(r, k)
            d[k] = _nan_to_none(v) if isinstance(v, float) else v
        d["unreliable"] = why.get((r.equipment, r.direction)) or None
        out.append(d)
    return out


def analyse_run(run: Run, cfg: Config) -> AnalysisResult:
    """Hunting events, spectra and peaks, coupling and comfort of one run.

    Parameters
    ----------
    run : Run
        Acceleration channels at the analysis rate in m/s^2 (NaN gaps); speed
        (m/s) and position (m) channels at any rate.
    cfg : Config
        The parsed config (``[analysis]``, ``[vehicle]``, ``[[equipment]]``).

    Returns
    -------
    AnalysisResult
        Frozen; its ``tables`` follow :data:`pipeline.tables.SCHEMAS`, column
        ``run`` = ``run.name``.
    """
    problems: list[str] = []
    mass_t = cfg.vehicle.stability_bogie_mass_t if cfg.vehicle is not None else None
    all_events, hp = detect_hunting(run, cfg.analysis.hunting, mass_t)
    problems += hp
    line = run_line(run, cfg)  # events on the line: km from position or integrated speed
    problems += [*line.notes, *([line.problem] if line.problem else [])]
    pos = line.km_at(np.array([e.t_start_s for e in all_events]))
    all_events = [
        replace(e, position_km=float(k) if np.isfinite(k) else None)
        for e, k in zip(all_events, pos, strict=True)
    ]
    if not run.select(role="bogie_frame", direction="lateral"):
        problems.append("no bogie_frame lateral channel: hunting not evaluated")
    # the bogie frames' events are the analysis windows; axle-box events are rows of their own
    events = [e for e in all_events if e.role == "bogie_frame"]
    axle = [e for e in all_events if e.role != "bogie_frame"]
    speed = run.select(role="speed")
    margin = stability_margin(
        [(e.t_start_s, e.t_end_s) for e in all_events], speed[0] if speed else None
    )
    hunting_hz = run_hunting_frequency(events)
    windows = _windows(run, events, hunting_hz)
    specs, peaks = _spectra_and_peaks(run, cfg, windows, problems)
    rows = _couplings(run, cfg, windows, peaks, problems)
    tables = {
        "events": make_table("events", _event_rows(run, all_events, cfg, line)),
        "track": make_table("track", track_rows(run, line)),
        "peaks": make_table("peaks", _peak_rows(run, peaks)),
        "coupling": make_table("coupling", _coupling_rows(run, rows)),
        **comfort_tables(run, cfg, problems),
    }
    return AnalysisResult(
        run=run.name,
        events=tuple(events),
        hunting_frequency_hz=hunting_hz,
        windows=tuple(windows),
        spectra=specs,
        peaks=peaks,
        couplings=tuple(rows),
        tables=tables,
        problems=tuple(dict.fromkeys(problems)),
        axle_box_events=tuple(axle),
        stability=margin,
        hunting_margin=hunting_margin(run, cfg, all_events, wheel_geometry(cfg)),
    )
