"""Ensemble members in a second process (core.estimation.members): the same answer bit for bit, a child that
fails or dies leaves its members to the parent, Ctrl-C leaves no child, and the rules that keep the members
here (a sequence, threads, one CPU, a busy machine, Blender). Checked in a fresh interpreter
(tests/members_check.py), pinned to one thread as the CLI is."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from core import threads

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or threads.available_cpus() < 2, reason="members fork on Linux, with 2 CPUs"
)


@pytest.fixture(scope="module")
def report() -> dict:
    p = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "members_check.py"), "preetham", "auto"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_members_run_in_a_child_and_give_the_serial_answer(report):
    """SKIPP'D needs all five members; forked, every field of the result but its timings is the serial one's
    (with auto, Hosek-Wilkie's fit reads the samples the child's members found)."""
    for model, est in report["estimate"].items():
        assert est["members"] == 5, model
        assert est["forks"] >= 1, model
        assert est["same"], model


def test_run_members_keeps_the_order_and_the_members_without_an_estimate(report):
    values = report["fake"]["values"]
    assert values == [[1, 1.0, False], [2, 4.0, False], None, [4, 16.0, True]]
    assert report["fake"]["samples_merged"] == [1, 2, 4]  # the child's member_samples reach the parent


def test_a_child_that_dies_or_fails_leaves_its_members_to_the_parent(report):
    assert report["fake"]["dies"] == [[1, 1.0, False], [2, 4.0, False], None, [4, 16.0, False]]
    assert report["fake"]["fails"] == [[1, 1.0, False], [2, 4.0, False], None, [4, 16.0, False]]


def test_a_process_that_ignores_sigchld_still_gets_the_childs_members(report):
    """With SIGCHLD ignored the kernel reaps the child before it can be waited for: its complete answer counts."""
    assert report["fake"]["sigchld_ignored"] == [[1, 1.0, False], [2, 4.0, False], None, [4, 16.0, True]]


def test_an_interrupt_ends_the_child(report):
    assert report["fake"]["interrupt"] == "raised, no child left"


def test_a_child_that_answered_is_reaped_later_not_waited_for(report):
    """The parent takes a child's whole answer without waiting for the child to end (3-5 ms of teardown); the
    child is reaped at the next estimate's start once it has ended, or on request: never more than two left."""
    assert report["fake"]["ending_after_a_run"] == 1
    assert report["fake"]["ending_after_the_next"] in (1, 2)
    assert report["fake"]["reaped"] == "no child left"


def test_members_stay_here_where_the_cores_are_not_free(report):
    assert report["rules"] == {
        "free": 2,
        "one_core": 1,
        "after_one_core": 2,
        "loaded": 1,
        "two_threads": 1,
        "one_cpu": 1,
        "in_blender": 1,
    }


def test_others_running_reads_the_machine(report):
    """The count of other runnable threads is a number (this interpreter's own is not in it)."""
    assert isinstance(report["others_running"], int) and 0 <= report["others_running"] < 1 << 20


def test_a_child_whose_parent_was_killed_ends(tmp_path):
    """SIGKILL of the estimating process (a farm's timeout) while its child waits to send: the child ends
    (it does not hold the pipe's reading end, so its write fails) instead of waiting forever."""
    import signal
    import time

    p = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "members_check.py"), "--orphan", str(tmp_path)], cwd=ROOT
    )
    try:
        deadline = time.monotonic() + 60
        while not ((tmp_path / "child").exists() and (tmp_path / "parent").exists()) and time.monotonic() < deadline:
            time.sleep(0.05)
        child = int((tmp_path / "child").read_text())
        time.sleep(0.2)  # the child is blocked in its write (1 MB into a pipe nobody reads yet)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)

    def running(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 10
    while running(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not running(child), "the child of a killed estimate is still running"
