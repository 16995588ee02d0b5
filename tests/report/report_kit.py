"""Synthetic run contexts for the report and recording tests (seeded, small, no analysis module).

Imported as ``report_kit`` (a unique name: ``conftest`` clashes across test folders).

The run: 60 s at 500 Hz; a bogie frame hunting at 7.6 Hz (10 m/s^2) in three
episodes; the car body responding at 0.1x; the converter on a 6.8 Hz,
zeta = 0.1 mount driven by the car body (so the measured transmissibility is
a known 1-DOF curve); speed 250 km/h; position from km 12.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from railvib_testkit import channel_toml
from scipy import signal

from model.roles import TRACK_ROLES
from pipeline.config import load_config
from pipeline.context import RunContext
from pipeline.tables import make_table
from pipeline.types import Channel, QualityRow, Run
from pipeline.wide.lane import ENVELOPE_S, Envelope, WideResult, WideSpectrum
from pipeline.wide.quality import quality_table

FS = 500.0
DURATION_S = 60.0
HUNT_HZ = 7.6
EPISODES = ((8.0, 14.0), (25.0, 31.5), (44.0, 52.0))  # s
FN_HZ, ZETA = 6.8, 0.1


def _channels_toml() -> str:
    return "".join(
        [
            channel_toml(
                "frame1_lat", "frame1_lat", "bogie_frame", "m/s^2", direction="lateral", bogie=1
            ),
            channel_toml(
                "cb_lat",
                "cb_lat",
                "car_body",
                "m/s^2",
                direction="lateral",
                at_equipment="converter",
            ),
            channel_toml(
                "conv_lat",
                "conv_lat",
                "equipment",
                "m/s^2",
                direction="lateral",
                equipment="converter",
            ),
            channel_toml(
                "cb_vert",
                "cb_vert",
                "car_body",
                "m/s^2",
                direction="vertical",
                at_equipment="converter",
            ),
            channel_toml(
                "conv_vert",
                "conv_vert",
                "equipment",
                "m/s^2",
                direction="vertical",
                equipment="converter",
            ),
            channel_toml("speed", "speed", "speed", "km/h"),
            channel_toml("position", "position", "position", "km"),
        ]
    )


def _mount(x: np.ndarray, fn: float, zeta: float, fs: float) -> np.ndarray:
    w = 2 * math.pi * fn
    b, a = signal.bilinear([2 * zeta * w, w * w], [1, 2 * zeta * w, w * w], fs=fs)
    return signal.lfilter(b, a, x)


def _envelope(x: np.ndarray, t0: float, fs: float) -> Envelope:
    per = max(1, int(round(ENVELOPE_S * fs)))
    n = (x.size // per) * per
    m = x[:n].reshape(-1, per)
    return Envelope(t0 + np.arange(m.shape[0]) * per / fs, m.min(axis=1), m.max(axis=1))


def synthetic_run(rng: np.random.Generator) -> tuple[Run, dict[str, np.ndarray]]:
    t = np.arange(int(DURATION_S * FS)) / FS
    env = np.zeros_like(t)
    for a, b in EPISODES:
        env += np.clip(np.minimum(t - a, b - t) / 0.5, 0, 1)
    frame = 10.0 * env * np.sin(2 * math.pi * HUNT_HZ * t) + 0.5 * rng.normal(size=t.size)
    cb_lat = 0.1 * frame + 0.05 * rng.normal(size=t.size)
    conv_lat = _mount(cb_lat, FN_HZ, ZETA, FS) + 0.01 * rng.normal(size=t.size)
    cb_vert = 0.2 * np.sin(2 * math.pi * 13.5 * t) + 0.05 * rng.normal(size=t.size)
    conv_vert = _mount(cb_vert, 11.0, 0.08, FS) + 0.1 * np.sin(2 * math.pi * 49.0 * t)
    data = {
        "frame1_lat": frame,
        "cb_lat": cb_lat,
        "conv_lat": conv_lat,
        "cb_vert": cb_vert,
        "conv_vert": conv_vert,
    }
    kinds = {
        "frame1_lat": dict(role="bogie_frame", direction="lateral", bogie=1),
        "cb_lat": dict(role="car_body", direction="lateral", at_equipment="converter"),
        "conv_lat": dict(role="equipment", direction="lateral", equipment="converter"),
        "cb_vert": dict(role="car_body", direction="vertical", at_equipment="converter"),
        "conv_vert": dict(role="equipment", direction="vertical", equipment="converter"),
    }
    chans = {
        n: Channel(n, samples=x, rate_hz=FS, source=n, provenance=("synthetic",), **kinds[n])
        for n, x in data.items()
    }
    t_trk = np.arange(int(DURATION_S * 10)) / 10
    chans["speed"] = Channel("speed", "speed", np.full(t_trk.size, 250 / 3.6), 10.0)
    chans["position"] = Channel("position", "position", 12000 + 250 / 3.6 * t_trk, 10.0)
    quality = tuple(
        QualityRow(n, c.rate_hz, c.n_samples, c.t0_s, c.t_end_s) for n, c in chans.items()
    )
    quality = quality[:-1] + (
        QualityRow("position", 10.0, t_trk.size, 0.0, t_trk[-1], 1, 0.3, 3, 0.0, ("gap of 0.3 s",)),
    )
    run = Run("synthetic-run", "/nonexistent/synthetic-run.mcap", chans, quality)
    return run, data


def _wide(run: Run) -> WideResult:
    spectra, envelopes = {}, {}
    for ch in run:
        envelopes[ch.name] = _envelope(ch.samples, ch.t0_s, ch.rate_hz)
        if ch.role in TRACK_ROLES:
            continue
        f, p = signal.welch(ch.samples, fs=ch.rate_hz, nperseg=int(ch.rate_hz / 0.25))
        spectra[ch.name] = WideSpectrum(f, p, 29, ch.rate_hz)
    return WideResult(run, spectra, envelopes, {c.name: c.rate_hz for c in run})


def event_table(run_name: str, episodes=EPISODES):
    rows = [
        {
            "run": run_name,
            "event": i,
            "bogie": 1,
            "channel": "frame1_lat",
            "t_start_s": a + 0.5,
            "t_end_s": b - 0.5,
            "duration_s": b - a - 1.0,
            "frequency_hz": HUNT_HZ,
            "peak_ms2": 10.0 + i,
            "rms_ms2": 7.0,
            "n_cycles": int((b - a - 1.0) * HUNT_HZ),
            "criterion": "uic515",
            "speed_kmh": 250.0,
            "position_km": 12.0 + a * 250 / 3600,
        }
        for i, (a, b) in enumerate(episodes, start=1)
    ]
    return make_table("events", rows)


def _fit_curves() -> dict:
    f = np.linspace(3.0, 14.0, 60)
    r = f / FN_HZ
    h = (1 + 2j * ZETA * r) / (1 - r**2 + 2j * ZETA * r)
    return {
        "frequency_hz": f.tolist(),
        "measured_ratio": (np.abs(h) * 1.02).tolist(),
        "measured_phase_deg": np.degrees(np.angle(h)).tolist(),
        "model_ratio": np.abs(h).tolist(),
        "model_phase_deg": np.degrees(np.angle(h)).tolist(),
        "coherence": np.full(f.size, 0.97).tolist(),
    }


def _model_vs_measurement() -> dict:
    f = np.linspace(0.5, 15.0, 80)
    psd = 1e-3 / (1 + ((f - HUNT_HZ) / 0.3) ** 2)
    curves = {
        "frequency_hz": f.tolist(),
        "measured_psd": psd.tolist(),
        "model_psd": (0.9 * psd).tolist(),
    }
    row = {
        "role": "car_body",
        "reference": "frame1_lat",
        "level_error_db": 0.46,
        "rms_ratio": 0.95,
        "phase_error_deg": 8.0,
        "curves": curves,
    }
    return {
        "lateral": {"channels": [dict(row, channel="cb_lat"), dict(row, channel="conv_lat")]},
        "vertical": {"skipped": "no bogie_frame vertical channel"},
    }


def fit_dict(run_name: str) -> dict:
    return {
        "model_vs_measurement": _model_vs_measurement(),
        "run": run_name,
        "hunting_frequency_hz": HUNT_HZ,
        "equipment": [
            {
                "name": "converter",
                "direction": "lateral",
                "suspension_frequency_hz": FN_HZ,
                "suspension_frequency_ci95_hz": [6.7, 6.9],
                "damping_ratio": ZETA,
                "damping_ratio_ci95": [0.09, 0.11],
                "nominal_frequency_hz": 6.8,
                "type": "A",
                "design_range_hz": [5.0, 35.4],
                "within_design": True,
                "nrmse": 0.05,
                "transmissibility": _fit_curves(),
                "events": [
                    {
                        "event": 1,
                        "t_start_s": 8.5,
                        "t_end_s": 13.5,
                        "suspension_frequency_hz": 6.75,
                        "suspension_frequency_ci95_hz": [6.6, 6.9],
                        "damping_ratio": 0.1,
                        "damping_ratio_ci95": [0.08, 0.12],
                        "nrmse": 0.07,
                        "status": "ok",
                    }
                ],
            }
        ],
        "carbody_modes": [
            {
                "name": "diamond",
                "direction": "lateral",
                "frequency_hz": 8.5,
                "frequency_ci95_hz": [8.4, 8.6],
                "damping_ratio": 0.03,
                "damping_ratio_ci95": [0.02, 0.04],
                "nrmse": 0.08,
            }
        ],
    }


def analysis_tables(run_name: str) -> dict:
    peaks = make_table(
        "peaks",
        [
            {
                "run": run_name,
                "event": k,
                "channel": ch,
                "rank": 1,
                "frequency_hz": f,
                "amplitude_ms2": 1.0,
                "label": lab,
            }
            for k in (0, 1, 2, 3)
            for ch, f, lab in (("cb_lat", HUNT_HZ, "hunting"), ("conv_lat", 6.8, "suspension"))
        ],
    )
    coupling = make_table(
        "coupling",
        [
            {
                "run": run_name,
                "event": 0,
                "equipment": "converter",
                "direction": "lateral",
                "label": "hunting",
                "frequency_hz": HUNT_HZ,
                "cb_amplitude_ms2": 0.6,
                "equipment_amplitude_ms2": 0.9,
                "ratio": 1.5,
                "phase_deg": -120.0,
                "coherence": 0.98,
            }
        ],
    )
    comfort = make_table(
        "comfort",
        [
            {
                "run": run_name,
                "channel": ch,
                "t_start_s": a,
                "t_end_s": a + 20.0,
                "sperling_wz": 2.0 + 0.1 * i,
                "nmv": None,
            }
            for i, a in enumerate((0.0, 20.0, 40.0))
            for ch in ("cb_lat", "cb_vert")
        ],
    )
    return {"peaks": peaks, "coupling": coupling, "comfort": comfort}


def bare_context(cfg_path: Path, out: Path) -> RunContext:
    """Only ingest ran: no analysis, no fit, just the quality table."""
    run, _ = synthetic_run(np.random.default_rng(20261213))
    out.mkdir(parents=True, exist_ok=True)
    ctx = RunContext(run.name, load_config(cfg_path), str(cfg_path), _wide(run), out)
    return ctx.with_stage("ingest", tables={"quality": quality_table(run)})


def full_context(bare: RunContext) -> RunContext:
    """Events, peaks, coupling, comfort tables and a fit (as the later stages would leave)."""
    tables = dict(bare.tables, events=event_table(bare.name), **analysis_tables(bare.name))
    ctx = bare.with_stage("analysis", tables=tables)
    return ctx.with_stage("fit", fit=fit_dict(bare.name))


def channels_toml() -> str:
    return _channels_toml()
