"""Processing one run: every stage, into a run folder that appears only when complete.

:func:`process_run` processes one run (in this process, a worker process or
a Dask worker) and writes ``DIR/<run>/``: the contract's tables, ``fit.json``,
``report.html``, ``recording.rrd`` and ``run.json`` (the run's manifest: the
content hash of its inputs and config, the stages run, the package version).
The run's folder is built in a hidden staging folder and swapped into place
only when complete, so a run that crashes or is killed never leaves a
half-written folder that looks complete.

A run whose inputs and config hash to the value in its ``run.json`` is skipped
(``force`` re-processes it), so an interrupted campaign resumes where it
stopped, unless its folder no longer matches the file list in ``run.json``
or an output asked for now (report, recording) was not asked for then
(:mod:`pipeline.commands.runfolder`). The campaign around the runs is :mod:`pipeline.commands.process`.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline import tables
from pipeline.analysis.track import track_issues
from pipeline.commands.progress import Progress, StageTimer, peak_rss_mb
from pipeline.commands.runfolder import file_list, output_error, swap_into_place
from pipeline.config import Config, load_config
from pipeline.errors import InputError, one_line_message
from pipeline.io.base import run_files, with_reader_steps
from pipeline.io.registry import open_run, reader_module
from pipeline.tables import MANIFEST
from pipeline.types import Run
from pipeline.versions import railvib_version

if TYPE_CHECKING:
    from pipeline.context import RunContext

#: imported before a local pool forks its workers (they share them), whatever the runs' kind
PRELOAD = (
    "pipeline.wide.lane",
    "pipeline.analysis.stage",
    "pipeline.fit.stage",
    "pyarrow.parquet",
    "pipeline.dsp.decimate",  # the wide lane's first block
)
#: imported before the pool for runs of a kind (by its reader's module, :data:`READERS`)
READER_PRELOAD = {
    # orjson: a JSON message the typed decoder does not cover
    "pipeline.io.mcap.reader": ("pipeline.io.mcap.reader", "mcap.reader", "orjson"),
    "pipeline.io.csv.reader": ("pipeline.io.csv.reader", "pyarrow.csv"),
}
#: an MCAP channel's message encoding -> the decoder its runs import (the rest decode alone)
DECODER_PRELOAD = {
    "protobuf": ("mcap_protobuf.decoder", "pipeline.io.mcap.protowire"),
    "cdr": ("mcap_ros2.decoder",),
}
#: imported before the pool too when the run's report (or recording) is asked for: rerun's
#: import alone is 1.4 s a worker on a quiet machine; its bar charts go through
#: pyarrow.compute (0.13-0.16 s a worker at load 3)
PRELOAD_REPORT = ("pipeline.outputs.run_report", "pipeline.tune.document")  # + its tuning section
PRELOAD_RERUN = ("pipeline.outputs.recording", "rerun", "pyarrow.compute")
HASH_VERSION = "1"


def preload_for(paths: Sequence[str | Path]) -> tuple[str, ...]:
    """What a pool's parent imports before its workers fork to read runs ``paths``.

    :data:`PRELOAD`, the readers of the runs' kinds (:data:`READER_PRELOAD`; a kind
    without an entry is imported by the worker that reads it) and, for MCAP runs,
    the decoders of the message encodings in their summaries (:data:`DECODER_PRELOAD`;
    all of them for a file whose summary cannot be read). The decoders and the CSV
    reader a 6-min JSON-batch campaign does not use cost the parent 0.03-0.05 s of
    its serial start.
    """
    out = list(PRELOAD)
    encodings: set[str] = set()
    for path in paths:
        module = reader_module(path)
        out += READER_PRELOAD.get(module or "", ())
        if module == "pipeline.io.mcap.reader":
            found = _mcap_encodings(Path(path))
            encodings |= set(DECODER_PRELOAD) if found is None else found
    for e in sorted(encodings):
        out += DECODER_PRELOAD.get(e, ())
    return tuple(dict.fromkeys(out))


def _mcap_encodings(path: Path) -> set[str] | None:
    """The message encodings of ``path``'s channels from its summary; None without one.

    None for a path that is not a regular file, which is not opened: a named pipe
    would block the parent for ever (:func:`~pipeline.io.registry.refuse_special`:
    the worker that opens the run refuses it).
    """
    from mcap.reader import make_reader

    if not path.is_file():
        return None
    try:
        with path.open("rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - a damaged file: its own reading says what is wrong
        return None
    return None if summary is None else {c.message_encoding for c in summary.channels.values()}


@dataclass(frozen=True)
class RunOptions:
    """Per-run processing options (picklable, sent to workers)."""

    report: bool = True
    rerun: bool = True
    force: bool = False
    quiet: bool = True


@dataclass(frozen=True)
class RunOutcome:
    """What happened to one run."""

    path: str
    name: str
    status: str  # "done" | "skipped" | "failed" | "crashed"
    message: str = ""
    seconds: float = 0.0
    stages: tuple[str, ...] = field(default_factory=tuple)


def _header(cfg_text: str) -> Any:
    h = hashlib.sha256()
    for part in (HASH_VERSION, railvib_version(), cfg_text):
        h.update(part.encode())
        h.update(b"\0")
    return h


def input_key(path: Path, cfg_text: str) -> str:
    """The skip key, known before reading: SHA-256 over version, config text, files' names, sizes, mtimes.

    ``run.json`` records it beside :func:`input_hash`; a run whose key is
    unchanged is skipped without reading its files.
    """
    h = _header(cfg_text)
    files = run_files(path)
    for f in files:
        st = f.stat()
        h.update(f"{f.name}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
    return h.hexdigest()


def input_bytes(path: str | Path) -> int:
    """The size of a run's files (:func:`~pipeline.io.base.run_files`), bytes: its expected cost.

    0 for a run whose files cannot be listed or read: its own processing says why.
    """
    try:
        return sum(f.stat().st_size for f in run_files(Path(path)))
    except (OSError, InputError):
        return 0


def input_hash(digests: Sequence[tuple[str, int, str]], cfg_text: str) -> str:
    """The content hash: SHA-256 over version, config text and each file's name, size and SHA-256.

    ``digests`` come from the reader (:meth:`pipeline.io.base.RunSource.file_digests`),
    hashed from the bytes ingest read.
    """
    h = _header(cfg_text)
    for name, size, sha in digests:
        h.update(f"{name}\0{size}\0{sha}\0".encode())
    return h.hexdigest()


def _skip_check(run_dir: Path, key: str, opts: RunOptions) -> str | None:
    """None when ``run_dir`` holds a complete, current processing; else why not.

    The reason is empty when there is nothing to say (no earlier result, or
    inputs or config changed); else it says what is damaged or missing
    (:func:`pipeline.commands.runfolder.check_folder`, outputs not requested before).
    """
    from pipeline.commands.runfolder import check_folder, read_manifest

    man = read_manifest(run_dir)
    if man is None or man.get("input_key") != key or man.get("status") != "done":
        return ""
    asked = man.get("outputs") or {}
    for key, wanted, what in (
        ("report", opts.report, "report.html"),
        ("rerun", opts.rerun, "recording.rrd"),
    ):
        if wanted and not asked.get(key):
            return f"{what} was not requested before"
    return check_folder(run_dir, man)


def process_run(
    run_path: str,
    cfg_path: str,
    out_dir: str,
    name: str,
    opts: RunOptions = RunOptions(),
) -> RunOutcome:
    """Process one run into ``out_dir/name``; never raises for bad input.

    Returns
    -------
    RunOutcome
        ``failed`` with a one-line message for bad input, ``crashed`` for an
        internal error, ``skipped`` when the outputs are current.
    """
    t_start = time.perf_counter()
    path, out = Path(run_path), Path(out_dir)
    try:
        cfg_text = Path(cfg_path).read_text(encoding="utf-8")
        cfg = load_config(cfg_path)
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
        key = input_key(path, cfg_text)
        why = None if opts.force else _skip_check(out / name, key, opts)
        if why is None and not opts.force:
            return RunOutcome(run_path, name, "skipped", seconds=time.perf_counter() - t_start)
        if why:
            print(f"railvib: {out / name}: re-processing: {why}", file=sys.stderr, flush=True)
        timer = StageTimer(t_start)
        timer.lap("setup")
        job = _Job(path, cfg, cfg_path, cfg_text, out, name, key, timer, opts)
        stages = _run_stages(job)
    except InputError as exc:
        return RunOutcome(run_path, name, "failed", naming_run(str(exc), name, run_path))
    except OSError as exc:  # unreadable input, unwritable output, a full disk
        where = exc.filename or run_path
        msg = f"{where}: {exc.strerror or exc}"
        if not str(where).startswith(str(out / name)):  # an output error names its output path
            msg = naming_run(msg, name, run_path)
        return RunOutcome(run_path, name, "failed", msg)
    except Exception as exc:  # an internal error: reported, and the campaign goes on
        if os.environ.get("RAILVIB_DEBUG"):
            raise
        msg = naming_run(f"{type(exc).__name__}: {exc}", name, run_path)
        return RunOutcome(run_path, name, "crashed", msg)
    return RunOutcome(run_path, name, "done", seconds=time.perf_counter() - t_start, stages=stages)


@dataclass(frozen=True)
class _Job:
    """One run to process: its input, config, output folder, skip key and stage timer."""

    path: Path
    cfg: Config
    cfg_path: str
    cfg_text: str
    out: Path  # the campaign folder; the run's folder is ``out / name``
    name: str
    key: str  # the skip key (:func:`input_key`)
    timer: StageTimer
    opts: RunOptions


def _run_stages(job: _Job) -> tuple[str, ...]:
    """Ingest, analyse and write one run into a staging folder, then swap it into place."""
    with warnings.catch_warnings(record=True) as caught:
        # numpy's, matplotlib's and the readers' warnings are no stderr noise in a log
        # file or a pool's output: each is recorded once as a run issue in run.json
        warnings.simplefilter("always")
        return _stages_into_place(job, caught)


def _stages_into_place(job: _Job, caught: list[warnings.WarningMessage]) -> tuple[str, ...]:
    """The body of :func:`_run_stages`; ``caught`` fills with the warnings raised meanwhile."""
    from pipeline.context import RunContext
    from pipeline.wide.lane import read_run
    from pipeline.wide.quality import quality_table

    path, cfg, out, name, opts, timer = job.path, job.cfg, job.out, job.name, job.opts, job.timer
    progress = Progress(name, quiet=opts.quiet)
    source = open_run(path, cfg)
    source.start_hashing()
    progress.stage("ingest")
    with np.errstate(over="ignore", invalid="ignore"):  # absurd values are a quality issue
        wide = read_run(source, cfg, progress=lambda n: progress.tick(f"{n} blocks read"))
    run = with_reader_steps(wide.run, source.notes)
    run = replace(run, name=name, issues=(*run.issues, *track_issues(run)))
    wide = replace(wide, run=run)
    digest = input_hash(source.file_digests(), job.cfg_text)
    timer.lap("ingest")
    staging = out / f".{name}.partial-{os.getpid()}"
    try:
        if staging.exists():
            shutil.rmtree(staging)
        staging.mkdir(parents=True)
        ctx = RunContext(name=name, cfg=cfg, config_path=job.cfg_path, wide=wide, out_dir=staging)
        ctx = ctx.with_stage("ingest", tables={"quality": quality_table(wide.run)})
        for stage, func in _later_stages(opts):
            progress.stage(stage)
            ctx = func(ctx)
            timer.lap(stage)
        for tname in tables.TABLE_NAMES:
            table = ctx.tables.get(tname, tables.empty_table(tname))
            tables.write_table(table, staging / f"{tname}.parquet")
        timer.lap("outputs")
        man = _manifest(ctx, path, digest, job.key, timer.rounded()) | {
            "outputs": {"report": opts.report, "rerun": opts.rerun}
        }
        man["issues"] += warning_issues(caught)
        tables.write_json_atomic(man | {"files": file_list(staging)}, staging / MANIFEST)
        swap_into_place(staging, out / name)
    except OSError as exc:  # a full disk, a read-only or unwritable --out: name the output
        raise output_error(exc, out, name) from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    progress.done()
    return ctx.stages


def _manifest(
    ctx: RunContext, path: Path, digest: str, key: str, timings: dict[str, float]
) -> dict:
    """The run's ``run.json``: with the run's start (UTC, from the logger's clock) and duration (s)."""
    start = ctx.run.start_utc
    return {
        "run": ctx.name,
        "date": start.isoformat(timespec="seconds") if start is not None else None,
        "mileage_km": ctx.cfg.run.for_run("mileage_km", ctx.name),
        "duration_s": ctx.run.t_end_s,
        "source": str(path),
        "input_hash": digest,
        "input_key": key,
        "status": "done",
        "stages": list(ctx.stages),
        "railvib_version": railvib_version(),
        "python": sys.version.split()[0],
        "issues": list(ctx.run.issues),
        "problems": list(ctx.analysis.problems) if ctx.analysis is not None else [],
        "timings_s": timings,
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def warning_issues(caught: Sequence[warnings.WarningMessage]) -> list[str]:
    """One run issue per distinct warning a library (or railvib) raised while the run was processed."""
    seen: dict[tuple[str, str], str] = {}
    for w in caught:
        text = " ".join(str(w.message).split())
        key = (w.category.__name__, text)
        if key not in seen:
            where = f"{Path(w.filename).name}:{w.lineno}"
            seen[key] = f"warning while processing ({where}): {w.category.__name__}: {text}"
    return list(seen.values())


def analysis_stage(ctx: RunContext) -> RunContext:
    """Hunting, spectra, coupling and comfort on the analysis lane (:mod:`pipeline.analysis`)."""
    from pipeline.analysis.stage import analyse_run
    from pipeline.wide.quality import quality_table

    with np.errstate(over="ignore", invalid="ignore"):  # absurd values are a quality issue
        result = analyse_run(ctx.run, ctx.cfg)
    # what could not be evaluated is said where a --no-report user looks: the quality
    # table (per channel) and run.json (all of it), not only in the report
    quality = quality_table(ctx.run, _problems_by_channel(result.problems, ctx.run))
    tables = {**ctx.tables, **result.tables, "quality": quality}
    return ctx.with_stage("analysis", analysis=result, tables=tables)


def _problems_by_channel(problems: Sequence[str], run: Run) -> dict[str, list[str]]:
    """The problems that name a channel of ``run``, by channel, without the channel prefix."""
    out: dict[str, list[str]] = {}
    for p in problems:
        for name in re.findall(r"channel '([^']+)'", p):
            if name in run.channels:
                out.setdefault(name, []).append(p.replace(f"channel '{name}': ", ""))
    return out


def _later_stages(opts: RunOptions) -> list[tuple[str, Callable[[RunContext], RunContext]]]:
    """The stages after ingest, in order; each returns a new context."""
    stages: list[tuple[str, Callable[[RunContext], RunContext]]] = [("analysis", analysis_stage)]
    from pipeline.fit.stage import fit_stage

    stages.append(("fit", fit_stage))
    if opts.report:
        from pipeline.outputs.run_report import write_report_stage

        stages.append(("report", write_report_stage))
    if opts.rerun:
        from pipeline.outputs.recording import write_recording_stage

        stages.append(("recording", write_recording_stage))
    return stages


def crashed_outcome(job: tuple, why: str) -> RunOutcome:
    """The outcome of a run whose worker died on every attempt (``job``: :func:`process_run`'s arguments)."""
    path, name = str(job[0]), str(job[3])
    return RunOutcome(path=path, name=name, status="crashed", message=naming_run(why, name, path))


def naming_run(message: str, name: str, path: str) -> str:
    """``message`` on one line, naming the run's file and, where it differs from the file's stem, the run.

    Readers name the file in most messages; the ones raised further on (an
    analysis that finds no overlap in time, an internal error) do not know it.
    A message that already names the file keeps its wording; any other gets
    ``PATH: `` in front; a run named by ``[run] name`` gets ``run 'NAME': ``.
    """
    from pipeline.io.registry import run_name

    msg = one_line_message(message)
    if path not in msg:
        msg = f"{path}: {msg}"
    if name != run_name(path):
        msg = f"run {name!r}: {msg}"
    return msg
