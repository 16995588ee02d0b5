"""The ``[analysis]`` table and its ``[analysis.hunting]`` criteria."""

from __future__ import annotations

from typing import Literal

from msgspec import field

from pipeline.config.base import (
    AnalysisRate,
    AtLeastOne,
    AtLeastTwo,
    BinWidth,
    ComfortBlock,
    Frequency,
    NonNegative,
    PeakCount,
    Positive,
    Ratio,
    SperlingWindow,
    Table,
    WideBinWidth,
)


class HuntingConfig(Table, kw_only=True):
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
    en14363_f0_hz: Frequency | None = (
        None  # instability frequency; default: the PSD peak in band_hz
    )
    en14363_limit_ms2: Positive | None = None  # default (12 - m_bogie/5)/2, m in t
    # the kinematic mode's damping ratio below which a run / watch warns (hunting margin)
    warning_damping_ratio: Ratio = 0.05

    def _check(self) -> None:
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz={list(self.band_hz)} must be [low, high] with low < high")


class AnalysisConfig(Table, kw_only=True):
    band_hz: tuple[Positive, Positive] = (0.5, 15.0)
    rate_hz: AnalysisRate = 500.0  # divides 1/2/2.5/5/10 kHz; see pipeline.dsp.decimate
    bin_width_hz: BinWidth = 0.1
    wide_bin_width_hz: WideBinWidth = 0.25  # raw-rate (wide-band) Welch PSD bin width
    peak_count: PeakCount = 5  # peaks per channel in peaks.parquet
    peak_prominence_db: Positive = 6.0  # minimum PSD peak prominence
    label_tolerance_hz: Positive = 0.3  # a peak within this of a known frequency gets its label
    min_event_segments: AtLeastOne = 3  # Welch segments per event spectrum
    comfort_block_s: ComfortBlock = 300.0  # EN 12299 evaluation block
    sperling_window_s: SperlingWindow = 5.0  # GB/T 5599-2019; 18 for the classic evaluation
    # EN 14363 car-body limits, [lateral, vertical], m/s^2: statistical maximum and rms
    en14363_carbody_max_ms2: tuple[Positive, Positive] = (3.0, 3.0)
    en14363_carbody_rms_ms2: tuple[Positive, Positive] = (0.5, 0.75)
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
