"""The config's errors under random edits of the sample campaign's config (hypothesis).

One edit at a time of ``data/sample/campaign.toml`` (a valid config): a value
replaced by one of another TOML type, a key removed, an unknown key added.
Whatever the edit, :func:`pipeline.config.parse_config` returns a config or
raises :class:`~pipeline.errors.ConfigError` with one line that starts with
the file, never another exception; a value of the wrong TOML type is named
at its dotted key, and an unknown key is named as such.
"""

from __future__ import annotations

import copy
import datetime
import math
import tomllib
from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.config import AnalysisConfig, parse_config
from pipeline.errors import ConfigError

SAMPLE = Path(__file__).resolve().parents[2] / "data" / "sample" / "campaign.toml"


def _no_none(node: object) -> object:
    """``node`` without its None values (TOML has no null: an optional key is left out)."""
    if isinstance(node, dict):
        return {k: _no_none(v) for k, v in node.items() if v is not None}
    if isinstance(node, list | tuple):
        return [_no_none(v) for v in node]
    return node


#: the sample's config, plus the tables it leaves to their defaults, written out
BASE = tomllib.loads(SAMPLE.read_text(encoding="utf-8"))
BASE |= {"run": {"name": "fuzz"}, "input": {"time_column": "time"}}
BASE["analysis"] = _no_none(msgspec.to_builtins(AnalysisConfig()))


def _leaves(node: object, loc: tuple = ()) -> list[tuple]:
    """Every scalar's location in ``node`` (keys and list indices)."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _leaves(v, (*loc, k))]
    if isinstance(node, list) and node and isinstance(node[0], dict):
        return [p for i, v in enumerate(node) for p in _leaves(v, (*loc, i))]
    return [loc]


def _tables(node: object, loc: tuple = ()) -> list[tuple]:
    """Every table's location (the root included)."""
    if isinstance(node, dict):
        out = [loc]
        for k, v in node.items():
            out += _tables(v, (*loc, k))
        return out
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _tables(v, (*loc, i))]
    return []


LEAVES = _leaves(BASE)
TABLES = _tables(BASE)


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + part
    return out


def _at(data: dict, loc: tuple) -> object:
    for part in loc:
        data = data[part]
    return data


def _kind(v: object) -> str:
    """The TOML type of a value: integers and floats are one kind (a number key takes both)."""
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int | float):
        return "number"
    if isinstance(v, datetime.datetime):
        return "datetime"
    for t, name in ((datetime.date, "date"), (str, "str"), (list, "list"), (dict, "table")):
        if isinstance(v, t):
            return name
    raise AssertionError(type(v))


TOML_VALUES = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=3),
    st.dictionaries(st.sampled_from(["a", "name", "x_hz"]), st.integers(0, 9), max_size=2),
    st.datetimes(timezones=st.just(datetime.UTC)),
    st.dates(),
)


def _parse(data: dict) -> str | None:
    """None when ``data`` is a valid config, else the one-line error (checked as such)."""
    try:
        parse_config(data, "c.toml")
    except ConfigError as exc:
        msg = str(exc)
        assert msg.startswith("c.toml: ") and "\n" not in msg, msg
        return msg
    return None


def test_the_sample_config_is_valid():
    assert _parse(copy.deepcopy(BASE)) is None
    assert len(LEAVES) > 130 and len(TABLES) > 20
    top = {loc[0] for loc in TABLES if loc}
    assert top == {"run", "vehicle", "equipment", "channels", "input", "analysis", "simulate"}
    assert ("analysis", "hunting") in TABLES and ("channels", 0, "bogie") in LEAVES


#: one value of each TOML type, for the sweep over every key
ONE_OF_EACH = (1.5, True, "x", [1.0, 2.0], {"a": 1}, datetime.datetime(2024, 1, 1), math.nan)


@pytest.mark.parametrize("value", ONE_OF_EACH, ids=repr)
def test_every_key_names_itself_when_given_a_value_of_another_type(value):
    """Not sampled: every leaf of the config, each given one value of each other type."""
    for loc in LEAVES:
        data = copy.deepcopy(BASE)
        old = _at(data, loc)
        _at(data, loc[:-1])[loc[-1]] = value
        msg = _parse(data)
        key = _dotted(loc)
        if _kind(value) != _kind(old):
            assert msg is not None and (f"{key}=" in msg or f" {key}: " in msg), (loc, msg)
        elif isinstance(value, float) and math.isnan(value):
            assert msg is not None and f"{key}=nan" in msg, (loc, msg)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(loc=st.sampled_from(LEAVES), value=TOML_VALUES)
def test_a_value_of_another_type_is_named_at_its_key(loc, value):
    data = copy.deepcopy(BASE)
    old = _at(data, loc)
    _at(data, loc[:-1])[loc[-1]] = value
    msg = _parse(data)
    if _kind(value) != _kind(old):  # KEY=VALUE, or KEY: for a table (not printed)
        key = _dotted(loc)
        assert msg is not None and (f"{key}=" in msg or f" {key}: " in msg), (loc, value, msg)
    if isinstance(value, float) and not math.isfinite(value) and _kind(old) == "number":
        assert msg is not None and _dotted(loc) in msg, (loc, value, msg)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(loc=st.sampled_from(LEAVES))
def test_a_removed_key_is_a_default_or_one_line(loc):
    data = copy.deepcopy(BASE)
    del _at(data, loc[:-1])[loc[-1]]
    msg = _parse(data)
    if msg is not None and "missing required key" in msg:
        assert msg == f"c.toml: missing required key {_dotted(loc)!r}"


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    table=st.sampled_from(TABLES),
    key=st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=10),
    value=TOML_VALUES,
)
def test_an_unknown_key_is_named(table, key, value):
    data = copy.deepcopy(BASE)
    where = _at(data, table)
    if key in where:
        return
    where[key] = value
    msg = _parse(data)
    assert msg is not None and msg.startswith(f"c.toml: unknown key {_dotted((*table, key))!r}")


@pytest.mark.parametrize("loc", [("vehicle",), ("channels",), ("simulate",)])
@pytest.mark.parametrize("value", [1, "x", [1, 2], True])
def test_a_table_given_as_a_value_is_named(loc, value):
    data = copy.deepcopy(BASE)
    _at(data, loc[:-1])[loc[-1]] = value
    msg = _parse(data)
    assert msg is not None and _dotted(loc) in msg
