"""
The photos of a sky sequence estimated in parallel processes
============================================================

``kasumi estimate-sequence --workers N`` estimates N photos at a time, one per
process (:class:`concurrent.futures.ProcessPoolExecutor`). On Linux the workers
are forked by a fork server (a fresh single-threaded process that has imported
the estimator and loaded the colour tables, :func:`warm_up`), so each starts
warm without forking a process that may run threads (Python warns, rightly, that
such a fork can deadlock); elsewhere they are spawned. Every process, the
parent with ``--workers 1`` included, runs with one thread: OpenBLAS / MKL / OpenMP
and OpenCV are pinned to one thread (:func:`pin_threads`), and the estimator
runs its ensemble members one after another, so a photo's estimate is the same
bit for bit whichever process and how many workers computed it; the results
are put back in the photos' order.

Ctrl-C: the worker processes ignore SIGINT; the parent stops handing out
photos, ends the workers (their photos are not recorded: nothing of theirs is
written) and re-raises, so the CLI exits 130 with every photo finished so far
kept in ``--frame-dir``.

Public: :func:`pin_threads`, :func:`warm_up`, :func:`estimate_photos`, :func:`default_workers`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import datetime as _dt
    from collections.abc import Callable, Sequence
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing.context import BaseContext

    from ..estimation import EstimateOptions

    Job = tuple[int, str, _dt.datetime | None]  # (index, path, time) of a photo

__all__ = ["THREAD_VARIABLES", "default_workers", "estimate_photos", "pin_threads", "warm_up"]

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
"""Set to 1 before a worker starts (read by the BLAS libraries when numpy loads)."""

_BLAS_SETTERS = (
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "MKL_Set_Num_Threads",
)


def default_workers() -> int:
    """The CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _loaded_blas() -> list[str]:
    """Paths of the BLAS libraries loaded in this process (Linux: /proc/self/maps), else []."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            paths = {ln.split()[-1] for ln in f if ln.rstrip().endswith(".so") or ".so." in ln}
    except OSError:
        return []
    return sorted(p for p in paths if "blas" in os.path.basename(p).lower() or "mkl_rt" in p)


def pin_threads() -> None:
    """One thread for BLAS (already loaded or not), OpenMP and OpenCV in this process."""
    import ctypes

    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    for lib in _loaded_blas():
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for sym in _BLAS_SETTERS:
            fn = getattr(handle, sym, None)
            if fn is not None:
                fn(1)
                break
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - the core needs OpenCV to read photos
        pass


def warm_up() -> None:
    """Import the estimator and load the colour tables in this process (what a photo's first estimate does)."""
    import importlib

    from .. import colour_tables

    importlib.import_module("..estimation", __package__)
    colour_tables.tables()


def _context() -> BaseContext:
    import multiprocessing

    pin_threads()  # before the server starts: it and the workers inherit one-thread BLAS settings
    if sys.platform.startswith("linux"):
        ctx = multiprocessing.get_context("forkserver")
        root = __package__.rsplit(".", 1)[0]  # "core", or the extension's bl_ext.<repo>.kasumi.core
        ctx.set_forkserver_preload([f"{root}.estimation", f"{root}.colour_tables", f"{root}.sequence.estimate"])
        return ctx
    return multiprocessing.get_context("spawn")


def _start_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends the workers
    pin_threads()
    warm_up()


def _work(job: tuple[int, str, _dt.datetime | None, EstimateOptions]) -> tuple[int, dict[str, Any]]:
    from .estimate import estimate_photo

    i, path, when, options = job
    return i, estimate_photo(path, when, options)


def _end(pool: ProcessPoolExecutor) -> None:
    """Stop a pool at once: pending photos dropped, running workers terminated."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):  # already gone
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def estimate_photos(
    jobs: Sequence[Job],
    options: EstimateOptions,
    workers: int,
    *,
    done: Callable[[int, dict[str, Any]], object],
    cancel: Callable[[], bool] | None = None,
) -> None:
    """Estimate ``jobs`` (``(index, path, when)``) in ``workers`` processes; ``done(index, raw)`` as each ends.

    ``done`` runs in this process, in the order photos finish (the caller stores by index). An unreadable
    photo is a ``skipped`` record (:func:`.estimate.estimate_photo`); :class:`SequenceCancelled` is raised
    when ``cancel()`` turns true, and so is KeyboardInterrupt.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from .estimate import SequenceCancelled

    jobs = list(jobs)
    pool = ProcessPoolExecutor(
        max_workers=max(1, min(workers, len(jobs))),
        mp_context=_context(),
        initializer=_start_worker,
    )
    try:
        pending = {pool.submit(_work, (i, path, when, options)) for i, path, when in jobs}
        while pending:
            finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in finished:
                i, raw = fut.result()
                done(i, raw)
            if cancel is not None and pending and cancel():
                raise SequenceCancelled()
    except BaseException:
        _end(pool)
        raise
    pool.shutdown(wait=True)
