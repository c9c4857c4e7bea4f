"""Threads of one :func:`physics.simulate_batch` call: its blocks side by side, BLAS on one thread.

A call cuts its traces into blocks (up to 1024 traces) that solve only their own rows, so the
blocks can run at once on threads: the compiled kernels (``nogil``) and the BLAS products release
the GIL, and a block's Python bookkeeping is about a tenth of its time. Inside the blocks BLAS
runs on one thread: their products are small (threaded BLAS was 3x slower on 2 busy cores), and a
matrix-vector product split over BLAS threads sums in another order, so one thread also keeps
every trace bit-identical whatever ``threads`` is.

The BLAS limit is process-wide, so calls made at once share it: the first call in sets it, the
last one out restores the caller's count, and ``threads=None`` reads that count, not the limit
another call holds. A limit set from a thread other than the main one did not reach OpenBLAS here
(0.3.31): a call from a user thread then runs the blocks' products on BLAS's threads, as before
this module, and differs from the main thread's solve by rounding (about 1e-10 N of F_x); limit
BLAS from the main thread (``threadpool_limits(1)``) where that matters.
"""

from __future__ import annotations

import threading
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from contextlib import contextmanager

import numpy as np
from threadpoolctl import ThreadpoolController

__all__ = ["blas_on_one_thread", "block_threads", "solve_side_by_side"]

_THREADPOOLS = ThreadpoolController()  # inspected once: per-call inspection costs about 2 ms

_LOCK = threading.Lock()
_HELD = {"calls": 0, "limiter": None, "caller_threads": 1}


def _blas_threads() -> int:
    return min([lib["num_threads"] for lib in _THREADPOOLS.info() if lib["user_api"] == "blas"] or [1])


@contextmanager
def blas_on_one_thread():
    """BLAS limited to one thread while any call's blocks run; the caller's count restored after the last."""
    with _LOCK:
        if _HELD["calls"] == 0:
            _HELD["caller_threads"] = _blas_threads()
            _HELD["limiter"] = _THREADPOOLS.limit(limits=1, user_api="blas")
        _HELD["calls"] += 1
    try:
        yield
    finally:
        with _LOCK:
            _HELD["calls"] -= 1
            if _HELD["calls"] == 0:
                _HELD["limiter"].restore_original_limits()
                _HELD["limiter"] = None


def block_threads(threads) -> int:
    """``threads`` of :func:`physics.simulate_batch` checked (ValueError), or for None as many as the
    caller lets BLAS use (1 under ``threadpool_limits(1)`` or OMP_NUM_THREADS=1, as in the dataset
    workers)."""
    if threads is None:
        with _LOCK:
            return _HELD["caller_threads"] if _HELD["calls"] else _blas_threads()
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1 or None (as many as BLAS may use), got {threads!r}")
    return int(threads)


def solve_side_by_side(solve, jobs, threads: int) -> None:
    """``solve(job)`` for every job, on up to ``threads`` threads; raises the first failing job's
    error in job order, as one thread would, and drops the jobs after it that have not started.
    During interpreter shutdown (an ``atexit`` hook), when no thread can start, the jobs run here."""
    if threads <= 1 or len(jobs) <= 1:
        for job in jobs:
            solve(job)
        return
    pool = ThreadPoolExecutor(min(threads, len(jobs)), thread_name_prefix="physics-block")
    try:
        try:
            futures = [pool.submit(solve, job) for job in jobs]
        except RuntimeError:  # "cannot schedule new futures after interpreter shutdown"
            pool.shutdown(wait=True, cancel_futures=True)
            for job in jobs:
                solve(job)
            return
        wait(futures, return_when=FIRST_EXCEPTION)
        failed = [i for i, f in enumerate(futures) if f.done() and not f.cancelled() and f.exception() is not None]
        for f in futures[failed[0] + 1:] if failed else ():
            f.cancel()
        for f in futures:  # in job order: an earlier job that fails later still comes first
            f.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
