"""Fixtures of the report and recording tests (helpers in ``report_kit``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from railvib_testkit import write_config
from report_kit import bare_context, channels_toml, full_context

from pipeline.context import RunContext


@pytest.fixture(scope="session")
def cfg_path(tmp_path_factory) -> Path:
    return write_config(tmp_path_factory.mktemp("cfg") / "campaign.toml", channels_toml())


@pytest.fixture(scope="session")
def bare_session(cfg_path: Path, tmp_path_factory) -> RunContext:
    return bare_context(cfg_path, tmp_path_factory.mktemp("bare") / "synthetic-run")


@pytest.fixture
def bare_ctx(bare_session: RunContext, tmp_path: Path) -> RunContext:
    """Only ingest ran (writing to ``tmp_path``)."""
    return replace(bare_session, out_dir=tmp_path)


@pytest.fixture
def full_ctx(bare_session: RunContext, tmp_path: Path) -> RunContext:
    """Every table and a fit (writing to ``tmp_path``)."""
    return replace(full_context(bare_session), out_dir=tmp_path)


@pytest.fixture(scope="session")
def full_html(bare_session: RunContext) -> str:
    """The full context's report, rendered once for the tests that only read it."""
    from pipeline.outputs.run_report import build_run_report

    return build_run_report(full_context(bare_session))
