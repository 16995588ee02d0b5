"""Integrity of a ``process --out`` folder: kills at every rename, concurrent calls, the lock,
the manifest check before a skip, requested outputs, a full disk and permission errors.

A kill is the hook ``RAILVIB_KILL_AT=rename:N`` (SIGKILL just before the N-th rename
of the call) in a forked copy of this process, so no case pays railvib's start-up;
the next call runs in this process. After every kill the run folder and the campaign
tables must be complete and findable, and after the next call complete, current, equal
to a clean run's, and free of orphans.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from fuzz_kit import REPO, TIMEOUT_S, base_mcap, run_cli, write_base_config

from pipeline import tables
from pipeline.commands.cli import main
from pipeline.commands.outlock import LOCK_NAME
from pipeline.commands.runfolder import check_folder
from pipeline.outdir import CAMPAIGN_DIR, campaign_generation, check_files

RUN = "base"
QUICK = ("-q", "--no-report", "--no-rerun", "--workers", "1")


def _argv(run: Path, cfg: Path, out: Path, *flags: str) -> list[str]:
    return ["process", str(run), "--config", str(cfg), "--out", str(out), *QUICK, *flags]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A 2 s base run, its config, a second config (same results, another hash), a clean result."""
    d = tmp_path_factory.mktemp("integrity")
    run = base_mcap(d / f"{RUN}.mcap", seconds=2.0)
    cfg = write_base_config(d / "c.toml")
    cfg2 = write_base_config(d / "c2.toml", extra="# the same campaign, edited\n")
    clean = d / "clean"
    assert main(_argv(run, cfg, clean)) == 0
    return {"dir": d, "run": run, "cfg": cfg, "cfg2": cfg2, "clean": clean}


def _forked(argv: list[str], env: dict | None = None, no_exchange: bool = False) -> tuple[int, int]:
    """``main(argv)`` in a forked child: (signal that ended it or 0, renames it made)."""
    count = Path(f"/tmp/railvib-renames-{os.getpid()}-{time.monotonic_ns()}")
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        code = 70
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 2)
            os.environ.update(env or {})
            tables.rename_count(reset=True)
            if no_exchange:
                tables._exchange = _no_exchange
            code = main(argv)
            count.write_text(str(tables.rename_count()))
        finally:
            os._exit(code)
    deadline = time.monotonic() + TIMEOUT_S
    while (status := os.waitpid(pid, os.WNOHANG))[0] == 0:
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            pytest.fail(f"hang: {argv}")
        time.sleep(0.02)
    renames = int(count.read_text()) if count.exists() else -1
    count.unlink(missing_ok=True)
    code = status[1]
    return (os.WTERMSIG(code) if os.WIFSIGNALED(code) else 0), renames


def _no_exchange(src: str, dst: str) -> None:
    raise OSError(errno.EINVAL, "no RENAME_EXCHANGE on this file system", dst)


def _rows(path: Path) -> list[dict]:
    return pq.read_table(path).to_pylist()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _orphans(out: Path) -> list[str]:
    bad = [p for p in out.rglob(".*") if p.name.endswith(".part") or "partial-" in p.name]
    bad += list(out.glob(".*.old-*"))
    return [str(p.relative_to(out)) for p in bad]


def _assert_findable(out: Path) -> None:
    """The run folder and the campaign tables are complete (old or new) right after a kill."""
    man = json.loads((out / RUN / "run.json").read_text())
    assert check_folder(out / RUN, man) is None
    gen = campaign_generation(out)
    assert gen is not None and check_files(Path(gen["path"]), gen["files"]) is None
    assert {r["run"] for r in _rows(out / "quality.parquet")} == {RUN}


def _assert_complete(out: Path, base: dict, cfg: Path) -> None:
    """Complete, current for ``cfg``, equal to the clean result, one generation, no orphans."""
    man = json.loads((out / RUN / "run.json").read_text())
    assert check_folder(out / RUN, man) is None
    assert man["status"] == "done"
    # current for cfg: the next call skips it
    before = (out / RUN / "run.json").stat().st_mtime_ns
    assert main(_argv(base["run"], cfg, out)) == 0
    assert (out / RUN / "run.json").stat().st_mtime_ns == before
    for t in ("events", "quality"):
        assert _rows(out / RUN / f"{t}.parquet") == _rows(base["clean"] / RUN / f"{t}.parquet")
        assert _rows(out / f"{t}.parquet") == _rows(base["clean"] / f"{t}.parquet")
    gen = campaign_generation(out)
    assert gen["runs"] == [{"run": RUN, "run_json_sha256": _sha(out / RUN / "run.json")}]
    assert check_files(Path(gen["path"]), gen["files"]) is None
    assert _orphans(out) == []
    assert len(list((out / CAMPAIGN_DIR).glob("gen-*"))) <= 2


@pytest.mark.parametrize("scenario", ["replace", "replace-no-exchange", "first"])
def test_a_kill_at_every_rename_loses_nothing_and_the_next_call_repairs(base, tmp_path, scenario):
    no_exchange = scenario == "replace-no-exchange"
    seed = tmp_path / "seed"
    if scenario == "first":
        seed.mkdir()
    else:
        shutil.copytree(base["clean"], seed, symlinks=True)
    argv = _argv(base["run"], base["cfg2"], tmp_path / "probe")
    shutil.copytree(seed, tmp_path / "probe", symlinks=True, dirs_exist_ok=True)
    sig, total = _forked(argv, no_exchange=no_exchange)
    assert sig == 0 and total >= 10, (sig, total)
    # the swap's renames are the ones that matter most: every one of them, and every
    # other rename too where the run replaces one (the campaign tables' renames)
    for n in range(1, total + 1):
        out = tmp_path / f"k{n}"
        shutil.copytree(seed, out, symlinks=True, dirs_exist_ok=True)
        sig, _ = _forked(
            _argv(base["run"], base["cfg2"], out), {tables.KILL_ENV: f"rename:{n}"}, no_exchange
        )
        assert sig == signal.SIGKILL, f"rename {n} of {total}: not killed"
        if scenario != "first":
            _assert_findable(out)
        assert main(_argv(base["run"], base["cfg2"], out)) == 0, f"after a kill at rename {n}"
        _assert_complete(out, base, base["cfg2"])
        shutil.rmtree(out)
