"""The ``railvib`` command line: a thin shell over functions a notebook can call.

Exit status: 0 done; 2 bad input or usage, with one line ``railvib: error: ...``
on stderr naming the file, channel or key; 1 an internal error. Command
handlers live in the modules that own the work (:mod:`pipeline.commands.process`,
``model``, ``simulate``, ``demo``, ``view``, ``query``) and are referenced here directly;
those modules import their heavy dependencies (numpy, the config's models,
pyarrow, matplotlib) inside the functions that use them, so ``railvib --help``
stays fast.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
from collections.abc import Sequence

from pipeline.commands import (
    demo,
    init,
    inspect,
    model,
    process,
    query,
    simulate,
    tune,
    view,
    watch,
)
from pipeline.commands.argtypes import number
from pipeline.errors import InputError, one_line_message
from pipeline.versions import railvib_version

PROG = "railvib"


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors follow our one-line, exit-2 rule."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


class _Version(argparse.Action):
    """``--version``: the installed version, looked up only when asked (importlib.metadata)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        kwargs.pop("default", None)
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:  # type: ignore[override]
        print(f"{parser.prog} {railvib_version()}")
        parser.exit()


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


def _scheduler_address(text: str) -> str:
    proto, sep, rest = text.partition("://")
    host, colon, port = rest.rpartition(":")
    if not (sep and proto and host and colon and port.isdigit()):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be PROTOCOL://HOST:PORT, e.g. tcp://10.0.0.5:8786"
        )
    return text


def _add_process(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "process",
        help="ingest, check, analyse, fit and report one or more runs",
        description="Process runs (an .mcap file, a .csv file, or a directory of CSV files each).",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help=".mcap file, .csv file or CSV directory")
    p.add_argument("--config", "-c", required=True, metavar="C.toml", help="campaign config (TOML)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output root directory")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: cores)"
    )
    p.add_argument(
        "--scheduler",
        type=_scheduler_address,
        default=None,
        metavar="ADDR",
        help="Dask scheduler, tcp://HOST:PORT",
    )
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    p.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    p.add_argument("--force", action="store_true", help="re-process runs even when unchanged")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    p.add_argument(
        "--lock-timeout",
        type=number("seconds", finite=False),  # inf waits for ever
        default=None,
        metavar="S",
        help="seconds to wait while another call writes to DIR (default 3600; 0: refuse at once)",
    )
    p.set_defaults(func=process.cmd_process)


def _add_design(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design", help="classify equipment (types A-D) and check its suspension design"
    )
    p.add_argument("--config", "-c", required=True, metavar="C.toml")
    p.add_argument(
        "--json", action="store_true", help="print the verdicts as JSON (keys in docs/outputs.md)"
    )
    p.set_defaults(func=model.cmd_design)


def _add_model(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="vehicle model: frequency response, seed figures")
    msub = p.add_subparsers(dest="model_command", metavar="SUBCOMMAND", required=True)
    f = msub.add_parser("frf", help="model frequency response to CSV")
    f.add_argument("--config", "-c", required=True, metavar="C.toml")
    f.add_argument("--direction", required=True, choices=("vertical", "lateral"))
    f.add_argument(
        "--excitation", required=True, choices=("wheelsets-in-phase", "bogie1", "bogie2")
    )
    f.add_argument("--freq", required=True, metavar="START:STOP:STEP", help="Hz, e.g. 0.5:20:0.01")
    f.add_argument("--out", "-o", required=True, metavar="F.csv")
    f.set_defaults(func=model.cmd_model_frf)
    s = msub.add_parser("seed-figures", help="reproduce the seed paper's Figures 6 and 7")
    s.add_argument("--out", "-o", required=True, metavar="DIR")
    s.set_defaults(func=model.cmd_seed_figures)


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="synthetic on-track run from the model")
    p.add_argument("--config", "-c", required=True, metavar="C.toml")
    p.add_argument("--duration", required=True, type=float, metavar="S", help="seconds")
    p.add_argument("--out", "-o", required=True, metavar="RUN.mcap|RUN_DIR")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (>= 0)")
    p.add_argument("--encoding", choices=("json", "protobuf"), default="json", help="MCAP encoding")
    p.set_defaults(func=simulate.cmd_simulate)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="process the shipped sample campaign into reports/sample/")
    p.add_argument("--out", "-o", default="reports/sample", metavar="DIR")
    p.add_argument("--quiet", "-q", action="store_true")
    p.set_defaults(func=demo.cmd_demo)


def _add_view(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="open a run's recording in the Rerun viewer")
    p.add_argument("run_dir", metavar="DIR/RUN")
    p.set_defaults(func=view.cmd_view)


def _add_query(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "query",
        help="SQL (DuckDB) over the tables of one or more output folders",
        description=(
            "DuckDB SQL over the results of process output folders (each a campaign folder or a "
            "run folder), unioned. Views: events, coupling, peaks, quality, comfort, comfort_cc, "
            "fits, event_fits, modes, runs, tune (columns in docs/outputs.md)."
        ),
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="process output folder or run folder")
    p.add_argument("--sql", required=True, metavar="SQL", help='e.g. "SELECT * FROM events"')
    p.add_argument("--format", choices=query.FORMATS, default="table", help="default: table")
    p.set_defaults(func=query.cmd_query)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Railway vehicle on-track vibration analysis.")
    parser.add_argument("--version", action=_Version, help="show railvib's version and exit")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    for add in (
        _add_process,
        _add_design,
        _add_model,
        _add_simulate,
        _add_demo,
        _add_view,
        _add_query,
    ):
        add(sub)
    inspect.add_parser(sub)
    init.add_parser(sub)
    watch.add_parser(sub)
    tune.add_parser(sub)
    return parser


#: the thread-count variables of the BLAS libraries numpy and scipy may be built with
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    """One BLAS thread per process, unless the user's environment says otherwise.

    OpenBLAS's threads spin while they wait. On the small matrices railvib
    solves they cost CPU and give no speed, and with pool workers (each with
    its threads) on few cores they cost time: a 4-run campaign took 13.4 s CPU
    and 11.5 s wall on 2 workers with the default threads, 7.9 s CPU and
    5.1 s wall with one (``bench/bench_default.py --only campaign``). Set
    before numpy is imported (the CLI's import loads none), so the workers
    forked later inherit it.
    """
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status.

    Called without ``argv`` (the console script, whose process ends on return),
    every object left is moved to the garbage collector's permanent generation
    before it returns (``gc.freeze``): the interpreter's shutdown then skips
    its last full collection over the imports' and the run's objects, which
    took 0.13-0.37 s of a ``process`` call (the sample run; 0.04-0.05 s after).
    Files, ``atexit`` handlers and threads are finished as before. A caller
    that passes ``argv`` (a notebook, a test) keeps its collector as it was.
    """
    try:
        return _run(argv)
    finally:
        if argv is None:
            gc.freeze()


def _run(argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and run its command; errors as the module docstring says."""
    from pipeline import scipy_docs

    scipy_docs.install()  # scipy.signal's import without its docstring rewriting (-0.6 s)
    one_blas_thread()
    args: argparse.Namespace | None = None
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except InputError as exc:
        msg = _one_line(str(exc))
        # inspect: one run, its file in every line (watch and init name their files themselves,
        # and a config error of watch is found before the run is looked at)
        run = getattr(args, "run", None) if getattr(args, "command", None) == "inspect" else None
        if run and str(run) not in msg:
            msg = f"{run}: {msg}"
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an unwritable --out, a full disk: the user's to fix, not a bug
        where = exc.filename or "railvib"
        print(f"{PROG}: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # an internal error: exit 1, traceback only on request
        if os.environ.get("RAILVIB_DEBUG"):
            raise
        print(
            f"{PROG}: internal error: {_subject(args)}{type(exc).__name__}: "
            f"{_one_line(str(exc))} (set RAILVIB_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


def _one_line(msg: str) -> str:
    return one_line_message(msg)


def _subject(args: argparse.Namespace | None) -> str:
    """``'RUN, RUN: '`` for an internal error: the runs (or the folder, the config) the command was given.

    ``process`` names the run itself (per run); the other commands crash as a
    whole, and the line must still say which file was being read.
    """
    if args is None:
        return ""
    for key in ("run", "runs", "run_dir", "dirs", "config"):
        value = getattr(args, key, None)
        if value:
            files = value if isinstance(value, list) else [value]
            return ", ".join(str(f) for f in files) + ": "
    return ""


if __name__ == "__main__":
    sys.exit(main())
