"""
Sky photo input: brackets, RAW, camera responses, vignetting -> one linear SkyImage
===================================================================================

The step before the estimate that every interface shares (``kasumi estimate`` today; batch and
the sidebar through the same EstimateOptions fields). It lives beside the estimate, not in
:mod:`core.io`, as it hands on EstimateOptions and finds the image circle as the estimator does.

- :func:`load_sky`: the photo(s) of one sky and the photo-input options
  (``--exposures``, ``--save-hdr``, ``--response``, ``--vignetting``,
  ``--lens``, ``--focal-length``, ``--aperture``) -> the SkyImage to estimate
  on, the EstimateOptions for it (pixel options moved to its pixels, the
  photo-input fields cleared), the scale and what was done. Several photos
  are an exposure bracket (:func:`core.io.hdr.load_bracket`, decoded reduced
  to the resolution the estimate needs unless ``--save-hdr`` keeps the full
  size); a RAW file is decoded linearly (:func:`core.io.raw.read_raw`); an
  8-bit photo through ``--response``; then the vignetting is divided out
  (:mod:`core.io.vignetting`).
- :func:`scaled_options`, :func:`unscale_result`: pixel positions between the
  photos' pixels and the (reduced) merged image's (OpenCV's convention, pixel
  centers at integers: ``x_small = (x + 0.5) / s - 0.5``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, cast

from ..errors import KasumiInputError

if TYPE_CHECKING:
    import os
    from collections.abc import Sequence

    import numpy as np
    from numpy.typing import NDArray

    from ..io.images import SkyImage
    from .options import EstimateOptions

    PathArg = str | os.PathLike[str]

__all__ = ["PHOTO_INPUT_FIELDS", "load_sky", "scaled_options", "unscale_result"]

_PIXEL_KEYS = ("center", "radius", "sun_pixel")


def scaled_options(opts: EstimateOptions, scale: float) -> EstimateOptions:
    """EstimateOptions with the pixel options moved from the photos' pixels to the merged image's."""
    import dataclasses

    if scale == 1.0:
        return opts
    s = 1.0 / scale
    kw: dict[str, Any] = {}
    if opts.center is not None:
        kw["center"] = tuple((float(v) + 0.5) * s - 0.5 for v in opts.center)
    if opts.radius is not None:
        kw["radius"] = float(opts.radius) * s
    if opts.sun_pixel is not None:
        kw["sun_pixel"] = tuple((float(v) + 0.5) * s - 0.5 for v in opts.sun_pixel)
    return dataclasses.replace(opts, **kw) if kw else opts


def unscale_result(r: dict[str, Any], scale: float) -> dict[str, Any]:
    """Pixel positions of a result on the merged image -> the photos' own pixels."""
    if scale == 1.0:
        return r

    def pt(v: float) -> float:
        return (float(v) + 0.5) * scale - 0.5

    if r.get("sun_pixel") is not None:
        r["sun_pixel"] = [pt(v) for v in r["sun_pixel"]]
    det = r.get("sun_detected")
    if isinstance(det, dict):  # the disc found and the other candidates, on the merge
        for rec in [det, *(det.get("alternatives") or [])]:
            if rec.get("pixel") is not None:
                rec["pixel"] = [pt(v) for v in rec["pixel"]]
    c = r.get("circle")
    if isinstance(c, dict):
        for k in ("cx", "cy"):
            if c.get(k) is not None:
                c[k] = pt(c[k])
        for k in ("radius", "fit_rms_px"):
            if c.get(k) is not None:
                c[k] = float(c[k]) * scale
    if r.get("sample_points"):
        r["sample_points"] = [[pt(x), pt(y), i] for x, y, i in r["sample_points"]]
    return r


def _circle(img: SkyImage, opts: EstimateOptions) -> tuple[tuple[float, float], float]:
    """Where r = 1 for ``--vignetting``: a fisheye's image circle (given, else detected as the estimator
    does); for a panorama or a perspective photo, the half-diagonal around the image center."""
    from .camera import resolve_camera

    H, W = img.rgb.shape[:2]
    if opts.projection in ("equirectangular", "perspective"):
        return ((W - 1) / 2.0, (H - 1) / 2.0), 0.5 * math.hypot(W, H)
    _, info = resolve_camera(img, opts)
    return (info["cx"], info["cy"]), info["radius"]


PHOTO_INPUT_FIELDS = ("exposures", "save_hdr", "response", "vignetting", "lens", "aperture")
"""EstimateOptions fields :func:`load_sky` consumes (cleared on the options it hands on, so the
estimator never applies them a second time); ``focal_length_mm`` stays (perspective photos)."""


def load_sky(
    paths: Sequence[PathArg],
    opts: EstimateOptions,
    *,
    exposures: Sequence[float] | None = None,
    save_hdr: str | None = None,
    response: str | None = None,
    vignetting: Sequence[float] | None = None,
    lens: str | None = None,
    focal_length_mm: float | None = None,
    aperture: float | None = None,
) -> tuple[SkyImage, EstimateOptions, float, dict[str, Any]]:
    """The photo(s) of one sky -> (SkyImage, EstimateOptions for it, scale, info dict).

    Each photo-input keyword not given is taken from the EstimateOptions field of the same name
    (so ``load_sky(paths, options)`` serves the batch script and the sidebar as well). ``scale``
    is the photos' width over the image's (1 unless a bracket was decoded reduced); ``info`` holds
    the bracket's exposures, where they and the response came from, the photos left out, the
    vignetting correction and ``load_seconds``.

    Raises
    ------
    KasumiInputError
        Unreadable photos, options that do not fit the input (one line, exit 2).
    """
    import time

    from ..io import hdr

    t0 = time.perf_counter()
    given: dict[str, Any] = {
        "exposures": exposures,
        "save_hdr": save_hdr,
        "response": response,
        "vignetting": vignetting,
    }
    given |= {"lens": lens, "focal_length_mm": focal_length_mm, "aperture": aperture}
    kw = {k: v if v is not None else getattr(opts, k, None) for k, v in given.items()}
    paths = [str(x) for x in paths]
    if kw["aperture"] and not kw["lens"]:
        raise KasumiInputError("--aperture chooses the lens profile's vignetting; give --lens too")
    curve = hdr.load_response(kw["response"]) if kw["response"] else None
    if len(paths) > 1:
        img, info, scale = _read_bracket(paths, opts, kw["exposures"], kw["save_hdr"], curve)
    else:
        img, info, scale = _read_one(paths[0], opts, kw["exposures"], kw["save_hdr"], curve), {}, 1.0
    eopts = scaled_options(opts, scale)
    done: dict[str, Any] = {k: None for k in PHOTO_INPUT_FIELDS if getattr(eopts, k, None) is not None}
    if done:
        import dataclasses

        eopts = dataclasses.replace(eopts, **done)
    _correct_vignetting(img, eopts, paths[0], kw, info)
    if kw["save_hdr"]:
        hdr.save_hdr(kw["save_hdr"], img, inputs=paths)
        info["saved_hdr"] = str(kw["save_hdr"])
    info["load_seconds"] = time.perf_counter() - t0
    return img, eopts, scale, info


def _read_bracket(
    paths: Sequence[PathArg],
    opts: EstimateOptions,
    exposures: Sequence[float] | None,
    save_hdr: str | None,
    curve: NDArray[np.float32] | None,
) -> tuple[SkyImage, dict[str, Any], float]:
    """(the merged SkyImage, the bracket's info, its scale) of an exposure bracket."""
    from ..io import hdr
    from ..io.raw import is_raw

    if any(is_raw(x) for x in paths):
        raise KasumiInputError(
            "a bracket cannot hold camera RAW files: a RAW file is linear already; estimate "
            "the best-exposed RAW on its own (or merge them into an EXR elsewhere)"
        )
    if save_hdr:
        hdr.check_output_path_for_hdr(save_hdr, paths)
    img, info = hdr.load_bracket(
        paths,
        exposures=exposures,
        response=curve,
        gamma=opts.gamma,
        linear=opts.linear,
        work_side=None if save_hdr else hdr.WORK_SIDE,
        max_pixels=opts.max_pixels,
    )
    info.pop("curve", None)
    return img, info, info["scale"]


def _read_one(
    path: PathArg,
    opts: EstimateOptions,
    exposures: Sequence[float] | None,
    save_hdr: str | None,
    curve: NDArray[np.float32] | None,
) -> SkyImage:
    """The SkyImage of a single photo (RAW decoded linearly, an 8-bit photo through ``curve``)."""
    from ..io.images import read_image
    from ..io.raw import is_raw, read_raw

    if exposures:
        raise KasumiInputError("--exposures is for a bracket of several photos; give each photo's exposure")
    if save_hdr:
        raise KasumiInputError("--save-hdr writes the HDR merged from several photos; give the whole bracket")
    if is_raw(path):
        if curve is not None or opts.gamma is not None or opts.linear:
            raise KasumiInputError(
                "a camera RAW file is decoded linearly; --response, --gamma and --linear are for 8/16-bit photos"
            )
        return read_raw(path, colourspace=opts.colourspace, max_pixels=opts.max_pixels)
    img = read_image(path, gamma=opts.gamma, linear=opts.linear, max_pixels=opts.max_pixels, response=curve)
    if curve is not None and img.is_hdr:
        raise KasumiInputError(f"{path}: --response linearizes 8-bit photos; an EXR/HDR is linear already")
    return img


def _correct_vignetting(
    img: SkyImage, eopts: EstimateOptions, first_path: PathArg, kw: dict[str, Any], info: dict[str, Any]
) -> None:
    """Divide out ``--vignetting`` and/or the ``--lens`` profile (in place), noting them in ``info``."""
    if kw["vignetting"]:
        from ..io.vignetting import correct_polynomial

        center, radius = _circle(img, eopts)
        correct_polynomial(img, kw["vignetting"], center, radius)
        info["vignetting"] = list(kw["vignetting"])
    if kw["lens"]:
        from ..io.exif import read_exif
        from ..io.vignetting import correct_lens_profile

        tags = read_exif(first_path)
        f = kw["focal_length_mm"] or tags.get("focal_length_mm")
        a = kw["aperture"] or tags.get("f_number")
        # read_exif keeps these two tags only as positive numbers
        correct_lens_profile(img, kw["lens"], cast("float | None", f), cast("float | None", a))
        info["lens"] = img.notes[-1].split("lensfun ", 1)[-1]
