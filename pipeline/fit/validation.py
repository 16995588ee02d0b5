"""Model vs measurement: the identified model driven by the measured bogie frames.

Per direction with bogie-frame channels: the identified model driven by the
measured bogie-frame cross-spectral matrix predicts every car-body and
equipment channel's PSD and its cross spectrum with a reference (bogie 1's
frame for the car body; the car body at the equipment for the equipment, the
seed's phase). Metrics per channel (:func:`model.identify.validation_metrics`):
``level_error_db`` (rms dB error of the PSD over the band), ``rms_ratio``
(band rms predicted / measured), ``phase_error_deg`` (coherence-weighted rms
phase error of the cross spectrum).
"""

from __future__ import annotations

import numpy as np

from model.identify import (
    csd_matrix,
    finest_bin_width,
    frame_input_model,
    frame_responses,
    predicted_csd,
    validation_metrics,
)
from model.identify.estimate import SegmentError
from model.params import EquipmentParams, VehicleParams
from pipeline.config import Config
from pipeline.fit.curves import comparison_curves
from pipeline.fit.equipment import (
    DIRECTIONS,
    EVENT_MAX_BIN_WIDTH_HZ,
    Fits,
    identified_equipment,
)
from pipeline.fit.frames import (
    MIN_CSD_SEGMENTS,
    FrameInputs,
    frame_inputs,
    output_point,
    positioned_car_body,
)
from pipeline.types import Channel, Run


def model_vs_measurement(
    run: Run,
    cfg: Config,
    vehicle: VehicleParams,
    equipment: tuple[EquipmentParams, ...],
    fits: Fits,
) -> dict:
    """``fit.json``'s ``model_vs_measurement``: per direction, the model against every channel.

    Directions without car-body (with a position) or equipment channels are
    left out; without bogie frames, or with a record too short, the direction
    holds ``{"skipped": reason}``.
    """
    out: dict[str, dict] = {}
    for d in DIRECTIONS:
        cbs = positioned_car_body(run, vehicle, d)
        names = {e.name for e in equipment}
        eqs = [c for c in run.select(role="equipment", direction=d) if c.equipment in names]
        if not cbs and not eqs:
            continue
        setup = frame_inputs(run, d, cbs + eqs)
        if isinstance(setup, str):
            out[d] = {"skipped": setup}
            continue
        try:
            out[d] = _compare(
                setup, cfg, vehicle, identified_equipment(equipment, fits, d), cbs, eqs, d
            )
        except SegmentError as exc:  # NaN gaps or a dead channel in one of them
            out[d] = {"skipped": f"{exc} (NaN gaps or a dead channel)"}
    return out


def _compare(
    setup: FrameInputs,
    cfg: Config,
    vehicle: VehicleParams,
    eq_params: list[EquipmentParams],
    cbs: list[Channel],
    eqs: list[Channel],
    d: str,
) -> dict:
    """Measured against predicted spectra of the car-body ``cbs`` and equipment ``eqs`` channels.

    ``setup.extra`` holds the channels ``cbs + eqs`` in that order.
    """
    q, fs = len(setup.inputs), setup.fs
    n = setup.inputs[0].size
    bw = max(0.1, finest_bin_width(n, fs, MIN_CSD_SEGMENTS))
    if bw > EVENT_MAX_BIN_WIDTH_HZ:
        return {"skipped": "record too short for a spectral comparison"}
    freqs, s, nseg = csd_matrix([*setup.inputs, *setup.extra], fs, bw, tuple(cfg.analysis.band_hz))
    channels = cbs + eqs
    points = [output_point(vehicle, c, d) for c in cbs] + [f"equipment_{c.equipment}" for c in eqs]
    h = frame_responses(frame_input_model(vehicle, eq_params, d), freqs, setup.input_names, points)
    s_out, s_io = predicted_csd(h, s[:, :q, :q])
    rows = []
    for j, ch in enumerate(channels):
        ref = _reference(ch, cbs)
        if ref is None:
            meas_x, mod_x, sref = s[:, 0, q + j], s_io[:, 0, j], s[:, 0, 0]
            ref_name = "+".join(setup.input_channels[0])
        else:
            meas_x, mod_x = s[:, q + ref, q + j], s_out[:, ref, j]
            sref, ref_name = s[:, q + ref, q + ref], cbs[ref].name
        psd_m, psd_p = s[:, q + j, q + j].real, s_out[:, j, j].real
        coh = np.abs(meas_x) ** 2 / np.maximum(sref.real * psd_m, 1e-300)
        rows.append(
            {
                "channel": ch.name,
                "role": ch.role,
                "reference": ref_name,
                **validation_metrics(psd_m, psd_p, meas_x, mod_x, coh),
                "curves": comparison_curves(freqs, psd_m, psd_p, meas_x, mod_x, coh),
            }
        )
    return {
        "inputs": setup.input_channels,
        "bin_width_hz": bw,
        "n_segments": nseg,
        "channels": rows,
    }


def _reference(ch: Channel, cbs: list[Channel]) -> int | None:
    """Index in ``cbs`` of the car body at an equipment channel's equipment (None: bogie 1)."""
    if ch.role != "equipment":
        return None
    for i, c in enumerate(cbs):
        if c.at_equipment == ch.equipment:
            return i
    return None
