"""``railvib view DIR/RUN``: open a run's ``recording.rrd`` in the Rerun viewer.

The viewer is the ``rerun`` executable that rerun-sdk installs (or
``python -m rerun`` when it is not on ``PATH``), started in its own session
so the command returns once the viewer is up. Without a display (``$DISPLAY``
and ``$WAYLAND_DISPLAY`` unset on Linux) the command says so and how to look
at the file elsewhere, instead of starting a viewer that would hang or crash.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path

from pipeline.errors import InputError

RECORDING = "recording.rrd"
STARTUP_GRACE_S = 2.0  # a viewer that has not exited by then is taken as running


def recording_path(run_dir: str | Path) -> Path:
    """The recording of ``DIR/RUN`` (or the ``.rrd`` file itself), which must exist.

    Raises
    ------
    InputError
        Neither ``DIR/RUN/recording.rrd`` nor an ``.rrd`` file at the path exists.
    """
    p = Path(run_dir)
    rrd = p if p.suffix == ".rrd" else p / RECORDING
    if rrd.is_file():
        return rrd
    if p.suffix != ".rrd" and not p.is_dir():
        raise InputError(f"{p}: no such run folder (expected DIR/RUN written by railvib process)")
    raise InputError(f"{rrd}: no recording (process the run again without --no-rerun to write it)")


def has_display(env: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a GUI can open: always on macOS and Windows, else ``$DISPLAY`` or ``$WAYLAND_DISPLAY``."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def viewer_command(rrd: Path) -> list[str]:
    """The command line that opens ``rrd`` in the Rerun viewer."""
    exe = shutil.which("rerun")
    if exe:
        return [exe, str(rrd)]
    return [sys.executable, "-m", "rerun", str(rrd)]


def cmd_view(args) -> int:
    """Handler of ``railvib view DIR/RUN``."""
    rrd = recording_path(args.run_dir)
    if not has_display():
        raise InputError(
            f"no display to open the Rerun viewer on ($DISPLAY and $WAYLAND_DISPLAY are unset); "
            f"open {rrd} on a machine with one (`rerun {rrd}`), or serve it to a browser "
            f"with `rerun --web-viewer {rrd}`"
        )
    cmd = viewer_command(rrd)
    # stderr goes to a file, not a pipe: a pipe nobody reads would fill up (or break once
    # this command returns) and stall or kill the viewer
    with tempfile.TemporaryFile() as log:
        try:
            proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
                start_new_session=True,
            )
        except OSError as exc:
            raise InputError(f"cannot start the Rerun viewer ({cmd[0]}): {exc}") from None
        try:
            rc = proc.wait(timeout=STARTUP_GRACE_S)
        except subprocess.TimeoutExpired:
            print(f"railvib: opened {rrd} in the Rerun viewer (pid {proc.pid})")
            return 0
        log.seek(0)
        err = log.read().decode(errors="replace").strip().splitlines()
    if rc == 0:
        print(f"railvib: {rrd} was handed to the Rerun viewer")
        return 0
    last = err[-1] if err else "no message"
    print(f"railvib: error: the Rerun viewer exited with status {rc}: {last}", file=sys.stderr)
    return 1
