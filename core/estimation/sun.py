"""
Stage 3: sun
============

- :func:`stage_sun`, :func:`resolve_sun`: the sun direction by precedence (``sun_pixel``, then
  ``sun_zenith_deg``/``sun_azimuth_deg``, then ``latitude``/``longitude``/``time``, then detected in
  the image: found in the reduced copy, measured again at full resolution around it) and the model's
  valid T range for it. A given sun is cross-checked against a saturated disc in the photo.
- :data:`SUN_REFUSE_DEG`, :data:`SUN_WARN_DEG`, :data:`SUN_MIN_CONFIDENCE`,
  :data:`SUN_MIN_AREA_PX`, :data:`SUN_MAX_RADIUS_DEG`, :data:`SUN_NOTE_DEG`: that cross-check.
- :func:`scale_detection`, :func:`detected_info`: a detection in the reduced copy in the photo's
  pixels; the ``sun_detected`` of the result.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiEstimationError, KasumiInputError
from .load import relative_scale, to_image_px, work_camera, work_image
from .options import EstimateOptions
from .state import Run, frozen_mapping

if TYPE_CHECKING:
    from ..io.images import SkyImage
    from ..sun.detect import SunDetection
    from .state import Camera, Pixels

__all__ = [
    "SUN_MAX_RADIUS_DEG",
    "SUN_MIN_AREA_PX",
    "SUN_MIN_CONFIDENCE",
    "SUN_NOTE_DEG",
    "SUN_REFUSE_DEG",
    "SUN_WARN_DEG",
    "detected_info",
    "resolve_sun",
    "scale_detection",
    "stage_sun",
]


SUN_REFUSE_DEG = 10.0
"""A given sun (``--sun-pixel``, ``--sun-zenith``/``--sun-azimuth`` or
``--lat``/``--lon``/``--time``) further than this from a confident saturated
sun disc in the image is refused (exit 3): the disc is where the sun is, so
the orientation (``--north-offset``, ``--mirror``), the pixel or the time is
wrong, and a Preetham fit around the wrong sun gives a wrong T with a small
sigma (measured: 55 deg off, T = 2.42 +- 0.03 against a true 2.94)."""


SUN_WARN_DEG = 2.0
"""Between this and :data:`SUN_REFUSE_DEG` the estimate goes on with a
warning and an honest uncertainty: T is refitted on the same clear-sky
samples with the sun at the disc, and ``turbidity_sigma`` becomes
``hypot(sigma, |T_disc - T|)`` (``sigma_sun`` in the result is that
difference). Below it the two agree within the disc, bloom and lens model."""


SUN_MIN_CONFIDENCE = 0.5
"""A detected disc is confident when it is a clipped (saturated) blob with
:attr:`core.sun.detect.SunDetection.confidence` at least this (compact, solid
and clearly the best candidate), of at least :data:`SUN_MIN_AREA_PX` pixels
and at most :data:`SUN_MAX_RADIUS_DEG` in radius."""


SUN_MIN_AREA_PX = 30
"""Smaller clipped blobs are too small for the detector's shape tests (a few
clipped pixels of a bright horizon pass them by chance)."""


SUN_MAX_RADIUS_DEG = 10.0
"""Larger clipped blobs are a clipped hazy aureole rather than a disc with its
bloom (measured: 13-15 deg for Preetham skies of T 6-10 exposed to the sky's
99th percentile; 4-8 deg for sun discs with bloom, the SKIPP'D photo's 7.6),
and their centre is not the sun's."""


SUN_NOTE_DEG = 3.0
"""With place and time, a detection that is not confident (an HDR peak, a
doubtful blob) further than this away gives a warning only, as before.
``--sun-pixel`` and ``--sun-zenith``/``--sun-azimuth`` are only compared with
confident discs (and the image is only searched when it has clipped pixels)."""


_SUN_FLAGS = {"pixel": "--sun-pixel", "given": "--sun-zenith/--sun-azimuth", "geo": "--lat/--lon/--time"}


def resolve_sun(
    img: Pixels, camera: Camera, options: EstimateOptions, warnings: list[str], work: SkyImage | None = None
) -> tuple[float, float, str, dict[str, Any]]:
    """Sun direction by precedence: pixel, given angles, place/time, detected.

    A given sun is cross-checked against the sun disc in the image
    (:data:`SUN_REFUSE_DEG`, :data:`SUN_WARN_DEG`).

    The sun disc is looked for in ``work``, a reduced copy of ``img`` (made here when None, as the
    estimator makes it), and measured again around it at full resolution.

    Returns (zenith_rad, azimuth_rad, source, extras) where extras holds the
    detection and, for a given sun when a disc is found, ``sun_disagreement_deg``
    and ``sun_detected`` (and ``sun_disc`` when it widens the uncertainty).

    Raises
    ------
    KasumiEstimationError
        No sun given and none found, or a given sun far from a confident disc.
    """
    options.check()  # a direct caller's options too: a place without a time is one clear line, not a TypeError
    extras: dict[str, Any] = {}
    work = work_image(cast("SkyImage", img)) if work is None else work  # coded pixels come with their work image
    given = _given_sun(camera, options)
    if given is not None:
        zen, az, source = given
        # a disc can only be confident where pixels clip; place/time is always compared (its north offset)
        if zen <= math.pi / 2 and (source == "geo" or bool(np.any((work if work is not None else img).saturated))):
            _cross_check_sun(img, camera, zen, az, source, extras, warnings, work)
        return zen, az, source, extras
    detection = _detect_sun(img, camera, work=work)
    if detection is None:
        raise KasumiEstimationError(
            "no sun given and none found in the image; give --sun-pixel X Y, --sun-zenith/--sun-azimuth "
            "or --lat/--lon/--time"
        )
    extras["detection"] = detection
    extras["sun_detected"] = detected_info(detection, camera)
    return math.radians(detection.zenith_deg), math.radians(detection.azimuth_deg), "image", extras


def _given_sun(camera: Camera, options: EstimateOptions) -> tuple[float, float, str] | None:
    """(zenith_rad, azimuth_rad, source) of a sun the user gave, by precedence; None when none was."""
    if options.sun_pixel is not None:
        x, y = (float(v) for v in options.sun_pixel)
        zen, az, inside = camera.pixel_to_direction(x, y)
        if not bool(inside):
            raise KasumiInputError(
                f"--sun-pixel {x:g} {y:g} lies outside the image circle; check the pixel or --center/--radius"
                if not hasattr(camera, "sky_mask")
                else f"--sun-pixel {x:g} {y:g} lies outside the image"
            )
        return float(zen), float(az), "pixel"
    if options.sun_zenith_deg is not None:
        assert options.sun_azimuth_deg is not None  # options.check() refuses one without the other
        return (
            math.radians(float(options.sun_zenith_deg)),
            math.radians(float(options.sun_azimuth_deg) % 360.0),
            "given",
        )
    if options.latitude is None:
        return None
    assert options.longitude is not None and options.time is not None  # options.check(): all three or none
    from ..sun.position import solar_position

    pos = solar_position(
        options.time,
        float(options.latitude),
        float(options.longitude),
        elevation_m=float(options.elevation_m),
        pressure_hpa=float(options.pressure_hpa),
        temperature_c=float(options.temperature_c),
    )
    return math.radians(float(pos.zenith_deg)), math.radians(float(pos.azimuth_deg)), "geo"


def _cross_check_sun(
    img: Pixels,
    camera: Camera,
    zen: float,
    az: float,
    source: str,
    extras: dict[str, Any],
    warnings: list[str],
    work: SkyImage | None = None,
) -> None:
    """Compare a given sun with the disc in the image: report, warn, or refuse (see :data:`SUN_REFUSE_DEG`)."""
    from ..sky.preetham import angle_between

    det = _detect_sun(img, camera, expected=(zen, az) if source == "geo" else None, work=work)
    confident = (
        det is not None
        and det.method == "saturated"
        and det.confidence >= SUN_MIN_CONFIDENCE
        and det.area_px >= SUN_MIN_AREA_PX
        and det.radius_px * camera.pixel_scale() <= math.radians(SUN_MAX_RADIUS_DEG)
    )
    if det is None or not (confident or source == "geo"):
        return
    dz, da = math.radians(det.zenith_deg), math.radians(det.azimuth_deg)
    dis = math.degrees(float(angle_between(zen, az, dz, da)))
    extras["sun_disagreement_deg"] = dis
    extras["sun_detected"] = detected_info(det, camera, (zen, az))
    if source == "geo" or (confident and dis <= SUN_REFUSE_DEG):
        # its bloom is kept out of the samples, as for a detected sun: the aureole
        # exclusion does not depend on how the sun was given
        extras["detection"] = det
    flag = _SUN_FLAGS[source]
    where = (
        f"the sun given by {flag} (zenith {math.degrees(zen):.1f}, azimuth {math.degrees(az) % 360:.1f} deg) is "
        f"{dis:.1f} deg from the saturated sun disc in the image at pixel ({det.x:.0f}, {det.y:.0f}) "
        f"(zenith {det.zenith_deg:.1f}, azimuth {det.azimuth_deg:.1f} deg)"
    )
    check = "check --north-offset, --mirror and " + (
        "--sun-pixel" if source == "pixel" else f"{flag}, or give --sun-pixel"
    )
    if confident and dis > SUN_REFUSE_DEG:
        raise KasumiEstimationError(f"{where}, more than {SUN_REFUSE_DEG:g} deg: {check}")
    if confident and dis > SUN_WARN_DEG:
        extras["sun_disc"] = (dz, da)
        warnings.append(f"{where}: {check}; turbidity_sigma includes the change of T with the sun at the disc")
    elif not confident and dis > SUN_NOTE_DEG:
        warnings.append(
            f"the sun found in the image is {dis:.1f} deg from the {flag} position: check --north-offset, "
            "--mirror, the time zone or the lens model"
        )


def _detect_sun(
    img: Pixels, camera: Camera, expected: tuple[float, float] | None = None, work: SkyImage | None = None
) -> SunDetection | None:
    """The sun disc in the image (:func:`core.sun.detect.detect_sun`), found in ``work`` (a reduced copy,
    when given) and reported in ``img``'s pixels; None when there is none."""
    if work is not None and work is not img:
        from ..sun.detect import refine_detection

        f = relative_scale(img, work)
        det = _detect_sun(work, work_camera(camera, work.shape, f), expected)
        return None if det is None else refine_detection(img, camera, scale_detection(det, camera, f), f)

    try:
        from ..sun.detect import detect_sun
    except ImportError:  # pragma: no cover - the sun package is part of core
        return None
    try:
        return detect_sun(cast("SkyImage", img), camera, expected=expected)  # without a work image: a SkyImage
    except KasumiInputError:
        return None


def scale_detection(det: SunDetection, camera: Camera, f: int) -> SunDetection:
    """A SunDetection in a reduced image -> in the pixels of ``camera``'s image (its direction from ``camera``)."""
    if f == 1:
        return det
    x, y = to_image_px(det.x, f), to_image_px(det.y, f)
    zen, az, _ = camera.pixel_to_direction(np.array([x]), np.array([y]))
    alts = tuple((to_image_px(a[0], f), to_image_px(a[1], f)) + tuple(a[2:]) for a in det.alternatives)
    return replace(
        det,
        x=x,
        y=y,
        radius_px=det.radius_px * f,
        area_px=int(det.area_px * f * f),
        alternatives=cast("tuple[tuple[float, float, str, bool], ...]", alts),
        zenith_deg=float(np.degrees(zen[0])),
        azimuth_deg=float(np.degrees(az[0])) % 360.0,
    )


def detected_info(det: SunDetection, camera: Camera, given: tuple[float, float] | None = None) -> dict[str, Any]:
    """``sun_detected`` of the result: the disc found, whether the sky falls off around it as around the
    sun, and the other candidates (with their angle from a given sun)."""
    from ..sky.preetham import angle_between

    info = {
        "pixel": [det.x, det.y],
        "confidence": det.confidence,
        "method": det.method,
        "zenith_deg": det.zenith_deg,
        "azimuth_deg": det.azimuth_deg,
        "aureole": getattr(det, "aureole", 0.0),
        "sunlike": bool(getattr(det, "sunlike", False)),
    }
    alts = []
    for x, y, method, sunlike in getattr(det, "alternatives", ())[:8]:
        a = {"pixel": [float(x), float(y)], "method": method, "sunlike": bool(sunlike)}
        if given is not None:
            z, az, _ = camera.pixel_to_direction(np.array([x]), np.array([y]))
            a["disagreement_deg"] = math.degrees(float(angle_between(given[0], given[1], float(z[0]), float(az[0]))))
        alts.append(a)
    info["alternatives"] = alts
    return info


def stage_sun(run: Run) -> Run:
    """The sun direction and the model's valid T range for it."""
    from ..sky.preetham import TURBIDITY_RANGE, valid_turbidity_range

    run.report(0.3, "locating the sun")
    warnings: list[str] = []
    img, camera = cast("Pixels", run.img), cast("Camera", run.camera)  # stage_load and stage_camera ran
    sz, sa, source, extra = resolve_sun(img, camera, run.opts, warnings, work=run.work)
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
    if rng_T[1] < TURBIDITY_RANGE[1]:
        warnings.append(
            f"T limited to <= {rng_T[1]:.2f}: the model's zenith luminance turns negative above it for this low sun"
        )
    assert run.camera is not None  # stage_camera ran
    sx, sy = run.camera.direction_to_pixel(sz, sa)
    return replace(
        run.with_warnings(*warnings),
        sun_zenith=sz,
        sun_azimuth=sa,
        sun_source=source,
        sun_extra=frozen_mapping(extra),
        t_range=rng_T,
        sun_xy=(float(sx), float(sy)),
    )
