"""``kasumi composite`` / ``composite_files``: what the inputs cannot hold is refused or said.

- the airlight colour: finite, in [0, 1e6], through the CLI and the API;
  never exit 0 with NaN/inf in an output (inputs near the float32 limit);
- render repairs (negative RGB, alpha above 1 or below 0, NaN/inf) in the
  summary's ``warnings`` and one stderr line each;
- the output policy: missing folders created, inputs (and links to them)
  refused, nothing left behind on failure.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.cli.main import main
from core.compositing import CameraView, composite_files
from core.errors import KasumiEstimationError, KasumiInputError
from core.io import read_exr_channels, write_exr, write_png

H, W = 48, 64
COLOR = ["--airlight-from", "color", "--airlight-color", "0.5", "0.6", "0.8"]


def _render(path, rgb=(0.3, 0.2, 0.1), alpha=None, depth=3000.0):
    a = np.zeros((H, W), np.float32)
    a[20:40, 10:50] = 1.0
    if alpha is not None:
        a = np.where(a > 0, alpha, a).astype(np.float32)
    cover = (a != 0).astype(np.float32)
    ch = {f"ViewLayer.Combined.{c}": (np.full((H, W), v, np.float32) * cover) for c, v in zip("RGB", rgb, strict=True)}
    ch["ViewLayer.Combined.A"] = a
    ch["ViewLayer.Depth.Z"] = np.where(cover > 0, depth, 1e10).astype(np.float32)
    write_exr(path, ch)
    return path


@pytest.fixture()
def scene(tmp_path):
    bg = np.zeros((H, W, 3), np.float32)
    bg[:20] = (0.35, 0.5, 0.85)
    bg[20:] = (0.1, 0.12, 0.05)
    write_exr(tmp_path / "bg.exr", bg)
    CameraView(width=W, height=H, focal_mm=35.0).to_json(tmp_path / "view.json")
    return dict(
        dir=tmp_path, render=_render(tmp_path / "render.exr"), bg=tmp_path / "bg.exr", view=tmp_path / "view.json"
    )


def run_cli(capsys, *args):
    rc = main(["composite", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def _base(s, out, render=None):
    return [
        "--render",
        render or s["render"],
        "--background",
        s["bg"],
        "--view",
        s["view"],
        "--turbidity",
        "3",
        "--out",
        out,
    ]


def _snapshot(d):
    return {p: p.read_bytes() for p in d.rglob("*") if p.is_file()}


# ------------------------------------------------------------ airlight colour
@pytest.mark.parametrize(
    "rgb, shown",
    [
        (("1e300", "1", "1"), "1e300"),
        (("nan", "0", "0"), "nan"),
        (("inf", "0", "0"), "inf"),
        (("1", "-1", "0"), "-1"),
        (("2e6", "0", "0"), "2e6"),
    ],
)
def test_cli_airlight_color_outside_the_schema_is_exit_2(capsys, scene, rgb, shown):
    before = _snapshot(scene["dir"])
    rc, out, err = run_cli(
        capsys, *_base(scene, scene["dir"] / "o.exr"), "--airlight-from", "color", "--airlight-color", *rgb
    )
    assert rc == 2 and out == ""
    assert (
        err.strip() == f"kasumi composite: error: --airlight-color {shown}: expected a value in [0, 1e+06] "
        "(see 'kasumi composite --help')"
    )
    assert _snapshot(scene["dir"]) == before


@pytest.mark.parametrize(
    "color",
    [(1e300, 1, 1), (float("nan"), 0, 0), (float("inf"), 1, 1), (-1, 0, 0), (1, 1), (2e6, 1, 1), ("red", 0, 0), "red"],
)
def test_api_refuses_airlight_colors_the_cli_refuses(scene, color):
    out = scene["dir"] / "o.exr"
    with pytest.raises(KasumiInputError, match="--airlight-color"):
        composite_files(
            scene["render"], scene["bg"], 3.0, out, view=scene["view"], airlight_from="color", airlight_color=color
        )
    assert not out.exists()


def _huge(tmp_path):
    """Render and background near float32's maximum: Eq. 2 plus the alpha-over overflows to inf."""
    render = _render(tmp_path / "huge.exr", rgb=(3.4e38, 3.4e38, 3.4e38), alpha=0.5, depth=2000.0)
    bg = np.full((H, W, 3), 3.4e38, np.float32)
    bg[:20] = (0.35, 0.5, 0.85)
    write_exr(tmp_path / "huge_bg.exr", bg)
    return render, tmp_path / "huge_bg.exr"


@pytest.mark.parametrize("ext", [".exr", ".png"])
def test_non_finite_composite_is_refused_not_written(capsys, scene, ext):
    render, bg = _huge(scene["dir"])
    out = scene["dir"] / f"o{ext}"
    rc, so, err = run_cli(
        capsys,
        "--render",
        render,
        "--background",
        bg,
        "--view",
        scene["view"],
        "--turbidity",
        "3",
        *COLOR[:2],
        "--airlight-color",
        "1e6",
        "1e6",
        "1e6",
        "--out",
        out,
    )
    assert rc == 2 and so == "", err
    assert "NaN/infinite values" in err and "nothing written" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rgb=st.tuples(*[st.floats(0, 1e6)] * 3),
    air=st.tuples(*[st.floats(0, 1e6)] * 3),
    alpha=st.floats(-2, 3, allow_nan=False),
    depth=st.floats(0, 1e6),
)
def test_any_accepted_input_gives_a_finite_output(tmp_path_factory, rgb, air, alpha, depth):
    d = tmp_path_factory.mktemp("prop")
    render = _render(d / "r.exr", rgb=rgb, alpha=alpha, depth=depth)
    write_exr(d / "bg.exr", np.full((H, W, 3), 0.3, np.float32))
    try:
        composite_files(render, d / "bg.exr", 5.0, d / "o.exr", airlight_from="color", airlight_color=air)
    except (KasumiInputError, KasumiEstimationError):
        assert not (d / "o.exr").exists()
        return
    out = read_exr_channels(d / "o.exr")
    assert all(np.isfinite(v).all() for v in out.values())


# ------------------------------------------------------------ render repairs
def test_clean_render_has_no_warnings(capsys, scene):
    rc, so, err = run_cli(capsys, *_base(scene, scene["dir"] / "o.exr"), *COLOR, "--json")
    assert rc == 0 and err == ""
    assert json.loads(so)["warnings"] == []


def test_negative_rgb_is_clamped_and_said(capsys, scene):
    d = scene["dir"]
    ch = read_exr_channels(scene["render"])
    ch["ViewLayer.Combined.G"][20:25, 10:50] = -0.25  # 200 of 3072 pixels
    write_exr(d / "neg.exr", ch)
    rc, so, err = run_cli(capsys, *_base(scene, d / "neg_out.exr", d / "neg.exr"), *COLOR, "--json")
    assert rc == 0, err
    w = json.loads(so)["warnings"]
    assert w == ["negative RGB in 200 pixels (6.5 %) of the render (min -0.25): clamped to 0"]
    assert err == f"kasumi composite: warning: {w[0]}\n"
    # the same as the render with those values at 0
    ch["ViewLayer.Combined.G"][20:25, 10:50] = 0.0
    write_exr(d / "zero.exr", ch)
    assert run_cli(capsys, *_base(scene, d / "zero_out.exr", d / "zero.exr"), *COLOR)[0] == 0
    a, b = read_exr_channels(d / "neg_out.exr"), read_exr_channels(d / "zero_out.exr")
    assert all(np.array_equal(a[k], b[k]) for k in "RGB")


def test_alpha_above_one_is_clipped_and_said(capsys, scene):
    d = scene["dir"]
    render = _render(d / "over.exr", alpha=1.5)
    rc, so, err = run_cli(capsys, *_base(scene, d / "o.exr", render), *COLOR, "--json")
    assert rc == 0, err
    w = json.loads(so)["warnings"]
    assert w == ["alpha above 1 in 800 pixels (26 %) of the render (max 1.5): clipped to 1"]
    assert err.strip().splitlines() == [f"kasumi composite: warning: {w[0]}"]


def test_negative_alpha_is_not_called_zero(capsys, scene):
    d = scene["dir"]
    render = _render(d / "negalpha.exr", alpha=-0.5)
    rc, so, err = run_cli(capsys, *_base(scene, d / "o.exr", render), *COLOR, "--json")
    assert rc == 0, err
    s = json.loads(so)
    assert s["warnings"] == [
        "negative alpha in 800 pixels (26 %) of the render (min -0.5): clipped to 0, those pixels are empty"
    ]
    assert any("alpha <= 0 everywhere, negative alpha clipped to 0" in n for n in s["notes"])
    assert not any("alpha = 0 everywhere" in n for n in s["notes"])
    assert s["pixels_processed"] == 0


def test_nan_render_pixels_are_said(capsys, scene):
    d = scene["dir"]
    ch = read_exr_channels(scene["render"])
    ch["ViewLayer.Combined.R"][30, 20:30] = np.nan
    ch["ViewLayer.Combined.A"][31, 20:25] = np.inf
    write_exr(d / "nan.exr", ch)
    rc, so, err = run_cli(capsys, *_base(scene, d / "o.exr", d / "nan.exr"), *COLOR, "--json")
    assert rc == 0, err
    assert json.loads(so)["warnings"] == [
        "NaN/inf colour or alpha in 15 pixels (0.49 %) of the render: set to empty (alpha 0)"
    ]
    assert all(np.isfinite(v).all() for v in read_exr_channels(d / "o.exr").values())


# -------------------------------------------------------------- output policy
def test_missing_output_folders_are_created(capsys, scene):
    out = scene["dir"] / "new" / "deeper" / "o.png"
    rc, _, err = run_cli(capsys, *_base(scene, out), *COLOR)
    assert rc == 0 and out.is_file(), err


def test_refused_run_leaves_no_folder_behind(capsys, scene):
    d = scene["dir"]
    write_png(d / "dark.png", np.full((H, W, 3), 0.05, np.float32))
    down = CameraView(width=W, height=H, matrix_world=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    down.to_json(d / "down.json")  # looking straight down: no sky for the airlight
    out = d / "never" / "o.png"
    rc, _, err = run_cli(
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
    assert rc == 3 and "no clear sky" in err, err
    assert not (d / "never").exists()


def test_failed_write_leaves_neither_file_nor_folder(capsys, scene, monkeypatch):
    def full(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    out = scene["dir"] / "fresh" / "o.exr"
    rc, _, err = run_cli(capsys, *_base(scene, out), *COLOR)
    assert rc == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1
    assert not (scene["dir"] / "fresh").exists()


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_output_that_links_to_an_input_is_refused(capsys, scene, link):
    d = scene["dir"]
    out = d / "alias.exr"
    (os.symlink if link == "symlink" else os.link)(scene["bg"], out)
    before = _snapshot(d)
    rc, _, err = run_cli(capsys, *_base(scene, out), *COLOR)
    assert rc == 2 and "refusing to overwrite the input" in err
    assert _snapshot(d) == before


def test_output_folder_that_cannot_be_made_is_exit_2(capsys, scene):
    out = scene["bg"] / "sub" / "o.exr"  # a file where a folder should be
    rc, _, err = run_cli(capsys, *_base(scene, out), *COLOR)
    assert rc == 2 and f"{scene['bg']} is a file, not a folder" in err


def test_estimate_diagnostics_folder_is_created(tmp_path, capsys):
    import math

    from core.fisheye import FisheyeCamera
    from core.sky import render_fisheye_sky

    cam = FisheyeCamera.centered(128, 128)
    write_exr(
        tmp_path / "sky.exr", render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(120), luminance_scale=0.06)
    )
    diag = tmp_path / "reports" / "today" / "diag.png"
    rc = main(
        [
            "estimate",
            str(tmp_path / "sky.exr"),
            "--sun-zenith",
            "40",
            "--sun-azimuth",
            "120",
            "--diagnostics",
            str(diag),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    assert diag.is_file()
