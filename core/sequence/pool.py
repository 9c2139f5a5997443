"""
The photos of a sky sequence estimated in parallel processes
============================================================

``kasumi estimate-sequence --workers N`` estimates N photos at a time: the
command's own process and N - 1 worker processes (:class:`Workers`). The CLI
starts the workers first thing (:func:`start_workers`), so they import the
estimator while the command itself imports it and reads and checks its
inputs; the photos are then handed out one at a time from a shared counter,
to whichever process is free, the command's own included. A worker that
starts late simply takes fewer photos, and no process waits for another to
start: the fixed cost of ``--workers 2`` over ``--workers 1`` is a fork and a
pipe, not a second start-up on the critical path.

How a worker starts (:func:`_context`): on Linux, when this process runs one
thread (always so in the CLI: BLAS and OpenCV are pinned to one thread, and
nothing else starts one), it is forked from it; when threads run here (an
embedding program), from a fork server that has preloaded the estimator
(Python warns, rightly, that forking a process that runs threads can
deadlock); elsewhere it is spawned.

Every process, the command's with ``--workers 1`` included, runs with one
thread: OpenBLAS / MKL / OpenMP and OpenCV are pinned to one thread
(:func:`pin_threads`), and the estimator runs its ensemble members one after
another in it (:func:`.estimate.estimate_photo`), so a photo's
estimate is the same bit for bit whichever process computed it; the caller
stores each by its index, so the order is kept. A photo whose worker died
before it answered is estimated by this process.

Ctrl-C: the workers ignore SIGINT (it is blocked from before the fork until
they ignore it, so none prints a traceback); this process takes the answers
that have arrived, ends the workers (their unfinished photos are not
recorded: nothing of theirs is written) and re-raises, so the CLI exits 130
with every photo finished so far kept in ``--frame-dir``.

Public: :class:`Workers`, :func:`start_workers`, :func:`estimate_photos`,
:func:`pin_threads`, :func:`warm_up`, :func:`default_workers`, :func:`threads_running`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from ..threads import THREAD_VARIABLES, pin_threads, threads_running
from ..threads import available_cpus as default_workers
from .estimate import SequenceCancelled, estimate_photo

__all__ = [
    "THREAD_VARIABLES",
    "Workers",
    "default_workers",
    "estimate_photos",
    "pin_threads",
    "start_workers",
    "threads_running",
    "warm_up",
]

Job = tuple[int, str, Any]
"""``(index, path, when)``: a photo of the sequence, its index in the plan and its time (or None)."""
Done = Callable[[int, dict[str, Any]], None]
Cancel = Callable[[], bool] | None


def warm_up() -> None:
    """Import the estimator and load the colour tables in this process (what a photo's first estimate does)."""
    import importlib

    from .. import colour_tables

    importlib.import_module("..estimation", __package__)
    colour_tables.tables()


def _context() -> Any:
    """The multiprocessing context workers start from (see the module docstring)."""
    import multiprocessing

    for name in THREAD_VARIABLES:  # before any worker starts: a fresh interpreter reads them when numpy loads
        os.environ[name] = "1"
    if sys.platform.startswith("linux") and threads_running() == 1:
        return multiprocessing.get_context("fork")
    if sys.platform.startswith("linux"):
        ctx = multiprocessing.get_context("forkserver")
        root = __package__.rsplit(".", 1)[0]  # "core", or the extension's bl_ext.<repo>.kasumi.core
        ctx.set_forkserver_preload([f"{root}.estimation", f"{root}.colour_tables", f"{root}.sequence.estimate"])
        return ctx
    return multiprocessing.get_context("spawn")


def _claim(counter: Any, n: int, timeout: float | None = None) -> int | None:
    """The next photo (an index into the jobs) from the shared counter; None when all are taken (or, with a
    ``timeout``, when the counter's lock could not be had: a worker died holding it)."""
    lock = counter.get_lock()
    if not lock.acquire(timeout=timeout):
        return None
    try:
        k = int(counter.value)
        if k >= n:
            return None
        counter.value = k + 1
        return k
    finally:
        lock.release()


def _serve(conn: Any, counter: Any) -> None:
    """A worker: warm up while the parent plans, then estimate photos from the counter until none is left."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends the workers
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    parent = os.getppid()  # (the fork server's when it forked this one; it ends when the command does)
    try:
        pin_threads()
        warm_up()
        while not conn.poll(0.5):
            if os.getppid() != parent:  # the command has gone (killed) before it sent the photos
                return
        jobs, options = conn.recv()
        while os.getppid() == parent and (k := _claim(counter, len(jobs))) is not None:
            _, path, when = jobs[k]
            conn.send((k, estimate_photo(path, when, options)))
    except Exception:  # the parent has gone, or estimates this photo itself and reports its error
        return


class Workers:
    """``n - 1`` worker processes started now; the process that starts them is the ``n``-th.

    :meth:`estimate` hands the photos out (once); :meth:`close` (or leaving the ``with`` block) ends the
    workers. ``Workers(1)`` starts none: :meth:`estimate` runs every photo in this process.
    """

    def __init__(self, n: int) -> None:
        self.n = max(1, int(n))
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        self._counter: Any = None
        self._used = False
        self.start_method: str | None = None
        """How the workers started: ``fork``, ``forkserver`` or ``spawn`` (None: no worker)."""
        if self.n > 1:
            ctx = _context()
            self.start_method = ctx.get_start_method()
            self._start(ctx)

    def _start(self, ctx: Any) -> None:
        block = hasattr(signal, "pthread_sigmask")
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if block else None
        try:
            self._counter = ctx.Value("l", 0)
            for _ in range(self.n - 1):
                mine, theirs = ctx.Pipe(duplex=True)
                p = ctx.Process(target=_serve, args=(theirs, self._counter), daemon=True, name="kasumi-sequence")
                p.start()
                theirs.close()
                self._procs.append(p)
                self._conns.append(mine)
        except OSError:  # no process could be started (a limit): the workers that did start, or this one alone
            pass
        except BaseException:
            self.close()
            raise
        finally:
            if old is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a Ctrl-C that came meanwhile is raised here

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the workers at once (a photo one is estimating is dropped; nothing of theirs is written)."""
        for c in self._conns:
            with contextlib.suppress(OSError):
                c.close()
        for p in self._procs:
            with contextlib.suppress(Exception):  # already gone
                p.kill()  # (SIGKILL: a stopped worker too; a worker holds nothing that needs cleaning up)
        for p in self._procs:
            p.join(timeout=5)
        self._procs, self._conns = [], []

    def estimate(
        self, jobs: Iterable[Job], options: Any, *, done: Done, cancel: Callable[[], bool] | None = None
    ) -> None:
        """Estimate ``jobs`` here and in the workers; ``done(index, raw)`` in this process as each ends.

        :class:`.estimate.SequenceCancelled` is raised when ``cancel()`` turns true (checked before each photo
        this process takes and while it waits), and so is KeyboardInterrupt; the answers that have arrived are
        passed to ``done`` first. The workers are ended when this returns or raises.
        """
        if self._used:
            raise RuntimeError("Workers.estimate runs once; start new workers for another sequence")
        self._used = True
        jobs = list(jobs)
        got: set[int] = set()
        try:
            live = self._send(jobs, options)
            self._run_here(jobs, options, got, live, done, cancel)
        except (KeyboardInterrupt, SequenceCancelled):
            with contextlib.suppress(Exception):  # (a message cut by Ctrl-C is not an error of its own)
                _drain(jobs, list(self._conns), got, done, timeout=0)  # finished photos are kept
            raise
        finally:
            self.close()
        _estimate_left(jobs, options, got, done, cancel)  # a worker died before it answered

    def _send(self, jobs: list[Job], options: Any) -> list[Any]:
        live = []
        for c in self._conns:
            with contextlib.suppress(OSError):  # a worker that has died already
                c.send((jobs, options))
                live.append(c)
        return live

    def _run_here(
        self, jobs: list[Job], options: Any, got: set[int], live: list[Any], done: Done, cancel: Cancel
    ) -> None:
        """Take photos from the counter until none is left, then wait for the workers' answers."""
        while True:
            _drain(jobs, live, got, done, timeout=0)
            if cancel is not None and cancel():
                raise SequenceCancelled()
            k = _claim(self._counter, len(jobs), timeout=30.0) if self._counter is not None else _next(got, jobs)
            if k is None:
                break
            i, path, when = jobs[k]
            done(i, estimate_photo(path, when, options))
            got.add(k)
        while live and len(got) < len(jobs):
            _drain(jobs, live, got, done, timeout=0.2)
            if cancel is not None and len(got) < len(jobs) and cancel():
                raise SequenceCancelled()


def _next(got: set[int], jobs: Sequence[Job]) -> int | None:
    """Without workers: the first photo not done yet."""
    return next((k for k in range(len(jobs)) if k not in got), None)


def _drain(jobs: Sequence[Job], live: list[Any], got: set[int], done: Done, *, timeout: float) -> None:
    """Pass the answers that have arrived (waiting up to ``timeout`` for one) to ``done``; a worker that has
    ended is dropped from ``live``."""
    from multiprocessing.connection import wait

    ready: list[Any] = wait(list(live), timeout=timeout) if live else []
    for c in ready:
        try:
            while True:
                k, raw = c.recv()
                if k not in got:
                    done(jobs[k][0], raw)
                    got.add(k)
                if not c.poll():
                    break
        except (EOFError, OSError):
            with contextlib.suppress(ValueError):
                live.remove(c)


def _estimate_left(jobs: Sequence[Job], options: Any, got: set[int], done: Done, cancel: Cancel) -> None:
    """The photos no process answered for (their worker died), estimated in this process."""
    for k, (i, path, when) in enumerate(jobs):
        if k in got:
            continue
        if cancel is not None and cancel():
            raise SequenceCancelled()
        done(i, estimate_photo(path, when, options))
        got.add(k)


def start_workers(n: int) -> Workers:
    """``Workers(n)``: start the ``n - 1`` workers now (the CLI calls this first, before it reads its inputs)."""
    return Workers(n)


def estimate_photos(
    jobs: Iterable[Job],
    options: Any,
    workers: int | Workers,
    *,
    done: Done,
    cancel: Callable[[], bool] | None = None,
) -> None:
    """Estimate ``jobs`` (``(index, path, when)``) in ``workers`` processes, this one included (an int), or
    with workers already started (:class:`Workers`); ``done(index, raw)`` in this process as each ends.

    ``done`` runs in the order photos finish (the caller stores by index). An unreadable photo is a
    ``skipped`` record (:func:`.estimate.estimate_photo`); :class:`SequenceCancelled` is raised when
    ``cancel()`` turns true, and so is KeyboardInterrupt.
    """
    pin_threads()  # this process estimates photos too
    if isinstance(workers, Workers):
        workers.estimate(jobs, options, done=done, cancel=cancel)
        return
    with Workers(workers) as pool:
        pool.estimate(jobs, options, done=done, cancel=cancel)
