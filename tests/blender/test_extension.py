"""The Blender extension under the pip bpy module (4.2, 4.5, 5.0 and 5.3; the zips: test_packaging.py).

Each test runs its Blender half in a subprocess (bpy_checks.py) with a timeout.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.core_cli import run_core

from .bpy_harness import INTERPRETERS, LINES, ROOT, run_check

pytestmark = pytest.mark.bpy


@pytest.mark.parametrize("python", INTERPRETERS)
def test_register_unregister_twice(python):
    r = run_check(python, "register")
    assert r["module"] == "bl_ext.kasumi_dev.kasumi"
    assert r["cycles"] == [[True, True, True, True]] * 2
    assert r["heavy"] == [], f"register() imported {r['heavy']}"
    assert r["timers"] == [], f"the add-on left timers registered: {r['timers']}"
    assert r["turbidity"] == pytest.approx(3.0)
    for idname in ("KASUMI_OT_estimate_turbidity", "KASUMI_OT_setup_compositor"):
        assert idname.lower().replace("_ot_", ".") in [i.lower() for i in r["ids"]]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_every_panel_draws(python):
    r = run_check(python, "panels")
    assert r["spaces"] == ["NODE_EDITOR", "VIEW_3D"]
    assert r["categories"] == ["Kasumi"]
    assert len(r["panels"]) == 14 and r["registered"] == r["panels"]
    for space in ("view3d", "compositor"):
        order = [p for p in r["panels"] if p.endswith(space)]
        assert order == [
            f"KASUMI_PT_{k}_{space}"
            for k in ("main", "sky", "sun", "atmosphere", "estimation", "compositing", "lighting")
        ], "the order of the work"
        assert r["parents"][f"KASUMI_PT_main_{space}"] == ""
        assert r["parents"][f"KASUMI_PT_estimation_{space}"] == f"KASUMI_PT_atmosphere_{space}"
        assert all(
            r["parents"][f"KASUMI_PT_{k}_{space}"] == f"KASUMI_PT_main_{space}"
            for k in ("sky", "sun", "atmosphere", "compositing", "lighting")
        )
        assert f"KASUMI_PT_estimation_{space}" in r["closed"] and f"KASUMI_PT_lighting_{space}" in r["closed"]
    assert r["variants"] == 15  # 5 sun modes x sky sources, 3 decodes x projections


@pytest.mark.parametrize("python", INTERPRETERS)
def test_estimate_operator_sets_turbidity(python, synthetic_sky, tmp_path):
    r = run_check(
        python,
        "estimate",
        {
            "sky": synthetic_sky["path"],
            "cache": str(tmp_path),
            "sun_zenith_deg": synthetic_sky["sun_zenith_deg"],
            "sun_azimuth_deg": synthetic_sky["sun_azimuth_deg"],
        },
    )
    assert r["failed"] and "not found" in r["failed"]
    assert r["t_after_fail"] == pytest.approx(12.0), "a failed estimate must change nothing"
    assert r["failed_flat"] and "Traceback" not in r["failed_flat"]
    assert r["t_after_flat"] == pytest.approx(12.0)
    assert r["ret"] == ["FINISHED"]
    assert r["turbidity"] == pytest.approx(synthetic_sky["turbidity"], abs=0.05)
    assert r["sun_source"] == "given"
    assert 0.5 <= r["inliers"] <= 1.0
    assert r["diagnostics"].endswith("diagnostics.png")
    assert r["shown"] == ["FINISHED"] and r["shown_image"], "Show Diagnostics loads the PNG"


def _read_rgb(path):
    from core.io import exr_layer_rgba, read_exr_channels

    rgb, _alpha, _ = exr_layer_rgba(read_exr_channels(path))
    return rgb


def _core_composite(r, T, background, airlight_args, out):
    proc = run_core(
        [
            "composite",
            "--render",
            r["passes"],
            "--background",
            str(background),
            "--turbidity",
            str(T),
            "--height",
            str(r["height_m"]),
            "--view",
            r["view"],
            *airlight_args,
            "--out",
            str(out),
            "--json",
        ]
    )
    assert proc.returncode == 0, proc.stderr
    return _read_rgb(out)


def _regions(passes):
    """Masks of the object, the background and the silhouette (partly covered) pixels of a render."""
    from core.io import exr_layer_rgba, read_exr_channels

    _rgb, alpha, _ = exr_layer_rgba(read_exr_channels(passes))
    return {"object": alpha >= 1 - 1e-4, "background": alpha <= 0, "edges": (alpha > 0) & (alpha < 1 - 1e-4)}


@pytest.mark.parametrize("airlight_from, bg_scale", [("color", 1), ("sky", 1), ("background", 1), ("color", 2)])
@pytest.mark.parametrize("python", INTERPRETERS)
def test_compositor_matches_kasumi_composite(python, airlight_from, bg_scale, synthetic_sky, tmp_path):
    """F12 through Render Layers -> Kasumi group matches `kasumi composite` on the same passes (1e-3)."""
    from core.io import write_exr

    h, w = 36, 64
    yy, xx = np.mgrid[0 : h * bg_scale, 0 : w * bg_scale].astype(np.float32) / bg_scale
    bg = np.stack([0.2 + 0.3 * xx / w, 0.4 + 0.2 * yy / h, 0.6 - 0.2 * xx / w], axis=-1).astype(np.float32)
    write_exr(tmp_path / "background.exr", bg)  # bg_scale 2: a photo larger than the render, resized
    airlight = [0.55, 0.62, 0.8]
    Ts = [2.0, 6.0]
    r = run_check(
        python,
        "composite",
        {
            "cache": str(tmp_path),
            "background": str(tmp_path / "background.exr"),
            "airlight_color": airlight,
            "turbidities": Ts,
            "airlight_from": airlight_from,
            "sky": synthetic_sky["path"],
        },
    )
    assert r["ret"] == ["FINISHED"] and r["ret2"] == ["FINISHED"]
    assert r["nodes"] == r["nodes_again"], "a second setup must not duplicate nodes"
    assert r["user_node_kept"], "the user's own compositor nodes must stay"
    assert r["groups"] == ["Kasumi Aerial Perspective"]
    assert not r["setup_rendered"], "Set Up only wires: it must not render"
    assert r["height_m"] == pytest.approx(40.0)
    if airlight_from == "color":
        airlight_args = ["--airlight-from", "color", "--airlight-color", *map(str, airlight)]
    elif airlight_from == "background":  # Eq. 4 from the photo's sky rows, the T factor in nodes
        airlight_args = ["--airlight-from", "background"]
    else:  # per-pixel Eq. 4 airlight from the fisheye sky, the T factor in nodes
        airlight_args = [
            "--airlight-from",
            "sky",
            "--sky",
            synthetic_sky["path"],
            "--sky-options",
            '{"projection": "equidistant", "fov_deg": 180.0, "north_offset_deg": 0.0, "mirror": false}',
        ]
    regions = _regions(r["passes"])
    assert regions["object"].any() and regions["background"].any() and regions["edges"].any()
    outs = {}
    for T, res in zip(Ts, r["outputs"], strict=True):
        assert res["cycles"], "F12 renders the scene (Render Layers in the tree)"
        theirs = _core_composite(r, T, tmp_path / "background.exr", airlight_args, tmp_path / f"core_T{T:g}.exr")
        ours = _read_rgb(res["output"])
        assert ours.shape == theirs.shape == (h, w, 3)
        for what, m in regions.items():
            err = float(np.abs(ours - theirs)[m].max())
            print(f"{airlight_from} T={T} {what}: max |blender - kasumi composite| = {err:.2e}")
            assert err <= 1e-3, what
        outs[T] = ours
    # re-compositing the cached passes gives the same frame as the render
    assert np.abs(_read_rgb(r["cached"]) - outs[Ts[-1]]).max() <= 1e-5
    # the object is really attenuated: T changed the covered pixels, not the photo
    diff = np.abs(outs[Ts[0]] - outs[Ts[1]]).max(axis=-1)
    assert diff.max() > 1e-2
    if bg_scale == 1:
        assert np.abs(outs[Ts[0]][0] - bg[0]).max() < 1e-5, "the sky rows must show the background photo"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_setup_keeps_the_artists_chain(python, tmp_path):
    """Render Layers -> the artist's Blur -> Composite: the group goes after the Blur; Remove puts it back."""
    from core.io import write_exr

    write_exr(tmp_path / "background.exr", np.full((36, 64, 3), 0.3, np.float32))
    r = run_check(
        python,
        "composite",
        {
            "cache": str(tmp_path),
            "background": str(tmp_path / "background.exr"),
            "airlight_color": [0.55, 0.62, 0.8],
            "turbidities": [2.0, 6.0],
            "airlight_from": "color",
            "user_chain": True,
            "user_multilayer": True,
        },
    )
    assert r["after_blur"], "the group must take the artist's Blur output, not Render Layers directly"
    assert r["chain_back"] == ["My Blur"] and r["blur_after_remove"], "Remove restores the artist's link"
    u = r["user_settings"]
    assert u["rl_muted"] == [False], "the user's Render Layers node is left as it was"
    assert u["filepath"] == "//my_renders/shot_", "rendering must not change the scene's output path"
    assert u["partial_files"] == [], "no temporary files are left next to the outputs"
    assert u["file_format"] == "OPEN_EXR_MULTILAYER", "the scene's own output format is restored"
    assert u["png"] and os.path.getsize(u["png"]) > 0, "a PNG from a scene set to multilayer EXR output"
    a, b = (_read_rgb(res["output"]) for res in r["outputs"])
    assert np.abs(a - b).max() > 1e-2


@pytest.mark.parametrize("python", INTERPRETERS)
def test_setup_failure_leaves_scene_unchanged(python, tmp_path):
    """An unusable background photo (no clear sky for the airlight) is reported before anything changes."""
    import cv2

    cv2.imwrite(str(tmp_path / "white.png"), np.full((36, 64, 3), 255, np.uint8))  # all clipped: no usable sky
    r = run_check(python, "setup_fails_cleanly", {"cache": str(tmp_path), "background": str(tmp_path / "white.png")})
    assert r["error"] and "sky" in r["error"] and "Traceback" not in r["error"]
    assert r["after"] == r["before"], "a failed set-up must not change the view transform or the film"
    assert r["nodes_after"] == r["nodes_before"], "a failed set-up must not add compositor nodes"
    assert not r["passes"] and not r["setup_key"], "a failed set-up must not render or record anything"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_airlight_source_switch_relinks(python, tmp_path):
    """Colour -> background photo -> colour after the set-up: the group follows at once, no second Set Up."""
    from core.io import write_exr

    h, w = 36, 64
    yy = np.mgrid[0:h, 0:w][0].astype(np.float32) / h
    write_exr(tmp_path / "bg.exr", np.stack([0.5 - 0.2 * yy, 0.6 - 0.2 * yy, 0.9 - 0.3 * yy], -1).astype(np.float32))
    r = run_check(python, "airlight_switch", {"cache": str(tmp_path), "background": str(tmp_path / "bg.exr")})
    assert r["linked"] == [False, True, False], r
    assert "again" not in r["status"]
    a, b = (_read_rgb(p) for p in r["outputs"])
    assert np.abs(a - b).max() > 1e-3, "the background airlight did not reach the compositor"


@pytest.fixture(scope="session")
def test_blends(tmp_path_factory):
    d = tmp_path_factory.mktemp("blends")
    args = {
        "blend": str(d / "scene.blend"),
        "blend_nocam": str(d / "nocam.blend"),
        "blend_two_layers": str(d / "two_layers.blend"),
    }
    run_check(sys.executable, "save_scene", args)
    return args


def _batch(python, *args, timeout=300, env=None):
    proc = subprocess.run(
        [python, str(ROOT / "addon" / "batch.py"), *map(str, args)],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    return proc, lines


_batch_env = _batch


@pytest.mark.parametrize("python", LINES)
def test_batch_renders_frames_with_json_lines(python, test_blends, synthetic_sky, tmp_path):
    import json

    from core.io import write_exr

    if not python:
        pytest.skip("no interpreter")
    write_exr(tmp_path / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    out = tmp_path / "out" / "frame_##.png"
    proc, lines = _batch(
        python,
        "--blend",
        test_blends["blend"],
        "--sky",
        synthetic_sky["path"],
        "--linear",
        "--sun-zenith",
        synthetic_sky["sun_zenith_deg"],
        "--sun-azimuth",
        synthetic_sky["sun_azimuth_deg"],
        "--background",
        tmp_path / "bg.exr",
        "--output",
        out,
        "--airlight-from",
        "color",
        "--airlight-color",
        "0.6",
        "0.65",
        "0.8",
        "--frames",
        "1-2",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    recs = [json.loads(ln) for ln in lines]  # stdout holds nothing but the JSON lines
    assert [r["frame"] for r in recs] == [1, 2]
    for r in recs:
        assert r["turbidity"] == pytest.approx(synthetic_sky["turbidity"], abs=0.05)
        assert r["seconds"] > 0 and r["output"].endswith(f"frame_{r['frame']:02d}.png")
        assert (tmp_path / "out" / f"frame_{r['frame']:02d}.png").stat().st_size > 0


def test_turbidity_names_stay_distinct():
    sys.path.insert(0, str(ROOT / "addon"))
    try:
        from batch import name_digits, turbidity_output_path
    finally:
        sys.path.remove(str(ROOT / "addon"))
    assert name_digits([2.1, 2.94, 4.36]) == 2
    d = name_digits([2.001, 2.004])
    assert d == 3
    names = {turbidity_output_path("o.png", t, True, d) for t in (2.001, 2.004)}
    assert names == {"o_T2.001.png", "o_T2.004.png"}
    with pytest.raises(ValueError):
        name_digits([3.0, 3.0])


@pytest.mark.parametrize("python", LINES)
def test_batch_uses_the_active_view_layer(python, test_blends, tmp_path):
    """A .blend with a second (empty, alphabetically first) view layer composites like the one-layer scene."""
    from core.io import write_exr

    if not python:
        pytest.skip("no interpreter")
    write_exr(tmp_path / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    outs = []
    for key in ("blend", "blend_two_layers"):
        out = tmp_path / key / "o.exr"
        proc, lines = _batch(
            python,
            "--blend",
            test_blends[key],
            "--background",
            tmp_path / "bg.exr",
            "--turbidity",
            "4",
            "--airlight-from",
            "color",
            "--airlight-color",
            "0.6",
            "0.65",
            "0.8",
            "--output",
            out,
        )
        assert proc.returncode == 0 and len(lines) == 1, proc.stderr[-2000:]
        outs.append(_read_rgb(out))
    assert np.abs(outs[0] - 0.3).max() > 1e-2, "the objects are in the one-layer render"
    assert np.abs(outs[0] - outs[1]).max() < 1e-4, "the extra view layer changed the composite"


@pytest.mark.parametrize("python", LINES)
def test_batch_exit_codes(python, test_blends, tmp_path):
    from core.io import write_exr

    if not python:
        pytest.skip("no interpreter")
    write_exr(tmp_path / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    tmpdir = tmp_path / "tmp"  # every run's temp folders land here: nothing may pile up
    tmpdir.mkdir()
    _batch = functools.partial(_batch_env, env={"TMPDIR": str(tmpdir)})
    common = [
        "--turbidity",
        "3",
        "--airlight-from",
        "color",
        "--airlight-color",
        "0.6",
        "0.65",
        "0.8",
        "--output",
        tmp_path / "o.png",
    ]
    proc, lines = _batch(python, "--blend", test_blends["blend"], "--background", tmp_path / "missing.png", *common)
    assert proc.returncode == 2 and lines == []
    assert "background photo not found" in proc.stderr and "Traceback" not in proc.stderr
    proc, _ = _batch(python, "--blend", test_blends["blend_nocam"], "--background", tmp_path / "bg.exr", *common)
    assert proc.returncode == 2 and "no camera" in proc.stderr
    proc, _ = _batch(
        python,
        "--blend",
        test_blends["blend"],
        "--background",
        tmp_path / "bg.exr",
        "--turbidity",
        "30",
        "--output",
        tmp_path / "o.png",
    )
    assert proc.returncode == 2 and "turbidity" in proc.stderr
    (tmp_path / "not_a.blend").write_text("not a blend file")
    proc, _ = _batch(python, "--blend", tmp_path / "not_a.blend", "--background", tmp_path / "bg.exr", *common)
    assert proc.returncode == 2 and "cannot open it as a .blend" in proc.stderr and "Traceback" not in proc.stderr
    proc, _ = _batch(
        python,
        "--blend",
        test_blends["blend"],
        "--background",
        tmp_path / "bg.exr",
        "--turbidity",
        "3",
        "--airlight-from",
        "sky",
        "--output",
        tmp_path / "o.png",
    )
    assert proc.returncode == 2 and "--airlight-from sky needs --sky" in proc.stderr
    proc, lines = _batch(
        python, "--blend", test_blends["blend"], "--background", tmp_path / "bg.exr", *common[:2], "3", *common[2:]
    )
    assert proc.returncode == 2 and "repeated values" in proc.stderr and lines == []
    for bad, why in ((tmp_path / "o.tif", "unsupported type"), (tmp_path / "bg.exr", "overwrite an input")):
        proc, lines = _batch(
            python, "--blend", test_blends["blend"], "--background", tmp_path / "bg.exr", *common[:-1], bad
        )
        assert proc.returncode == 2 and why in proc.stderr and lines == [], proc.stderr[-2000:]
        assert "Sample" not in proc.stderr, "a bad --output must be refused before rendering"
    proc, lines = _batch(python, "--blend", test_blends["blend"], "--background", tmp_path / "bg.exr", *common)
    assert proc.returncode == 0 and len(lines) == 1, proc.stderr[-2000:]
    left = sorted(p.name for p in tmpdir.iterdir())
    assert len(left) == 1 and left[0].startswith("kasumi_ext_"), f"temp folders left behind: {left}"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_sidebar_properties_are_the_schemas(python):
    """The sidebar's properties hold the option schema's limits, defaults and tooltips (core/options.py)."""
    from core import options as O

    props = run_check(python, "schema_properties")["properties"]
    assert sorted(props) == sorted(o.key for o in O.options_for("sidebar"))
    for key, p in props.items():
        opt, kw = O.option(key), O.blender_property_kwargs(key)
        assert p["description"] == O.sidebar_tooltip(opt), key
        assert p["name"] == kw["name"] or p["name"].startswith(kw["name"] + " ("), key  # "Latitude (°)"
        if opt.kind in ("float", "int", "pair", "rgb") and opt.lo is not None:
            assert (p["hard_min"], p["hard_max"]) == pytest.approx((opt.lo, opt.hi), rel=1e-6), key
            if opt.soft:
                assert (p["soft_min"], p["soft_max"]) == pytest.approx(opt.soft, rel=1e-6), key
        if opt.kind == "choice":
            assert tuple(p["items"]) == opt.choices, key
        if opt.default is not None and opt.kind in ("float", "int", "choice", "bool", "str") and key != "camera":
            # (camera: a dynamic menu has no stored default; its first item is the schema's default camera)
            assert (
                p["default"] == pytest.approx(opt.default)
                if opt.kind in ("float", "int")
                else p["default"] == opt.default
            ), key
