"""Which run folders a set of output directories holds.

A run folder is complete when it has its manifest, :data:`pipeline.tables.MANIFEST`
(``process`` writes it last); hidden folders (``process``'s staging folders)
are never runs. A directory given to :func:`find_run_dirs` is either a run
folder itself or a campaign folder (``process --out``) with run folders
inside; the same run folder reached twice (a campaign and one of its runs) is
counted once.

A campaign folder's tables (``DIR/.campaign/current/``, one generation, see
:mod:`pipeline.outdir`) stand in for its run folders' own files when they
were built from exactly the run folders that are there now, each with the
same ``run.json`` (:func:`trusted_generation`): one file per view to scan
instead of one per run, the same rows in the same order.

A run folder whose latest processing failed still holds its earlier result,
which is no longer current: the generation lists it as *stale*, with the
reason and the SHA-256 of the ``run.json`` it then had (:func:`stale_runs`).
Until a call processes or skips that run again (its ``run.json`` then changes,
or the next generation no longer lists it), the campaign tables, the campaign
report, ``railvib query`` and ``open_results`` all leave it out
(:func:`current_run_dirs`, :func:`find_results`).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from pipeline.errors import InputError
from pipeline.outdir import campaign_generation
from pipeline.tables import MANIFEST


def complete_run_dirs(out: str | Path, exclude: Sequence[str] = ()) -> list[Path]:
    """The complete run folders directly under ``out`` (hidden folders aside), by name."""
    skip = set(exclude)
    try:
        entries = list(os.scandir(out))
    except (FileNotFoundError, NotADirectoryError):
        return []
    names = sorted(
        e.name
        for e in entries
        if not e.name.startswith(".")
        and e.name not in skip
        and e.is_dir()
        and os.path.isfile(os.path.join(e.path, MANIFEST))
    )
    return [Path(out) / n for n in names]


def _sha256(path: str | Path) -> str | None:
    try:
        with open(path, "rb") as fh:  # small files: one read each
            return hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return None


def stale_runs(out: str | Path, failed: Mapping[str, str], fresh: Sequence[str] = ()) -> list[dict]:
    """The stale runs of ``out`` after a call: ``[{"run", "reason", "run_json_sha256"}]``, by name.

    A run is stale when its latest processing failed and its folder still holds
    an earlier result: ``failed`` (run -> the failure's one-line message) of this
    call whose folder has a ``run.json``, and the current generation's stale runs
    not in ``fresh`` (done or skipped in this call) whose ``run.json`` is
    unchanged since.
    """
    entries = {
        name: e
        for name, e in _recorded_stale(out).items()
        if name not in fresh and name not in failed
    }
    for name, reason in failed.items():
        sha = _sha256(os.path.join(out, name, MANIFEST))
        if sha is not None:
            entries[name] = {"run": name, "reason": reason, "run_json_sha256": sha}
    return [entries[n] for n in sorted(entries)]


def stale_in(campaign: str | Path) -> dict[str, str]:
    """Run name -> reason of the stale runs of a campaign folder's current generation.

    Only a run whose ``run.json`` still has the SHA-256 recorded counts (a folder
    replaced since holds another result).
    """
    return {
        name: f"its latest processing failed: {e.get('reason') or 'no reason recorded'}"
        for name, e in _recorded_stale(campaign).items()
    }


def _recorded_stale(campaign: str | Path) -> dict[str, dict]:
    """Run name -> entry of the current generation's stale runs whose ``run.json`` is unchanged."""
    gen = campaign_generation(campaign) or {}
    out: dict[str, dict] = {}
    for e in gen.get("stale") or ():
        name = e.get("run") if isinstance(e, dict) else None
        if not name:
            continue
        sha = _sha256(os.path.join(campaign, name, MANIFEST))
        if sha is not None and sha == e.get("run_json_sha256"):
            out[name] = e
    return out


def current_run_dirs(out: str | Path) -> list[Path]:
    """The complete run folders of ``out`` that are current (:func:`complete_run_dirs` less the stale)."""
    return complete_run_dirs(out, exclude=list(stale_in(out)))


def trusted_generation(campaign: Path, runs: Sequence[Path]) -> Path | None:
    """The current campaign generation's folder of ``campaign`` if it holds exactly ``runs``.

    Trusted when its run list is ``runs``'s names in the same order, each
    ``run.json`` has the SHA-256 the generation recorded, and each table file
    has its recorded size; else None (the per-run files are read).
    """
    gen = campaign_generation(campaign)
    if gen is None or [r.get("run") for r in gen.get("runs", ())] != [d.name for d in runs]:
        return None
    try:
        for entry, d in zip(gen["runs"], runs, strict=True):
            if _sha256(os.path.join(d, MANIFEST)) != entry.get("run_json_sha256"):
                return None
        folder = Path(gen["path"])
        for rel, info in (gen.get("files") or {}).items():
            if os.stat(folder / rel).st_size != info.get("size"):
                return None
    except (OSError, TypeError, AttributeError):
        return None
    return folder


def find_results(
    dirs: Sequence[str | Path],
) -> tuple[list[Path], dict[Path, Path], dict[Path, str]]:
    """:func:`find_run_dirs` of ``dirs``, the run folders a trusted campaign generation covers, the stale.

    Returns
    -------
    run_dirs : list of Path
        As :func:`find_run_dirs`: the current run folders (stale ones left out).
    covered : dict
        Run folder -> the generation folder (:func:`trusted_generation`) whose
        tables hold its rows; the run folders of one generation are contiguous
        in ``run_dirs`` and in its order. A campaign some of whose run folders
        were given before (reached twice) is read from its run folders.
    stale : dict
        Run folder -> why it was left out (:func:`stale_in`), in the order found.

    Raises
    ------
    InputError
        No directory given, a directory that does not exist, or one that holds
        no current run folder (naming the stale ones).
    """
    if not dirs:
        raise InputError("no results directory given")
    run_dirs: list[Path] = []
    covered: dict[Path, Path] = {}
    stale: dict[Path, str] = {}
    keys: set[str] = set()
    for d in dirs:
        found, added, left_out = _find_one(Path(d), keys)
        run_dirs += added
        stale |= left_out
        if found and len(added) == len(found) and found[0] != Path(d):
            gen = trusted_generation(Path(d), found)
            covered |= dict.fromkeys(found, gen) if gen is not None else {}
    return run_dirs, covered, stale


def find_run_dirs(dirs: Sequence[str | Path]) -> list[Path]:
    """The current complete run folders of every directory of ``dirs``, in order, each once.

    Raises
    ------
    InputError
        No directory given, a directory that does not exist, or one that holds
        no current complete run folder.
    """
    return find_results(dirs)[0]


def _find_one(p: Path, keys: set[str]) -> tuple[list[Path], list[Path], dict[Path, str]]:
    """The current run folders of ``p`` (itself or its run folders), those not in ``keys``, the stale.

    ``keys`` (real paths of the run folders found so far) gets the new ones.
    """
    if not p.is_dir():
        raise InputError(f"{p}: no such directory")
    if (p / MANIFEST).is_file():  # a run folder: stale where its campaign says so
        a = Path(os.path.abspath(p))
        why = stale_in(a.parent).get(a.name)
        found, stale = ([], {p: why}) if why is not None else ([p], {})
    else:
        reasons = stale_in(p)
        found = complete_run_dirs(p, exclude=list(reasons))
        stale = {p / n: why for n, why in reasons.items()}
    if not found:
        left = "; ".join(f"{d.name} left out: {why}" for d, why in stale.items())
        raise InputError(
            f"{p}: no current results ({left})"
            if stale
            else f"{p}: no results here (expected {MANIFEST} in the folder or in its "
            "run folders, as railvib process writes them)"
        )
    base = os.path.realpath(p)
    added = []
    for r in found:  # a campaign's run folder is base/name unless it is a symlink
        key = os.path.realpath(r) if r == p or r.is_symlink() else os.path.join(base, r.name)
        if key not in keys:
            keys.add(key)
            added.append(r)
    return found, added, stale
