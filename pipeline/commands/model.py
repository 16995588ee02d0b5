"""CLI handlers of the model commands: ``design``, ``model frf``, ``model seed-figures``, ``simulate``.

This module is the bridge between the config file and :mod:`model`: it turns a
:class:`pipeline.config.Config` into the model's frozen parameter objects
(:func:`model_params`, :func:`sensor_specs`, :func:`simulation_settings`), and does
the file I/O (atomic writes). Bad input raises :class:`~pipeline.errors.InputError`
naming the file, key or value.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from model.roles import TRACK_ROLES
from pipeline.config import Config, load_config
from pipeline.errors import InputError
from pipeline.params import model_params
from pipeline.tables import write_bytes_atomic, write_json_atomic

#: Start of every simulated run, ns since the Unix epoch (2024-01-01T00:00:00Z).
MAX_FREQUENCIES = 1_000_000
#: Longest simulated run, s: the simulator holds whole records (~13 MB per simulated second).
MAX_SIM_DURATION_S = 600.0


def sensor_specs(cfg: Config):
    """The config's ``[[channels]]`` as :class:`model.simulate.SensorSpec` (unit factors to SI)."""
    from model.simulate import SensorSpec

    return [
        SensorSpec(
            name=c.name,
            role=c.role,
            direction=c.direction,
            bogie=c.bogie,
            equipment=c.equipment,
            at_equipment=c.at_equipment,
            position_m=c.position_m,
            unit_scale=c.to_si,
            range=c.range,
        )
        for c in cfg.channels
    ]


def simulation_settings(cfg: Config, duration_s: float, seed: int):
    """:class:`model.simulate.SimulationSettings` from ``[simulate]`` and the command line."""
    from model.excitation import HuntingSpec
    from model.simulate import SimulationSettings

    s = cfg.simulate
    hunting = tuple(
        HuntingSpec(h.t_start_s, h.t_end_s, h.frequency_hz, h.amplitude_ms2, h.bogie, h.ramp_s)
        for h in s.hunting
    )
    return SimulationSettings(
        duration_s=duration_s,
        speed_kmh=s.speed_kmh,
        start_km=s.start_km,
        hunting=hunting,
        noise_ms2=s.noise_ms2,
        seed=seed,
        frame_rms_ms2=s.frame_rms_ms2,
        frame_band_hz=tuple(s.frame_band_hz),
        electromagnetic_ms2=s.electromagnetic_ms2,
        rotating_ms2=s.rotating_ms2,
        axle_box_noise_ms2=s.axle_box_noise_ms2,
        longitudinal_rms_ms2=s.longitudinal_rms_ms2,
        track_wavelengths_m=tuple(s.track_wavelengths_m),
    )


# --- design -------------------------------------------------------------------------------


def design_report(cfg: Config, path: str = "<config>") -> dict:
    """The contract's ``design --json`` document of a config."""
    from model.design import design

    vehicle, equipment = model_params(cfg, path)
    try:
        results = design(vehicle, equipment)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    return {"equipment": [r.to_json() for r in results]}


def _design_text(doc: dict, path: str) -> str:
    if not doc["equipment"]:
        return f"{path}: no [[equipment]]; nothing to design\n"
    lines = []
    for e in doc["equipment"]:
        lo, hi = e["design_range_hz"]
        rng = f"{lo:.2f}-{hi:.2f} Hz" if hi is not None else f">= {lo:.2f} Hz"
        dh = e["den_hartog_frequency_hz"]
        dh_s = (
            f"{dh:.2f} Hz / zeta {e['den_hartog_damping_ratio']:.3f}" if dh is not None else "n/a"
        )
        verdict = "within design" if e["within_design"] else "OUTSIDE design"
        lines += [
            f"{e['name']}: type {e['type']} ({e['theory']}), {verdict}",
            f"  nominal {e['nominal_frequency_hz']:.2f} Hz ({e['direction']}), range {rng}, "
            f"Den Hartog {dh_s}, mu*Y^2 {e['effective_mass_ratio'] or 0:.4f}",
            f"  rule: {e['rule']}",
            f"  {e['advice']}",
        ]
    return "\n".join(lines) + "\n"


def cmd_design(args: argparse.Namespace) -> int:
    """``railvib design --config C.toml [--json]``: classify and check every equipment."""
    cfg = load_config(args.config)
    doc = design_report(cfg, str(args.config))
    if args.json:
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        print(_design_text(doc, str(args.config)), end="")
    return 0


# --- model frf ----------------------------------------------------------------------------


def parse_freq(text: str) -> np.ndarray:
    """Frequencies of ``START:STOP:STEP`` (Hz, STOP included when on the grid).

    Raises
    ------
    InputError
        Not three numbers, a negative start, stop <= start, step <= 0 or too many points.
    """
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--freq={text!r}: expected START:STOP:STEP in Hz, e.g. 0.5:20:0.01"
        ) from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise InputError(f"--freq={text!r}: values must be finite")
    if start < 0 or stop <= start or step <= 0:
        raise InputError(f"--freq={text!r}: need 0 <= START < STOP and STEP > 0")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > MAX_FREQUENCIES:
        raise InputError(f"--freq={text!r}: {n} frequencies, more than {MAX_FREQUENCIES}")
    return start + step * np.arange(n)


_EXCITATIONS = {"vertical": ("wheelsets-in-phase",), "lateral": ("bogie1", "bogie2")}


def frf_table(
    cfg: Config, direction: str, excitation: str, freqs: np.ndarray, path: str = "<config>"
) -> dict[str, np.ndarray]:
    """The contract's FRF columns: ``frequency_hz``, then ``<out>_mag``, ``<out>_phase_deg``."""
    from model.frf import contract_outputs, excitation_vector, frf, magnitude_phase
    from model.lateral import lateral_model
    from model.vertical import vertical_model

    if excitation not in _EXCITATIONS[direction]:
        raise InputError(
            f"--excitation={excitation!r} does not apply to --direction={direction} "
            f"(use {' or '.join(_EXCITATIONS[direction])})"
        )
    vehicle, equipment = model_params(cfg, path)
    build = vertical_model if direction == "vertical" else lateral_model
    model = build(vehicle, equipment)
    outputs = contract_outputs(model, [e.name for e in equipment])
    h = frf(model, freqs, excitation_vector(model, excitation), outputs)
    mag, phase = magnitude_phase(h)
    cols = {"frequency_hz": freqs}
    for i, name in enumerate(outputs):
        cols[f"{name}_mag"] = mag[:, i]
        cols[f"{name}_phase_deg"] = phase[:, i]
    return cols


def csv_bytes(columns: dict[str, np.ndarray]) -> bytes:
    """A CSV of equal-length float columns (``%.10g``)."""
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    np.savetxt(buf, np.column_stack(list(columns.values())), delimiter=",", fmt="%.10g")
    return buf.getvalue().encode()


def cmd_model_frf(args: argparse.Namespace) -> int:
    """``railvib model frf``: the model's frequency response to a CSV file."""
    freqs = parse_freq(args.freq)
    cfg = load_config(args.config)
    cols = frf_table(cfg, args.direction, args.excitation, freqs, str(args.config))
    write_bytes_atomic(csv_bytes(cols), args.out)
    return 0


# --- seed figures -------------------------------------------------------------------------


def _plot_figure6(out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from model import seed

    fig, ax = plt.subplots(figsize=(7, 4))
    res = {}
    for tuning in (11.0, 7.0):
        f, a = seed.figure6_spectrum(tuning)
        ax.plot(f, a, label=f"equipment tuned to {tuning:g} Hz")
        res[f"tuned_{tuning:g}hz_ms2"] = float(seed.figure6_response(np.array([7.0]), tuning)[0])
    ax.set(
        xlim=(0, 20),
        xlabel="frequency (Hz)",
        ylabel="car-body acceleration amplitude (m/s²)",
        title="Seed Figure 6: car body under 7 Hz bogie hunting",
    )
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "figure6.png", dpi=120)
    plt.close(fig)
    return res


def _plot_figure7(out: Path) -> dict:
    import matplotlib.pyplot as plt

    from model import seed

    freqs = np.linspace(2.0, 16.0, 1401)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    cols, res = {"frequency_hz": freqs}, {}
    for f_e in (None, 8.0, 9.0, 10.0):
        cb, eq = seed.figure7_response(freqs, f_e)
        label = "rigid" if f_e is None else f"elastic {f_e:g} Hz"
        key = "rigid" if f_e is None else f"elastic_{f_e:g}hz"
        a1.plot(freqs, cb, label=label)
        a2.plot(freqs, eq, label=label)
        cols[f"{key}_carbody"], cols[f"{key}_equipment"] = cb, eq
        res[key] = {"peak_hz": float(freqs[np.argmax(cb)]), "peak_magnification": float(cb.max())}
    a1.set(xlabel="frequency (Hz)", ylabel="magnification", title="(a) car-body centre")
    a2.set(xlabel="frequency (Hz)", title="(b) equipment")
    a1.legend()
    fig.suptitle("Seed Figure 7: 4 t equipment at the centre, wheelsets in phase")
    fig.tight_layout()
    fig.savefig(out / "figure7.png", dpi=120)
    plt.close(fig)
    write_bytes_atomic(csv_bytes(cols), out / "figure7.csv")
    return res


def cmd_seed_figures(args: argparse.Namespace) -> int:
    """``railvib model seed-figures --out DIR``: Figures 6 and 7 and the seed's examples."""
    from model import seed

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out={str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    f_dva, zeta_dva, mu_eff = seed.damped_dva_example()
    doc = {
        "figure6": _plot_figure6(out),
        "figure7": _plot_figure7(out),
        "damped_dva_example": {
            "frequency_hz": f_dva,
            "damping_ratio": zeta_dva,
            "effective_mass_ratio": mu_eff,
            "seed_value_hz": 9.8,
        },
        "field_converter_frequency_hz": seed.field_converter_frequency_hz(),
    }
    write_json_atomic(doc, out / "seed_examples.json")
    return 0


# --- simulate -----------------------------------------------------------------------------


def _split_source(source: str) -> tuple[str, str] | None:
    topic, sep, field = source.rpartition(":")
    return (topic, field) if sep and topic and field else None


def sim_start_ns(cfg: Config) -> int:
    """The simulated logger clock at t = 0, ns since the Unix epoch (``[simulate] start_utc``)."""
    start = cfg.simulate.start_utc
    if start.tzinfo is None:  # a TOML local date-time: taken as UTC
        start = start.replace(tzinfo=UTC)
    return (start - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


def mcap_series(cfg: Config, run) -> tuple[list, list]:
    """Group simulated channels into :mod:`pipeline.io.mcap.writer` array and scalar series."""
    from pipeline.io.mcap.writer import ArraySeries, ScalarSeries

    arrays: dict[str, dict] = {}
    scalars = []
    t0_ns = sim_start_ns(cfg)
    for ch, sim in zip(cfg.channels, run.channels, strict=True):
        parts = _split_source(ch.source)
        if parts is None:
            raise InputError(
                f"channel {ch.name!r}: source={ch.source!r} is not TOPIC:FIELD, needed for MCAP output"
            )
        topic, field = parts
        if ch.role in TRACK_ROLES:
            times = t0_ns + np.round(np.arange(sim.samples.size) * 1e9 / sim.rate_hz).astype(
                np.int64
            )
            scalars.append(ScalarSeries(topic, field, times, sim.samples))
            continue
        entry = arrays.setdefault(topic, {"rate": sim.rate_hz, "fields": {}})
        if entry["rate"] != sim.rate_hz:
            raise InputError(
                f"channel {ch.name!r}: topic {topic!r} mixes {entry['rate']:g} Hz and {sim.rate_hz:g} Hz channels"
            )
        if field in entry["fields"]:
            raise InputError(f"channel {ch.name!r}: {topic}:{field} is used twice")
        entry["fields"][field] = sim.samples
    series = [ArraySeries(t, e["fields"], e["rate"], t0_ns) for t, e in arrays.items()]
    return series, scalars


def csv_files(cfg: Config, run) -> list:
    """One CSV file per sample rate; a channel's column is its source, or its name for a TOPIC:FIELD source."""
    from pipeline.io.csv.writer import CsvFile

    groups: dict[float, dict[str, np.ndarray]] = {}
    for ch, sim in zip(cfg.channels, run.channels, strict=True):
        column = ch.name if _split_source(ch.source) else ch.source
        groups.setdefault(sim.rate_hz, {})[column] = sim.samples
    files = []
    for rate, cols in sorted(groups.items(), reverse=True):
        n = len(next(iter(cols.values())))
        files.append(CsvFile(f"channels_{rate:g}hz.csv", np.arange(n) / rate, cols))
    return files


def truth_path(out: Path) -> Path:
    """``<stem>.truth.json`` beside the run (beside the directory for a CSV-directory run)."""
    return out.with_name(f"{out.stem if out.suffix == '.mcap' else out.name}.truth.json")


def cmd_simulate(args: argparse.Namespace) -> int:
    """``railvib simulate``: a synthetic run with known truth from the config's model."""
    from model.simulate import simulate_run

    if not (math.isfinite(args.duration) and 0 < args.duration <= MAX_SIM_DURATION_S):
        raise InputError(
            f"--duration={args.duration!r}: expected seconds in (0, {MAX_SIM_DURATION_S:g}]"
        )
    out = Path(args.out)
    if out.suffix.lower() == ".csv" or (out.suffix and out.suffix.lower() != ".mcap"):
        raise InputError(
            f"--out={str(out)!r}: expected RUN.mcap or a directory for a CSV-directory run"
        )
    cfg = load_config(args.config)
    if not cfg.channels:
        raise InputError(f"{args.config}: no [[channels]] to simulate")
    vehicle, equipment = model_params(cfg, str(args.config))
    settings = simulation_settings(cfg, float(args.duration), int(args.seed))
    run = simulate_run(vehicle, equipment, sensor_specs(cfg), settings)
    if out.suffix.lower() == ".mcap":
        from pipeline.io.mcap.writer import write_mcap_run

        arrays, scalars = mcap_series(cfg, run)
        write_mcap_run(out, arrays, scalars, encoding=args.encoding)
    else:
        from pipeline.io.csv.writer import write_csv_run

        if out.exists() and not out.is_dir():
            raise InputError(f"--out={str(out)!r} exists and is not a directory")
        write_csv_run(out, csv_files(cfg, run))
    truth = dict(
        run.truth, config=str(args.config), output=str(out), channels=[c.name for c in run.channels]
    )
    write_json_atomic(truth, truth_path(out))
    return 0
