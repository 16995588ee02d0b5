"""One ``process`` call at a time per output folder: the lock ``DIR/.railvib.lock``.

The lock is an exclusive ``flock`` on ``DIR/.railvib.lock``, which holds the
holder's pid, host and start time (UTC) while it is held and is emptied on
release. The kernel drops the ``flock`` of a process that dies, so a killed
call never blocks the next one; the next call finds the dead holder's record,
takes the lock over and says so. A second call on a held folder says on stderr
who holds it and waits, up to ``timeout_s`` (``--lock-timeout``; 0 refuses at
once), then refuses with exit 2 naming the folder and the holder.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from pipeline.errors import InputError

LOCK_NAME = ".railvib.lock"
#: default ``--lock-timeout``, s
DEFAULT_TIMEOUT_S = 3600.0
POLL_S = 0.2


def _holder(fd: int) -> dict:
    """The record in the lock file (empty when none or unreadable)."""
    try:
        data = os.pread(fd, 4096, 0)
        rec = json.loads(data) if data.strip() else {}
    except (OSError, ValueError):
        return {}
    return rec if isinstance(rec, dict) else {}


def _describe(rec: dict) -> str:
    from pipeline.commands.runfolder import pid_alive

    text = (
        f"railvib pid {rec.get('pid', '?')} on {rec.get('host', '?')} "
        f"since {rec.get('started_utc', '?')}"
    )
    pid = rec.get("pid")
    if rec.get("host") == socket.gethostname() and isinstance(pid, int) and not pid_alive(pid):
        text += " (it was killed; its worker processes still run)"
    return text


def _try_flock(fd: int) -> bool:
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise
    return True


def _wait(fd: int, out: Path, timeout_s: float) -> None:
    """Take the flock on ``fd``, saying once who holds it; refuse after ``timeout_s``."""
    if _try_flock(fd):
        return
    rec = _holder(fd)
    if timeout_s <= 0:
        raise InputError(f"{out}: in use by {_describe(rec)} (--lock-timeout 0: not waiting)")
    print(
        f"railvib: {out} is in use by {_describe(rec)}; waiting up to {timeout_s:g} s "
        "(--lock-timeout)",
        file=sys.stderr,
        flush=True,
    )
    end = time.monotonic() + timeout_s
    while not _try_flock(fd):
        if time.monotonic() > end:
            raise InputError(
                f"{out}: still in use by {_describe(_holder(fd))} after {timeout_s:g} s "
                "(--lock-timeout)"
            )
        time.sleep(POLL_S)


@contextmanager
def out_lock(out: Path, timeout_s: float = DEFAULT_TIMEOUT_S) -> Iterator[dict]:
    """Hold ``out``'s lock for the block; yields this call's record.

    Raises
    ------
    InputError
        The folder is still held by another call after ``timeout_s`` seconds.
    OSError
        The lock file cannot be made (naming ``out``, not the hidden file).
    """
    try:
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(out)) from None
    try:
        _wait(fd, out, timeout_s)
        prev = _holder(fd)
        if prev.get("pid") not in (None, os.getpid()):
            print(
                f"railvib: {out}: took over the lock of {_describe(prev)}, which no longer runs",
                file=sys.stderr,
                flush=True,
            )
        rec = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(rec).encode(), 0)
        except OSError as exc:  # a full disk: name the folder, not the hidden lock file
            raise OSError(exc.errno, exc.strerror, str(out)) from None
        try:
            yield rec
        finally:
            os.ftruncate(fd, 0)  # released cleanly: the next holder has nothing to take over
    finally:
        os.close(fd)  # drops the flock
