"""
Stage 4: samples
================

- :func:`stage_samples`: candidate directions over the dome (the lattice turned with the sun and the
  ensemble member) -> the usable sky samples (:func:`core.estimation.sampling.gather_samples`),
  excluding the horizon, the aureole (widened around a clipped sun), saturated, invalid, dark and
  out-of-circle pixels; read once per member for every sky model fitted (:attr:`.state.Run.member_samples`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiEstimationError
from .state import ENSEMBLE_SIZE, Run, member_sun, usable_arrays

if TYPE_CHECKING:
    from .sampling import Samples
    from .state import Pixels

__all__ = [
    "AUREOLE_CLIP_FACTOR",
    "AUREOLE_MAX_DEG",
    "AUREOLE_SEARCH_DEG",
    "MAX_CANDIDATES",
    "MIN_USABLE",
    "stage_samples",
]


MAX_CANDIDATES = 60_000
"""Most candidate directions over the dome (a narrow perspective view gets about ``samples`` of them in frame)."""


MIN_USABLE = 30
"""Fewest usable samples (after exclusions) before RANSAC is attempted."""


AUREOLE_CLIP_FACTOR = 1.5
"""Around a clipped sun the aureole exclusion reaches this many times the
angle of the furthest clipped sample within :data:`AUREOLE_SEARCH_DEG`."""


AUREOLE_SEARCH_DEG = 25.0


AUREOLE_MAX_DEG = 30.0


def _sun_exclusion(run: Run) -> float:
    """The aureole exclusion radius (radians) before the glare test."""
    excl = math.radians(float(run.opts.sun_exclusion_deg))
    det = run.sun_extra.get("detection")
    if det is not None and getattr(det, "radius_px", 0) > 0:
        # keep the bloom and its flare out of the samples
        assert run.camera is not None  # stage_camera ran
        excl = max(excl, 2.0 * float(det.radius_px) * run.camera.pixel_scale() + math.radians(2.0))
    return excl


def _widen_aureole(S: Samples, excl: float) -> tuple[Samples, float]:
    """The glare around a clipped sun reaches beyond the clipped pixels: (the samples with the aureole
    widened, the exclusion radius)."""
    near_sat = (S.reason == "saturated") & (S.gamma < math.radians(AUREOLE_SEARCH_DEG))
    if not near_sat.any():
        return S, excl
    wide = min(max(excl, AUREOLE_CLIP_FACTOR * float(S.gamma[near_sat].max())), math.radians(AUREOLE_MAX_DEG))
    grow = (S.reason == "") & (S.gamma < wide)
    reason = S.reason.copy()
    reason[grow] = "sun"
    counts = dict(S.counts)
    counts["sun"] += int(grow.sum())
    counts["usable"] -= int(grow.sum())
    return replace(S, reason=reason, counts=counts), wide


def stage_samples(run: Run) -> Run:
    """Candidate directions over the dome -> the usable sky samples."""
    from .sampling import dome_directions, gather_samples

    run.report(0.4, "sampling the sky")
    if run.member in run.member_samples:  # this member's samples, read for another sky model
        return replace(run, **run.member_samples[run.member])
    cam, opts = run.camera, run.opts
    assert cam is not None  # stage_camera ran
    excl = _sun_exclusion(run)
    max_zen = min(math.radians(float(opts.max_zenith_deg)), cam.max_zenith - 2.0 / cam.radius * cam.max_zenith)
    n = int(opts.samples)
    if hasattr(cam, "sky_fraction"):  # a perspective view holds part of the dome: as many samples in it
        n = int(min(MAX_CANDIDATES, n / max(cam.sky_fraction(max_zen), 1e-3)))
    zen, az = dome_directions(n, max_zen, int(opts.seed))
    # the lattice turns with the sun, so a rotated photo is sampled at the same sky points
    sz, sa = member_sun(run)
    az = np.mod(az + run.sun_azimuth + 2 * np.pi * run.member / ENSEMBLE_SIZE, 2 * np.pi)
    img = cast("Pixels", run.img)  # stage_load ran
    S = gather_samples(img, cam, zen, az, sz, sa, max_zenith=max_zen, sun_exclusion=excl, colourspace=opts.colourspace)
    S, excl = _widen_aureole(S, excl)
    n_use = int(S.usable.sum())
    if n_use < MIN_USABLE:
        detail = ", ".join(f"{k} {v}" for k, v in S.counts.items() if k != "usable" and v)
        raise KasumiEstimationError(
            f"only {n_use} of {len(zen)} sky samples are usable ({detail}): the sky is saturated, black, "
            "outside the image circle or hidden; check the exposure and --center/--radius"
        )
    found: dict[str, Any] = dict(
        samples=S, exclusion=excl, max_zenith=max_zen, candidates=len(zen), used_arrays=usable_arrays(S)
    )
    run.member_samples[run.member] = found  # the samples do not depend on the sky model
    return replace(run, **found)
