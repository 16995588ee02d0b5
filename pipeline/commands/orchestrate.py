"""Running many runs: in this process, a local process pool, or a Dask cluster.

``run_jobs`` calls ``func(*job)`` for every job and returns the outcomes in
job order. ``func`` must not raise for bad input (``process_run`` returns a
``failed`` outcome instead), so one bad run never stops the campaign. A worker
process that dies (killed, out of memory) costs only the runs it held: they
are retried in a fresh pool, up to :data:`POOL_ATTEMPTS` pools in all, and
reported as ``crashed`` if they die every time. A pool worker dies with the
call that started it (:func:`die_with_parent`): a killed call leaves no worker
behind, still writing into the output folder and holding its lock.
With ``scheduler="tcp://HOST:PORT"`` the jobs go to an existing Dask
distributed cluster, and a run whose worker is lost is retried by Dask.
"""

from __future__ import annotations

import gc
import importlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from pipeline.errors import InputError

DASK_RETRIES = 2


POOL_ATTEMPTS = 3
#: Linux ``prctl`` option: the signal a process gets when the thread that forked it ends
PR_SET_PDEATHSIG = 1
#: how often a worker without the parent-death signal checks that its parent lives, s
PARENT_POLL_S = 0.5


def start_worker(parent: int, collect: bool = True) -> None:
    """Pool worker initializer: :func:`die_with_parent`, :func:`steady_malloc` and the gc on.

    The parent forks its workers with the cyclic garbage collector paused
    (:func:`run_jobs`); ``collect`` says whether it was on before, as the
    worker's is then.
    """
    die_with_parent(parent)
    steady_malloc()
    if collect:
        gc.enable()


#: glibc ``mallopt`` parameters
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: glibc's ceiling on its own dynamic mmap threshold (64-bit), bytes; the trim threshold
#: it sets beside it is twice that
MMAP_THRESHOLD_B = 32 * 2**20
#: environment variables through which a user sets glibc malloc's thresholds himself
MALLOC_VARS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")


def steady_malloc() -> bool:
    """glibc malloc's thresholds set at once where its first large ``free`` would take them.

    glibc serves a block over its mmap threshold (128 KiB at start) with a
    fresh mapping and returns it at ``free``; each free of such a block raises
    the threshold to the block's size (up to :data:`MMAP_THRESHOLD_B`) and
    the trim threshold to twice that. Until then every large numpy array is
    paid again in page faults: a process's first run of a campaign (6 min,
    7 channels) took 88-98 thousand minor faults against 26-29 thousand for
    its later runs, ~0.2 s of system time, and a pool pays that first run
    once a worker. Set from the start (32 MiB and 64 MiB), the first run
    reuses its freed arrays as the later ones do (47 thousand faults). A pool
    worker sets it as it starts (:func:`start_worker`); a single process keeps
    glibc's own start, whose 1-h run peaks ~20 MB (5 %) lower. Left alone
    when the environment sets malloc's thresholds (:data:`MALLOC_VARS`) or
    the C library is not glibc. Returns whether both were set.
    """
    if not sys.platform.startswith("linux") or any(v in os.environ for v in MALLOC_VARS):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 - glibc's own: musl has no such symbol
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mmap_ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_B) == 1
    return mmap_ok and mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD_B) == 1


def die_with_parent(parent: int) -> None:
    """Pool worker initializer: the worker ends (SIGKILL) when its parent ``parent`` does.

    On Linux the kernel sends it (``prctl(PR_SET_PDEATHSIG, SIGKILL)``; the pool
    forks its workers from the thread that submits, which outlives the pool);
    elsewhere a daemon thread checks every :data:`PARENT_POLL_S` that the parent
    is still this process's parent. A parent that died before either was set up
    is caught by the check right after.
    """
    if not _parent_death_signal():
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died while this worker started
        os._exit(1)


def _parent_death_signal() -> bool:
    """Ask the Linux kernel for SIGKILL when the parent ends; whether it was set."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _raise_crash(job: tuple, why: str) -> object:
    raise RuntimeError(f"job {job!r}: {why}")


def run_jobs(
    func: Callable,
    jobs: Sequence[tuple],
    workers: int = 1,
    scheduler: str | None = None,
    on_done: Callable | None = None,
    crashed: Callable[[tuple, str], object] = _raise_crash,
    preload: Sequence[str] = (),
    overlap: Sequence[str] = (),
    cost: Sequence[float] | None = None,
) -> list:
    """Run ``func(*job)`` for each job; outcomes in job order.

    Parameters
    ----------
    func : callable
        A module-level function (it is pickled to the workers).
    jobs : sequence of tuple
        Positional arguments of each call.
    workers : int
        Local worker processes; 1 runs in this process.
    scheduler : str or None
        ``tcp://HOST:PORT`` of a Dask distributed scheduler.
    on_done : callable, optional
        Called with each outcome as it arrives.
    crashed : callable
        ``crashed(job, why)`` gives the outcome of a job whose worker died on
        every attempt (the default raises).
    preload : sequence of str
        Modules imported here before a local pool starts, so forked workers
        share them instead of each paying the import (about a second).
    overlap : sequence of str
        Modules the caller needs after the jobs (its own later work), imported
        here while a local pool's workers run instead of after them, so the
        import is not added to the pool's time: as soon as a core is free
        (:func:`_core_free_after`), at the end if none comes free.
    cost : sequence of float, optional
        Each job's expected cost (any unit, e.g. its input's bytes): a local
        pool hands the workers the costliest jobs first (:func:`longest_first`),
        so that a long job does not start last and run alone at the end.

    Both ``preload`` and ``overlap`` are imported with the cyclic garbage
    collector paused (:func:`gc_paused`); a local pool's stays paused until
    its workers are forked with every object in gc's permanent generation,
    so neither the parent before the fork nor a worker after it traverses
    what the imports made.
    """
    note = on_done or (lambda o: None)
    if scheduler:
        return _run_dask(func, jobs, scheduler, note, crashed)
    if workers <= 1 or len(jobs) <= 1:
        out = []
        for job in jobs:
            out.append(func(*job))
            note(out[-1])
        return out
    order = longest_first(cost) if cost is not None else range(len(jobs))
    with gc_paused() as collect:  # until the fork (_run_pool): the preload is never traversed
        _import_all(preload)
        return _run_pool(func, jobs, workers, note, crashed, overlap, order, collect)


def _run_pool(
    func: Callable,
    jobs: Sequence[tuple],
    workers: int,
    note: Callable,
    crashed: Callable,
    overlap: Sequence[str] = (),
    order: Sequence[int] | None = None,
    collect: bool = True,
) -> list:
    # a dying worker breaks the whole pool: every job still pending is lost with it
    # and re-submitted to a fresh pool, up to POOL_ATTEMPTS pools
    # (multiprocessing is imported here: a single run is processed without it)
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    results: dict[int, object] = {}
    pending = list(range(len(jobs)) if order is None else order)  # in the order handed out
    for _attempt in range(POOL_ATTEMPTS):
        lost: list[int] = []
        with ProcessPoolExecutor(
            max_workers=min(workers, len(pending)),
            initializer=start_worker,
            initargs=(os.getpid(), collect),
        ) as pool:
            # the workers fork at the first submit: with the parent's objects in gc's permanent
            # generation, a worker's collections neither walk them nor write to (copy) their pages
            gc.disable()  # (a retry's pool: paused again until its fork)
            gc.freeze()
            try:
                futs = {pool.submit(func, *jobs[i]): i for i in pending}
            finally:
                gc.unfreeze()  # this process (a notebook's, maybe) collects as before
                if collect:
                    gc.enable()
            # the workers are forked: they do not wait for the overlap imports
            free_after = _core_free_after(len(futs), min(workers, len(futs)))
            if free_after == 0:
                _import_all(overlap)
            for done, fut in enumerate(as_completed(futs), 1):
                i = futs[fut]
                try:
                    results[i] = fut.result()
                    note(results[i])
                except BrokenProcessPool:
                    lost.append(i)
                if done == free_after:
                    _import_all(overlap)
        gone = set(lost)
        pending = [i for i in pending if i in gone]  # the same order in the next pool
        if not pending:
            break
    _import_all(overlap)  # when no core came free or the pool broke first (else a no-op: imported)
    for i in pending:
        results[i] = crashed(jobs[i], "worker process died (killed or out of memory)")
        note(results[i])
    return [results[i] for i in range(len(jobs))]


def _core_free_after(jobs: int, workers: int) -> int:
    """After how many of ``jobs`` completions a core is free for the caller's own work.

    0 (at once) when the machine has more cores than ``workers``; else the
    completion that leaves a worker without a job, ``jobs - workers + 1``.
    Before it, the caller's ``overlap`` imports take CPU from a worker that
    runs: with every worker busy on 2 cores, they lengthen the pool by half
    their time.
    """
    if (os.cpu_count() or 1) > workers:
        return 0
    return jobs - workers + 1


def longest_first(cost: Sequence[float]) -> list[int]:
    """Job indices by decreasing ``cost``, equal costs in job order (LPT scheduling).

    A pool's workers take jobs in the order they are submitted. In job order a
    campaign whose longest run comes last has that run start when the others
    are done and end alone, a core idle beside it; longest first, the short
    runs fill in beside the long ones (Graham's LPT rule: within 4/3 of the
    best makespan).
    """
    return sorted(range(len(cost)), key=lambda i: (-cost[i], i))


@contextmanager
def gc_paused() -> Iterator[bool]:
    """The cyclic garbage collector off within the block, then as it was; yields whether it was on.

    Importing a large package makes objects by the hundred thousand, and
    each 700 of them set off a collection of the youngest generation that
    finds almost nothing to free: the imports before a campaign's runs ran
    about 320 collections, 9-10 % of their CPU (``gc.callbacks``). Paused,
    they are traversed once by the first collection after the block (none
    when a pool's fork freezes them first, :func:`run_jobs`).
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield was
    finally:
        if was:
            gc.enable()


def _import_all(modules: Sequence[str]) -> None:
    with gc_paused():
        for module in modules:
            importlib.import_module(module)


def _run_dask(
    func: Callable, jobs: Sequence[tuple], scheduler: str, note: Callable, crashed: Callable
) -> list:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise InputError(
            "--scheduler needs dask.distributed: pip install 'railvib[distributed]'"
        ) from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    try:
        futs = [client.submit(func, *job, retries=DASK_RETRIES, pure=False) for job in jobs]
        index = {f.key: i for i, f in enumerate(futs)}
        results: dict[int, object] = {}
        for fut in dask_completed(futs):
            i = index[fut.key]
            try:
                results[i] = fut.result()
            except Exception as exc:  # the worker was lost more often than the retries allow
                results[i] = crashed(jobs[i], f"Dask task failed: {exc}")
            note(results[i])
        return [results[i] for i in range(len(jobs))]
    finally:
        client.close()
