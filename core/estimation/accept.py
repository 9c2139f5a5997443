"""
Stage 7: accept
===============

- :func:`stage_accept`: the acceptance checks (:mod:`.checks`), the final fit and its 1-sigma
  uncertainty (fit, the parts of the sky, perturbation spread, the sun disc, a perspective view's terms:
  :mod:`.uncertainty`, itemised in ``sigma_parts``) and the warnings about the fit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from typing import TYPE_CHECKING, cast

from .checks import check_clear_fraction, check_colour_match, check_grey
from .state import Run, frozen_mapping
from .uncertainty import perturbation_sigma, sigma_parts, sky_parts_sigma, sun_disc_sigma, view_sigma

if TYPE_CHECKING:
    from .fit import FitResult

__all__ = ["stage_accept"]


def stage_accept(run: Run) -> Run:
    """Acceptance checks: enough clear sky, a clear sky's colour; the final fit and its sigma."""
    run.report(0.85, "fitting T (Levenberg-Marquardt)")
    check_clear_fraction(run)
    check_grey(run)  # before the sigma terms: a grey sky is refused without them
    l, th, _, az, _ = run.used()
    assert run.consensus is not None  # check_clear_fraction passed: a consensus with a fit
    fit = cast("FitResult", run.consensus.fit)
    parts, part_ts = sky_parts_sigma(run, fit)
    fit = dataclasses.replace(fit, sigma=max(fit.sigma, parts))  # one consistency term: the largest
    fit, extra = sun_disc_sigma(fit, run.sun_extra, l, th, az, run.consensus.inliers, *run.t_range)
    if len(run.ensemble) >= 2:
        fit = dataclasses.replace(fit, sigma=float(math.hypot(fit.sigma, perturbation_sigma(run.ensemble))))
    sv, view_terms = view_sigma(run, fit)
    if sv is not None:
        fit = dataclasses.replace(fit, sigma=float(math.hypot(fit.sigma, sv)))
        extra = {**extra, **view_terms, "sigma_view": sv}
    extra["sigma_parts"] = sigma_parts(cast("FitResult", run.consensus.fit), parts, part_ts, extra, run.ensemble)
    run = replace(run, fit=fit, sun_extra=frozen_mapping(extra))
    mismatch, colour_warnings = check_colour_match(run)
    run = replace(run, colour_mismatch=mismatch).with_warnings(*colour_warnings)
    return run.with_warnings(*_fit_warnings(run))


def _fit_warnings(run: Run) -> list[str]:
    """Warnings about where the fitted T lies and how well it fits."""
    from ..sky.preetham import SAFE_MIN_TURBIDITY

    fit, (lo, hi), w = run.fit, run.t_range, []
    assert fit is not None and run.img is not None  # stage_accept set the fit
    if fit.at_bound == "lower":
        w.append(
            f"T is at the model's lower validity limit {lo:.2f}: the sky is as clear as (or clearer than) "
            "the Preetham model can represent"
        )
    elif fit.at_bound == "upper":
        w.append(f"T is at the upper limit {hi:.2f} of the search range")
    if fit.turbidity < SAFE_MIN_TURBIDITY and fit.at_bound is None:
        w.append(f"T < {SAFE_MIN_TURBIDITY}: the Preetham luminance gradient is barely positive here")
    if fit.secondary_minimum is not None:
        w.append(f"ambiguous: T = {fit.secondary_minimum:.2f} explains the sky almost as well")
    if fit.residual_rms > 0.08:
        w.append(f"poor fit (RMS {fit.residual_rms:.3f} in ln ratio): the sky departs from the Preetham model")
    if run.inlier_fraction < 0.5:
        w.append(f"only {100 * run.inlier_fraction:.0f} % of the sky samples are clear sky")
    sv = run.sun_extra.get("sigma_view")
    if sv is not None and fit.sigma > fit.turbidity:
        w.append(
            f"the frame constrains T only weakly (sigma {fit.sigma:.2f}, of which {sv:.2f} from how T changes across "
            "the frame and beyond it): a narrow patch of sky near the horizon, where the model departs most "
            "from a real sky"
        )
    if not run.img.is_hdr and run.opts.gamma is None and not run.opts.linear:
        w.append(
            "8/16-bit photo decoded as sRGB: a camera tone curve or lens vignetting biases T; prefer linear HDR/EXR"
        )
    return w
