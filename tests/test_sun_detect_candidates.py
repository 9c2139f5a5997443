"""Sun detection among impostors (issue 11): the sun is the blob with a sun-like aureole (the sky
brightening towards it in every direction), not a larger clipped reflection near the horizon or a
sunlit building; an unsaturated sun in a short exposure is found beside clipped blobs; with place
and time the candidate near the expected sun is taken and the others are reported.

The skies are the Preetham model rendered by core.sky (T 2.5, sun at zenith 50 deg), exposed to an
8-bit sRGB photo; the sun is a clipped disc with a weak glare, the impostors flat clipped shapes
(what a specular reflection on a dome or a white wall records: the sky's own level around them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.estimation import EstimateOptions, estimate_turbidity
from core.fisheye import EquirectCamera, FisheyeCamera
from core.io import SkyImage, srgb_to_linear
from core.sky import render_fisheye_sky
from core.sun.detect import AUREOLE_MIN_FALLOFF, detect_sun

SIZE = 384
CAM = FisheyeCamera.centered(SIZE, SIZE)
SUN = (50.0, 135.0)
YY, XX = np.mgrid[:SIZE, :SIZE].astype(np.float64)


def pixel(zen, az, cam=CAM):
    x, y = cam.direction_to_pixel(math.radians(zen), math.radians(az))
    return float(x), float(y)


def sky(sun=SUN, T=2.5) -> np.ndarray:
    rgb = render_fisheye_sky(CAM, T, math.radians(sun[0]), math.radians(sun[1]), luminance_scale=0.06).astype(
        np.float64
    )
    return rgb / float(np.median(rgb[rgb.sum(axis=2) > 0].mean(axis=1)))  # median sky 1


def with_sun(rgb, x, y, radius=3.0, level=50.0, glare=0.25):
    d = np.hypot(XX - x, YY - y)
    out = rgb + glare * (np.exp(-d / 6.0) + 0.3 * np.exp(-d / 25.0))[..., None]
    out[d <= radius] = level
    return out


def with_disc(rgb, x, y, radius, level=50.0):
    out = rgb.copy()
    out[np.hypot(XX - x, YY - y) <= radius] = level
    return out


def with_square(rgb, x, y, side, level=50.0):
    out = rgb.copy()
    out[int(y - side / 2) : int(y + side / 2), int(x - side / 2) : int(x + side / 2)] = level
    return out


def photo(rgb, exposure) -> SkyImage:
    v = np.clip(rgb * exposure, 0.0, 1.0)
    code = np.rint(255 * np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)).astype(np.uint8)
    return SkyImage(
        srgb_to_linear(code / 255.0).astype(np.float32),
        code.max(axis=2) >= 250,
        np.zeros(code.shape[:2], bool),
        None,
        "",
        False,
        8,
        3,
    )


SX, SY = pixel(*SUN)
LONG, SHORT = 0.12, 0.01  # sky median 12 % and 1 % of full scale


def assert_sun(d, x=SX, y=SY, tol=1.5):
    assert d is not None
    assert math.hypot(d.x - x, d.y - y) < tol, (d.x, d.y, x, y)


def test_clipped_reflection_near_the_horizon_is_not_the_sun():
    rx, ry = pixel(80.0, 300.0)
    img = photo(with_disc(with_sun(sky(), SX, SY), rx, ry, 14.0), LONG)  # 22 times the sun's clipped area
    d = detect_sun(img, CAM)
    assert_sun(d)
    assert d.sunlike and d.aureole >= AUREOLE_MIN_FALLOFF and d.method == "saturated"
    ((_ax, _ay, method, sunlike),) = [a for a in d.alternatives if math.hypot(a[0] - rx, a[1] - ry) < 3]
    assert method == "saturated" and not sunlike


def test_sunlit_building_is_not_the_sun():
    bx, by = pixel(78.0, 220.0)
    d = detect_sun(photo(with_square(with_sun(sky(), SX, SY), bx, by, 30), LONG), CAM)
    assert_sun(d)
    assert any(math.hypot(a[0] - bx, a[1] - by) < 3 and not a[3] for a in d.alternatives)


@pytest.mark.parametrize("impostor", ["reflection", "building"])
def test_unsaturated_sun_of_a_short_exposure_beside_clipped_blobs(impostor):
    base = with_sun(sky(), SX, SY, level=60.0, glare=5.0)  # the sun's disc at 60 % of full scale
    if impostor == "reflection":
        base = with_disc(base, *pixel(80.0, 300.0), 3.0, level=5000.0)
    else:
        base = with_square(base, *pixel(78.0, 220.0), 12, level=5000.0)
    img = photo(base, SHORT)
    assert img.saturated.sum() >= 20 and not img.saturated[int(SY) - 3 : int(SY) + 4, int(SX) - 3 : int(SX) + 4].any()
    d = detect_sun(img, CAM)
    assert_sun(d)
    assert d.method == "peak" and d.sunlike


def test_sun_alone_unchanged_and_flat_disc_still_found():
    d = detect_sun(photo(with_sun(sky(), SX, SY), LONG), CAM)
    assert_sun(d)
    assert d.sunlike and d.alternatives == ()
    # a flat disc on a flat sky (no aureole anywhere) is still the best candidate there is
    flat = np.full((SIZE, SIZE, 3), 0.1)
    d = detect_sun(photo(with_disc(flat, SX, SY, 4.0), 1.0), CAM)
    assert_sun(d)
    assert not d.sunlike


def test_place_and_time_pick_between_two_sunlike_candidates_and_report_them():
    """A reflection with glare of its own looks like a sun; a larger one outscores the sun. Given
    where the sun must be, the estimator takes the disc near it and reports the other."""
    from core.sun.position import solar_position

    lat, lon, when = 34.4686, 135.8206, "2025-11-03T10:00:00+09:00"
    pos = solar_position(when, lat, lon)
    sun = (float(pos.zenith_deg), float(pos.azimuth_deg))
    sx, sy = pixel(*sun)
    rx, ry = pixel(70.0, (sun[1] + 150.0) % 360.0)
    rgb = with_sun(with_sun(sky(sun), sx, sy, radius=3.0), rx, ry, radius=9.0, glare=1.5)
    img = photo(rgb, LONG)
    plain = detect_sun(img, CAM)
    assert math.hypot(plain.x - rx, plain.y - ry) < 2  # without a prior the larger one wins
    r = estimate_turbidity(img, EstimateOptions(latitude=lat, longitude=lon, time=when))
    assert r["sun_source"] == "geo"
    assert math.hypot(r["sun_detected"]["pixel"][0] - sx, r["sun_detected"]["pixel"][1] - sy) < 2
    assert r["sun_disagreement_deg"] < 1.0
    (other,) = r["sun_detected"]["alternatives"]
    assert math.hypot(other["pixel"][0] - rx, other["pixel"][1] - ry) < 2 and other["disagreement_deg"] > 30


def test_disc_across_a_panorama_seam_is_found_whole():
    W, H = 512, 256
    cam = EquirectCamera(W, H)
    rgb = np.full((H, W, 3), 0.2, np.float32)
    yy, xx = np.mgrid[:H, :W]
    for cx in (0.3, 0.3 + W, 0.3 - W):  # centred 0.3 px right of the left edge's first pixel centre
        rgb[np.hypot(xx - cx, yy - 60.0) <= 4.0] = 1.0
    sat = rgb[..., 0] >= 1.0
    d = detect_sun(SkyImage(rgb, sat, np.zeros((H, W), bool)), cam)
    assert d is not None and d.area_px >= 45  # both halves
    assert abs(((d.x + 0.5) % W) - 0.5 - 0.3) < 0.3 and abs(d.y - 60.0) < 0.3


def test_real_photo_skippd_with_a_clipped_building_larger_than_the_sun():
    """The SKIPP'D photo (its sun: a clipped bloom of about 22,000 pixels with an aureole) with a
    clipped 200 x 200 'building' pasted near the rim: the sun stays the sun, the building is a
    candidate without an aureole."""
    from pathlib import Path

    from core.estimation import resolve_camera
    from core.io.images import read_image

    path = Path(__file__).resolve().parents[1] / "sample_scenes" / "sky_photos" / "stanford_skippd_20170520080000.jpg"
    if not path.exists():
        pytest.skip("the SKIPP'D photo is not shipped")
    img = read_image(path)
    cam, _ = resolve_camera(img, EstimateOptions())
    base = detect_sun(img, cam)
    assert base is not None and base.sunlike
    rgb, sat = img.rgb.copy(), img.saturated.copy()
    rgb[1350:1550, 1450:1650] = 1.0
    sat[1350:1550, 1450:1650] = True
    d = detect_sun(SkyImage(rgb, sat, img.invalid), cam)
    assert math.hypot(d.x - base.x, d.y - base.y) < 2.0
    assert any(abs(a[0] - 1549.5) < 3 and abs(a[1] - 1449.5) < 3 and not a[3] for a in d.alternatives)


def test_refined_at_full_resolution_measures_only_the_blob_it_refines(monkeypatch):
    """The estimator finds the sun in a copy reduced by 2 and measures it again at full resolution
    in a window around it (core.sun.detect.refine_detection): clipped specks in that window (sensor
    hot pixels, glints) are not measured, and the refined disc is the one a search of the whole
    full-resolution image finds."""
    import core.sun.detect as D
    from core.estimation.load import work_camera
    from core.estimation.sun import scale_detection
    from core.io.images import reduce_image

    big = 2 * SIZE
    cam = FisheyeCamera.centered(big, big)
    rgb = cv2_resize(sky(), big)
    x, y = pixel(*SUN, cam)
    d = np.hypot(*np.mgrid[:big, :big][::-1].astype(np.float64) - np.array([x, y])[:, None, None])
    rgb = rgb + 0.25 * (np.exp(-d / 12.0) + 0.3 * np.exp(-d / 50.0))[..., None]
    rgb[d <= 6.0] = 50.0
    rng = np.random.default_rng(2)
    for ang, rad in zip(rng.uniform(0, 2 * np.pi, 25), rng.uniform(16, 34, 25), strict=True):  # 2x2 specks around it
        sx, sy = int(x + rad * np.cos(ang)), int(y + rad * np.sin(ang))
        rgb[sy : sy + 2, sx : sx + 2] = 50.0
    img = photo(rgb, LONG)
    whole = detect_sun(img, cam)
    work = reduce_image(img, 2)
    coarse = scale_detection(detect_sun(work, work_camera(cam, work.shape, 2)), cam, 2)
    calls = []
    measure = D._measure_blob
    monkeypatch.setattr(D, "_measure_blob", lambda *a, **k: calls.append(a[3]) or measure(*a, **k))
    refined = D.refine_detection(img, cam, coarse, 2)
    assert_sun(refined, x, y, tol=0.5)
    assert math.hypot(refined.x - whole.x, refined.y - whole.y) < 0.05 and refined.area_px == whole.area_px
    assert len(calls) == 1  # the sun's blob; none of the 25 specks in its window


def cv2_resize(rgb, side):
    import cv2

    return cv2.resize(np.ascontiguousarray(rgb, dtype=np.float32), (side, side), interpolation=cv2.INTER_LINEAR)
