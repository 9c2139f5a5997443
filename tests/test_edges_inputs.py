"""Inputs of issue 23: consistent brackets, EXIF orientation, small image circles. In-process CLI runs."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

from core.cli.main import main
from core.fisheye import FisheyeCamera, detect_image_circle
from core.io.images import read_image
from core.io.orientation import orient, orientation_of
from core.sky.preetham import render_fisheye_sky

N = 256
CAM = FisheyeCamera.centered(N, N)
SUN = ["--sun-zenith", "40", "--sun-azimuth", "100", "--center", str(CAM.cx), str(CAM.cy), "--radius", str(CAM.radius)]


def _srgb8(x):
    x = np.clip(x, 0.0, 1.0)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(x * 255).astype(np.uint8)


def _write(path, codes, app1: bytes = b""):
    import cv2

    ext = "." + str(path).rsplit(".", 1)[-1]
    ok, buf = cv2.imencode(ext, np.ascontiguousarray(codes[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 100])
    assert ok
    data = buf.tobytes()
    path.write_bytes(data[:2] + app1 + data[2:] if app1 else data)
    return path


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


# ------------------------------------------------------------------ consistent brackets
def _bracket(tmp_path, lin, evs, tag):
    peak = float(np.percentile(lin, 99))
    return [_write(tmp_path / f"{tag}_{i}.png", _srgb8(lin / peak * 2.0**ev)) for i, ev in enumerate(evs)]


@pytest.fixture(scope="module")
def two_skies():
    a = render_fisheye_sky(CAM, 3.0, math.radians(40), math.radians(100), luminance_scale=0.06)
    b = render_fisheye_sky(CAM, 9.0, math.radians(65), math.radians(290), luminance_scale=0.06)
    return np.asarray(a), np.asarray(b)


def test_a_bracket_of_two_skies_is_exit_3_naming_them(capsys, tmp_path, two_skies):
    """Was: a "bracket" of two different skies merged with exit 0 (T 2.97) and a "33 % clear sky" warning."""
    paths = _bracket(tmp_path, two_skies[0], [-1], "a") + _bracket(tmp_path, two_skies[1], [1], "b")
    code, out, err = _run(capsys, ["estimate", *paths, *SUN, "--exposures", "1", "4"])
    assert code == 3 and out == "" and len(err) == 1, err
    assert "a_0.png and b_0.png are not one bracket" in err[0]


def test_the_odd_photo_is_left_out_when_the_rest_agree(capsys, tmp_path, two_skies):
    paths = _bracket(tmp_path, two_skies[0], [-2, 0, 2], "a") + _bracket(tmp_path, two_skies[1], [0], "odd")
    code, out, err = _run(capsys, ["estimate", *paths, *SUN, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert r["bracket"]["left_out"] == ["odd_0.png"]
    assert [e for e in err if "odd_0.png: left out of the merge" in e and "warning" in e], err
    assert r["turbidity"] == pytest.approx(3.0, abs=0.15)


def test_one_sky_is_one_bracket(capsys, tmp_path, two_skies):
    paths = _bracket(tmp_path, two_skies[0], [-2, 0, 2], "a")
    code, out, err = _run(capsys, ["estimate", *paths, *SUN, "--json"])
    assert code == 0 and json.loads(out)["bracket"]["left_out"] == [], err


# ------------------------------------------------------------------ EXIF orientation
def _orientation_app1(value: int) -> bytes:
    """A little-endian EXIF APP1 with IFD0 holding Orientation (0x0112, SHORT)."""
    tiff = b"II*\x00" + struct.pack("<I", 8) + struct.pack("<H", 1)
    tiff += struct.pack("<HHI", 0x0112, 3, 1) + struct.pack("<HH", value, 0) + struct.pack("<I", 0)
    body = b"Exif\x00\x00" + tiff
    return b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body


@pytest.mark.parametrize("code", [3, 6, 8])
def test_exif_orientation_is_honoured(tmp_path, code):
    """Was: the Orientation tag was ignored, so pixel coordinates differed from every photo viewer's."""
    W, H = 300, 200
    cam = FisheyeCamera(W, H, 120.0, 95.0, 80.0)  # an off-centre circle: its centre tells the orientation
    upright = _srgb8(np.asarray(render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(100))) / 40.0)
    undo = {3: 3, 6: 8, 8: 6}[code]  # stored so that applying ``code`` gives the upright photo back
    stored = orient(upright, undo)
    p = _write(tmp_path / "sky.jpg", stored, _orientation_app1(code))
    assert orientation_of(p) == code
    img = read_image(p)
    assert img.shape == (H, W)
    ref = read_image(_write(tmp_path / "upright.jpg", upright))
    assert np.abs(img.rgb - ref.rgb).mean() < 0.01 * ref.rgb.mean()
    cx, cy, r = detect_image_circle(img)
    assert (cx, cy, r) == pytest.approx((120.0, 95.0, 80.0), abs=1.0)


def test_orientation_is_in_the_json(capsys, tmp_path):
    sky = _srgb8(np.asarray(render_fisheye_sky(CAM, 3.0, math.radians(40), math.radians(100))) / 40.0)
    p = _write(tmp_path / "sky.jpg", orient(sky, 8), _orientation_app1(6))
    code, out, err = _run(capsys, ["estimate", p, *SUN, "--json"])
    assert code == 0, err
    assert json.loads(out)["exif_orientation"] == {"tag": 6, "applied": "rotated 90 degrees clockwise"}


# ------------------------------------------------------------------ small image circles
@pytest.mark.parametrize("size", [(600, 400), (640, 360)])
@pytest.mark.parametrize("fraction", [0.3, 0.25])
def test_a_small_image_circle_is_found(size, fraction):
    """Was: a clean fisheye whose circle has radius 0.3 x the frame was not found (exit 2)."""
    W, H = size
    r = fraction * min(W, H)
    cam = FisheyeCamera(W, H, W / 2 - 0.5, H / 2 - 0.5, r)
    img = np.asarray(render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(120)), np.float32)
    cx, cy, got = detect_image_circle(img)
    assert (cx, cy, got) == pytest.approx((W / 2 - 0.5, H / 2 - 0.5, r), abs=0.5)


def test_a_small_circle_gives_the_estimate(capsys, tmp_path):
    from core.io import write_exr

    cam = FisheyeCamera(640, 360, 319.5, 179.5, 0.25 * 360)
    write_exr(tmp_path / "small.exr", np.asarray(render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(120))))
    code, out, err = _run(
        capsys, ["estimate", tmp_path / "small.exr", "--sun-zenith", "40", "--sun-azimuth", "120", "--json"]
    )
    assert code == 0, err
    r = json.loads(out)
    assert r["turbidity"] == pytest.approx(3.0, abs=0.1) and r["circle"]["radius"] == pytest.approx(90.0, abs=1.0)
