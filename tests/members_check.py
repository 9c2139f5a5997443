"""Run in a fresh interpreter by tests/test_estimate_members.py: what core.estimation.members does, as JSON on
stdout. A fresh process, pinned to one thread as the CLI is, so that it may fork (a pytest process runs
threads); no other process is taken to be running, so that a busy test machine does not turn the child off."""

from __future__ import annotations

import json
import os
import sys
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class FakeRun:
    """The fields of core.estimation.state.Run that members.run_members reads."""

    member: int = 0
    value: float = 0.0
    where: int = 0
    member_samples: dict = field(default_factory=dict, compare=False)


def square(run: FakeRun, k: int) -> FakeRun:
    from core.errors import KasumiEstimationError

    if k == 3:
        raise KasumiEstimationError("member 3 finds no estimate")
    run.member_samples[k] = {"k": k}
    return replace(run, member=k, value=float(k * k), where=os.getpid())


def dies_in_child(parent: int):
    def member(run: FakeRun, k: int) -> FakeRun:
        if os.getpid() != parent:
            os._exit(3)
        return square(run, k)

    return member


def fails_in_child(parent: int):
    def member(run: FakeRun, k: int) -> FakeRun:
        if os.getpid() != parent and k == 4:
            raise ValueError("a bug in the child")
        return square(run, k)

    return member


def interrupted(run: FakeRun, k: int) -> FakeRun:
    if k == 1:
        raise KeyboardInterrupt
    return square(run, k)


def listed(ms) -> list:
    """[member, value, computed in a child] of each member, None for one without an estimate."""
    me = os.getpid()
    return [None if m is None else [m.member, m.value, m.where != me] for m in ms]


def fake_checks(members) -> dict:
    me = os.getpid()
    run = FakeRun()
    ms = members.run_members(run, [1, 2, 3, 4], square)
    out = {
        "values": listed(ms),
        "samples_merged": sorted(run.member_samples),
        "dies": listed(members.run_members(FakeRun(), [1, 2, 3, 4], dies_in_child(me))),
        "fails": listed(members.run_members(FakeRun(), [1, 2, 3, 4], fails_in_child(me))),
    }
    members._reap(block=True)
    members.run_members(FakeRun(), [1, 2, 3, 4], square)
    out["ending_after_a_run"] = len(members._ending)  # its child's answer taken, the child not waited for
    members.run_members(FakeRun(), [1, 2, 3, 4], square)
    out["ending_after_the_next"] = len(members._ending)  # the first child reaped at the next start once it ended
    members._reap(block=True)
    try:
        out["reaped"] = f"child left: {os.waitpid(-1, os.WNOHANG)}"
    except ChildProcessError:
        out["reaped"] = "no child left"
    import signal

    old = signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # children reaped by the kernel: no status to wait for
    out["sigchld_ignored"] = listed(members.run_members(FakeRun(), [1, 2, 3, 4], square))
    signal.signal(signal.SIGCHLD, old)
    try:
        members.run_members(FakeRun(), [1, 2, 3, 4], interrupted)
        out["interrupt"] = "not raised"
    except KeyboardInterrupt:
        try:
            out["interrupt"] = f"child left: {os.waitpid(-1, os.WNOHANG)}"
        except ChildProcessError:
            out["interrupt"] = "raised, no child left"
    return out


def _until_one_thread(limit_s: float = 5.0) -> None:
    """Wait until the OS has ended a joined thread: join returns when its Python code is done, and its OS thread
    may still be counted for a moment (on a busy machine long enough for the next check to find two threads
    and keep the members here: a flaky test, seen once in four runs beside another pytest worker)."""
    import time

    from core.threads import threads_running

    end = time.monotonic() + limit_s
    while threads_running() != 1 and time.monotonic() < end:
        time.sleep(0.001)


def rules(members) -> dict:
    from core import threads

    out = {"free": members.member_processes()}
    with threads.one_core():
        out["one_core"] = members.member_processes()
    out["after_one_core"] = members.member_processes()
    idle = threads.others_running
    threads.others_running = lambda: 1
    out["loaded"] = members.member_processes()
    threads.others_running = idle
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    out["two_threads"] = members.member_processes()
    stop.set()
    t.join()
    _until_one_thread()
    cpus = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cpus)})
    out["one_cpu"] = members.member_processes()
    os.sched_setaffinity(0, cpus)
    sys.modules["bpy"] = type(sys)("bpy")
    out["in_blender"] = members.member_processes()
    del sys.modules["bpy"]
    return out


def estimates(members, sky_model: str) -> dict:
    from core.estimation import EstimateOptions, estimate_turbidity

    meta = json.loads((ROOT / "sample_scenes" / "sky_photos" / "metadata.json").read_text())["images"][0]
    path = ROOT / "sample_scenes" / "sky_photos" / meta["file"]
    opts = EstimateOptions(sun_pixel=tuple(meta["sun_pixel"]), sky_model=sky_model)
    forks = []
    fork = os.fork

    def counted():
        forks.append(1)
        return fork()

    os.fork = counted
    forked = estimate_turbidity(str(path), opts)
    os.fork = fork
    from core.threads import one_core

    with one_core():
        serial = estimate_turbidity(str(path), opts)

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if "seconds" not in k}
        return [strip(v) for v in d] if isinstance(d, list) else d

    return {"forks": len(forks), "same": strip(forked) == strip(serial), "members": len(serial["ensemble_turbidities"])}


def orphan(folder: str) -> None:
    """Members whose child sends more than a pipe holds while the parent computes for a minute: the test kills
    this process and looks for the child (its pid in ``folder``/child)."""
    from core import threads
    from core.estimation import members

    threads.others_running = lambda: 0
    me = os.getpid()

    def member(run: FakeRun, k: int) -> FakeRun:
        if os.getpid() == me:
            Path(folder, "parent").write_text("computing")
            import time

            time.sleep(60)
        Path(folder, "child").write_text(str(os.getpid()))
        run.member_samples[k] = b"x" * (1 << 20)  # more than a pipe's buffer
        return replace(run, member=k)

    members.run_members(FakeRun(), [1, 2], member)


def main() -> None:
    sys.path.insert(0, str(ROOT))
    if sys.argv[1:2] == ["--orphan"]:
        from core import threads

        threads.pin_threads()
        orphan(sys.argv[2])
        return
    from core import threads

    threads.pin_threads()
    import numpy  # noqa: F401  (loaded, as an estimate has it)

    from core.estimation import members

    out = {"others_running": threads.others_running()}
    threads.others_running = lambda: 0

    report = {**out, "rules": rules(members), "fake": fake_checks(members)}
    report["estimate"] = {m: estimates(members, m) for m in sys.argv[1:]}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
