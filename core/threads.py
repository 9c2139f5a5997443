"""
Threads and processes of a Kasumi process
=========================================

Kasumi's numerics are small vectorised arrays, never BLAS-bound: its parallelism is processes (the photos of
a sequence, :mod:`core.sequence.pool`; the ensemble members of one estimate, :mod:`core.estimation.members`),
each running one thread. A process may only be forked while it runs one OS thread (a fork copies the calling
thread alone: a lock another thread held stays held in the child), which :func:`threads_running` tells and
:func:`pin_threads` / :func:`pin_opencv` make so.

Public: :data:`THREAD_VARIABLES`, :func:`available_cpus`, :func:`threads_running`, :func:`pin_threads`,
:func:`pin_opencv`.
"""

from __future__ import annotations

import os

__all__ = ["THREAD_VARIABLES", "available_cpus", "pin_opencv", "pin_threads", "threads_running"]

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
"""The thread counts of BLAS and OpenMP, read when numpy loads: the CLI sets them to 1 unless the user did
(:mod:`core.cli.main`), a sequence worker sets them to 1 before it starts."""

_BLAS_SETTERS = (
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "MKL_Set_Num_Threads",
)


def available_cpus() -> int:
    """The CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def threads_running() -> int:
    """The OS threads of this process (Linux: ``/proc/self/task``, native threads counted); 0 when unknown."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 0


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
    pin_opencv()


def pin_opencv() -> None:
    """One thread for OpenCV in this process (its pool's threads end)."""
    try:
        import cv2
    except ImportError:  # pragma: no cover - the core needs OpenCV to read photos
        return
    cv2.setNumThreads(1)
