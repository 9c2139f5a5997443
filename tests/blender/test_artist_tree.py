"""The artist's compositor is theirs (issue 18), on every supported Blender.

Set Up puts the group between Render Layers and the artist's own Alpha Over
(the group's Layer into the Over's Foreground), Update and an airlight-source
change keep a node the artist put after the group, Remove restores the tree
Set Up found (node names, every link by socket identifier) and keeps the
artist's nodes, Remove on an untouched tree does nothing, the group repairs
itself, a renamed group node is found again, and a comp Kasumi cannot read is
refused with the node's name.
"""

from __future__ import annotations

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, run_check
from .test_node_group import _composite, _rgba


@pytest.fixture
def plate(tmp_path):
    """A 64x36 linear EXR plate with gradients (the small scene's size)."""
    from core.io import write_exr

    yy, xx = np.mgrid[0:36, 0:64].astype(np.float32)
    bg = np.stack([0.2 + 0.3 * xx / 64, 0.4 + 0.2 * yy / 36, 0.6 - 0.2 * xx / 64], axis=-1)
    write_exr(tmp_path / "plate.exr", bg.astype(np.float32))
    return tmp_path / "plate.exr"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_group_goes_before_the_artists_alpha_over(python, plate, tmp_path):
    T = 6.0
    r = run_check(python, "artist_over", {"cache": str(tmp_path), "background": str(plate), "turbidity": T})
    got = _rgba(r["output"])[0]
    ref = _composite(r["passes"], r["view"], T, r["height_m"], tmp_path / "core.exr", plate)
    err = float(np.abs(got - ref).max())
    print(f"artist's Alpha Over: max |blender - kasumi composite| = {err:.2e}")
    assert err <= 1e-3
    raw = _rgba(r["passes"])
    flat = np.abs(got - np.array([0.55, 0.62, 0.8])).max(axis=-1) < 1e-3
    assert flat.mean() < 0.1, "the plate shows through, not flat airlight"
    assert np.abs(got - raw[0]).max() > 1e-2, "the haze is there"
    assert r["mode"] == "layer"
    group = r["group"]
    feeds = {"foreground": [f"{group}.Layer"], "group": ["My Render.Image"], "output": ["My Over"]}
    assert r["feeds"] == feeds, "Render Layers -> group -> the artist's Over (Foreground) -> output"
    assert r["links_after_update"] == r["links"], "Update keeps the wiring"
    assert r["after"] == r["before"], "Remove restores the tree Set Up found (names and socket identifiers)"
    assert not r["key_left"] and r["removed"] == ["FINISHED"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_node_after_the_group_survives_update_and_remove(python, plate, tmp_path):
    r = run_check(python, "artist_after_group", {"cache": str(tmp_path), "background": str(plate)})
    assert r["created"], "Set Up made this compositor tree"
    out = r["out"]
    for step, links in r["seen"].items():
        assert f"My Invert.Color->{out}.Image" in links, f"{step}: the artist's node still feeds the output"
        assert any(lk.endswith("->My Invert.Color") and "Aerial" in lk for lk in links), step
    assert "My Invert" in r["nodes"] and r["marked"] == [], "Remove keeps the artist's node, and only it"
    assert f"My Invert.Color->{out}.Image" in r["after"]
    feed = [lk for lk in r["after"] if lk.endswith("->My Invert.Color")]
    assert len(feed) == 1 and ".Image->" in feed[0] and "Aerial" not in feed[0], "fed by the render again"
    assert not r["key_left"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_remove_on_an_untouched_tree_is_a_no_op(python, plate, tmp_path):
    r = run_check(python, "untouched_remove", {"cache": str(tmp_path), "background": str(plate)})
    assert r["ret"] == ["FINISHED"] and r["same"], r


@pytest.mark.parametrize("python", INTERPRETERS)
def test_group_repairs_itself_and_is_found_renamed(python, tmp_path):
    r = run_check(python, "group_repair", {"cache": str(tmp_path)})
    assert r["broken"] and r["edited_broken"], "the structure key sees the deleted and the edited node"
    assert r["deleted"] == {"count": True, "key": True}, "Update rebuilt the deleted node"
    assert r["edited"] == {"count": True, "key": True}, "Set Up rebuilt the edited node"
    first, second = (_rgba(p)[0] for p in r["outputs"])
    assert np.abs(first - second).max() <= 1e-6, "the repaired group renders as before"
    assert r["groups"] == ["My Haze"] and r["found"] == "My Haze", "a renamed group node: no second group"
    assert r["left"] == []


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_mix_with_the_plate_is_refused_by_name(python, plate, tmp_path):
    r = run_check(python, "refuse_mix", {"cache": str(tmp_path), "background": str(plate)})
    assert r["error"] and "'My Mix'" in r["error"] and "Layer output" in r["error"], r["error"]
    assert "Traceback" not in r["error"] and "\n" not in r["error"].strip()
    assert r["same"] and not r["key_left"], "a refusal changes nothing"
    p = r["placed"]
    assert p["mode"] == "keep" and p["found"] == "My Haze", "Set Up keeps a group the artist wired by hand"
    assert p["mix_feed"] == ["Layer"] and p["depth"] and p["maps"], p
    assert r["restored"] and r["kept"], "Remove leaves the artist's own group node and links"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_scene_set_up_before_marks_is_removed_cleanly(python, plate, tmp_path):
    r = run_check(python, "legacy_marks", {"cache": str(tmp_path), "background": str(plate)})
    assert r["found"] and r["same"] and not r["key_left"], r


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_view_layer_with_a_quote(python, tmp_path):
    r = run_check(python, "quoted_layer", {"cache": str(tmp_path)})
    assert (r["before"], r["during"], r["after"]) == (False, True, False)
    assert r["drivers"] and all(r["drivers"]), "drivers on a group node named with quotes stay valid"
    assert not r["key_left"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_linked_scene_is_refused(python, tmp_path):
    r = run_check(python, "linked_scene", {"cache": str(tmp_path)})
    assert r["library"]
    kind, text = r["errors"]["setup"]
    assert kind == "KasumiInputError" and "make it local" in text and "linked" in text
    assert r["errors"]["remove"] is None, "nothing of Kasumi's in it: Remove does nothing"
