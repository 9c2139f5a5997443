"""
The uncertainty's extra terms
=============================

- :func:`sky_parts_sigma`: for a dome (fisheye, panorama), half the largest spread of T between the parts of
  one partition of the clear sky: the zenith bands (:data:`ZENITH_BANDS_DEG`) and the azimuth halves
  (either side of the sun's vertical; towards and away from the sun).
- :func:`sigma_parts`: the terms of ``turbidity_sigma`` and how they combine (the JSON's ``sigma_parts``).
- :func:`sun_disc_sigma`: the change of T with the sun at the photo's disc (``sigma_sun``).
- :func:`perturbation_sigma`: the spread of the ensemble's T (``sigma_perturbation``).
- :func:`view_sigma`: for a perspective view, how far T of a narrow patch of sky may be from the
  whole dome's (``sigma_view`` and its three terms).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sky.models import grid_vertex
from .checks import MIN_INLIERS
from .state import Run

if TYPE_CHECKING:
    from .fit import FitResult
    from .state import F64, Mask

__all__ = [
    "VIEW_TREND_MIN_SEPARATION_DEG",
    "ZENITH_BANDS_DEG",
    "perturbation_sigma",
    "sigma_parts",
    "sky_parts_sigma",
    "sun_disc_sigma",
    "view_sigma",
]

ZENITH_BANDS_DEG = ((0.0, 30.0), (30.0, 45.0), (45.0, 60.0), (60.0, 70.0), (70.0, 80.0))
"""The zenith bands of :func:`sky_parts_sigma` (degrees; issue 21's bands, equal enough in clear samples on a
panorama; a band beyond the photo's ``max_zenith`` has no samples and drops out)."""

MIN_PART = MIN_INLIERS // 2
"""A part of the sky is fitted alone only with at least this many clear samples (as a view's parts)."""


def sky_parts_sigma(run: Run, fit: FitResult) -> tuple[float, dict[str, dict[str, float]]]:
    """For a dome (fisheye, panorama): (half the largest spread of T within one partition of the clear sky,
    the parts' T); (0, {}) for a perspective view, whose parts :func:`view_sigma` covers.

    The partitions: the zenith bands of :data:`ZENITH_BANDS_DEG`, the halves either side of the sun's vertical
    (azimuth from the sun 0-180 and 180-360 deg: the model is symmetric about it) and the halves towards and
    away from the sun (the sun's azimuth +- 90 deg). Each part with :data:`MIN_PART` clear samples is fitted
    alone (its own exposure, the quick fit). It is the fit's split-half term (``sigma_split``: halves by zenith
    and by angle from the sun, at their medians) over the partitions issue 21 names: a median split can fall
    where the halves agree while the bands do not (bpy's sunrise: zenith halves 2.03 | 2.05, its bands 2.44
    (0-30 deg) to 1.92). Half the spread, as the split term: each part's T within this much of the middle of
    its partition. A part's T is the minimum of its cost in the whole sky's basin (:func:`_basin_turbidity`):
    a narrow part can have a second minimum far off (a sun at the zenith, T 5: the 70-80 deg band's cost is as
    low at T 12), an ambiguity of that part, not a disagreement of the sky."""
    from .fit import log_luminance_model, turbidity_grid

    assert run.camera is not None and run.consensus is not None  # stage_accept
    if run.camera.projection == "perspective":
        return 0.0, {}
    inl = run.consensus.inliers
    l, th, ga, az = (v[inl] for v in run.used()[:4])
    rel = np.mod(az - run.sun_azimuth, 2.0 * math.pi)
    sunward = (rel < 0.5 * math.pi) | (rel >= 1.5 * math.pi)
    partitions = {
        "zenith_bands": {f"{a:g}-{b:g}": (th >= math.radians(a)) & (th < math.radians(b)) for a, b in ZENITH_BANDS_DEG},
        "azimuth_sides": {"0-180": rel < math.pi, "180-360": rel >= math.pi},
        "azimuth_sun": {"towards": sunward, "away": ~sunward},
    }
    lo, hi = run.t_range
    grid = turbidity_grid(lo, hi)
    rows: dict[int, F64] = {}

    def resid(i: int) -> F64:  # ln Y less the model at grid[i], once per row any part's search reaches
        if i not in rows:
            rows[i] = l - log_luminance_model(grid[i : i + 1, None], th, ga)[0]
        return rows[i]

    worst, parts = 0.0, {}
    for family, masks in partitions.items():
        ts = {}
        for name, m in masks.items():
            if m.sum() >= MIN_PART:
                ts[name] = _basin_turbidity(grid, functools.partial(_part_cost, resid, m), fit)
        parts[family] = ts
        if len(ts) >= 2:
            worst = max(worst, 0.5 * (max(ts.values()) - min(ts.values())))
    return float(min(worst, hi - lo)), parts


def _part_cost(resid: Callable[[int], F64], part: Mask, i: int) -> float:
    """A part's cost at grid row ``i``: the sum of its squared residuals about their mean (its own exposure)."""
    u = resid(i)[part]
    return float(np.sum((u - u.mean()) ** 2))


def _basin_turbidity(grid: F64, cost: F64 | Callable[[int], float], fit: FitResult) -> float:
    """T at the minimum of ``cost`` (over ``grid``; an array, or the cost of row i as ``cost(i)``, evaluated only
    where the search goes) reached downhill from the grid point nearest the whole sky's T, refined by the parabola
    in ln T through it and its neighbours (a bound when the cost falls to it). A row's cost is kept as asked
    for (the search asks for most rows twice); the model rows behind a part's cost are the caller's cache
    (:func:`sky_parts_sigma`): without this one the parts took 0.5 ms more (3.0 -> 3.5 ms on SKIPP'D)."""
    memo: dict[int, float] = {}

    def at(j: int) -> float:
        if j not in memo:
            memo[j] = float(cost(j) if callable(cost) else cost[j])
        return memo[j]

    i = int(np.argmin(np.abs(grid - fit.turbidity)))
    step = -1 if i > 0 and at(i - 1) < at(i) else 1
    while 0 <= i + step < len(grid) and at(i + step) < at(i):
        i += step
    if i == 0 or i == len(grid) - 1:
        return float(grid[i])
    return grid_vertex(grid[i - 1 : i + 2], [at(i - 1), at(i), at(i + 1)], 1)


def sigma_parts(
    fit: FitResult, parts: float, part_ts: Mapping[str, Any], extras: Mapping[str, Any], ensemble: Sequence[float]
) -> dict[str, Any]:
    """The terms of ``turbidity_sigma`` (the JSON's ``sigma_parts``): ``statistical`` (the larger of the
    Gauss-Newton and spatial-jackknife errors), ``split_halves`` (``sigma_split``), ``sky_parts``
    (:func:`sky_parts_sigma`, its parts' T in ``parts``), ``consistency`` (the largest of those three: they
    measure one thing, how far T of part of the sky may be from the whole's, so they are not added), ``sun``,
    ``perturbation``, ``view`` (0 where absent) and ``combined``: how ``turbidity_sigma`` is made of them."""
    stat = float(np.nanmax([fit.sigma_gauss_newton, fit.sigma_jackknife]))
    split = 0.0 if math.isnan(fit.sigma_split) else float(fit.sigma_split)
    out = {
        "statistical": stat,
        "split_halves": split,
        "sky_parts": float(parts),
        "consistency": max(stat, split, float(parts)),
        "sun": float(extras.get("sigma_sun", 0.0)),
        "perturbation": perturbation_sigma(ensemble) if len(ensemble) >= 2 else 0.0,
        "view": float(extras.get("sigma_view", 0.0)),
        "parts": {k: dict(v) for k, v in part_ts.items()},
    }
    out["combined"] = "hypot(consistency, sun, perturbation, view)"
    return out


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
