"""Vignetting divided out: a radial polynomial (--vignetting) and a lensfun profile (--lens).

A clean rendered sky is darkened by a known fall-off (the polynomial, or lensfun's own profile of the
Canon EF 8-15mm f/4L Fisheye at 8 mm, f/4, applied in reverse); corrected, it must give the clean
sky's T within 0.02.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from core.cli.main import main
from core.estimation import EstimateOptions, estimate_turbidity
from core.fisheye import FisheyeCamera
from core.io import SkyImage, write_exr
from core.io.vignetting import correct_lens_profile, correct_polynomial, polynomial_gain
from core.sky import render_fisheye_sky

N = 384
CAM = FisheyeCamera.centered(N, N, projection="equidistant", fov_deg=180.0, north_offset_deg=180.0)
CASES = [(2.0, 40.0, 100.0), (4.0, 35.0, 140.0)]
K = (-0.35, 0.08, -0.02)
LENS = "Canon EF 8-15mm f/4L Fisheye USM"


def opts(case):
    _, sz, sa = case
    return EstimateOptions(
        sun_zenith_deg=sz, sun_azimuth_deg=sa, north_offset_deg=180.0, center=(CAM.cx, CAM.cy), radius=CAM.radius
    )


def clean(case):
    T, sz, sa = case
    return render_fisheye_sky(CAM, T, math.radians(sz), math.radians(sa), luminance_scale=0.06)


def vignetted(lin):
    yy, xx = np.mgrid[0:N, 0:N]
    r = np.minimum(np.hypot(xx - CAM.cx, yy - CAM.cy) / CAM.radius, 1.0)
    return (lin * polynomial_gain(r, K)[..., None]).astype(np.float32)


def image(rgb):
    return SkyImage(rgb.copy(), np.zeros(rgb.shape[:2], bool), np.zeros(rgb.shape[:2], bool), None, "<t>", True, 32, 3)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"T{c[0]:g}")
def test_polynomial(case):
    lin = clean(case)
    ref = estimate_turbidity(lin, opts(case))["turbidity"]
    dark = vignetted(lin)
    try:
        raw = estimate_turbidity(dark, opts(case))["turbidity"]
    except Exception as exc:  # refused is fine: the fall-off is not a sky
        raw = type(exc).__name__
    img = correct_polynomial(image(dark), K, (CAM.cx, CAM.cy), CAM.radius)
    T = estimate_turbidity(img, opts(case))["turbidity"]
    print(f"\nT{case[0]}: vignetted {raw}, corrected {T:.4f} vs clean {ref:.4f} ({T - ref:+.4f})")
    assert abs(T - ref) <= 0.02


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"T{c[0]:g}")
def test_lensfun_profile(case):
    import lensfunpy

    lin = clean(case)
    ref = estimate_turbidity(lin, opts(case))["turbidity"]
    db = lensfunpy.Database()
    lens = next(l for l in db.lenses if l.model == LENS)
    mod = lensfunpy.Modifier(lens, lens.crop_factor, N, N)
    mod.initialize(8.0, 4.0, 1000.0, pixel_format=np.float32, flags=lensfunpy.ModifyFlags.VIGNETTING, reverse=True)
    dark = lin.copy()
    assert mod.apply_color_modification(dark)
    inside = np.hypot(*np.mgrid[0:N, 0:N] - CAM.cx) < 0.8 * CAM.radius
    fall = dark[inside].sum(axis=1) / np.maximum(lin[inside].sum(axis=1), 1e-9)
    assert fall.min() < 0.8  # the profile does darken the sky
    img = correct_lens_profile(image(dark), LENS, 8.0, 4.0)
    T = estimate_turbidity(img, opts(case))["turbidity"]
    print(
        f"\nT{case[0]}: lensfun {LENS} 8 mm f/4 (edge at {fall.min():.2f}), corrected {T:.4f} vs clean {ref:.4f} "
        f"({T - ref:+.4f})"
    )
    assert abs(T - ref) <= 0.02


def test_cli(tmp_path, capsys):
    case = CASES[0]
    lin = clean(case)
    path = write_exr(tmp_path / "dark.exr", vignetted(lin))
    _, sz, sa = case
    argv = [
        "estimate",
        str(path),
        "--json",
        "--sun-zenith",
        str(sz),
        "--sun-azimuth",
        str(sa),
        "--north-offset",
        "180",
        "--center",
        str(CAM.cx),
        str(CAM.cy),
        "--radius",
        str(CAM.radius),
    ]
    assert main(argv + ["--vignetting", *map(str, K)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert abs(r["turbidity"] - case[0]) <= 0.02
    assert r["vignetting_correction"] == list(K)
    bad = [
        (["--vignetting", "-2"], "the gain runs from"),
        (["--vignetting", "0.1", "0.1", "0.1", "0.1"], "1 to 3 coefficients"),
        (["--vignetting", "11"], "--vignetting"),
        (["--lens", "No Such Lens 123mm"], "no such lens in the lensfun database"),
        (["--aperture", "4"], "give --lens too"),
    ]
    for extra, text in bad:
        assert main(argv + extra) == 2, extra
        err = capsys.readouterr().err
        assert text in err and err.count("\n") == 1, err
    assert main(argv + ["--lens", LENS, "--focal-length", "8", "--aperture", "4"]) == 0
    assert "Canon EF 8-15mm" in json.loads(capsys.readouterr().out)["vignetting_correction"]
