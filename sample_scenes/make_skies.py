"""
Sample fisheye sky photos
=========================

Generates the demo's sky photos: upward 180-degree equidistant fisheye
pictures of the Preetham sky (``core.sky.preetham.render_fisheye_sky``) at the
paper's turbidities T = 2.10, 2.94 and 4.36, with the sun where it is over
Asuka at the scene's date and time, and made to look like a camera took them:

- a saturated sun disc with a small bloom (a real sensor clips the sun);
- procedural cumulus clouds over about 20 % of the visible sky (white tops,
  greyer bases) -- the estimator must treat them as RANSAC outliers;
- a low, dark ring of hills and trees below 2 degrees of elevation;
- one exposure per photo (fixed by the clear sky's brightness, as an auto
  exposure would), sRGB-encoded and saved as 8-bit JPEG (quality 95).

Orientation follows docs/architecture.md: north is image-up, east image-left
(``north_offset_deg = 0``, no mirror), inscribed image circle.

Public functions: :func:`cloud_field`, :func:`make_sky`, :func:`write_skies`,
:func:`main`. Command line::

    .venv/bin/python sample_scenes/make_skies.py --out DIR --sun-zenith Z --sun-azimuth A [--size 1024]

References
----------
- A. J. Preetham, P. Shirley, B. Smits, "A practical analytic model for
  daylight", SIGGRAPH 1999 (the model, via ``core.sky.preetham``).
- C. Morales, T. Oishi, K. Ikeuchi, "Turbidity-based aerial perspective
  rendering for mixed reality" (the turbidities of Figure 1).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

__all__ = ["CLOUD_COVER", "PAPER_TURBIDITIES", "cloud_field", "main", "make_sky", "write_skies"]

PAPER_TURBIDITIES = (2.10, 2.94, 4.36)
"""The turbidities of the paper's Figure 1 (panels 2-4)."""

CLOUD_COVER = 0.20
"""Fraction of the visible sky (above 2 degrees elevation) covered by cloud;
inside the 15-35 % band for which issue 2 promises |dT| <= 0.3."""

SKY_SIZE = 1024
"""Default photo size (square, inscribed circle)."""

SUN_CORE_DEG = 0.9
"""Angular radius of the clipped sun blob (disc plus the bloom a sensor adds)."""


def cloud_field(size: int, seed: int) -> np.ndarray:
    """A smooth random field in [0, 1] (sum of blurred noise octaves).

    Parameters
    ----------
    size : int
        Width and height in pixels.
    seed : int

    Returns
    -------
    ndarray, (size, size) float32
    """
    import cv2

    rng = np.random.default_rng(seed)
    acc = np.zeros((size, size), np.float32)
    for cells, weight in ((6, 1.0), (12, 0.5), (24, 0.25), (48, 0.125)):
        small = rng.standard_normal((cells, cells)).astype(np.float32)
        acc += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    acc -= acc.min()
    return acc / max(float(acc.max()), 1e-6)


def make_sky(
    turbidity: float,
    sun_zenith_deg: float,
    sun_azimuth_deg: float,
    *,
    size: int = SKY_SIZE,
    cloud_cover: float = CLOUD_COVER,
    seed: int = 0,
) -> tuple[np.ndarray, dict]:
    """Render one camera-like fisheye sky photo.

    Returns
    -------
    srgb8 : ndarray, (size, size, 3) uint8
        The photo (sRGB-encoded RGB).
    info : dict
        Ground truth: turbidity, sun angles and pixel, cloud fraction, exposure.
    """
    from core.fisheye import FisheyeCamera
    from core.sky.preetham import angle_between, render_fisheye_sky

    cam = FisheyeCamera.centered(size, size)
    sz, sa = np.radians(sun_zenith_deg), np.radians(sun_azimuth_deg)
    sky = render_fisheye_sky(cam, float(turbidity), float(sz), float(sa)).astype(np.float64)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    zen, az, inside = cam.pixel_to_direction(xx, yy)
    gamma = angle_between(zen, az, sz, sa)
    elev_deg = 90.0 - np.degrees(zen)
    visible = inside & (elev_deg > 0.0)

    # exposure: an auto-exposure keeps the clear sky below clipping; put its
    # 99th percentile (outside the sun's 10-degree aureole) at 80 % of full scale
    clear_lum = sky.max(axis=-1)[visible & (gamma > np.radians(10.0))]
    exposure = 0.80 / float(np.percentile(clear_lum, 99.0))
    img = sky * exposure

    # clouds: thresholded smooth noise, soft edges, white tops and grey bases
    field = cloud_field(size, seed)
    sky_mask = visible & (elev_deg > 2.0)
    thr = float(np.quantile(field[sky_mask], 1.0 - 1.25 * cloud_cover))  # soft edges count partly
    soft = 0.04
    alpha = np.clip((field - thr) / soft, 0.0, 1.0)
    alpha = alpha * alpha * (3 - 2 * alpha) * sky_mask
    shade = np.clip((field - thr) / (1.0 - thr + 1e-6), 0.0, 1.0)  # thicker = darker base
    base_lum = 0.88 * (1.0 - 0.35 * shade)
    cloud_rgb = base_lum[..., None] * np.array([1.0, 0.985, 0.96])
    img = img * (1 - alpha[..., None]) + cloud_rgb * alpha[..., None]

    # sun: clipped core and a small bloom (not part of the sky model; the
    # estimator masks the aureole)
    g_deg = np.degrees(gamma)
    img += (8.0 * (g_deg < SUN_CORE_DEG) + 0.6 * np.exp(-np.maximum(g_deg - SUN_CORE_DEG, 0) / 0.6))[
        ..., None
    ] * visible[..., None]

    # a low ring of hills and trees (obstacles below 2 degrees elevation)
    rng = np.random.default_rng(seed + 1)
    phases = rng.uniform(0, 2 * np.pi, 3)
    ridge = (
        0.9 + 0.5 * np.sin(3 * az + phases[0]) + 0.3 * np.sin(7 * az + phases[1]) + 0.2 * np.sin(17 * az + phases[2])
    )
    ground = inside & (elev_deg < ridge)
    img[ground] = np.array([0.020, 0.028, 0.015])
    img[~inside] = 0.0

    x = np.clip(img, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    out = np.round(srgb * 255).astype(np.uint8)
    sx, sy = cam.direction_to_pixel(sz, sa)
    info = {
        "turbidity": float(turbidity),
        "sun_zenith_deg": float(sun_zenith_deg),
        "sun_azimuth_deg": float(sun_azimuth_deg),
        "sun_pixel": [round(float(sx), 2), round(float(sy), 2)],
        "cloud_fraction": round(float(alpha[sky_mask].mean()), 4),
        "exposure": exposure,
        "size": size,
        "projection": "equidistant",
        "fov_deg": 180.0,
        "north_offset_deg": 0.0,
        "mirror": False,
        "seed": seed,
    }
    return out, info


def write_skies(
    out_dir,
    sun_zenith_deg: float,
    sun_azimuth_deg: float,
    *,
    size: int = SKY_SIZE,
    turbidities=PAPER_TURBIDITIES,
    cloud_cover: float = CLOUD_COVER,
) -> list[dict]:
    """Write ``sky_T<T>.jpg`` for each turbidity plus ``skies.json`` (ground truth).

    The cloud pattern differs per photo (seed per T), like photos taken on
    different days."""
    import cv2

    from core.io import write_bytes_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    for i, t in enumerate(turbidities):
        img, info = make_sky(t, sun_zenith_deg, sun_azimuth_deg, size=size, cloud_cover=cloud_cover, seed=11 + i)
        path = out / f"sky_T{t:.2f}.jpg"
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 95])
        if not ok:  # pragma: no cover
            raise RuntimeError(f"{path}: JPEG encoding failed")
        write_bytes_atomic(path, buf.tobytes())
        info["file"] = path.name
        records.append(info)
    write_bytes_atomic(out / "skies.json", json.dumps({"skies": records}, indent=1).encode())
    return records


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Generate the demo's fisheye sky photos (Preetham, clouds, sun).")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--sun-zenith", type=float, required=True, help="degrees")
    p.add_argument("--sun-azimuth", type=float, required=True, help="degrees from north towards east")
    p.add_argument("--size", type=int, default=SKY_SIZE)
    p.add_argument("--cloud-cover", type=float, default=CLOUD_COVER)
    p.add_argument("--turbidity", type=float, nargs="+", default=list(PAPER_TURBIDITIES))
    a = p.parse_args(argv)
    if not 0.0 < a.sun_zenith < 89.0:
        p.error("--sun-zenith must be in (0, 89) degrees")
    if a.size < 64:
        p.error("--size must be >= 64")
    recs = write_skies(
        a.out, a.sun_zenith, a.sun_azimuth, size=a.size, turbidities=a.turbidity, cloud_cover=a.cloud_cover
    )
    for r in recs:
        print(f"{a.out}/{r['file']}: T = {r['turbidity']:.2f}, clouds {100 * r['cloud_fraction']:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
