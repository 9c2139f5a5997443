"""Harness of the Blender tests: interpreters with bpy, a runner with a timeout.

Every bpy process runs as a subprocess (``tests/blender/bpy_checks.py``) under
a timeout: a pip-bpy process once hung at exit. The tests run on every supported
Blender (:data:`BLENDERS`): 4.5 (this interpreter, .venv), 4.2, 5.0 and 5.3
(``$KASUMI_BPY42_PYTHON``, ``$KASUMI_BPY50_PYTHON``, ``$KASUMI_BPY53_PYTHON``;
skipped when unset, a failure under ``KASUMI_REQUIRE_ALL_BLENDERS=1``); the
clean-room tests need ``$KASUMI_CLEAN311_PYTHON`` and ``$KASUMI_CLEAN313_PYTHON``.
"""

from __future__ import annotations

import atexit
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


FRESH = frozenset(
    {"register", "schema_properties", "save_scene", "save_world_scene", "own_file_plain", "cancel",
     "estimate_installed", "install_refused"}
)  # fmt: skip
"""Checks that always get a bpy process of their own: what they test is the process's start (what registration
imports, the RNA as first built), a Blender where Kasumi was never enabled, a worker thread, or a clean room's
installed zip. Every other check runs in a :class:`BpyServer`, unless ``KASUMI_BPY_FRESH=1`` (one process per
check, as before: to tell a check's own failure from one left behind by the check before it)."""

ALWAYS_FRESH = os.environ.get("KASUMI_BPY_FRESH") == "1"

SERVER_CHECKS = 40
"""Checks one server runs before it is replaced (bounds what a long-lived bpy process accumulates)."""


@functools.cache
def _line(python: str) -> str:
    """The extension zip's line for an interpreter: blender5 for Python 3.13 (Blender 5.1+), else blender4."""
    out = subprocess.run([python, "-c", "import sys; print(sys.version_info[1])"], capture_output=True, text=True)
    return "blender5" if out.stdout.strip() == "13" else "blender4"


_SCRATCH: list[str] = []


def _scratch(prefix: str) -> str:
    import tempfile

    d = tempfile.mkdtemp(prefix=prefix)
    _SCRATCH.append(d)
    return d


@functools.cache
def built_zip(line: str) -> str:
    """The extension zip of the checkout for ``line`` (tools/build_extension.py, once per pytest process)."""
    out = _scratch("kasumi_test_zip_")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_extension.py"), "--platform", "linux-x64", "--line", line,
         "--output-dir", out, "--json"],
        capture_output=True, text=True, timeout=600, cwd=str(ROOT),
    )  # fmt: skip
    if proc.returncode != 0:
        pytest.fail(f"build_extension.py --line {line} failed:\n{proc.stderr[-3000:]}")
    return json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])["zip"]


@functools.cache
def _user_resources(python: str) -> str:
    """The Blender user folder of an interpreter's servers: the zip is installed there by the first check."""
    return _scratch("kasumi_user_")


class BpyServer:
    """One bpy process that runs checks one after another (``bpy_checks.py --serve``).

    A bpy process takes 1-3 s to start and import Kasumi's dependencies before a check does anything; the
    Blender suite runs about 300 checks. A server's checks use Kasumi as an artist has it: the checkout's
    extension zip for the interpreter's line, installed into a user folder of the server's own
    (``BLENDER_USER_RESOURCES``; check_io.load_kasumi).

    Each check's stdout and stderr go to files of their own; between checks
    the server reads factory settings, so every check starts from the empty scene it would get in a fresh
    process, with Kasumi registered again by the check itself. A failed check, a timeout or a dead process
    retires the server; the next check starts another.
    """

    def __init__(self, python: str) -> None:
        import tempfile

        self.dir = tempfile.mkdtemp(prefix="kasumi_bpy_server_")
        self.log = os.path.join(self.dir, "server.log")
        self.count = 0
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [python, str(CHECKS), "--serve"],
                cwd=str(ROOT),
                env={
                    **os.environ,
                    "PYTHONPATH": os.environ.get("PYTHONPATH", ""),
                    "BLENDER_USER_RESOURCES": _user_resources(python),
                    "KASUMI_TEST_ZIP": built_zip(_line(python)),
                },
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log,
            )

    def run(self, check: str, args: dict, timeout: float) -> tuple[int | None, str, str]:
        """``(rc, stdout, stderr)`` of one check; rc None: the process died or timed out (then it is killed)."""
        import select

        n = self.count = self.count + 1
        out, err = os.path.join(self.dir, f"{n}.out"), os.path.join(self.dir, f"{n}.err")
        req = json.dumps({"check": check, "args": args, "out": out, "err": err}) + "\n"
        rc = None
        try:
            assert self.proc.stdin is not None and self.proc.stdout is not None
            self.proc.stdin.write(req.encode())
            self.proc.stdin.flush()
            ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
            line = self.proc.stdout.readline() if ready else b""
            if line:
                rc = int(json.loads(line)["rc"])
        except (OSError, ValueError):
            rc = None
        texts = []
        for path in (out, err):
            try:
                with open(path, encoding="utf-8", errors="replace") as f:
                    texts.append(f.read())
                os.unlink(path)
            except OSError:
                texts.append("")
        if rc is None:
            with open(self.log, encoding="utf-8", errors="replace") as f:
                texts[1] += "\n[bpy server log]\n" + f.read()[-3000:]
        return rc, texts[0], texts[1]

    def close(self) -> None:
        import shutil

        try:
            if self.proc.stdin:
                self.proc.stdin.close()
            self.proc.wait(timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()
        shutil.rmtree(self.dir, ignore_errors=True)


_SERVERS: dict[str, BpyServer] = {}


def _close_servers() -> None:
    while _SERVERS:
        _SERVERS.popitem()[1].close()


@atexit.register
def _at_exit() -> None:
    import shutil

    _close_servers()
    while _SCRATCH:
        shutil.rmtree(_SCRATCH.pop(), ignore_errors=True)


def _in_server(python: str, check: str, args: dict, timeout: float) -> tuple[int | None, str, str]:
    server = _SERVERS.get(python)
    if server is None or server.proc.poll() is not None:
        server = _SERVERS[python] = BpyServer(python)
    rc, out, err = server.run(check, args, timeout)
    if rc != 0 or server.count >= SERVER_CHECKS:
        if rc is None:
            server.proc.kill()
        _SERVERS.pop(python).close()
    return rc, out, err


def _fresh(python: str, check: str, args: dict, env: dict | None, timeout: float) -> tuple[int | None, str, str]:
    e = dict(os.environ)
    e.setdefault("PYTHONPATH", "")
    e.update(env or {})
    try:
        proc = subprocess.run(
            [python, str(CHECKS), check, json.dumps(args)],
            cwd=str(ROOT),
            env=e,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as exc:
        return None, str(exc.stdout or ""), str(exc.stderr or "")
    return proc.returncode, proc.stdout, proc.stderr


def run_check(
    python: str, check: str, args: dict | None = None, *, env: dict | None = None, timeout: float = BPY_TIMEOUT_S
) -> dict:
    """Run one check of bpy_checks.py and return its RESULT dict.

    In a :class:`BpyServer` of that interpreter, unless the check is in :data:`FRESH`, ``env`` sets variables
    for it (only a process of its own can have them from its start) or ``KASUMI_BPY_FRESH=1``.
    """
    if not _has_bpy(python):
        if REQUIRE_ALL:
            pytest.fail(f"{python} has no bpy module (KASUMI_REQUIRE_ALL_BLENDERS=1)")
        pytest.skip(f"{python} has no bpy module")
    if env or check in FRESH or ALWAYS_FRESH:
        rc, out, err = _fresh(python, check, args or {}, env, timeout)
    else:
        rc, out, err = _in_server(python, check, args or {}, timeout)
    if rc is None:
        pytest.fail(f"bpy check {check} timed out after {timeout} s or its process died; output tail: {out[-2000:]}"
                    f"\n{err[-3000:]}")  # fmt: skip
    lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    if rc != 0 or not lines:
        pytest.fail(f"bpy check {check} failed (exit {rc}):\n{err[-4000:]}\n{out[-1500:]}")
    return json.loads(lines[-1][len("RESULT ") :])
