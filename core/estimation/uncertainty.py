"""
The uncertainty's extra terms
=============================

- :func:`sun_disc_sigma`: the change of T with the sun at the photo's disc (``sigma_sun``).
- :func:`perturbation_sigma`: the spread of the ensemble's T (``sigma_perturbation``).
- :func:`view_sigma`: for a perspective view, how far T of a narrow patch of sky may be from the
  whole dome's (``sigma_view`` and its three terms).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .checks import MIN_INLIERS
from .state import Run

if TYPE_CHECKING:
    from .fit import FitResult
    from .state import F64, Mask

__all__ = ["VIEW_TREND_MIN_SEPARATION_DEG", "perturbation_sigma", "sun_disc_sigma", "view_sigma"]


def sun_disc_sigma(
    fit: FitResult, extras: Mapping[str, Any], l: F64, theta: F64, azimuth: F64, inliers: Mask, lo: float, hi: float
) -> tuple[FitResult, dict[str, Any]]:
    """(``fit`` with its sigma widened by the change of T with the sun at the disc, ``extras`` with
    that change as ``sigma_sun`` in place of ``sun_disc``) (:data:`core.estimation.sun.SUN_WARN_DEG`)."""
    from ..sky.preetham import angle_between
    from .fit import fit_lm

    if "sun_disc" not in extras or fit is None:
        return fit, dict(extras)
    dz, da = extras["sun_disc"]
    gamma = angle_between(theta[inliers], azimuth[inliers], dz, da)
    alt = fit_lm(l[inliers], theta[inliers], gamma, lo, hi).turbidity
    sigma_sun = abs(alt - fit.turbidity)
    extras = {k: v for k, v in extras.items() if k != "sun_disc"} | {"sigma_sun": sigma_sun}
    return dataclasses.replace(fit, sigma=float(math.hypot(fit.sigma, sigma_sun))), extras


def perturbation_sigma(ts: Sequence[float]) -> float:
    """The spread of the ensemble's T: the sample standard deviation."""
    return float(np.std(np.asarray(ts, dtype=np.float64), ddof=1))


def view_sigma(run: Run, fit: FitResult) -> tuple[float | None, dict[str, float]]:
    """For a perspective view: how far T of a narrow patch of sky may be from the whole dome's, and its
    three terms (``sigma_view_parts``, ``sigma_view_trend``, ``sigma_view_unexplained``); (None, {})
    for other cameras.

    Three terms, added in quadrature:

    - parts of the frame: the largest change of T fitted on one part of the frame's clear samples,
      a half (left, right, lower, upper) or a quarter by zenith angle (the model departs from a real
      sky most towards the horizon, and a median split dilutes that band: a sunset view measured
      T 2.3, 2.5, 3.0 and 17.6 on its four zenith quarters, 3.4 on all);
    - the zenith trend: the change of T extrapolated from the patch's own zenith trend
      (:func:`_view_trend`) to the mean zenith of the dome;
    - unexplained clear sky (:func:`_view_unexplained`): the change of T when the frame's samples that
      have the clear sky's colour but that the consensus left out are fitted too.

    A real sky departs from the model differently in each part; the parts say by how much within the
    frame, the trend how much further the dome reaches, the last how much T depends on the
    consensus keeping only part of a clear frame (measured on the bpy sunset: T 2.55 | 3.36 on the
    upper | lower half of a view, 2.17 | 2.63 over the dome, and the views 0.4-1.0 above the dome's T;
    a sunrise view whose consensus kept 38 % of a clear frame: T 1.82, 2.22 with the rest of its
    clear-coloured sky, 2.02 over the dome)."""
    from .fit import fit_lm

    assert run.camera is not None and run.samples is not None and run.consensus is not None  # stage_accept
    if run.camera.projection != "perspective":
        return None, {}
    S, inl = run.samples, run.consensus.inliers
    l, th, ga, _, _ = run.used()
    x, y = S.x[run.use], S.y[run.use]
    parts = [x < np.median(x[inl]), x >= np.median(x[inl]), y < np.median(y[inl]), y >= np.median(y[inl])]
    q = np.quantile(th[inl], [0.25, 0.5, 0.75]) if inl.any() else []
    parts += [th <= q[0], (th > q[0]) & (th <= q[1]), (th > q[1]) & (th <= q[2]), th > q[2]] if len(q) else []
    worst = 0.0
    for part in parts:
        m = inl & part
        if m.sum() >= MIN_INLIERS // 2:
            worst = max(worst, abs(fit_lm(l[m], th[m], ga[m], *run.t_range, quick=True).turbidity - fit.turbidity))
    mz = float(run.max_zenith)
    dome = (math.sin(mz) - mz * math.cos(mz)) / (1.0 - math.cos(mz))  # mean zenith of the cap
    trend = _view_trend(run, l, th, ga, inl, th, dome)
    unexplained = _view_unexplained(run, l, th, ga, fit)
    terms = {"sigma_view_trend": trend, "sigma_view_parts": worst, "sigma_view_unexplained": unexplained}
    lo, hi = run.t_range
    return float(min(math.hypot(worst, trend, unexplained), hi - lo)), terms


def _view_unexplained(run: Run, l: F64, th: F64, ga: F64, fit: FitResult) -> float:
    """|T refitted on the clear samples plus those outside the consensus whose colour still matches the
    fitted sky - T|: a narrow frame's consensus may keep one part of a clear sky and leave the rest,
    which the model cannot fit at the same T, out (a cloud has a cloud's colour and stays out)."""
    from .fit import fit_lm

    R = run.consensus
    assert R is not None  # from view_sigma
    if not run.use_chroma or R.chroma_residual is None:
        return 0.0
    colour_ok = (np.abs(R.chroma_residual) < R.chroma_tolerance).all(axis=1)
    wide = R.inliers | colour_ok
    if wide.sum() <= R.inliers.sum() or wide.sum() < MIN_INLIERS:
        return 0.0
    return float(abs(fit_lm(l[wide], th[wide], ga[wide], *run.t_range, quick=True).turbidity - fit.turbidity))


VIEW_TREND_MIN_SEPARATION_DEG = 2.0
"""The zenith trend of a view is only taken when its two halves' mean zeniths are this far apart."""


def _view_trend(run: Run, l: F64, th: F64, ga: F64, inl: Mask, key: F64, dome_mean: float) -> float:
    """|dT/d key| of the view (T of its clear samples below vs above their median ``key``, a zenith angle
    or an angle from the sun, over the halves' mean ``key`` difference) times the distance from the
    patch's mean ``key`` to the dome's, at most the width of the T range."""
    from .fit import fit_lm

    k = key[inl]
    med = np.median(k)
    a, b = inl & (key <= med), inl & (key > med)
    if a.sum() < MIN_INLIERS // 2 or b.sum() < MIN_INLIERS // 2:
        return 0.0
    sep = float(key[b].mean() - key[a].mean())
    if sep < math.radians(VIEW_TREND_MIN_SEPARATION_DEG):
        return 0.0
    ta = fit_lm(l[a], th[a], ga[a], *run.t_range, quick=True).turbidity
    tb = fit_lm(l[b], th[b], ga[b], *run.t_range, quick=True).turbidity
    lo, hi = run.t_range
    return float(min(abs(tb - ta) / sep * abs(float(k.mean()) - dome_mean), hi - lo))
