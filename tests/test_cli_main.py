"""The `kasumi` dispatcher: entry points, exit codes, one-line errors."""

import json
import subprocess
import sys

import pytest

from core.cli import main as cli


def run(*args):
    return subprocess.run([sys.executable, "-m", "core", *args], capture_output=True, text=True, timeout=120)


def test_python_m_core_version():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("kasumi ")


def test_unknown_command_is_exit_2_with_one_line():
    r = run("no-such-command")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "error" in r.stderr
    assert "Traceback" not in r.stderr


def test_dumps_replaces_non_finite_numbers():
    import numpy as np

    text = cli.dumps({"a": float("nan"), "b": [np.float32(1.5), float("inf")], "c": np.arange(2)})
    assert json.loads(text) == {"a": None, "b": [1.5, None], "c": [0, 1]}


@pytest.mark.parametrize("sub", ["estimate", "attenuation", "composite", "bench"])
def test_subcommands_have_help(sub):
    r = run(sub, "--help")
    if r.returncode == 2 and "invalid choice" in r.stderr:
        pytest.fail(f"sub-command {sub!r} is not registered")
    assert r.returncode == 0, r.stderr
