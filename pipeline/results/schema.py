"""The columns and dtypes of every results view.

The Parquet views (``events``, ``coupling``, ``peaks``, ``quality``,
``comfort``, ``comfort_cc``, ``carbody_en14363``, ``track``, and the campaign's
``hotspots``, ``passes``, ``line_events``) have the columns of the files they read (DuckDB's
``union_by_name``), plus any contract column no file has yet, as typed nulls:
a query names the same columns whatever version of railvib wrote the runs.
The views made from ``fit.json``, ``run.json`` and ``tune.json`` (``fits``,
``event_fits``, ``modes``, ``runs``, ``tune``) have the fixed schemas below; an interval ``[lo, hi]`` of
``fit.json`` becomes two columns ``..._ci95_lo[_unit]`` and ``..._ci95_hi[_unit]``.

As pandas DataFrames, integers are nullable ``Int64``, booleans nullable
``boolean`` and the label columns (:data:`CATEGORICAL`) categoricals.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pipeline import tables
from pipeline.tables import ColumnSpec

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

#: the views of the campaign's own tables (``hotspots``, ...): a campaign folder's
#: current generation holds them, a run folder on its own has none
CAMPAIGN_VIEWS: tuple[str, ...] = tuple(tables.CAMPAIGN_COLUMNS)
#: the views read from each run folder's ``<view>.parquet`` (and the campaign's tables)
PARQUET_VIEWS: tuple[str, ...] = (*tables.TABLE_NAMES, *CAMPAIGN_VIEWS)

#: a suspension fit's values and intervals, in ``fits`` and ``event_fits``
_SUSPENSION: ColumnSpec = (
    ("suspension_frequency_hz", "float64"),
    ("suspension_frequency_ci95_lo_hz", "float64"),
    ("suspension_frequency_ci95_hi_hz", "float64"),
    ("damping_ratio", "float64"),
    ("damping_ratio_ci95_lo", "float64"),
    ("damping_ratio_ci95_hi", "float64"),
)
_KEY: ColumnSpec = (("run", "string"), ("name", "string"), ("direction", "string"))

FITS_COLUMNS: ColumnSpec = (
    *_KEY,
    *_SUSPENSION,
    ("nominal_frequency_hz", "float64"),
    ("drift_from_nominal_pct", "float64"),
    ("type", "string"),
    ("theory", "string"),
    ("design_range_lo_hz", "float64"),
    ("design_range_hi_hz", "float64"),
    ("within_design", "bool"),
    ("nrmse", "float64"),
    ("status", "string"),
    ("channel", "string"),
    ("carbody_channel", "string"),
    ("advice", "string"),
)

EVENT_FITS_COLUMNS: ColumnSpec = (
    *_KEY,
    ("event", "int64"),
    ("t_start_s", "float64"),
    ("t_end_s", "float64"),
    *_SUSPENSION,
    ("nrmse", "float64"),
    ("status", "string"),
)

MODES_COLUMNS: ColumnSpec = (
    *_KEY,
    ("frequency_hz", "float64"),
    ("frequency_ci95_lo_hz", "float64"),
    ("frequency_ci95_hi_hz", "float64"),
    ("damping_ratio", "float64"),
    ("damping_ratio_ci95_lo", "float64"),
    ("damping_ratio_ci95_hi", "float64"),
    ("prior_frequency_hz", "float64"),
    ("prior_damping_ratio", "float64"),
    ("nrmse", "float64"),
    ("status", "string"),
)

RUNS_COLUMNS: ColumnSpec = (
    ("run", "string"),
    ("date", "timestamp_utc"),
    ("duration_s", "float64"),
    ("source", "string"),
    ("status", "string"),
    ("railvib_version", "string"),
    ("python", "string"),
    ("input_hash", "string"),
    ("stages", "string"),
    ("issues", "string"),
    ("problems", "string"),
    ("hunting_frequency_hz", "float64"),
    ("n_events", "int64"),
    ("position_km_start", "float64"),
    ("position_km_end", "float64"),
    ("mileage_km", "float64"),
    ("mean_speed_kmh", "float64"),
    ("lowest_hunting_speed_kmh", "float64"),
    ("highest_stable_speed_kmh", "float64"),
    ("hunting_margin_status", "string"),
    ("hunting_margin_damping_ratio", "float64"),
    ("hunting_margin_damping_ci95_lo", "float64"),
    ("hunting_margin_damping_ci95_hi", "float64"),
    ("hunting_margin_frequency_hz", "float64"),
    ("hunting_margin_speed_kmh", "float64"),
    ("hunting_margin_below_warning", "bool"),
    ("hunting_margin_critical_speed_kmh", "float64"),
    ("path", "string"),
)

#: ``tune.json`` of a run folder: one row per equipment, direction and mount
#: (``current``, ``optimum``, ``robust``, ``rule``), or one ``missing`` row per pair not tuned
TUNE_COLUMNS: ColumnSpec = (
    *_KEY,
    ("mount", "string"),
    ("type", "string"),
    ("frequency_hz", "float64"),
    ("damping_ratio", "float64"),
    ("stiffness_n_per_mm", "float64"),
    ("stiffness_per_mount_n_per_mm", "float64"),
    ("floor_weighted_rms_ms2", "float64"),
    ("nmv_term", "float64"),
    ("equipment_rms_ms2", "float64"),
    ("stroke_peak_mm", "float64"),
    ("improvement_pct", "float64"),
    ("improvement_ci95_lo_pct", "float64"),
    ("improvement_ci95_hi_pct", "float64"),
    ("binding", "string"),
    ("rule", "string"),
    ("runs_pooled", "string"),
    ("missing", "string"),
)

#: the views made from ``fit.json`` / ``run.json`` / ``tune.json``, with their schemas
JSON_VIEWS: dict[str, ColumnSpec] = {
    "fits": FITS_COLUMNS,
    "event_fits": EVENT_FITS_COLUMNS,
    "modes": MODES_COLUMNS,
    "runs": RUNS_COLUMNS,
    "tune": TUNE_COLUMNS,
}
VIEWS: tuple[str, ...] = (*PARQUET_VIEWS, *JSON_VIEWS)

#: label columns, categoricals in pandas
CATEGORICAL = frozenset(
    {"criterion", "direction", "label", "weighting", "status", "type", "theory", "role"}
)


def contract_columns(view: str) -> ColumnSpec:
    """The columns of Parquet view ``view``: its table's in :mod:`pipeline.tables`.

    A run folder written before a column existed lacks it; the view adds it as
    a typed null.
    """
    return tables.COLUMNS.get(view) or tables.CAMPAIGN_COLUMNS.get(view, ())


def contract_schema(view: str) -> pa.Schema:
    """:func:`contract_columns` of ``view`` as a pyarrow schema."""
    return tables.arrow_schema(contract_columns(view))


def json_schema(view: str) -> pa.Schema:
    """The pyarrow schema of JSON view ``view`` (a key of :data:`JSON_VIEWS`)."""
    return tables.arrow_schema(JSON_VIEWS[view])


def sql_type(type_name: str) -> str:
    """DuckDB's name of a column type of :data:`pipeline.tables.SQL_TYPES`."""
    return tables.SQL_TYPES[type_name]


def to_pandas(table: pa.Table) -> pd.DataFrame:
    """``table`` as a DataFrame: ``Int64`` integers, ``boolean`` flags, categorical labels."""
    import pandas as pd
    import pyarrow as pa

    ints = {pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.uint8(), pa.uint16(), pa.uint32()}
    mapping = {t: pd.Int64Dtype() for t in ints} | {pa.bool_(): pd.BooleanDtype()}
    df = table.to_pandas(types_mapper=mapping.get)
    names = table.schema.names
    for f in table.schema:
        text = pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
        if f.name in CATEGORICAL and text and names.count(f.name) == 1:
            df[f.name] = df[f.name].astype("category")
    return df
