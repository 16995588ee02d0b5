"""``railvib process``: every stage for every run, per-run outputs, campaign tables.

Each run is processed on its own by
:func:`pipeline.commands.process_run.process_run` (in this process, a local
process pool or a Dask cluster, :mod:`pipeline.commands.orchestrate`) into
``DIR/<run>/``; a run whose outputs are current is skipped. The campaign
tables at ``DIR/`` are the union of the per-run tables of the runs that did
not fail, rebuilt after every call, each atomically; then the campaign
report. A run that failed keeps its earlier folder, left out as stale
(:func:`pipeline.results.folders.stale_runs`) until it is processed again. Runs that failed are reported on stderr, one line each.

Exit status: 0 all runs done or skipped; 2 a run failed on bad input; 1 a
run crashed (an internal error) and none failed on bad input.

The per-run machinery and the config's models are imported inside the
functions, so that ``railvib --help`` does not pay for them.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.commands.progress import Progress
from pipeline.errors import InputError
from pipeline.tables import pandas_hidden

if TYPE_CHECKING:
    from pipeline.commands.process_run import RunOptions, RunOutcome
    from pipeline.config import Config

#: what this process needs only after the runs, imported while a local pool's workers run
#: (not before the fork, not after them): the campaign tables' modules ...
OVERLAP = ("pipeline.campaign",)
#: ... and, with reports, the campaign report's (its DuckDB queries)
OVERLAP_REPORT = ("duckdb", "pipeline.outputs.campaign_report")


def cmd_process(args: argparse.Namespace) -> int:
    """Handler of ``railvib process``."""
    return process_campaign(
        args.runs,
        args.config,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        report=not args.no_report,
        rerun=not args.no_rerun,
        force=args.force,
        quiet=args.quiet,
        lock_timeout_s=args.lock_timeout,
    )


def process_campaign(
    runs: Sequence[str | Path],
    config: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    report: bool = True,
    rerun: bool = True,
    force: bool = False,
    quiet: bool = False,
    lock_timeout_s: float | None = None,
) -> int:
    """Process ``runs`` with the config file ``config`` into ``out``; the exit status.

    Parameters
    ----------
    runs : sequence of path
        ``.mcap`` files, ``.csv`` files or directories of CSV files.
    config : path
        The campaign config (TOML).
    out : path
        Output root: ``out/<run>/`` per run, the campaign tables and report in ``out``.
    workers : int, optional
        Local worker processes (default: the machine's cores).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask distributed scheduler.
    report, rerun : bool
        Write ``report.html`` (run and campaign) / ``recording.rrd``.
    force : bool
        Re-process runs whose outputs are current.
    quiet : bool
        No progress lines (also when stderr is not a terminal).
    lock_timeout_s : float, optional
        Seconds to wait for another call holding ``out``'s lock
        (:mod:`pipeline.commands.outlock`; default an hour, 0 refuses at once).

    Raises
    ------
    InputError
        A bad config, no ``[[channels]]``, clashing run names, ``workers < 1``
        or ``out`` still held by another call after ``lock_timeout_s``.
    """
    from pipeline.commands.orchestrate import gc_paused

    with gc_paused():  # the imports of a campaign's start (numpy, pyarrow, the config's models)
        from pipeline.commands.outlock import DEFAULT_TIMEOUT_S, out_lock
        from pipeline.commands.process_run import RunOptions
        from pipeline.config import load_config

        cfg = load_config(config)
    if not cfg.channels:
        raise InputError(f"{config}: process needs [[channels]] in the config")
    out = Path(out)
    names = run_names(runs, cfg)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError(f"--workers={workers} must be at least 1")
    quiet = quiet or not sys.stderr.isatty()
    opts = RunOptions(report=report, rerun=rerun, force=force, quiet=quiet)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(p), str(config), str(out), n, opts) for p, n in zip(runs, names, strict=True)]
    timeout = DEFAULT_TIMEOUT_S if lock_timeout_s is None else lock_timeout_s
    others = sorted(cfg.run.per_run_names() - set(names))
    if others:  # a typo in a per-run table would otherwise go unnoticed
        shown = ", ".join(others[:8]) + (f", ... ({len(others)} in all)" if len(others) > 8 else "")
        print(
            f"railvib: note: {config}: [run] names runs not processed here: {shown}",
            file=sys.stderr,
        )
    with out_lock(out, timeout):
        return _process_locked(jobs, out, workers, scheduler, opts, cfg)


def _process_locked(
    jobs: list[tuple],
    out: Path,
    workers: int,
    scheduler: str | None,
    opts: RunOptions,
    cfg: Config | None = None,
) -> int:
    """:func:`process_campaign` once it holds ``out``'s lock: repair, runs, campaign tables."""
    from pipeline.commands.runfolder import repair_out_dir

    for note in repair_out_dir(out):
        print(f"railvib: {note}", file=sys.stderr)
    campaign = Progress("campaign", quiet=opts.quiet, total=len(jobs))
    outcomes = _execute(jobs, workers, scheduler, lambda o: campaign.run_done(o))
    for note in repair_out_dir(out):  # what pool workers killed in this call left
        print(f"railvib: {note}", file=sys.stderr)
    bad = [o for o in outcomes if o.status in ("failed", "crashed")]
    _say_failures(bad, out)  # before the campaign tables, which may fail in turn (a full disk)
    fresh = [o.name for o in outcomes if o.status in ("done", "skipped")]
    notes: list[str] = []
    from pipeline.campaign import rebuild_campaign_tables  # after the runs: OVERLAP

    with pandas_hidden():  # pyarrow's conversions would import it to no purpose
        included = rebuild_campaign_tables(
            out, {o.name: o.message for o in bad}, fresh, cfg=cfg, notes=notes
        )
        for note in notes:  # what the campaign tables leave out, never silently
            print(f"railvib: note: {note}", file=sys.stderr)
        if opts.report:
            from pipeline.outputs.campaign_report import write_campaign_report

            write_campaign_report(out, included)
    campaign.summary(outcomes, out)
    if any(o.status == "crashed" for o in bad) and not any(o.status == "failed" for o in bad):
        return 1
    return 2 if bad else 0


def run_names(paths: Sequence[str | Path], cfg: Config) -> list[str]:
    """Names of the runs: ``[run] name`` for a single run, else file stems; unique.

    Raises
    ------
    InputError
        Two runs with the same name, or a name that cannot name a folder
        (:func:`pipeline.config.run_name_problem`: control characters, a leading ``.``).
    """
    from pipeline.config import run_name_problem
    from pipeline.io.registry import run_name

    names = [cfg.run_name] if (len(paths) == 1 and cfg.run_name) else [run_name(p) for p in paths]
    seen: dict[str, str | Path] = {}
    for p, n in zip(paths, names, strict=True):
        why = run_name_problem(n)
        if why is not None:  # the same rule as [run] name: a file's name becomes a folder's
            raise InputError(
                f"{p}: run name {n!r} from the file name: {why}; rename the file or, "
                "for a single run, set [run] name in the config"
            )
        if n in seen:
            raise InputError(f"{p}: run name {n!r} is also the name of {seen[n]}")
        seen[n] = p
    return names


def _execute(
    jobs: list[tuple], workers: int, scheduler: str | None, report: Callable
) -> list[RunOutcome]:
    """Every job through :func:`~pipeline.commands.process_run.process_run`; outcomes in order."""
    from pipeline.commands import process_run as pr
    from pipeline.commands.orchestrate import run_jobs
    from pipeline.versions import package_versions, railvib_version

    opts = jobs[0][-1] if jobs else pr.RunOptions()
    preload: tuple[str, ...] = ()
    cost: list[float] | None = None
    if workers > 1 and len(jobs) > 1 and not scheduler:  # a local pool: its workers share these
        preload = pr.preload_for([job[0] for job in jobs])
        preload += pr.PRELOAD_REPORT * opts.report + pr.PRELOAD_RERUN * opts.rerun
        cost = [float(pr.input_bytes(job[0])) for job in jobs]  # the longest runs first
    # what every run's manifest and report and the campaign report ask for (the package
    # versions from importlib.metadata, the compiled page template), cached once a process:
    # done here, before a pool forks, not once a worker
    if opts.report:
        from pipeline.outputs.builder import report_template

        package_versions()
        report_template()
    else:
        railvib_version()
    return run_jobs(
        pr.process_run,
        jobs,
        workers=workers,
        scheduler=scheduler,
        on_done=report,
        crashed=pr.crashed_outcome,
        preload=preload,
        overlap=OVERLAP + OVERLAP_REPORT * opts.report,
        cost=cost,
    )


def _say_failures(bad: list[RunOutcome], out: Path) -> None:
    """One stderr line per failed or crashed run, saying when its earlier outputs are kept."""
    from pipeline.tables import MANIFEST

    for o in bad:
        kind = "error" if o.status == "failed" else "internal error"
        kept = " (its earlier outputs are kept but left out of the campaign tables and queries)"
        stale = kept if (out / o.name / MANIFEST).exists() else ""
        hint = " (set RAILVIB_DEBUG=1 for the traceback)" if o.status == "crashed" else ""
        print(f"railvib: {kind}: {o.message}{stale}{hint}", file=sys.stderr)
