"""
Estimate Turbidity in the scene: the sky source -> the core -> ``scene.kasumi``
===============================================================================

The steps the Estimate Turbidity operator, the sky sequence and the batch
script share. Each raises :class:`core.errors.KasumiError` subclasses with a
one-line message; the operators turn them into reports, the batch script
(``addon/batch.py``) into exit codes.

- :func:`estimate`: run the core's turbidity estimator on the scene's sky
  source (:mod:`addon.sky.sky_sources`: the sky photo, the world's HDRI or the
  background photo) and store T, its uncertainty and the inlier fraction
  (:func:`store_result`).
- :func:`store_result`, :func:`store_turbidity`: write a result where the
  sidebar's T lives (the group socket when the artist keys it there).
- :func:`diagnostics_path`: where an estimate writes its diagnostics image.
- :func:`checked_inputs`: the sky source's file and options, checked by the
  core's option schema exactly as the batch's and the CLI's are
  (``EstimateOptions.check``, :func:`core.options.check_projection`), on a
  scene that is not linked from a library.

Public: the functions above.
"""

from __future__ import annotations

import os

from ...core.errors import KasumiEstimationError
from .. import compat
from ..compositor import wiring
from . import sky_sources
from .jobs import refuse_linked

__all__ = [
    "SKY_PROFILE_KEY",
    "checked_inputs",
    "diagnostics_path",
    "estimate",
    "sky_profile",
    "store_result",
    "store_sky_profile",
    "store_turbidity",
]


def diagnostics_path(scene) -> str | None:
    """Where an estimate writes its diagnostics image (None: the sidebar turned it off)."""
    return os.path.join(compat.cache_paths(scene)["dir"], "diagnostics.png") if scene.kasumi.write_diagnostics else None


def estimate(scene, progress=None, overrides: dict | None = None) -> dict:
    """Estimate T from the scene's sky source (``scene.kasumi.sky_source``); on success store it in the scene.

    ``overrides``: ``EstimateOptions`` fields that replace those made from
    ``scene.kasumi`` (the batch script passes the options exactly as given,
    e.g. ``--time`` as typed, not rebuilt from the panel's date/time/offset).
    Nothing in the scene changes when the core raises.
    """
    from ...core.estimation import EstimateOptions, estimate_turbidity

    diag = diagnostics_path(scene)
    sky, kwargs = checked_inputs(scene, diag, overrides)
    try:
        # details: the result's sky_profile, the photo's clear sky Match the Lighting fits Blender's sky to
        result = estimate_turbidity(sky, EstimateOptions(**{**kwargs, "details": True}), progress=progress)
    finally:
        sky_sources.discard(sky)  # a packed image's temporary copy
    store_result(scene, result, diag)
    return result


def checked_inputs(scene, diagnostics: str | None = None, overrides: dict | None = None) -> tuple[str, dict]:
    """(image file, ``EstimateOptions`` fields) of the scene's sky source, refused in the core's words.

    The scene must be local (Kasumi's results would be lost on reload of a linked one); the options
    pass the schema's checks the batch and the CLI make, before the image is read. The file may be a
    packed image's temporary copy: :func:`addon.sky.sky_sources.discard` it when done.
    """
    from ...core.estimation import EstimateOptions
    from ...core.options import check_projection

    refuse_linked(scene, "the estimate")
    sky, kwargs = sky_sources.estimate_inputs(scene, diagnostics)
    try:
        kwargs.update(overrides or {})
        check_projection(kwargs)
        EstimateOptions(**kwargs).check()
    except BaseException:
        sky_sources.discard(sky)
        raise
    return sky, kwargs


def store_result(scene, result: dict, diagnostics: str | None = None) -> None:
    """Store an estimate's T (where the sidebar's T lives), σ, inliers, sun and status; an unusable T raises
    :class:`KasumiEstimationError` and stores nothing."""
    T = result.get("attenuation_turbidity", result.get("turbidity"))  # the haze's T (Hosek-Wilkie: mapped)
    if T is None or not (1.0 <= float(T) <= 20.0):
        raise KasumiEstimationError(f"the estimator returned no usable turbidity ({T!r})")
    st = scene.kasumi
    st.turbidity_sigma = float(result.get("attenuation_turbidity_sigma", result.get("turbidity_sigma")) or 0.0)
    st.inlier_fraction = min(max(float(result.get("inlier_fraction") or 0.0), 0.0), 1.0)
    st.sun_source = str(result.get("sun_source") or "")
    if result.get("sun_zenith_deg") is not None:  # the sun Match the Lighting aims the lamp along
        st.estimated_sun_zenith_deg = min(max(float(result["sun_zenith_deg"]), 0.0), 180.0)
        st.estimated_sun_azimuth_deg = float(result.get("sun_azimuth_deg") or 0.0) % 360.0
    st.diagnostics_path = diagnostics if diagnostics and os.path.isfile(diagnostics) else ""
    store_sky_profile(st, result.get("sky_profile"), float(T))
    st.estimated = True
    st.status = (
        f"T = {float(T):.3f} ± {st.turbidity_sigma:.3f}, "
        f"{100 * st.inlier_fraction:.0f}% inliers, sun from {st.sun_source}"
    )
    store_turbidity(scene, float(T))


SKY_PROFILE_KEY = "sky_profile"
"""The ID property of ``scene.kasumi`` that holds the last estimate's ``sky_profile`` (JSON, with the T it was
measured at): Match the Lighting fits Blender's physical sky to it while T and the sun are still that estimate's."""


def store_sky_profile(settings, profile: dict | None, T: float) -> None:
    """Keep ``profile`` (an estimate's ``sky_profile``) with its T; None forgets the last one."""
    import json

    if profile is None:
        if SKY_PROFILE_KEY in settings:
            del settings[SKY_PROFILE_KEY]
        return
    settings[SKY_PROFILE_KEY] = json.dumps({**profile, "turbidity": float(T)})


def sky_profile(settings, T: float, sun_zenith_deg: float) -> dict | None:
    """The stored sky profile when it was measured at this T and sun (else None: T or the sun changed since)."""
    import json

    text = settings.get(SKY_PROFILE_KEY)
    if not text:
        return None
    try:
        p = json.loads(text)
    except ValueError:
        return None
    if (
        abs(float(p.get("turbidity", -1.0)) - T) > 1e-5 * max(T, 1.0)  # T and the sun come back as float32 properties
        or abs(float(p.get("sun_zenith_deg", -1.0)) - sun_zenith_deg) > 1e-3
    ):
        return None
    return p


def store_turbidity(scene, T: float) -> None:
    """Write an estimated T where the sidebar's T lives (the group socket when the artist keys it there)."""
    owner, prop = wiring.turbidity_owner(scene)
    setattr(owner, prop, float(T))
