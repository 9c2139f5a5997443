"""
Camera RAW files, decoded linearly
==================================

RAW photos (.dng, .cr2, .cr3, .nef, .arw and every other format LibRaw reads)
are the most faithful sky photos there are: linear, 12-14 bits, no tone
curve. :func:`read_raw` decodes one with rawpy (LibRaw) without any of the
look a raw converter adds:

- demosaiced (AHD), ``gamma=(1, 1)`` (no tone curve), ``no_auto_bright``,
  ``output_bps=16``, ``user_flip=0`` (the sensor's orientation, so pixel
  coordinates are the file's), the camera's as-shot white balance
  (``use_camera_wb``; the daylight multipliers when the file has none), no
  highlight reconstruction (clipped pixels stay clipped and are marked);
- camera RGB -> CIE XYZ with the camera's own matrix (LibRaw's ``rgb_cam``
  from the DNG ColorMatrix or its table of camera matrices, the one
  ``rawpy`` exposes as ``rgb_xyz_matrix``; ``output_color=XYZ``), then XYZ ->
  the working linear RGB (``--colourspace``, sRGB by default) with
  :func:`core.io.images.rgb_to_XYZ_matrix`'s inverse;
- saturated: pixels whose raw value reaches 98 % of the white level in any
  channel (from the un-demosaiced data, so the clipped sun is found).

rawpy is imported only here and only when a RAW file is read: it has no
wheel for every platform (none for Intel macOS); without it a RAW file is
refused in one line (exit 2).

References
----------
- LibRaw 0.21 API (``libraw_output_params_t``), rawpy 0.2x documentation.
- Adobe DNG specification 1.6: ColorMatrix1/2, AsShotNeutral, LinearRaw.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError, one_line

if TYPE_CHECKING:
    from .images import SkyImage

__all__ = ["RAW_EXTENSIONS", "is_raw", "rawpy_available", "read_raw"]

RAW_EXTENSIONS = (
    ".dng",
    ".cr2",
    ".cr3",
    ".crw",
    ".nef",
    ".nrw",
    ".arw",
    ".srf",
    ".sr2",
    ".raf",
    ".orf",
    ".rw2",
    ".pef",
    ".srw",
    ".x3f",
    ".3fr",
    ".fff",
    ".iiq",
    ".mos",
    ".mef",
    ".mrw",
    ".kdc",
    ".dcr",
    ".erf",
    ".raw",
    ".rwl",
)
"""File extensions decoded by LibRaw."""

SATURATION_FRACTION = 0.98
"""A raw value at or above this fraction of the white level (after black subtraction) is clipped."""


def is_raw(path: str | os.PathLike[str]) -> bool:
    """True for a file name with one of :data:`RAW_EXTENSIONS`."""
    return Path(path).suffix.lower() in RAW_EXTENSIONS


def rawpy_available() -> bool:
    try:
        import rawpy  # noqa: F401
    except ImportError:
        return False
    return True


def _rawpy() -> ModuleType:
    try:
        import rawpy
    except ImportError:
        raise KasumiInputError(
            "RAW files need the rawpy package (LibRaw), which is not installed here (it has no Intel-macOS "
            "wheel); pip install rawpy, or convert the RAW to a linear 16-bit TIFF or an EXR"
        ) from None
    return rawpy


def _saturated_mask(raw: Any, shape: tuple[int, ...]) -> NDArray[np.bool_]:  # raw: a rawpy.RawPy (untyped)
    """Pixels at the white level in the mosaic, on the output grid (half-size mosaic upsampled)."""
    import cv2

    vis = raw.raw_image_visible
    black = np.asarray(raw.black_level_per_channel, np.float64).mean()
    white = float(raw.white_level)
    clip: NDArray[np.bool_] = vis.astype(np.float32) >= black + SATURATION_FRACTION * (white - black)
    if vis.ndim == 3:  # linear raw: one plane per channel
        clip = clip.any(axis=2)
    if clip.shape != tuple(shape):
        # 2x2 blocks of the mosaic: clipped when any photosite is
        h2, w2 = clip.shape[0] // 2 * 2, clip.shape[1] // 2 * 2
        blk = clip[:h2, :w2].reshape(h2 // 2, 2, w2 // 2, 2).any(axis=(1, 3)).astype(np.uint8)
        clip = cv2.resize(blk, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST).astype(bool)
    return clip


def read_raw(
    path: str | os.PathLike[str],
    *,
    colourspace: str = "sRGB",
    max_pixels: int | None = None,
    use_camera_wb: bool = True,
) -> SkyImage:
    """Decode a camera RAW file into a linear :class:`core.io.images.SkyImage`.

    Parameters
    ----------
    colourspace : str
        The working RGB (``--colourspace``): XYZ is converted to its primaries.
    max_pixels : int, optional
        Refuse a larger sensor before demosaicing.
    use_camera_wb : bool
        The as-shot white balance (default); False uses LibRaw's daylight multipliers.

    Raises
    ------
    KasumiInputError
        rawpy missing, a file LibRaw cannot read, a sensor over the pixel limit.
    """
    from .colour import rgb_to_XYZ_matrix
    from .files import check_readable
    from .headers import check_max_pixels
    from .images import SkyImage

    p = check_readable(path)
    rawpy = _rawpy()
    limit = check_max_pixels(max_pixels)
    try:
        raw = rawpy.imread(str(p))
    except Exception as exc:  # rawpy.LibRawError and its subclasses, OSError
        why = one_line(exc)
        raise KasumiInputError(f"{p}: LibRaw cannot read it as a camera RAW file ({why})") from None
    with raw:
        h, w = raw.sizes.height, raw.sizes.width
        if h * w > limit:
            raise KasumiInputError(
                f"{p}: the sensor is {w}x{h} ({h * w / 1e6:.1f} Mpx), over the limit of "
                f"{limit / 1e6:.1f} Mpx; raise --max-pixels"
            )
        try:
            xyz = raw.postprocess(
                gamma=(1, 1),
                no_auto_bright=True,
                output_bps=16,
                user_flip=0,
                use_camera_wb=use_camera_wb,
                use_auto_wb=False,
                output_color=rawpy.ColorSpace.XYZ,
                highlight_mode=rawpy.HighlightMode.Clip,
                demosaic_algorithm=rawpy.DemosaicAlgorithm.AHD,
            )
        except Exception as exc:
            why = one_line(exc)
            raise KasumiInputError(f"{p}: LibRaw cannot decode the RAW data ({why})") from None
        saturated = _saturated_mask(raw, xyz.shape[:2])
    m = np.linalg.inv(rgb_to_XYZ_matrix(colourspace)).astype(np.float32)
    flat = xyz.reshape(-1, 3).astype(np.float32) * np.float32(1.0 / 65535.0)
    rgb = (flat @ m.T).reshape(xyz.shape).astype(np.float32)
    invalid = ~np.isfinite(rgb).all(axis=2)
    rgb = np.clip(np.nan_to_num(rgb, nan=0.0), 0.0, None)
    img = SkyImage(rgb, saturated, invalid, None, str(p), True, 16, 3)
    img.notes.append(
        "decoded linearly from camera RAW (LibRaw, camera matrix, "
        + ("as-shot" if use_camera_wb else "daylight")
        + " white balance)"
    )
    if min(img.shape) < 16:
        raise KasumiInputError(
            f"{p}: the image is only {img.shape[1]}x{img.shape[0]} pixels; Kasumi needs at least 16x16"
        )
    return img
