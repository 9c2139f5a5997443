"""
Turbidity from a fisheye sky photo
==================================

The one implementation behind ``kasumi estimate``, the Blender operator and
the batch script.

- :class:`EstimateOptions`: every option of ``kasumi estimate``.
- :func:`estimate_turbidity`: photo (path, :class:`~core.io.images.SkyImage`
  or linear RGB array) -> the JSON-able result of the CLI contract.
- :func:`resolve_camera`, :func:`resolve_sun`: the geometry steps on their own.

Pipeline: decode -> image circle (given or detected) -> sun (``sun_pixel``,
then ``sun_zenith_deg``/``sun_azimuth_deg``, then ``latitude``/``longitude``/
``time``, then detected in the image) -> the model's valid T range for this
sun -> samples spread over the dome (excluding the horizon, the aureole,
saturated, invalid, dark and out-of-circle pixels) -> RANSAC on luminance
and chromaticity ratios -> Levenberg-Marquardt on the inliers (Eq. 1) ->
1-sigma uncertainty -> optional diagnostics PNG.

References
----------
- C. Morales, T. Oishi and K. Ikeuchi, Turbidity-based aerial perspective
  rendering for mixed reality, Section 2.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import KasumiEstimationError, KasumiInputError

__all__ = [
    "EstimateOptions",
    "estimate_turbidity",
    "resolve_camera",
    "resolve_sun",
    "RESULT_KEYS",
    "MIN_INLIERS",
    "MIN_INLIER_FRACTION",
]

_OPTION_FLAGS = {
    "fov_deg": "--fov",
    "radius": "--radius",
    "north_offset_deg": "--north-offset",
    "sun_zenith_deg": "--sun-zenith",
    "sun_azimuth_deg": "--sun-azimuth",
    "latitude": "--lat",
    "longitude": "--lon",
    "elevation_m": "--elevation",
}
"""EstimateOptions field -> the ``kasumi estimate`` option that sets it (for messages)."""

RESULT_KEYS = (
    "turbidity",
    "turbidity_sigma",
    "sun_zenith_deg",
    "sun_azimuth_deg",
    "sun_pixel",
    "sun_source",
    "inlier_fraction",
    "samples_used",
    "residual_rms",
    "seconds",
)
"""Keys of the ``kasumi estimate --json`` contract (more keys may follow)."""

MIN_INLIERS = 60
"""Fewest clear-sky samples an estimate is made from."""

MIN_INLIER_FRACTION = 0.15
"""Fewest clear-sky samples as a fraction of the usable ones: below this the
'clear sky' RANSAC found is as likely a cloud structure."""

MAX_COLOUR_MISMATCH = 0.45
"""Refuse when more than this fraction of the usable samples match the fitted
sky in luminance but not in colour: luminance alone cannot tell a bright
uniform cloud deck from a hazy sky, the Preetham chromaticity can (measured:
<= 0.01 for rendered clear or cloudy Preetham skies, <= 0.20 for Hosek-Wilkie
skies, 0.22-0.30 for the two real photos, >= 0.53 for neutral or tinted decks
with a clear sky's luminance pattern)."""

MIN_USABLE = 30
"""Fewest usable samples (after exclusions) before RANSAC is attempted."""


@dataclass
class EstimateOptions:
    """Options of :func:`estimate_turbidity` (they mirror ``kasumi estimate``'s flags).

    Attributes
    ----------
    projection, fov_deg : str, float
        Fisheye mapping (``--projection``) and full field of view (``--fov``).
    center, radius : (float, float) or None, float or None
        Image circle (``--center X Y``, ``--radius``); detected when None.
    north_offset_deg, mirror : float, bool
        Orientation (``--north-offset``, ``--mirror``).
    sun_pixel : (float, float) or None
        ``--sun-pixel X Y`` (OpenCV pixel convention).
    sun_zenith_deg, sun_azimuth_deg : float or None
        ``--sun-zenith``, ``--sun-azimuth``.
    latitude, longitude, time, elevation_m : float, float, str, float
        ``--lat``, ``--lon``, ``--time`` (ISO 8601 with a UTC offset), ``--elevation``.
    pressure_hpa, temperature_c : float
        For the refraction correction of the solar position.
    gamma, linear : float or None, bool
        Decoding of integer images (``--gamma``, ``--linear``; default sRGB).
    colourspace : str
        Primaries of the linear RGB (``--colourspace``), for luminance.
    samples, seed : int
        Candidate sample points on the dome and the random seed (``--samples``, ``--seed``).
    diagnostics : str or None
        PNG path for the diagnostics image (``--diagnostics``).
    max_zenith_deg : float
        Samples further from the zenith are not used (horizon, obstacles).
    sun_exclusion_deg : float
        Samples closer to the sun are not used (aureole, bloom, flare).
    ransac_confidence, ransac_max_iterations : float, int
        RANSAC effort (adaptive stop at this confidence, hard cap).
    use_chroma : bool
        Use chromaticity to tell clouds from sky (off for grey-scale photos).
    details : bool
        Add ``sample_points`` ([x, y, inlier] of every sample used) to the result.
    """

    projection: str = "equidistant"
    fov_deg: float = 180.0
    center: tuple | None = None
    radius: float | None = None
    north_offset_deg: float = 0.0
    mirror: bool = False
    sun_pixel: tuple | None = None
    sun_zenith_deg: float | None = None
    sun_azimuth_deg: float | None = None
    latitude: float | None = None
    longitude: float | None = None
    time: str | None = None
    elevation_m: float = 0.0
    pressure_hpa: float = 1013.25
    temperature_c: float = 12.0
    gamma: float | None = None
    linear: bool = False
    colourspace: str = "sRGB"
    samples: int = 600
    seed: int = 0
    diagnostics: str | None = None
    max_zenith_deg: float = 80.0
    sun_exclusion_deg: float = 10.0
    ransac_confidence: float = 0.999
    ransac_max_iterations: int = 1000
    use_chroma: bool = True
    details: bool = False

    def check(self) -> None:
        """Raise KasumiInputError for out-of-range values."""
        def finite(name, lo=-math.inf, hi=math.inf):
            v = getattr(self, name)
            if v is None:
                return
            # name the option as the user typed it (--fov, not fov-deg)
            label = _OPTION_FLAGS.get(name, name.replace("_", "-"))
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise KasumiInputError(f"{label} {v!r} is not a number") from None
            if not (math.isfinite(f) and lo <= f <= hi):
                raise KasumiInputError(f"{label} {v!r}: expected a finite value in [{lo:g}, {hi:g}]")

        finite("fov_deg", 1e-6, 360.0)
        finite("radius", 1e-6)
        finite("north_offset_deg", -3600, 3600)
        finite("sun_zenith_deg", 0.0, 180.0)
        finite("sun_azimuth_deg", -3600, 3600)
        finite("latitude", -90.0, 90.0)
        finite("longitude", -180.0, 180.0)
        finite("elevation_m", -500.0, 100000.0)
        finite("max_zenith_deg", 10.0, 90.0)
        finite("sun_exclusion_deg", 0.0, 60.0)
        finite("ransac_confidence", 0.5, 0.999999)
        for name in ("center", "sun_pixel"):
            v = getattr(self, name)
            if v is not None:
                if len(v) != 2 or not all(math.isfinite(float(c)) for c in v):
                    raise KasumiInputError(f"--{name.replace('_', '-')} needs two finite numbers X Y")
        if not (50 <= int(self.samples) <= 20000):
            raise KasumiInputError(f"--samples {self.samples}: use between 50 and 20000 (default 600)")
        if int(self.seed) < 0:
            raise KasumiInputError(f"--seed {self.seed}: use a non-negative integer (default 0)")
        if int(self.ransac_max_iterations) < 1:
            raise KasumiInputError("the RANSAC iteration cap must be at least 1")
        if (self.sun_zenith_deg is None) != (self.sun_azimuth_deg is None):
            raise KasumiInputError("give both --sun-zenith and --sun-azimuth")
        geo = [self.latitude is not None, self.longitude is not None, self.time is not None]
        if any(geo) and not all(geo):
            raise KasumiInputError("the sun position from place and time needs all of --lat, --lon and --time")

    @classmethod
    def from_mapping(cls, values: dict) -> "EstimateOptions":
        """Build from a dict, ignoring unknown keys (for the add-on/batch)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})


def _load(image_or_path, options: EstimateOptions):
    from ..io.images import SkyImage, read_image  # noqa: PLC0415

    t0 = _time.perf_counter()
    if isinstance(image_or_path, SkyImage):
        img = image_or_path
    elif isinstance(image_or_path, (str, Path)):
        img = read_image(image_or_path, gamma=options.gamma, linear=options.linear)
    else:
        arr = np.asarray(image_or_path)
        if arr.ndim == 2:
            arr = np.repeat(arr[..., None], 3, axis=2)
        if arr.ndim != 3 or arr.shape[2] < 3 or min(arr.shape[:2]) < 16:
            raise KasumiInputError("expected an (H, W, 3) linear RGB image at least 16x16 pixels")
        rgb = np.ascontiguousarray(arr[..., :3], dtype=np.float32)
        finite = np.isfinite(rgb).all(axis=-1)
        invalid = ~finite | (np.where(finite[..., None], rgb, 0) < 0).any(axis=-1)
        rgb = np.where(invalid[..., None], 0.0, rgb).astype(np.float32)
        img = SkyImage(rgb, np.zeros(invalid.shape, bool), invalid, None, "<array>", True, 32, 3)
    return img, _time.perf_counter() - t0


def resolve_camera(img, options: EstimateOptions):
    """The FisheyeCamera of a photo: given circle, or detected (centre and/or radius)."""
    from ..fisheye import FisheyeCamera, detect_image_circle  # noqa: PLC0415

    H, W = img.rgb.shape[:2]
    info = {"source": "given"}
    if options.center is not None and options.radius is not None:
        cx, cy = (float(v) for v in options.center)
        r = float(options.radius)
    else:
        (dcx, dcy, dr), det = detect_image_circle(img.rgb, return_details=True)
        cx, cy = (float(v) for v in options.center) if options.center is not None else (dcx, dcy)
        r = float(options.radius) if options.radius is not None else dr
        info = {"source": "detected", "fit_rms_px": det["rms_px"], "cropped_by_frame": det["cropped"]}
    if not (-0.5 * W <= cx <= 1.5 * W and -0.5 * H <= cy <= 1.5 * H):
        raise KasumiInputError(f"image-circle centre ({cx:g}, {cy:g}) lies far outside the {W}x{H} image; check --center")
    cam = FisheyeCamera(
        W, H, cx, cy, r,
        projection=options.projection,
        fov_deg=float(options.fov_deg),
        north_offset_deg=float(options.north_offset_deg),
        mirror=bool(options.mirror),
    )
    info.update({"cx": cx, "cy": cy, "radius": r})
    return cam, info


def _detect_sun(img, camera):
    try:
        from ..sun.detect import detect_sun  # noqa: PLC0415
    except ImportError:  # pragma: no cover - the sun package is part of core
        return None
    try:
        return detect_sun(img, camera)
    except KasumiInputError:
        return None


def resolve_sun(img, camera, options: EstimateOptions, warnings: list):
    """Sun direction by precedence: pixel, given angles, place/time, detected.

    Returns (zenith_rad, azimuth_rad, source, extras) where extras holds the
    detection and the geo/detected disagreement when both exist.
    """
    extras: dict = {}
    detection = None
    if options.sun_pixel is not None:
        x, y = (float(v) for v in options.sun_pixel)
        zen, az, inside = camera.pixel_to_direction(x, y)
        if not bool(inside):
            raise KasumiInputError(f"--sun-pixel {x:g} {y:g} lies outside the image circle; check the pixel or --center/--radius")
        return float(zen), float(az), "pixel", extras
    if options.sun_zenith_deg is not None:
        return math.radians(float(options.sun_zenith_deg)), math.radians(float(options.sun_azimuth_deg) % 360.0), "given", extras
    if options.latitude is not None:
        from ..sun.position import solar_position  # noqa: PLC0415

        pos = solar_position(
            options.time,
            float(options.latitude),
            float(options.longitude),
            elevation_m=float(options.elevation_m),
            pressure_hpa=float(options.pressure_hpa),
            temperature_c=float(options.temperature_c),
        )
        zen, az = math.radians(float(pos.zenith_deg)), math.radians(float(pos.azimuth_deg))
        if zen <= math.pi / 2:
            detection = _detect_sun(img, camera)
        if detection is not None:
            from ..sky.preetham import angle_between  # noqa: PLC0415

            dis = math.degrees(float(angle_between(zen, az, math.radians(detection.zenith_deg), math.radians(detection.azimuth_deg))))
            extras["sun_disagreement_deg"] = dis
            extras["sun_detected"] = {"pixel": [detection.x, detection.y], "zenith_deg": detection.zenith_deg, "azimuth_deg": detection.azimuth_deg, "confidence": detection.confidence}
            if dis > 3.0:
                warnings.append(
                    f"the sun found in the image is {dis:.1f} deg from the place/time position: check --north-offset, --mirror, the time zone or the lens model"
                )
        extras["detection"] = detection
        return zen, az, "geo", extras
    detection = _detect_sun(img, camera)
    if detection is None:
        raise KasumiEstimationError(
            "no sun given and none found in the image; give --sun-pixel X Y, --sun-zenith/--sun-azimuth or --lat/--lon/--time"
        )
    extras["detection"] = detection
    extras["sun_detected"] = {"pixel": [detection.x, detection.y], "confidence": detection.confidence}
    return math.radians(detection.zenith_deg), math.radians(detection.azimuth_deg), "image", extras


def _blocks(zenith, azimuth, sun_azimuth):
    """Spatial block label (8 azimuth sectors from the sun x 2 zenith rings)."""
    sector = np.floor(np.mod(azimuth - sun_azimuth, 2 * np.pi) / (2 * np.pi / 8)).astype(int)
    ring = (zenith > np.radians(45.0)).astype(int)
    return sector * 2 + ring


GREY_SKY_BLUENESS = 0.15
"""|ln(B/R)| below this is a grey (neutral) sky."""

MIN_MODEL_BLUENESS = 0.4
"""A fitted clear sky at least this blue (mean ln(B/R) over the inliers)
cannot be a grey photo sky."""


def _check_sky_colour(R, chroma, theta, gamma, sun_zenith, xyz_to_rgb, T):
    """Refuse a grey 'clear sky': a bright uniform cloud deck mimics a hazy
    sky in luminance, but the Preetham sky of the fitted T is blue."""
    from .fit import chroma_model  # noqa: PLC0415

    inl = R.inliers & np.isfinite(chroma).all(axis=1)
    if inl.sum() < 5:
        return
    photo = float(np.mean(chroma[inl, 1] - chroma[inl, 0]))  # ln(B/R)
    cm = chroma_model(T, theta[inl], gamma[inl], sun_zenith, xyz_to_rgb)
    ok = np.isfinite(cm).all(axis=1)
    if not ok.any():
        raise KasumiEstimationError(
            f"the best-fitting Preetham sky (T = {T:.2f}) has no physical colour for this sun; "
            "the photo is probably overcast or fog"
        )
    model = float(np.mean(cm[ok, 1] - cm[ok, 0]))
    if abs(photo) < GREY_SKY_BLUENESS and model > MIN_MODEL_BLUENESS:
        raise KasumiEstimationError(
            f"the 'clear sky' is grey (ln B/R = {photo:.2f}) where a Preetham sky of T = {T:.2f} is blue "
            f"({model:.2f}): an overcast or cloud deck, not a clear sky (or a strong white-balance shift)"
        )


def _refusal_diagnostics(opts, img, camera, S, use, R, sz, sa, sx, sy, source, n_use, frac, xyz_to_rgb, image_or_path):
    """Diagnostics of a refused estimate, so the user can see why."""
    from .diagnostics import write_diagnostics  # noqa: PLC0415

    partial = {
        "turbidity": R.fit.turbidity if R.fit is not None else R.turbidity,
        "turbidity_sigma": R.fit.sigma if R.fit is not None else float("nan"),
        "sun_zenith_deg": math.degrees(sz),
        "sun_azimuth_deg": math.degrees(sa),
        "sun_pixel": [float(sx), float(sy)],
        "sun_source": source + " (REFUSED: too little clear sky)",
        "inlier_fraction": frac,
        "samples_used": n_use,
        "residual_rms": R.fit.residual_rms if R.fit is not None else float("nan"),
    }
    inputs = [image_or_path if isinstance(image_or_path, (str, Path)) else None]
    write_diagnostics(opts.diagnostics, img, camera, S, use, R, partial, xyz_to_rgb, inputs=inputs)


def estimate_turbidity(image_or_path, options: EstimateOptions | None = None, progress: Callable | None = None) -> dict:
    """Estimate the turbidity of the sky in a fisheye photo.

    Parameters
    ----------
    image_or_path : str, Path, SkyImage or ndarray (H, W, 3)
        The photo (a path is decoded with ``options.gamma``/``linear``; an
        array is taken as linear RGB).
    options : EstimateOptions, optional
    progress : callable(fraction, message), optional
        Called at each stage with a fraction in [0, 1].

    Returns
    -------
    dict
        The keys of :data:`RESULT_KEYS` plus ``turbidity_range``,
        ``sigma_gauss_newton``, ``sigma_jackknife``, ``reference``,
        ``circle``, ``decode_seconds``, ``estimate_seconds``,
        ``ransac_iterations``, ``samples_candidates``, ``samples_inliers``,
        ``samples_excluded``, ``thresholds``, ``warnings``, ``model``,
        ``sun_disagreement_deg`` (when place/time and a detected sun both
        exist) and ``diagnostics`` (the PNG path, when asked).

    Raises
    ------
    KasumiInputError
        Unreadable image or bad option (CLI exit 2).
    KasumiEstimationError
        No honest estimate possible: sun below the horizon, too little clear
        sky, a uniform sky, the model invalid for this sun (CLI exit 3).
    """
    from ..io.images import rgb_to_XYZ_matrix  # noqa: PLC0415
    from ..sky.preetham import SAFE_MIN_TURBIDITY, TURBIDITY_RANGE, valid_turbidity_range  # noqa: PLC0415
    from .fit import log_luminance_model, ransac  # noqa: PLC0415
    from .sampling import dome_directions, gather_samples  # noqa: PLC0415

    t_start = _time.perf_counter()
    opts = options or EstimateOptions()
    opts.check()
    warnings: list[str] = []

    def report(frac, msg):
        if progress is not None:
            progress(float(frac), msg)

    if opts.diagnostics:
        from ..io.images import check_output_path  # noqa: PLC0415

        inputs = [image_or_path] if isinstance(image_or_path, (str, Path)) else []
        dp = check_output_path(opts.diagnostics, inputs)
        if dp.suffix.lower() != ".png":
            raise KasumiInputError(f"--diagnostics {dp}: the diagnostics image is a PNG; use a .png path")
    report(0.0, "reading the photo")
    img, decode_s = _load(image_or_path, opts)
    t_after_decode = _time.perf_counter()
    if img.invalid.all():
        raise KasumiInputError("every pixel is NaN, infinite or negative; this is not a usable sky image")
    report(0.15, "finding the image circle")
    camera, circle = resolve_camera(img, opts)
    report(0.3, "locating the sun")
    sz, sa, source, sun_extra = resolve_sun(img, camera, opts, warnings)
    if sz > math.pi / 2:
        raise KasumiEstimationError(
            f"the sun is {math.degrees(sz) - 90:.2f} deg below the horizon (zenith {math.degrees(sz):.2f} deg); "
            "the Preetham sky model needs daylight"
        )
    if math.degrees(sz) > 87.0:
        warnings.append("the sun is within 3 deg of the horizon, where the Preetham model is least reliable")
    rng_T = valid_turbidity_range(sz, *TURBIDITY_RANGE)
    if rng_T is None:  # pragma: no cover - non-empty for every daylight sun (tested)
        raise KasumiEstimationError("the Preetham model has no valid turbidity for this sun position")
    lo, hi = rng_T
    if hi < TURBIDITY_RANGE[1]:
        warnings.append(f"T limited to <= {hi:.2f}: the model's zenith luminance turns negative above it for this low sun")
    sx, sy = camera.direction_to_pixel(sz, sa)
    det = sun_extra.get("detection")
    excl = math.radians(float(opts.sun_exclusion_deg))
    if det is not None and getattr(det, "radius_px", 0) > 0:
        # keep the bloom and its flare out of the samples
        excl = max(excl, 2.0 * float(det.radius_px) * camera.pixel_scale() + math.radians(2.0))
    max_zen = min(math.radians(float(opts.max_zenith_deg)), camera.max_zenith - 2.0 / camera.radius * camera.max_zenith)

    report(0.4, "sampling the sky")
    zen, az = dome_directions(int(opts.samples), max_zen, int(opts.seed))
    S = gather_samples(img, camera, zen, az, sz, sa, max_zenith=max_zen, sun_exclusion=excl, colourspace=opts.colourspace)
    # the glare around a clipped sun reaches beyond the clipped pixels: widen the aureole
    near_sat = (S.reason == "saturated") & (S.gamma < math.radians(25.0))
    if near_sat.any():
        wide = min(max(excl, 1.5 * float(S.gamma[near_sat].max())), math.radians(30.0))
        grow = (S.reason == "") & (S.gamma < wide)
        S.reason[grow] = "sun"
        S.counts["sun"] += int(grow.sum())
        S.counts["usable"] -= int(grow.sum())
        excl = wide
    use = S.usable
    n_use = int(use.sum())
    if n_use < MIN_USABLE:
        detail = ", ".join(f"{k} {v}" for k, v in S.counts.items() if k != "usable" and v)
        raise KasumiEstimationError(
            f"only {n_use} of {len(zen)} sky samples are usable ({detail}): the sky is saturated, black, "
            "outside the image circle or hidden; check the exposure and --center/--radius"
        )
    l = np.log(S.luminance[use])
    th, ga = S.zenith[use], S.gamma[use]
    ch = S.chroma[use]
    # a clear sky always has a luminance gradient (aureole, horizon): compare the spreads
    spread = float(np.subtract(*np.percentile(l, [95, 5])))
    model_spreads = [float(np.subtract(*np.percentile(log_luminance_model(t, th, ga), [95, 5]))) for t in np.geomspace(lo, hi, 5)]
    if spread < 0.25 * min(model_spreads):
        raise KasumiEstimationError(
            f"the sky is nearly uniform (luminance spread {spread:.3f} vs >= {min(model_spreads):.3f} for any clear sky): "
            "overcast, fog, a flat or clipped image; no turbidity can be estimated"
        )
    use_chroma = bool(opts.use_chroma) and img.channels_in_file >= 3
    if use_chroma and np.isfinite(ch).all(axis=1).mean() < 0.5:
        use_chroma = False
    if use_chroma and float(np.nanmax(np.abs(ch))) < 1e-6:
        use_chroma = False  # R = G = B everywhere: a grey-scale image stored as RGB
    if not use_chroma:
        warnings.append("no colour information: clouds are told from the sky by luminance only")
    xyz_to_rgb = np.linalg.inv(rgb_to_XYZ_matrix(opts.colourspace))
    report(0.55, "RANSAC: separating clear sky from clouds")
    blocks = _blocks(th, S.azimuth[use], sa)
    R = ransac(
        l, ch, th, ga, sz, lo, hi,
        xyz_to_rgb=xyz_to_rgb,
        use_chroma=use_chroma,
        confidence=float(opts.ransac_confidence),
        max_iterations=int(opts.ransac_max_iterations),
        seed=int(opts.seed),
        blocks=blocks,
    )
    n_in = int(R.inliers.sum())
    frac = n_in / n_use
    report(0.85, "fitting T (Levenberg-Marquardt)")
    if n_in < MIN_INLIERS or frac < MIN_INLIER_FRACTION or R.fit is None:
        reason = (
            f"too little clear sky: only {n_in} of {n_use} samples ({100 * frac:.0f} %) fit a clear Preetham sky "
            f"(need {MIN_INLIERS} and {100 * MIN_INLIER_FRACTION:.0f} %): clouds, obstacles, lens vignetting or a camera "
            "tone curve, or wrong sun/camera settings"
        )
        if opts.diagnostics:
            _refusal_diagnostics(opts, img, camera, S, use, R, sz, sa, sx, sy, source, n_use, frac, xyz_to_rgb, image_or_path)
            reason += f" (see {opts.diagnostics})"
        raise KasumiEstimationError(reason)
    fit = R.fit
    colour_mismatch = None
    if use_chroma:
        _check_sky_colour(R, ch, th, ga, sz, xyz_to_rgb, fit.turbidity)
        lum_ok = np.abs(R.residual) < R.tolerance
        cbad = ~(np.abs(R.chroma_residual) < R.chroma_tolerance).all(axis=1) & np.isfinite(ch).all(axis=1)
        colour_mismatch = float(np.mean(lum_ok & cbad))
        if colour_mismatch > MAX_COLOUR_MISMATCH:
            raise KasumiEstimationError(
                f"the sky's luminance follows a clear sky but its colour does not over {100 * colour_mismatch:.0f} % of the samples: "
                "a uniform cloud deck or fog, or a camera colour far from the --colourspace given"
            )
        if colour_mismatch > 0.2:
            warnings.append(f"the sky colour departs from the Preetham sky over {100 * colour_mismatch:.0f} % of the samples (camera colour or haze)")
    if fit.at_bound == "lower":
        warnings.append(
            f"T is at the model's lower validity limit {lo:.2f}: the sky is as clear as (or clearer than) the Preetham model can represent"
        )
    elif fit.at_bound == "upper":
        warnings.append(f"T is at the upper limit {hi:.2f} of the search range")
    if fit.turbidity < SAFE_MIN_TURBIDITY and fit.at_bound is None:
        warnings.append(f"T < {SAFE_MIN_TURBIDITY}: the Preetham luminance gradient is barely positive here")
    if fit.secondary_minimum is not None:
        warnings.append(f"ambiguous: T = {fit.secondary_minimum:.2f} explains the sky almost as well")
    if fit.residual_rms > 0.08:
        warnings.append(f"poor fit (RMS {fit.residual_rms:.3f} in ln ratio): the sky departs from the Preetham model")
    if frac < 0.5:
        warnings.append(f"only {100 * frac:.0f} % of the sky samples are clear sky")
    if not img.is_hdr and opts.gamma is None and not opts.linear:
        warnings.append("8/16-bit photo decoded as sRGB: a camera tone curve or lens vignetting biases T; prefer linear HDR/EXR")
    result = {
        "turbidity": fit.turbidity,
        "turbidity_sigma": fit.sigma,
        "sun_zenith_deg": math.degrees(sz),
        "sun_azimuth_deg": math.degrees(sa) % 360.0,
        "sun_pixel": [float(sx), float(sy)],
        "sun_source": source,
        "inlier_fraction": frac,
        "samples_used": n_use,
        "residual_rms": fit.residual_rms,
        "seconds": 0.0,
        "turbidity_range": [lo, hi],
        "sigma_gauss_newton": fit.sigma_gauss_newton,
        "sigma_jackknife": fit.sigma_jackknife,
        "sigma_split": fit.sigma_split,
        "samples_candidates": int(len(zen)),
        "samples_inliers": n_in,
        "samples_excluded": {k: v for k, v in S.counts.items() if k != "usable"},
        "reference": {
            "method": "geometric mean of the clear-sky (inlier) samples, recomputed after RANSAC; exposure cancels",
            "samples": n_in,
        },
        "thresholds": {"ln_luminance": R.tolerance, "ln_chroma": R.chroma_tolerance if use_chroma else None},
        "colour_mismatch_fraction": colour_mismatch,
        "ransac_iterations": R.iterations,
        "circle": circle,
        "model": "Preetham 1999 (paper Appendix A.2 coefficients)",
        "warnings": warnings,
    }
    if opts.details:
        result["sample_points"] = [[float(x), float(y), bool(i)] for x, y, i in zip(S.x[use], S.y[use], R.inliers)]
    for k in ("sun_disagreement_deg", "sun_detected"):
        if k in sun_extra:
            result[k] = sun_extra[k]
    if opts.diagnostics:
        report(0.92, "writing the diagnostics image")
        from .diagnostics import write_diagnostics  # noqa: PLC0415

        result["diagnostics"] = str(
            write_diagnostics(opts.diagnostics, img, camera, S, use, R, result, xyz_to_rgb, inputs=[image_or_path if isinstance(image_or_path, (str, Path)) else None])
        )
    t_end = _time.perf_counter()
    result["decode_seconds"] = decode_s
    result["estimate_seconds"] = t_end - t_after_decode
    result["seconds"] = t_end - t_start
    report(1.0, f"T = {fit.turbidity:.2f} +- {fit.sigma:.2f}")
    return result
