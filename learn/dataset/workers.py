"""The local worker processes of a generation run: they die with their parent, and a worker that
dies is reported by name (signal, shards, directory) instead of as ``BrokenProcessPool``.

Each worker asks the kernel for ``SIGKILL`` when its parent dies (``PR_SET_PDEATHSIG``; where
that is not available, a watchdog thread polls the parent), exits at once if the parent is
already gone when it starts, and checks again right before it commits a shard
(:func:`check_parent`), so no shard is committed after the parent is gone. The parent keeps
the workers' pids, so that the temporary files of a worker that was killed are removed.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from ..config import UserError

__all__ = ["ParentGoneError", "WorkerDiedError", "check_parent", "run_pool"]

_PR_SET_PDEATHSIG = 1
_PARENT_PID: int | None = None  # set in a worker process only
_HINTS = {signal.SIGBUS: " (a memory-mapped file lost its backing store: disk full, or a file truncated "
                         "under it)",
          signal.SIGKILL: " (killed: out of memory, or by a user)",
          signal.SIGSEGV: " (crashed)"}


class ParentGoneError(RuntimeError):
    """Raised in a worker whose parent process has died: the shard is discarded."""


class WorkerDiedError(UserError):
    """A worker process died abruptly (the message names the signal, the shards and the directory)."""


def _parent_death_signal(sig: int) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return False


def _watchdog(parent: int) -> None:  # pragma: no cover - only where prctl is missing
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(3)


def _init_worker(parent: int) -> None:
    """Pool initializer: die with the parent (module doc)."""
    global _PARENT_PID
    _PARENT_PID = parent
    if not _parent_death_signal(signal.SIGKILL):  # pragma: no cover - not Linux
        threading.Thread(target=_watchdog, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(3)


def check_parent() -> None:
    """In a worker, raise :class:`ParentGoneError` if the parent that started it is gone."""
    if _PARENT_PID is not None and os.getppid() != _PARENT_PID:
        raise ParentGoneError(f"parent process {_PARENT_PID} is gone; not committing")


def _describe(procs, unfinished: list[int], out_dir: Path, manager: threading.Thread | None) -> str:
    # The pool's manager thread reaps the workers after it fails the futures: a join of ours at the
    # same time may lose the waitpid race and read no exit status, so wait for that thread first.
    if manager is not None:
        manager.join(timeout=30)
    for p in procs:
        p.join(timeout=2)
    codes = [(p.pid, p.exitcode) for p in procs if p.exitcode not in (None, 0)]
    causes = [(pid, c) for pid, c in codes if c != -signal.SIGTERM] or codes  # SIGTERM: the pool's own
    parts, hint = [], ""
    for pid, code in causes:
        if code is not None and code < 0:
            sig = signal.Signals(-code)
            parts.append(f"pid {pid} killed by {sig.name}")
            hint = hint or _HINTS.get(sig, "")
        else:
            parts.append(f"pid {pid} exited with status {code}")
    who = ", ".join(parts) or "a worker process ended abruptly"
    return (f"generation worker died ({who}){hint} while making shard(s) {unfinished} in {out_dir}; "
            "its temporary files were removed and complete shards are kept: re-run to resume")


def run_pool(fn, job, pending: list[int], workers: int, on_result, pids: set[int], args=None) -> None:
    """Run ``fn(job, i, *args(i))`` for every ``i`` of ``pending`` on ``workers`` spawned processes.

    ``on_result`` gets each result; the workers' pids are added to ``pids``. ``args`` (optional)
    makes a shard's further arguments here, in this process, once the workers are starting (their
    imports run meanwhile) and right before the shard is queued; at most two shards per worker
    are queued at a time. The first error of a shard is raised after the shards in flight have
    ended (pending ones are not started); a worker that dies abruptly raises
    :class:`WorkerDiedError`.
    """
    ctx = multiprocessing.get_context("spawn")
    n = min(workers, len(pending))
    queue = iter(pending)
    futures: dict = {}
    with ProcessPoolExecutor(n, mp_context=ctx, initializer=_init_worker,
                             initargs=(os.getpid(),)) as pool:

        def submit() -> set:
            i = next(queue, None)
            if i is None:
                return set()
            f = pool.submit(fn, job, i, *(args(i) if args is not None else ()))
            futures[f] = i
            return {f}

        for _ in range(n):  # each submit starts one worker (none is idle yet)
            pool.submit(os.getpid)
        procs = list((pool._processes or {}).values())
        pids.update(p.pid for p in procs)
        try:
            remaining = set().union(*(submit() for _ in range(2 * n)))
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for f in done:
                    if f.exception() is not None:
                        raise f.exception()
                    on_result(f.result())
                    remaining |= submit()
        except BrokenProcessPool:
            unfinished = sorted(i for f, i in futures.items() if not f.done() or f.exception() is not None)
            manager = getattr(pool, "_executor_manager_thread", None)
            raise WorkerDiedError(_describe(procs, unfinished, job.out_dir, manager)) from None
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
