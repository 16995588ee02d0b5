"""The sample campaign's tables and fits are unchanged by refactoring.

``sample_campaign/`` holds the per-run and campaign tables and every run's
``fit.json`` as ``railvib process`` wrote them for ``data/sample/`` (with
``--no-report --no-rerun``) before the architecture change. A change that is
meant to alter results (a corrected formula, a new column) replaces these
files in the same commit and says why; any other difference is a regression.
"""

from __future__ import annotations

from pathlib import Path

from compare import folder_differences

from pipeline.commands.cli import main

HERE = Path(__file__).parent
SAMPLE = HERE.parents[1] / "data" / "sample"
RUNS = ("hd250_day1.mcap", "hd250_day2", "hd250_day3.mcap")


def test_sample_campaign_tables_match_the_reference(tmp_path, capsys):
    out = tmp_path / "out"
    args = [str(SAMPLE / r) for r in RUNS]
    args += ["--config", str(SAMPLE / "campaign.toml"), "--out", str(out)]
    rc = main(["process", *args, "--no-report", "--no-rerun", "--workers", "2", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    diffs = folder_differences(out, HERE / "sample_campaign")
    assert diffs == [], "\n".join(diffs[:20])
