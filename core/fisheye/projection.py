"""
Fisheye projections
===================

Pixel <-> sky direction for upward-looking fisheye cameras, and detection of
the image circle.

- :data:`PROJECTIONS`: the supported radial mappings.
- :func:`zenith_to_rho`, :func:`rho_to_zenith`: the radial mappings, with
  rho = r / R the distance from the centre in units of the image radius R of
  the field-of-view edge (zenith angle fov / 2).
- :class:`FisheyeCamera`: geometry and orientation of one photo, with
  :meth:`FisheyeCamera.pixel_to_direction`,
  :meth:`FisheyeCamera.direction_to_pixel` and
  :meth:`FisheyeCamera.centered`.
- :func:`detect_image_circle`: centre and radius of the exposed disc of a
  circular fisheye photo.

Conventions (docs/architecture.md)
----------------------------------
Pixel coordinates are OpenCV's: the centre of the top-left pixel is (0, 0),
x right, y down. With ``north_offset_deg = 0`` north is image-up and east
image-left (the sky seen from below); ``north_offset_deg = D`` rotates north D
degrees clockwise on screen; ``mirror`` swaps east and west. With
psi = atan2(dx, -dy) the clockwise screen angle from image-up of a pixel,
azimuth = D - psi (no mirror) or psi - D (mirror). Blender's upward fisheye
camera (rotation_euler = (pi, 0, 0)) is north_offset 180, no mirror.

References
----------
- K. Miyamoto, "Fish eye lens", JOSA 54(8), 1964 (the four mappings).
- I. Kasa, "A circle fitting procedure and its error analysis", IEEE Trans.
  Instrum. Meas. 25(1), 1976.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, cast, overload

import numpy as np

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "PROJECTIONS",
    "FisheyeCamera",
    "detect_image_circle",
    "fit_circle",
    "rho_to_zenith",
    "zenith_to_rho",
]

PROJECTIONS = ("equidistant", "equisolid", "orthographic", "stereographic")
"""Radial mappings: rho = theta/(fov/2); sin(theta/2)/sin(fov/4);
sin(theta)/sin(fov/2); tan(theta/2)/tan(fov/4)."""


def _check_projection(projection: str, fov: float) -> None:
    if projection not in PROJECTIONS:
        raise KasumiInputError(f"unknown projection {projection!r}; use one of {', '.join(PROJECTIONS)}")
    if not (np.isfinite(fov) and 0.0 < fov <= 2 * np.pi):
        raise KasumiInputError(f"field of view {np.degrees(fov):g} deg: expected a value in (0, 360]")
    if projection == "orthographic" and fov > np.pi + 1e-12:
        raise KasumiInputError("the orthographic projection covers at most 180 deg; lower --fov")
    if projection == "stereographic" and fov >= 2 * np.pi:
        raise KasumiInputError("the stereographic projection needs --fov below 360 deg")


def zenith_to_rho(theta: ArrayLike, projection: str = "equidistant", fov: float = np.pi) -> NDArray[np.float64]:
    """Normalised image radius rho = r / R of a zenith angle.

    Parameters
    ----------
    theta : array_like
        Angle from the optical axis (radians).
    projection : str
        One of :data:`PROJECTIONS`.
    fov : float
        Full field of view (radians); rho = 1 at theta = fov / 2.

    Examples
    --------
    >>> round(float(zenith_to_rho(np.pi / 4, "equisolid")), 6)  # sin(22.5)/sin(45)
    0.541196
    """
    _check_projection(projection, fov)
    t: NDArray[np.float64] = np.asarray(theta, dtype=np.float64)
    if projection == "equidistant":
        return t / (fov / 2)
    if projection == "equisolid":
        rho: NDArray[np.float64] = np.sin(t / 2) / np.sin(fov / 4)
        return rho
    if projection == "orthographic":
        rho = np.sin(np.minimum(t, np.pi / 2)) / np.sin(fov / 2)
        return rho
    rho = np.tan(np.minimum(t, np.pi - 1e-9) / 2) / np.tan(fov / 4)
    return rho


def rho_to_zenith(rho: ArrayLike, projection: str = "equidistant", fov: float = np.pi) -> NDArray[np.float64]:
    """Zenith angle (radians) of a normalised image radius; NaN where the
    mapping is undefined (e.g. rho > 1/sin(fov/2) for orthographic).

    Examples
    --------
    >>> round(float(np.degrees(rho_to_zenith(0.5))), 6)
    45.0
    """
    _check_projection(projection, fov)
    r: NDArray[np.float64] = np.asarray(rho, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        if projection == "equidistant":
            return r * (fov / 2)
        if projection == "equisolid":
            s = r * np.sin(fov / 4)
            return np.where(s <= 1, 2 * np.arcsin(np.clip(s, -1, 1)), np.nan)
        if projection == "orthographic":
            s = r * np.sin(fov / 2)
            return np.where(s <= 1, np.arcsin(np.clip(s, -1, 1)), np.nan)
        zen: NDArray[np.float64] = 2 * np.arctan(r * np.tan(fov / 4))
        return zen


@dataclass(frozen=True)
class FisheyeCamera:
    """Geometry and orientation of an upward-looking fisheye photo.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    cx, cy : float
        Centre of the image circle (OpenCV pixel coordinates).
    radius : float
        Image radius R (pixels) of the field-of-view edge (zenith fov / 2).
    projection : str
        One of :data:`PROJECTIONS`.
    fov_deg : float
        Full field of view (degrees).
    north_offset_deg : float
        North is rotated this many degrees clockwise from image-up.
    mirror : bool
        Swap east and west (east image-right for offset 0).

    Examples
    --------
    >>> cam = FisheyeCamera.centered(101, 101)
    >>> z, a, inside = cam.pixel_to_direction(50.0, 0.0)  # top edge centre
    >>> round(float(np.degrees(z)), 3), round(float(np.degrees(a)), 3), bool(inside)
    (89.109, 0.0, True)
    """

    width: int
    height: int
    cx: float
    cy: float
    radius: float
    projection: str = "equidistant"
    fov_deg: float = 180.0
    north_offset_deg: float = 0.0
    mirror: bool = False

    def __post_init__(self) -> None:
        if not (int(self.width) >= 1 and int(self.height) >= 1):
            raise KasumiInputError(f"image size {self.width}x{self.height} is empty")
        for name in ("cx", "cy", "radius", "fov_deg", "north_offset_deg"):
            if not np.isfinite(float(getattr(self, name))):
                raise KasumiInputError(f"fisheye {name} must be a finite number")
        if not float(self.radius) > 0:
            raise KasumiInputError(f"--radius {self.radius}: the image-circle radius must be positive")
        _check_projection(self.projection, np.radians(float(self.fov_deg)))

    @classmethod
    def centered(cls, width: int, height: int, **kwargs: Any) -> FisheyeCamera:
        """The inscribed-circle default: centre ((W-1)/2, (H-1)/2), radius min(W, H)/2."""
        return cls(int(width), int(height), (width - 1) / 2.0, (height - 1) / 2.0, min(width, height) / 2.0, **kwargs)

    @property
    def fov(self) -> float:
        """Full field of view in radians."""
        return float(np.radians(self.fov_deg))

    @property
    def max_zenith(self) -> float:
        """Zenith angle (radians) at the image-circle edge (fov / 2)."""
        return self.fov / 2

    def pixel_to_direction(
        self, x: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Sky direction of pixel positions.

        Parameters
        ----------
        x, y : array_like
            Pixel coordinates (OpenCV convention).

        Returns
        -------
        zenith, azimuth : ndarray
            Radians; azimuth in [0, 2 pi) from north towards east.
        inside : ndarray of bool
            Inside the image circle (rho <= 1) with a defined mapping.
        """
        dx = np.asarray(x, dtype=np.float64) - self.cx
        dy = np.asarray(y, dtype=np.float64) - self.cy
        rho = np.hypot(dx, dy) / self.radius
        zen = rho_to_zenith(rho, self.projection, self.fov)
        inside = (rho <= 1.0) & np.isfinite(zen)
        psi = np.arctan2(dx, -dy)
        d = np.radians(self.north_offset_deg)
        az = (psi - d) if self.mirror else (d - psi)
        az = np.mod(az, 2 * np.pi)
        return np.where(inside, zen, np.nan_to_num(zen, nan=np.pi)), az, inside

    def direction_to_pixel(
        self, zenith: ArrayLike, azimuth: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel position (x, y) of sky directions (radians); directions
        outside the field of view map beyond the circle (rho > 1)."""
        zen = np.asarray(zenith, dtype=np.float64)
        az = np.asarray(azimuth, dtype=np.float64)
        d = np.radians(self.north_offset_deg)
        psi = (az + d) if self.mirror else (d - az)
        r = zenith_to_rho(zen, self.projection, self.fov) * self.radius
        return self.cx + r * np.sin(psi), self.cy - r * np.cos(psi)

    def with_circle(self, cx: float, cy: float, radius: float) -> FisheyeCamera:
        """A copy with another image circle."""
        from dataclasses import replace

        return replace(self, cx=float(cx), cy=float(cy), radius=float(radius))

    def pixel_scale(self) -> float:
        """Approximate angular size of one pixel at the centre (radians)."""
        return float(rho_to_zenith(1.0 / self.radius, self.projection, self.fov))

    def edge_rho(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Distance from the circle's centre in units of the radius (1 at the field-of-view edge)."""
        return (
            np.hypot(np.asarray(x, dtype=np.float64) - self.cx, np.asarray(y, dtype=np.float64) - self.cy) / self.radius
        )


# --------------------------------------------------------------------------
# Image circle
# --------------------------------------------------------------------------


def fit_circle(x: ArrayLike, y: ArrayLike) -> tuple[float, float, float]:
    """Algebraic least-squares circle (Kasa 1976) through points (x, y).

    Examples
    --------
    >>> t = np.linspace(0, 3, 20)
    >>> [round(v, 6) for v in fit_circle(3 + 2 * np.cos(t), -1 + 2 * np.sin(t))]
    [3.0, -1.0, 2.0]
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    mx, my = x.mean(), y.mean()
    u, v = x - mx, y - my
    A = np.stack([u, v, np.ones_like(u)], axis=1)
    b = u * u + v * v
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    a, bb, c = sol
    cx, cy = a / 2, bb / 2
    r = np.sqrt(max(c + cx * cx + cy * cy, 0.0))
    return float(cx + mx), float(cy + my), float(r)


def _circle_ransac(
    x: NDArray[np.float64], y: NDArray[np.float64], tol: float, trials: int = 250, seed: int = 0
) -> NDArray[np.bool_]:
    """Best 3-point circle by inlier count (vectorised RANSAC)."""
    rng = np.random.default_rng(seed)
    n = len(x)
    idx = rng.integers(0, n, size=(trials, 3))
    x1, x2, x3 = x[idx].T
    y1, y2, y3 = y[idx].T
    d = 2 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
    ok = np.abs(d) > 1e-9
    d = np.where(ok, d, 1.0)
    s1, s2, s3 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2, x3 * x3 + y3 * y3
    ux = (s1 * (y2 - y3) + s2 * (y3 - y1) + s3 * (y1 - y2)) / d
    uy = (s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1)) / d
    ur = np.hypot(x1 - ux, y1 - uy)
    # the distances by sqrt of the squares (pixel coordinates: no overflow to guard against, which np.hypot pays
    # for): 0.3 against 2.8 ms for 250 x 600, and the same inliers as np.hypot in 450 M random comparisons
    dx, dy = x[None, :] - ux[:, None], y[None, :] - uy[:, None]
    res = np.abs(np.sqrt(dx * dx + dy * dy) - ur[:, None])
    score = np.where(ok, (res < tol).sum(axis=1), -1)
    best = int(np.argmax(score))
    inliers: NDArray[np.bool_] = res[best] < tol
    return inliers


def _robust_circle(
    x: NDArray[np.float64], y: NDArray[np.float64], tol: float = 1.5, iterations: int = 4
) -> tuple[float, float, float, NDArray[np.bool_]]:
    keep = _circle_ransac(x, y, tol) if len(x) >= 3 else np.ones(len(x), dtype=bool)
    cx = cy = r = np.nan
    for _ in range(iterations):
        if keep.sum() < 8:
            break
        cx, cy, r = fit_circle(x[keep], y[keep])
        res = np.abs(np.hypot(x - cx, y - cy) - r)
        mad = np.median(res[keep]) * 1.4826 + 1e-6
        keep = res <= max(3 * mad, 0.5 * tol)
    return cx, cy, r, keep


@overload
def detect_image_circle(image: object, *, return_details: Literal[False] = False) -> tuple[float, float, float]: ...
@overload
def detect_image_circle(
    image: object, *, return_details: Literal[True]
) -> tuple[tuple[float, float, float], dict[str, Any]]: ...
def detect_image_circle(
    image: object, *, return_details: bool = False
) -> tuple[float, float, float] | tuple[tuple[float, float, float], dict[str, Any]]:
    """Centre and radius of the exposed disc of a circular fisheye image.

    The disc is separated from the dark border by a threshold between the
    border level and the sky level (1st and 60th luminance percentiles);
    small bright specks such as burned-in text are removed by a morphological
    opening and by keeping the largest component; its outline, minus the
    parts on the frame edge (a circle cropped by the frame), gets a robust
    circle fit; edge points are then refined to sub-pixel accuracy along
    radial rays on the full-resolution image (where the luminance crosses
    half-way between the inside and outside levels) and refitted.

    Parameters
    ----------
    image : ndarray (H, W, 3) or (H, W), or SkyImage
        Linear RGB or luminance.
    return_details : bool
        Also return a dict (``edge_points``, ``rms_px``, ``cropped``).

    Returns
    -------
    (cx, cy, radius) : tuple of float
        OpenCV pixel coordinates; the radius is that of the circle's edge
        (a rendered W x W inscribed circle gives ((W-1)/2, (W-1)/2, W/2)).

    Raises
    ------
    KasumiInputError
        When no disc with a dark surround can be found (give --center and
        --radius).
    """
    arr = np.asarray(getattr(image, "rgb", image), dtype=np.float32)
    H, W = arr.shape[:2]
    scale = max(1, int(np.ceil(max(H, W) / 512)))
    fx, fy, cropped, levels = _disc_outline(arr, scale)
    cx, cy, r, keep = _robust_circle(fx, fy, tol=1.5 * scale)
    if not (np.isfinite(r) and r > 0.05 * min(H, W)):
        raise _circle_failure()
    res = np.abs(np.hypot(fx - cx, fy - cy) - r)[keep]
    rms, pts_out = float(np.sqrt(np.mean(res**2))), np.stack([fx, fy], axis=1)
    ex, ey = _radial_edges(arr, cx, cy, r, scale, levels)
    if len(ex) >= 40:
        cx2, cy2, r2, keep2 = _robust_circle(ex, ey, tol=1.0)
        if np.isfinite(r2) and abs(r2 - r) < 3 * scale + 3:
            cx, cy, r = cx2, cy2, r2
            res = np.abs(np.hypot(ex - cx, ey - cy) - r)[keep2]
            rms, pts_out = float(np.sqrt(np.mean(res**2))), np.stack([ex, ey], axis=1)
        else:
            rms = float("nan")
    result = (float(cx), float(cy), float(r))
    if return_details:
        return result, {"edge_points": pts_out, "rms_px": rms, "cropped": cropped, "downsample": scale}
    return result


def _circle_failure() -> KasumiInputError:
    return KasumiInputError(
        "cannot find the fisheye image circle (no dark border around a bright disc); give --center X Y and --radius R"
    )


def _luminance(a: NDArray[np.floating[Any]]) -> NDArray[np.floating[Any]]:
    y = a if a.ndim == 2 else a[..., 0] * 0.2126 + a[..., 1] * 0.7152 + a[..., 2] * 0.0722
    if a.ndim != 2 and np.isfinite(y).all():  # a fresh array with nothing to replace (nan_to_num: four passes)
        return y
    return np.nan_to_num(y, nan=0.0, posinf=0.0, neginf=0.0)


DISC_PERCENTILES = (60, 80, 92)
"""Luminance percentiles tried, in order, for the exposed disc's level (:func:`detect_image_circle`)."""


def _disc_outline(
    arr: NDArray[np.floating[Any]], scale: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool, tuple[float, float]]:
    """Full-resolution points of the exposed disc's outline (off the frame edge), whether the frame crops it, and
    the (dark, bright) levels; on a strided grid (the full image is never filtered; the opening removes the
    isolated noisy pixels this lets through, burned-in text too)."""
    import cv2

    small = _luminance(arr[scale // 2 :: scale, scale // 2 :: scale]) if scale > 1 else _luminance(arr)
    small = np.ascontiguousarray(small, dtype=np.float32)
    sh, sw = small.shape
    levels = np.percentile(small, (1, *DISC_PERCENTILES))  # one partial sort for all (the values of one call each)
    dark = float(levels[0])
    # the sky level: the 60th percentile of a disc filling the frame; a small disc (radius 0.25 x the short
    # side of a 16:9 frame covers 11 % of it) lies above the 60th, so higher percentiles are tried in turn
    bright = next((float(b) for b in levels[1:] if b > dark * 1.5 + 1e-12), None)
    if bright is None:
        raise _circle_failure()
    mask: NDArray[np.uint8] = (small > dark + 0.1 * (bright - dark)).astype(np.uint8)
    k = max(3, (min(sh, sw) // 60) | 1)
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    mask = cast("NDArray[np.uint8]", opened)  # uint8 kept
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        raise _circle_failure()
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    contours, _ = cv2.findContours((labels == big).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    on_frame = (pts[:, 0] <= 1) | (pts[:, 1] <= 1) | (pts[:, 0] >= sw - 2) | (pts[:, 1] >= sh - 2)
    cropped = bool(on_frame.mean() > 0.02)
    pts = pts[~on_frame]
    if len(pts) < 20 or stats[big, cv2.CC_STAT_AREA] < 0.05 * sh * sw:
        raise _circle_failure()
    # a point of the small grid covers scale x scale full-resolution pixels
    fx, fy = pts[:, 0] * scale + scale // 2, pts[:, 1] * scale + scale // 2
    if len(fx) > 600:  # the RANSAC cost grows with the outline length
        sel = np.linspace(0, len(fx) - 1, 600).astype(int)
        fx, fy = fx[sel], fy[sel]
    return fx, fy, cropped, (float(dark), float(bright))


def _radial_edges(
    arr: NDArray[np.floating[Any]], cx: float, cy: float, r: float, scale: int, levels: tuple[float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel edge points along 720 radial rays on the full image: where the luminance crosses half-way
    between the inside and the outside levels (rays that leave the image or show no edge are skipped)."""
    import cv2

    H, W = arr.shape[:2]
    dark, bright = levels
    angles = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    span = 4.0 * scale + 3.0
    steps = np.arange(-span, span + 1e-9, 0.25)
    rr = r + steps
    px = cx + np.cos(angles)[:, None] * rr[None, :]
    py = cy + np.sin(angles)[:, None] * rr[None, :]
    valid_ray = (px.min(axis=1) >= 0) & (py.min(axis=1) >= 0) & (px.max(axis=1) <= W - 1) & (py.max(axis=1) <= H - 1)
    if not valid_ray.any():
        return np.zeros(0), np.zeros(0)
    src = arr if arr.ndim == 2 or arr.shape[2] in (1, 3, 4) else arr[..., :3]
    sampled = cv2.remap(
        np.ascontiguousarray(src), px[valid_ray].astype(np.float32), py[valid_ray].astype(np.float32), cv2.INTER_LINEAR
    )
    prof = _luminance(cast("NDArray[np.floating[Any]]", sampled))  # remap keeps the image's float dtype
    m = len(steps)
    inner, outer = np.median(prof[:, : m // 5], axis=1), np.median(prof[:, -m // 5 :], axis=1)
    half = 0.5 * (inner + outer)
    above = prof > half[:, None]
    idx = m - 1 - np.argmax(above[:, ::-1], axis=1)  # last sample above the half level, walking outwards
    ok = (inner > outer + 0.25 * (bright - dark)) & (idx < m - 1) & above.any(axis=1)
    i0 = np.clip(idx, 0, m - 2)
    rows = np.arange(len(prof))
    p0, p1 = prof[rows, i0], prof[rows, i0 + 1]
    redge = rr[i0] + np.clip((p0 - half) / np.where(p0 != p1, p0 - p1, 1.0), 0.0, 1.0) * 0.25
    ang = angles[valid_ray]
    return (cx + np.cos(ang) * redge)[ok], (cy + np.sin(ang) * redge)[ok]
