"""``frame_csd.npz``: the measured bogie-frame cross-spectral matrix and the model it drives.

Written by the fit stage beside ``fit.json`` for ``railvib tune``, which works
on processed runs without their config. Per direction with bogie-frame
channels: the Welch cross-spectral matrix of the per-bogie mean frame
accelerations (:func:`pipeline.fit.frames.frame_inputs`, the estimator of
:func:`model.identify.csd_matrix`, (m/s^2)^2/Hz, ``S_cd = mean(conj(X_c)
X_d)``) over :func:`tune_band` at the resolution of the model-vs-measurement
comparison (at least 15 segments, no finer than 0.1 Hz), and the car-body
floor channels with their model positions. ``meta`` (a JSON string) holds the
config's vehicle and equipment as :mod:`model.params` fields (SI), each
equipment's mount limits, and per direction the inputs, channels, the floor
channels left out (``floor_left_out``: no model position), bin width, segment
count, or ``{"skipped": reason}``. Arrays: ``<direction>_freqs_hz``
``(nf,)`` and ``<direction>_csd`` ``(nf, q, q)`` complex.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from model.identify import csd_matrix, finest_bin_width
from model.identify.estimate import SegmentError
from model.params import EquipmentParams, InnerStage, ModeParams, VehicleParams
from pipeline.config import Config
from pipeline.fit.equipment import DIRECTIONS, EVENT_MAX_BIN_WIDTH_HZ
from pipeline.fit.frames import MIN_CSD_SEGMENTS, frame_inputs, positioned_car_body
from pipeline.tables import write_bytes_atomic
from pipeline.types import Channel, Run

FRAME_CSD = "frame_csd.npz"
#: highest frequency stored, Hz (the car body's flexible modes lie at 6-12 Hz, Wd/Wb to 80 Hz)
TUNE_TOP_HZ = 30.0
#: ``meta`` format version
VERSION = 1


def tune_band(cfg: Config, fs: float) -> tuple[float, float]:
    """``[analysis] band_hz``'s low end to :data:`TUNE_TOP_HZ` (below 0.4 fs), Hz."""
    return float(cfg.analysis.band_hz[0]), min(TUNE_TOP_HZ, 0.4 * fs)


def _floor(ch: Channel, equipment: tuple[EquipmentParams, ...]) -> dict | None:
    """A floor channel's name and model position (at its equipment's centre without one), m."""
    x = ch.position_m
    if x is None:
        x = next((e.position_m for e in equipment if e.name == ch.at_equipment), None)
    return None if x is None else {"channel": ch.name, "position_m": float(x)}


def _direction(run: Run, cfg: Config, vehicle, equipment, d: str) -> tuple[dict, dict]:
    """``(meta entry, arrays)`` of direction ``d``."""
    channels = positioned_car_body(run, vehicle, d)
    floor = [f for f in (_floor(c, equipment) for c in channels) if f is not None]
    used = {f["channel"] for f in floor}
    left_out = [c.name for c in run.select(role="car_body", direction=d) if c.name not in used]
    if not floor:
        return {"skipped": f"no car_body {d} channel with a position"}, {}
    setup = frame_inputs(run, d, [])
    if isinstance(setup, str):
        return {"skipped": setup}, {}
    n, fs = setup.inputs[0].size, setup.fs
    bw = max(0.1, finest_bin_width(n, fs, MIN_CSD_SEGMENTS))
    if bw > EVENT_MAX_BIN_WIDTH_HZ:
        return {"skipped": "record too short for the frame cross-spectral matrix"}, {}
    try:
        freqs, s, nseg = csd_matrix(setup.inputs, fs, bw, tune_band(cfg, fs))
    except SegmentError as exc:
        return {"skipped": f"{exc} (NaN gaps or a dead channel)"}, {}
    meta = {
        "inputs": setup.input_names,
        "input_channels": setup.input_channels,
        "floor": floor,
        "floor_left_out": left_out,
        "bin_width_hz": bw,
        "n_segments": nseg,
        "duration_s": n / fs,
    }
    return meta, {f"{d}_freqs_hz": freqs, f"{d}_csd": s}


def _limits(cfg: Config) -> dict:
    return {
        e.name: {
            "max_static_deflection_mm": e.max_static_deflection_mm,
            "mount_stroke_mm": e.mount_stroke_mm,
            "mount_count": e.mount_count,
        }
        for e in cfg.equipment
    }


def write_frame_csd(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    out_dir: Path,
) -> Path:
    """Write the run's ``frame_csd.npz`` into ``out_dir`` (atomically); returns its path."""
    meta: dict = {
        "version": VERSION,
        "run": run.name,
        "vehicle": asdict(vehicle),
        "equipment": [asdict(e) for e in equipment],
        "limits": _limits(cfg),
        "directions": {},
    }
    arrays: dict[str, np.ndarray] = {}
    for d in DIRECTIONS:
        meta["directions"][d], arr = _direction(run, cfg, vehicle, equipment, d)
        arrays.update(arr)
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **arrays)
    return write_bytes_atomic(buf.getvalue(), Path(out_dir) / FRAME_CSD)


def _vehicle(d: dict) -> VehicleParams:
    modes = tuple(ModeParams(**m) for m in d.pop("modes"))
    return VehicleParams(**d, modes=modes)


def _equipment(d: dict) -> EquipmentParams:
    inner = d.pop("inner")
    return EquipmentParams(**d, inner=InnerStage(**inner) if inner else None)


def _check_directions(meta: dict, arrays: dict) -> None:
    """Raise ``ValueError`` when a stored direction's entry or arrays are not there."""
    if not isinstance(meta.get("limits"), dict) or not isinstance(meta.get("directions"), dict):
        raise ValueError("no limits or directions")
    for d, entry in meta["directions"].items():
        if "skipped" in entry:
            continue
        for key in ("inputs", "floor", "duration_s"):
            if key not in entry:
                raise ValueError(f"direction {d!r} without {key!r}")
        f, s = arrays.get(f"{d}_freqs_hz"), arrays.get(f"{d}_csd")
        if (
            f is None
            or s is None
            or s.shape != (f.size, len(entry["inputs"]), len(entry["inputs"]))
        ):
            raise ValueError(f"the {d} arrays are missing or do not match its inputs")


def read_frame_csd(path: Path) -> tuple[dict, VehicleParams, tuple[EquipmentParams, ...], dict]:
    """``(meta, vehicle, equipment, arrays)`` of a ``frame_csd.npz`` (see the module docstring).

    Raises
    ------
    ValueError
        Not such a file, or another version (the message names the file).
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("meta")))
        if meta.get("version") != VERSION:
            raise ValueError(f"version {meta.get('version')!r}, expected {VERSION}")
        vehicle = _vehicle(dict(meta["vehicle"]))
        equipment = tuple(_equipment(dict(e)) for e in meta["equipment"])
        _check_directions(meta, arrays)
    except (
        OSError,
        EOFError,
        ValueError,
        KeyError,
        TypeError,
        AttributeError,
        zipfile.BadZipFile,
    ) as exc:
        raise ValueError(f"{path}: not a railvib {FRAME_CSD} ({exc})") from None
    return meta, vehicle, equipment, arrays
