"""tests/conftest.py's skip policy, run on a throw-away suite: under CI (``CI=true``) or
``KASUMI_REQUIRE_ALL_BLENDERS=1`` a skip fails unless tests/allowed_skips.txt lists it with a reason;
elsewhere a skip stays a skip."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

pytestmark = pytest.mark.single_line  # the policy is conftest.py's, the same on both Python lines

SUITE = """
import pytest


def test_runs():
    pass


def test_skips_in_the_test():
    pytest.skip("the reason")


@pytest.fixture
def absent():
    pytest.skip("a fixture's reason")


def test_skips_in_a_fixture(absent):
    pass


@pytest.mark.skipif(True, reason="a mark's reason")
def test_skipped_by_a_mark():
    pass


@pytest.mark.xfail(reason="expected", strict=True)
def test_expected_failure():
    assert False
"""


def _suite(tmp_path: Path, allowed: str) -> Path:
    d = tmp_path / "suite"
    d.mkdir()
    shutil.copy(HERE / "conftest.py", d / "conftest.py")
    (d / "allowed_skips.txt").write_text(allowed)
    (d / "test_cases.py").write_text(SUITE)
    return d


def _pytest(d: Path, **env) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k not in ("CI", "KASUMI_REQUIRE_ALL_BLENDERS")}
    e.update(env)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", "-p", "no:xdist", str(d)],
        cwd=d,
        env=e,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_skips_stay_skips_outside_ci(tmp_path):
    proc = _pytest(_suite(tmp_path, ""))
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "1 passed, 3 skipped, 1 xfailed" in proc.stdout, proc.stdout[-3000:]


@pytest.mark.parametrize("env", [{"CI": "true"}, {"KASUMI_REQUIRE_ALL_BLENDERS": "1"}], ids=["CI", "REQUIRE_ALL"])
def test_every_unlisted_skip_fails_under_ci(tmp_path, env):
    proc = _pytest(_suite(tmp_path, ""), **env)
    out = proc.stdout
    assert proc.returncode == 1, out[-3000:]
    for name in ("test_skips_in_the_test", "test_skips_in_a_fixture", "test_skipped_by_a_mark"):
        assert f"test_cases.py::{name}" in out and "listed with a reason in tests/allowed_skips.txt" in out, out
    assert "1 passed" in out and "1 xfailed" in out and "skipped" not in out.splitlines()[-1], out[-3000:]


def test_a_listed_skip_with_its_reason_stays_a_skip(tmp_path):
    allowed = (
        "# comment\n"
        "test_cases.py::test_skipped_by_a_mark  # not on this platform\n"
        "test_cases.py::test_skips_in_*  # a pattern: two tests\n"
    )
    proc = _pytest(_suite(tmp_path, allowed), CI="true")
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "1 passed, 3 skipped, 1 xfailed" in proc.stdout, proc.stdout[-3000:]


def test_a_listed_parametrized_id_matches_literally(tmp_path):
    """A listed id with brackets (a parametrized test) matches itself, not fnmatch's character class."""
    d = _suite(tmp_path, "test_cases.py::test_param[bpy45]  # Blender 4.5 has no such choice\n")
    (d / "test_cases.py").write_text(
        "import pytest\n\n\n@pytest.mark.parametrize('v', ['bpy45', 'bpy53'])\ndef test_param(v):\n"
        "    if v == 'bpy45':\n        pytest.skip('not on 4.5')\n"
    )
    proc = _pytest(d, CI="true")
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "1 passed, 1 skipped" in proc.stdout, proc.stdout[-3000:]


@pytest.mark.parametrize("ci", [False, True], ids=["local", "CI"])
def test_a_module_level_skip_fails_under_ci(tmp_path, ci):
    d = _suite(tmp_path, "")
    (d / "test_cases.py").unlink()
    (d / "test_module.py").write_text(
        'import pytest\n\npytest.importorskip("no_such_module_kasumi")\n\n\ndef test_x():\n    pass\n'
    )
    proc = _pytest(d, **({"CI": "true"} if ci else {}))
    if ci:
        assert proc.returncode != 0 and "no_such_module_kasumi" in proc.stdout, proc.stdout[-3000:]
        assert "listed with a reason in tests/allowed_skips.txt" in proc.stdout, proc.stdout[-3000:]
    else:
        # 5: pytest's "no tests ran", the module's one test skipped at collection
        assert proc.returncode == 5 and "1 skipped" in proc.stdout, proc.stdout[-3000:]


def test_a_listed_skip_without_a_reason_is_a_usage_error(tmp_path):
    proc = _pytest(_suite(tmp_path, "test_cases.py::test_skipped_by_a_mark\n"), CI="true")
    assert proc.returncode != 0
    assert "allowed_skips.txt:1: give the reason after '#'" in proc.stdout + proc.stderr
