"""``railvib watch``: live hunting alarms while a logger writes the run, then ``process``.

Stdout carries the alarm lines only (one JSON object per line, the contract's
``watch`` section, fields in the README); everything for humans goes to
stderr, the status line only when stderr is a terminal. The config is loaded
and every channel's source checked before the file is opened, so a bad config
is exit 2 before anything is watched. With ``--out`` the run is then
processed exactly as ``railvib process RUN --config C --out DIR`` would
(the same function); a file that was never finished is salvaged as truncated
by the readers, as ``process`` does.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pipeline.commands.argtypes import number
from pipeline.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``watch`` subcommand."""
    p = sub.add_parser(
        "watch",
        help="follow a run while it is written: live hunting alarms (JSON lines on stdout)",
    )
    p.add_argument("run", metavar="RUN", help=".mcap file, .csv file or CSV directory")
    p.add_argument("--config", required=True, type=Path, metavar="C.toml")
    p.add_argument("--out", type=Path, metavar="DIR", help="process the run when the watch ends")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--viewer", action="store_true", help="spawn the Rerun viewer, stream live")
    view.add_argument("--connect", metavar="ADDR", help="stream to a running Rerun viewer")
    p.add_argument(
        "--idle-timeout",
        type=number("seconds", strict=True),
        default=30.0,
        metavar="S",
        help="stop after S seconds without growth (default 30)",
    )
    p.add_argument(
        "--replay",
        type=number("a speed factor", strict=True),
        metavar="SPEED",
        help="play a finished MCAP file at SPEED x",
    )
    p.add_argument("--no-report", action="store_true", help="with --out: no report.html")
    p.add_argument("--no-rerun", action="store_true", help="with --out: no recording.rrd")
    p.set_defaults(func=cmd_watch)


def _emit(line: dict) -> None:
    sys.stdout.write(json.dumps(line) + "\n")
    sys.stdout.flush()


def cmd_watch(args: argparse.Namespace) -> int:
    """Handler of ``railvib watch``."""
    from pipeline.config import load_config
    from pipeline.live.follower import open_follower
    from pipeline.live.session import Watch, run_name, stderr_status

    cfg = load_config(args.config)
    if not cfg.channels:
        raise InputError(f"{args.config}: watch needs [[channels]] in the config")
    run = Path(args.run)
    follower = open_follower(run, cfg, args.replay)
    tty = sys.stderr.isatty()
    viewer = _viewer(args, cfg, run_name(run, cfg))
    try:
        watch = Watch(follower, cfg, run_name(run, cfg), _emit, stderr_status if tty else None)
        if viewer is not None:
            watch.add_listener(viewer)
        _say_criteria(cfg)
        summary = watch.run_until_end(
            args.idle_timeout,
            ready=lambda: print(
                f"railvib watch: {run}: watching (idle timeout {args.idle_timeout:g} s)",
                file=sys.stderr,
                flush=True,
            ),
        )
    finally:
        follower.close()
        if viewer is not None:
            viewer.close()
    if tty:
        sys.stderr.write("\n")
    print(
        f"railvib watch: {run}: stopped ({summary.ended_by}) at run time "
        f"{summary.run_time_s:.1f} s, {summary.alarms} alarm(s)",
        file=sys.stderr,
    )
    for topic in summary.unseen_topics:
        print(f"railvib watch: {run}: no messages on topic {topic!r} yet", file=sys.stderr)
    if args.out is None:
        return 0
    from pipeline.commands.process import process_campaign

    return process_campaign(
        [run],
        args.config,
        args.out,
        workers=1,
        report=not args.no_report,
        rerun=not args.no_rerun,
    )


def _say_criteria(cfg) -> None:
    from pipeline.live.session import en14363_limit

    crit = cfg.analysis.hunting.criterion
    if crit in ("en14363", "both") and en14363_limit(cfg) is None:
        print(
            "railvib watch: en14363 needs the bogie mass ([vehicle] bogie_mass_kg) or "
            "analysis.hunting.en14363_limit_ms2; not judged live (process cannot either)",
            file=sys.stderr,
        )


def _viewer(args: argparse.Namespace, cfg, run: str):
    if not (args.viewer or args.connect):
        return None
    from pipeline.commands.watch_view import LiveView

    return LiveView(run, cfg, spawn=args.viewer, connect=args.connect)
