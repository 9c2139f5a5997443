"""The Kasumi node group from Render Layers, on every supported Blender (4.2, 4.5, 5.0, 5.3).

Renders go through the compositor (Render Layers -> Kasumi Aerial Perspective
-> output) and are compared with ``kasumi composite`` on the same frame's
passes, or with the core's Gamma directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.core_cli import run_core

from .bpy_harness import INTERPRETERS, ROOT, run_check

FIXTURE_010 = ROOT / "tests" / "data" / "blender" / "kasumi_010_keyed.blend"

# the group's inputs and outputs as released in 0.2.0: keys and drivers address them by index,
# so this order may only ever grow at the end
STABLE_INPUTS = [
    "Image",
    "Depth",
    "Airlight",
    "Turbidity",
    "Observer Height",
    "Airlight Gradient",
    "Background",
    "Ray Factor",
    "View Zenith",
    "Reference Zenith",
    "Metres per Unit",
]
STABLE_OUTPUTS = ["Image", "Layer", "Distance"]


def _rgba(path):
    from core.io import exr_layer_rgba, read_exr_channels

    rgb, alpha, _ = exr_layer_rgba(read_exr_channels(str(path)))
    return rgb, alpha


def _composite(passes, view, T, h0, out, background=None, airlight=(0.55, 0.62, 0.8)):
    cmd = [
        "composite",
        "--render",
        passes,
        "--turbidity",
        str(T),
        "--height",
        str(h0),
        "--view",
        view,
        "--airlight-from",
        "color",
        "--airlight-color",
        *map(str, airlight),
        "--out",
        str(out),
    ]
    if background:
        cmd += ["--background", str(background)]
    proc = run_core(cmd)
    assert proc.returncode == 0, proc.stderr
    return _rgba(out)[0]


@pytest.fixture
def plate(tmp_path):
    from core.io import write_exr

    h, w = 36, 64
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    bg = np.stack([0.2 + 0.3 * xx / w, 0.4 + 0.2 * yy / h, 0.6 - 0.2 * xx / w], axis=-1).astype(np.float32)
    write_exr(tmp_path / "plate.exr", bg)
    return tmp_path / "plate.exr"


@pytest.mark.parametrize("moving", [False, True], ids=["still", "moving-camera"])
@pytest.mark.parametrize("python", INTERPRETERS)
def test_animation_with_keyed_turbidity(python, moving, plate, tmp_path):
    """Ctrl+F12, T keyed 2 -> 4 -> 8: three different frames, each the core's composite of its own passes."""
    Ts = [2.0, 4.0, 8.0]
    r = run_check(
        python,
        "animation",
        {"cache": str(tmp_path), "background": str(plate), "turbidities": Ts, "moving_camera": moving},
    )
    frames = [_rgba(p)[0] for p in r["frames"]]
    assert all(np.abs(a - b).max() > 1e-2 for a, b in ((frames[0], frames[1]), (frames[1], frames[2])))
    for k, (frame, info) in enumerate(zip(frames, r["per_frame"], strict=True)):
        assert info["turbidity"] == pytest.approx(Ts[k])
        ref = _composite(info["passes"], info["view"], Ts[k], info["height_m"], tmp_path / f"core_{k}.exr", plate)
        err = float(np.abs(frame - ref).max())
        print(f"frame {k + 1} (T={Ts[k]}, moving={moving}): max |blender - kasumi composite| = {err:.2e}")
        assert err <= 1e-3
    if moving:
        assert r["lock_interface"], "a moving camera's maps are rewritten per frame: Lock Interface on"
        assert any("Lock Interface" in c for c in r["changes"])


@pytest.mark.parametrize("python", INTERPRETERS)
def test_scene_edit_shows_without_setup(python, plate, tmp_path):
    r = run_check(
        python, "scene_edit", {"cache": str(tmp_path), "background": str(plate), "other_camera": "Nikon D700"}
    )
    before, after = _rgba(r["before"])[0], _rgba(r["after"])[0]
    assert np.abs(before - after).max() > 1e-2
    ref = _composite(r["passes"], r["view"], r["turbidity"], r["height_m"], tmp_path / "core.exr", plate)
    assert np.abs(after - ref).max() <= 1e-3, "the moved object, new lens and unit scale reach the next render"
    assert r["groups"][0] != r["groups"][1] and "Nikon D700" in r["groups"][1]
    assert r["drivers"][0] == r["drivers"][1] and len(r["drivers"][0]) == 6, "a camera switch keeps the drivers"


@pytest.mark.parametrize("artist_tree", [False, True], ids=["new-tree", "artist-tree"])
@pytest.mark.parametrize("python", INTERPRETERS)
def test_setup_then_remove_restores_the_scene(python, artist_tree, plate, tmp_path):
    r = run_check(
        python,
        "setup_remove",
        {"cache": str(tmp_path), "background": str(plate), "artist_tree": artist_tree, "animated_camera": True},
    )
    before, during, after = r["before"], r["during"], r["after"]
    for key in ("view_transform", "look", "exposure", "gamma"):
        assert during[key] == before[key], f"Set Up must not change colour management ({key})"
    assert during["film_transparent"] and not before["film_transparent"]
    assert any("Transparent" in c for c in r["changes"]) and any("Z pass" in c for c in r["changes"])
    tree_after = after["tree"] or {"nodes": [], "links": []}
    tree_before = before["tree"] or {"nodes": [], "links": []}
    assert tree_after == tree_before
    after = {**after, "tree": None}
    before = {**before, "tree": None}
    assert after == before, "Remove restores every setting Set Up changed"
    assert not r["key_left"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_exr_is_the_same_under_every_view_transform(python, tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / "plate.png"), np.full((36, 64, 3), 120, np.uint8))
    r = run_check(python, "colour_management", {"cache": str(tmp_path), "background": str(tmp_path / "plate.png")})
    exrs = {k: _rgba(v)[0] for k, v in r["outputs"].items() if v.endswith(".exr")}
    assert len(exrs) >= 2
    ref = exrs["Standard"]
    for k, v in exrs.items():
        assert np.abs(v - ref).max() <= 1e-6, k
    assert "tone-maps" in r["warning"], "a display-referred plate under AgX/Filmic is flagged"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_gamma_in_nodes_matches_the_core(python, tmp_path):
    """Gamma_c(T, s, h0) computed in the group's nodes within 1e-4 of the core's spectral integral."""
    from core.io import write_exr
    from core.scattering.attenuation import gamma_spectral

    w, h = 128, 4
    s = np.concatenate([[0.0], np.geomspace(1.0, 1e5, w * h - 1)]).astype(np.float32).reshape(h, w)
    write_exr(tmp_path / "depth.exr", np.stack([s, s, s], axis=-1))
    cases = [[T, h0] for T in (1.0, 1.6, 3.0, 8.0, 20.0) for h0 in (-500.0, 0.0, 3000.0, 9000.0)]
    r = run_check(
        python,
        "gamma_nodes",
        {"cache": str(tmp_path), "depth": str(tmp_path / "depth.exr"), "width": w, "height": h, "cases": cases},
    )
    assert r["inputs"][: len(STABLE_INPUTS)] == STABLE_INPUTS, "group inputs keep their indices"
    assert r["outputs_names"][: len(STABLE_OUTPUTS)] == STABLE_OUTPUTS
    worst = 0.0
    for case in r["outputs"]:
        got = _rgba(case["path"])[0]
        ref = gamma_spectral(case["T"], s.astype(np.float64), case["h0"])
        worst = max(worst, float(np.abs(got - ref).max()))
    print(f"worst |Gamma nodes - Gamma core| = {worst:.2e}")
    assert worst <= 1e-4


@pytest.mark.parametrize("python", INTERPRETERS)
def test_a_010_file_upgrades_with_its_keys_and_drivers(python, tmp_path):
    """The .blend saved by Kasumi 0.1.0: keys on Turbidity (inputs[3]) and a driver on Airlight (inputs[2])."""
    assert FIXTURE_010.is_file()
    r = run_check(python, "upgrade_010", {"cache": str(tmp_path), "blend": str(FIXTURE_010)})
    assert r["version"] == 4 and r["inputs"][: len(STABLE_INPUTS)] == STABLE_INPUTS
    assert r["render_layers"], "the upgraded tree renders from Render Layers"
    t_keys = [k for k in r["keys"] if k["path"].endswith(f"inputs[{STABLE_INPUTS.index('Turbidity')}].default_value")]
    assert len(t_keys) == 1 and [p[1] for p in t_keys[0]["points"]] == [2.0, 4.0, 8.0]
    air = [
        d
        for d in r["drivers"]
        if d["path"].endswith(f"inputs[{STABLE_INPUTS.index('Airlight')}].default_value") and d["index"] == 0
    ]
    assert len(air) == 1 and air[0]["targets"] == ["kasumi.airlight_color[0]"] and air[0]["valid"]
    assert air[0]["names"] == ["air_r"], "the artist's own driver (variable air_r), not a new one of Kasumi's"
    assert r["airlight_channel0"] == pytest.approx(r["airlight_color0"], abs=1e-6), "the artist's driver still drives"
    assert r["owner_is_socket"], "T keyed on the node: the sidebar shows that socket (keys in one place)"
    assert r["t_seen"] == pytest.approx([2.0, 4.0, 8.0])
    assert "upgraded from Kasumi 0.1.0" in r["status"]
    assert not any(n.startswith("Kasumi Render Passes") or n == "Kasumi Distance" for n in r["nodes"])
    frames = [_rgba(p)[0] for p in r["frames"]]
    assert np.abs(frames[0] - frames[2]).max() > 1e-2, "the upgraded keys change the haze frame by frame"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_working_space_acescg(python, plate, tmp_path):
    """Blender 5.x in ACEScg: the group's Gamma is per ACEScg channel (the camera's measures mixed by M)."""
    from core.compositing import CameraView, prepare_distance
    from core.scattering.node_rule import node_rule, rule_gamma

    T = 6.0
    r = run_check(
        python,
        "working_space",
        {
            "cache": str(tmp_path),
            "background": str(plate),
            "space": "ACEScg",
            "turbidity": T,
            "airlight_color": [0.55, 0.62, 0.8],
        },
    )
    if "skipped" in r:
        pytest.skip(r["skipped"])
    assert r["space"] == "ACEScg" and "ACEScg" in r["group"]
    M = np.array(r["matrix"])
    assert np.abs(M - np.eye(3)).max() > 0.1
    from core.io import exr_layer_rgba, read_exr_channels

    planes = read_exr_channels(r["passes"])
    rgb0, alpha, _ = exr_layer_rgba(planes)
    depth = next(v for k, v in planes.items() if k.endswith("Depth.Z") or k.endswith(".Z"))
    view = CameraView.from_json(Path(r["view"]).read_text())
    dist, _ = prepare_distance(depth, view, alpha=alpha)
    gamma_w = rule_gamma(node_rule(matrix=M), T, r["height_m"], np.nan_to_num(dist, posinf=1e30))
    a = alpha[..., None]
    i_inf = np.array([0.55, 0.62, 0.8])
    bg_w = _rgba(plate)[0] @ M.T
    expected = a * i_inf + gamma_w * (rgb0 - a * i_inf) + (1 - a) * bg_w
    got = _rgba(r["output"])[0]
    err = float(np.abs(got - expected).max())
    print(f"ACEScg: max |blender - numpy reference| = {err:.2e}")
    assert err <= 1e-3
    gamma_709 = rule_gamma(node_rule(), T, r["height_m"], np.nan_to_num(dist, posinf=1e30))
    wrong = a * i_inf + gamma_709 * (rgb0 - a * i_inf) + (1 - a) * bg_w
    assert np.abs(got - wrong).max() > 2 * err, "the test tells the ACEScg constants from the Rec.709 ones"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_shadow_catcher_and_holdout(python, plate, tmp_path):
    """The catcher's shadow is hazed at its own distance; a holdout shows the plate exactly."""
    T = 8.0
    r = run_check(python, "shadow_catcher", {"cache": str(tmp_path), "background": str(plate), "turbidity": T})
    got = _rgba(r["output"])[0]
    rgb0, alpha = _rgba(r["passes"])
    ref = _composite(r["passes"], r["view"], T, r["height_m"], tmp_path / "core.exr", plate)
    assert np.abs(got - ref).max() <= 1e-3
    from core.compositing import CameraView, prepare_distance
    from core.io import read_exr_channels
    from core.scattering.attenuation import gamma_spectral

    bg = _rgba(plate)[0]
    shadow = (alpha > 0.2) & (rgb0.max(axis=-1) < 1e-4)  # premultiplied black: the catcher's shadow
    assert shadow.sum() >= 3, "the scene has a catcher shadow"
    depth = next(v for k, v in read_exr_channels(r["passes"]).items() if k.endswith("Depth.Z"))
    dist, _ = prepare_distance(depth, CameraView.from_json(Path(r["view"]).read_text()), alpha=alpha)
    assert np.all(np.isfinite(dist[shadow])), "the shadow sits on the catcher, at the catcher's distance"
    gamma = gamma_spectral(T, dist[shadow].astype(np.float64), r["height_m"])
    a = alpha[shadow][:, None]
    # the photo's ground darkened by the shadow, then hazed over the path: (1 - a) bg + a Iinf (1 - Gamma)
    expected = (1 - a) * bg[shadow] + a * np.array([0.55, 0.62, 0.8]) * (1 - gamma)
    assert np.abs(got[shadow] - expected).max() <= 1e-3
    assert np.abs(got[shadow] - bg[shadow]).max() > 1e-2, "the shadow shows"
    hold = (alpha <= 0) & (np.abs(got - bg).max(axis=-1) <= 1e-6)
    assert hold.sum() > 0.3 * (alpha <= 0).sum(), "uncovered and holdout pixels show the plate as shot"


def test_eevee_renders_through_the_group(plate, tmp_path):
    """EEVEE (software GL here, one sample, on one Blender only) matches `kasumi composite` like Cycles."""
    python = INTERPRETERS[0].values[0]
    T = 5.0
    r = run_check(python, "eevee", {"cache": str(tmp_path), "background": str(plate), "turbidity": T}, timeout=600)
    assert "EEVEE" in r["engine"]
    ref = _composite(r["passes"], r["view"], T, r["height_m"], tmp_path / "core.exr", plate)
    got = _rgba(r["output"])[0]
    err = float(np.abs(got - ref).max())
    print(f"EEVEE: max |blender - kasumi composite| = {err:.2e}")
    assert err <= 1e-3


@pytest.mark.parametrize("python", INTERPRETERS)
def test_refusals_and_warnings(python, tmp_path):
    r = run_check(python, "refusals", {"cache": str(tmp_path)})
    assert "Crop to Render Region" in r["crop"]["error"] and not r["crop"]["set_up"]
    assert "error" not in r["border"] and r["border"]["set_up"]
    assert "error" not in r["layers"] and any("other enabled layer" in w for w in r["layers"]["warnings"])
    assert "perspective camera" in r["ortho"]["error"] and r["ortho"]["type"] == "KasumiInputError"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_rebuilding_the_group_keeps_socket_keys(python, tmp_path):
    """Rebuilding today's group in place keeps its sockets (same identifiers, same order) and their keys."""
    r = run_check(python, "rebuild_keeps_keys", {"cache": str(tmp_path)})
    assert r["version"] == 4 and r["same_identifiers"] and r["inputs"][: len(STABLE_INPUTS)] == STABLE_INPUTS
    idx = STABLE_INPUTS.index("Airlight Gradient")
    assert f'nodes["Kasumi Aerial Perspective"].inputs[{idx}].default_value' in r["curves"]
    assert 0.0 < r["value"] < 1.0, "the key still animates the socket after the rebuild"


@pytest.mark.parametrize("source", ["color", "background", "background-png"])
@pytest.mark.parametrize("python", INTERPRETERS)
def test_reduced_maps_match_the_core(python, source, tmp_path, request):
    """1280x720 (4.x: 2560x1440): the View map is stored at 1/4, scaled up in the compositor; the frame stays
    within 1e-3 of `kasumi composite`. Blender 5.x scales with Render Size / Stretch and keeps the per-column sky
    reference as one row (5.1+); 4.2 and 4.5, from 1440p up, store one sample more beyond each edge and scale by
    a constant factor (their Stretch fades at the frame's edge, and 4.2 places samples at j s), with the sky
    reference in the View map's layout. A group of the previous layout
    (version 3, a node deleted) is rebuilt when the file is opened."""
    from core.io import write_exr

    four = any(f"[{v}" in request.node.name or f"-{v}]" in request.node.name for v in ("bpy42", "bpy45"))
    w, h = (2560, 1440) if four else (1280, 720)  # 4.x pads from 1440p up
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    bg = np.stack([0.2 + 0.3 * xx / w, 0.4 + 0.2 * yy / h, 0.6 - 0.2 * xx / w], axis=-1).astype(np.float32)
    png = source.endswith("-png")  # a photo Blender decodes as the core does: the Plate is the file itself
    source = source.removesuffix("-png")
    if png:
        import cv2

        enc = np.where(bg <= 0.0031308, 12.92 * bg, 1.055 * bg ** (1 / 2.4) - 0.055)
        cv2.imwrite(str(tmp_path / "plate.png"), np.round(enc[..., ::-1] * 255).astype(np.uint8))
    else:
        write_exr(tmp_path / "plate.exr", bg)
    plate = tmp_path / ("plate.png" if png else "plate.exr")
    T = 6.0
    args = {"cache": str(tmp_path), "background": str(plate), "width": w, "height": h}
    r = run_check(python, "reduced_maps", {**args, "airlight_from": source, "turbidity": T})
    assert r["plate_is_file"] == png, "a PNG of the render's size is the plate as it is, not a float copy"
    if r["blender"][0] < 5:  # padded: one sample beyond each edge; the sky reference in the View map's layout
        assert r["sizes"]["View"] == [w // 4 + 2, h // 4 + 2], r["sizes"]
        assert r["scales"]["View"] == [4.0, 4.0], r["scales"]
        if source == "background":
            assert r["sizes"]["Sky Reference"] == r["sizes"]["View"] and "Reference Zenith" not in r["sizes"]
            assert r["scales"]["Sky Reference"] == [4.0, 4.0], r["scales"]
    elif source == "color" or r["blender"][:2] >= [5, 1]:
        assert r["sizes"]["View"] == [w // 4, h // 4], r["sizes"]
        if source == "background" and r["blender"][:2] >= [5, 1]:
            assert r["sizes"]["Sky Reference"] == r["sizes"]["Reference Zenith"] == [w, 1], r["sizes"]
    else:  # 5.0 with a background photo (its one-row maps rendered wrong): full size
        assert r["sizes"]["View"] == [w, h], r["sizes"]
    small = r["resized"]  # half size, below the reduced size: rebuilt by the frame handler at full size
    assert small["sizes"]["View"] == [w // 2, h // 2], small
    assert small["current_after"] and small["verdict"] in ("ok", "rebuilt"), small
    if r["blender"][0] < 5:  # no Scale node left scaling a full-size map by 4
        assert small["scale_nodes"] == [], small
    cmd = ["composite", "--render", r["passes"], "--turbidity", str(T)]
    cmd += ["--height", str(r["height_m"]), "--view", r["view"], "--background", str(plate)]
    cmd += ["--airlight-from", source] + (["--airlight-color", "0.55", "0.62", "0.8"] if source == "color" else [])
    proc = run_core(cmd + ["--out", str(tmp_path / "core.exr")])
    assert proc.returncode == 0, proc.stderr
    err = np.abs(_rgba(r["output"])[0] - _rgba(tmp_path / "core.exr")[0])
    print(f"{source}: max |blender - kasumi composite| = {err.max():.2e}, mean {err.mean():.1e}, maps {r['sizes']}")
    assert err.max() <= 1e-3
    assert r["reloaded_version"] == 4 and r["reloaded_intact"], "the old layout is rebuilt on load"
    idx = STABLE_INPUTS.index("Airlight Gradient")
    assert f'nodes["Kasumi Aerial Perspective"].inputs[{idx}].default_value' in r["reloaded_curves"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_visibility_sets_turbidity_and_presets_round_trip(python, tmp_path):
    from core.scattering.coefficients import turbidity_for_visibility
    from core.scattering.constants import VISIBILITY_CLASSES

    r = run_check(
        python,
        "visibility",
        {"visibilities": [60.0, 20.0, 8.0, 3.0], "classes": [c[0] for c in VISIBILITY_CLASSES]},
        env={"BLENDER_USER_RESOURCES": str(tmp_path / "user")},
    )
    for v, t, v_back, t_core in r["trips"]:
        assert abs(v_back - v) <= 1e-3 * v, "visibility -> T -> visibility within 0.1 %"
        assert t == pytest.approx(t_core, rel=1e-6)
    assert r["refused"][0] == pytest.approx(3.0) and "out of the model's reach" in r["refused"][1]
    for name, _lo, _hi, km in VISIBILITY_CLASSES:
        assert r["classes"][name] == pytest.approx(turbidity_for_visibility(km, r["h0"]), rel=1e-5)
    assert [f.lower() for f in r["files"]] == ["my_shot.py"] and str(tmp_path) in r["folder"]
    assert r["after_preset"] == pytest.approx(17.0, rel=1e-3), "the saved preset loads back"
    assert not r["animatable"], "visibility is T seen another way, not a second animatable value"


STATE = (
    "turbidity_sigma",
    "inlier_fraction",
    "sun_source",
    "estimated",
    "diagnostics_path",
    "status",
    "visibility_km",
    "estimated_sun_zenith_deg",
    "estimated_sun_azimuth_deg",
    "lighting_status",
)


@pytest.mark.parametrize("python", INTERPRETERS)
def test_every_property_and_operator_explains_itself(python):
    r = run_check(python, "descriptions")
    assert len(r["properties"]) >= 40 and len(r["operators"]) >= 7
    missing = [k for k, v in r["properties"].items() if not v["description"].strip()]
    assert missing == [], f"properties without a tooltip: {missing}"
    for op, info in r["operators"].items():
        assert info["description"].strip(), f"kasumi.{op} has no tooltip"
        assert all(d.strip() for d in info["properties"].values()), f"kasumi.{op}: a property without a tooltip"
    animated_state = [k for k in STATE if r["properties"][k]["animatable"]]
    assert animated_state == [], f"state must not be animatable: {animated_state}"
    assert len(r["paths"]) >= 5
    if tuple(r["version"]) >= (4, 5, 0):  # 4.2 has no such flag
        assert all(r["paths"].values()), f"paths without PATH_SUPPORTS_BLEND_RELATIVE: {r['paths']}"
