"""Bogie hunting detection on lateral bogie-frame and axle-box accelerations.

Criteria (``[analysis.hunting] criterion``; ``docs/hunting.md`` gives the sources):

``uic515`` and ``gbt5599`` (on-board peak count, one algorithm named after its standard)
    The lateral acceleration is band-passed (zero-phase Butterworth,
    ``[analysis.hunting] band_hz``, default 0.5-10 Hz) and cut into half-cycles
    at its zero crossings, with a hysteresis of :data:`HYSTERESIS_FRACTION` of
    the threshold so noise near zero cannot split a half-cycle. Each
    half-cycle's extreme is a peak. Hunting is ``consecutive_peaks`` (N,
    default 6) successive *cycles* whose positive and negative peaks all reach
    ``peak_threshold_ms2`` (8 m/s^2): 2N successive half-cycle peaks
    (``count = "cycles"``, the default), or N successive half-cycle peaks
    (``count = "peaks"``). The event spans the first to the last qualifying
    peak of the run of peaks. A single impact (a turnout, a rail joint) rings
    for a cycle or two and cannot make N cycles; a sustained oscillation below
    the threshold has no qualifying peak.
``en14363`` (rolling rms)
    :mod:`pipeline.analysis.en14363`: the acceleration band-passed
    ``f0 +- 2 Hz`` with ``f0`` estimated per speed section, its centred rolling
    rms over ``en14363_window_m`` (100 m) of track (``en14363_window_s`` where
    there is no speed: flagged non-standard) against ``(12 - m_bogie / 5) / 2``
    m/s^2. An rms window with more than 10 % gap is NaN.

Channels: every ``bogie_frame`` lateral channel, and every ``axle_box``
lateral channel by the same criterion (at high conicity a wheelset hunts and
its axle boxes show it before the frame). Events carry their channel's
``role``.

Merging: two events of the same channel and criterion are merged into one when
the quiet time between them (the next start minus the previous end) is at most
``merge_gap_s`` (default 2 s); a gap in the data (NaN) ends a run of peaks.

Per event: the dominant frequency (the maximum of the Hann-windowed DTFT of
the band-passed event, refined to 1e-4 Hz; within 0.05 Hz on a sine of a few
cycles in noise, see the tests), the peak and rms of the criterion's
band-passed signal over the event, ``n_cycles`` (peak count: qualifying
peaks // 2; ``en14363``: duration x frequency, rounded), the band used, the
mean speed over the event in km/h and the position at its start in km (null
without those channels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pipeline.analysis.en14363 import (
    en14363_limit_ms2,
    en14363_signal,
    interp_channel,
    rolling_rms,
)
from pipeline.config import HuntingConfig
from pipeline.dsp.filters import bandpass, check_band
from pipeline.dsp.gaps import finite_runs, true_runs
from pipeline.errors import InputError
from pipeline.types import Channel, Run

HYSTERESIS_FRACTION = 0.1
#: the peak-count criteria (one algorithm; the name says which standard the events follow)
PEAK_COUNT_CRITERIA = ("uic515", "gbt5599")
#: half-cycles :func:`segment_argmax` compares at a time (their samples' maxima repeated)
ARGMAX_CHUNK = 1 << 14
#: lateral channels the criteria run on, in the order their events are numbered
HUNTING_ROLES = ("bogie_frame", "axle_box")


@dataclass(frozen=True)
class HuntingEvent:
    """One hunting event of one lateral bogie-frame or axle-box channel by one criterion.

    Times are s since the start of the run; accelerations m/s^2 of the
    criterion's band-passed acceleration; ``event`` is 1-based in the run
    (0 until :func:`detect_hunting` numbers the run's events). ``band_*_hz``:
    the band-pass used (``en14363``: of the event's speed section, ``f0_hz``
    its instability frequency); ``band_clipped``: its lower edge was raised
    to ``f0 / 4``; ``non_standard``: over part of the event the window was
    not the 100 m one (no speed, or a speed so low that the cap applied).
    """

    channel: str
    bogie: int | None
    criterion: str
    t_start_s: float
    t_end_s: float
    frequency_hz: float
    peak_ms2: float
    rms_ms2: float
    n_cycles: int
    limit_ms2: float
    speed_kmh: float | None = None
    position_km: float | None = None
    event: int = 0
    role: str = "bogie_frame"
    band_low_hz: float | None = None
    band_high_hz: float | None = None
    f0_hz: float | None = None
    band_clipped: bool = False
    non_standard: bool = False

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


@dataclass(frozen=True)
class _Span:
    i0: int  # first sample index (inclusive)
    i1: int  # last sample index (inclusive)
    n_peaks: int = 0


# --------------------------------------------------------------------------- frequency


def dominant_frequency(x: np.ndarray, fs: float, band_hz: tuple[float, float]) -> float:
    """Frequency of the largest spectral peak of ``x`` in ``band_hz``, Hz.

    The Hann-windowed, mean-removed segment's DTFT is searched on a 16x
    zero-padded FFT grid and refined by bounded scalar maximisation
    (``xatol`` 1e-4 Hz). Gaps count as zeros. NaN when ``x`` has fewer than 8
    finite samples.
    """
    arr = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(arr)
    if ok.sum() < 8:
        return math.nan
    seg = np.where(ok, arr - arr[ok].mean(), 0.0) * np.hanning(arr.size)
    n = arr.size
    nfft = 1 << int(math.ceil(math.log2(16 * n)))
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    mag = np.abs(np.fft.rfft(seg, nfft))
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    if not band.any():
        return math.nan
    k = int(np.flatnonzero(band)[np.argmax(mag[band])])
    t = np.arange(n) / fs

    def neg_mag(freq: float) -> float:
        return -abs(np.dot(seg, np.exp(-2j * np.pi * freq * t)))

    from scipy import optimize  # here: the campaign tables of a skipped run import this module

    df = fs / nfft
    res = optimize.minimize_scalar(
        neg_mag, bounds=(max(0.0, f[k] - df), f[k] + df), method="bounded", options={"xatol": 1e-4}
    )
    return float(res.x)


# --------------------------------------------------------------------------- peak count


def half_cycle_peaks(x: np.ndarray, hysteresis: float) -> tuple[np.ndarray, np.ndarray]:
    """Index and signed value of each complete half-cycle's extreme.

    Half-cycles are the stretches between sign changes of ``x`` with a
    hysteresis of ``+-hysteresis``; the partial first and last half-cycle of
    each finite stretch are dropped. Returns ``(indices, values)``; a gap
    (NaN) between two peaks shows as a gap in ``indices`` (no peak bridges it).
    """
    idx_all, val_all = [], []
    for a, b in finite_runs(x):
        seg = x[a:b]
        # small integer types: these temporaries span the whole record (an hour at 500 Hz)
        state = (seg > hysteresis).view(np.int8) - (seg < -hysteresis).view(np.int8)
        first = int(np.argmax(state != 0))  # the first definite side (not an index per sample)
        if state[first] == 0:
            continue
        # forward fill the last definite side; before the first, the first side
        itype = np.int32 if seg.size < 2**31 else np.int64
        fill = np.arange(seg.size, dtype=itype)
        fill[state == 0] = 0
        np.maximum.accumulate(fill, out=fill)
        side = state[fill]
        del fill
        side[:first] = state[first]
        del state
        edges = np.flatnonzero(np.diff(side)) + 1
        if edges.size < 2:
            continue
        starts, stops = edges[:-1], edges[1:]
        mag = np.abs(seg)
        sign = (seg > 0).view(np.int8)
        sign -= (seg < 0).view(np.int8)  # in place: one int8 temporary, not three
        mag[sign != side] = 0.0
        del sign, side
        peak_at = segment_argmax(mag, starts, stops[-1])
        idx_all.append(a + peak_at)
        val_all.append(seg[peak_at])
    if not idx_all:
        return np.empty(0, dtype=np.int64), np.empty(0)
    return np.concatenate(idx_all), np.concatenate(val_all)


def segment_argmax(x: np.ndarray, starts: np.ndarray, stop: int) -> np.ndarray:
    """Index of the first maximum of ``x`` in each of the adjoining ranges ``[starts[i], starts[i + 1])``.

    The last range ends at ``stop``; ``x`` is finite there. The same indices as
    ``s + argmax(x[s:e])`` range by range, in a few array passes over
    :data:`ARGMAX_CHUNK` ranges at a time (an hour's record holds ~10^5 half-cycles).
    """
    s0 = int(starts[0])
    part = x[s0:stop]
    rel = (starts - s0).astype(np.intp)
    best = np.maximum.reduceat(part, rel)
    bounds = np.append(rel, part.size)
    out = np.empty(rel.size, dtype=np.intp)
    # a chunk of ranges at a time: the comparison's repeated maxima are a float64 per sample
    for c in range(0, rel.size, ARGMAX_CHUNK):
        d = min(c + ARGMAX_CHUNK, rel.size)
        lo = bounds[c]
        hit = np.flatnonzero(
            part[lo : bounds[d]] == np.repeat(best[c:d], np.diff(bounds[c : d + 1]))
        )
        # the first hit of each range: where the range number of successive hits changes
        which = np.searchsorted(rel[c:d] - lo, hit, side="right") - 1
        out[c:d] = lo + hit[np.flatnonzero(np.diff(which, prepend=-1))]
    return s0 + out


def peak_count_spans(x_bp: np.ndarray, threshold: float, n_peaks: int) -> list[_Span]:
    """Runs of at least ``n_peaks`` successive half-cycle peaks with ``|peak| >= threshold``."""
    idx, val = half_cycle_peaks(x_bp, HYSTERESIS_FRACTION * threshold)
    if idx.size == 0:
        return []
    # successive peaks must belong to one finite stretch: break the runs at gaps
    gap = np.zeros(idx.size, dtype=bool)
    if idx.size > 1:
        # NaN samples from each peak to the next, counted from the NaN positions (no
        # whole-run int64 copy); a NaN after the last peak breaks nothing
        nan_at = np.flatnonzero(np.isnan(x_bp))
        gap[1:] = np.searchsorted(nan_at, idx[1:]) - np.searchsorted(nan_at, idx[:-1]) > 0
    return qualifying_runs(idx, val, gap, threshold, n_peaks)


def qualifying_runs(
    idx: np.ndarray, val: np.ndarray, gap: np.ndarray, threshold: float, n_peaks: int
) -> list[_Span]:
    """The peak-count rule on a list of half-cycle peaks (also used live, :mod:`pipeline.live`).

    ``idx``, ``val``: the peaks' sample indices and signed values in order;
    ``gap[k]``: a gap lies between peak ``k - 1`` and peak ``k``. Returns the
    runs of at least ``n_peaks`` successive peaks with ``|val| >= threshold``
    that no gap breaks, as spans from the first to the last peak's index.
    """
    spans = []
    for s, e in true_runs(np.abs(val) >= threshold):
        cut = [s] + [k for k in range(s + 1, e) if gap[k]] + [e]
        for a, b in zip(cut[:-1], cut[1:], strict=True):
            if b - a >= n_peaks:
                spans.append(_Span(int(idx[a]), int(idx[b - 1]), b - a))
    return spans


def required_peaks(hcfg: HuntingConfig) -> int:
    """Successive half-cycle peaks the peak count needs: ``2 N`` (``count = "cycles"``) or ``N``."""
    n = hcfg.consecutive_peaks
    return 2 * n if hcfg.count == "cycles" else n


# --------------------------------------------------------------------------- events


def merge_spans(spans: list[_Span], max_gap_samples: int) -> list[_Span]:
    """Merge spans whose quiet time between them is at most ``max_gap_samples``."""
    out: list[_Span] = []
    for sp in sorted(spans, key=lambda s: s.i0):
        if out and sp.i0 - out[-1].i1 <= max_gap_samples:
            last = out[-1]
            out[-1] = _Span(last.i0, max(last.i1, sp.i1), last.n_peaks + sp.n_peaks)
        else:
            out.append(sp)
    return out


def _event_from_span(
    ch: Channel,
    x_bp: np.ndarray,
    sp: _Span,
    criterion: str,
    limit: float,
    band: tuple[float, float],
) -> HuntingEvent:
    fs = ch.rate_hz
    seg = x_bp[sp.i0 : sp.i1 + 1]
    freq = dominant_frequency(_padded(x_bp, sp, fs, band), fs, band)
    t0, t1 = ch.t0_s + sp.i0 / fs, ch.t0_s + sp.i1 / fs
    fin = seg[np.isfinite(seg)]
    if criterion in PEAK_COUNT_CRITERIA:
        cycles = sp.n_peaks // 2
    else:
        cycles = int(round((t1 - t0) * freq)) if math.isfinite(freq) else 0
    return HuntingEvent(
        channel=ch.name,
        bogie=ch.bogie,
        criterion=criterion,
        t_start_s=t0,
        t_end_s=t1,
        frequency_hz=freq,
        peak_ms2=float(np.max(np.abs(fin))) if fin.size else math.nan,
        rms_ms2=float(np.sqrt(np.mean(fin**2))) if fin.size else math.nan,
        n_cycles=cycles,
        limit_ms2=limit,
        role=ch.role,
        band_low_hz=float(band[0]),
        band_high_hz=float(band[1]),
    )


def _padded(x_bp: np.ndarray, sp: _Span, fs: float, band: tuple[float, float]) -> np.ndarray:
    """The event's samples plus half a period of the band's low edge on each side."""
    pad = int(round(0.5 * fs / max(band[0], 1.0)))
    return x_bp[max(0, sp.i0 - pad) : sp.i1 + pad + 1]


def _with_track(ev: HuntingEvent, speed: Channel | None, position: Channel | None) -> HuntingEvent:
    spd = pos = None
    if speed is not None:
        t = np.linspace(ev.t_start_s, ev.t_end_s, 32)
        v = np.abs(interp_channel(speed, t))  # running backwards is a speed too
        if np.isfinite(v).any():
            spd = float(np.nanmean(v)) * 3.6
    if position is not None:
        p = float(interp_channel(position, np.array([ev.t_start_s]))[0])
        pos = p / 1000.0 if math.isfinite(p) else None
    return replace(ev, speed_kmh=spd, position_km=pos)


def detect_peak_count(
    ch: Channel, hcfg: HuntingConfig, criterion: str = "uic515"
) -> list[HuntingEvent]:
    """Peak-count (``uic515`` / ``gbt5599``) events of one lateral channel (module docstring).

    Raises
    ------
    InputError
        ``band_hz`` reaches the channel's Nyquist frequency.
    """
    band = check_band(hcfg.band_hz, ch.rate_hz, "analysis.hunting.band_hz")
    x_bp = bandpass(ch.samples, ch.rate_hz, band)
    spans = peak_count_spans(x_bp, hcfg.peak_threshold_ms2, required_peaks(hcfg))
    spans = merge_spans(spans, int(round(hcfg.merge_gap_s * ch.rate_hz)))
    thr = hcfg.peak_threshold_ms2
    return [_event_from_span(ch, x_bp, sp, criterion, thr, band) for sp in spans]


def detect_en14363(
    ch: Channel, hcfg: HuntingConfig, limit_ms2: float, speed: Channel | None
) -> list[HuntingEvent]:
    """``en14363`` events of one lateral channel, each with its section's ``f0`` and band.

    Raises
    ------
    InputError
        A section's ``f0 + 2 Hz`` reaches the channel's Nyquist frequency.
    """
    fs = ch.rate_hz
    sig = en14363_signal(ch, hcfg, speed)
    over = np.nan_to_num(rolling_rms(sig.x_bp, sig.half_width), nan=0.0) > limit_ms2
    spans = [_Span(a, b - 1) for a, b in true_runs(over)]
    events = []
    for sp in merge_spans(spans, int(round(hcfg.merge_gap_s * fs))):
        mid = (sp.i0 + sp.i1) // 2  # an event across two sections takes its middle's band
        band = (float(sig.band_low_hz[mid]), float(sig.band_high_hz[mid]))
        ev = _event_from_span(ch, sig.x_bp, sp, "en14363", limit_ms2, band)
        part = slice(sp.i0, sp.i1 + 1)
        events.append(
            replace(
                ev,
                f0_hz=float(sig.f0_hz[mid]),
                band_clipped=bool(sig.clipped[part].any()),
                non_standard=bool(sig.non_standard[part].any()),
            )
        )
    return events


def _track_channels(run: Run) -> tuple[Channel | None, Channel | None]:
    speed = run.select(role="speed")
    position = run.select(role="position")
    return (speed[0] if speed else None), (position[0] if position else None)


def _criteria(hcfg: HuntingConfig) -> tuple[str, ...]:
    return ("uic515", "en14363") if hcfg.criterion == "both" else (hcfg.criterion,)


def _channel_events(
    ch: Channel, hcfg: HuntingConfig, limit: float | None, speed: Channel | None
) -> tuple[list[HuntingEvent], list[str]]:
    """Every criterion's events of one channel, and what could not be evaluated."""
    events: list[HuntingEvent] = []
    problems: list[str] = []
    for crit in _criteria(hcfg):
        try:
            if crit in PEAK_COUNT_CRITERIA:
                events += detect_peak_count(ch, hcfg, crit)
            elif limit is None:
                problems.append(
                    f"channel {ch.name!r}: en14363 needs the bogie mass ([vehicle] "
                    "bogie_mass_kg) or analysis.hunting.en14363_limit_ms2; not evaluated"
                )
            else:
                events += detect_en14363(ch, hcfg, limit, speed)
                problems += _en14363_notes(ch, hcfg, speed)
        except InputError as exc:
            problems.append(f"channel {ch.name!r}: {crit} not evaluated: {exc}")
    return events, problems


def _en14363_notes(ch: Channel, hcfg: HuntingConfig, speed: Channel | None) -> list[str]:
    """The run-level notes of an en14363 evaluation that departs from the standard."""
    if speed is not None:
        return []
    return [
        f"channel {ch.name!r}: en14363 without a speed channel: rolling rms over "
        f"en14363_window_s={hcfg.en14363_window_s:g} s instead of "
        f"{hcfg.en14363_window_m:g} m of track (non-standard)"
    ]


def detect_hunting(
    run: Run, hcfg: HuntingConfig, bogie_mass_t: float | None = None
) -> tuple[list[HuntingEvent], list[str]]:
    """Hunting events of every lateral bogie-frame and axle-box channel of ``run``.

    Parameters
    ----------
    run : Run
        Channels at the analysis rate (SI units, NaN gaps).
    hcfg : HuntingConfig
        ``[analysis.hunting]``; ``criterion`` ``both`` reports each criterion's events.
    bogie_mass_t : float, optional
        Bogie mass in t for the en14363 limit (unless ``en14363_limit_ms2`` is set).

    Returns
    -------
    events : list of HuntingEvent
        Bogie-frame events first, then axle-box events, each group sorted by
        start time, then channel and criterion; ``event`` is 1-based over both
        (so the bogie-frame events, the analysis windows, keep their numbers).
    problems : list of str
        What could not be evaluated and why (a band above Nyquist, no bogie
        mass), and en14363 results that are not to the standard (no speed).
    """
    speed, position = _track_channels(run)
    limit = hcfg.en14363_limit_ms2 or (
        en14363_limit_ms2(bogie_mass_t) if bogie_mass_t is not None else None
    )
    events: list[HuntingEvent] = []
    problems: list[str] = []
    for role in HUNTING_ROLES:
        found: list[HuntingEvent] = []
        for ch in run.select(role=role, direction="lateral"):
            evs, probs = _channel_events(ch, hcfg, limit, speed)
            found += evs
            problems += probs
        found.sort(key=lambda e: (e.t_start_s, e.channel, e.criterion))
        events += found
    events = [
        replace(_with_track(e, speed, position), event=i) for i, e in enumerate(events, start=1)
    ]
    return events, problems


def run_hunting_frequency(events: list[HuntingEvent]) -> float | None:
    """The run's hunting frequency: duration-weighted mean of its events' frequencies, Hz."""
    good = [e for e in events if math.isfinite(e.frequency_hz)]
    if not good:
        return None
    w = np.array([max(e.duration_s, 1e-3) for e in good])
    return float(np.average([e.frequency_hz for e in good], weights=w))
