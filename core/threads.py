"""
Threads and processes of a Kasumi process
=========================================

Kasumi's numerics are small vectorised arrays, never BLAS-bound: its parallelism is processes (the photos of
a sequence, :mod:`core.sequence.pool`; the ensemble members of one estimate, :mod:`core.estimation.members`),
each running one thread, and OpenCV's whole-image work split in two halves on a short-lived second thread
(:func:`in_halves`: OpenCV releases the GIL). A process may only be forked while it runs one OS thread (a fork
copies the calling thread alone: a lock another thread held stays held in the child), which
:func:`threads_running` tells and :func:`pin_threads` / :func:`pin_opencv` make so; :func:`in_halves` has joined
its thread before it returns.

A second core is used only where one is free (:func:`spare_core`): two CPUs in this process's affinity, no other
thread runnable on the machine at that moment (:func:`others_running`), and not within :func:`one_core` (a
sequence's photos already use the cores).

Public: :data:`THREAD_VARIABLES`, :func:`available_cpus`, :func:`threads_running`, :func:`others_running`,
:func:`spare_core`, :func:`one_core`, :func:`in_halves`, :func:`pin_threads`, :func:`pin_opencv`.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator

__all__ = [
    "THREAD_VARIABLES",
    "available_cpus",
    "in_halves",
    "one_core",
    "others_running",
    "pin_opencv",
    "pin_threads",
    "spare_core",
    "threads_running",
]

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


def others_running() -> int:
    """The threads of other processes running or ready to run now (Linux: ``/proc/loadavg``, whose fourth
    field counts this one's too; a load average would count this process's own child and lag by a minute);
    a large number where unknown."""
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return int(f.read().split()[3].split("/")[0]) - 1
    except (OSError, IndexError, ValueError):
        return 1 << 30


_one_core_depth = 0


@contextlib.contextmanager
def one_core() -> Iterator[None]:
    """Within it, this process uses one core: every estimate runs its ensemble members here, one after
    another, and :func:`in_halves` its halves in this thread (a sequence's photos use the cores)."""
    global _one_core_depth
    _one_core_depth += 1
    try:
        yield
    finally:
        _one_core_depth -= 1


def spare_core() -> bool:
    """Whether this process may use a second core now (the module docstring): outside :func:`one_core`, two
    CPUs in its affinity and one of them idle."""
    if _one_core_depth:
        return False
    cpus = available_cpus()
    return cpus >= 2 and others_running() < cpus - 1


def in_halves(job: Callable[[int, int], None], n: int, step: int = 1) -> None:
    """``job(a, b)`` over ``[0, n)``: the second half (from a multiple of ``step``) on a second thread where
    :func:`spare_core` allows and both halves hold rows, else ``job(0, n)`` here. The thread has ended when this
    returns; an error either half raised is raised here (this thread's first).

    For work that releases the GIL (OpenCV's filters, its lookups and resizes) and writes disjoint outputs:
    halves computed apart are the whole, bit for bit, where each output row depends on its own input rows."""
    mid = (n // 2) // step * step
    if mid <= 0 or mid >= n or not spare_core():
        job(0, n)
        return
    failed: list[BaseException] = []

    def second() -> None:
        try:
            job(mid, n)
        except BaseException as exc:  # raised in the caller's thread, after the join
            failed.append(exc)

    t = threading.Thread(target=second, name="kasumi-half", daemon=True)
    t.start()
    try:
        job(0, mid)
    finally:
        t.join()
    if failed:
        raise failed[0]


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
