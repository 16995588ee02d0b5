"""``railvib tune DIR/RUN... [--equipment NAME] [--json] [--out F.json]``: the best mount.

Loads processed runs (``fit.json``, ``frame_csd.npz``), pools their frame
excitation and writes ``tune.json`` (:mod:`pipeline.tune.document`): into the
run folder for one run, else into the runs' common parent folder, or to
``--out``. ``--json`` prints the document instead of the summary lines.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``railvib tune``."""
    p = sub.add_parser(
        "tune",
        help="the equipment mount frequency and damping that would make the car body ride best",
        description=(
            "Predict the car body's weighted floor response over each equipment's mount "
            "frequency and damping from the identified model driven by the measured bogie "
            "frames of processed runs (pooled); write tune.json (keys in docs/outputs.md)."
        ),
    )
    p.add_argument("runs", nargs="+", metavar="DIR/RUN", help="processed run folder")
    p.add_argument("--equipment", default=None, metavar="NAME", help="only this equipment")
    p.add_argument("--json", action="store_true", help="print tune.json to stdout")
    p.add_argument("--out", "-o", default=None, metavar="F.json", help="where to write tune.json")
    p.set_defaults(func=cmd_tune)


def _target(runs: list[str], out: str | None) -> Path:
    from pipeline.tune.document import TUNE_JSON

    if out is not None:
        return Path(out)
    if len(runs) == 1:
        return Path(runs[0]) / TUNE_JSON
    parents = {Path(r).resolve().parent for r in runs}
    if len(parents) != 1:
        from pipeline.errors import InputError

        raise InputError("runs from different folders: say where tune.json goes with --out")
    return parents.pop() / TUNE_JSON


def summary_lines(doc: dict) -> list[str]:
    """One line per tuned equipment and direction, one per missing pair."""
    out = []
    for e in doc["results"]:
        cur, opt, rob = e["current"], e["optimum"], e["robust"]
        head = f"{e['equipment']} {e['direction']} (type {e['type']}): current {cur['frequency_hz']:.2f} Hz"
        if "missing" in opt:
            out.append(f"{head}; {opt['missing']}")
            continue
        lo, hi = opt["improvement_ci_pct"]
        out.append(
            f"{head} {cur['damping_ratio']:.3f}, floor {cur['floor_weighted_rms_ms2']:.4f} m/s^2; "
            f"optimum {opt['frequency_hz']:.2f} Hz {opt['damping_ratio']:.3f}: "
            f"{opt['improvement_pct']:+.1f} % ({lo:+.1f} to {hi:+.1f}); "
            f"robust {rob.get('frequency_hz', float('nan')):.2f} Hz"
        )
    for m in doc["missing"]:
        out.append(f"{m['equipment']} {m['direction']}: not tuned: {'; '.join(m['reasons'])}")
    return out


def cmd_tune(args: argparse.Namespace) -> int:
    """Handler of ``railvib tune``."""
    from pipeline.tables import write_json_atomic
    from pipeline.tune.document import tune_document

    target = _target(args.runs, args.out)
    doc = tune_document(args.runs, args.equipment)
    write_json_atomic(doc, target)
    if args.json:
        print(target.read_text(encoding="utf-8"), end="")  # as written: NaN as null
    else:
        for line in summary_lines(doc):
            print(line)
        print(f"wrote {target}")
    return 0
