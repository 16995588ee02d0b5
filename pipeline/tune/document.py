"""The whole ``tune.json`` of one or more processed runs (their excitation pooled).

``{"runs", "weighting", "results": [entry per equipment and direction],
"missing": [{"equipment", "direction", "reasons", "runs"}]}``; an entry is
:func:`pipeline.tune.result.tune_entry`'s. A pair is tuned on the runs that
identify what it needs; a run that does not is listed in the entry's
``runs_left_out`` with its reasons, and a pair no run can tune is ``missing``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from model.identify import rounded
from pipeline.errors import InputError
from pipeline.fit.equipment import DIRECTIONS
from pipeline.tables import TUNE_JSON
from pipeline.tune.cases import ProcessedRun, case, load_run
from pipeline.tune.result import tune_entry
from pipeline.tune.search import WEIGHTING

__all__ = ["TUNE_JSON", "tune_document", "tune_pair"]


def _equipment_names(runs: Sequence[ProcessedRun], only: str | None) -> list[str]:
    names = list(dict.fromkeys(e.name for r in runs for e in r.equipment))
    if only is None:
        return names
    if only not in names:
        raise InputError(f"--equipment {only!r}: no such equipment in the runs (have {names})")
    return [only]


def tune_pair(
    runs: Sequence[ProcessedRun], name: str, d: str, robust: bool = True
) -> tuple[dict | None, dict]:
    """``(entry or None, what each run lacks)`` of equipment ``name`` in direction ``d``."""
    cases, lacking = [], {}
    for r in runs:
        eq = next((e for e in r.equipment if e.name == name), None)
        if eq is None:
            lacking[r.folder.name] = [f"no equipment {name!r} in the run's config"]
            continue
        if eq.rigid:
            lacking[r.folder.name] = [f"{name!r} is rigidly fastened: no mount to tune"]
            continue
        c = case(r, name, d)
        if isinstance(c, list):
            lacking[r.folder.name] = c
        else:
            cases.append((r, eq, c))
    if not cases:
        return None, lacking
    r0, eq, _ = cases[0]
    entry = tune_entry([c for _, _, c in cases], eq, d, r0.meta["limits"].get(name, {}), robust)
    entry["runs_left_out"] = lacking
    entry["assumed"] = sorted({*entry["assumed"], *_differing(cases, name)})
    return entry, lacking


def _differing(cases: Sequence[tuple], name: str) -> list[str]:
    """What the pooled runs state differently for equipment ``name`` (the first run's is used)."""
    r0, eq0, _ = cases[0]
    notes = []
    for r, eq, _ in cases[1:]:
        if not np.isclose(eq.mass_kg, eq0.mass_kg, rtol=1e-6):
            notes.append(
                f"{name}: run {r.folder.name!r} states {eq.mass_kg:g} kg, run "
                f"{r0.folder.name!r} {eq0.mass_kg:g} kg; the limits and design range are "
                f"{r0.folder.name!r}'s"
            )
        if r.meta["limits"].get(name, {}) != r0.meta["limits"].get(name, {}):
            notes.append(
                f"{name}: run {r.folder.name!r} states other mount limits than "
                f"{r0.folder.name!r}; {r0.folder.name!r}'s are used"
            )
    return notes


def tune_document(
    folders: Sequence[str | Path], equipment: str | None = None, robust: bool = True
) -> dict:
    """The ``tune.json`` document of the run folders ``folders`` (module docstring).

    ``robust=False``: without the robust optimum (the reports' quicker form).
    """
    runs = [load_run(f) for f in folders]
    names = [r.folder.name for r in runs]
    if len(set(names)) != len(names):
        raise InputError(f"a run folder is given twice: {names}")
    doc: dict = {"runs": names, "weighting": WEIGHTING, "results": [], "missing": []}
    for name in _equipment_names(runs, equipment):
        for d in DIRECTIONS:
            entry, lacking = tune_pair(runs, name, d, robust)
            if entry is not None:
                doc["results"].append(entry)
            else:
                reasons = list(dict.fromkeys(x for v in lacking.values() for x in v))
                doc["missing"].append(
                    {"equipment": name, "direction": d, "reasons": reasons, "runs": names}
                )
    return rounded(doc)
