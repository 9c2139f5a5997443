"""Warnings where they are seen (issue 23): invalid depth on stderr with its count and share, and a uniform grey
plate refused as the airlight source like a black one. In-process through core.cli.main.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.cli.main import main
from core.compositing import CameraView
from core.compositing.depth_check import count_invalid_depth, invalid_depth_warning
from core.io import write_exr

H, W = 48, 64


@pytest.fixture()
def scene(tmp_path):
    a = np.zeros((H, W), np.float32)
    a[24:40, 10:54] = 1.0
    z = np.where(a >= 1, 3000.0, 1e10).astype(np.float32)
    z[26:30, 12:22] = np.nan  # 40 NaN
    z[32:34, 30:40] = -5.0  # 20 negative
    ch = {
        f"ViewLayer.Combined.{c}": np.full((H, W), v, np.float32) * a
        for c, v in zip("RGB", (0.3, 0.2, 0.1), strict=True)
    }
    ch.update({"ViewLayer.Combined.A": a, "ViewLayer.Depth.Z": z})
    write_exr(tmp_path / "render.exr", ch)
    bg = np.zeros((H, W, 3), np.float32)
    bg[:22] = (0.35, 0.5, 0.85)
    bg[22:] = (0.1, 0.12, 0.05)
    write_exr(tmp_path / "photo.exr", bg)
    write_exr(tmp_path / "grey.exr", np.full((H, W, 3), 0.5, np.float32))
    write_exr(tmp_path / "black.exr", np.zeros((H, W, 3), np.float32))
    CameraView(width=W, height=H, focal_mm=35.0).to_json(tmp_path / "view.json")
    return tmp_path


def _composite(capsys, d, *extra):
    argv = ["composite", "--render", d / "render.exr", "--turbidity", "3", "--view", d / "view.json"]
    code = main([str(a) for a in [*argv, "--out", d / "o.exr", "--json", *extra]])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


def test_invalid_depth_is_a_stderr_warning_with_count_and_share(capsys, scene):
    """Was: an object with NaN or negative depth became pure airlight with exit 0, noted only in the JSON."""
    code, out, err = _composite(capsys, scene, "--background", scene / "photo.exr")
    assert code == 0, err
    r = json.loads(out)
    assert r["invalid_depth_pixels"] == 60
    lines = [e for e in err if "NaN or negative depth" in e]
    assert len(lines) == 1 and lines[0].startswith("kasumi composite: warning: 60 pixels (1.95 % of the frame)"), err
    assert any("NaN or negative depth" in w for w in r["warnings"])


def test_count_and_words():
    z = np.array([np.nan, -1.0, 0.0, np.inf, 1e10, -np.inf], np.float32)
    assert count_invalid_depth(z) == 3  # NaN, -1, -inf; +inf is "no hit"
    assert invalid_depth_warning(3, 6, kind="mist").startswith(
        "3 pixels (50.00 % of the frame) have NaN or negative mist"
    )
    assert invalid_depth_warning(0, 6) is None


@pytest.mark.parametrize("plate", ["grey.exr", "black.exr"])
def test_a_plate_without_clear_sky_is_refused_as_airlight(capsys, scene, plate):
    """Was: a uniform grey plate was accepted as the airlight source (a black one was refused)."""
    code, out, err = _composite(capsys, scene, "--background", scene / plate, "--airlight-from", "background")
    assert code == 3 and out == "" and len(err) == 1, err
    assert "no clear sky" in err[0] and "--airlight-from" in err[0]
    assert not (scene / "o.exr").exists()


def test_a_grey_plate_with_a_colour_airlight_is_fine(capsys, scene):
    code, _, err = _composite(
        capsys, scene, "--background", scene / "grey.exr", "--airlight-from", "color", "--airlight-color", "1", "1", "1"
    )
    assert code == 0, err


def test_a_grey_sky_above_a_skyline_is_still_a_sky(capsys, scene):
    """A hazy or overcast sky is grey and flat too; above darker ground it is the airlight the photo shows."""
    bg = np.zeros((H, W, 3), np.float32)
    bg[:22] = 0.5
    bg[22:] = (0.1, 0.12, 0.05)
    write_exr(scene / "hazy.exr", bg)
    code, _, err = _composite(capsys, scene, "--background", scene / "hazy.exr", "--airlight-from", "background")
    assert code == 0, err
