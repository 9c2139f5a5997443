"""The `kasumi` dispatcher: entry points, exit codes, one-line errors."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core import threads
from core.cli import main as cli

ROOT = Path(__file__).resolve().parents[1]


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


@pytest.mark.parametrize("sub", ["estimate", "estimate-sequence", "attenuation", "composite", "calibrate-response"])
def test_subcommands_have_help(sub):
    r = run(sub, "--help")
    if r.returncode == 2 and "invalid choice" in r.stderr:
        pytest.fail(f"sub-command {sub!r} is not registered")
    assert r.returncode == 0, r.stderr


def test_unexpected_exception_is_one_line_exit_1(monkeypatch, capsys):
    from core.cli import attenuation

    def boom(args):
        raise ValueError("something the code did not foresee\nsecond line")

    monkeypatch.setattr(attenuation, "run", boom)
    monkeypatch.delenv("KASUMI_DEBUG", raising=False)
    rc = cli.main(["attenuation", "--turbidity", "2", "--distance", "10"])
    out, err = capsys.readouterr()
    assert rc == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and "internal error: ValueError" in err
    monkeypatch.setenv("KASUMI_DEBUG", "1")
    with pytest.raises(ValueError):
        cli.main(["attenuation", "--turbidity", "2", "--distance", "10"])


def test_cli_pins_blas_threads_unless_the_user_set_them():
    """A CLI process runs numpy's BLAS on one thread by default; a user's own setting wins."""
    code = "import os, core.cli.main, core.threads as t; print(','.join(os.environ[n] for n in t.THREAD_VARIABLES[:3]))"
    env = {k: v for k, v in os.environ.items() if k not in threads.THREAD_VARIABLES}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.stdout.strip() == "1,1,1", p.stderr
    env["OPENBLAS_NUM_THREADS"] = "2"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.stdout.strip() == "1,2,1", p.stderr


HEAVY = ("colour", "scipy", "matplotlib", "OpenEXR", "yaml", "openjd", "rawpy")
"""Libraries no sub-command's parser needs, nor an estimate of a JPEG."""

OTHER_COMMANDS = ("core.cli.sequence", "core.cli.farm", "core.cli.composite", "core.cli.attenuation")
OTHER_COMMANDS += ("core.cli.calibrate", "core.farm", "core.sequence", "core.compositing", "core.scattering")
"""What ``kasumi estimate`` does not run: the other sub-commands' modules and the packages behind them."""

LOADED = "import sys; print(sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r} or m.startswith({other!r})))"


def _loaded_after(code: str) -> list[str]:
    """The modules of HEAVY and OTHER_COMMANDS loaded in a fresh interpreter after ``code``."""
    env = {k: v for k, v in os.environ.items() if k != "KASUMI_COLOUR_TABLES"}
    env["PYTHONPATH"] = str(ROOT)
    probe = LOADED.format(heavy=set(HEAVY), other=OTHER_COMMANDS)
    p = subprocess.run(
        [sys.executable, "-c", f"{code}\n{probe}"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1].replace("'", '"'))


def test_building_every_parser_imports_no_heavy_library():
    """``kasumi --help`` (every sub-command's parser built) imports none of the optional libraries."""
    loaded = _loaded_after("from core.cli import main; main.build_parser()")
    assert [m for m in loaded if m.split(".")[0] in HEAVY] == []


def test_a_cold_estimate_imports_only_what_it_runs():
    """``kasumi estimate photo.jpg``: no optional library, no other sub-command's module or package."""
    photo = ROOT / "sample_scenes" / "sky_photos" / "stanford_skippd_20170520080000.jpg"
    argv = ["estimate", str(photo), "--sun-pixel", "354", "681", "--json"]
    code = (
        "import contextlib, io, json; from core.cli.main import main\n"
        f"with contextlib.redirect_stdout(io.StringIO()) as out:\n    rc = main({argv!r})\n"
        "assert rc == 0 and json.loads(out.getvalue())['turbidity'] > 1, (rc, out.getvalue())"
    )
    assert _loaded_after(code) == []


def test_a_parser_for_one_command_imports_no_other():
    assert _loaded_after("from core.cli import main; main.build_parser(['estimate', 'x.jpg'])") == []


@pytest.mark.parametrize("argv", [[], ["--help"], ["estimate"], ["farm", "check"], ["no-such-command"]])
def test_the_parser_for_one_command_shows_every_command_as_the_full_one_does(argv):
    """Registered lazily (one module, the others by name and help), ``--help`` reads the same."""
    full, lazy = cli.build_parser(), cli.build_parser(argv)
    assert lazy.format_help() == full.format_help()
    subs = {p: next(a for a in p._actions if isinstance(a, cli.argparse._SubParsersAction)) for p in (full, lazy)}
    assert list(subs[full].choices) == list(subs[lazy].choices) == list(cli.SUBCOMMANDS)
    assert [a.help for a in subs[full]._choices_actions] == [h for _m, h in cli.SUBCOMMANDS.values()]
    assert [a.help for a in subs[lazy]._choices_actions] == [h for _m, h in cli.SUBCOMMANDS.values()]
    for name in argv[:1]:
        if name in cli.SUBCOMMANDS:
            assert subs[lazy].choices[name].format_help() == subs[full].choices[name].format_help()


def test_console_script_and_python_m_core_run_console():
    """``kasumi`` (pyproject's script) and ``python -m core`` both call ``console``: main's exit code and
    output, then an exit with the collector frozen (output complete, a bad input still exit 2)."""
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["scripts"]
    assert scripts == {"kasumi": "core.cli.main:console"}
    assert "console()" in (ROOT / "core" / "__main__.py").read_text(encoding="utf-8")
    code = (
        "import gc, sys; from core.cli.main import console; code = console(); "
        "sys.stderr.write(f'frozen={gc.get_freeze_count() > 0} code={code}\\n'); sys.exit(code)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ok = ["attenuation", "--turbidity", "2", "--distance", "10", "--json"]
    p = subprocess.run([sys.executable, "-c", code, *ok], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0 and "frozen=True code=0" in p.stderr, p.stderr
    assert len(json.loads(p.stdout)["gamma"]) == 3
    bad = ["attenuation", "--turbidity", "0.5", "--distance", "10"]
    p = subprocess.run([sys.executable, "-c", code, *bad], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2 and p.stdout == "" and "frozen=True code=2" in p.stderr, p.stderr
    r = run(*bad)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
