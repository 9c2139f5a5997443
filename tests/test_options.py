"""The option schema (core/options.py) and every interface generated from it agree.

The CLI sub-commands' argparse options, EstimateOptions' defaults and checks
must hold exactly the schema's names, ranges and defaults; the batch script's
parser is checked in tests/blender/test_batch_strict.py
(test_batch_options_are_the_schemas) and the sidebar's properties under every
bpy in tests/blender/test_extension.py (test_sidebar_properties_are_the_schemas).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import options as O
from core.cli.main import build_parser
from core.errors import KasumiInputError
from core.estimation import EstimateOptions

CLI_COMMANDS = ("estimate", "composite", "attenuation")
NUMERIC = ("float", "int", "pair", "rgb", "floats")


def subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


def actions(parser) -> dict:
    return {a.dest: a for a in parser._actions}


@pytest.mark.parametrize("command", CLI_COMMANDS)
def test_cli_options_are_the_schemas(command):
    acts = actions(subparser(command))
    for opt in O.options_for(command):
        a = acts.get(opt.key)
        assert a is not None, f"kasumi {command} lacks {opt.flag}"
        assert tuple(a.option_strings) == opt.flags
        if opt.kind == "choice":
            assert tuple(a.choices) == opt.choices
        if opt.kind in ("pair", "rgb"):
            assert a.nargs == {"pair": 2, "rgb": 3}[opt.kind]
        assert a.help.startswith(opt.help)


def test_every_schema_option_reaches_an_interface():
    for opt in O.OPTIONS:
        assert opt.commands and opt.commands <= O.COMMANDS, opt.key
        assert opt.help and not opt.help[0].islower() and not opt.help.endswith("."), opt.key
        if opt.kind in ("float", "int"):
            assert opt.lo is not None and opt.hi is not None and opt.lo < opt.hi, opt.key
        if opt.default is not None and opt.lo is not None and opt.kind in ("float", "int"):
            assert opt.lo <= opt.default <= opt.hi, opt.key


def test_us_english_help():
    text = " ".join(o.help + " " + (o.label or "") for o in O.OPTIONS).lower()
    for british in ("colour ", "centre", "metre", "normalise", "grey"):
        assert british not in text.replace("colourspace", "").replace("colour-science", ""), british


def test_estimate_options_defaults_are_the_schemas():
    fields = {f.name: f for f in dataclasses.fields(EstimateOptions)}
    for opt in O.options_for("estimate"):
        assert opt.key in fields, f"EstimateOptions has no field {opt.key}"
        default = fields[opt.key].default
        assert default == opt.default, f"{opt.key}: EstimateOptions {default!r} != schema {opt.default!r}"


def _parse(command: str, argv: list):
    parser = subparser(command)
    required = {
        "estimate": ["sky.png"],
        "composite": ["--render", "r.exr", "--background", "b.png", "--out", "o.exr"],
        "attenuation": ["--distance", "100"],
    }[command]
    if command != "estimate" and "--turbidity" not in argv:
        required += ["--turbidity", "3"]
    return parser.parse_args(required + argv)


def _edges(opt):
    lo, hi = opt.lo, opt.hi
    if opt.kind == "int":
        return [lo, hi], [lo - 1, hi + 1]
    span = hi - lo
    return [lo, hi, lo + span / 3], [lo - max(1e-9, span * 1e-6), hi + max(1e-9, span * 1e-6), math.inf, math.nan]


@pytest.mark.parametrize("command", CLI_COMMANDS)
def test_cli_accepts_the_range_and_refuses_beyond_it(command, capsys):
    for opt in O.options_for(command):
        if opt.kind not in NUMERIC or opt.lo is None:
            continue
        good, bad = _edges(opt)
        width = {"pair": 2, "rgb": 3}.get(opt.kind, 1)
        for v in good:
            ns = _parse(command, [opt.flag, *[repr(v)] * width])
            got = getattr(ns, opt.key)
            assert (got[0] if isinstance(got, (list, tuple)) else got) == pytest.approx(v), (opt.flag, v)
        for v in bad:
            with pytest.raises(SystemExit) as e:
                _parse(command, [opt.flag, *[repr(v)] * width])
            assert e.value.code == 2, (opt.flag, v)
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and opt.flag in err and "Traceback" not in err, err


PARTNERS = {
    "sun_zenith_deg": "sun_azimuth_deg",
    "sun_azimuth_deg": "sun_zenith_deg",
    "latitude": "longitude",
    "longitude": "latitude",
}
"""Options that must be given together: the test sets both to the same value."""


def _in_range(opt, value) -> bool:
    return math.isfinite(value) and opt.lo <= value <= opt.hi


@settings(max_examples=300, deadline=None)
@given(
    key=st.sampled_from([o.key for o in O.options_for("estimate") if o.kind == "float"]),
    value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e4, 1e4)),
)
def test_argparse_and_estimate_options_agree(key, value):
    """The CLI's parse-time check and EstimateOptions.check (the sidebar's and the API's) accept the same values."""
    keys = [key] + ([PARTNERS[key]] if key in PARTNERS else [])
    expected = all(_in_range(O.option(k), value) for k in keys)
    cli_ok = True
    for k in keys:
        try:
            O.parse_value(O.option(k), repr(value))
        except KasumiInputError:
            cli_ok = False
    kw = dict.fromkeys(keys, value)
    if key in ("latitude", "longitude"):
        kw["time"] = "2020-01-01T12:00:00Z"
    try:
        EstimateOptions(**kw).check()
        api_ok = True
    except KasumiInputError as exc:
        api_ok = False
        assert str(exc).startswith(tuple(O.option(k).flag for k in keys)), str(exc)
    assert cli_ok == api_ok == expected


@pytest.mark.parametrize(
    "text, ok",
    [
        ("2017-05-20T08:00:00-07:00", True),
        ("2017-05-20 08:00Z", True),
        ("2017-05-20T08:00:00+14:00", True),
        ("2017-05-20T08:00:00+99:99", False),
        ("2017-05-20T08:00:00-14:30", False),
        ("2017-05-20T08:00:00", False),
        ("2017-02-30T08:00:00Z", False),
        ("yesterday", False),
    ],
)
def test_one_time_parser(text, ok, capsys):
    if ok:
        assert O.parse_iso_time(text).utcoffset() is not None
        _parse("estimate", ["--time", text, "--lat", "1", "--lon", "2"])
    else:
        with pytest.raises(KasumiInputError, match="--time"):
            O.parse_iso_time(text)
        with pytest.raises(SystemExit):
            _parse("estimate", ["--time", text, "--lat", "1", "--lon", "2"])
        assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.parametrize(
    "date, time, offset, iso",
    [
        ("2026-05-01", "10:30", 9.0, "2026-05-01T10:30:00+09:00"),
        ("2026-05-01", "23:59:59", -7.5, "2026-05-01T23:59:59-07:30"),
    ],
)
def test_compose_iso_time(date, time, offset, iso):
    assert O.compose_iso_time(date, time, offset) == iso
    assert O.parse_iso_time(iso).isoformat() == iso


@pytest.mark.parametrize("date, time", [("2026-13-01", "10:00"), ("2026-05-01", "25:00"), ("May 1", "10:00")])
def test_compose_iso_time_refuses_malformed_panel_values(date, time):
    with pytest.raises(KasumiInputError):
        O.compose_iso_time(date, time, 0.0)


def test_colourspace_keeps_both_spellings():
    for flag in ("--colourspace", "--colorspace"):
        assert _parse("estimate", [flag, "ACEScg"]).colourspace == "ACEScg"


def test_blender_kwargs_follow_the_schema():
    for opt in O.options_for("sidebar"):
        kw = O.blender_property_kwargs(opt.key)
        assert kw["description"] == (opt.tooltip or opt.help)
        if opt.kind in ("float", "int") and opt.lo is not None:
            assert (kw["min"], kw["max"]) == (opt.lo, opt.hi)


def test_readme_option_table_is_the_schemas():
    """docs/cli.md's option table is generated from the schema (python tools/options_table.py)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    table = subprocess.run(
        [sys.executable, str(root / "tools" / "options_table.py")], capture_output=True, text=True, check=True
    ).stdout
    assert table in (root / "docs" / "cli.md").read_text(encoding="utf-8"), (
        "docs/cli.md's option table is stale: paste the output of python tools/options_table.py"
    )


def test_sidebar_tooltips_speak_the_sidebars_words():
    """Issue 18: the schema's sidebar tooltips are one line of at most TOOLTIP_MAX characters and name no
    command-line flag (the registered properties are checked in Blender by tests/blender/test_words.py)."""
    import re

    from core.options import TOOLTIP_MAX, options_for, sidebar_tooltip

    bad = {}
    for opt in options_for("sidebar"):
        text = sidebar_tooltip(opt)
        if len(text) > TOOLTIP_MAX or "\n" in text or re.search(r"(?<![\w-])--[a-z]", text) or not text.strip():
            bad[opt.key] = text
    assert not bad, bad
