"""
The measured sky at the directions of Blender's sky table
=========================================================

:func:`sky_profile`: the consensus's clear-sky samples read at :data:`core.sky.blender_sky.DIRECTIONS`
(zenith angle x azimuth from the sun; :func:`core.sky.blender_sky.resample`), as linear luminance (the photo's
own scale) and CIE 1931 xy. Match the Lighting fits the densities of Blender's physical sky to it
(:func:`core.sky.blender_sky.fit_densities`), so Blender's sky is the photo's, not the sky model's. Only in a
result asked for with ``details``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sky import blender_sky

if TYPE_CHECKING:
    from .state import Run

__all__ = ["CUT_MARGIN_DEG", "sky_profile"]

CUT_MARGIN_DEG = 2.0
"""Directions within this of the estimator's lowest sampled zenith (``max_zenith_deg``) are not reported: half
of :func:`core.sky.blender_sky.resample`'s 4 deg cone at least would lie below the samples."""


def _listed(values: Any) -> list[float | None]:
    return [float(v) if math.isfinite(float(v)) else None for v in np.asarray(values, dtype=np.float64)]


def sky_profile(run: Run) -> dict[str, Any]:
    """``{"directions", "luminance", "x", "y", "sun_zenith_deg"}`` of the consensus's inliers (None where no
    inlier lies within the cone of a direction; x and y None throughout for a photo without colour)."""
    S, R = run.samples, run.consensus
    assert S is not None and R is not None  # stage_report ran the acceptance first
    idx = np.flatnonzero(S.usable)[R.inliers]
    zen = np.degrees(S.zenith[idx])
    rel = np.degrees(np.abs(np.mod(S.azimuth[idx] - run.sun_azimuth + math.pi, 2 * math.pi) - math.pi))
    lum = S.luminance[idx]
    if run.use_chroma and run.xyz_to_rgb is not None:
        xyz = S.rgb[idx] @ np.linalg.inv(run.xyz_to_rgb).T
        total = xyz.sum(axis=1)
        ok = total > 0
        x = np.where(ok, xyz[:, 0] / np.where(ok, total, 1.0), np.nan)
        y = np.where(ok, xyz[:, 1] / np.where(ok, total, 1.0), np.nan)
    else:
        x = y = np.full(len(idx), np.nan)
    L, X, Y = blender_sky.resample(zen, rel, lum, x, y)
    # a direction whose cone the sampled dome cuts (run.max_zenith) holds samples on its upper side only: their
    # mean is the sky a few degrees higher (xy 0.0096 off at 80 deg on a Preetham sky); left unmeasured
    cut = np.array([d[0] for d in blender_sky.DIRECTIONS]) > math.degrees(run.max_zenith) - CUT_MARGIN_DEG
    L, X, Y = (np.where(cut, np.nan, v) for v in (L, X, Y))
    return {
        "directions": [list(d) for d in blender_sky.DIRECTIONS],
        "luminance": _listed(L),
        "x": _listed(X),
        "y": _listed(Y),
        "sun_zenith_deg": math.degrees(run.sun_zenith),
    }
