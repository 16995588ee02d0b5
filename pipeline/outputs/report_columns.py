"""The columns the run and campaign reports show of each table, and a row's verdict class.

Column names are the contract's (:data:`pipeline.tables.SCHEMAS` for the
Parquet tables, the ``fit.json`` keys for the identification); the reports
show these subsets, in this order.
"""

from __future__ import annotations

from collections.abc import Mapping

from pipeline.tables import SCHEMAS

#: rows of ``events.parquet`` (every hunting event)
EVENT_COLUMNS = (
    "event",
    "bogie",
    "channel",
    "role",
    "criterion",
    "t_start_s",
    "t_end_s",
    "duration_s",
    "frequency_hz",
    "peak_ms2",
    "rms_ms2",
    "n_cycles",
    "speed_kmh",
    "position_km",
    "equivalent_conicity",
    "non_standard",
    "unreliable",
)
#: ``fit.json`` ``equipment`` entries: the identified suspension
FIT_COLUMNS = (
    "name",
    "direction",
    "suspension_frequency_hz",
    "suspension_frequency_ci95_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nominal_frequency_hz",
    "nrmse",
    "status",
    "unreliable",
)
#: ``fit.json`` ``carbody_modes`` entries
MODE_COLUMNS = (
    "name",
    "direction",
    "frequency_hz",
    "frequency_ci95_hz",
    "prior_frequency_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nrmse",
    "status",
)
#: ``fit.json`` ``equipment`` entries: type, design range and verdict
DESIGN_COLUMNS = (
    "name",
    "direction",
    "type",
    "theory",
    "design_range_hz",
    "suspension_frequency_hz",
    "nominal_frequency_hz",
    "within_design",
    "advice",
)
#: ``fit.json`` ``equipment[i].events``: the suspension per hunting event
EVENT_FIT_COLUMNS = (
    "name",
    "direction",
    "event",
    "t_start_s",
    "t_end_s",
    "suspension_frequency_hz",
    "suspension_frequency_ci95_hz",
    "damping_ratio",
    "damping_ratio_ci95",
    "nrmse",
    "status",
)
#: ``fit.json`` ``model_vs_measurement`` agreement per channel
MODEL_COLUMNS = (
    "channel",
    "direction",
    "role",
    "reference",
    "level_error_db",
    "rms_ratio",
    "phase_error_deg",
)
#: the campaign's trend points (``campaign_report.campaign_trend_points``, from the ``fits`` view)
TREND_COLUMNS = (
    "run",
    "series",
    "frequency_hz",
    "ci95_hz",
    "design_range_hz",
    "within_design",
    "status",
)


def table_columns(name: str, drop: tuple[str, ...] = ("run",)) -> list[str]:
    """Column names of contract table ``name`` (:data:`pipeline.tables.SCHEMAS`), less ``drop``."""
    return [c for c in SCHEMAS[name].names if c not in drop]


def verdict_class(row: Mapping) -> str:
    """CSS class of a design verdict row: ``good`` within the design range, ``bad`` outside."""
    w = row.get("within_design")
    return "" if w is None else ("good" if w else "bad")
