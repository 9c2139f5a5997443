"""
Image input
===========

Reads every image a Kasumi user hands in (the colour, EXR and output functions are
:mod:`.colour`'s, :mod:`.exr`'s and :mod:`.outputs`'; :mod:`core.io` gathers them all).

- :func:`read_image`: any sky or background photo -> linear float32 RGB plus
  masks of saturated and invalid pixels.
- Every read first checks the header against the pixel limit (``max_pixels``,
  ``--max-pixels``; :func:`core.io.headers.check_image_size`), so an image
  claiming a huge size is refused before any pixel buffer is allocated.
- :func:`read_sky_pixels`: a sky photo for the estimator: its full-resolution pixels
  (:class:`CodedPixels` for 8/16-bit photos: decoded once, linearised only where read) and a
  copy reduced to :data:`WORK_SIDE` (:func:`reduce_image`, :func:`reduction_factor`);
  ``read_image(..., work_side=)`` decodes a JPEG reduced by libjpeg's DCT scaling.
- :func:`imdecode`, :func:`check_jpeg_complete`: OpenCV's decode with one-line errors; a
  truncated JPEG refused (also used by :mod:`core.io.hdr`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import KasumiInputError
from ..threads import in_halves
from .colour import INTEGER_BITS, any_channel, decode_lut, max_channel
from .exr import exr_layer_rgba, read_exr_stored
from .files import c_stderr_silenced, check_readable
from .headers import ImageHeader, check_image_size

__all__ = [
    "HDR_EXTENSIONS",
    "LDR_EXTENSIONS",
    "WORK_SIDE",
    "CodedPixels",
    "SkyImage",
    "check_jpeg_complete",
    "imdecode",
    "read_image",
    "read_sky_pixels",
    "reduce_image",
    "reduction_factor",
]


LDR_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
"""Integer-coded formats, decoded with OpenCV (8 or 16 bit)."""


HDR_EXTENSIONS = (".exr", ".hdr", ".pic")
"""Linear floating-point formats."""


SATURATION_FRACTION = 0.98
"""An integer pixel whose largest channel reaches this fraction of full scale
is treated as saturated (JPEG ringing keeps a clipped sun a few codes below
the maximum)."""


Decoded = NDArray[np.integer[Any] | np.floating[Any]]
"""Pixels as OpenCV decodes them: uint8/uint16 codes, float32 for a Radiance HDR or a float TIFF."""


WORK_SIDE = 512
"""The shorter side an estimate needs (``read_image(..., work_side=WORK_SIDE)``): the estimator
box-averages a few thousand sample points over the sky, about one pixel of a 256-pixel-radius
image each (:func:`core.estimation.sampling.patch_half_size`), so a 512-pixel sky measures as a
2048-pixel one does (the bracket merge, :data:`core.io.hdr.WORK_SIDE`, decodes at the same size)."""


@dataclass
class SkyImage:
    """A decoded image in linear light.

    Attributes
    ----------
    rgb : ndarray, (H, W, 3) float32
        Linear RGB (relative; exposure is unknown).
    saturated : ndarray, (H, W) bool
        Pixels clipped by the sensor or the encoding.
    invalid : ndarray, (H, W) bool
        NaN, infinite or negative pixels (never used for measurement).
    alpha : ndarray or None
        Alpha channel when the file has one.
    path : str
    is_hdr : bool
        True for floating-point formats.
    bit_depth : int
        8 or 16 for integer images, 16 or 32 for EXR/HDR.
    channels_in_file : int
        1 for grey-scale files (replicated to RGB here).
    scale : int
        The stored image is ``scale`` times larger in each direction (1: decoded at full size;
        :func:`reduce_image`, ``read_image(..., work_side=)``). Pixel (x, y) here covers the
        stored pixels around ``((x + 0.5) * scale - 0.5, (y + 0.5) * scale - 0.5)``.
    """

    rgb: NDArray[np.float32]
    saturated: NDArray[np.bool_]
    invalid: NDArray[np.bool_]
    alpha: NDArray[np.float32] | None = None
    path: str = ""
    is_hdr: bool = False
    bit_depth: int = 8
    channels_in_file: int = 3
    notes: list[str] = field(default_factory=list)
    scale: int = 1

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[0], self.rgb.shape[1]

    def window(self, y0: int, y1: int, cols: ArrayLike) -> SkyImage:
        """Rows [y0, y1) and the columns ``cols`` (any indices, e.g. wrapped around a panorama)."""
        cols = np.asarray(cols, dtype=np.intp)
        sl = slice(int(y0), int(y1))
        return SkyImage(
            np.ascontiguousarray(self.rgb[sl][:, cols]),
            self.saturated[sl][:, cols],
            self.invalid[sl][:, cols],
            None,
            self.path,
            self.is_hdr,
            self.bit_depth,
            self.channels_in_file,
        )


def read_image(
    path: str | os.PathLike[str],
    *,
    gamma: float | None = None,
    linear: bool = False,
    layer: str | None = None,
    max_pixels: int | None = None,
    response: ArrayLike | None = None,
    work_side: int | None = None,
) -> SkyImage:
    """Read a photo or render into linear float32 RGB.

    Parameters
    ----------
    path : path-like
        OpenEXR (half/float, any layer layout Blender writes), Radiance HDR,
        or 8/16-bit PNG, JPEG, TIFF, BMP, WebP (colour or grey-scale).
    gamma : float, optional
        Decode integer images as ``linear = code ** gamma`` instead of sRGB.
    linear : bool
        Integer images are already linear (no decoding, only scaling to 1).
    layer : str, optional
        EXR layer to read (default: Combined / Image / plain RGB).
    max_pixels : int, optional
        The pixel limit (``--max-pixels``, default
        :data:`core.options.MAX_PIXELS_DEFAULT`): the header is read first
        and a larger image refused before anything is decoded.
    response : ndarray (256, 3), optional
        A camera's inverse response (code -> linear, per R, G, B channel;
        :func:`core.io.hdr.load_response`, ``--response``) that decodes
        8-bit images instead of the sRGB curve.
    work_side : int, optional
        Decode reduced by 2, 4 or 8 while the shorter side stays at least this
        many pixels (:func:`reduction_factor`): a JPEG by libjpeg's DCT scaling
        (a fraction of the full decode's time), any other file decoded whole
        and reduced by :func:`reduce_image`. ``SkyImage.scale`` says by how much.

    Returns
    -------
    SkyImage

    Raises
    ------
    KasumiInputError
        Missing, empty, truncated or undecodable file, an unsupported format,
        an image over the pixel limit or too small to use.

    Notes
    -----
    Saturation is detected on the *encoded* values (before decoding): an
    integer pixel is saturated when its largest channel reaches
    :data:`SATURATION_FRACTION` of full scale. Float images have no clipping
    level, so only NaN/inf/negative pixels are flagged (as ``invalid``).
    """
    if gamma is not None and linear:
        raise KasumiInputError("give either --gamma or --linear, not both")
    if response is not None and (gamma is not None or linear):
        raise KasumiInputError("give either --response or --gamma/--linear, not both")
    if gamma is not None and not (0.1 <= float(gamma) <= 10.0):
        raise KasumiInputError(f"--gamma {gamma}: expected a value between 0.1 and 10 (sRGB is about 2.2)")
    p = check_readable(path)
    ext = p.suffix.lower()
    notes: list[str] = []
    if ext == ".exr":
        img = _read_exr_image(p, layer, max_pixels)
        factor = reduction_factor(img.shape[1], img.shape[0], work_side)
    else:
        codes, alpha_raw, n_in, done, factor = _read_codes(p, max_pixels, notes, work_side)
        img = _codes_image(codes, alpha_raw, n_in, p, gamma, linear, response, done)
    if factor > 1:
        img = reduce_image(img, factor)
    if min(img.shape) < 16:
        raise KasumiInputError(
            f"{p}: the image is only {img.shape[1]}x{img.shape[0]} pixels; "
            "Kasumi needs at least 16x16 (a sky photo should be hundreds of pixels across)"
        )
    img.notes.extend(notes)
    return img


@dataclass
class CodedPixels:
    """A photo's integer codes as decoded, linearised only where they are read.

    What the estimator samples at the photo's full resolution without converting
    every pixel to float: :meth:`read` returns the linear RGB (the same values as
    :func:`read_image`), clipping and validity of the pixels asked for.

    Attributes
    ----------
    codes : ndarray (H, W, C) uint8/uint16
        C = 3 (BGR, as OpenCV decodes) or 1 (grey).
    lut : ndarray (2**bits,) float32
        Code -> linear value.
    clip : float
        A pixel whose largest channel reaches this code is saturated (:data:`SATURATION_FRACTION`).
    """

    codes: NDArray[np.unsignedinteger[Any]]
    lut: NDArray[np.float32]
    clip: float
    path: str = ""
    bit_depth: int = 8
    channels_in_file: int = 3
    is_hdr: bool = False
    scale: int = 1
    notes: list[str] = field(default_factory=list)

    @property
    def shape(self) -> tuple[int, int]:
        return self.codes.shape[0], self.codes.shape[1]

    def window(self, y0: int, y1: int, cols: ArrayLike) -> SkyImage:
        """Rows [y0, y1) and the columns ``cols`` (any indices, e.g. wrapped around a panorama) as a SkyImage."""
        cols = np.asarray(cols, dtype=np.intp)
        c = self.codes[int(y0) : int(y1)]
        contiguous = len(cols) and cols[-1] - cols[0] + 1 == len(cols) and (np.diff(cols) == 1).all()
        c = np.ascontiguousarray(c[:, cols[0] : cols[-1] + 1] if contiguous else c[:, cols])
        peak = max_channel(c)
        return SkyImage(
            self._linear_rgb(c),
            peak >= self.clip,
            np.zeros(peak.shape, bool),
            None,
            self.path,
            False,
            self.bit_depth,
            self.channels_in_file,
        )

    def read(
        self, ys: NDArray[np.integer[Any]], xs: NDArray[np.integer[Any]]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_]]:
        """(linear RGB float32 (..., 3), saturated (...), invalid (...)) of the pixels (ys, xs)."""
        c = self.codes[ys, xs]
        sat = max_channel(c) >= self.clip
        return self._linear_rgb(c), sat, np.zeros(sat.shape, dtype=bool)

    def _linear_rgb(self, c: NDArray[np.unsignedinteger[Any]]) -> NDArray[np.float32]:
        """Codes (..., C) in the file's channel order (BGR, or grey) as linear RGB float32 (..., 3). 8-bit colour is
        swapped and looked up by OpenCV: the table's values, 0.2 against 0.7 ms for 2000 samples' patches and
        0.3 against 3.7 ms (numpy's reversed-stride copy) for the sun's 620 px window, measured."""
        if c.shape[-1] == 1:
            return np.repeat(self.lut[c], 3, axis=-1)
        if c.dtype != np.uint8 or not c.size:
            return cast("NDArray[np.float32]", self.lut[c[..., ::-1]])
        import cv2

        swapped = cv2.cvtColor(np.ascontiguousarray(c).reshape(-1, 1, 3), cv2.COLOR_BGR2RGB)
        return cast("NDArray[np.float32]", cv2.LUT(swapped, self.lut).reshape(c.shape))


def read_sky_pixels(
    path: str | os.PathLike[str],
    *,
    gamma: float | None = None,
    linear: bool = False,
    max_pixels: int | None = None,
    work_side: int | None = WORK_SIDE,
) -> tuple[CodedPixels | SkyImage, SkyImage]:
    """A sky photo for the estimator: (the full-resolution pixels it samples, a reduced SkyImage).

    The pixels are a :class:`CodedPixels` for an 8/16-bit photo (decoded once, linearised only
    where sampled) and the SkyImage of :func:`read_image` otherwise; the reduced image
    (:func:`reduction_factor`; the same object when no reduction is needed) serves whole-image
    work such as finding the image circle and the sun. Raises as :func:`read_image`.
    """
    if gamma is not None and linear:
        raise KasumiInputError("give either --gamma or --linear, not both")
    if gamma is not None and not (0.1 <= float(gamma) <= 10.0):
        raise KasumiInputError(f"--gamma {gamma}: expected a value between 0.1 and 10 (sRGB is about 2.2)")
    p = check_readable(path)
    notes: list[str] = []
    if p.suffix.lower() == ".exr":
        img = _read_exr_image(p, None, max_pixels)
    else:
        codes, alpha_raw, n_in, _, _ = _read_codes(p, max_pixels, notes)
        if codes.dtype.kind == "f" or min(codes.shape[:2]) < 16:
            img = _codes_image(codes, alpha_raw, n_in, p, gamma, linear, None, 1)
        else:
            bits = _integer_bits(codes, p)
            pixels = CodedPixels(
                cast("NDArray[np.unsignedinteger[Any]]", codes),  # uint8/uint16: _integer_bits checked it
                decode_lut(bits, _transfer(gamma, linear), gamma),
                SATURATION_FRACTION * (2**bits - 1),
                str(p),
                bits,
                n_in,
                notes=notes,
            )
            return pixels, _coded_work_image(pixels, work_side)
    _check_min_size(img, p)
    img.notes.extend(notes)
    factor = reduction_factor(img.shape[1], img.shape[0], work_side)
    return img, reduce_image(img, factor)


def _check_min_size(img: SkyImage | CodedPixels, p: str | Path) -> None:
    if min(img.shape) < 16:
        raise KasumiInputError(
            f"{p}: the image is only {img.shape[1]}x{img.shape[0]} pixels; "
            "Kasumi needs at least 16x16 (a sky photo should be hundreds of pixels across)"
        )


def _coded_work_image(px: CodedPixels, work_side: int | None) -> SkyImage:
    """The reduced SkyImage of coded pixels: :func:`reduce_image` of the photo's :func:`read_image`
    (linear block means, a block saturated when any of its pixels is; :func:`_reduce_codes`)."""
    import cv2

    _check_min_size(px, px.path)
    H, W = px.shape
    f = reduction_factor(W, H, work_side)
    h, w = H // f, W // f
    codes = np.ascontiguousarray(px.codes[: h * f, : w * f])
    if f == 1:
        lin = (cv2.LUT(codes, px.lut) if px.bit_depth == 8 else px.lut[codes]).reshape(h, w, -1)
        sat = any_channel(codes.reshape(h, w, -1) >= px.clip)
    else:
        lin, sat = _reduce_codes(cv2, px, codes, f)
    rgb = _rgb_of_bgr(lin) if lin.shape[2] == 3 else np.repeat(lin, 3, axis=2)
    return SkyImage(
        np.ascontiguousarray(rgb, dtype=np.float32),
        sat,
        np.zeros((h, w), bool),
        None,
        px.path,
        False,
        px.bit_depth,
        px.channels_in_file,
        list(px.notes),
        f,
    )


def _rgb_of_bgr(lin: NDArray[Any]) -> NDArray[np.float32]:
    """BGR float32 (..., 3) as contiguous RGB, by OpenCV's channel swap (a copy of ``lin[..., ::-1]``: 0.3 against
    3.7 ms for numpy's reversed-stride copy of a 620 px square, measured)."""
    import cv2

    a = np.ascontiguousarray(lin, dtype=np.float32)
    a3 = a if a.ndim == 3 else a.reshape(1, -1, 3)
    return cast("NDArray[np.float32]", cv2.cvtColor(a3, cv2.COLOR_BGR2RGB).reshape(a.shape))


REDUCE_STRIP_ROWS = 32
"""Rows of the reduced image :func:`_reduce_codes` makes at a time: each strip's full-resolution
temporaries are small and reused, where whole-image ones (25 MB for a 2048 px photo) are fresh memory
on every photo (measured in a running estimate: 13 ms against 19 ms for a 2048 px JPEG)."""


def _reduce_codes(
    cv2: ModuleType, px: CodedPixels, codes: NDArray[np.unsignedinteger[Any]], f: int
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """(the linear mean of each f x f block, float32 (h, w, C); whether a block holds a code at the clip
    level in any channel, (h, w)) of ``codes``, strip by strip (:data:`REDUCE_STRIP_ROWS`). An 8-bit
    photo's linear values are averaged as 16-bit fractions of its LUT's largest (within 1/65535 of the
    float mean, in a quarter of its time: the circle and the sun are searched here, not measured).

    The clipped codes (0 or the largest code) are averaged as one channel of C x W values, a block of
    f rows by f x C values being one reduced pixel's channels: a mean above 0 is a clipped code in
    the block (the largest code over f x f x C <= 192 values rounds to at least 1), in a third of the
    time of a mean per channel and their any (measured: 5.5 against 1.9 ms at 2048 px)."""
    h, w, C = codes.shape[0] // f, codes.shape[1] // f, codes.shape[2]
    lut, scale = px.lut, np.float32(1.0)
    if px.bit_depth == 8:
        top = max(float(px.lut.max()), 1e-30)
        lut, scale = np.rint(np.clip(px.lut / top, 0.0, 1.0) * 65535.0).astype(np.uint16), np.float32(top / 65535.0)
    lin, hot = np.empty((h, w, C), lut.dtype), np.empty((h, w), bool)
    thresh, full = math.ceil(px.clip) - 1, 2**px.bit_depth - 1

    def rows(a: int, b: int) -> None:
        for r in range(a, b, REDUCE_STRIP_ROWS):
            n = min(REDUCE_STRIP_ROWS, b - r)
            strip = codes[r * f : (r + n) * f]
            vals = cv2.LUT(strip, lut) if px.bit_depth == 8 else lut[strip]
            lin[r : r + n] = cv2.resize(vals, (w, n), interpolation=cv2.INTER_AREA).reshape(n, w, C)
            # codes >= clip as 0/full (OpenCV's threshold keeps codes > thresh), then any per block, all channels
            _, clipped = cv2.threshold(strip.reshape(n * f, w * f * C), thresh, full, cv2.THRESH_BINARY)
            hot[r : r + n] = cv2.resize(clipped, (w, n), interpolation=cv2.INTER_AREA) > 0

    in_halves(rows, h, REDUCE_STRIP_ROWS)  # the strips of each half on its own core where one is free
    return lin.astype(np.float32) * scale, hot


def _read_exr_image(p: Path, layer: str | None, max_pixels: int | None) -> SkyImage:
    channels = read_exr_stored(p, max_pixels=max_pixels)
    rgb, alpha, _ = exr_layer_rgba(channels, layer)
    n_in = 1 if rgb.shape[-1] == 3 and len(channels) == 1 else 3
    return _finish_float(rgb, alpha, p, bit_depth=32, channels_in_file=n_in)


def _read_codes(
    p: Path, max_pixels: int | None, notes: list[str], work_side: int | None = None
) -> tuple[Decoded, Decoded | None, int, int, int]:
    """A non-EXR file's pixels as decoded: (codes (H, W, C) with C 1 (grey) or 3 (BGR), alpha codes or None,
    channels in the file, the factor the decoder reduced by, the factor still to reduce by).

    With ``work_side`` a JPEG is decoded reduced by libjpeg's DCT scaling (:func:`reduction_factor`)."""
    import cv2

    head = check_image_size(p, max_pixels, decoded_in_memory=True)
    try:
        data = np.fromfile(str(p), dtype=np.uint8)
    except OSError as exc:
        raise KasumiInputError(f"{p}: cannot read the file ({exc.strerror or exc}); check its permissions") from None
    check_jpeg_complete(data, p)
    factor = reduction_factor(head.width, head.height, work_side)
    arr: Decoded | None = (
        _imdecode_reduced(cv2, data, p, notes, factor, head) if head.format == "jpeg" and factor > 1 else None
    )
    done = 1
    if arr is not None:
        done, factor = factor, 1
    else:
        arr = imdecode(cv2, data, p, notes)
    if arr is None:
        raise KasumiInputError(
            f"{p}: cannot decode the image (not an image, truncated or an unsupported format); "
            "use EXR, HDR, PNG, JPEG or TIFF"
        )
    n_in = 1 if arr.ndim == 2 else arr.shape[2]
    if arr.ndim == 2:
        arr = arr[..., None]
    arr = _upright(arr, p, head, notes)
    alpha_raw = None
    if arr.shape[2] == 4:
        alpha_raw, arr = arr[..., 3], arr[..., :3]
    elif arr.shape[2] == 2:  # grey + alpha
        alpha_raw, arr = arr[..., 1], arr[..., :1]
    return arr, alpha_raw, n_in, done, factor


def _upright(arr: Decoded, p: Path, head: ImageHeader, notes: list[str]) -> Decoded:
    """The codes turned as the EXIF Orientation says (:mod:`core.io.orientation`): pixels as a viewer shows them."""
    if head.format not in ("jpeg", "tiff"):
        return arr
    from .orientation import describe, orient, orientation_of

    code = orientation_of(p)
    if code != 1:
        notes.append(f"EXIF orientation {code}: {describe(code)}, as photo viewers show it")
    return orient(arr, code)


def _integer_bits(arr: Decoded, p: str | Path) -> int:
    bits = INTEGER_BITS.get(arr.dtype)
    if bits is None:
        raise KasumiInputError(f"{p}: unsupported pixel type {arr.dtype}; save as 8/16-bit or EXR")
    return bits


def _codes_image(
    arr: Decoded,
    alpha_raw: Decoded | None,
    n_in: int,
    p: Path,
    gamma: float | None,
    linear: bool,
    response: ArrayLike | None,
    done: int,
) -> SkyImage:
    """The SkyImage of decoded codes (:func:`_read_codes`): linear RGB through the transfer function."""
    import cv2

    # BGR -> RGB by cvtColor: contiguous, unlike arr[..., ::-1]
    arr = np.repeat(arr, 3, axis=2) if arr.shape[2] == 1 else cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_BGR2RGB)
    if arr.dtype.kind == "f":
        return _finish_float(np.ascontiguousarray(arr, dtype=np.float32), None, p, 32, n_in)
    bits = _integer_bits(arr, p)
    full = 2**bits - 1
    saturated = _saturated_codes(cv2, arr, full, done)
    if response is not None:
        if bits != 8:
            raise KasumiInputError(f"{p}: a camera response (--response) decodes 8-bit photos; this one is {bits}-bit")
        rgb = cv2.LUT(arr, np.ascontiguousarray(np.asarray(response, np.float32).reshape(1, 256, 3)))
    else:
        lut = decode_lut(bits, _transfer(gamma, linear), gamma)
        rgb = cv2.LUT(arr, lut) if bits == 8 else lut[arr]
    alpha = alpha_raw.astype(np.float32) / full if alpha_raw is not None else None
    invalid = np.zeros(saturated.shape, dtype=bool)
    rgb = cast("NDArray[np.float32]", rgb)  # codes looked up in a float32 table
    return SkyImage(rgb, saturated, invalid, alpha, str(p), False, bits, n_in, scale=done)


def _transfer(gamma: float | None, linear: bool) -> str:
    return "linear" if linear else ("gamma" if gamma is not None else "srgb")


def imdecode(cv2: ModuleType, data: NDArray[np.uint8], p: Path, notes: list[str]) -> Decoded | None:
    """cv2.imdecode with the decoder's own stderr lines captured (into ``notes``)
    and OpenCV's exceptions (its size limit, a failed allocation) as one-line input errors."""
    try:
        with c_stderr_silenced() as decoder_messages:
            arr: Decoded | None = cv2.imdecode(data, cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
    except cv2.error as exc:
        why = next((ln.strip() for ln in str(exc).splitlines() if "error:" in ln), str(exc).strip()[:120])
        raise KasumiInputError(f"{p}: OpenCV cannot decode the image ({why}); re-save it as PNG, JPEG or EXR") from None
    notes += [f"decoder: {m}" for m in decoder_messages[:3]]
    return arr


NEAR_CLIP_FRACTION = 0.94
"""In a DCT-reduced JPEG a block partly clipped decodes a little below the clip level: a pixel at
least this fraction of full scale that touches a clipped one counts as clipped (measured on the
SKIPP'D and UCEEB photos decoded by 4 and 2: the blocks holding a clipped pixel are found but for
3 % and 5 %, against 10 % and 12 % by the clip level alone)."""


def reduction_factor(width: int, height: int, work_side: int | None = WORK_SIDE) -> int:
    """The largest of 1, 2, 4, 8 that keeps the shorter side at least ``work_side`` pixels (1 for None).

    Examples
    --------
    >>> reduction_factor(2048, 2048), reduction_factor(1536, 1536), reduction_factor(1024, 512)
    (4, 2, 1)
    >>> reduction_factor(4000, 3000, None)
    1
    """
    f = 1
    if not work_side:
        return f
    while f < 8 and min(int(width), int(height)) // (2 * f) >= int(work_side):
        f *= 2
    return f


def _block_any(cv2: ModuleType, mask: NDArray[np.bool_], factor: int) -> NDArray[np.bool_]:
    """Whether each ``factor`` x ``factor`` block of a (cropped) bool mask holds a set pixel."""
    h, w = mask.shape[0] // factor, mask.shape[1] // factor
    if not mask.any():
        return np.zeros((h, w), bool)
    m = np.ascontiguousarray(mask[: h * factor, : w * factor], dtype=np.uint8) * np.uint8(255)
    small: NDArray[np.uint8] = cv2.resize(m, (w, h), interpolation=cv2.INTER_AREA)
    return small > 0


def reduce_image(img: SkyImage, factor: int) -> SkyImage:
    """``img`` reduced by ``factor``: the mean linear RGB of each factor x factor block (what a
    camera of 1/factor the resolution would record), a block saturated or invalid when any of its
    pixels is. The last rows and columns that do not fill a block are left out, so pixel (x, y)
    covers exactly the stored pixels [x * factor, (x + 1) * factor)."""
    import cv2

    factor = int(factor)
    if factor <= 1:
        return img
    H, W = img.rgb.shape[:2]
    h, w = H // factor, W // factor
    rgb = np.ascontiguousarray(img.rgb[: h * factor, : w * factor], dtype=np.float32)
    # in one thread: two halves of a float image measured no faster (5.6 against 6.0 ms median at 2048 px: the
    # resize waits on memory), where the coded pixels' lookup and resize gain (_reduce_codes)
    small = cast("NDArray[np.float32]", cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA))  # float32 kept
    alpha = None
    if img.alpha is not None:
        a = np.ascontiguousarray(img.alpha[: h * factor, : w * factor], dtype=np.float32)
        alpha = cast("NDArray[np.float32]", cv2.resize(a, (w, h), interpolation=cv2.INTER_AREA))
    return SkyImage(
        small,
        _block_any(cv2, img.saturated, factor),
        _block_any(cv2, img.invalid, factor),
        alpha,
        img.path,
        img.is_hdr,
        img.bit_depth,
        img.channels_in_file,
        list(img.notes),
        img.scale * factor,
    )


def _imdecode_reduced(
    cv2: ModuleType, data: NDArray[np.uint8], p: Path, notes: list[str], factor: int, head: ImageHeader
) -> NDArray[np.uint8] | None:
    """A JPEG decoded reduced by ``factor`` (libjpeg's DCT scaling), in the stored orientation; None when
    the decoder cannot (the caller decodes it whole)."""
    grey = getattr(head, "channels", 3) == 1
    flag = {
        (2, False): cv2.IMREAD_REDUCED_COLOR_2,
        (4, False): cv2.IMREAD_REDUCED_COLOR_4,
        (8, False): cv2.IMREAD_REDUCED_COLOR_8,
        (2, True): cv2.IMREAD_REDUCED_GRAYSCALE_2,
        (4, True): cv2.IMREAD_REDUCED_GRAYSCALE_4,
        (8, True): cv2.IMREAD_REDUCED_GRAYSCALE_8,
    }[(factor, grey)]
    try:
        with c_stderr_silenced() as decoder_messages:
            arr = cv2.imdecode(data, flag | cv2.IMREAD_IGNORE_ORIENTATION)
    except cv2.error:
        return None
    if arr is None or arr.dtype != np.uint8:
        return None
    notes += [f"decoder: {m}" for m in decoder_messages[:3]]
    h, w = head.height // factor, head.width // factor
    return np.ascontiguousarray(arr[:h, :w])  # whole blocks only, as reduce_image


def _saturated_codes(cv2: ModuleType, arr: Decoded, full: int, reduced: int) -> NDArray[np.bool_]:
    """Clipped pixels of integer codes (the largest channel at :data:`SATURATION_FRACTION` of full
    scale); in a DCT-reduced decode also the near-clipped pixels touching them (:data:`NEAR_CLIP_FRACTION`)."""
    peak = max_channel(arr)
    saturated = peak >= SATURATION_FRACTION * full
    if reduced > 1 and saturated.any():
        grown = cv2.dilate(saturated.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
        saturated |= grown & (peak >= NEAR_CLIP_FRACTION * full)
    return saturated


def check_jpeg_complete(data: NDArray[np.uint8], p: Path) -> None:
    """OpenCV decodes a truncated JPEG without complaint (the missing part
    comes out grey), so look for the end-of-image marker ourselves."""
    if data.size < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return  # not a JPEG
    tail = bytes(data[-4096:]).rstrip(b"\x00")
    if b"\xff\xd9" not in tail[-64:]:
        raise KasumiInputError(f"{p}: the JPEG is truncated (no end-of-image marker); copy the file again")


def _all_positive_finite(rgb: NDArray[np.floating[Any]]) -> bool:
    """Whether every value of a float32 array has its sign bit clear and is finite: its bits as unsigned integers
    all lie below +infinity's (one integer maximum; 2.4 against 6 ms for the float sum and minimum of a 2048 px
    RGB image, measured). False, for the caller's own test, where one is negative (-0.0 too), infinite or NaN,
    or the array is not contiguous float32."""
    if rgb.dtype != np.float32 or not rgb.flags.c_contiguous or rgb.size == 0:
        return False
    return bool(rgb.reshape(-1).view(np.uint32).max() < np.uint32(0x7F800000))


def _finish_float(
    rgb: NDArray[np.float32], alpha: NDArray[np.float32] | None, p: str | Path, bit_depth: int, channels_in_file: int
) -> SkyImage:
    clean = _all_positive_finite(rgb)
    finite = True
    if not clean:
        with np.errstate(over="ignore", invalid="ignore"):
            finite = bool(np.isfinite(rgb.sum()))  # no NaN or infinity (a fast pass)
            clean = finite and float(rgb.min()) >= 0.0  # nothing to flag (-0.0 included)
    if clean:
        invalid = np.zeros(rgb.shape[:2], dtype=bool)
    else:
        with np.errstate(invalid="ignore"):
            bad = rgb < 0.0 if finite else ~(rgb >= 0.0) | np.isinf(rgb)  # negative, NaN or infinite
        invalid = any_channel(bad)
        if invalid.any():  # the decoder's own array: zeroed in place
            rgb = rgb if rgb.flags.writeable and rgb.dtype == np.float32 else np.array(rgb, dtype=np.float32)
            rgb[np.nonzero(invalid)] = 0.0  # a few pixels: indexed, not a masked pass over the image
    saturated = np.zeros(invalid.shape, dtype=bool)
    return SkyImage(rgb, saturated, invalid, alpha, str(p), True, bit_depth, channels_in_file)
