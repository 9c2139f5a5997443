"""
Equirectangular panoramas
=========================

Pixel <-> sky direction for latitude-longitude panoramas (world HDRIs), with
the same interface as :class:`core.fisheye.FisheyeCamera`, so the estimator
does not care which it is given.

Convention: Blender's Environment Texture (Cycles ``direction_to_equirectangular``):
with +X east, +Y north, +Z up and the texture coordinate v = 0 at the image's
bottom row,

    u = (atan2(d.y, d.x) - pi) / (-2 pi),    v = (acos(d.z) - pi) / (-pi) = 1 - acos(d.z) / pi

(range (-2 pi, pi, -pi, pi) in ``direction_to_equirectangular_range``),

so the image's top row is the zenith, and (with ``north_offset_deg = 0``) the
column at u = 0.25 faces north, 0.5 east, 0.75 south and the left/right edge
west: azimuth = 2 pi (u - 0.25). Hence for a world HDRI the sun direction
Kasumi reports is the direction Blender's world lights the scene from.

- Pixels are square: the rows cover zenith 0 to 180 * 2H/W degrees; a 2:1
  image is the full sphere, a 4:1 image the upper hemisphere (a crop whose
  bottom row is the horizon). ``--fov`` is not used.
- ``north_offset_deg = D``: every azimuth is D degrees more than above (the
  column at u = 0.25 faces azimuth D). It is the same sense as for a fisheye
  (azimuth = D - psi there): rolling the panorama's columns right by a
  quarter of its width is undone by ``north_offset_deg = -90``.
- ``mirror``: azimuth = D - 2 pi (u - 0.25) (a panorama seen from outside).
- A world's Mapping node turning the texture vector by ``R`` about Z
  (Point or Vector type; positive R turns +X towards +Y) shows texture
  azimuth ``a`` at world azimuth ``a + R``: ``north_offset_deg = R``; a
  Texture-type mapping applies the inverse, ``-R`` (:func:`north_offset_of_mapping`,
  checked with a bpy render in tests/blender/test_equirect_convention.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["MIN_ASPECT", "EquirectCamera", "north_offset_of_mapping"]

MIN_ASPECT = 2.0
"""Width / height of the full sphere; wider images are crops from the zenith down."""


@dataclass(frozen=True)
class EquirectCamera:
    """Geometry and orientation of an equirectangular (latitude-longitude) panorama.

    Examples
    --------
    >>> cam = EquirectCamera(1024, 512)
    >>> z, a, inside = cam.pixel_to_direction(511.5, 255.5)  # u = 0.5, v = 0.5
    >>> round(float(np.degrees(z)), 3), round(float(np.degrees(a)), 3)
    (90.0, 90.0)
    """

    width: int
    height: int
    north_offset_deg: float = 0.0
    mirror: bool = False
    projection: str = "equirectangular"

    def __post_init__(self) -> None:
        if not (int(self.width) >= 8 and int(self.height) >= 4):
            raise KasumiInputError(f"image size {self.width}x{self.height} is too small for a panorama")
        if not np.isfinite(float(self.north_offset_deg)):
            raise KasumiInputError("--north-offset must be a finite number")
        if self.width < MIN_ASPECT * self.height * (1 - 1e-3) - 1:
            raise KasumiInputError(
                f"an equirectangular panorama is at least twice as wide as high (2:1 is the full sphere, 4:1 the upper "
                f"hemisphere); this image is {self.width}x{self.height}"
            )

    # -- the FisheyeCamera interface ------------------------------------
    @property
    def fov_deg(self) -> float:
        """Twice the zenith angle of the bottom edge (360 for a full sphere, 180 for a hemisphere crop)."""
        return float(np.degrees(2 * self.max_zenith))

    @property
    def fov(self) -> float:
        return 2 * self.max_zenith

    @property
    def max_zenith(self) -> float:
        """Zenith angle (radians) of the bottom edge of the image."""
        return float(min(np.pi, self.height * self.pixel_scale()))

    @property
    def radius(self) -> float:
        """Pixels from the zenith (top edge) to the bottom edge: the scale of :meth:`edge_rho`."""
        return float(self.height)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return -0.5

    def pixel_scale(self) -> float:
        """Angular size of one pixel (radians), the same in both directions."""
        return float(2 * np.pi / self.width)

    def edge_rho(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Distance from the zenith in units of the image's zenith extent (1 at the bottom edge)."""
        return (np.asarray(y, dtype=np.float64) + 0.5) / self.height

    def pixel_to_direction(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Sky direction (zenith, azimuth in radians) of pixels, and whether they lie in the image."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        s = self.pixel_scale()
        zen = (y + 0.5) * s
        nominal = 2 * np.pi * ((x + 0.5) / self.width - 0.25)
        d = np.radians(self.north_offset_deg)
        az = np.mod((d - nominal) if self.mirror else (nominal + d), 2 * np.pi)
        inside = (y >= -0.5) & (y <= self.height - 0.5) & (x >= -0.5) & (x <= self.width - 0.5) & (zen <= np.pi)
        return np.clip(zen, 0.0, np.pi), az, inside

    def direction_to_pixel(
        self, zenith: ArrayLike, azimuth: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel (x, y) of sky directions (radians); x in [-0.5, W - 0.5), y beyond the image below its edge."""
        zen = np.asarray(zenith, dtype=np.float64)
        az = np.asarray(azimuth, dtype=np.float64)
        d = np.radians(self.north_offset_deg)
        nominal = (d - az) if self.mirror else (az - d)
        u = np.mod(nominal / (2 * np.pi) + 0.25, 1.0)
        return u * self.width - 0.5, zen / self.pixel_scale() - 0.5

    def sky_mask(self, max_zenith: float) -> NDArray[np.bool_]:
        """Pixels at most ``max_zenith`` (radians) from the zenith, as an (H, W) bool array."""
        rows = (np.arange(self.height) + 0.5) * self.pixel_scale() <= max_zenith
        return np.repeat(rows[:, None], self.width, axis=1)

    # -- Blender -------------------------------------------------------------
    @staticmethod
    def blender_direction(zenith: ArrayLike, azimuth: ArrayLike) -> NDArray[np.float64]:
        """World direction (+X east, +Y north, +Z up) of a sky direction, as Blender's world uses it."""
        zen = np.asarray(zenith, dtype=np.float64)
        az = np.asarray(azimuth, dtype=np.float64)
        return np.stack([np.sin(zen) * np.sin(az), np.sin(zen) * np.cos(az), np.cos(zen)], axis=-1)

    @staticmethod
    def blender_uv(direction: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Cycles' ``direction_to_equirectangular``: (u, v) of a world direction, v = 0 at the bottom row."""
        d = np.asarray(direction, dtype=np.float64)
        n = np.linalg.norm(d, axis=-1)
        u = (np.arctan2(d[..., 1], d[..., 0]) - np.pi) / (-2 * np.pi)
        v = (np.arccos(np.clip(d[..., 2] / n, -1, 1)) - np.pi) / (-np.pi)
        return u, v


def north_offset_of_mapping(rotation_z_rad: float, vector_type: str = "POINT") -> float:
    """``north_offset_deg`` of a world HDRI seen through a Mapping node turning it by ``rotation_z_rad``.

    The Mapping node gives the texture the vector R·d for a world direction d
    (``POINT``, ``VECTOR``, ``NORMAL``: R; ``TEXTURE``: R⁻¹), so the texture's
    direction t appears at d = R⁻¹·t: the texture's azimuths (from north
    towards east) grow by the turn, which is the offset.

    >>> north_offset_of_mapping(0.5235987755982988)
    30.0
    >>> north_offset_of_mapping(0.5235987755982988, "TEXTURE")
    -30.0
    """
    sign = -1.0 if vector_type == "TEXTURE" else 1.0
    return round(sign * float(np.degrees(rotation_z_rad)), 9) + 0.0
