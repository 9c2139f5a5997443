"""
Perspective (pinhole) photos
============================

Pixel <-> sky direction for an ordinary photo (the background plate), with the
same interface as :class:`core.fisheye.FisheyeCamera`.

Convention: OpenCV pixels; the optical axis through the image centre looks
towards azimuth ``north_offset_deg`` (from north towards east, the same sense
as for fisheyes and panoramas: the azimuth the image's reference direction
faces) and ``tilt_deg`` above the horizon. ``roll_deg`` turns the camera
clockwise about its optical axis as seen by the photographer (image-right
then points ``roll_deg`` below the horizon). The focal length in pixels is
``focal_length_mm / sensor_width_mm * width`` (square pixels, no distortion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["PerspectiveCamera"]


@dataclass(frozen=True)
class PerspectiveCamera:
    """A pinhole camera looking at the sky.

    Examples
    --------
    >>> cam = PerspectiveCamera(600, 400, focal_length_mm=36.0, sensor_width_mm=36.0, tilt_deg=20.0)
    >>> z, a, inside = cam.pixel_to_direction(299.5, 199.5)
    >>> round(float(np.degrees(z)), 6), round(float(np.degrees(a)), 6), bool(inside)
    (70.0, 0.0, True)
    """

    width: int
    height: int
    focal_length_mm: float
    sensor_width_mm: float = 36.0
    north_offset_deg: float = 0.0
    tilt_deg: float = 0.0
    roll_deg: float = 0.0
    mirror: bool = False
    projection: str = "perspective"

    def __post_init__(self) -> None:
        if not (int(self.width) >= 16 and int(self.height) >= 16):
            raise KasumiInputError(f"image size {self.width}x{self.height} is too small")
        for name in ("focal_length_mm", "sensor_width_mm", "north_offset_deg", "tilt_deg", "roll_deg"):
            if not np.isfinite(float(getattr(self, name))):
                raise KasumiInputError(f"perspective {name} must be a finite number")
        if not (self.focal_length_mm > 0 and self.sensor_width_mm > 0):
            raise KasumiInputError("--focal-length and --sensor-width must be positive")

    @property
    def f_px(self) -> float:
        return float(self.focal_length_mm) / float(self.sensor_width_mm) * float(self.width)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    @property
    def radius(self) -> float:
        """Half the shorter side (pixels): the scale of :meth:`edge_rho`."""
        return min(self.width, self.height) / 2.0

    @property
    def max_zenith(self) -> float:
        """The horizon: a perspective view holds no sky below it that the model describes."""
        return math.pi / 2

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view (degrees)."""
        return math.degrees(2 * math.atan(self.width / 2 / self.f_px))

    def pixel_scale(self) -> float:
        return 1.0 / self.f_px

    def _axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        yaw, tilt, roll = (math.radians(float(v)) for v in (self.north_offset_deg, self.tilt_deg, self.roll_deg))
        fwd = np.array([math.sin(yaw) * math.cos(tilt), math.cos(yaw) * math.cos(tilt), math.sin(tilt)])
        right0 = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
        down0 = np.cross(fwd, right0)
        right = math.cos(roll) * right0 + math.sin(roll) * down0
        down = -math.sin(roll) * right0 + math.cos(roll) * down0
        if self.mirror:
            right = -right
        return right, down, fwd

    def edge_rho(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """1 - (distance to the nearest image edge) / :attr:`radius`: 1 on the frame."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        d = np.minimum(np.minimum(x + 0.5, self.width - 0.5 - x), np.minimum(y + 0.5, self.height - 0.5 - y))
        return 1.0 - d / self.radius

    def pixel_to_direction(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Sky direction (zenith, azimuth in radians) of pixels, and whether they lie in the frame."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        right, down, fwd = self._axes()
        a, b = (x - self.cx) / self.f_px, (y - self.cy) / self.f_px
        d = a[..., None] * right + b[..., None] * down + fwd
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        zen = np.arccos(np.clip(d[..., 2], -1, 1))
        az = np.mod(np.arctan2(d[..., 0], d[..., 1]), 2 * np.pi)
        inside = (x >= -0.5) & (x <= self.width - 0.5) & (y >= -0.5) & (y <= self.height - 0.5)
        return zen, az, inside

    def direction_to_pixel(
        self, zenith: ArrayLike, azimuth: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel (x, y) of sky directions; directions behind the camera map far outside the frame."""
        zen = np.asarray(zenith, dtype=np.float64)
        az = np.asarray(azimuth, dtype=np.float64)
        d = np.stack([np.sin(zen) * np.sin(az), np.sin(zen) * np.cos(az), np.cos(zen)], axis=-1)
        right, down, fwd = self._axes()
        df = d @ fwd
        ok = df > 1e-6
        s = np.where(ok, self.f_px / np.where(ok, df, 1.0), 0.0)
        x = np.where(ok, self.cx + (d @ right) * s, -1e9)
        y = np.where(ok, self.cy + (d @ down) * s, -1e9)
        return x, y

    def sky_mask(self, max_zenith: float) -> NDArray[np.bool_]:
        """Pixels at most ``max_zenith`` (radians) from the zenith, as an (H, W) bool array."""
        yy, xx = np.mgrid[: self.height, : self.width].astype(np.float64)
        zen, _, _ = self.pixel_to_direction(xx, yy)
        return zen <= max_zenith

    def sky_fraction(self, max_zenith: float, n: int = 4000) -> float:
        """Fraction of the dome (zenith <= max_zenith) in the frame, from a Fibonacci lattice."""
        k = np.arange(n) + 0.5
        cz = 1.0 - k / n * (1.0 - math.cos(max_zenith))
        az = np.mod(k * math.pi * (3.0 - math.sqrt(5.0)), 2 * math.pi)
        x, y = self.direction_to_pixel(np.arccos(cz), az)
        inside = (x >= 0) & (x <= self.width - 1) & (y >= 0) & (y <= self.height - 1)
        return float(np.mean(inside))
