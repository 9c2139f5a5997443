"""The Blender tests' harness (bpy_harness.py): checks share a bpy server, FRESH ones and ``env`` get a process of
their own, and a check that fails or leaves something registered ends its server."""

from __future__ import annotations

import os

import pytest

from . import bpy_harness
from .bpy_harness import INTERPRETERS, ROOT, run_check


@pytest.fixture
def python():
    """bpy 4.5 (what the harness does is the same for every interpreter), its servers ended first: a server
    near its SERVER_CHECKS would be replaced between two checks of one test."""
    import sys

    bpy_harness._close_servers()
    return sys.executable


def test_checks_share_a_server_that_resets_between_them(python, tmp_path):
    first = run_check(python, "harness_pid", {"chdir": str(tmp_path)})
    second = run_check(python, "harness_pid")
    assert first["pid"] == second["pid"], "the second check ran in the same bpy process"
    assert second["cwd"] == first["cwd"], "the working folder the first check changed is put back"
    assert not second["registered"], "factory settings between checks: Kasumi is not registered"
    alone = run_check(python, "harness_pid", env={"KASUMI_HARNESS_PROBE": "1"})
    assert alone["pid"] != first["pid"], "a check with its own environment gets a process of its own"


@pytest.mark.parametrize("interpreter", [p for p in INTERPRETERS if p.id in ("bpy45", "bpy53")])
def test_a_servers_checks_use_the_installed_zip(interpreter):
    """The checks run the extension as an artist installs it (the checkout's zip for that Blender line, in a user
    folder of the server's own), not the checkout's files: a file the zip lacks fails them."""
    r = run_check(interpreter, "harness_pid", {"load": True})
    assert r["module"] == "bl_ext.user_default.kasumi", r
    assert r["file"].startswith(os.path.realpath(r["user"]) + os.sep), r
    assert not r["file"].startswith(str(ROOT) + os.sep), "the checkout's own files, not the installed zip's"


def test_a_failed_check_fails_its_test_and_ends_its_server(python):
    before = run_check(python, "harness_pid")["pid"]
    with pytest.raises(pytest.fail.Exception, match="harness_fail: failed on purpose"):
        run_check(python, "harness_fail")
    assert run_check(python, "harness_pid")["pid"] != before, "the next check gets a fresh server"


def test_a_check_that_leaves_a_scene_property_registered_fails(python):
    with pytest.raises(pytest.fail.Exception, match="kasumi_leak_probe"):
        run_check(python, "harness_leak")
    assert not run_check(python, "harness_pid")["registered"]
