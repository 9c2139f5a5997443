"""Airlight, Eq. 4: the Perez gradient transfer and the three sources."""

import math

import numpy as np
import pytest

from core.compositing import (
    CameraView,
    airlight_map,
    gradient_ratio,
    sky_reference_from_background,
    sky_reference_from_fisheye,
    view_directions,
)
from core.errors import KasumiEstimationError, KasumiInputError
from core.fisheye import FisheyeCamera


def F(T, theta):
    # Eq. 4's bracket, written out: 1 + (0.1787T - 1.4630) exp((-0.3554T + 0.4275) / cos theta)
    return 1 + (0.1787 * T - 1.4630) * math.exp((-0.3554 * T + 0.4275) / math.cos(theta))


@pytest.mark.parametrize("T", [2.0, 3.0, 7.0, 15.0])
def test_gradient_ratio_is_eq4(T):
    ta, tb = math.radians(85.0), math.radians(70.0)
    assert float(gradient_ratio(T, ta, tb)) == pytest.approx(F(T, ta) / F(T, tb), rel=1e-12)


def test_gradient_invalid_below_1_7():
    assert gradient_ratio(1.2, 1.5, 1.0) is None


def _level_photo(h=90, w=120, skyline_row=40, tower=(50, 60)):
    v = CameraView(width=w, height=h, focal_mm=35.0)
    zen, _ = view_directions(v)
    img = np.zeros((h, w, 3), np.float32)
    # sky brightening towards the horizon like the Perez model, times a blue colour
    sky = np.array([0.4, 0.55, 0.9], np.float32)
    for r in range(h):
        img[r] = sky * np.float32(F(3.0, min(zen[r, 0], 1.5)) / F(3.0, 1.2))
    img[skyline_row:] = (0.08, 0.1, 0.05)  # ground / hills
    img[:, tower[0] : tower[1]] = (0.06, 0.05, 0.05)  # a tower reaching the top in some columns
    return img, v, sky


def test_background_reference_above_the_skyline():
    img, v, _sky = _level_photo()
    colour, theta, n = sky_reference_from_background(img, v)
    zen, _ = view_directions(v)
    assert n == 120 - 10
    # columns away from the tower: the band just above the skyline (rows ~ 36-39)
    for col in (10, 100):
        r = slice(40 - 2 - 3, 40 - 2)
        assert np.allclose(colour[col], img[r, col].mean(axis=0), rtol=0.02)
        assert theta[col] == pytest.approx(zen[r, col].mean(), abs=0.01)
    # tower columns borrow from their neighbours (blue, not the tower's grey)
    assert colour[55, 2] > 2 * colour[55, 0]


def test_background_airlight_map_applies_eq4():
    img, v, _ = _level_photo()
    planes, info = airlight_map(v, 3.0, source="background", background=img)
    colour, theta, _ = sky_reference_from_background(img, v)
    zen, _ = view_directions(v)
    y, x = 70, 20  # a ground pixel below the horizon: the horizon-clamped gradient
    expect = colour[x] * F(3.0, min(zen[y, x], math.pi / 2 - 0.001)) / F(3.0, theta[x])
    got = np.array([p[y, x] for p in planes])
    assert np.allclose(got, expect, rtol=1e-4)
    assert info["gradient"] and info["source"] == "background"


def test_background_without_sky_is_exit_3_error():
    v = CameraView(width=60, height=40, matrix_world=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    img = np.full((40, 60, 3), 0.3, np.float32)  # camera looking straight down: no sky
    with pytest.raises(KasumiEstimationError, match="no clear sky"):
        airlight_map(v, 3.0, source="background", background=img)


def test_low_turbidity_uses_sky_colour_without_gradient():
    img, v, _ = _level_photo()
    planes, info = airlight_map(v, 1.3, source="background", background=img)
    colour, _, _ = sky_reference_from_background(img, v)
    assert not info["gradient"] and any("T < 1.7" in n for n in info["notes"])
    assert np.allclose(planes[0][70], colour[:, 0], rtol=1e-5)


def _fisheye_sky(size=201):
    cam = FisheyeCamera.centered(size, size)
    yy, xx = np.mgrid[0:size, 0:size]
    _zen, az, inside = cam.pixel_to_direction(xx, yy)
    img = np.zeros((size, size, 3), np.float32)
    # east (az 90) reddish, west bluish, smooth in azimuth
    img[..., 0] = 0.5 + 0.3 * np.sin(az)
    img[..., 1] = 0.6
    img[..., 2] = 0.5 - 0.3 * np.sin(az)
    img[~inside] = 0
    return img, cam


def test_fisheye_reference_per_azimuth():
    img, cam = _fisheye_sky()
    az, colour, tb = sky_reference_from_fisheye(img, cam)
    assert tb == pytest.approx(math.radians(80.0))
    i_e = int(np.argmin(np.abs(az - math.pi / 2)))
    assert colour[i_e, 0] == pytest.approx(0.8, abs=0.02) and colour[i_e, 2] == pytest.approx(0.2, abs=0.02)


def test_fisheye_airlight_at_the_objects_azimuth():
    img, _ = _fisheye_sky()
    east = [[0, 0, -1, 0], [-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]
    v = CameraView(width=40, height=30, focal_mm=200.0, matrix_world=east)
    planes, _info = airlight_map(v, 3.0, source="sky", sky=img, sky_options={"exposure": 2.0})
    zen, _ = view_directions(v)
    ratio = F(3.0, min(zen[15, 20], math.pi / 2 - 0.001)) / F(3.0, math.radians(80.0))
    assert planes[0][15, 20] == pytest.approx(2.0 * 0.8 * ratio, rel=0.03)
    assert planes[2][15, 20] == pytest.approx(2.0 * 0.2 * ratio, rel=0.05)
    with pytest.raises(KasumiInputError, match="unknown sky option"):
        airlight_map(v, 3.0, source="sky", sky=img, sky_options={"north": 1})
    for bad in (
        {"fov_deg": "abc"},
        {"exposure": "x"},
        {"north_offset_deg": [1]},
        {"mirror": "yes"},
        {"reference_zenith_deg": float("nan")},
        {"projection": 3},
        {"cx": True},
    ):
        with pytest.raises(KasumiInputError, match="sky option"):
            airlight_map(v, 3.0, source="sky", sky=img, sky_options=bad)
    # null means "default"
    same, _ = airlight_map(v, 3.0, source="sky", sky=img, sky_options={"exposure": 2.0, "reference_zenith_deg": None})
    np.testing.assert_array_equal(same[0], planes[0])


def test_colour_source_and_errors():
    v = CameraView(width=8, height=6)
    c, info = airlight_map(v, 5.0, source="color", color=(0.5, 0.6, 0.7))
    assert np.allclose(c, [0.5, 0.6, 0.7]) and info["gradient"] is False
    with pytest.raises(KasumiInputError, match="airlight-color"):
        airlight_map(v, 5.0, source="color")
    for bad in ((1, -1, 1), (1e300, 1, 1), (float("nan"), 0, 0), (float("inf"), 0, 0), (2e6, 0, 0)):
        with pytest.raises(KasumiInputError, match=r"--airlight-color \S+: expected a value in \[0, 1e\+06\]"):
            airlight_map(v, 5.0, source="color", color=bad)
    with pytest.raises(KasumiInputError, match="needs 3 numbers"):
        airlight_map(v, 5.0, source="color", color=(1, 1))
    with pytest.raises(KasumiInputError, match="airlight-from"):
        airlight_map(v, 5.0, source="moon")
    with pytest.raises(KasumiInputError, match="--sky"):
        airlight_map(v, 5.0, source="sky")


def _real_sky():
    from pathlib import Path

    for base in (
        Path(__file__).resolve().parents[1] / "sample_scenes" / "sky_photos",
        Path("/work/shared/data/sky_photos"),
    ):
        p = base / "uceeb_20180321085500_11.jpg"
        if p.is_file():
            return p
    pytest.skip("real sky photos not available")


def test_real_fisheye_photo_airlight():
    from core.io.images import read_image

    img = read_image(_real_sky())
    v = CameraView(width=64, height=36, focal_mm=50.0)  # looking north, level
    _planes, info = airlight_map(v, 3.0, source="sky", sky=img.rgb, sky_unusable=img.saturated | img.invalid)
    assert any("circle detected" in n for n in info["notes"])
    mean = np.array(info["mean"])
    assert np.all(np.isfinite(mean)) and np.all(mean > 0)
    assert mean[2] >= mean[0]  # near-horizon daylight sky in Prague: not red


def test_top_run_is_the_running_and_of_each_column():
    """_top_run (one argmin) against the running logical AND it replaced, on random masks (all-True,
    all-False and single-row columns included)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from hypothesis.extra.numpy import arrays

    from core.compositing.airlight import _top_run

    @settings(max_examples=200, deadline=None)
    @given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))))
    def check(mask):
        want = np.logical_and.accumulate(mask, axis=0).sum(axis=0)
        assert _top_run(mask).tolist() == want.tolist()

    check()
    assert _top_run(np.ones((5, 3), bool)).tolist() == [5, 5, 5]
