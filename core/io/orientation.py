"""
EXIF orientation: pixels as every photo viewer shows them
=========================================================

A camera held upright or on its side stores the sensor's rows as they came
and says in the EXIF ``Orientation`` tag (0x0112) how to turn them. The
decoders Kasumi uses (OpenCV with ``IMREAD_UNCHANGED`` or a reduced JPEG
decode with ``IMREAD_IGNORE_ORIENTATION``) give the stored rows, so pixel
options (``--sun-pixel``, ``--center``) and the result's pixel positions
differed from what a viewer shows. :func:`orient` turns decoded codes the
way the tag says; :func:`orientation_of` reads the tag (1 when absent or
malformed) and :func:`describe` words it for the JSON.

>>> import numpy as np
>>> a = np.arange(6).reshape(2, 3)
>>> orient(a, 6).tolist()  # rotated 90 degrees clockwise
[[3, 0], [4, 1], [5, 2]]
>>> orient(a, 8).tolist()  # 90 degrees counter-clockwise
[[2, 5], [1, 4], [0, 3]]
>>> describe(3)
'rotated 180 degrees'
"""

from __future__ import annotations

import os
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["DESCRIPTIONS", "describe", "orient", "orientation_of", "swaps_axes"]

_Pixel = TypeVar("_Pixel", bound=np.generic)

DESCRIPTIONS = {
    1: "as stored",
    2: "mirrored left-right",
    3: "rotated 180 degrees",
    4: "mirrored top-bottom",
    5: "transposed (mirrored left-right, rotated 90 degrees counter-clockwise)",
    6: "rotated 90 degrees clockwise",
    7: "transversed (mirrored left-right, rotated 90 degrees clockwise)",
    8: "rotated 90 degrees counter-clockwise",
}
"""EXIF Orientation value -> what was done to the stored pixels to show them upright."""


def orientation_of(path: str | os.PathLike[str]) -> int:
    """The EXIF Orientation (1-8) of a JPEG or TIFF file; 1 when there is none or it is not 1-8."""
    from .exif import read_exif

    value = read_exif(path).get("orientation")
    return int(value) if isinstance(value, int) and value in DESCRIPTIONS else 1


def describe(code: int) -> str:
    return DESCRIPTIONS.get(int(code), DESCRIPTIONS[1])


def swaps_axes(code: int) -> bool:
    """True when the upright image is the stored one with width and height exchanged (5 to 8)."""
    return int(code) in (5, 6, 7, 8)


def orient(a: NDArray[_Pixel], code: int) -> NDArray[_Pixel]:
    """``a`` (H, W[, C]) turned upright for EXIF Orientation ``code`` (a contiguous copy unless 1)."""
    code = int(code)
    if code == 2:
        a = a[:, ::-1]
    elif code == 3:
        a = a[::-1, ::-1]
    elif code == 4:
        a = a[::-1]
    elif code == 5:
        a = np.swapaxes(a, 0, 1)
    elif code == 6:
        a = np.swapaxes(a, 0, 1)[:, ::-1]
    elif code == 7:
        a = np.swapaxes(a, 0, 1)[::-1, ::-1]
    elif code == 8:
        a = np.swapaxes(a, 0, 1)[::-1]
    else:
        return a
    return np.ascontiguousarray(a)
