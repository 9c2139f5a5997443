"""
Sun detection in fisheye sky photos
===================================

Finds the solar disc in an upward fisheye photo so the sun direction can be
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
- area favours the sun over smaller ghosts.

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

from dataclasses import dataclass

import numpy as np

from ..errors import KasumiInputError

__all__ = [
    "SunDetection",
    "detect_sun",
    "MAX_SUN_BLOB_RADIUS_DEG",
    "MIN_COMPACTNESS",
    "MIN_SOLIDITY",
    "MAX_ELONGATION",
    "HDR_MIN_PEAK_CONTRAST",
    "HDR_MAX_RING_FRACTION",
    "RIM_MARGIN",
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

    @property
    def pixel(self) -> tuple[float, float]:
        return (self.x, self.y)


_LUMA = np.array([[0.2126, 0.7152, 0.0722]], dtype=np.float32)  # Rec. 709 / sRGB Y


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """Relative luminance, NaN/inf -> 0 (only relative brightness matters)."""
    import cv2  # noqa: PLC0415

    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    if rgb.size == 0:
        return np.zeros(rgb.shape[:2], np.float32)
    y = cv2.transform(rgb, _LUMA)  # one pass, several times faster than numpy
    y = y.reshape(rgb.shape[:2])
    m = float(y.max())
    if not np.isfinite(m) or float(y.min()) < 0.0:
        y = np.nan_to_num(y, nan=0.0, posinf=0.0, neginf=0.0)
        np.maximum(y, 0.0, out=y)
    return y


def _sky_disc_mask(camera, shape) -> tuple[np.ndarray, float]:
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


def _pixels_per_degree(camera, x: float, y: float) -> float:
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


def _fill_small_holes(mask: np.ndarray, max_hole: int) -> np.ndarray:
    """Fill holes up to ``max_hole`` pixels (JPEG speckle inside a clipped
    disc) but not the counters of glyphs such as 'O' (holes as big as the
    strokes)."""
    import cv2  # noqa: PLC0415

    inv = (~mask).astype(np.uint8)
    n, lab, st, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n <= 1:
        return mask
    # components touching the crop border are the outside, never holes
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    small = st[:, cv2.CC_STAT_AREA] <= max_hole
    small[border] = False
    small[0] = False  # label 0 of the inverted crop is the blob itself
    return mask | small[lab]


def _blob_features(blob: np.ndarray) -> tuple[float, float, float, float, tuple[float, float]]:
    """compactness, solidity, elongation, inscribed radius, and the
    centroid (crop coordinates) of the blob's core."""
    import cv2  # noqa: PLC0415

    padded = np.pad(blob.astype(np.uint8), 1)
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
            padded = opened
            blob = opened[1:-1, 1:-1].astype(bool)
    area = float(blob.sum())
    contours, _ = cv2.findContours(padded, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]) if contours else np.zeros((1, 2), np.int32)
    hull_area = float(cv2.contourArea(cv2.convexHull(pts)))
    # contour areas are measured between pixel centres: add the half-pixel rim
    hull_area += 0.5 * float(cv2.arcLength(cv2.convexHull(pts), True)) + 1.0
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


def _weighted_centroid(lum_crop: np.ndarray, blob: np.ndarray, level_lo: float, level_hi: float):
    """Sub-pixel centroid of a small blob: the blob dilated by one pixel,
    each pixel weighted by how far it is from the background level to the
    clip (or peak) level."""
    import cv2  # noqa: PLC0415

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

    def __init__(self, rgb: np.ndarray):
        self.rgb = rgb
        self.full = None

    @property
    def shape(self):
        return self.rgb.shape[:2]

    def all(self) -> np.ndarray:
        if self.full is None:
            self.full = _luminance(self.rgb)
        return self.full

    def crop(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        if self.full is not None:
            return self.full[y0:y1, x0:x1]
        return _luminance(self.rgb[y0:y1, x0:x1])


def _ring_mean(lum: _Luminance, allowed: np.ndarray, x: float, y: float, r0: float, r1: float) -> float:
    H, W = lum.shape
    x0, x1 = max(0, int(x - r1 - 1)), min(W, int(x + r1 + 2))
    y0, y1 = max(0, int(y - r1 - 1)), min(H, int(y + r1 + 2))
    if x1 <= x0 or y1 <= y0:
        return float("nan")
    yy, xx = np.ogrid[y0:y1, x0:x1]
    d2 = (xx - x) ** 2 + (yy - y) ** 2
    ring = (d2 >= r0 * r0) & (d2 <= r1 * r1) & allowed[y0:y1, x0:x1]
    if not ring.any():
        return float("nan")
    return float(lum.crop(y0, y1, x0, x1)[ring].mean())


EXPECTED_MIN_SCORE = 0.25
"""With an expected sun (place and time), a candidate at least this fraction of the best
candidate's score that lies nearer the expected direction is taken instead (a bright
reflection or building outscoring the sun)."""


def _pick_expected(results, camera, expected):
    """Index of the candidate nearest the expected (zenith, azimuth) among those scoring
    at least :data:`EXPECTED_MIN_SCORE` of the best; 0 without a better one."""
    if expected is None or len(results) < 2:
        return 0
    ez, ea = (float(v) for v in expected)
    e = np.array([np.sin(ez) * np.sin(ea), np.sin(ez) * np.cos(ea), np.cos(ez)])
    zen, az, _ = camera.pixel_to_direction(np.array([r["x"] for r in results]), np.array([r["y"] for r in results]))
    v = np.stack([np.sin(zen) * np.sin(az), np.sin(zen) * np.cos(az), np.cos(zen)], axis=-1)
    ang = np.arccos(np.clip(v @ e, -1, 1))
    ok = np.array([r["score"] >= EXPECTED_MIN_SCORE * results[0]["score"] for r in results])
    ang = np.where(ok, ang, np.inf)
    return int(np.argmin(ang))


def detect_sun(image, camera, valid_mask: np.ndarray | None = None, expected=None):
    """Find the solar disc in an upward fisheye photo.

    Parameters
    ----------
    image : core.io.images.SkyImage
        Linear RGB with ``saturated`` and ``invalid`` masks.
    camera : core.fisheye.FisheyeCamera
        Image circle, projection and orientation.
    valid_mask : ndarray of bool, optional
        (H, W), False where pixels must be ignored (obstacles, a mask the
        user painted). The area outside the image circle and below the
        horizon is always ignored.
    expected : (zenith, azimuth) in radians, optional
        Where the sun should be (place and time): picks between candidates
        (:data:`EXPECTED_MIN_SCORE`); the estimator reports the remaining
        disagreement (``sun_disagreement_deg``).

    Returns
    -------
    SunDetection or None
        None when no plausible sun is visible (sun behind clouds, a large
        diffuse bright region, only text or flare, an empty sky). Never
        raises for image content.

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
    import cv2  # noqa: PLC0415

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
    lum = _Luminance(rgb.astype(np.float32, copy=False))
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
    sky_median = float(np.median(sky_vals))

    sat = np.asarray(image.saturated, dtype=bool) & allowed
    n_sat = int(sat.sum())
    if n_sat >= _MIN_AREA_PX:  # clipped pixels (8/16-bit photos, clipped HDR merges)
        method = "saturated"
        cand_mask = sat
        peak = float("nan")  # the clip level, per blob below
    else:
        method = "peak"
        peak = float(np.max(lum.all(), where=allowed, initial=0.0))
        if not (peak > 0 and peak >= HDR_MIN_PEAK_CONTRAST * max(sky_median, 1e-30)):
            return None
        cand_mask = allowed & (lum.all() >= 0.5 * peak)

    n, labels, stats, _ = cv2.connectedComponentsWithStats(cand_mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    bw = stats[1:, cv2.CC_STAT_WIDTH].astype(np.float64)
    bh = stats[1:, cv2.CC_STAT_HEIGHT].astype(np.float64)
    # cheap pre-filter on the bounding box for small blobs: glyph strokes and
    # lines are sparse or thin. Large blobs always get the full shape test (a
    # flare streak attached to the sun's bloom makes its bounding box sparse).
    min_area = 1 if method == "peak" else _MIN_AREA_PX  # an HDR disc may cover one or two pixels
    boxy = (area / (bw * bh) >= 0.3) & (np.maximum(bw, bh) <= 3.0 * np.minimum(bw, bh))
    ok = (area >= min_area) & (boxy | (area >= _LARGE_BLOB_PX))
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return None
    idx = idx[np.argsort(-area[idx])][:_MAX_CANDIDATES] + 1

    ring_allowed = allowed & ~cand_mask
    results = []
    for lab in idx:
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
        ang_r = r_eq / ppd
        # below about 30 pixels (radius 3) the pixel grid dominates the shape
        # measures; only elongation is meaningful there
        if a >= 12 and elong > MAX_ELONGATION:
            continue
        if a >= _MIN_SHAPE_AREA_PX:
            if method == "saturated" and (compact < MIN_COMPACTNESS or solidity < MIN_SOLIDITY):
                continue
            if method == "peak" and compact < 0.3:
                continue
        if ang_r > MAX_SUN_BLOB_RADIUS_DEG:
            continue
        # glow: the aureole around the true sun, measured over about one degree
        ring_w = max(2.0, 1.0 * ppd)
        r0 = 1.5 * r_eq + 1.0
        ring = _ring_mean(lum, ring_allowed, cx_full, cy_full, r0, r0 + ring_w)
        if not np.isfinite(ring):
            ring = sky_median
        glow = ring / max(sky_median, 1e-30)
        if method == "peak" and ring > HDR_MAX_RING_FRACTION * peak:
            continue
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
        results.append(
            dict(x=cx_full, y=cy_full, r=r_eq, a=a, compact=compact, solidity=solidity, glow=glow, score=score,
                 sat_frac=sat_frac)
        )  # fmt: skip

    if not results:
        return None
    results.sort(key=lambda d: -d["score"])
    pick = _pick_expected(results, camera, expected)
    if pick:
        results.insert(0, results.pop(pick))
    best = results[0]
    zen, az, inside = camera.pixel_to_direction(np.array([best["x"]]), np.array([best["y"]]))
    zen_deg = float(np.degrees(np.asarray(zen).ravel()[0]))
    az_deg = float(np.degrees(np.asarray(az).ravel()[0]))
    if not (bool(np.asarray(inside).ravel()[0]) and np.isfinite(zen_deg) and zen_deg <= 90.0):
        return None
    margin = 1.0 - (min(1.0, results[1]["score"] / best["score"]) if len(results) > 1 and best["score"] > 0 else 0.0)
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
        method=method,
        compactness=float(best["compact"]),
        solidity=float(best["solidity"]),
        glow=float(best["glow"]),
        candidates=len(results),
    )
