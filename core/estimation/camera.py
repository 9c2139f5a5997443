"""
Stage 2: camera
===============

- :func:`stage_camera`, :func:`resolve_camera`: the camera model of the photo: a fisheye's image
  circle (given or detected in the reduced copy), an equirectangular panorama or a perspective photo.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any, cast

from ..errors import KasumiInputError
from .load import relative_scale, to_image_px, work_image
from .options import EstimateOptions
from .state import Run

if TYPE_CHECKING:
    from ..fisheye import EquirectCamera, PerspectiveCamera
    from ..io.images import SkyImage
    from .state import Camera, Pixels

__all__ = ["resolve_camera", "stage_camera"]


def resolve_camera(
    img: Pixels, options: EstimateOptions, work: SkyImage | None = None
) -> tuple[Camera, dict[str, Any]]:
    """The camera model of a photo: a FisheyeCamera with its circle given or detected
    (centre and/or radius), or an EquirectCamera for ``projection="equirectangular"``.

    The circle is detected in ``work``, a reduced copy of ``img`` (made here when None, as the
    estimator makes it; the result in ``img``'s pixels)."""
    from ..fisheye import FisheyeCamera

    if options.projection == "equirectangular":
        return _panorama_camera(img, options)
    if options.projection == "perspective":
        return _perspective_camera(img, options)
    H, W = img.shape
    info: dict[str, object] = {"source": "given"}
    if options.center is not None and options.radius is not None:
        cx, cy = (float(v) for v in options.center)
        r = float(options.radius)
    else:
        (dcx, dcy, dr), rms, cropped = _detect_circle(img, work)
        cx, cy = (float(v) for v in options.center) if options.center is not None else (dcx, dcy)
        r = float(options.radius) if options.radius is not None else dr
        info = {"source": "detected", "fit_rms_px": rms, "cropped_by_frame": cropped}
    if not (-0.5 * W <= cx <= 1.5 * W and -0.5 * H <= cy <= 1.5 * H):
        raise KasumiInputError(
            f"image-circle centre ({cx:g}, {cy:g}) lies far outside the {W}x{H} image; check --center"
        )
    cam = FisheyeCamera(
        W,
        H,
        cx,
        cy,
        r,
        projection=options.projection,
        fov_deg=float(options.fov_deg),
        north_offset_deg=float(options.north_offset_deg),
        mirror=bool(options.mirror),
    )
    info.update({"cx": cx, "cy": cy, "radius": r})
    return cam, info


def _panorama_camera(img: Pixels, options: EstimateOptions) -> tuple[EquirectCamera, dict[str, Any]]:
    """The :class:`~core.fisheye.EquirectCamera` of a latitude-longitude panorama."""
    from ..fisheye import EquirectCamera

    H, W = img.shape
    cam = EquirectCamera(W, H, north_offset_deg=float(options.north_offset_deg), mirror=bool(options.mirror))
    return cam, {"source": "equirectangular", "width": W, "height": H, "max_zenith_deg": math.degrees(cam.max_zenith)}


def _perspective_camera(img: Pixels, options: EstimateOptions) -> tuple[PerspectiveCamera, dict[str, Any]]:
    """The :class:`~core.fisheye.PerspectiveCamera` of an ordinary photo (focal length, tilt and roll given)."""
    from ..fisheye import PerspectiveCamera

    if options.focal_length_mm is None or options.tilt_deg is None:
        raise KasumiInputError(
            "--projection perspective needs --focal-length MM and --tilt DEG "
            "(the optical axis's angle above the horizon); --sensor-width defaults to 36 mm"
        )
    H, W = img.shape
    cam = PerspectiveCamera(
        W,
        H,
        float(options.focal_length_mm),
        float(options.sensor_width_mm),
        north_offset_deg=float(options.north_offset_deg),
        tilt_deg=float(options.tilt_deg),
        roll_deg=float(options.roll_deg),
        mirror=bool(options.mirror),
    )
    return cam, {
        "source": "perspective",
        "width": W,
        "height": H,
        "focal_px": cam.f_px,
        "hfov_deg": cam.fov_deg,
        "tilt_deg": float(options.tilt_deg),
        "roll_deg": float(options.roll_deg),
    }


def _detect_circle(img: Pixels, work: SkyImage | None) -> tuple[tuple[float, float, float], float, bool]:
    """The image circle (cx, cy, r), its fit RMS and whether the frame crops it, in ``img``'s pixels;
    found in ``work``, the reduced copy of ``img`` (:func:`work_image` when None)."""
    from ..fisheye import detect_image_circle

    work = work_image(cast("SkyImage", img)) if work is None else work  # coded pixels come with their work image
    src, f = work, relative_scale(img, work)
    (cx, cy, r), det = detect_image_circle(src.rgb, return_details=True)
    return (to_image_px(cx, f), to_image_px(cy, f), r * f), det["rms_px"] * f, det["cropped"]


def stage_camera(run: Run) -> Run:
    """The camera model: a fisheye image circle, or a panorama's geometry."""
    run.report(0.15, "finding the image circle")
    camera, circle = resolve_camera(cast("Pixels", run.img), run.opts, work=run.work)  # stage_load ran
    return replace(run, camera=camera, circle=circle)
