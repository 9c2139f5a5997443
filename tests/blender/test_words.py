"""The sidebar speaks the artist's words (issue 18), read from what Blender registered.

Every Kasumi property (scene settings, preferences, operator properties) and every Kasumi operator, as
Blender shows them in tooltips: one sentence of at most 160 characters, no line break, no command-line
flag; every value with a unit shows it (a unit of Blender's, a unit view, or the unit after the name);
only the settings the group's drivers read can be keyframed.
"""

from __future__ import annotations

import re

import pytest

from .bpy_harness import LINES, run_check

TOOLTIP_MAX = 160
FLAG = re.compile(r"(?<![\w-])--[a-z]")
SECOND_SENTENCE = re.compile(r"(?<!\be\.g)(?<!\bi\.e)[.!?]\s+[A-Z]")
UNIT_SUFFIXES = {"_deg": "°", "_m": "m", "_mm": "mm", "_km": "km", "_h": "h"}
ANIMATED = {"turbidity", "height_m", "airlight_color"}
"""What may carry Blender's keyframe dot: the settings the group's drivers read (addon/ui/properties.py)."""


@pytest.fixture(scope="module", params=LINES)
def words(request):
    return run_check(request.param, "words")


def _problems(text: str, *, required: bool = True) -> list:
    out = []
    if len(text) > TOOLTIP_MAX:
        out.append(f"{len(text)} characters")
    if "\n" in text:
        out.append("a line break")
    if FLAG.search(text):
        out.append("a command-line flag")
    if SECOND_SENTENCE.search(text):
        out.append("more than one sentence")
    if required and not text.strip():
        out.append("no tooltip")
    return out


def test_every_tooltip_is_one_short_sentence_in_the_sidebars_words(words):
    bad = {}
    for group, props in words["groups"].items():
        for p in props:
            found = _problems(p["description"], required=not p["hidden"])
            if found:
                bad[f"{group}.{p['id']}"] = (found, p["description"])
    for idname, op in words["operators"].items():
        found = _problems(op["description"])
        if found:
            bad[idname] = (found, op["description"])
    assert not bad, bad
    assert len(words["operators"]) >= 8 and len(words["groups"]["scene.kasumi"]) >= 30  # the walk found them


def test_every_value_with_a_unit_shows_it(words):
    props = {p["id"]: p for p in words["groups"]["scene.kasumi"]}
    missing = {}
    for ident, p in props.items():
        suffix = next((s for s in UNIT_SUFFIXES if ident.endswith(s)), None)
        if suffix is None or p["type"] != "FLOAT":
            continue
        view = props.get(ident[: -len(suffix)])
        shown = (
            p["unit"] != "NONE"
            or (view is not None and view["unit"] != "NONE")
            or f"({UNIT_SUFFIXES[suffix]})" in p["name"]
        )
        if not shown:
            missing[ident] = p["name"]
    for ident in ("latitude", "longitude"):
        if props[ident]["unit"] == "NONE" and "(°)" not in props[ident]["name"]:
            missing[ident] = props[ident]["name"]
    assert not missing, missing
    assert props["visibility_km"]["name"].endswith("(km)") and props["utc_offset_h"]["name"].endswith("(h)")


def test_only_what_varies_over_a_shot_can_be_keyframed(words):
    animatable = {p["id"] for p in words["groups"]["scene.kasumi"] if p["animatable"]}
    assert animatable <= ANIMATED, sorted(animatable - ANIMATED)
    assert "turbidity" in animatable
    assert not [p["id"] for p in words["groups"]["preferences"] if p["animatable"]]


@pytest.mark.parametrize("python", LINES)
def test_a_camera_above_the_model_shows_why_and_set_up_refuses(python):
    """Issue 18: a camera 12 km up was shown as "Visibility 0.0 km" and Set Up accepted it (the batch refuses)."""
    r = run_check(python, "high_camera")
    high, low = r["12000"], r["40"]
    assert "visibility_km" not in high["props"] and "visibility_km" in low["props"]
    why = [t for t in high["labels"] if t.startswith("No visibility:")]
    assert why and "the camera's height 12000 m" in why[0] and "outside [-500, 9000] m" in why[0], high["labels"]
    assert high["setup_error"] and "12000 m" in high["setup_error"] and "Height from Camera" in high["setup_error"]
    assert "--" not in high["setup_error"] and low["setup_error"] is None, (high, low)
