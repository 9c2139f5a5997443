"""
Stage 1: load
=============

- :func:`stage_load`: decode the photo (or take the SkyImage or array given).
- :func:`load_photo`: the pixels the samples read and a reduced copy for whole-image work.
- :func:`work_image`, :func:`relative_scale`, :func:`work_camera`, :func:`to_image_px`: the reduced
  copy (:data:`core.io.images.WORK_SIDE`) and how its pixels map to the photo's.
- :func:`check_diagnostics_path`: refuse a bad ``--diagnostics`` path before any work.
"""

from __future__ import annotations

import time as _time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiInputError
from .options import EstimateOptions
from .state import Run

if TYPE_CHECKING:
    from ..io.images import SkyImage
    from .state import Camera, Pixels

__all__ = [
    "check_diagnostics_path",
    "load_photo",
    "relative_scale",
    "stage_load",
    "to_image_px",
    "work_camera",
    "work_image",
]


def load_photo(image_or_path: object, options: EstimateOptions) -> tuple[Pixels, SkyImage, float]:
    """(the pixels the samples read, at the resolution given; a reduced SkyImage for whole-image work
    (:data:`core.io.images.WORK_SIDE`: the image circle, the sun, the diagnostics); seconds).

    A path's 8/16-bit codes are decoded once and linearised only where sampled
    (:func:`core.io.images.read_sky_pixels`)."""
    from ..io.images import WORK_SIDE, SkyImage, read_sky_pixels, reduce_image, reduction_factor

    t0 = _time.perf_counter()
    if isinstance(image_or_path, (str, Path)):
        img, work = read_sky_pixels(
            image_or_path,
            gamma=options.gamma,
            linear=options.linear,
            max_pixels=options.max_pixels,
            work_side=WORK_SIDE,
        )
        return img, work, _time.perf_counter() - t0
    if isinstance(image_or_path, SkyImage):
        img = image_or_path
    else:
        arr = np.asarray(image_or_path)
        if arr.ndim == 2:
            arr = np.repeat(arr[..., None], 3, axis=2)
        if arr.ndim != 3 or arr.shape[2] < 3 or min(arr.shape[:2]) < 16:
            raise KasumiInputError("expected an (H, W, 3) linear RGB image at least 16x16 pixels")
        rgb = np.ascontiguousarray(arr[..., :3], dtype=np.float32)
        finite = np.isfinite(rgb).all(axis=-1)
        invalid = ~finite | (np.where(finite[..., None], rgb, 0) < 0).any(axis=-1)
        rgb = np.where(invalid[..., None], 0.0, rgb).astype(np.float32)
        img = SkyImage(rgb, np.zeros(invalid.shape, bool), invalid, None, "<array>", True, 32, 3)
    H, W = img.shape
    work = reduce_image(img, reduction_factor(W, H, WORK_SIDE))
    return img, work, _time.perf_counter() - t0


def work_image(img: SkyImage) -> SkyImage:
    """The reduced copy of ``img`` the estimator finds the image circle and the sun in
    (:data:`core.io.images.WORK_SIDE`; ``img`` itself when it is small)."""
    from ..io.images import WORK_SIDE, reduce_image, reduction_factor

    H, W = img.shape
    return reduce_image(img, reduction_factor(W, H, WORK_SIDE))


def relative_scale(img: Pixels, work: SkyImage) -> int:
    """How many pixels of ``img`` one pixel of its reduced copy ``work`` spans."""
    return max(1, int(round(img.shape[0] / work.shape[0]))) if work is not img else 1


def work_camera(camera: Camera, work_shape: tuple[int, int], f: int) -> Camera:
    """``camera`` for the image reduced by ``f`` (pixel x there is (x + 0.5) f - 0.5 here)."""
    if f == 1:
        return camera
    h, w = work_shape
    kw: dict[str, Any] = {"width": int(w), "height": int(h)}
    if camera.projection not in ("equirectangular", "perspective"):
        kw.update(cx=(camera.cx + 0.5) / f - 0.5, cy=(camera.cy + 0.5) / f - 0.5, radius=camera.radius / f)
    return replace(camera, **kw)


def to_image_px(v: float, f: int) -> float:
    """A coordinate of the reduced image in the pixels of the image given."""
    return (float(v) + 0.5) * f - 0.5 if f != 1 else float(v)


def check_diagnostics_path(run: Run) -> None:
    if not run.opts.diagnostics:
        return
    from ..io.outputs import check_output_path

    dp = check_output_path(run.opts.diagnostics, run.inputs)
    if dp.suffix.lower() != ".png":
        raise KasumiInputError(f"--diagnostics {dp}: the diagnostics image is a PNG; use a .png path")


def stage_load(run: Run) -> Run:
    """Decode the photo (or take the SkyImage/array given)."""
    run.report(0.0, "reading the photo")
    img, work, decode_s = load_photo(run.source_ref, run.opts)
    if getattr(img, "invalid", None) is not None and cast("SkyImage", img).invalid.all():  # a SkyImage's mask
        raise KasumiInputError("every pixel is NaN, infinite or negative; this is not a usable sky image")
    return replace(run, img=img, work=work, decode_s=decode_s, t_decoded=_time.perf_counter())
