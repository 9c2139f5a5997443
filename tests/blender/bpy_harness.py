"""Harness of the Blender tests: interpreters with bpy, a runner with a timeout.

Every bpy process runs as a subprocess (``tests/blender/bpy_checks.py``) under
a timeout: a pip-bpy process once hung at exit. The tests run on Blender 4.5
(this interpreter, .venv) and on 5.0 (``$KASUMI_BPY50_PYTHON``, skipped when
unset), optionally on 4.2 LTS (``$KASUMI_BPY42_PYTHON``); the clean-room test
needs ``$KASUMI_CLEAN_PYTHON``.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
CHECKS = HERE / "bpy_checks.py"

BPY_TIMEOUT_S = 180
"""Per bpy subprocess; a healthy check takes 2-20 s on the 2-core machine."""


@functools.lru_cache(maxsize=None)
def _has_bpy(python: str) -> bool:
    try:
        return subprocess.run([python, "-c", "import importlib.util as u, sys; sys.exit(u.find_spec('bpy') is None)"],
                              timeout=60, capture_output=True).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _interpreters():
    out = [pytest.param(sys.executable, id="bpy45")]
    p50 = os.environ.get("KASUMI_BPY50_PYTHON")
    out.append(pytest.param(p50, id="bpy50", marks=pytest.mark.skipif(
        not p50, reason="set KASUMI_BPY50_PYTHON to the .venv-bpy50 interpreter (./dev.sh test does)")))
    p42 = os.environ.get("KASUMI_BPY42_PYTHON")  # optional: a venv with bpy 4.2 LTS and the core's deps
    out.append(pytest.param(p42, id="bpy42", marks=pytest.mark.skipif(
        not p42, reason="set KASUMI_BPY42_PYTHON to run the Blender tests on 4.2 LTS as well")))
    return out


INTERPRETERS = _interpreters()


def run_check(python: str, check: str, args: dict | None = None, *, env: dict | None = None,
              timeout: float = BPY_TIMEOUT_S) -> dict:
    """Run one check of bpy_checks.py and return its RESULT dict."""
    if not _has_bpy(python):
        pytest.skip(f"{python} has no bpy module")
    e = dict(os.environ)
    e.setdefault("PYTHONPATH", "")
    e.update(env or {})
    try:
        proc = subprocess.run([python, str(CHECKS), check, json.dumps(args or {})], cwd=str(ROOT), env=e,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"bpy check {check} timed out after {timeout} s; output tail: {str(exc.stdout)[-2000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        pytest.fail(f"bpy check {check} failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}\n{proc.stdout[-1500:]}")
    return json.loads(lines[-1][len("RESULT "):])
