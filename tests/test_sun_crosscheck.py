"""A given sun is cross-checked against the saturated sun disc in the photo.

The sky is the demo's camera-like photo (``sample_scenes/make_skies.make_sky``:
the Preetham sky of T = 2.94, a clipped sun disc with bloom, a few clouds, an
8-bit JPEG). A sun given 55 deg away (a wrong ``--north-offset``, a wrong
``--sun-zenith``, a wrong pixel, a wrong time zone) used to give exit 0 with
a wrong T; now it is exit 3 naming both positions. Within 2 deg nothing
changes; between 2 and 10 deg a warning, and the uncertainty includes the
change of T with the sun at the disc.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.cli.main import main
from core.estimation import RESULT_KEYS, SUN_REFUSE_DEG, SUN_WARN_DEG
from core.fisheye import FisheyeCamera
from core.sun.position import solar_position

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "sample_scenes"))

SIZE = 384
T_TRUE = 2.94
PLACE = ("34.4686", "135.8206", "2025-11-03T10:00:00+09:00")  # Asuka, the demo's time
CAM = FisheyeCamera.centered(SIZE, SIZE)


@pytest.fixture(scope="module")
def sky(tmp_path_factory):
    from make_skies import make_sky

    pos = solar_position(PLACE[2], float(PLACE[0]), float(PLACE[1]))
    img, info = make_sky(T_TRUE, float(pos.zenith_deg), float(pos.azimuth_deg), size=SIZE, cloud_cover=0.1, seed=5)
    p = tmp_path_factory.mktemp("suncheck") / "sky.jpg"
    _ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 95])
    p.write_bytes(buf.tobytes())
    return p, float(pos.zenith_deg), float(pos.azimuth_deg), info["sun_pixel"]


def run(capsys, p, *args):
    rc = main(["estimate", str(p), "--json", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else None), err


def _sep(z1, a1, z2, a2):
    z1, a1, z2, a2 = map(math.radians, (z1, a1, z2, a2))
    c = math.cos(z1) * math.cos(z2) + math.sin(z1) * math.sin(z2) * math.cos(a1 - a2)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _pixel_at(zen_deg, az_deg):
    x, y = CAM.direction_to_pixel(math.radians(zen_deg), math.radians(az_deg))
    return float(x), float(y)


def test_right_sun_passes_with_its_disagreement_reported(sky, capsys):
    p, zen, az, pixel = sky
    for args, source in (
        (["--sun-zenith", zen, "--sun-azimuth", az], "given"),
        (["--sun-pixel", *pixel], "pixel"),
        (["--lat", PLACE[0], "--lon", PLACE[1], "--time", PLACE[2]], "geo"),
    ):
        rc, r, err = run(capsys, p, *args)
        assert rc == 0, err
        assert all(k in r for k in RESULT_KEYS) and r["sun_source"] == source
        assert r["sun_disagreement_deg"] < SUN_WARN_DEG and "sigma_sun" not in r
        assert r["turbidity"] == pytest.approx(T_TRUE, abs=0.15)
        assert not any("sun disc" in w for w in r["warnings"])


def test_one_pixel_off_sun_passes(sky, capsys):
    p, _, _, (x, y) = sky
    for dx, dy in ((1, 0), (0, -1), (-1, 1)):
        rc, r, err = run(capsys, p, "--sun-pixel", x + dx, y + dy)
        assert rc == 0, err
        assert r["sun_disagreement_deg"] < SUN_WARN_DEG and "sigma_sun" not in r


def test_55_degrees_wrong_north_offset_is_exit_3(sky, capsys):
    p, zen, az, _ = sky
    # the north offset that puts the disc 55 deg from the (right) given sun
    z = math.radians(zen)
    turn = math.degrees(math.acos((math.cos(math.radians(55)) - math.cos(z) ** 2) / math.sin(z) ** 2))
    rc, r, err = run(capsys, p, "--sun-zenith", zen, "--sun-azimuth", az, f"--north-offset=-{turn:.3f}")
    assert rc == 3 and r is None
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "kasumi estimate: error: the sun given by --sun-zenith/--sun-azimuth"
    )
    assert (
        f"(zenith {zen:.1f}, azimuth {az:.1f} deg)" in err
        and "from the saturated sun disc in the image at pixel" in err
    )
    dis = float(err.split(" deg from the saturated")[0].rsplit(" ", 1)[1])
    assert 53 < dis < 57 and f"more than {SUN_REFUSE_DEG:g} deg" in err
    assert "--north-offset" in err and "--mirror" in err and "--sun-pixel" in err


@pytest.mark.parametrize("how", ["zenith0", "pixel", "mirror", "timezone"])
def test_far_given_suns_are_exit_3(sky, capsys, how):
    p, zen, az, _ = sky
    args = {
        "zenith0": ["--sun-zenith", "0", "--sun-azimuth", "0"],
        "pixel": ["--sun-pixel", *_pixel_at(zen, (az + 90) % 360)],
        "mirror": ["--sun-zenith", zen, "--sun-azimuth", az, "--mirror"],
        "timezone": ["--lat", PLACE[0], "--lon", PLACE[1], "--time", PLACE[2].replace("+09:00", "+06:00")],
    }[how]
    rc, _, err = run(capsys, p, *args)
    assert rc == 3, err
    flag = {
        "zenith0": "--sun-zenith/--sun-azimuth",
        "pixel": "--sun-pixel",
        "mirror": "--sun-zenith/--sun-azimuth",
        "timezone": "--lat/--lon/--time",
    }[how]
    assert f"the sun given by {flag}" in err and "saturated sun disc" in err and len(err.strip().splitlines()) == 1


def test_a_few_degrees_off_warns_and_widens_sigma(sky, capsys):
    p, zen, az, _ = sky
    rc, ref, err = run(capsys, p, "--sun-zenith", zen, "--sun-azimuth", az)
    assert rc == 0, err
    rc, r, err = run(capsys, p, "--sun-zenith", zen + 5.0, "--sun-azimuth", az)
    assert rc == 0, err
    assert SUN_WARN_DEG < r["sun_disagreement_deg"] < SUN_REFUSE_DEG
    assert r["sun_disagreement_deg"] == pytest.approx(
        _sep(zen + 5, az, r["sun_detected"]["zenith_deg"], r["sun_detected"]["azimuth_deg"]), abs=1e-6
    )
    assert any("from the saturated sun disc" in w and "turbidity_sigma includes" in w for w in r["warnings"])
    assert r["sigma_sun"] > 0
    assert r["turbidity_sigma"] >= r["sigma_sun"] and r["turbidity_sigma"] > ref["turbidity_sigma"]
    assert abs(r["turbidity"] - T_TRUE) <= 2.0 * r["turbidity_sigma"]  # the widened sigma covers the error


def test_hdr_sky_without_clipping_is_not_cross_checked(tmp_path, capsys):
    """No clipped pixel, so no confident disc: a given sun is taken as given (and no time is spent looking)."""
    from core.io import write_exr
    from core.sky import render_fisheye_sky

    cam = FisheyeCamera.centered(256, 256)
    write_exr(
        tmp_path / "sky.exr", render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(120), luminance_scale=0.06)
    )
    rc, r, err = run(capsys, tmp_path / "sky.exr", "--sun-zenith", "40", "--sun-azimuth", "120", "--north-offset=-90")
    assert rc == 0, err
    assert "sun_disagreement_deg" not in r
