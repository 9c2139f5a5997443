"""
Acceptance checks
=================

- :func:`check_clear_fraction`: enough clear sky (:data:`MIN_INLIERS`, :data:`MIN_INLIER_FRACTION`),
  with a diagnostics image saying why when refused.
- :func:`check_grey`: refuse a grey or colourless 'clear sky' (:data:`GREY_SKY_BLUENESS`,
  :data:`GREY_SKY_RATIO`, :data:`MIN_MODEL_BLUENESS`), before the sigma is worked out;
  :func:`check_colour_match`, :func:`colour_mismatch`: how much of a clear sky's colour departs
  (:data:`MAX_COLOUR_MISMATCH`).
- :func:`will_be_grey`: a grey sky told from one consensus, so that it is refused before the
  perturbed ensemble members run (:data:`EARLY_GREY_MARGIN`; :func:`is_grey`, :func:`sky_blueness`).
- :func:`refusal_diagnostics`: the diagnostics PNG of a refused estimate.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

import numpy as np

from ..errors import KasumiEstimationError
from .load import relative_scale

if TYPE_CHECKING:
    from ..io.images import SkyImage
    from .fit import RansacResult
    from .sampling import Samples
    from .state import F64, Camera, Pixels
from .state import Run

__all__ = [
    "EARLY_GREY_MARGIN",
    "GREY_SKY_BLUENESS",
    "GREY_SKY_RATIO",
    "MAX_COLOUR_MISMATCH",
    "MIN_INLIERS",
    "MIN_INLIER_FRACTION",
    "MIN_MODEL_BLUENESS",
    "check_clear_fraction",
    "check_colour_match",
    "check_grey",
    "colour_mismatch",
    "is_grey",
    "refusal_diagnostics",
    "sky_blueness",
    "will_be_grey",
]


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


GREY_SKY_BLUENESS = 0.15
"""|ln(B/R)| below this is a grey (neutral) sky."""


GREY_SKY_RATIO = 0.3
"""A 'clear sky' less blue than this fraction of the fitted Preetham sky's
ln(B/R) is an overcast (measured ln B/R photo / model: 0.23 for the overcast
bpy HDRI *city*; 0.35 for a rendered Hosek-Wilkie sky of T = 10, the greyest
clear sky tested; 0.93-2.3 for the clear sunrise, sunset, SKIPP'D and UCEEB
captures)."""


MIN_MODEL_BLUENESS = 0.4
"""A fitted clear sky at least this blue (mean ln(B/R) over the inliers)
cannot be a grey photo sky."""


def check_clear_fraction(run: Run) -> None:
    """Refuse too little clear sky (with a diagnostics image saying why)."""
    n_in, n_use, frac, R = run.n_in, run.n_use, run.inlier_fraction, run.consensus
    assert R is not None  # stage_consensus ran
    if n_in >= MIN_INLIERS and frac >= MIN_INLIER_FRACTION and R.fit is not None:
        return
    if run.use_chroma and R.fit is not None:
        colour_mismatch(run)  # a cloud deck with a clear sky's luminance: say so
    reason = (
        f"too little clear sky: only {n_in} of {n_use} samples ({100 * frac:.0f} %) fit a clear Preetham sky "
        f"(need {MIN_INLIERS} and {100 * MIN_INLIER_FRACTION:.0f} %): clouds, obstacles, lens vignetting or a camera "
        "tone curve, or wrong sun/camera settings"
    )
    if run.opts.diagnostics and run.member == 0:
        refusal_diagnostics(run)
        reason += f" (see {run.opts.diagnostics})"
    raise KasumiEstimationError(reason)


def colour_mismatch(run: Run) -> float:
    """The fraction of the samples that fit the sky in luminance but not in colour; refused above
    :data:`MAX_COLOUR_MISMATCH`."""
    R, ch = run.consensus, run.used()[4]
    assert R is not None and R.residual is not None and R.chroma_residual is not None  # ransac sets both
    lum_ok = np.abs(R.residual) < R.tolerance
    cbad = ~(np.abs(R.chroma_residual) < R.chroma_tolerance).all(axis=1) & np.isfinite(ch).all(axis=1)
    mismatch = float(np.mean(lum_ok & cbad))
    if mismatch > MAX_COLOUR_MISMATCH:
        raise KasumiEstimationError(
            "the sky's luminance follows a clear sky but its colour does not over "
            f"{100 * mismatch:.0f} % of the samples: a uniform cloud deck or fog, or a camera colour far from "
            "the --colourspace given"
        )
    return mismatch


def check_grey(run: Run) -> None:
    """Refuse a grey or colourless 'clear sky' (:func:`_check_sky_colour`) at the consensus fit's T (the T the
    final fit keeps: the acceptance stage changes only its sigma)."""
    R = run.consensus
    if not run.use_chroma or R is None or R.fit is None:
        return
    _, th, ga, _, ch = run.used()
    _check_sky_colour(R, ch, th, ga, run.sun_zenith, cast("F64", run.xyz_to_rgb), R.fit.turbidity)


def check_colour_match(run: Run) -> tuple[float | None, tuple[str, ...]]:
    """(the fraction of samples whose luminance but not colour fits, or None without colour; the
    warnings), once the sky passed :func:`check_grey`."""
    if not run.use_chroma:
        return None, ()
    assert run.consensus is not None and run.fit is not None  # called by stage_accept once the fit is final
    mismatch = colour_mismatch(run)
    if mismatch > 0.2:
        return mismatch, (
            f"the sky colour departs from the Preetham sky over {100 * mismatch:.0f} % of the samples "
            "(camera colour or haze)",
        )
    return mismatch, ()


def _check_sky_colour(
    R: RansacResult, chroma: F64, theta: F64, gamma: F64, sun_zenith: float, xyz_to_rgb: F64, T: float
) -> None:
    """Refuse a grey 'clear sky': a bright uniform cloud deck mimics a hazy
    sky in luminance, but the Preetham sky of the fitted T is blue."""
    blue = sky_blueness(R, chroma, theta, gamma, sun_zenith, xyz_to_rgb, T)
    if blue is None:
        return
    photo, model = blue
    if not math.isfinite(model):
        raise KasumiEstimationError(
            f"the best-fitting Preetham sky (T = {T:.2f}) has no physical colour for this sun; "
            "the photo is probably overcast or fog"
        )
    if is_grey(photo, model):
        raise KasumiEstimationError(
            f"the 'clear sky' is grey (ln B/R = {photo:.2f}) where a Preetham sky of T = {T:.2f} is blue "
            f"({model:.2f}): an overcast or cloud deck, not a clear sky (or a strong white-balance shift)"
        )


def sky_blueness(
    R: RansacResult, chroma: F64, theta: F64, gamma: F64, sun_zenith: float, xyz_to_rgb: F64, T: float
) -> tuple[float, float] | None:
    """(the photo's, the fitted sky's) mean ln(B/R) over the consensus ``R``'s inliers with a colour; the
    model's NaN where it has no physical colour at any of them; None for fewer than 5 such inliers."""
    from .fit import chroma_model

    inl = R.inliers & np.isfinite(chroma).all(axis=1)
    if inl.sum() < 5:
        return None
    photo = float(np.mean(chroma[inl, 1] - chroma[inl, 0]))  # ln(B/R)
    cm = chroma_model(T, theta[inl], gamma[inl], sun_zenith, xyz_to_rgb)
    ok = np.isfinite(cm).all(axis=1)
    return photo, float(np.mean(cm[ok, 1] - cm[ok, 0])) if ok.any() else float("nan")


def is_grey(photo: float, model: float, margin: float = 1.0) -> bool:
    """Whether a photo sky of ln(B/R) ``photo`` is grey where the fitted sky's is ``model``
    (:data:`GREY_SKY_BLUENESS`, :data:`GREY_SKY_RATIO`, :data:`MIN_MODEL_BLUENESS`); ``margin`` < 1
    tightens every threshold (:func:`will_be_grey`).

    >>> is_grey(0.27, 1.17), is_grey(0.27, 1.17, margin=0.8), is_grey(0.30, 1.17, margin=0.8), is_grey(1.1, 0.49)
    (True, True, False, False)
    """
    return model > MIN_MODEL_BLUENESS / margin and (
        abs(photo) < margin * GREY_SKY_BLUENESS or photo < margin * GREY_SKY_RATIO * model
    )


EARLY_GREY_MARGIN = 0.8
""":func:`will_be_grey` calls a sky grey from one consensus when it is grey with every threshold of
:func:`is_grey` tightened by this factor. Measured on the two grey bpy HDRIs, the five ensemble members'
ln(B/R) ratio photo / model: city 0.228-0.233 (refused below 0.3), night 0.052-0.145 (|ln B/R|
0.037-0.107, refused below 0.15); the clear captures are at 0.93-2.3: a 20 % margin is 10x the
members' spread on city."""


def will_be_grey(run: Run) -> bool:
    """Whether the acceptance stage will refuse this sky as grey whichever ensemble member reports: the
    consensus of ``run`` (member 0, the photo as given) is grey by :func:`is_grey` with the margin
    :data:`EARLY_GREY_MARGIN`. Such a sky is refused from member 0 alone (``stage_ensemble``): the same
    refusal, its figures those of member 0's fit rather than the median member's."""
    R = run.consensus
    if not run.use_chroma or R is None or R.fit is None or run.xyz_to_rgb is None:
        return False
    _, th, ga, _, ch = run.used()
    blue = sky_blueness(R, ch, th, ga, run.sun_zenith, run.xyz_to_rgb, R.fit.turbidity)
    return blue is not None and math.isfinite(blue[1]) and is_grey(*blue, margin=EARLY_GREY_MARGIN)


def refusal_diagnostics(run: Run) -> None:
    """Diagnostics of a refused estimate, so the user can see why."""
    from .consensus import sample_blocks
    from .diagnostics import write_diagnostics
    from .fit import complete_uncertainty

    R = run.consensus
    assert R is not None  # check_clear_fraction, after stage_consensus
    l, th, ga, az, _ = run.used()  # the fit's full sigma (members are fitted without it), for the picture only
    R = complete_uncertainty(R, l, th, ga, *run.t_range, blocks=sample_blocks(th, az, run.sun_azimuth))
    partial = {
        "turbidity": R.fit.turbidity if R.fit is not None else R.turbidity,
        "turbidity_sigma": R.fit.sigma if R.fit is not None else float("nan"),
        "sun_zenith_deg": math.degrees(run.sun_zenith),
        "sun_azimuth_deg": math.degrees(run.sun_azimuth),
        "sun_pixel": [float(run.sun_xy[0]), float(run.sun_xy[1])],
        "sun_source": run.sun_source + " (REFUSED: too little clear sky)",
        "inlier_fraction": run.inlier_fraction,
        "samples_used": run.n_use,
        "residual_rms": R.fit.residual_rms if R.fit is not None else float("nan"),
    }
    work = cast("SkyImage", run.work)  # the stages up to the consensus ran
    write_diagnostics(
        cast("str", run.opts.diagnostics),
        work,
        cast("Camera", run.camera),
        cast("Samples", run.samples),
        run.use,
        R,
        partial,
        run.xyz_to_rgb,
        inputs=run.inputs or [None],
        scale=relative_scale(cast("Pixels", run.img), work),
    )
