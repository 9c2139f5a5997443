"""
Sky sampling
============

Where on the sky dome the estimator measures, and what it reads there.

- :func:`dome_directions`: directions spread evenly (in solid angle) over the
  visible dome (a Fibonacci lattice on a spherical cap).
- :func:`patch_half_size`: the box-filter size that stands in for
  downsampling the image before sampling.
- :func:`gather_samples`: box-averaged linear RGB, luminance and log
  chromaticity at sample directions, with the reason each excluded sample
  was dropped.
- :class:`Samples`: the result.

Only the pixels of the sample patches are touched, so the cost does not
grow with the image size (a 2048 x 2048 photo reads a few 10^4 pixels; an
8/16-bit photo's codes are linearised only there). A panorama's patches wrap
around its left/right seam.

References
----------
- A. Gonzalez, "Measurement of areas on a sphere using Fibonacci and
  latitude-longitude lattices", Math. Geosci. 42, 2010.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from ..fisheye import EquirectCamera, FisheyeCamera, PerspectiveCamera
    from ..io.images import CodedPixels, SkyImage

    F64 = NDArray[np.float64]
    Mask = NDArray[np.bool_]
    Index = NDArray[np.integer[Any]]
    Camera = FisheyeCamera | EquirectCamera | PerspectiveCamera

__all__ = [
    "EXCLUSION_REASONS",
    "GOLDEN_ANGLE",
    "Samples",
    "dome_directions",
    "gather_samples",
    "patch_half_size",
]

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
"""Azimuth increment of the Fibonacci lattice (radians)."""

EXCLUSION_REASONS = ("outside", "horizon", "sun", "saturated", "invalid", "dark")
"""Why a candidate sample is not used: outside the image circle or frame,
too close to the horizon, in the sun's aureole, saturated, NaN/inf/negative,
near-black."""


def dome_directions(n: int, max_zenith: float, seed: int = 0) -> tuple[F64, F64]:
    """``n`` directions evenly spread in solid angle over zenith <= max_zenith.

    Parameters
    ----------
    n : int
        Number of directions.
    max_zenith : float
        Radians.
    seed : int
        Rotates the lattice in azimuth (different seeds, different points).

    Returns
    -------
    zenith, azimuth : ndarray
        Radians.

    Examples
    --------
    >>> z, a = dome_directions(1000, np.pi / 2)
    >>> bool(abs(np.mean(np.cos(z)) - 0.5) < 1e-3)  # uniform on the hemisphere
    True
    """
    n = int(n)
    k = np.arange(n, dtype=np.float64) + 0.5
    cz = 1.0 - k / n * (1.0 - np.cos(max_zenith))
    phase = np.random.default_rng(seed).uniform(0, 2 * np.pi) if seed else 0.0
    az = np.mod(k * GOLDEN_ANGLE + phase, 2 * np.pi)
    return np.arccos(np.clip(cz, -1.0, 1.0)), az


def patch_half_size(radius_px: float, n_samples: int) -> int:
    """Half size h of the (2h+1)^2 box averaged around each sample.

    About one 256-pixel-radius "downsampled pixel" (radius / 256), bounded so
    that neighbouring patches never overlap.

    Examples
    --------
    >>> patch_half_size(1024.0, 600), patch_half_size(192.0, 600)
    (2, 0)
    """
    spacing = radius_px * np.sqrt(np.pi / max(int(n_samples), 1))
    h = int(round(radius_px / 256.0 / 2.0))
    return int(max(0, min(h, spacing / 4.0, 8)))


@dataclass
class Samples:
    """Sky samples.

    Attributes
    ----------
    x, y : ndarray
        Pixel positions of all candidates.
    zenith, azimuth, gamma : ndarray
        Direction and angle to the sun (radians) of all candidates.
    rgb : ndarray (n, 3)
        Box-averaged linear RGB (float64).
    luminance : ndarray (n,)
        CIE Y of ``rgb`` in the given colourspace.
    chroma : ndarray (n, 2)
        ln(R/G), ln(B/G) (NaN where a channel is not positive).
    reason : ndarray of object (n,)
        "" for usable samples, else one of :data:`EXCLUSION_REASONS`.
    patch : int
        Half size of the averaging box.
    """

    x: F64
    y: F64
    zenith: F64
    azimuth: F64
    gamma: F64
    rgb: F64
    luminance: F64
    chroma: F64
    reason: NDArray[np.object_]
    patch: int
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def usable(self) -> Mask:
        return cast("Mask", self.reason == "")


def _read_pixels(image: SkyImage | CodedPixels, ys: Index, xs: Index) -> tuple[NDArray[np.float32], Mask, Mask]:
    """(linear RGB, saturated, invalid) of the pixels (ys, xs): of a SkyImage's arrays, or what a
    :class:`core.io.images.CodedPixels` linearises for them."""
    if hasattr(image, "read"):
        return image.read(ys, xs)
    return image.rgb[ys, xs], image.saturated[ys, xs], image.invalid[ys, xs]


def gather_samples(
    image: SkyImage | CodedPixels,
    camera: Camera,
    zenith: F64,
    azimuth: F64,
    sun_zenith: float,
    sun_azimuth: float,
    *,
    max_zenith: float,
    sun_exclusion: float,
    colourspace: str = "sRGB",
    patch: int | None = None,
    dark_fraction: float = 0.01,
) -> Samples:
    """Read box-averaged sky values at sample directions.

    Parameters
    ----------
    image : SkyImage
        Linear RGB with saturated/invalid masks.
    camera : FisheyeCamera
    zenith, azimuth : ndarray
        Candidate directions (radians).
    sun_zenith, sun_azimuth : float
        Radians.
    max_zenith : float
        Samples further from the zenith are dropped ("horizon").
    sun_exclusion : float
        Samples closer to the sun are dropped ("sun"; radians).
    colourspace : str
        Primaries of the linear RGB, for the luminance.
    patch : int, optional
        Box half size (default :func:`patch_half_size`).
    dark_fraction : float
        Samples darker than this fraction of the median usable luminance,
        or within the first 2 % of the code range of an integer image, are
        "dark" (obstacles, the lens rim, quantisation noise).
    """
    from ..io.colour import rgb_to_XYZ_matrix
    from ..sky.preetham import angle_between

    H, W = image.shape
    n = len(zenith)
    if patch is None:
        patch = patch_half_size(camera.radius, n)
    wrap = getattr(camera, "projection", "") == "equirectangular"  # a panorama's columns close the circle
    x, y = camera.direction_to_pixel(zenith, azimuth)
    xi = np.rint(np.nan_to_num(x, nan=-1e9)).clip(-1e9, 1e9).astype(np.int64)
    yi = np.rint(np.nan_to_num(y, nan=-1e9)).clip(-1e9, 1e9).astype(np.int64)
    if wrap:
        xi %= W
    # the patch is centred on a pixel: measure the model where the photo is read
    x, y = xi.astype(np.float64), yi.astype(np.float64)
    zenith, azimuth, _ = camera.pixel_to_direction(x, y)
    gamma = angle_between(zenith, azimuth, sun_zenith, sun_azimuth)
    rho = camera.edge_rho(x, y)
    margin = (patch + 1.5) / camera.radius
    outside = (yi - patch < 0) | (yi + patch > H - 1) | (rho > 1.0 - margin)
    if not wrap:
        outside |= (xi - patch < 0) | (xi + patch > W - 1)
    # reason codes: 0 usable, k the k-th of EXCLUSION_REASONS (the later assignment wins, as listed)
    code = np.zeros(n, dtype=np.int8)
    code[zenith > max_zenith] = 2
    code[(gamma < sun_exclusion) & (code == 0)] = 3
    code[outside] = 1
    ok = code == 0
    # the boxes of the samples still in, and their means in float64 without a float64 copy of every pixel (the
    # same values; less fresh memory: after the ensemble's fork every page written is a page fault)
    xs, ys = _patch_pixels(xi[ok], yi[ok], patch, W, H, wrap)
    rgb = np.zeros((n, 3))
    sat, inv = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    vals, s_px, i_px = _read_pixels(image, ys, xs)  # (m, P, 3), (m, P), (m, P)
    rgb[ok] = vals.mean(axis=1, dtype=np.float64)
    sat[ok] = s_px.any(axis=1)
    inv[ok] = i_px.any(axis=1)
    inv |= ~np.isfinite(rgb).all(axis=1)
    code[ok & sat] = 4
    code[ok & ~sat & inv] = 5
    w = rgb_to_XYZ_matrix(colourspace)[1]
    lum = rgb @ w
    good = code == 0
    code[good & ~(lum > _dark_floor(image, lum[good], dark_fraction))] = 6
    with np.errstate(divide="ignore", invalid="ignore"):
        chroma = np.stack([np.log(rgb[:, 0] / rgb[:, 1]), np.log(rgb[:, 2] / rgb[:, 1])], axis=1)
    chroma[~np.isfinite(chroma)] = np.nan
    tally = np.bincount(code, minlength=len(EXCLUSION_REASONS) + 1)
    counts = {r: int(tally[k + 1]) for k, r in enumerate(EXCLUSION_REASONS)}
    counts["usable"] = int(tally[0])
    reason = np.array(("",) + EXCLUSION_REASONS, dtype=object)[code]
    return Samples(x, y, zenith, azimuth, gamma, rgb, lum, chroma, reason, int(patch), counts)


def _patch_pixels(xi: Index, yi: Index, patch: int, W: int, H: int, wrap: bool) -> tuple[Index, Index]:
    """(columns, rows), each (n, (2 patch + 1)^2), of the box around every sample's pixel; columns
    wrap around a panorama (``wrap``), else both are clipped to the image."""
    offs = np.arange(-patch, patch + 1)
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    xs = xi[:, None] + ox.ravel()[None, :]
    if wrap:
        np.mod(xs, W, out=xs)
    else:
        np.clip(xs, 0, W - 1, out=xs)
    ys = yi[:, None] + oy.ravel()[None, :]
    np.clip(ys, 0, H - 1, out=ys)  # in place: half the fresh memory (pages a forked member pays for)
    return xs, ys


def _dark_floor(image: SkyImage | CodedPixels, lum_good: F64, dark_fraction: float) -> float:
    """The luminance at or below which a usable sample is "dark": ``dark_fraction`` of the median of
    ``lum_good``, and for an integer image at least 2 % of the code range."""
    floor = 0.0
    if not image.is_hdr:
        # 2 % of the code range: sRGB code ~5 (8 bit); quantisation dominates below
        from ..io.colour import srgb_to_linear

        floor = float(srgb_to_linear(np.array(0.02)))
    if lum_good.size:
        floor = max(floor, dark_fraction * float(np.median(lum_good)))
    return floor
