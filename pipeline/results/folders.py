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
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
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
            with open(os.path.join(d, MANIFEST), "rb") as fh:  # small files: one read each
                if hashlib.sha256(fh.read()).hexdigest() != entry.get("run_json_sha256"):
                    return None
        folder = Path(gen["path"])
        for rel, info in (gen.get("files") or {}).items():
            if os.stat(folder / rel).st_size != info.get("size"):
                return None
    except (OSError, TypeError, AttributeError):
        return None
    return folder


def find_results(dirs: Sequence[str | Path]) -> tuple[list[Path], dict[Path, Path]]:
    """:func:`find_run_dirs` of ``dirs``, and the run folders a trusted campaign generation covers.

    Returns
    -------
    run_dirs : list of Path
        As :func:`find_run_dirs`.
    covered : dict
        Run folder -> the generation folder (:func:`trusted_generation`) whose
        tables hold its rows; the run folders of one generation are contiguous
        in ``run_dirs`` and in its order. A campaign some of whose run folders
        were given before (reached twice) is read from its run folders.
    """
    if not dirs:
        raise InputError("no results directory given")
    run_dirs: list[Path] = []
    covered: dict[Path, Path] = {}
    keys: set[str] = set()
    for d in dirs:
        found, added = _find_one(Path(d), keys)
        run_dirs += added
        if len(added) == len(found) and found[0] != Path(d):
            gen = trusted_generation(Path(d), found)
            covered |= dict.fromkeys(found, gen) if gen is not None else {}
    return run_dirs, covered


def find_run_dirs(dirs: Sequence[str | Path]) -> list[Path]:
    """The complete run folders of every directory of ``dirs``, in order, each once.

    Raises
    ------
    InputError
        No directory given, a directory that does not exist, or one that holds
        no complete run folder.
    """
    return find_results(dirs)[0]


def _find_one(p: Path, keys: set[str]) -> tuple[list[Path], list[Path]]:
    """The run folders of ``p`` (itself or its complete run folders), and those not in ``keys``.

    ``keys`` (real paths of the run folders found so far) gets the new ones.
    """
    if not p.is_dir():
        raise InputError(f"{p}: no such directory")
    found = [p] if (p / MANIFEST).is_file() else complete_run_dirs(p)
    if not found:
        raise InputError(
            f"{p}: no results here (expected {MANIFEST} in the folder or in its "
            "run folders, as railvib process writes them)"
        )
    base = os.path.realpath(p)
    added = []
    for r in found:  # a campaign's run folder is base/name unless it is a symlink
        key = os.path.realpath(r) if r == p or r.is_symlink() else os.path.join(base, r.name)
        if key not in keys:
            keys.add(key)
            added.append(r)
    return found, added
