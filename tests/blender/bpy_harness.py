"""Harness of the Blender tests: interpreters with bpy, a runner with a timeout.

Every bpy process runs as a subprocess (``tests/blender/bpy_checks.py``) under
a timeout: a pip-bpy process once hung at exit. The tests run on every supported
Blender (:data:`BLENDERS`): 4.5 (this interpreter, .venv), 4.2, 5.0 and 5.3
(``$KASUMI_BPY42_PYTHON``, ``$KASUMI_BPY50_PYTHON``, ``$KASUMI_BPY53_PYTHON``;
skipped when unset, a failure under ``KASUMI_REQUIRE_ALL_BLENDERS=1``); the
clean-room tests need ``$KASUMI_CLEAN311_PYTHON`` and ``$KASUMI_CLEAN313_PYTHON``.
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


@functools.cache
def _has_bpy(python: str) -> bool:
    try:
        return (
            subprocess.run(
                [python, "-c", "import importlib.util as u, sys; sys.exit(u.find_spec('bpy') is None)"],
                timeout=60,
                capture_output=True,
            ).returncode
            == 0
        )
    except (OSError, subprocess.TimeoutExpired):
        return False


BLENDERS = (
    # id, environment variable naming the interpreter (None: this one), what it is
    ("bpy45", None, "Blender 4.5 LTS (Python 3.11, numpy 1.26): this interpreter, .venv"),
    ("bpy42", "KASUMI_BPY42_PYTHON", "Blender 4.2 LTS (Python 3.11): .venv-bpy42"),
    ("bpy50", "KASUMI_BPY50_PYTHON", "Blender 5.0 (Python 3.11): .venv-bpy50"),
    ("bpy53", "KASUMI_BPY53_PYTHON", "Blender 5.3 (Python 3.13, numpy 2; 5.1 and 5.2 share it): .venv-bpy53"),
)
"""The supported Blender versions the Blender-side suite runs on."""

REQUIRE_ALL = os.environ.get("KASUMI_REQUIRE_ALL_BLENDERS") == "1"
"""Set by ./dev.sh test (so CI): a missing interpreter fails instead of skipping."""


def interpreter(env: str | None, what: str):
    """``pytest.param`` marks for one interpreter: skip (or, under REQUIRE_ALL, fail) when it is absent."""
    if env is None:
        return sys.executable, ()
    path = os.environ.get(env)
    if path:
        return path, ()
    reason = f"set {env} to the interpreter of {what} (./dev.sh test does)"
    if REQUIRE_ALL:
        raise pytest.UsageError(f"KASUMI_REQUIRE_ALL_BLENDERS=1: {reason}")
    return None, (pytest.mark.skip(reason=reason),)


def _interpreters():
    out = []
    for ident, env, what in BLENDERS:
        path, marks = interpreter(env, what)
        out.append(pytest.param(path, id=ident, marks=marks))
    return out


INTERPRETERS = _interpreters()

LINES = [p for p in INTERPRETERS if p.id in ("bpy45", "bpy53")]
"""One Blender per Python line, 4.5 LTS (3.11, numpy 1.26) and 5.3 (3.13, numpy 2), for the tests of Kasumi's own
logic that runs through Blender: the batch's exit codes, signals and view-layer choice, the saved file per airlight
source. 4.2 and 5.0 run the same batch, core and file code on the same Python as their line; what differs between
versions (the node group, the compositor wiring, the sky texture, panels, registration, the saved file's drivers and
packed maps) is tested on all of :data:`INTERPRETERS` (docs/testing.md, "Which Blender runs what")."""


def run_check(
    python: str, check: str, args: dict | None = None, *, env: dict | None = None, timeout: float = BPY_TIMEOUT_S
) -> dict:
    """Run one check of bpy_checks.py and return its RESULT dict."""
    if not _has_bpy(python):
        if REQUIRE_ALL:
            pytest.fail(f"{python} has no bpy module (KASUMI_REQUIRE_ALL_BLENDERS=1)")
        pytest.skip(f"{python} has no bpy module")
    e = dict(os.environ)
    e.setdefault("PYTHONPATH", "")
    e.update(env or {})
    try:
        proc = subprocess.run(
            [python, str(CHECKS), check, json.dumps(args or {})],
            cwd=str(ROOT),
            env=e,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"bpy check {check} timed out after {timeout} s; output tail: {str(exc.stdout)[-2000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        pytest.fail(f"bpy check {check} failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}\n{proc.stdout[-1500:]}")
    return json.loads(lines[-1][len("RESULT ") :])
