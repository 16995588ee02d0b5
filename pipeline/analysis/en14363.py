"""The EN 14363 rolling-rms criterion's signal: speed sections, f0 per section, window, limit.

EN 14363:2016 (on-track tests, bogie instability, simplified method) band-passes
the bogie-frame lateral acceleration ``f0 +- 2 Hz`` about the instability
frequency ``f0`` and takes its rolling rms over 100 m of track against
``(12 - m_bogie / 5) / 2`` m/s^2. This module builds what that needs, on
whole arrays; :mod:`pipeline.analysis.hunting` turns the exceedances into events.

Speed sections
    The hunting frequency scales with speed (``f = v / L``, ``L`` the kinematic
    wavelength), so ``f0`` is estimated per *section*: a new section starts
    where the speed has moved by more than :data:`SECTION_SPEED_CHANGE` (10 %)
    from the section's first speed; a section shorter than
    :data:`MIN_SECTION_S` is not started (the change waits). Without a speed channel, or
    with ``en14363_f0_hz`` set, the run is one section.
``f0`` of a section
    ``en14363_f0_hz`` if set, else the Welch PSD peak of the section in
    ``band_hz`` (0.1 Hz bins; one segment over the whole section when it is
    shorter than 20 s), else that of the whole channel.
Band
    ``[f0 - 2, f0 + 2]`` Hz, the lower edge clipped to ``f0 / 4`` when
    ``f0 < 8/3 Hz`` (a band-pass needs a positive edge): such samples are
    flagged ``clipped``.
Window
    ``en14363_window_m / |v(t)|`` (capped at :data:`MAX_WINDOW_FACTOR` x
    ``en14363_window_s``); where the speed is unknown (no channel, or NaN) the
    fixed ``en14363_window_s``. Samples where the window is not the 100 m one
    (unknown speed, or a speed so low that the cap applies) are flagged
    ``non_standard``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from model import spectral
from pipeline.config import HuntingConfig
from pipeline.dsp.filters import bandpass, check_band
from pipeline.errors import InputError
from pipeline.types import Channel

MAX_WINDOW_FACTOR = 10.0
EN14363_HALF_BAND_HZ = 2.0
MIN_GAP_COVERAGE = 0.9
#: relative speed change that starts a new f0 section
SECTION_SPEED_CHANGE = 0.10
#: shortest f0 section, s (one 0.1 Hz Welch segment)
MIN_SECTION_S = 10.0
#: speeds below this (m/s) count as this for the relative change (no sections at standstill)
SECTION_SPEED_FLOOR_MS = 5.0
#: lower band edge as a fraction of f0 where f0 - 2 Hz would be below it
LOW_EDGE_FRACTION = 0.25


@dataclass(frozen=True)
class En14363Signal:
    """The criterion's band-passed signal and what was used at each sample.

    Attributes
    ----------
    x_bp : numpy.ndarray
        Frame acceleration band-passed ``f0 +- 2 Hz`` of its section, m/s^2 (NaN gaps).
    half_width : numpy.ndarray of int
        Rolling-rms half window at each sample, samples.
    f0_hz, band_low_hz, band_high_hz : numpy.ndarray
        The section's ``f0`` and band edges at each sample, Hz (NaN: no ``f0``).
    clipped : numpy.ndarray of bool
        The lower band edge was clipped to ``f0 / 4``.
    non_standard : numpy.ndarray of bool
        The fixed time window replaced the distance window (no speed there).
    """

    x_bp: np.ndarray
    half_width: np.ndarray
    f0_hz: np.ndarray
    band_low_hz: np.ndarray
    band_high_hz: np.ndarray
    clipped: np.ndarray
    non_standard: np.ndarray


def en14363_limit_ms2(bogie_mass_t: float) -> float:
    """EN 14363 rms limit ``(12 - m / 5) / 2`` m/s^2 for a bogie of ``bogie_mass_t`` tonnes."""
    if not (math.isfinite(bogie_mass_t) and bogie_mass_t > 0):
        raise InputError(f"bogie_mass_t={bogie_mass_t!r} must be a positive mass in t")
    return (12.0 - bogie_mass_t / 5.0) / 2.0


def en14363_band(f0_hz: float) -> tuple[tuple[float, float], bool]:
    """``([max(f0 - 2, f0/4), f0 + 2], clipped)`` in Hz; ``clipped`` when the lower edge moved."""
    lo = f0_hz - EN14363_HALF_BAND_HZ
    clipped = lo < LOW_EDGE_FRACTION * f0_hz
    return (max(lo, LOW_EDGE_FRACTION * f0_hz), f0_hz + EN14363_HALF_BAND_HZ), bool(clipped)


def interp_channel(ch: Channel, times_s: np.ndarray) -> np.ndarray:
    """Samples of ``ch`` linearly interpolated at ``times_s`` (NaN outside its finite span)."""
    t, v = ch.times_s, ch.samples
    ok = np.isfinite(v)
    if not ok.any():
        return np.full(np.shape(times_s), np.nan)
    return np.interp(times_s, t[ok], v[ok], left=np.nan, right=np.nan)


def psd_peak_frequency(
    x: np.ndarray, fs: float, band_hz: tuple[float, float], bin_width_hz: float = 0.1
) -> float:
    """Frequency of the Welch PSD maximum of ``x`` in ``band_hz``, Hz; NaN if none.

    Bins of ``bin_width_hz`` (0.1 Hz), coarser when ``x`` is shorter than one segment.
    """
    nseg = min(int(round(fs / bin_width_hz)), x.size)
    if nseg < 16:
        return math.nan
    est = spectral.welch(x, fs=fs, bin_width_hz=fs / nseg)
    if est.n_segments == 0:
        return math.nan
    f, p = est.freqs_hz, est.sxx
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    return float(f[band][np.argmax(p[band])]) if band.any() else math.nan


def rolling_rms(x: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Centred rolling rms with per-sample half-width in samples; NaN when >10 % is gap."""
    ok = np.isfinite(x)
    c2 = np.concatenate(([0.0], np.cumsum(np.where(ok, x * x, 0.0))))
    cn = np.concatenate(([0], np.cumsum(ok)))
    i = np.arange(x.size)
    lo = np.clip(i - half_width, 0, x.size)
    hi = np.clip(i + half_width + 1, 0, x.size)
    count = cn[hi] - cn[lo]
    full = hi - lo
    out = np.full(x.size, np.nan)
    good = (count >= MIN_GAP_COVERAGE * full) & (count > 0)
    out[good] = np.sqrt((c2[hi] - c2[lo])[good] / count[good])
    return out


def window_duration_s(v_ms: np.ndarray, hcfg: HuntingConfig) -> tuple[np.ndarray, np.ndarray]:
    """Rolling-rms window length at speeds ``v_ms`` (m/s, NaN unknown), s, and where it is forced.

    ``en14363_window_m / |v|`` capped at :data:`MAX_WINDOW_FACTOR` x ``en14363_window_s``;
    ``en14363_window_s`` where the speed is unknown. ``forced``: not the distance window.
    """
    fixed = hcfg.en14363_window_s
    v = np.abs(np.asarray(v_ms, dtype=np.float64))
    cap = MAX_WINDOW_FACTOR * fixed
    with np.errstate(divide="ignore", invalid="ignore"):
        dur = np.where(v > 0, hcfg.en14363_window_m / v, np.inf)
    unknown = ~np.isfinite(v)
    # standstill or a crawl: the cap, not the 100 m window, sets the length
    capped = ~unknown & (dur > cap)
    return np.where(unknown, fixed, np.minimum(dur, cap)), unknown | capped


def window_half_widths(
    times_s: np.ndarray, speed: Channel | None, hcfg: HuntingConfig, fs: float
) -> tuple[np.ndarray, np.ndarray]:
    """Half-width in samples of the window at each sample, and where the time window was forced."""
    if speed is None:
        fixed = hcfg.en14363_window_s
        return np.full(times_s.size, int(round(fixed * fs / 2))), np.ones(times_s.size, bool)
    dur, forced = window_duration_s(interp_channel(speed, times_s), hcfg)
    return np.round(dur * fs / 2).astype(np.int64), forced


class SectionTracker:
    """The speed-section rule read once a second, causally (:func:`speed_sections`).

    :meth:`push` takes the speed at each 1 s grid time in turn and says
    whether a section starts there: the speed moved by more than
    :data:`SECTION_SPEED_CHANGE` from the reference (the speed where the last
    change was seen), and the current section is at least :data:`MIN_SECTION_S` old.
    """

    def __init__(self, t0_s: float) -> None:
        self.start_s = float(t0_s)  # start of the current section
        self.ref = math.nan

    def push(self, t_s: float, v_ms: float) -> bool:
        """Read the speed ``v_ms`` (m/s, NaN unknown) at ``t_s``; True when a section starts."""
        if not math.isfinite(v_ms):
            return False
        if not math.isfinite(self.ref):
            self.ref = v_ms
        elif abs(v_ms - self.ref) > SECTION_SPEED_CHANGE * max(self.ref, SECTION_SPEED_FLOOR_MS):
            self.ref = v_ms
            if t_s - self.start_s >= MIN_SECTION_S:  # a short section joins the next change's
                self.start_s = t_s
                return True
        return False


def speed_sections(times_s: np.ndarray, speed: Channel | None) -> list[tuple[int, int]]:
    """``[i0, i1)`` sample ranges of ``times_s`` with a speed within 10 % of their first speed.

    The speed is read every second; NaN speed continues the current section.
    Sections are at least :data:`MIN_SECTION_S` long (a change sooner than that
    after the section's start does not start a new one; a short last section
    joins the one before). Without a speed channel: one section.
    """
    n = times_s.size
    if speed is None or n == 0:
        return [(0, n)]
    grid = np.arange(times_s[0], times_s[-1], 1.0)
    v = np.abs(interp_channel(speed, grid))
    tracker = SectionTracker(times_s[0])
    keep = [times_s[0]] + [t for t, vi in zip(grid, v, strict=True) if tracker.push(t, vi)]
    if len(keep) > 1 and times_s[-1] - keep[-1] < MIN_SECTION_S:
        del keep[-1]  # a short last section joins the one before
    idx = [int(np.searchsorted(times_s, e)) for e in keep] + [n]
    return [(a, b) for a, b in zip(idx[:-1], idx[1:], strict=True) if b > a]


def section_f0(x: np.ndarray, fs: float, hcfg: HuntingConfig, whole_f0: float) -> float:
    """``f0`` of one section's samples ``x``, Hz (module docstring); ``whole_f0`` when none."""
    if hcfg.en14363_f0_hz:
        return float(hcfg.en14363_f0_hz)
    # under two 0.1 Hz segments, one segment over the whole section (none of it left out)
    bw = fs / x.size if x.size < 2 * fs / 0.1 else 0.1
    f0 = psd_peak_frequency(x, fs, hcfg.band_hz, bw)
    return f0 if math.isfinite(f0) else whole_f0


def en14363_signal(ch: Channel, hcfg: HuntingConfig, speed: Channel | None) -> En14363Signal:
    """The criterion's band-passed signal of one channel, section by section (module docstring).

    Raises
    ------
    InputError
        A section's ``f0 + 2 Hz`` reaches the channel's Nyquist frequency.
    """
    fs, x, n = ch.rate_hz, ch.samples, ch.n_samples
    f0_cfg = hcfg.en14363_f0_hz
    whole = float(f0_cfg) if f0_cfg else psd_peak_frequency(x, fs, hcfg.band_hz)
    sections = [(0, n)] if f0_cfg else speed_sections(ch.times_s, speed)
    out = {k: np.full(n, np.nan) for k in ("x_bp", "f0_hz", "band_low_hz", "band_high_hz")}
    clipped = np.zeros(n, dtype=bool)
    for i0, i1 in sections:
        f0 = whole if len(sections) == 1 else section_f0(x[i0:i1], fs, hcfg, whole)
        if not math.isfinite(f0):
            continue
        band, clip = en14363_band(f0)
        band = check_band(band, fs, "en14363 band f0 +- 2 Hz")
        # filter the section with a margin so its edges carry no filter transient
        pad = int(math.ceil(3 * fs / band[0]))
        a, b = max(0, i0 - pad), min(n, i1 + pad)
        out["x_bp"][i0:i1] = bandpass(x[a:b], fs, band)[i0 - a : i1 - a]
        out["f0_hz"][i0:i1], clipped[i0:i1] = f0, clip
        out["band_low_hz"][i0:i1], out["band_high_hz"][i0:i1] = band
    half, forced = window_half_widths(ch.times_s, speed, hcfg, fs)
    return En14363Signal(half_width=half, clipped=clipped, non_standard=forced, **out)
