"""``kasumi estimate``: the JSON contract, the human summary and bad input.

Every bad input ends with exit 2 (bad input) or 3 (no honest estimate) and a
one-line reason on stderr, never a traceback or a half-written file.
"""

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from core.cli.main import main
from core.estimation import RESULT_KEYS
from core.fisheye import FisheyeCamera
from core.io import write_exr
from core.sky import render_fisheye_sky

SIZE = 256
CAM = FisheyeCamera.centered(SIZE, SIZE)
SUN = ["--sun-zenith", "40", "--sun-azimuth", "120"]


@pytest.fixture(scope="module")
def sky(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    rgb = render_fisheye_sky(CAM, 3.0, math.radians(40), math.radians(120), luminance_scale=0.06)
    p = d / "sky.exr"
    write_exr(p, rgb)
    return d, rgb, p


def run_main(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def assert_clean_failure(rc, out, err, codes=(2, 3)):
    assert rc in codes, (rc, out, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kasumi estimate: error:"), err
    assert out == ""


def test_json_contract(sky, capsys):
    _d, _, p = sky
    circle = ["--center", str(CAM.cx), str(CAM.cy), "--radius", str(CAM.radius)]
    rc, out, err = run_main(["estimate", str(p), "--json", *SUN, *circle], capsys)
    assert rc == 0, err
    r = json.loads(out)
    for k in RESULT_KEYS:
        assert k in r
    assert r["turbidity"] == pytest.approx(3.0, abs=0.005)
    assert r["sun_source"] == "given"
    assert r["sun_zenith_deg"] == pytest.approx(40.0)
    x, y = CAM.direction_to_pixel(math.radians(40), math.radians(120))
    assert r["sun_pixel"] == pytest.approx([float(x), float(y)], abs=1e-6)
    assert 0 < r["inlier_fraction"] <= 1 and r["samples_used"] > 100 and r["seconds"] > 0


def test_human_summary(sky, capsys):
    _, _, p = sky
    rc, out, _err = run_main(["estimate", str(p), *SUN], capsys)
    assert rc == 0 and out.startswith("turbidity T = 3.0")
    assert "clear sky" in out


def test_sun_pixel_precedence_and_geo(sky, capsys):
    _, _, p = sky
    x, y = CAM.direction_to_pixel(math.radians(40), math.radians(120))
    circle = ["--center", str(CAM.cx), str(CAM.cy), "--radius", str(CAM.radius)]
    rc, out, _ = run_main(
        [
            "estimate",
            str(p),
            "--json",
            "--sun-pixel",
            str(float(x)),
            str(float(y)),
            "--sun-zenith",
            "10",
            "--sun-azimuth",
            "0",
            *circle,
        ],
        capsys,
    )
    r = json.loads(out)
    assert rc == 0 and r["sun_source"] == "pixel"
    assert r["sun_zenith_deg"] == pytest.approx(40.0, abs=1e-6) and r["sun_azimuth_deg"] == pytest.approx(
        120.0, abs=1e-6
    )
    # geo: NREL SPA example place/time (sun zenith 50.1 deg); a model sky without a disc
    rc, out, err = run_main(
        [
            "estimate",
            str(p),
            "--json",
            "--lat",
            "39.742476",
            "--lon",
            "-105.1786",
            "--time",
            "2003-10-17T12:30:30-07:00",
            "--elevation",
            "1830.14",
        ],
        capsys,
    )
    assert rc in (0, 3), err
    if rc == 0:
        r = json.loads(out)
        assert r["sun_source"] == "geo" and r["sun_zenith_deg"] == pytest.approx(50.1, abs=0.1)


def test_diagnostics_written_and_input_protected(sky, capsys):
    d, _, p = sky
    png = d / "diag.png"
    rc, out, err = run_main(["estimate", str(p), "--json", *SUN, "--diagnostics", str(png)], capsys)
    assert rc == 0 and png.exists() and cv2.imread(str(png)) is not None
    rc, out, err = run_main(["estimate", str(p), *SUN, "--diagnostics", str(p)], capsys)
    assert_clean_failure(rc, out, err, (2,))


def _write(path, data):
    path.write_bytes(data)
    return path


def _png(path, arr):
    ok, buf = cv2.imencode(".png", arr)
    assert ok
    path.write_bytes(buf.tobytes())
    return path


def _srgb8(rgb, white):
    x = np.clip(rgb / white, 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.rint(x * 255).astype(np.uint8)


def bad_inputs(d, rgb):
    H, W = rgb.shape[:2]
    inside = rgb.sum(-1) > 0
    cases = {}
    cases["missing"] = d / "nope.exr"
    cases["empty"] = _write(d / "empty.jpg", b"")
    good = cv2.imencode(".jpg", _srgb8(rgb, rgb.max())[..., ::-1])[1].tobytes()
    cases["truncated"] = _write(d / "trunc.jpg", good[: len(good) // 3])
    cases["not_an_image"] = _write(d / "text.png", b"this is not an image\n" * 50)
    cases["uniform"] = _png(d / "uniform.png", np.full((H, W, 3), 128, np.uint8))
    cases["black"] = _png(d / "black.png", np.zeros((H, W, 3), np.uint8))
    cases["saturated"] = _png(d / "white.png", np.full((H, W, 3), 255, np.uint8))
    cases["tiny_8x8"] = _png(d / "tiny.png", _srgb8(cv2.resize(rgb, (8, 8), interpolation=cv2.INTER_AREA), rgb.max()))
    flat = np.where(inside[..., None], 0.5, 0.0).astype(np.float32)
    write_exr(d / "flatdisc.exr", flat)
    cases["uniform_disc"] = d / "flatdisc.exr"
    bad = rgb.copy()
    bad[::3, ::3] = np.nan
    bad[1::4, ::5] = np.inf
    bad[2::5, 1::3] = -1.0
    write_exr(d / "nan.exr", bad)
    cases["exr_nan_inf_negative"] = d / "nan.exr"
    allbad = np.full_like(rgb, np.nan)
    write_exr(d / "allnan.exr", allbad)
    cases["exr_all_nan"] = d / "allnan.exr"
    # an all-cloud sky: textured grey deck over the whole dome
    rng = np.random.default_rng(3)
    tex = cv2.resize(rng.random((9, 9)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
    deck = (0.3 + 0.25 * tex)[..., None] * np.array([1.0, 1.0, 0.98], np.float32)
    write_exr(d / "overcast.exr", np.where(inside[..., None], deck, 0).astype(np.float32))
    cases["all_cloud"] = d / "overcast.exr"
    return cases


EXPECTED = {
    "missing": (2,),
    "empty": (2,),
    "truncated": (2,),
    "not_an_image": (2,),
    "uniform": (2, 3),
    "black": (2, 3),
    "saturated": (2, 3),
    "tiny_8x8": (2,),
    "uniform_disc": (3,),
    "exr_all_nan": (2,),
    "all_cloud": (3,),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_input_exit_code_one_line(sky, capsys, name):
    d, rgb, _ = sky
    cases = bad_inputs(d, rgb)
    rc, out, err = run_main(["estimate", str(cases[name]), "--json", *SUN], capsys)
    assert_clean_failure(rc, out, err, EXPECTED[name])


def test_bad_input_with_circle_given(sky, capsys):
    """Uniform / black / saturated images also fail cleanly when the circle is given."""
    d, rgb, _ = sky
    cases = bad_inputs(d, rgb)
    circle = ["--center", str(CAM.cx), str(CAM.cy), "--radius", str(CAM.radius)]
    for name in ("uniform", "black", "saturated"):
        rc, out, err = run_main(["estimate", str(cases[name]), "--json", *SUN, *circle], capsys)
        assert_clean_failure(rc, out, err, (3,))


def test_nan_pixels_are_ignored_not_fatal(sky, capsys):
    d, rgb, _ = sky
    cases = bad_inputs(d, rgb)
    circle = ["--center", str(CAM.cx), str(CAM.cy), "--radius", str(CAM.radius)]
    rc, out, err = run_main(["estimate", str(cases["exr_nan_inf_negative"]), "--json", *SUN, *circle], capsys)
    if rc == 0:
        r = json.loads(out)
        assert r["turbidity"] == pytest.approx(3.0, abs=0.02)
        assert r["samples_excluded"]["invalid"] > 0
    else:
        assert_clean_failure(rc, out, err, (3,))


def test_greyscale_and_16bit(sky, capsys):
    d, rgb, _ = sky
    white = float(rgb.max()) * 1.05
    x = np.clip(rgb / white, 0, 1)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    p16 = _png(d / "sky16.png", np.rint(enc * 65535).astype(np.uint16)[..., ::-1])
    rc, out, err = run_main(["estimate", str(p16), "--json", *SUN], capsys)
    assert rc == 0, err
    assert json.loads(out)["turbidity"] == pytest.approx(3.0, abs=0.02)
    grey = np.rint((enc @ np.array([0.2126, 0.7152, 0.0722])) * 255).astype(np.uint8)
    pg = _png(d / "grey.png", grey)
    rc, out, err = run_main(["estimate", str(pg), "--json", *SUN], capsys)
    # a grey-scale luminance image still carries Eq. 1's ratios; colour checks are off
    assert rc == 0, err
    r = json.loads(out)
    assert r["turbidity"] == pytest.approx(3.0, abs=0.1)
    assert any("colour" in w for w in r["warnings"])


@pytest.mark.parametrize(
    "extra",
    [
        ["--sun-zenith", "95", "--sun-azimuth", "10"],
        ["--lat", "35.68", "--lon", "139.77", "--time", "2024-06-21T00:00:00+09:00"],
    ],
    ids=["given", "geo-midnight"],
)
def test_sun_below_horizon_is_exit_3(sky, capsys, extra):
    _, _, p = sky
    rc, out, err = run_main(["estimate", str(p), "--json", *extra], capsys)
    assert_clean_failure(rc, out, err, (3,))
    assert "below the horizon" in err


@pytest.mark.parametrize(
    "extra",
    [
        ["--sun-zenith", "40"],
        ["--lat", "10", "--lon", "10"],
        ["--time", "2024-06-21T12:00:00", "--lat", "10", "--lon", "10"],
        ["--sun-pixel", "0", "0"],
        ["--projection", "orthographic", "--fov", "200", *SUN],
        ["--radius", "-5", *SUN],
        ["--samples", "3", *SUN],
        ["--seed", "-1", *SUN],
        ["--gamma", "2.2", "--linear", *SUN],
        ["--colourspace", "NoSuchSpace", *SUN],
    ],
)
def test_bad_options_exit_2(sky, capsys, extra):
    _, _, p = sky
    rc, out, err = run_main(["estimate", str(p), "--json", *extra], capsys)
    assert_clean_failure(rc, out, err, (2,))


def test_subprocess_entry_point(sky):
    _, _, p = sky
    r = subprocess.run(
        [sys.executable, "-m", "core", "estimate", str(p), "--json", *SUN], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["turbidity"] == pytest.approx(3.0, abs=0.005)
    r = subprocess.run(
        [sys.executable, "-m", "core", "estimate", str(p) + ".missing", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_refusal_still_writes_diagnostics(tmp_path, capsys):
    rng = np.random.default_rng(0)
    noise = np.where(
        (CAM.pixel_to_direction(*np.meshgrid(np.arange(SIZE), np.arange(SIZE)))[2])[..., None],
        rng.random((SIZE, SIZE, 3)),
        0,
    )
    p = tmp_path / "noise.exr"
    write_exr(p, noise.astype(np.float32))
    png = tmp_path / "why.png"
    rc, out, err = run_main(["estimate", str(p), *SUN, "--diagnostics", str(png)], capsys)
    assert_clean_failure(rc, out, err, (3,))
    assert png.exists() and str(png) in err


@pytest.mark.parametrize(
    "extra, flag",
    [
        (["--fov", "0", *SUN], "--fov 0"),
        (["--north-offset", "inf", *SUN], "--north-offset inf"),
        (["--lat", "95", "--lon", "0", "--time", "2017-05-20T08:00:00Z"], "--lat 95"),
        (["--sun-zenith", "nan", "--sun-azimuth", "10"], "--sun-zenith nan"),
    ],
)
def test_range_errors_name_the_option_typed(sky, capsys, extra, flag):
    _, _, p = sky
    rc, out, err = run_main(["estimate", str(p), *extra], capsys)
    assert_clean_failure(rc, out, err, (2,))
    assert flag in err, err
