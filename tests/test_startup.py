"""The fixed cost of ``railvib process``: what a run that needs no query engine does not import.

``process --no-report --no-rerun`` on an MCAP run writes its campaign tables
with pyarrow alone (no DuckDB, no pyarrow.compute, no pyarrow.dataset, no
pandas), and validates its config without pydantic. Checked in a child interpreter, as a user runs it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from railvib_testkit import channel_toml, write_config

from pipeline.io.mcap.writer import ArraySeries, write_mcap_run

ROOT = Path(__file__).resolve().parents[1]
#: pydantic too: the config is validated by msgspec (its import and model build cost ~0.3 s);
#: and what only the report and the recording use (matplotlib, jinja2, rerun: ~0.5-1 s)
NOT_ON_THE_PROCESS_PATH = (
    *("duckdb", "pyarrow.compute", "pyarrow.dataset", "pandas", "pydantic"),
    *("matplotlib", "jinja2", "rerun", "pipeline.outputs.run_report", "pipeline.outputs.recording"),
)
#: what a run whose outputs are current does not import: the skip is decided from names, sizes
#: and modification times, and the campaign tables are concatenated with pyarrow (scipy.signal's
#: import is ~0.6 s CPU of such a process's ~1.1 s)
NOT_ON_THE_SKIP_PATH = ("scipy", "mcap", "pipeline.wide.lane", "pipeline.analysis.stage")


def _child(code: str) -> dict:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=180
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _hunting_run(tmp_path, encoding="json"):
    """A 3-s MCAP run of one lateral frame channel hunting at 7.6 Hz, and its config."""
    t = np.arange(6000) / 2000
    series = ArraySeries("/bogie1/frame/accel", {"y": 0.3 * np.sin(2 * np.pi * 7.6 * t)}, 2000.0, 0)
    run = tmp_path / "a.mcap"
    write_mcap_run(run, [series], encoding=encoding)
    ch = channel_toml(
        "bf1_lat", "/bogie1/frame/accel:y", "bogie_frame", "g", direction="lateral", bogie=1
    )
    return run, write_config(tmp_path / "c.toml", ch)


def _process_and_list_modules(run, cfg, out) -> str:
    """A child's code: ``process --no-report --no-rerun`` of ``run``, then print its modules."""
    argv = ["process", str(run), "-c", str(cfg), "-o", str(out), "-q", "--no-report", "--no-rerun"]
    return (
        "import sys, json\nfrom pipeline.commands.cli import main\n"
        f"assert main({argv!r}) == 0\n"
        "print(json.dumps(sorted(sys.modules)))"
    )


def test_process_without_report_imports_no_query_engine(tmp_path):
    run, cfg = _hunting_run(tmp_path)
    out = tmp_path / "o"
    code = _process_and_list_modules(run, cfg, out)
    mods = set(_child(code))
    assert [m for m in NOT_ON_THE_PROCESS_PATH if m in mods] == []
    # the campaign tables were written all the same: one row of quality for the one channel
    import pyarrow.parquet as pq

    quality = pq.read_table(out / "quality.parquet")
    assert quality.column("channel").to_pylist() == ["bf1_lat"]


def test_a_skipped_run_imports_no_scipy(tmp_path):
    """``process`` of an unchanged run (skipped) rebuilds the campaign tables without scipy."""
    run, cfg = _hunting_run(tmp_path)
    out = tmp_path / "o"
    code = _process_and_list_modules(run, cfg, out)
    first = set(_child(code))
    assert "scipy.signal" in first  # processed: the analysis lane's filters
    quality = out / "quality.parquet"
    written = quality.stat().st_mtime_ns
    mods = set(_child(code))  # the same call again: the run is skipped
    assert (out / "a" / "run.json").exists() and quality.stat().st_mtime_ns > written
    assert [m for m in NOT_ON_THE_SKIP_PATH if m in mods] == []


def test_scipy_keeps_docstrings_as_they_are_after_install():
    """After ``scipy_docs.install``, scipy's decorators no longer rewrite docstrings.

    The decorator's backend table is not appended (the docstring is the function's own),
    the functions and scipy's capabilities table are there, and a zero-phase band-pass
    gives the same samples as in a plain interpreter.
    """
    code = (
        "import sys, json\nfrom pipeline import scipy_docs\n"
        "installed = scipy_docs.install()\n"
        "import numpy as np\nfrom scipy import signal\nfrom scipy._lib import _array_api as aa\n"
        "sos = signal.butter(4, [0.5, 15.0], btype='bandpass', fs=500.0, output='sos')\n"
        "x = np.sin(2 * np.pi * 7.6 * np.arange(5000) / 500.0)\n"
        "y = signal.sosfiltfilt(sos, x)\n"
        "from scipy import stats\n"
        "p = float(stats.ttest_ind(x[:2500], x[2500:] + 0.01).pvalue)\n"
        "print(json.dumps({'installed': installed, 'again': scipy_docs.install(),\n"
        "  'doc': signal.sosfiltfilt.__doc__, 'table': len(aa.xp_capabilities_table),\n"
        "  'tdoc': stats.ttest_ind.__doc__, 'p': p, 'y': y[::250].tolist()}))"
    )
    got = _child(code)
    plain = _child(code.replace("installed = scipy_docs.install()", "installed = None"))
    assert got["installed"] is True and got["again"] is False
    assert "Array API Standard Support" not in got["doc"]  # scipy's appended table
    assert "Array API Standard Support" in plain["doc"]
    assert got["doc"].lstrip().startswith("A forward-backward digital filter")
    assert got["table"] == plain["table"] > 100
    assert got["y"] == plain["y"]
    # stats' axis_nan_policy decorator adds `keepdims` to the docstring; not after install
    assert "keepdims" in plain["tdoc"] and "keepdims" not in got["tdoc"]
    assert got["tdoc"].lstrip().startswith("Calculate the T-test") and got["p"] == plain["p"]


def test_a_pool_preloads_rerun_and_the_report_only_when_they_are_written(monkeypatch):
    """Forked workers share the parent's rerun and report imports instead of each paying them."""
    from pipeline.commands import orchestrate, process
    from pipeline.commands.process_run import RunOptions

    seen: list[tuple[str, ...]] = []
    monkeypatch.setattr(orchestrate, "run_jobs", lambda *a, **k: seen.append(k["preload"]) or [])
    for opts in (RunOptions(), RunOptions(report=False, rerun=False), RunOptions(rerun=False)):
        jobs = [(f"{n}.mcap", "c.toml", "o", n, opts) for n in "ab"]
        process._execute(jobs, 2, None, lambda o: None)
    default, bare, report_only = (set(p) for p in seen)
    assert {"rerun", "pipeline.outputs.recording", "pipeline.outputs.run_report"} <= default
    assert "pipeline.wide.lane" in bare and not bare & {"rerun", "pipeline.outputs.run_report"}
    assert "pipeline.outputs.run_report" in report_only and "rerun" not in report_only


#: packages whose modules a pool worker must find already imported (the parent's preload)
PRELOADED_PACKAGES = ("pipeline", "model", "numpy", "scipy", "pyarrow", "rerun", "mcap", "orjson")


@pytest.mark.parametrize("encoding", ["json", "protobuf"])
def test_a_run_after_the_pools_preload_imports_none_of_railvibs_packages(tmp_path, encoding):
    """What a worker imports after the fork it pays once a worker: nothing of the run's own.

    The run (default outputs: report and recording) is processed in a child interpreter that
    first did what the parent does before a pool forks (:func:`preload_for` and the rest, the
    package versions); the modules the run imports after that belong to none of the packages
    its stages use (a lazy ``import`` in a stage, e.g. ``pyarrow.compute`` under rerun's bar
    charts, would be paid by every worker).
    """
    run, cfg = _hunting_run(tmp_path, encoding)
    code = (
        "import sys, json, importlib\nfrom pipeline import scipy_docs\nscipy_docs.install()\n"
        "from pipeline.commands import process_run as pr\n"
        "from pipeline.versions import package_versions\n"
        f"for m in pr.preload_for([{str(run)!r}]) + pr.PRELOAD_REPORT + pr.PRELOAD_RERUN:\n"
        "    importlib.import_module(m)\n"
        "package_versions()\nbefore = set(sys.modules)\n"
        f"o = pr.process_run({str(run)!r}, {str(cfg)!r}, {str(tmp_path / 'o')!r}, 'a')\n"
        "assert o.status == 'done', o.message\n"
        "print(json.dumps(sorted(set(sys.modules) - before)))"
    )
    late = [m for m in _child(code) if m.split(".")[0] in PRELOADED_PACKAGES]
    assert late == []


def test_a_pool_preloads_the_readers_and_decoders_of_its_runs_kinds_only(tmp_path):
    """JSON MCAP runs: no decoder, no CSV reader; a protobuf one adds its decoder; a CSV
    directory the CSV reader and no MCAP; an MCAP file without a readable summary every
    decoder (its worker may need any)."""
    from pipeline.commands.process_run import preload_for

    for d in ("j", "p"):
        (tmp_path / d).mkdir()
    js, _ = _hunting_run(tmp_path / "j")
    pb, _ = _hunting_run(tmp_path / "p", "protobuf")
    csv = tmp_path / "csvrun"
    csv.mkdir()
    (csv / "a.csv").write_text("time_s,x\n0.0,1.0\n")
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(js.read_bytes()[:200])
    decoders = {"mcap_protobuf.decoder", "mcap_ros2.decoder"}
    got = {k: set(preload_for(v)) for k, v in {"js": [js, js], "pb": [js, pb]}.items()}
    got |= {"csv": set(preload_for([csv])), "broken": set(preload_for([broken]))}
    assert "pipeline.io.mcap.reader" in got["js"] and not got["js"] & decoders
    assert not got["js"] & {"pyarrow.csv", "pipeline.io.csv.reader"}
    assert got["pb"] & decoders == {"mcap_protobuf.decoder"}
    assert "pyarrow.csv" in got["csv"] and not any(m.startswith("mcap") for m in got["csv"])
    assert decoders <= got["broken"]
    assert all("pipeline.analysis.stage" in g for g in got.values())


def _imported(module: str) -> bool:
    return module in sys.modules


def test_a_pool_imports_the_parents_later_modules_after_its_workers_fork():
    """``overlap`` modules: imported in the parent while the workers run, not before the fork."""
    from pipeline.commands.orchestrate import run_jobs

    module = "tabnanny"  # nothing of railvib's or of pytest's imports it
    sys.modules.pop(module, None)
    got = run_jobs(_imported, [(module,), (module,)], workers=2, overlap=(module,))
    assert got == [False, False]  # the workers were forked before the parent imported it
    assert module in sys.modules


def _sleep(seconds: float) -> float:
    import time

    time.sleep(seconds)
    return seconds


def test_a_pool_on_busy_cores_imports_the_parents_later_modules_once_a_worker_is_idle(
    monkeypatch,
):
    """3 jobs on 2 workers and 2 cores: not while both run, right after the second ends.

    The first job to end (0.1 s) hands its worker the third (0.6 s), so both cores stay
    busy until the second (0.3 s) ends; ``on_done`` is called in the parent, before the
    import that follows its job.
    """
    from pipeline.commands import orchestrate

    monkeypatch.setattr(orchestrate.os, "cpu_count", lambda: 2)
    module = "tabnanny"
    sys.modules.pop(module, None)
    seen: list[bool] = []
    got = orchestrate.run_jobs(
        _sleep,
        [(0.1,), (0.3,), (0.6,)],
        workers=2,
        overlap=(module,),
        on_done=lambda o: seen.append(module in sys.modules),
    )
    assert got == [0.1, 0.3, 0.6] and seen == [False, False, True]
    monkeypatch.setattr(orchestrate.os, "cpu_count", lambda: 4)  # a free core: at once
    sys.modules.pop(module, None)
    seen.clear()
    orchestrate.run_jobs(
        _sleep,
        [(0.2,), (0.2,)],
        workers=2,
        overlap=(module,),
        on_done=lambda o: seen.append(module in sys.modules),
    )
    assert seen == [True, True]


def test_the_console_script_leaves_its_objects_out_of_the_shutdowns_collection(tmp_path):
    """``main()`` as the console script calls it freezes what is left; ``main(argv)`` does not."""
    missing = str(tmp_path / "missing.mcap")  # a bad input: exit 2, the cheapest full return
    code = (
        "import gc, json, sys\nfrom pipeline.commands.cli import main\n"
        f"assert main(['process', {missing!r}]) == 2\n"
        "kept = gc.get_freeze_count()\n"
        f"sys.argv = ['railvib', 'process', {missing!r}]\n"
        "assert main() == 2\n"
        "print(json.dumps([kept, gc.get_freeze_count()]))"
    )
    kept, frozen = _child(code)
    assert kept == 0 and frozen > 10_000  # numpy's, railvib's objects


def _frozen() -> int:
    import gc

    return gc.get_freeze_count()


def test_pool_workers_start_with_the_parents_objects_frozen_and_the_parent_does_not():
    """Forked workers hold the parent's objects in gc's permanent generation; the parent not."""
    import gc

    from pipeline.commands.orchestrate import run_jobs

    assert gc.get_freeze_count() == 0
    got = run_jobs(_frozen, [(), ()], workers=2)
    assert min(got) > 10_000  # pytest's, numpy's, railvib's objects: ~10^5
    assert gc.get_freeze_count() == 0


def test_a_pool_forks_with_the_report_template_compiled_only_when_reports_are_written(
    monkeypatch,
):
    """The page template every run's report and the campaign report render is compiled once,
    before the workers fork, when reports are asked for."""
    from pipeline.commands import orchestrate, process
    from pipeline.commands.process_run import RunOptions
    from pipeline.outputs import builder

    def cached() -> bool:
        env = builder._environment()
        return any(name == "report.html.j2" for _, name in (env.cache or {}).keys())

    seen: list[bool] = []
    monkeypatch.setattr(orchestrate, "run_jobs", lambda *a, **k: seen.append(cached()) or [])
    for opts in (RunOptions(report=False, rerun=False), RunOptions()):
        builder._environment.cache_clear()
        process._execute([("a.mcap", "c.toml", "o", "a", opts)], 2, None, lambda o: None)
    assert seen == [False, True]


#: in a child interpreter: the minor page faults of four 2-MiB numpy arrays in turn, each
#: filled and freed (under numpy's 4-MiB huge-page advice, so one fault a 4-KiB page)
FAULTS = (
    "import json, resource, sys\nimport numpy as np\n"
    "def faults():\n"
    "    r = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
    "    a = np.ones(1 << 18)\n    a += 1.0\n"
    "    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r\n"
    "def four():\n    return [faults() for _ in range(4)]\n"
)
PAGES_2MIB = 512


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_pool_worker_reuses_a_freed_large_array_at_once_a_single_process_as_before():
    """In a pool worker the second 2-MiB array reuses the first one's pages: no new faults.

    With glibc's own start (mmap threshold 128 KiB), as in the process that forks the
    pool, the first array is a mapping returned at ``free`` and the second one is faulted
    in again on the heap (512 pages each); a user's own malloc settings are left alone.
    """
    pool = "from pipeline.commands.orchestrate import run_jobs\n"
    pool += "print(json.dumps(run_jobs(four, [(), ()], workers=2)))"
    workers = _child(FAULTS + pool)
    plain = _child(FAULTS + "print(json.dumps(four()))")
    # a worker that took both jobs reuses the pages in its second job's first array too
    assert max(got[0] for got in workers) >= PAGES_2MIB - 16  # a fresh worker faults it in
    for got in workers:
        assert max(got[1:]) < 16
    assert min(plain[:2]) >= PAGES_2MIB - 16  # glibc's dynamic threshold: paid twice
    code = "import os\nos.environ['MALLOC_TRIM_THRESHOLD_'] = '131072'\n"
    code += "from pipeline.commands.orchestrate import steady_malloc\nassert not steady_malloc()\n"
    assert _child(code + FAULTS + "print(json.dumps(four()))")[1] >= PAGES_2MIB - 16


def _start(log: str, index: int, seconds: float) -> int:
    """A pool job: its index appended to ``log`` as it starts, then ``seconds`` asleep."""
    import time

    with open(log, "a") as fh:
        fh.write(f"{index}\n")
    time.sleep(seconds)
    return index


def test_a_pool_hands_its_workers_the_costliest_jobs_first(tmp_path):
    """3 jobs on 2 workers: the cheapest (job 0) starts last, outcomes still in job order.

    Each job sleeps 0.5 s, so the third is taken only once a worker is done with one
    of the first two; without ``cost`` the pool hands them out in job order.
    """
    from pipeline.commands.orchestrate import longest_first, run_jobs

    assert longest_first([1.0, 3.0, 2.0, 3.0]) == [1, 3, 2, 0]  # equal costs in job order
    for cost, last in (([1.0, 3.0, 2.0], 0), (None, 2)):
        log = tmp_path / f"starts-{last}.txt"
        jobs = [(str(log), i, 0.5) for i in range(3)]
        assert run_jobs(_start, jobs, workers=2, cost=cost) == [0, 1, 2]
        assert log.read_text().split()[-1] == str(last)


def test_a_campaign_pool_is_given_each_runs_input_bytes_as_its_cost(tmp_path, monkeypatch):
    """``process``'s pool gets the runs' sizes (a CSV run: its files'); one process gets none."""
    from pipeline.commands import orchestrate, process
    from pipeline.commands.process_run import RunOptions, input_bytes

    big, small = tmp_path / "big.mcap", tmp_path / "small.mcap"
    big.write_bytes(b"\0" * 3000)
    small.write_bytes(b"\0" * 1000)
    csv = tmp_path / "csvrun"
    csv.mkdir()
    (csv / "a.csv").write_text("time_s,x\n0.0,1.0\n")  # 17 bytes
    (csv / "b.csv").write_text("time_s,y\n")  # 9 bytes
    (csv / "notes.txt").write_text("not a run file")
    assert input_bytes(csv) == 26 and input_bytes(tmp_path / "missing.mcap") == 0
    seen: list = []
    monkeypatch.setattr(orchestrate, "run_jobs", lambda *a, **k: seen.append(k["cost"]) or [])
    monkeypatch.setattr("pipeline.commands.process_run.preload_for", lambda paths: ())
    opts = RunOptions(report=False, rerun=False)
    jobs = [(str(p), "c.toml", "o", p.stem, opts) for p in (small, big, csv)]
    for workers in (2, 1):
        process._execute(jobs, workers, None, lambda o: None)
    assert seen == [[1000.0, 3000.0, 26.0], None]


def test_gc_paused_stops_collections_within_and_restores_the_collector(monkeypatch):
    """No collection while 50 000 containers are made inside; the collector as it was after."""
    import gc

    from pipeline.commands import orchestrate

    runs: list[int] = []

    def count(phase: str, info: dict) -> None:
        if phase == "start":
            runs.append(info["generation"])

    gc.callbacks.append(count)
    try:
        with orchestrate.gc_paused():
            assert not gc.isenabled()
            held = [[i] for i in range(50_000)]
            within = len(runs)
        assert gc.isenabled() and within == 0
        runs.clear()
        held += [[i] for i in range(50_000)]
        assert len(runs) >= 10  # the same allocations, collected as usual (one a 700 or so)
        gc.disable()
        with orchestrate.gc_paused():
            pass
        assert not gc.isenabled()  # a caller's own choice is kept
    finally:
        gc.enable()
        gc.callbacks.remove(count)
    del held
    enabled: list[bool] = []
    monkeypatch.setattr(
        orchestrate.importlib, "import_module", lambda m: enabled.append(gc.isenabled())
    )
    orchestrate._import_all(["a", "b"])
    assert enabled == [False, False] and gc.isenabled()


def _collecting() -> bool:
    import gc

    return gc.isenabled()


def test_pool_workers_collect_as_the_parent_did_though_forked_with_gc_paused():
    """The workers' collector is on when the caller's was, off when he had turned it off."""
    import gc

    from pipeline.commands.orchestrate import run_jobs

    assert run_jobs(_collecting, [(), ()], workers=2, preload=("tabnanny",)) == [True, True]
    assert gc.isenabled()
    gc.disable()
    try:
        assert run_jobs(_collecting, [(), ()], workers=2) == [False, False]
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_a_pool_imports_the_campaign_tables_modules_while_its_workers_run(tmp_path):
    """``pipeline.campaign`` is not imported before a campaign's runs; it is an overlap import."""
    code = (
        "import json, sys\nfrom pathlib import Path\n"
        "from pipeline.commands import orchestrate, process\n"
        "from pipeline.commands.process_run import RunOptions\n"
        "seen = []\n"
        "def jobs(*a, **k):\n"
        "    seen.append(['pipeline.campaign' in sys.modules, list(k['overlap'])])\n"
        "    return []\n"
        "orchestrate.run_jobs = jobs\n"
        f"out = Path({str(tmp_path)!r})\n"
        "opts = RunOptions(report=False, rerun=False)\n"
        "job = ('a.mcap', 'c.toml', str(out), 'a', opts)\n"
        "try:\n"
        "    process._process_locked([job, job], out, 2, None, opts)\n"
        "except Exception:\n"
        "    pass  # the campaign tables of no runs: not what is asked\n"
        "print(json.dumps(seen))\n"
    )
    assert _child(code) == [[False, ["pipeline.campaign"]]]
