"""
Diagnostics image of a turbidity estimate
=========================================

- :func:`write_diagnostics`: a PNG an artist can read at a glance. Left: the
  photo with the image circle, the clear-sky samples (green), the rejected
  samples (red: cloud, obstacle, flare), the excluded candidates (small grey
  dots), the sun (yellow cross) and its excluded aureole. Right: the
  photo-vs-model residual ln(Y_photo / Y_model) over the sampled dome (red:
  brighter than the fitted clear sky, e.g. cloud; blue: darker, e.g.
  obstacles), with a colour bar. A title line gives T, its 1-sigma, the clear
  fraction and the residual RMS.
- :func:`diverging_colours`: the blue-white-red colour map used.

Drawn with OpenCV (no matplotlib); written atomically.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable, Sequence
    from pathlib import Path

    from numpy.typing import ArrayLike, NDArray

    from ..io.images import SkyImage
    from .fit import RansacResult
    from .sampling import Samples
    from .state import F64, Camera, Mask

    U8 = NDArray[np.uint8]

__all__ = ["RESIDUAL_RANGE", "diverging_colours", "write_diagnostics"]

RESIDUAL_RANGE = 0.3
"""|ln ratio| mapped to full colour on the residual panel."""


def diverging_colours(t: ArrayLike) -> U8:
    """Blue (-1) - white (0) - red (+1) colours, uint8 RGB, shape (..., 3).

    Examples
    --------
    >>> diverging_colours(np.array([-1.0, 0.0, 1.0])).tolist()
    [[40, 70, 200], [245, 245, 245], [200, 40, 40]]
    """
    t = np.clip(np.asarray(t, dtype=np.float64), -1, 1)[..., None]
    white = np.array([245.0, 245.0, 245.0])
    blue = np.array([40.0, 70.0, 200.0])
    red = np.array([200.0, 40.0, 40.0])
    c = np.where(t < 0, white + (blue - white) * (-t), white + (red - white) * t)
    return cast("U8", np.rint(c).astype(np.uint8))


def _srgb8(lin: NDArray[np.floating[Any]]) -> U8:
    x = np.clip(lin, 0.0, 1.0)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return cast("U8", np.rint(x * 255).astype(np.uint8))


def write_diagnostics(
    path: str | os.PathLike[str],
    img: SkyImage,
    camera: Camera,
    samples: Samples,
    used: Mask,
    ransac_result: RansacResult,
    result: dict[str, Any],
    xyz_to_rgb: F64 | None = None,
    *,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    width: int = 640,
    scale: int = 1,
) -> Path:
    """Draw and write the diagnostics PNG; returns the path written.

    Parameters
    ----------
    path : str or Path
        ``.png`` output (refuses to overwrite an input).
    img : SkyImage
    camera : FisheyeCamera
    samples : Samples
        All candidates (with exclusion reasons).
    used : ndarray of bool
        Candidates that entered RANSAC.
    ransac_result : RansacResult
    result : dict
        The estimate (for the title and the sun).
    scale : int
        ``img`` is reduced by this factor from the pixels of ``camera`` and ``samples``.
    """
    import cv2

    from ..errors import KasumiInputError
    from ..io.outputs import check_output_path, write_png

    p = check_output_path(path, inputs)
    if p.suffix.lower() != ".png":
        raise KasumiInputError(f"{p}: the diagnostics image is a PNG; use a .png path")
    H, W = img.rgb.shape[:2]
    s = width / max(H, W)
    w2, h2 = max(1, int(round(W * s))), max(1, int(round(H * s)))
    small = cast("NDArray[np.float32]", cv2.resize(img.rgb, (w2, h2), interpolation=cv2.INTER_AREA))
    s = s / scale  # panel pixels per pixel of the camera's image
    lum_used = samples.luminance[used]
    expo = 0.8 / max(float(np.percentile(lum_used, 95)), 1e-12)
    left = np.ascontiguousarray(_srgb8(small * expo)[..., ::-1])  # BGR for drawing
    saturated = cv2.resize(img.saturated.astype(np.uint8), (w2, h2), interpolation=cv2.INTER_NEAREST).astype(bool)
    right = _residual_panel(small, saturated, camera, samples, used, ransac_result.inliers, result, xyz_to_rgb, s)
    _draw_geometry(left, right, camera, samples, used, ransac_result.inliers, result["sun_pixel"], s)
    _draw_colour_bar(right)
    body = np.concatenate([left, np.full((h2, 6, 3), 255, np.uint8), right], axis=1)
    out = np.concatenate([_title(result, body.shape[1]), body], axis=0)
    return write_png(p, out[..., ::-1].copy(), encode_srgb=False)


def _residual_panel(
    small: NDArray[np.float32],
    saturated: Mask,
    camera: Camera,
    samples: Samples,
    used: Mask,
    inl: Mask,
    result: dict[str, Any],
    xyz_to_rgb: F64 | None,
    s: float,
) -> U8:
    """The right panel (BGR): ln(photo / model) over the dome on the grid of ``small``, offset so the
    clear-sky (inlier) samples average 0; grey where saturated, off the dome or undefined."""
    from ..sky.preetham import angle_between
    from .fit import log_luminance_model

    h2, w2 = small.shape[:2]
    yy, xx = np.mgrid[0:h2, 0:w2].astype(np.float64)
    fx, fy = (xx + 0.5) / s - 0.5, (yy + 0.5) / s - 0.5
    zen, az, inside = camera.pixel_to_direction(fx, fy)
    sz, sa = np.radians(result["sun_zenith_deg"]), np.radians(result["sun_azimuth_deg"])
    dome = inside & (zen <= np.radians(89.0))
    gam = angle_between(zen, az, sz, sa)
    T = result["turbidity"]
    w = np.array([0.2126, 0.7152, 0.0722]) if xyz_to_rgb is None else np.linalg.inv(xyz_to_rgb)[1]
    ylum = small.astype(np.float64) @ w
    with np.errstate(divide="ignore", invalid="ignore"):
        lres = np.log(ylum) - log_luminance_model(T, np.where(dome, zen, 0.0), gam)
    ref = inl if inl.sum() >= 1 else np.ones_like(inl)
    lum_used = samples.luminance[used]
    off = float(
        np.mean(np.log(lum_used[ref]) - log_luminance_model(T, samples.zenith[used][ref], samples.gamma[used][ref]))
    )
    lres = lres - off
    okpix = dome & np.isfinite(lres) & ~saturated
    right = np.full((h2, w2, 3), 30, np.uint8)
    right[okpix] = diverging_colours(lres[okpix] / RESIDUAL_RANGE)[..., ::-1]
    return right


def _draw_geometry(
    left: U8, right: U8, camera: Camera, samples: Samples, used: Mask, inl: Mask, sun_pixel: Sequence[float], s: float
) -> None:
    """The image circle and the sun on both panels, the samples on the left one (in place)."""
    import cv2

    if not hasattr(camera, "sky_mask"):  # a fisheye's image circle (a panorama has none)
        c = (int(round((camera.cx + 0.5) * s - 0.5)), int(round((camera.cy + 0.5) * s - 0.5)))
        for panel in (left, right):
            cv2.circle(panel, c, int(round(camera.radius * s)), (160, 160, 160), 1, cv2.LINE_AA)
    ux, uy = samples.x * s, samples.y * s
    for i in np.flatnonzero(~used):
        if samples.reason[i] != "outside":
            cv2.circle(left, (int(ux[i]), int(uy[i])), 1, (150, 150, 150), -1)
    idx_used = np.flatnonzero(used)
    for k, i in enumerate(idx_used):
        pt = (int(round(ux[i])), int(round(uy[i])))
        if inl[k]:
            cv2.circle(left, pt, 3, (60, 220, 60), -1, cv2.LINE_AA)
        else:
            cv2.line(left, (pt[0] - 3, pt[1] - 3), (pt[0] + 3, pt[1] + 3), (40, 40, 230), 2)
            cv2.line(left, (pt[0] - 3, pt[1] + 3), (pt[0] + 3, pt[1] - 3), (40, 40, 230), 2)
    spx, spy = sun_pixel
    sp = (int(round((spx + 0.5) * s - 0.5)), int(round((spy + 0.5) * s - 0.5)))
    for panel in (left, right):
        cv2.drawMarker(panel, sp, (0, 230, 255), cv2.MARKER_CROSS, 22, 2)
        cv2.circle(panel, sp, 9, (0, 230, 255), 1, cv2.LINE_AA)


def _draw_colour_bar(right: U8) -> None:
    """The residual's colour bar at the bottom of the right panel (in place), when it fits."""
    import cv2

    h2, w2 = right.shape[:2]
    bar = diverging_colours(np.linspace(-1, 1, 200))[None, :, ::-1].repeat(10, axis=0)
    by = h2 - 24
    bx = max(0, (w2 - 200) // 2)
    if by > 10 and w2 >= 200:
        right[by : by + 10, bx : bx + 200] = bar
        for txt, x in ((f"-{RESIDUAL_RANGE:g}", bx - 34), ("0", bx + 96), (f"+{RESIDUAL_RANGE:g}", bx + 204)):
            cv2.putText(
                right, txt, (max(0, x), by + 9), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (230, 230, 230), 1, cv2.LINE_AA
            )
        cv2.putText(
            right,
            "ln(photo / model)",
            (bx + 45, by - 4),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (230, 230, 230),
            1,
            cv2.LINE_AA,
        )


def _title(result: dict[str, Any], width: int) -> U8:
    """The white header (BGR): T, sigma, clear-sky fraction, RMS and the sun's source; the legend."""
    import cv2

    head = np.full((52, width, 3), 255, np.uint8)
    title = (
        f"T = {result['turbidity']:.3f} +- {result['turbidity_sigma']:.3f}   "
        f"clear sky {100 * result['inlier_fraction']:.0f} % of "
        f"{result['samples_used']} samples   RMS {result['residual_rms']:.3f}   sun: {result['sun_source']}"
    )
    cv2.putText(head, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    legend = "green: clear sky (inlier)   red x: rejected (cloud/obstacle)   grey: excluded   yellow: sun"
    cv2.putText(head, legend, (8, 42), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (60, 60, 60), 1, cv2.LINE_AA)
    return head
