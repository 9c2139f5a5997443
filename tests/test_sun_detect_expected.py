"""With place and time, the sun detector picks the candidate near the expected sun over a
brighter-scoring reflection (issue 11)."""

import math

import numpy as np

from core.fisheye import FisheyeCamera
from core.io.images import SkyImage
from core.sun.detect import detect_sun


def _two_discs():
    n = 201
    rgb = np.full((n, n, 3), 0.2, np.float32)
    yy, xx = np.mgrid[:n, :n]
    big = (xx - 60) ** 2 + (yy - 100) ** 2 <= 7**2  # a large clipped reflection
    small = (xx - 140) ** 2 + (yy - 70) ** 2 <= 4**2  # the sun
    for m in (big, small):
        rgb[m] = 1.0
    return SkyImage(rgb=rgb, saturated=big | small, invalid=np.zeros((n, n), bool)), FisheyeCamera.centered(n, n)


def test_expected_sun_picks_the_nearer_candidate():
    img, cam = _two_discs()
    plain = detect_sun(img, cam)
    assert plain is not None and abs(plain.x - 60) < 1.5  # the biggest blob wins without a prior
    z, a, _ = cam.pixel_to_direction(140.0, 70.0)
    picked = detect_sun(img, cam, expected=(float(z), float(a)))
    assert picked is not None and math.hypot(picked.x - 140, picked.y - 70) < 1.5


def test_expected_far_from_every_candidate_keeps_the_best():
    img, cam = _two_discs()
    z, a, _ = cam.pixel_to_direction(62.0, 100.0)
    picked = detect_sun(img, cam, expected=(float(z), float(a)))
    assert abs(picked.x - 60) < 1.5
