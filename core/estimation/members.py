"""
Ensemble members in a second process
====================================

The perturbed members of stage 6 (:mod:`.ensemble`) are independent of one another. Where a sky needs them
(member 0 found a rival basin of T) and the machine has a free core, :func:`run_members` runs the first half
of them here while a forked child runs the second half and sends back what each of its members found. The
answer is the same bit for bit: the same code on the same data, one thread in each process. A child that
cannot start, fails or dies leaves its members to this process, which then computes them itself (and reports
an error one of them raises as it would have without the child).

When (:func:`member_processes`): on Linux, in a process that runs one OS thread (a fork copies the calling
thread alone; the CLI pins OpenCV to one thread for it, :func:`core.threads.pin_opencv`), not inside Blender,
where a second core is free (:func:`core.threads.spare_core`: two CPUs this process may run on, ``taskset -c 0``
or a farm's CPU affinity keeping an estimate on one, one of them idle at that moment, and not within
:func:`core.threads.one_core`, which a sequence's photos run in: :mod:`core.sequence.pool`).

Public: :func:`run_members`, :func:`member_processes`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import fields, replace
from typing import TYPE_CHECKING, Any, NoReturn

from .. import threads
from ..errors import KasumiEstimationError

if TYPE_CHECKING:
    from .state import Run

__all__ = ["member_processes", "run_members"]

Member = Callable[["Run", int], "Run"]
"""An ensemble member: ``member(run, k)`` -> the state member ``k`` reached (raises KasumiEstimationError where
its sample set gives no estimate)."""

Found = tuple[dict[str, Any], Any] | None
"""What a child sends for a member: (the fields of its state that differ from the parent's, its entry of
``Run.member_samples``), or None for a member that gave no estimate."""


def member_processes() -> int:
    """2 where the members may run in a forked child as well as here (see the module docstring), else 1."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork") or "bpy" in sys.modules:
        return 1
    return 2 if threads.threads_running() == 1 and threads.spare_core() else 1


def run_members(run: Run, ks: Sequence[int], member: Member) -> list[Run | None]:
    """``member(run, k)`` for every ``k`` of ``ks``, None where it gave no estimate; the second half of ``ks``
    in a forked child where :func:`member_processes` allows it."""
    ks = list(ks)
    half = (len(ks) + 1) // 2
    _reap()  # an earlier estimate's child, ended since
    mine, theirs = (ks[:half], ks[half:]) if len(ks) > 1 and member_processes() > 1 else (ks, [])
    child = _fork(run, theirs, member) if theirs else None
    try:
        out = {k: _member_or_none(run, k, member) for k in mine}
        found = _collect(child) if child is not None else {}
    except BaseException:
        _reap(block=True)  # interrupted: no child is left behind
        raise
    finally:
        if child is not None:
            _end(child)
    for k in theirs:
        out[k] = _rebuilt(run, k, found[k]) if k in found else _member_or_none(run, k, member)
    return [out[k] for k in ks]


def _member_or_none(run: Run, k: int, member: Member) -> Run | None:
    with contextlib.suppress(KasumiEstimationError):  # a perturbed member may find no estimate
        return member(run, k)
    return None


def _found(run: Run, k: int, member: Member) -> Found:
    """What the child sends for member ``k`` (an error other than no estimate is raised)."""
    m = _member_or_none(run, k, member)
    if m is None:
        return None
    changed = {f.name: getattr(m, f.name) for f in fields(m) if f.name != "member_samples"}
    changed = {name: v for name, v in changed.items() if v is not getattr(run, name)}
    return changed, run.member_samples.get(k)


def _rebuilt(run: Run, k: int, found: Found) -> Run | None:
    """Member ``k``'s state in this process from what the child sent."""
    if found is None:
        return None
    changed, samples = found
    if samples is not None:
        run.member_samples.setdefault(k, samples)  # shared by the estimate's states, as stage_samples fills it
    return replace(run, **changed)


def _fork(run: Run, ks: list[int], member: Member) -> tuple[int, int] | None:
    """(pid, read end of its pipe) of a child computing members ``ks``; None where none could start."""
    r, w = os.pipe()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})  # until the child ignores Ctrl-C
    try:
        pid = os.fork()
    except OSError:  # a process limit: this process computes them
        pid = -1
    if pid == 0:
        os.close(r)  # the parent's end: with it open here, a write to a parent that died would wait forever
        _child(run, ks, member, w)
    signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a Ctrl-C that came meanwhile is raised here
    os.close(w)
    if pid < 0:
        os.close(r)
        return None
    return pid, r


def _child(run: Run, ks: list[int], member: Member, w: int) -> NoReturn:
    """The forked child: compute members ``ks`` (up to the first that fails), send them and end; prints
    nothing, runs no exit handler of the parent."""
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's, which ends this child
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        quiet = os.open(os.devnull, os.O_WRONLY)
        os.dup2(quiet, 1)
        os.dup2(quiet, 2)
        found: dict[int, Found] = {}
        for k in ks:
            try:
                found[k] = _found(run, k, member)
            except Exception:  # the parent computes this member itself, and reports its error
                break
        data = pickle.dumps(found, protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(w, "wb") as f:
            f.write(data)
        code = 0
    finally:
        os._exit(code)


_ending: list[int] = []
"""Children that sent their whole answer and are ending by themselves: reaped once ended (:func:`_reap`), not
waited for. Waiting for one took 3-5 ms of every estimate that forked (the kernel tearing down its copy of this
process, measured on SKIPP'D), after its answer was already here."""


def _collect(child: tuple[int, int]) -> dict[int, Found]:
    """What the child sent: its whole answer (the pickle it writes once all its members are done, then ends), or
    {} from a child that failed or died (a truncated pickle, or none)."""
    pid, r = child
    with os.fdopen(os.dup(r), "rb") as f:
        data = f.read()  # to the end of the pipe: the child closes it as it ends
    try:
        found = pickle.loads(data)  # a child that died mid-write left a truncated pickle: an error here
    except Exception:
        found = None
    if not isinstance(found, dict):
        with contextlib.suppress(ChildProcessError):  # reaped already where SIGCHLD is ignored
            os.waitpid(pid, 0)
        return {}
    _ending.append(pid)
    return found


def _end(child: tuple[int, int]) -> None:
    """Close the child's pipe and, where it has not sent its answer (this process was interrupted), end it."""
    pid, r = child
    os.close(r)
    if pid in _ending:
        return
    with contextlib.suppress(ChildProcessError, ProcessLookupError):
        if os.waitpid(pid, os.WNOHANG) == (0, 0):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)


def _reap(block: bool = False) -> None:
    """Reap the children of :data:`_ending` that have ended (all of them, waiting, with ``block``)."""
    for pid in list(_ending):
        try:
            done, _ = os.waitpid(pid, 0 if block else os.WNOHANG)
        except ChildProcessError:  # reaped already (SIGCHLD ignored)
            done = pid
        if done:
            _ending.remove(pid)
