"""A campaign's current generation of campaign tables stands in for its run folders' files, only when it is current."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.outdir import campaign_generation
from pipeline.results import open_results

VIEWS = ("events", "coupling", "peaks", "quality", "comfort", "comfort_cc")


def _per_run_rows(table: str, root: Path) -> list[dict]:
    """Every run folder's rows of ``table``, read with pyarrow, runs in name order."""
    dirs = sorted(d for d in root.iterdir() if (d / "run.json").is_file())
    return [r for d in dirs for r in pq.read_table(d / f"{table}.parquet").to_pylist()]


def _view_rows(res, view: str) -> list[dict]:
    return [{k: (None if v != v else v) for k, v in r.items()} for r in res.table(view).to_pylist()]


def _nan_free(rows: list[dict]) -> list[dict]:
    return [{k: (None if v != v else v) for k, v in r.items()} for r in rows]


def _copy(campaign: Path, to: Path) -> Path:
    shutil.copytree(campaign, to, symlinks=True)
    return to


def test_a_current_generation_is_scanned_in_place_of_the_run_files(campaigns):
    a, _ = campaigns
    gen = Path(campaign_generation(a)["path"])
    res = open_results(a)
    for view in VIEWS:
        assert res.files(view) == [str(gen / f"{view}.parquet")], view
        want = _nan_free(_per_run_rows(view, a))
        assert want and _view_rows(res, view) == want, view


def _touch_run_json(c: Path, other: Path) -> None:
    man = c / "hd250_day1" / "run.json"
    man.write_text(json.dumps(json.loads(man.read_text()) | {"note": "edited"}))


def _add_run(c: Path, other: Path) -> None:
    shutil.copytree(other / "hd250_day3", c / "hd250_day3")


def _remove_run(c: Path, other: Path) -> None:
    shutil.rmtree(c / "hd250_day2")


def _damage_generation(c: Path, other: Path) -> None:
    gen = Path(campaign_generation(c)["path"])
    (gen / "peaks.parquet").write_bytes((gen / "peaks.parquet").read_bytes()[:-7])


@pytest.mark.parametrize("change", [_touch_run_json, _add_run, _remove_run, _damage_generation])
def test_a_generation_that_is_not_current_is_not_trusted(campaigns, tmp_path, change):
    a, b = campaigns
    c = _copy(a, tmp_path / "c")
    change(c, b)
    res = open_results(c)
    runs = sorted(d for d in c.iterdir() if (d / "run.json").is_file())
    for view in ("events", "peaks", "quality"):
        assert res.files(view) == [str(d / f"{view}.parquet") for d in runs], view
        assert _view_rows(res, view) == _nan_free(_per_run_rows(view, c)), view


def test_a_campaign_reached_after_one_of_its_runs_is_read_from_its_run_folders(campaigns):
    a, b = campaigns
    res = open_results(a / "hd250_day2", a, b)
    assert res.runs == ["hd250_day2", "hd250_day1", "hd250_day3"]
    assert str(Path(campaign_generation(a)["path"])) not in "".join(res.files("peaks"))
    gen_b = Path(campaign_generation(b)["path"])
    assert res.files("peaks")[-1] == str(gen_b / "peaks.parquet")
    n = res.sql("SELECT count(*) AS n FROM peaks")["n"].iloc[0]
    assert n == len(_per_run_rows("peaks", a)) + len(_per_run_rows("peaks", b))
