"""``python -m core ARGS`` in the test's own process: :func:`run_core`."""

from __future__ import annotations

import subprocess

__all__ = ["run_core"]


def run_core(args: list) -> subprocess.CompletedProcess:
    """``python -m core ARGS`` run in this process (:func:`core.cli.main.main`, which in-process callers may use):
    the reference a Blender check is compared with, without a second interpreter importing numpy, OpenCV and the
    core again (about 1 s a call). Returns what :func:`subprocess.run` would, stdout and stderr as text."""
    import contextlib
    import io

    from core.cli.main import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return subprocess.CompletedProcess(["python", "-m", "core", *argv], rc, out.getvalue(), err.getvalue())
