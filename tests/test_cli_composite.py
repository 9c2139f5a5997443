"""`kasumi composite`: Blender multilayer EXR in, composite out; exit codes."""

import json

import numpy as np
import pytest

from core.cli.main import main
from core.compositing import CameraView
from core.io import read_exr_channels, read_image, write_exr, write_png
from core.scattering import gamma_spectral

H, W = 48, 64
T = 3.0


def _view(**kw):
    return CameraView(width=W, height=H, focal_mm=35.0, **kw)


@pytest.fixture()
def scene(tmp_path):
    """A Blender-like multilayer EXR: a box at 2-5 km with anti-aliased edges, aliased depth."""
    _yy, xx = np.mgrid[0:H, 0:W]
    a = np.zeros((H, W), np.float32)
    a[24:40, 10:54] = 1.0
    a[23, 10:54] = 0.5  # soft top edge, depth of the background
    col = np.stack([np.full((H, W), 0.3), np.full((H, W), 0.2), np.full((H, W), 0.1)], -1).astype(np.float32)
    z = np.where(a >= 1, 2000.0 + 3000.0 * xx / W, 1e10).astype(np.float32)
    ch = {f"ViewLayer.Combined.{c}": col[..., i] * a for i, c in enumerate("RGB")}
    ch["ViewLayer.Combined.A"] = a
    ch["ViewLayer.Depth.Z"] = z
    render = tmp_path / "render.exr"
    write_exr(render, ch)
    bg = np.zeros((H, W, 3), np.float32)
    bg[:22] = (0.35, 0.5, 0.85)  # sky
    bg[22:] = (0.1, 0.12, 0.05)  # ground
    bgp = tmp_path / "photo.exr"  # linear EXR so the test can compare exactly
    write_exr(bgp, bg)
    view = tmp_path / "view.json"
    _view().to_json(view)
    return dict(dir=tmp_path, render=render, bg=bgp, view=view, a=a, col=col, z=z, bgarr=bg)


def _depth_only(s, name="Z"):
    """The depth pass alone, as a user might pass it by mistake for the render."""
    p = s["dir"] / f"depth_{name}.exr"
    write_exr(p, {name: s["z"]})
    return p


def run_cli(capsys, *args):
    rc = main(["composite", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_end_to_end_matches_independent_per_pixel_formula(capsys, scene):
    out = scene["dir"] / "out.exr"
    A = (0.6, 0.7, 0.9)
    rc, so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        T,
        "--height",
        40,
        "--view",
        scene["view"],
        "--airlight-from",
        "color",
        "--airlight-color",
        *A,
        "--out",
        out,
        "--json",
    )
    assert rc == 0, err
    summary = json.loads(so)
    for key in ("gamma_range", "airlight", "seconds", "pixels_processed", "pixels_skipped", "output"):
        assert key in summary
    assert summary["output"] == str(out) and summary["airlight"] == pytest.approx(list(A))
    ch = read_exr_channels(out)
    res = np.stack([ch["R"], ch["G"], ch["B"]], -1)
    a, col, z, bg = scene["a"], scene["col"], scene["z"], scene["bgarr"]
    f = 35.0 / 36.0 * W
    for y, x in [(30, 12), (30, 40), (39, 53)]:
        ray = np.array([x - (W - 1) / 2, (H - 1) / 2 - y, -f])
        s = z[y, x] * np.linalg.norm(ray) / f
        g = gamma_spectral(T, s, 40.0)
        expect = np.array(A) + g * (col[y, x] - np.array(A))
        assert np.allclose(res[y, x], expect, atol=2e-4)
    # empty pixels: the photo, bit for bit
    assert np.array_equal(res[a == 0], bg[a == 0])
    # soft edge row: between the photo and the fogged object, no airlight halo
    y, x = 23, 30
    s_edge = 2000.0 + 3000.0 * (x - 1) / W  # the nearest covered neighbour (min over 3x3: row below, x - 1)
    ray = np.array([x - (W - 1) / 2, (H - 1) / 2 - y, -f])
    g = gamma_spectral(T, s_edge * np.linalg.norm(ray) / f, 40.0)
    expect = 0.5 * (np.array(A) + g * (col[y, x] - np.array(A))) + 0.5 * bg[y, x]
    assert np.allclose(res[y, x], expect, atol=2e-4)
    assert summary["edge_pixels"] == 44


def test_airlight_from_background_and_png(capsys, scene):
    out = scene["dir"] / "out.png"
    rc, so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        5,
        "--view",
        scene["view"],
        "--out",
        out,
        "--json",
    )
    assert rc == 0, err
    s = json.loads(so)
    assert s["airlight_from"] == "background"
    assert s["airlight"][2] > s["airlight"][0]  # bluish sky
    img = read_image(out)
    assert img.shape == (H, W)
    # the far end of the box is closer to the airlight than the near end
    near, far = img.rgb[30, 12], img.rgb[30, 52]
    assert far[2] > near[2]


def test_plain_rgba_with_depth_file_and_nan_depth(capsys, scene):
    d = scene["dir"]
    a, col = scene["a"], scene["col"]
    rgba = np.concatenate([col * a[..., None], a[..., None]], -1)
    write_exr(d / "plain.exr", rgba)
    z = scene["z"].copy()
    z[30, 30] = np.nan
    write_exr(d / "depth.exr", {"Z": z})
    rc, so, err = run_cli(
        capsys,
        "--render",
        d / "plain.exr",
        "--depth",
        d / "depth.exr",
        "--background",
        scene["bg"],
        "--turbidity",
        7,
        "--view",
        scene["view"],
        "--out",
        d / "o.exr",
        "--json",
    )
    assert rc == 0, err
    s = json.loads(so)
    assert s["invalid_depth_pixels"] == 1 and s["pixels_without_depth"] == 0
    res = read_exr_channels(d / "o.exr")
    assert np.all(np.isfinite(res["R"]))


def test_mist_only_render(capsys, scene):
    d = scene["dir"]
    a = scene["a"]
    v = _view(mist_start=0.0, mist_depth=10000.0)
    v.to_json(d / "mist_view.json")
    ch = read_exr_channels(scene["render"])
    z = ch.pop("ViewLayer.Depth.Z")
    ch["ViewLayer.Mist.Z"] = np.where(a > 0, np.minimum(z / 10000.0, 1.0), 1.0).astype(np.float32)
    write_exr(d / "mist.exr", ch)
    rc, so, err = run_cli(
        capsys,
        "--render",
        d / "mist.exr",
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--view",
        d / "mist_view.json",
        "--airlight-from",
        "color",
        "--airlight-color",
        1,
        1,
        1,
        "--out",
        d / "m.exr",
        "--json",
    )
    assert rc == 0, err
    assert json.loads(so)["pass"] == "mist"


def test_no_view_is_allowed_with_a_note(capsys, scene):
    rc, so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--out",
        scene["dir"] / "nv.exr",
        "--json",
    )
    assert rc == 0, err
    assert any("no view" in n or "no --view" in n for n in json.loads(so)["notes"])


def test_no_sky_is_exit_3(capsys, scene):
    d = scene["dir"]
    write_png(d / "dark.png", np.full((H, W, 3), 0.05, np.float32))
    down = CameraView(width=W, height=H, matrix_world=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    down.to_json(d / "down.json")
    out = d / "never.png"
    rc, _so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        d / "dark.png",
        "--turbidity",
        3,
        "--view",
        d / "down.json",
        "--out",
        out,
    )
    assert rc == 3 and "no clear sky" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda s: ["--turbidity", "0.5"], "--turbidity 0.5: expected a value in [1, 20]"),
        (lambda s: ["--render", s["dir"] / "missing.exr"], "no such file"),
        (lambda s: ["--out", s["bg"]], "refusing to overwrite"),
        (lambda s: ["--out", s["render"]], "refusing to overwrite"),
        (lambda s: ["--out", s["dir"] / "o.jpg"], "unsupported output"),
        (lambda s: ["--out", s["bg"] / "o.png"], "is a file, not a folder"),
        (
            lambda s: ["--airlight-from", "color", "--airlight-color", "1e300", "1", "1"],
            "--airlight-color 1e300: expected a value in [0, 1e+06]",
        ),
        (lambda s: ["--airlight-color", "nan", "0", "0"], "--airlight-color nan: expected a value in [0, 1e+06]"),
        (lambda s: ["--airlight-color", "1", "-1", "0"], "--airlight-color -1: expected a value in [0, 1e+06]"),
        (lambda s: ["--camera", "Kodak"], "unknown camera"),
        (lambda s: ["--airlight-from", "color"], "--airlight-color"),
        (lambda s: ["--airlight-from", "sky"], "--sky"),
        (lambda s: ["--sky-options", "{bad", "--airlight-from", "sky", "--sky", s["bg"]], "--sky-options"),
        (lambda s: ["--render", s["bg"]], "no Depth"),
        (lambda s: ["--render", _depth_only(s)], "only a depth"),
        (lambda s: ["--render", _depth_only(s, "Depth.V")], "only a depth"),
    ],
)
def test_bad_input_exit_2(capsys, scene, mutate, match):
    base = {
        "--render": scene["render"],
        "--background": scene["bg"],
        "--turbidity": T,
        "--view": scene["view"],
        "--out": scene["dir"] / "x.png",
    }
    extra = mutate(scene)
    args = []
    for k, v in base.items():
        if k not in extra:
            args += [k, v]
    args += extra
    before = {p.name: p.read_bytes() for p in scene["dir"].iterdir() if p.is_file()}
    rc, _out, err = run_cli(capsys, *args)
    assert rc == 2, err
    assert match in err and len(err.strip().splitlines()) == 1
    after = {p.name: p.read_bytes() for p in scene["dir"].iterdir() if p.is_file()}
    assert after == before  # nothing written, no input touched


def test_view_size_mismatch(capsys, scene):
    CameraView(width=W * 2, height=H * 2).to_json(scene["dir"] / "big.json")
    rc, _, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--view",
        scene["dir"] / "big.json",
        "--out",
        scene["dir"] / "o.exr",
    )
    assert rc == 2 and "render resolution" in err


def test_background_other_aspect_rejected_same_aspect_resized(capsys, scene):
    d = scene["dir"]
    write_png(d / "wide.png", np.full((H, W * 2, 3), 0.5, np.float32))
    rc, _, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        d / "wide.png",
        "--turbidity",
        3,
        "--view",
        scene["view"],
        "--airlight-from",
        "color",
        "--airlight-color",
        1,
        1,
        1,
        "--out",
        d / "o.exr",
    )
    assert rc == 2 and "aspect" in err
    write_png(d / "big.png", np.full((H * 2, W * 2, 3), 0.5, np.float32))
    rc, so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        d / "big.png",
        "--turbidity",
        3,
        "--view",
        scene["view"],
        "--airlight-from",
        "color",
        "--airlight-color",
        1,
        1,
        1,
        "--out",
        d / "o.exr",
        "--json",
    )
    assert rc == 0 and any("resized" in n for n in json.loads(so)["notes"])


def test_airlight_source_inferred_and_conflicts(capsys, scene):
    rc, so, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--view",
        scene["view"],
        "--airlight-color",
        0.5,
        0.5,
        0.5,
        "--out",
        scene["dir"] / "c.exr",
        "--json",
    )
    assert rc == 0, err
    assert json.loads(so)["airlight_from"] == "color"
    rc, _, err = run_cli(
        capsys,
        "--render",
        scene["render"],
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--airlight-from",
        "background",
        "--airlight-color",
        1,
        1,
        1,
        "--out",
        scene["dir"] / "c.exr",
    )
    assert rc == 2 and "only used with --airlight-from color" in err


def test_empty_render_returns_the_photo(capsys, scene):
    d = scene["dir"]
    ch = read_exr_channels(scene["render"])
    for k in list(ch):
        if "Combined" in k:
            ch[k] = np.zeros_like(ch[k])
    write_exr(d / "empty.exr", ch)
    rc, so, err = run_cli(
        capsys,
        "--render",
        d / "empty.exr",
        "--background",
        scene["bg"],
        "--turbidity",
        3,
        "--view",
        scene["view"],
        "--out",
        d / "e.exr",
        "--json",
    )
    assert rc == 0, err
    s = json.loads(so)
    assert s["pixels_processed"] == 0 and s["gamma_range"]["min"] is None
    res = read_exr_channels(d / "e.exr")
    assert np.array_equal(np.stack([res["R"], res["G"], res["B"]], -1), scene["bgarr"])
