"""
Sun detection in fisheye sky photos
===================================

Finds the solar disc in an upward fisheye photo (or a panorama) so the sun direction can be
taken from the image when no place/time is given.

- :func:`detect_sun`: the sun's pixel and direction, or None when no
  plausible sun is visible.
- :class:`SunDetection`: the result with its diagnostics.

Method
------
Candidates are connected blobs of clipped pixels inside the image circle
(8-bit and 16-bit photos), or, when nothing is clipped (HDR/EXR, dim
exposures), of pixels above half the peak luminance. Each blob gets
features that separate the sun from its impostors:

- *solidity* and *compactness* (the radius of the largest inscribed circle
  over the equivalent radius) reject burned-in text, streaks and irregular
  clipped clouds;
- an angular size limit rejects large diffuse bright regions (a cloud deck
  around a hidden sun is not a sun);
- the *glow* (mean luminance in a ring around the blob over the sky median)
  rewards the aureole that surrounds the real sun and not lens-flare ghosts;
- area favours the sun over smaller ghosts;
- the *aureole*: the sky must brighten towards the blob in most directions (three rings,
  compared sector by sector, :data:`AUREOLE_MIN_FALLOFF`); a candidate with one is preferred
  to any without (a clipped reflection near the horizon, a sunlit wall). When no clipped blob
  has one, unclipped peaks away from the clipped pixels are candidates too (the sun of a short
  exposure, unsaturated beside a clipped reflection). With an expected sun (place and time)
  the candidate nearest it is taken (:data:`EXPECTED_MIN_SCORE`); the others are reported.

A panorama is turned so that no candidate crosses its left/right seam (blobs wrap around).
:func:`refine_detection` measures a detection made in a reduced copy again at full
resolution in a window around it.

The position is the centroid of the blob's *core*: for large clipped blobs
(bloom) the pixels at least half the inscribed radius away from the blob's
edge (thin streaks and flare spikes attached to the bloom drop out), for
small blobs a luminance-weighted centroid with sub-pixel accuracy.

References
----------
- OpenCV 4 ``connectedComponentsWithStats``, ``distanceTransform``,
  ``convexHull`` (Suzuki & Abe 1985 contours).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NotRequired, Protocol, TypedDict, cast

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError

__all__ = [
    "HDR_MAX_RING_FRACTION",
    "HDR_MIN_PEAK_CONTRAST",
    "MAX_ELONGATION",
    "MAX_SUN_BLOB_RADIUS_DEG",
    "MIN_COMPACTNESS",
    "MIN_SOLIDITY",
    "RIM_MARGIN",
    "SunDetection",
    "detect_sun",
    "refine_detection",
]

MAX_SUN_BLOB_RADIUS_DEG = 14.0
"""Largest equivalent angular radius of a clipped sun blob (disc + bloom).
Real bloom measured on the SKIPP'D photo: about 8 deg; a larger clipped
region is a bright cloud, not a visible disc."""

MIN_COMPACTNESS = 0.75
"""Smallest inscribed-radius / equivalent-radius ratio of a clipped blob
(about 0.9 for a disc with bloom, even with a flare streak through it; 0.2
for text glyphs and streaks; 0.65 for the most compact clipped cloud
fragment of the UCEEB photo)."""

MIN_SOLIDITY = 0.85
"""Smallest area / convex-hull area (0.95 for a disc with bloom, about 0.8
for clipped cloud fragments)."""

MAX_ELONGATION = 2.5
"""Largest ratio of the principal axes of a blob (second moments)."""

HDR_MIN_PEAK_CONTRAST = 30.0
"""Without clipping, the peak must exceed the sky median this many times to
be a sun disc rather than a bright patch of sky or cloud."""

HDR_MAX_RING_FRACTION = 0.25
"""Without clipping, the mean luminance just outside the blob must stay below
this fraction of the peak (a disc stands out of its surroundings; a bright
diffuse region does not)."""

RIM_MARGIN = 0.006
"""Fraction of the image radius ignored at the circle's rim, where lens
vignetting edges, JPEG ringing and burned-in labels touch the disc."""

_MIN_AREA_PX = 3
_MIN_SHAPE_AREA_PX = 30
_LARGE_BLOB_PX = 200
_MAX_CANDIDATES = 24


@dataclass(frozen=True)
class SunDetection:
    """The sun found in a fisheye photo.

    Attributes
    ----------
    x, y : float
        Pixel position (OpenCV convention: centre of the top-left pixel is
        (0, 0), x right, y down).
    zenith_deg, azimuth_deg : float
        Its sky direction through the camera model (azimuth from north
        towards east).
    radius_px : float
        Equivalent radius of the detected blob (disc plus bloom).
    confidence : float
        0..1: compactness and solidity of the blob and its margin over the
        next-best candidate.
    area_px : int
        Pixels in the blob.
    saturated_fraction : float
        Fraction of the blob's pixels that are clipped (0 for HDR).
    method : str
        ``"saturated"`` (clipped blob) or ``"peak"`` (HDR/unclipped peak).
    compactness, solidity, glow : float
        The blob's features (see module docstring).
    candidates : int
        Number of candidate blobs that passed the shape tests.
    aureole : float
        How much brighter the sky is just outside the blob than 5 degrees further out
        (:data:`AUREOLE_MIN_FALLOFF`).
    sunlike : bool
        The sky falls off around it as around the sun.
    alternatives : tuple of (x, y, method, sunlike)
        The other candidates, best first.
    """

    x: float
    y: float
    zenith_deg: float
    azimuth_deg: float
    radius_px: float
    confidence: float
    area_px: int
    saturated_fraction: float
    method: str
    compactness: float
    solidity: float
    glow: float
    candidates: int
    aureole: float = 0.0
    sunlike: bool = False
    alternatives: tuple[tuple[float, float, str, bool], ...] = ()

    @property
    def pixel(self) -> tuple[float, float]:
        return (self.x, self.y)


class _Camera(Protocol):
    """What the search reads of a camera: :class:`core.fisheye.FisheyeCamera`, ``EquirectCamera``,
    ``PerspectiveCamera`` or a :class:`_WindowCamera` of one (``sky_mask`` too where there is one)."""

    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def radius(self) -> float: ...
    @property
    def fov_deg(self) -> float: ...
    @property
    def max_zenith(self) -> float: ...
    def pixel_scale(self) -> float: ...
    def pixel_to_direction(
        self, x: Any, y: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]: ...
    def direction_to_pixel(self, zenith: Any, azimuth: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def edge_rho(self, x: Any, y: Any) -> NDArray[np.float64]: ...


class _Pixels(Protocol):
    """What the search reads of an image (:class:`core.io.images.SkyImage`)."""

    @property
    def rgb(self) -> NDArray[np.float32]: ...
    @property
    def saturated(self) -> NDArray[np.bool_]: ...
    @property
    def invalid(self) -> NDArray[np.bool_]: ...


class _Windowed(Protocol):
    """An image :func:`refine_detection` can cut a full-resolution window from (``SkyImage``, ``CodedPixels``)."""

    @property
    def shape(self) -> tuple[int, int]: ...
    def window(self, y0: int, y1: int, cols: NDArray[np.intp]) -> _Pixels: ...


class _Candidate(TypedDict):
    """One measured blob (:func:`_measure_blob`)."""

    x: float
    y: float
    r: float
    a: int
    compact: float
    solidity: float
    glow: float
    score: float
    sat_frac: float
    method: str
    falloff: float
    sunlike: bool


class _Search(TypedDict):
    """The pixels the search looks at (:func:`_prepare`) and the ``near`` window of :func:`detect_sun`."""

    lum: _Luminance
    allowed: NDArray[np.bool_]
    sky_median: float
    sat: NDArray[np.bool_]
    n_sat: int
    camera: _Camera
    shape: tuple[int, int]
    near: NotRequired[tuple[float, float, float] | None]


_LUMA = np.array([[0.2126, 0.7152, 0.0722]], dtype=np.float32)  # Rec. 709 / sRGB Y


def _luminance(rgb: NDArray[np.float32]) -> NDArray[np.float32]:
    """Relative luminance, NaN/inf -> 0 (only relative brightness matters)."""
    import cv2

    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    if rgb.size == 0:
        return np.zeros(rgb.shape[:2], np.float32)
    y = cast("NDArray[np.float32]", cv2.transform(rgb, _LUMA))  # one pass, several times faster than numpy
    y = y.reshape(rgb.shape[:2])
    m = float(y.max())
    if not np.isfinite(m) or float(y.min()) < 0.0:
        y = np.nan_to_num(y, nan=0.0, posinf=0.0, neginf=0.0)
        np.maximum(y, 0.0, out=y)
    return y


def _sky_disc_mask(camera: _Camera, shape: tuple[int, int]) -> tuple[NDArray[np.bool_], float]:
    """Pixels inside the image circle and above the horizon; also the
    usable radius in pixels."""
    H, W = shape
    zmax = min(np.pi / 2, float(camera.max_zenith))
    if hasattr(camera, "sky_mask"):  # a panorama: the rows above the horizon
        return camera.sky_mask(zmax * (1.0 - RIM_MARGIN)), zmax * (1.0 - RIM_MARGIN) / camera.pixel_scale()
    # radius of the horizon (zenith 90 deg), or of the circle when fov < 180
    zmax = min(np.pi / 2, np.radians(float(camera.fov_deg)) / 2)
    hx, hy = camera.direction_to_pixel(np.array([zmax]), np.array([0.0]))
    r_h = float(np.hypot(float(hx[0]) - camera.cx, float(hy[0]) - camera.cy))
    r_use = min(r_h, float(camera.radius)) * (1.0 - RIM_MARGIN) - 1.0
    yy, xx = np.ogrid[:H, :W]
    mask = (xx - camera.cx) ** 2 + (yy - camera.cy) ** 2 <= r_use**2
    return mask, r_use


def _pixels_per_degree(camera: _Camera, x: float, y: float) -> float:
    """Local image scale at (x, y): pixels per degree (geometric mean of the
    radial and tangential scales, from the camera model)."""
    pts_x = np.array([x - 1.0, x + 1.0, x, x])
    pts_y = np.array([y, y, y - 1.0, y + 1.0])
    zen, az, _ = camera.pixel_to_direction(pts_x, pts_y)
    zen = np.asarray(zen, dtype=np.float64)
    az = np.asarray(az, dtype=np.float64)
    v = np.stack([np.sin(zen) * np.sin(az), np.sin(zen) * np.cos(az), np.cos(zen)], axis=-1)
    a1 = np.degrees(np.arccos(np.clip(np.dot(v[0], v[1]), -1, 1)))
    a2 = np.degrees(np.arccos(np.clip(np.dot(v[2], v[3]), -1, 1)))
    s = np.sqrt(max(a1, 1e-9) * max(a2, 1e-9)) / 2.0
    return 1.0 / s if np.isfinite(s) and s > 0 else float(camera.radius) / 90.0


def _fill_small_holes(mask: NDArray[np.bool_], max_hole: int) -> NDArray[np.bool_]:
    """Fill holes up to ``max_hole`` pixels (JPEG speckle inside a clipped
    disc) but not the counters of glyphs such as 'O' (holes as big as the
    strokes)."""
    import cv2

    inv = (~mask).astype(np.uint8)
    n, lab, st, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n <= 1:
        return mask
    # components touching the crop border are the outside, never holes
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    small = st[:, cv2.CC_STAT_AREA] <= max_hole
    small[border] = False
    small[0] = False  # label 0 of the inverted crop is the blob itself
    filled: NDArray[np.bool_] = mask | small[lab]
    return filled


def _blob_features(blob: NDArray[np.bool_]) -> tuple[float, float, float, float, tuple[float, float]]:
    """compactness, solidity, elongation, inscribed radius, and the
    centroid (crop coordinates) of the blob's core."""
    import cv2

    padded: NDArray[np.uint8] = np.pad(blob.astype(np.uint8), 1)
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    # a pixel-sampled disc of radius r has max distance ~ r + 0.5 (pixel centres)
    r_in = float(dist.max())
    # compactness on the whole blob: a thin streak barely changes it, a
    # ragged cloud fragment has a small inscribed circle for its area
    area0 = float(blob.sum())
    r_eq0 = np.sqrt(area0 / np.pi)
    compact = min(1.0, (r_in - 0.5) / max(r_eq0 - 0.5, 1e-6)) if area0 > 4 else min(1.0, r_in / max(r_eq0, 1e-6))
    if r_in >= 4.0:
        # judge the shape without thin attachments (flare streaks, spikes):
        # an opening with a disc of half the inscribed radius (at most 7 px)
        # removes them
        k = min(int(r_in), 15) | 1
        opened = cv2.morphologyEx(padded, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        if opened.any():
            padded = cast("NDArray[np.uint8]", opened)  # uint8 kept
            blob = opened[1:-1, 1:-1].astype(bool)
    area = float(blob.sum())
    contours, _ = cv2.findContours(padded, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]) if contours else np.zeros((1, 2), np.int32)
    hull = cv2.convexHull(pts)
    hull_area = float(cv2.contourArea(hull))
    # contour areas are measured between pixel centres: add the half-pixel rim
    hull_area += 0.5 * float(cv2.arcLength(hull, True)) + 1.0
    solidity = min(1.0, area / max(hull_area, 1.0))
    ys, xs = np.nonzero(blob)
    if len(xs) >= 3:
        cov = np.cov(np.stack([xs, ys]).astype(np.float64)) + np.eye(2) / 12.0
        ev = np.linalg.eigvalsh(cov)
        elong = float(np.sqrt(ev[1] / max(ev[0], 1e-9)))
    else:
        elong = 1.0
    if r_in >= 3.0:
        core = dist >= 0.5 * r_in
        cy_, cx_ = np.nonzero(core)
        centre = (float(cx_.mean()), float(cy_.mean()))
    else:
        centre = (float(xs.mean()), float(ys.mean()))
    return compact, solidity, elong, r_in, centre


def _weighted_centroid(
    lum_crop: NDArray[np.float32], blob: NDArray[np.bool_], level_lo: float, level_hi: float
) -> tuple[float, float]:
    """Sub-pixel centroid of a small blob: the blob dilated by one pixel,
    each pixel weighted by how far it is from the background level to the
    clip (or peak) level."""
    import cv2

    region = cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    span = max(level_hi - level_lo, 1e-12)
    w = np.clip((lum_crop - level_lo) / span, 0.0, 1.0) * region
    total = float(w.sum())
    if not total > 0:
        ys, xs = np.nonzero(blob)
        return float(xs.mean()), float(ys.mean())
    ys, xs = np.indices(w.shape)
    return float((w * xs).sum() / total), float((w * ys).sum() / total)


class _Luminance:
    """Luminance on demand: the clipped-blob path only needs it around a
    few candidates, which saves most of the work on large photos."""

    def __init__(self, rgb: NDArray[np.float32]) -> None:
        self.rgb = rgb
        self.full: NDArray[np.float32] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.rgb.shape[:2]
        return h, w

    def all(self) -> NDArray[np.float32]:
        if self.full is None:
            self.full = _luminance(self.rgb)
        return self.full

    def crop(self, y0: int, y1: int, x0: int, x1: int, step: int = 1) -> NDArray[np.float32]:
        if self.full is not None:
            return self.full[y0:y1:step, x0:x1:step]
        return _luminance(self.rgb[y0:y1:step, x0:x1:step])


EXPECTED_MIN_SCORE = 0.25
"""With an expected sun (place and time), a candidate at least this fraction of the best
candidate's score that lies nearer the expected direction is taken instead (a bright
reflection or building outscoring the sun)."""

AUREOLE_RINGS_DEG = (0.0, 2.5, 5.0)
"""Inner edges (beyond the blob's glow ring radius, 1.5 equivalent radii + 1 pixel) of the three
1-degree rings whose mean luminance traces the brightness around a candidate."""

AUREOLE_MIN_FALLOFF = 0.08
"""A candidate has a sun-like aureole when the sky around it brightens towards it: the innermost
ring brighter than the middle one and at least this fraction brighter than the outermost (5
degrees further; beyond, the horizon's own brightening may take over). Forward (Mie) scattering
and the lens's glare put such a falloff around the sun (measured: 0.21 on the SKIPP'D photo, 0.39
and 3.0 on the bpy sunset and sunrise, 0.18-0.65 on the rendered skies of
tests/test_sun_detect_candidates.py); a clipped reflection or a sunlit wall without glare sits on
the sky's own level (0.02-0.03 near the horizon there, where the sky's gradient is steepest). A
flare ghost or a reflection with glare of its own has a falloff too: the shape, size and glow
score decide then, or the expected sun."""

UNSATURATED_MIN_DISTANCE_PX = 3
"""Peaks closer than this to a clipped pixel belong to that blob's halo, not to an unsaturated sun."""


def _pick_expected(results: list[_Candidate], camera: _Camera, expected: tuple[float, float] | None) -> int:
    """Index of the candidate nearest the expected (zenith, azimuth) among those scoring
    at least :data:`EXPECTED_MIN_SCORE` of the best (sun-like ones first, :data:`AUREOLE_MIN_FALLOFF`);
    0 without a better one."""
    if expected is None or len(results) < 2:
        return 0
    ez, ea = (float(v) for v in expected)
    e = np.array([np.sin(ez) * np.sin(ea), np.sin(ez) * np.cos(ea), np.cos(ez)])
    zen, az, _ = camera.pixel_to_direction(np.array([r["x"] for r in results]), np.array([r["y"] for r in results]))
    v = np.stack([np.sin(zen) * np.sin(az), np.sin(zen) * np.cos(az), np.cos(zen)], axis=-1)
    ang = np.arccos(np.clip(v @ e, -1, 1))
    ok = np.array([r["score"] >= EXPECTED_MIN_SCORE * results[0]["score"] for r in results])
    sunlike = np.array([r["sunlike"] for r in results]) & ok
    ang = np.where(sunlike if sunlike.any() else ok, ang, np.inf)
    return int(np.argmin(ang))


AUREOLE_SECTORS = 8
"""The rings are compared direction by direction (sectors of 45 degrees, those with pixels in all
three rings), and the median taken: the sky's own gradient (brighter towards the horizon) raises
the rings on one side as much as it lowers them on the other; the sun's aureole lowers them all."""


def _aureole(
    lum: _Luminance, allowed: NDArray[np.bool_], x: float, y: float, r0: float, ppd: float
) -> tuple[float, bool, float]:
    """(relative falloff of the rings around a candidate (:data:`AUREOLE_RINGS_DEG`), the median over
    :data:`AUREOLE_SECTORS`; whether the inner ring is brighter than the middle one; the innermost
    ring's mean)."""
    w = max(2.0, ppd)
    edges = [r0 + d * ppd for d in AUREOLE_RINGS_DEG]
    R = edges[-1] + w
    H, W = lum.shape
    x0, x1 = max(0, int(x - R - 1)), min(W, int(x + R + 2))
    y0, y1 = max(0, int(y - R - 1)), min(H, int(y + R + 2))
    if x1 <= x0 or y1 <= y0:
        return 0.0, False, float("nan")
    step = max(1, int((y1 - y0) // 96))  # a large aureole is traced on a grid of at most ~100 x 100 pixels
    yy, xx = np.mgrid[y0:y1:step, x0:x1:step]
    dx, dy = xx - x, yy - y
    d = np.sqrt(dx * dx + dy * dy)  # pixel offsets: np.hypot's overflow guard is 8x the time here
    ring = np.full(d.shape, -1, np.int64)
    for k, e in enumerate(edges):
        ring[(d >= e) & (d <= e + w)] = k
    keep = (ring >= 0) & allowed[y0:y1:step, x0:x1:step]
    if not keep.any():
        return 0.0, False, float("nan")
    sector = (np.floor((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * AUREOLE_SECTORS).astype(np.int64)) % AUREOLE_SECTORS
    key = (sector * 3 + ring)[keep]
    vals = lum.crop(y0, y1, x0, x1, step)[keep].astype(np.float64)
    cnt = np.bincount(key, minlength=3 * AUREOLE_SECTORS).reshape(AUREOLE_SECTORS, 3)
    tot = np.bincount(key, weights=vals, minlength=3 * AUREOLE_SECTORS).reshape(AUREOLE_SECTORS, 3)
    inner = float(tot[:, 0].sum() / max(cnt[:, 0].sum(), 1)) if cnt[:, 0].sum() else float("nan")
    ok = (cnt > 0).all(axis=1)
    if ok.sum() < AUREOLE_SECTORS // 2:
        return 0.0, False, inner
    m = tot[ok] / cnt[ok]
    if not (m[:, 2] > 0).all():
        return 0.0, False, inner
    falloff = float(np.median(m[:, 0] / m[:, 2] - 1.0))
    first = float(np.median(m[:, 0] / np.maximum(m[:, 1], 1e-30) - 1.0))
    return falloff, bool(first > 0), inner


def _ordered(results: list[_Candidate]) -> list[_Candidate]:
    """Candidates best first: a sun-like aureole first (:data:`AUREOLE_MIN_FALLOFF`), then the score."""
    return sorted(results, key=lambda d: (not d["sunlike"], -d["score"]))


def detect_sun(
    image: _Pixels,
    camera: _Camera,
    valid_mask: NDArray[np.bool_] | None = None,
    expected: tuple[float, float] | None = None,
    near: tuple[float, float, float] | None = None,
) -> SunDetection | None:
    """Find the solar disc in an upward fisheye photo (or a panorama).

    Parameters
    ----------
    image : core.io.images.SkyImage
        Linear RGB with ``saturated`` and ``invalid`` masks.
    camera : core.fisheye.FisheyeCamera
        Image circle, projection and orientation (or an EquirectCamera: blobs then wrap
        around the left and right edges).
    valid_mask : ndarray of bool, optional
        (H, W), False where pixels must be ignored (obstacles, a mask the
        user painted). The area outside the image circle and below the
        horizon is always ignored.
    expected : (zenith, azimuth) in radians, optional
        Where the sun should be (place and time): picks between candidates
        (:data:`EXPECTED_MIN_SCORE`); the estimator reports the remaining
        disagreement (``sun_disagreement_deg``).
    near : (x, y, radius) in pixels, optional
        Measure only the blobs whose bounding box comes this close to (x, y) (a disc found in a
        reduced copy, measured again: :func:`refine_detection`); the sky around them is measured
        as without it.

    Returns
    -------
    SunDetection or None
        None when no plausible sun is visible (sun behind clouds, a large
        diffuse bright region, only text or flare, an empty sky). Never
        raises for image content. Among several candidates one with a
        sun-like aureole is preferred (:data:`AUREOLE_MIN_FALLOFF`): a clipped
        reflection or a bright building beside the sun is not taken for it, and
        an unsaturated sun (a short exposure) is found beside clipped blobs
        that have none.

    Raises
    ------
    KasumiInputError
        When ``camera`` or ``valid_mask`` do not match the image size.

    Examples
    --------
    >>> from core.io.images import SkyImage
    >>> from core.fisheye import FisheyeCamera
    >>> rgb = np.full((101, 101, 3), 0.2, np.float32)
    >>> yy, xx = np.mgrid[:101, :101]
    >>> disc = (xx - 70) ** 2 + (yy - 40) ** 2 <= 9
    >>> rgb[disc] = 1.0
    >>> img = SkyImage(rgb=rgb, saturated=disc, invalid=np.zeros((101, 101), bool))
    >>> d = detect_sun(img, FisheyeCamera.centered(101, 101))
    >>> round(d.x, 2), round(d.y, 2)
    (70.0, 40.0)
    """
    rgb = np.asarray(image.rgb)
    if rgb.ndim != 3 or rgb.shape[0] < 4 or rgb.shape[1] < 4:
        return None
    H, W = rgb.shape[:2]
    if (int(camera.width), int(camera.height)) != (W, H):
        raise KasumiInputError(
            f"the fisheye camera is for a {camera.width}x{camera.height} image but the image is {W}x{H}; "
            "build the camera for this image (or rescale --center/--radius)"
        )
    if valid_mask is not None and np.shape(valid_mask) != (H, W):
        raise KasumiInputError(f"the valid-pixel mask has shape {np.shape(valid_mask)}, expected ({H}, {W})")
    return _detect(image, camera, valid_mask, expected, near)


def _detect(
    image: _Pixels,
    camera: _Camera,
    valid_mask: NDArray[np.bool_] | None,
    expected: tuple[float, float] | None,
    near: tuple[float, float, float] | None,
    lum: NDArray[np.float32] | None = None,
) -> SunDetection | None:
    """:func:`detect_sun` of checked arguments; ``lum`` the image's :func:`_luminance` where known already
    (a panorama's seam test computes it, and its columns turned are those of the turned panorama)."""
    shift, lum = _seam_shift(image, camera, lum)
    if shift:
        return _detect_rolled(image, camera, valid_mask, expected, shift, near, lum)
    ctx = _prepare(image, camera, valid_mask, lum)
    if ctx is None:
        return None
    ctx["near"] = near
    results = _saturated_candidates(ctx) if ctx["n_sat"] >= _MIN_AREA_PX else []
    if not any(r["sunlike"] for r in results):
        results += _peak_candidates(ctx, beside_clipped=bool(results) or ctx["n_sat"] > 0)
    if not results:
        return None
    results = _ordered(results)
    pick = _pick_expected(results, camera, expected)
    if pick:
        results.insert(0, results.pop(pick))
    return _detection(results, camera)


def _is_panorama(camera: _Camera) -> bool:
    return hasattr(camera, "sky_mask") and getattr(camera, "projection", "") == "equirectangular"


def _seam_shift(
    image: _Pixels, camera: _Camera, lum: NDArray[np.float32] | None = None
) -> tuple[int, NDArray[np.float32] | None]:
    """For a panorama whose left and right edges hold bright pixels (a blob across the seam): the
    column to turn to the left edge, one with none (0 when no turn is needed or none is free); and the
    image's luminance where it was needed for that (``lum`` where given), for the search to reuse."""
    if not _is_panorama(camera):
        return 0, lum
    sat = np.asarray(image.saturated, dtype=bool)
    if sat.any():
        cols = sat.any(axis=0)
    else:
        lum = _luminance(np.asarray(image.rgb)) if lum is None else lum
        cols = (lum >= 0.25 * float(lum.max())).any(axis=0) if lum.max() > 0 else np.zeros(lum.shape[1], bool)
    if not (cols[0] or cols[-1]) or cols.all():
        return 0, lum
    free, bright, W = np.flatnonzero(~cols), np.flatnonzero(cols), len(cols)
    # the free column farthest (around the panorama) from any bright one
    dist = np.abs((bright[None, :] - free[:, None] + W // 2) % W - W // 2).min(axis=1)
    return int(free[int(np.argmax(dist))]), lum


def _detect_rolled(
    image: _Pixels,
    camera: _Camera,
    valid_mask: NDArray[np.bool_] | None,
    expected: tuple[float, float] | None,
    shift: int,
    near: tuple[float, float, float] | None = None,
    lum: NDArray[np.float32] | None = None,
) -> SunDetection | None:
    """:func:`detect_sun` on the panorama turned so that column ``shift`` is its left edge (``lum``, the
    panorama's luminance where known, turned with it)."""
    from ..io.images import SkyImage

    W = np.asarray(image.rgb).shape[1]
    cols = (np.arange(W) + shift) % W
    rolled = SkyImage(
        np.ascontiguousarray(np.asarray(image.rgb)[:, cols]),
        np.asarray(image.saturated)[:, cols],
        np.asarray(image.invalid)[:, cols],
        None,
        getattr(image, "path", ""),
        getattr(image, "is_hdr", True),
    )
    cam = _WindowSkyMask(camera, 0, cols, np.asarray(image.rgb).shape[0])
    if near is not None:
        near = ((near[0] - shift) % W, near[1], near[2])
    turned = None if lum is None else np.ascontiguousarray(lum[:, cols])
    det = _detect(rolled, cam, None if valid_mask is None else np.asarray(valid_mask)[:, cols], expected, near, turned)
    if det is None:
        return None
    return replace(det, x=float(cam._x(det.x)))


def _prepare(
    image: _Pixels, camera: _Camera, valid_mask: NDArray[np.bool_] | None, known: NDArray[np.float32] | None = None
) -> _Search | None:
    """The pixels the search looks at: luminance (``known`` where computed already), the allowed (sky) mask, the
    sky's median and the clipped pixels; None when there is no sky to search."""
    lum = _Luminance(np.asarray(image.rgb).astype(np.float32, copy=False))
    lum.full = known
    H, W = lum.shape
    disc, r_use = _sky_disc_mask(camera, (H, W))
    if r_use < 3:
        return None
    allowed = disc & ~np.asarray(image.invalid, dtype=bool)
    if valid_mask is not None:
        allowed &= np.asarray(valid_mask, dtype=bool)
    if not allowed.any():
        return None
    sky_vals = _luminance(lum.rgb[::4, ::4])[allowed[::4, ::4]]
    if sky_vals.size == 0:
        sky_vals = lum.all()[allowed]
    sat = np.asarray(image.saturated, dtype=bool) & allowed
    return {
        "lum": lum,
        "allowed": allowed,
        "sky_median": float(np.median(sky_vals)),
        "sat": sat,
        "n_sat": int(sat.sum()),
        "camera": camera,
        "shape": (H, W),
    }


def _saturated_candidates(ctx: _Search) -> list[_Candidate]:
    """The clipped blobs that pass the shape tests, measured (:func:`_measure_blobs`)."""
    return _measure_blobs(ctx, ctx["sat"], "saturated", float("nan"))


def _peak_candidates(ctx: _Search, beside_clipped: bool) -> list[_Candidate]:
    """Blobs of pixels above half the peak of the unclipped sky (an HDR sun, or an unsaturated one in a
    short exposure), when the peak stands :data:`HDR_MIN_PEAK_CONTRAST` above the sky's median; beside
    clipped pixels only those at least :data:`UNSATURATED_MIN_DISTANCE_PX` from them."""
    import cv2

    lum, allowed = ctx["lum"].all(), ctx["allowed"]
    search = allowed & ~ctx["sat"]
    if beside_clipped:
        k = 2 * UNSATURATED_MIN_DISTANCE_PX + 1
        near = cv2.dilate(np.asarray(ctx["sat"], np.uint8), np.ones((k, k), np.uint8)).astype(bool)
        search &= ~near
    peak = float(np.max(lum, where=search, initial=0.0))
    if not (peak > 0 and peak >= HDR_MIN_PEAK_CONTRAST * max(ctx["sky_median"], 1e-30)):
        return []
    return _measure_blobs(ctx, search & (lum >= 0.5 * peak), "peak", peak)


def _measure_blobs(ctx: _Search, cand_mask: NDArray[np.bool_], method: str, peak: float) -> list[_Candidate]:
    """Shape, size, glow and aureole of the connected blobs of ``cand_mask`` that pass the shape tests."""
    import cv2

    n, lab_img, lab_stats, _ = cv2.connectedComponentsWithStats(cand_mask.astype(np.uint8), connectivity=8)
    labels, stats = cast("NDArray[np.int32]", lab_img), cast("NDArray[np.int32]", lab_stats)  # OpenCV's int32
    if n <= 1:
        return []
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    bw = stats[1:, cv2.CC_STAT_WIDTH].astype(np.float64)
    bh = stats[1:, cv2.CC_STAT_HEIGHT].astype(np.float64)
    # cheap pre-filter on the bounding box for small blobs: glyph strokes and
    # lines are sparse or thin. Large blobs always get the full shape test (a
    # flare streak attached to the sun's bloom makes its bounding box sparse).
    min_area = 1 if method == "peak" else _MIN_AREA_PX  # an HDR disc may cover one or two pixels
    boxy = (area / (bw * bh) >= 0.3) & (np.maximum(bw, bh) <= 3.0 * np.minimum(bw, bh))
    ok = (area >= min_area) & (boxy | (area >= _LARGE_BLOB_PX))
    near = ctx.get("near")
    if near is not None:
        ok &= _bbox_near(stats[1:], near)
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return []
    idx = idx[np.argsort(-area[idx])][:_MAX_CANDIDATES] + 1
    ring_allowed = ctx["allowed"] & ~cand_mask & ~ctx["sat"]
    out: list[_Candidate] = []
    for lab in idx:
        d = _measure_blob(ctx, labels, stats, int(lab), method, peak, ring_allowed)
        if d is not None:
            out.append(d)
    return out


def _bbox_near(stats: NDArray[np.integer[Any]], near: tuple[float, float, float]) -> NDArray[np.bool_]:
    """Whether each blob's bounding box (OpenCV's stats rows) comes within ``near[2]`` of (``near[0]``, ``near[1]``)."""
    x, y, r = (float(v) for v in near)
    x0, y0 = stats[:, 0].astype(np.float64), stats[:, 1].astype(np.float64)
    dx = np.maximum(np.maximum(x0 - x, x - (x0 + stats[:, 2] - 1)), 0.0)
    dy = np.maximum(np.maximum(y0 - y, y - (y0 + stats[:, 3] - 1)), 0.0)
    return np.hypot(dx, dy) <= r


def _measure_blob(
    ctx: _Search,
    labels: NDArray[np.integer[Any]],
    stats: NDArray[np.integer[Any]],
    lab: int,
    method: str,
    peak: float,
    ring_allowed: NDArray[np.bool_],
) -> _Candidate | None:
    """One blob's features, centroid and score; None when a shape or size test rejects it."""
    lum, sat, camera, sky_median = ctx["lum"], ctx["sat"], ctx["camera"], ctx["sky_median"]
    H, W = ctx["shape"]
    x0, y0, w, h = (int(v) for v in stats[lab, :4])
    m = max(3, int(0.5 * max(w, h)))
    X0, Y0 = max(0, x0 - m), max(0, y0 - m)
    X1, Y1 = min(W, x0 + w + m), min(H, y0 + h + m)
    blob = labels[Y0:Y1, X0:X1] == lab
    a0 = int(blob.sum())
    blob = _fill_small_holes(blob, max(4, int(0.05 * a0)))
    a = int(blob.sum())
    compact, solidity, elong, r_in, (ccx, ccy) = _blob_features(blob)
    r_eq = float(np.sqrt(a / np.pi))
    cx_full, cy_full = X0 + ccx, Y0 + ccy
    ppd = _pixels_per_degree(camera, cx_full, cy_full)
    # below about 30 pixels (radius 3) the pixel grid dominates the shape
    # measures; only elongation is meaningful there
    if a >= 12 and elong > MAX_ELONGATION:
        return None
    if a >= _MIN_SHAPE_AREA_PX:
        if method == "saturated" and (compact < MIN_COMPACTNESS or solidity < MIN_SOLIDITY):
            return None
        if method == "peak" and compact < 0.3:
            return None
    if r_eq / ppd > MAX_SUN_BLOB_RADIUS_DEG:
        return None
    # glow: the aureole around the true sun, measured over about one degree
    r0 = 1.5 * r_eq + 1.0
    falloff, monotone, ring = _aureole(lum, ring_allowed, cx_full, cy_full, r0, ppd)
    if not np.isfinite(ring):
        ring = sky_median
    glow = ring / max(sky_median, 1e-30)
    if method == "peak" and ring > HDR_MAX_RING_FRACTION * peak:
        return None
    if r_in < 3.0 or method == "peak":
        lum_crop = lum.crop(Y0, Y1, X0, X1)
        if method == "peak":
            level_lo, level_hi = min(ring, 0.5 * peak), peak
        else:
            level_lo, level_hi = ring, float(np.median(lum_crop[blob & sat[Y0:Y1, X0:X1]]))
            level_lo = min(level_lo, 0.5 * level_hi)
        ccx, ccy = _weighted_centroid(lum_crop, blob, level_lo, level_hi)
        cx_full, cy_full = X0 + ccx, Y0 + ccy
    sat_frac = float((sat[Y0:Y1, X0:X1] & blob).sum()) / max(a, 1)
    score = compact * solidity**2 * np.log1p(a) * np.sqrt(max(glow, 1e-3))
    return _Candidate(
        x=cx_full,
        y=cy_full,
        r=r_eq,
        a=a,
        compact=compact,
        solidity=solidity,
        glow=glow,
        score=score,
        sat_frac=sat_frac,
        method=method,
        falloff=falloff,
        sunlike=bool(monotone and falloff >= AUREOLE_MIN_FALLOFF),
    )


def _detection(results: list[_Candidate], camera: _Camera) -> SunDetection | None:
    """The SunDetection of the first candidate (None when it maps outside the sky)."""
    best = results[0]
    zen, az, inside = camera.pixel_to_direction(np.array([best["x"]]), np.array([best["y"]]))
    zen_deg = float(np.degrees(np.asarray(zen).ravel()[0]))
    az_deg = float(np.degrees(np.asarray(az).ravel()[0]))
    if not (bool(np.asarray(inside).ravel()[0]) and np.isfinite(zen_deg) and zen_deg <= 90.0):
        return None
    rivals = [r for r in results[1:] if r["sunlike"] == best["sunlike"]]
    margin = 1.0 - (min(1.0, rivals[0]["score"] / best["score"]) if rivals and best["score"] > 0 else 0.0)
    conf = float(np.clip(best["compact"] * best["solidity"] * (0.5 + 0.5 * margin), 0.0, 1.0))
    return SunDetection(
        x=float(best["x"]),
        y=float(best["y"]),
        zenith_deg=zen_deg,
        azimuth_deg=az_deg % 360.0,
        radius_px=float(best["r"]),
        confidence=conf,
        area_px=int(best["a"]),
        saturated_fraction=float(best["sat_frac"]),
        method=best["method"],
        compactness=float(best["compact"]),
        solidity=float(best["solidity"]),
        glow=float(best["glow"]),
        candidates=len(results),
        aureole=float(best["falloff"]),
        sunlike=bool(best["sunlike"]),
        alternatives=tuple((float(r["x"]), float(r["y"]), r["method"], bool(r["sunlike"])) for r in results[1:]),
    )


class _WindowCamera:
    """A camera for the window (rows [y0, y0 + height), columns ``cols``) of another camera's image:
    pixel (x, y) of the window is pixel (cols[x], y0 + y) there (columns wrap around a panorama)."""

    def __init__(self, base: _Camera, y0: int, cols: NDArray[np.intp], height: int) -> None:
        self.base, self.y0, self.cols = base, int(y0), np.asarray(cols, dtype=np.intp)
        self.x0 = int(self.cols[0])
        self.width, self.height = len(self.cols), int(height)
        self.wrap = hasattr(base, "sky_mask") and getattr(base, "projection", "") == "equirectangular"

    def __getattr__(self, name: str) -> Any:  # projection, fov_deg, max_zenith, radius, pixel_scale, ...
        return getattr(self.base, name)

    @property
    def cx(self) -> float:
        return float(self.base.cx) - self.x0

    @property
    def cy(self) -> float:
        return float(self.base.cy) - self.y0

    def _x(self, x: Any) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=np.float64) + self.x0
        wrapped: NDArray[np.float64] = np.mod(x + 0.5, self.base.width) - 0.5 if self.wrap else x
        return wrapped

    def pixel_to_direction(self, x: Any, y: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        return self.base.pixel_to_direction(self._x(x), np.asarray(y, dtype=np.float64) + self.y0)

    def direction_to_pixel(self, zenith: Any, azimuth: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, y = self.base.direction_to_pixel(zenith, azimuth)
        x = np.asarray(x, dtype=np.float64) - self.x0
        if self.wrap:
            x = np.mod(x + 0.5, self.base.width) - 0.5
        return x, np.asarray(y, dtype=np.float64) - self.y0

    def edge_rho(self, x: Any, y: Any) -> NDArray[np.float64]:
        return self.base.edge_rho(self._x(x), np.asarray(y, dtype=np.float64) + self.y0)


class _WindowSkyMask(_WindowCamera):
    """:class:`_WindowCamera` of a camera with a ``sky_mask`` (a panorama, a perspective view)."""

    def sky_mask(self, max_zenith: float) -> NDArray[np.bool_]:
        # _Camera has no sky_mask (a fisheye has none); this class wraps only cameras that have one
        mask: NDArray[np.bool_] = self.base.sky_mask(max_zenith)  # type: ignore[attr-defined]
        window: NDArray[np.bool_] = mask[self.y0 : self.y0 + self.height][:, self.cols]
        return window


def _window(
    image: _Windowed, camera: _Camera, x: float, y: float, half: float
) -> tuple[_Pixels, _WindowCamera, int, int]:
    """(the window of ``image`` around (x, y), ``half`` pixels each way, its camera, and the image row and
    column of its first pixel (before wrapping)); columns wrap around a panorama, the rows and a
    fisheye's columns are clipped to the image."""
    H, W = image.shape[:2]
    y0, y1 = max(0, int(np.floor(y - half))), min(H, int(np.ceil(y + half)) + 1)
    x0, x1 = int(np.floor(x - half)), int(np.ceil(x + half)) + 1
    wrap = hasattr(camera, "sky_mask") and getattr(camera, "projection", "") == "equirectangular"
    if wrap and x1 - x0 < W:
        cols = np.arange(x0, x1) % W
    else:
        x0 = max(0, x0)
        cols = np.arange(x0, min(W, x1))
    win = image.window(y0, y1, cols)
    cam = (_WindowSkyMask if hasattr(camera, "sky_mask") else _WindowCamera)(camera, y0, cols, y1 - y0)
    return win, cam, y0, x0


def refine_detection(image: _Windowed, camera: _Camera, coarse: SunDetection, scale: int) -> SunDetection:
    """A detection made in a copy of ``image`` reduced by ``scale`` (its pixels already those of
    ``image``), measured again at full resolution in a window around it: the same blob, centroid and
    size as :func:`detect_sun` on the whole image finds (its confidence and candidate count, which
    compare it with blobs outside the window, stay the coarse ones). The coarse detection is kept when
    the window holds no blob near it.

    ``image`` needs a ``window(y0, y1, cols)`` method (:class:`core.io.images.SkyImage`,
    :class:`core.io.images.CodedPixels`)."""
    if scale <= 1 or not hasattr(image, "window"):
        return coarse
    ppd = _pixels_per_degree(camera, coarse.x, coarse.y)
    half = 3.0 * coarse.radius_px + 2.0 * ppd + 4.0 * scale + 8.0  # the blob, its crop margin and its glow ring
    win, cam, y0, x0 = _window(image, camera, coarse.x, coarse.y, half)
    fine = detect_sun(win, cam, near=(coarse.x - x0, coarse.y - y0, coarse.radius_px + 2.0 * scale))
    if fine is None:
        return coarse
    fx = float(cam._x(fine.x)) if cam.wrap else fine.x + cam.x0
    fy = fine.y + y0
    if np.hypot(fx - coarse.x, fy - coarse.y) > coarse.radius_px + 2.0 * scale:
        return coarse  # another blob in the window: keep the one the whole image chose
    return replace(
        coarse,
        x=fx,
        y=fy,
        zenith_deg=fine.zenith_deg,
        azimuth_deg=fine.azimuth_deg,
        radius_px=fine.radius_px,
        area_px=fine.area_px,
        saturated_fraction=fine.saturated_fraction,
        compactness=fine.compactness,
        solidity=fine.solidity,
    )
