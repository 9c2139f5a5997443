"""
A sky model's colour as the estimator compares it
=================================================

:func:`log_chroma_ratios`: ln(R/G), ln(B/G) of CIE X, Y, Z through a camera colourspace's XYZ -> RGB
matrix, the one formula of every sky model's ``chroma`` (Preetham's in :mod:`core.sky.models` and in the
fit's fast path, Hosek-Wilkie's in :mod:`core.sky.hosek_wilkie`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["log_chroma_ratios"]


def log_chroma_ratios(X: ArrayLike, Y: ArrayLike, Z: ArrayLike, xyz_to_rgb: ArrayLike) -> NDArray[np.float64]:
    """ln(R/G), ln(B/G) (..., 2) of X, Y, Z (broadcasting; Y may be 1 for chromaticity-scaled values), each
    channel a plane sum (not an (..., 3) @ M.T). Out of gamut (a channel <= 0) the model's colour is not
    physical, so it predicts nothing: NaN, and such samples cannot pass the colour test.

    Examples
    --------
    >>> log_chroma_ratios(1.0, 1.0, 1.0, np.eye(3)).tolist()
    [0.0, 0.0]
    >>> bool(np.isnan(log_chroma_ratios(-1.0, 1.0, 1.0, np.eye(3))).all())
    True
    """
    M = np.asarray(xyz_to_rgb, dtype=np.float64)
    r, g, b = (M[k, 0] * X + M[k, 1] * Y + M[k, 2] * Z for k in range(3))
    bad = (r <= 0) | (g <= 0) | (b <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out: NDArray[np.float64] = np.stack([np.log(r / g), np.log(b / g)], axis=-1)
    out[bad] = np.nan
    return out
