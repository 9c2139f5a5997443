"""
Colour: transfer functions and colourimetry
===========================================

- :func:`srgb_to_linear`, :func:`gamma_to_linear`, :func:`decode_lut`: transfer-function decoding
  (tabulated for integer images, so decoding a 2048x2048 JPEG is one lookup); :data:`INTEGER_BITS`.
- :func:`rgb_luminance`, :func:`rgb_to_XYZ_matrix`: CIE Y / XYZ from linear RGB in a named
  colourspace (matrices from :mod:`core.colour_tables`).
- :func:`max_channel`, :func:`any_channel`: the channel-wise max / any of a pixel array.

References
----------
- IEC 61966-2-1:1999, sRGB transfer function (closed form; colour-science's
  ``cctf_decoding`` is its test oracle).
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..colour_tables import lookup, tables
from ..errors import KasumiInputError

__all__ = [
    "INTEGER_BITS",
    "any_channel",
    "decode_lut",
    "gamma_to_linear",
    "max_channel",
    "rgb_luminance",
    "rgb_to_XYZ_matrix",
    "srgb_to_linear",
]


INTEGER_BITS = {np.dtype(np.uint8): 8, np.dtype(np.uint16): 16}
"""Bit depth of the integer pixel types OpenCV decodes (other types are refused)."""


_Pixel = TypeVar("_Pixel", bound=np.generic)

_LUT_CACHE: dict[tuple[int, str, float | None], NDArray[np.float32]] = {}


def srgb_to_linear(values: ArrayLike) -> NDArray[np.float64]:
    """Decode sRGB-encoded values to linear light (IEC 61966-2-1).

    The closed form, v / 12.92 up to 0.04045, ((v + 0.055) / 1.055) ** 2.4
    above: colour-science's ``cctf_decoding(v, function="sRGB")`` (the test
    oracle) bit for bit, except in (0.04044994, 0.04045] where colour-science
    switches branch a hair earlier (no 8- or 16-bit code falls there).

    Examples
    --------
    >>> float(srgb_to_linear(np.array(0.5)))  # doctest: +ELLIPSIS
    0.2140...
    """
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):  # the branch not taken may see negative values
        return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def gamma_to_linear(values: ArrayLike, gamma: float) -> NDArray[np.float64]:
    """Decode a pure power-law encoding: ``linear = value ** gamma``."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, None)
    return v**gamma


def decode_lut(bits: int, transfer: str, gamma: float | None) -> NDArray[np.float32]:
    """Code -> linear float32 table of ``bits``-bit codes (``transfer``: ``"srgb"``, ``"gamma"`` with
    ``gamma``, or ``"linear"``), cached."""
    key = (bits, transfer, gamma)
    lut = _LUT_CACHE.get(key)
    if lut is None:
        codes = np.arange(2**bits, dtype=np.float64) / (2**bits - 1)
        if transfer == "linear":
            linear = codes
        elif transfer == "gamma":
            assert gamma is not None  # every caller names "gamma" only with a gamma given
            linear = gamma_to_linear(codes, float(gamma))
        else:
            linear = srgb_to_linear(codes)
        lut = linear.astype(np.float32)
        _LUT_CACHE[key] = lut
    return lut


def rgb_to_XYZ_matrix(colourspace: str = "sRGB") -> NDArray[np.float64]:
    """The 3x3 linear RGB -> CIE XYZ matrix of a colour-science colourspace.

    Read from :func:`core.colour_tables.tables` (colour-science's values,
    precomputed into the Blender extension), so it needs no colour-science
    at run time.

    Parameters
    ----------
    colourspace : str
        Any key of ``colour.RGB_COLOURSPACES`` (``"sRGB"``, ``"ITU-R BT.709"``,
        ``"ACEScg"``, ``"Adobe RGB (1998)"``, ...), matched as colour-science
        matches it (case and punctuation are lenient).

    Raises
    ------
    KasumiInputError
        For an unknown colourspace name (or when no colour tables are available).

    Examples
    --------
    >>> [round(float(v), 4) for v in rgb_to_XYZ_matrix("sRGB")[1]]
    [0.2126, 0.7152, 0.0722]
    """
    matrices = tables()["rgb_to_xyz"]
    try:
        m = lookup(matrices, colourspace)
    except KeyError:
        raise KasumiInputError(
            f"unknown colourspace {colourspace!r}; use one of colour.RGB_COLOURSPACES, "
            "e.g. 'sRGB', 'ITU-R BT.709', 'ACEScg'"
        ) from None
    return np.array(m, dtype=np.float64)


def rgb_luminance(rgb: NDArray[np.floating[Any]], colourspace: str = "sRGB") -> NDArray[np.floating[Any]]:
    """CIE Y of linear RGB pixels (float32 for float32 input).

    Examples
    --------
    >>> y = rgb_luminance(np.array([[1.0, 1.0, 1.0]], dtype=np.float32))
    >>> round(float(y[0]), 4)
    1.0
    """
    w = rgb_to_XYZ_matrix(colourspace)[1].astype(np.float32)
    rgb = np.asarray(rgb)
    y: NDArray[np.floating[Any]] = rgb[..., 0] * w[0] + rgb[..., 1] * w[1] + rgb[..., 2] * w[2]
    return y


def max_channel(a: NDArray[_Pixel]) -> NDArray[_Pixel]:
    """``a.max(axis=-1)`` of a (..., C) array, channel by channel (see :func:`any_channel`)."""
    out = a[..., 0].copy()
    for c in range(1, a.shape[-1]):
        np.maximum(out, a[..., c], out=out)
    return out


def any_channel(a: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``a.any(axis=-1)`` of a (..., C) bool array, channel by channel (numpy's reduction over a short
    last axis is ten times slower)."""
    out = a[..., 0].copy()
    for c in range(1, a.shape[-1]):
        out |= a[..., c]
    return out
