"""
Turbidity fit
=============

Eq. 1 of the Kasumi paper, made robust: the luminance ratio of every sky
sample to a reference is compared with the Preetham sky's, over T in the
model's valid part of [1, 20].

- :func:`log_luminance_model`: ln F_Y(theta, gamma; T), the model's log
  luminance up to the per-image constant.
- :func:`chroma_model`: ln(R/G), ln(B/G) the Preetham sky predicts (up to a
  per-image white balance).
- :func:`projected_residual`: Eq. 1's residuals in log form with the
  reference eliminated.
- :func:`coarse_scan`: cost over a T grid (the start for LM; it escapes the
  local minima of the non-monotone ratio curves).
- :func:`fit_lm`: Levenberg-Marquardt (numpy, :mod:`.optimize`) from the
  coarse minimum, with a 1-sigma uncertainty (Gauss-Newton and spatial
  jackknife).
- :func:`ransac`: clear-sky (inlier) / cloud (outlier) separation with an
  adaptive number of iterations, using luminance and chromaticity.
- :func:`complete_uncertainty`: the sigma of a consensus searched without it.
- :class:`FitResult`, :class:`RansacResult`.

The reference
-------------
Eq. 1 divides by the luminance of one reference point. A single pixel is
fragile (it may be a cloud, noise or flare), so the reference here is the
*geometric mean of the inlier samples*: with l_i = ln Y_i (photo) and
m_i(T) = ln F_Y (model), the residual is

    r_i(T) = [l_i - m_i(T)] - mean_inliers[l - m(T)],

which is ln(Y_i / Y_ref) - ln(Y_i(T) / Y_ref(T)) for that virtual reference:
the unknown exposure cancels, every inlier contributes to the reference, and
the reference is recomputed after RANSAC has removed clouds. Working with
log ratios makes the residual a relative error, the natural scale of
photometric noise.

References
----------
- C. Morales, T. Oishi and K. Ikeuchi, Turbidity-based aerial perspective
  rendering for mixed reality (Eq. 1).
- M. A. Fischler and R. C. Bolles, "Random sample consensus", CACM 24(6),
  1981 (adaptive iteration count N = log(1-p) / log(1-w^s)).
- O. Chum, J. Matas and J. Kittler, "Locally optimized RANSAC", DAGM 2003.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..sky.chroma import log_chroma_ratios
from ..sky.models import grid_vertex
from ..sky.preetham import (
    HORIZON_CLAMP,
    perez_coefficients,
    perez_function,
    zenith_chromaticity,
)
from .optimize import levenberg_marquardt, minimize_scalar_bounded

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ..sky.models import BoundSky

    F32 = NDArray[np.float32]
    F64 = NDArray[np.float64]
    Mask = NDArray[np.bool_]
    Index = NDArray[np.integer[Any]]
    Tables = dict[str, Any]  # :func:`_ransac_tables`: arrays, flags and the grid by name
    Coarse = tuple[Index, F64]  # :func:`fit_lm`'s ``coarse``: (grid rows, the cost there)
    Start = tuple[int, Mask]  # a consensus to refine: (grid index, inliers)
    Refined = tuple[Mask, float, float, F64, F64, float]  # :func:`_ransac_refine`'s result

__all__ = [
    "CHROMA_TOLERANCE",
    "LUMINANCE_TOLERANCE",
    "FitResult",
    "RansacResult",
    "chroma_model",
    "coarse_scan",
    "complete_uncertainty",
    "fit_lm",
    "fitted_model_name",
    "log_luminance_model",
    "projected_residual",
    "ransac",
    "sky_scope",
    "turbidity_grid",
]

LUMINANCE_TOLERANCE = (0.015, 0.08, 0.12)
"""(floor, first pass, ceiling) of the inlier threshold on |ln-ratio residual|.
The first RANSAC pass uses the middle value; refinements set 3.5 robust
sigmas of the inlier residuals, clipped to [floor, ceiling]."""

CHROMA_TOLERANCE = (0.012, 0.06, 0.10)
"""The same for the log-chromaticity residuals ln(R/G), ln(B/G)."""

_MIN_SET = 3  # minimal RANSAC set: T plus the per-image reference (2 unknowns), one spare against ambiguity

_SKY: ContextVar[BoundSky | None] = ContextVar("kasumi_sky_model", default=None)


def fitted_model_name() -> str:
    """The ``--sky-model`` name of the model the current :func:`sky_scope` fits (``preetham`` outside one)."""
    sky = _SKY.get()
    return "preetham" if sky is None else sky.model.name


@contextmanager
def sky_scope(sky: BoundSky | None) -> Iterator[None]:
    """Fit the sky model ``sky`` (a :class:`core.sky.models.BoundSky`: a model of
    :data:`core.sky.models.SKY_MODELS` for one sun and albedo) inside the ``with`` block.

    Outside any scope, and for a model with ``native_perez`` (Preetham), every function here evaluates
    the Preetham model with its own Perez code; for another model the model functions
    (:func:`log_luminance_model`, :func:`chroma_model` and their tables) call the model's.
    A context variable, so concurrent estimates (threads, the add-on's job) each keep their own."""
    token = _SKY.set(None if sky is None or sky.model.native_perez else sky)
    try:
        yield
    finally:
        _SKY.reset(token)


def log_luminance_model(T: ArrayLike, theta: ArrayLike, gamma: ArrayLike) -> F64:
    """ln F_Y(theta, gamma; T): the model's log luminance up to a constant (the model of the
    :func:`sky_scope`, Preetham by default).

    The caller restricts T to the model's valid range; F is floored at 1e-12
    anyway so the value stays finite.

    Examples
    --------
    >>> v = log_luminance_model(np.array([[2.0], [3.0]]), np.array([0.1, 0.5]), np.array([0.8, 1.2]))
    >>> v.shape
    (2, 2)
    """
    sky = _SKY.get()
    if sky is not None:
        return sky.log_luminance(T, theta, gamma)
    c = perez_coefficients(np.asarray(T, dtype=np.float64))["Y"]
    return cast("F64", np.log(np.maximum(perez_function(theta, gamma, c), 1e-12)))


def chroma_model(T: ArrayLike, theta: ArrayLike, gamma: ArrayLike, sun_zenith: float, xyz_to_rgb: F64) -> F64:
    """ln(R/G), ln(B/G) of the Preetham sky (shape (..., 2)).

    Depends on the chromaticity only, so neither exposure nor Y_z matter;
    an unknown white balance adds a constant per channel ratio (eliminated by
    the caller). Where the model's RGB has a non-positive channel (its
    chromaticity leaves the gamut at very high T) the result is NaN. In a :func:`sky_scope` of
    another model, that model's (for the scope's sun).
    """
    sky = _SKY.get()
    if sky is not None:
        return sky.chroma(T, theta, gamma, xyz_to_rgb)
    return _chroma_of(T, lambda c: perez_function(theta, gamma, c), sun_zenith, xyz_to_rgb)


def _chroma_of(T: ArrayLike, perez: Callable[[F64], F64], sun_zenith: float, xyz_to_rgb: F64) -> F64:
    """:func:`chroma_model` with the Perez function at the samples given as ``perez(coefficients)``
    (:meth:`_Points.perez` reuses the samples' geometry)."""
    T = np.asarray(T, dtype=np.float64)
    coeffs = perez_coefficients(T)
    cx, cy = coeffs["x"], coeffs["y"]
    xz, yz = zenith_chromaticity(T, sun_zenith)
    zero = np.zeros_like(T)
    x = xz * perez(cx) / perez_function(zero, sun_zenith, cx)
    y = yz * perez(cy) / perez_function(zero, sun_zenith, cy)
    return log_chroma_ratios(x / y, 1.0, (1.0 - x - y) / y, xyz_to_rgb)


def projected_residual(T: ArrayLike, l: F64, theta: ArrayLike, gamma: ArrayLike) -> F64:
    """Residuals r_i(T) of Eq. 1 in log form, reference = geometric mean.

    Examples
    --------
    >>> th, ga = np.array([0.2, 0.6, 1.0]), np.array([0.9, 0.5, 1.4])
    >>> l = log_luminance_model(3.0, th, ga) + 1.7  # exposure is arbitrary
    >>> bool(np.abs(projected_residual(3.0, l, th, ga)).max() < 1e-12)
    True
    """
    u = l - log_luminance_model(T, theta, gamma)
    return cast("F64", u - u.mean(axis=-1, keepdims=True))


@dataclass(frozen=True)
class _Points:
    """Sample geometry for repeated model evaluations: sec theta (clamped as the model clamps it),
    gamma and cos^2 gamma, computed once (a fit evaluates the model 10-20 times on the same samples;
    :func:`log_luminance_model` recomputes both cosines every time)."""

    sec: F64
    gamma: F64
    cg2: F64
    theta: F64
    sky: BoundSky | None = None  # the sky_scope's model (None: Preetham, by the Perez code here)

    @classmethod
    def of(cls, theta: ArrayLike, gamma: ArrayLike) -> _Points:
        ga = np.asarray(gamma, dtype=np.float64)
        cg = np.cos(ga)
        th = np.asarray(theta, dtype=np.float64)
        return cls(1.0 / np.cos(np.minimum(th, HORIZON_CLAMP)), ga, cg * cg, th, _SKY.get())

    def perez(self, coeffs: F64) -> F64:
        """:func:`core.sky.perez_function` at these samples for one channel's coefficients (5, ...)."""
        A, B, C, D, E = coeffs
        return cast("F64", (1.0 + A * np.exp(B * self.sec)) * (1.0 + C * np.exp(D * self.gamma) + E * self.cg2))

    def log_luminance(self, T: ArrayLike) -> F64:
        """:func:`log_luminance_model` at these samples (T a scalar or a column (k, 1))."""
        if self.sky is not None:
            return self.sky.log_luminance(T, self.theta, self.gamma)
        y = self.perez(perez_coefficients(np.asarray(T, dtype=np.float64))["Y"])
        return cast("F64", np.log(np.maximum(y, 1e-12)))

    def chroma(self, T: ArrayLike, sun_zenith: float, xyz_to_rgb: F64) -> F64:
        """:func:`chroma_model` at these samples."""
        if self.sky is not None:
            return self.sky.chroma(T, self.theta, self.gamma, xyz_to_rgb)
        return _chroma_of(T, self.perez, sun_zenith, xyz_to_rgb)

    def residual(self, T: ArrayLike, l: F64) -> F64:
        """:func:`projected_residual` at these samples."""
        u = l - self.log_luminance(T)
        return cast("F64", u - u.mean(axis=-1, keepdims=True))

    def cost(self, grid: ArrayLike, l: F64) -> F64:
        """:func:`coarse_scan` at these samples."""
        r = self.residual(np.asarray(grid, dtype=np.float64)[:, None], l)
        return cast("F64", np.sum(r * r, axis=1))


def turbidity_grid(lo: float, hi: float, n: int = 121) -> F64:
    """Geometric grid on [lo, hi] (the ratio curves change fastest at low T), read-only: made once per range
    (an estimate asks for its grid about ten times, numpy's geomspace 40 us each).

    Examples
    --------
    >>> g = turbidity_grid(1.65, 20.0, 5)
    >>> round(float(g[0]), 2), round(float(g[-1]), 2), g.flags.writeable
    (1.65, 20.0, False)
    """
    return _grid(float(lo), float(hi), int(n))


@functools.lru_cache(maxsize=64)
def _grid(lo: float, hi: float, n: int) -> F64:
    g = np.geomspace(lo, hi, n)
    g.flags.writeable = False
    return g


def coarse_scan(grid: F64, l: F64, theta: F64, gamma: F64) -> F64:
    """Sum of squared projected residuals for every T of ``grid``.

    Returns
    -------
    cost : ndarray (len(grid),)
    """
    r = projected_residual(grid[:, None], l[None, :], theta[None, :], gamma[None, :])
    return cast("F64", np.sum(r * r, axis=1))


@dataclass
class FitResult:
    """Levenberg-Marquardt fit of T on a set of samples.

    Attributes
    ----------
    turbidity, sigma : float
        Estimate and 1-sigma uncertainty: the largest of the Gauss-Newton
        and spatial-jackknife standard errors and (after RANSAC) the
        split-half model-consistency term.
    sigma_gauss_newton, sigma_jackknife, sigma_split : float
    residual_rms : float
        RMS of the ln-ratio residuals (about the relative error).
    at_bound : str or None
        "lower" / "upper" when the optimum is at the edge of the allowed range.
    secondary_minimum : float or None
        Turbidity of another local minimum of the coarse scan whose cost is
        within the noise of the best (the estimate is ambiguous).
    nfev : int
    """

    turbidity: float
    sigma: float
    sigma_gauss_newton: float
    sigma_jackknife: float
    residual_rms: float
    at_bound: str | None = None
    secondary_minimum: float | None = None
    nfev: int = 0
    start: float = float("nan")
    sigma_split: float = float("nan")


def _jackknife_sigma(T: float, l: F64, pts: _Points, blocks: Index, h: float = 1e-4) -> float:
    """Delete-one-block jackknife standard error, one Gauss-Newton step per block.

    Each block's sums are the totals less that block's (one ``bincount`` each), so the cost does
    not grow with the number of blocks."""
    u = l - pts.log_luminance(T)
    du = -(pts.log_luminance(T + h) - pts.log_luminance(T - h)) / (2 * h)
    ids, inv = np.unique(blocks, return_inverse=True)
    if len(ids) < 4:
        return float("nan")
    tot = [np.bincount(inv, weights=v, minlength=len(ids)) for v in (None, u, du, du * u, du * du)]
    k_n, k_u, k_d, k_du, k_dd = (float(np.sum(t)) - np.asarray(t, dtype=np.float64) for t in tot)  # the kept samples
    with np.errstate(divide="ignore", invalid="ignore"):
        den = k_dd - k_d * k_d / k_n  # jk @ jk with jk = du - mean(du) over the kept samples
        num = k_du - k_d * k_u / k_n  # jk @ uk
    ok = (k_n >= 5) & (den > 0)
    ests = T - num[ok] / den[ok]
    k = len(ests)
    if k < 4:
        return float("nan")
    return float(np.sqrt((k - 1) / k * np.sum((ests - ests.mean()) ** 2)))


def _refine(fun: Callable[[float], F64], grid: F64, i0: int, lo: float, hi: float) -> tuple[float, int]:
    """LM from the coarse minimum grid[i0]; Brent on its grid cell if LM leaves [lo, hi] or jumps basins.

    Returns (T, residual evaluations of the LM).
    """
    T0 = float(grid[i0])
    res = levenberg_marquardt(fun, T0, x_scale=max(T0, 1.0), xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    T, nfev = (res.x, res.nfev) if res.status >= 0 else (T0, 0)
    if not np.isfinite(T) or lo > T or hi < T or abs(T - T0) > 0.25 * (hi - lo):
        # LM left the valid range or jumped to a far basin: keep the bounded optimum
        a = float(grid[max(i0 - 1, 0)])
        b = float(grid[min(i0 + 1, len(grid) - 1)])
        T = minimize_scalar_bounded(lambda t: float(np.sum(fun(t) ** 2)), (a, b), xatol=1e-10).x
    return float(T), nfev


def _secondary_minimum(grid: F64, cost: F64, T: float, sigma: float, best: float, s2: float) -> float | None:
    """A local minimum of the coarse scan away from T whose cost is within the noise of the best, or None."""
    interior = (cost[1:-1] <= cost[:-2]) & (cost[1:-1] <= cost[2:])
    for j in np.flatnonzero(interior) + 1:
        if abs(grid[j] - T) > max(3 * sigma, 0.15 * T) and cost[j] <= best + 4.0 * s2:
            return float(grid[j])
    return None


COARSE_BASINS = 3
"""How many of the coarse scan's local minima (lowest first) are scanned on the full grid: a narrow basin
can fall between two coarse rows and read higher there than a shallow far one (measured: the lower half
of a sky with the sun at the zenith, T 4 at cost 0 read 0.018 at the coarse rows beside it, and T 15.6
0.012, so the half's fit went to 15.5 and its split term to 5.7)."""


def _coarse_minima(cost: F64) -> list[int]:
    """Indices of the local minima of ``cost`` (its ends included), the lowest :data:`COARSE_BASINS` first.

    >>> _coarse_minima(np.array([3.0, 1.0, 2.0, 0.5, 4.0, 0.7]))
    [3, 5, 1]
    """
    n = len(cost)
    if n <= 2:
        return [int(np.argmin(cost))]
    left = np.r_[True, cost[1:] <= cost[:-1]]
    right = np.r_[cost[:-1] <= cost[1:], True]
    idx = np.flatnonzero(left & right)
    return [int(i) for i in idx[np.argsort(cost[idx], kind="stable")][:COARSE_BASINS]]


def _scan(
    l: F64, pts: _Points, grid: F64, table: F64 | None, cost: F64 | None, coarse: Coarse | None
) -> tuple[int, F64, F64, int, F64, F64]:
    """The coarse-scan minimum of Eq. 1's cost: (its index in ``grid``, the T values and costs the
    parabola through it uses with its index there, the T values and costs searched for a secondary
    minimum). With ``coarse`` = (rows, costs there) the grid is scanned only between the neighbours of
    the coarse minimum (:data:`COARSE_STEP`)."""
    if coarse is not None:
        rows, ccost = coarse
        best: tuple[float, int, F64, F64, int] | None = None
        for c in _coarse_minima(np.asarray(ccost, dtype=np.float64)):
            a = max(int(rows[max(c - 1, 0)]) - 1, 0)
            b = min(int(rows[min(c + 1, len(rows) - 1)]) + 1, len(grid) - 1)
            local = pts.cost(grid[a : b + 1], l)
            j = int(np.argmin(local))
            if best is None or local[j] < best[0]:
                best = (float(local[j]), a, grid[a : b + 1], local, j)
        assert best is not None
        _, a, vgrid, local, j = best
        return a + j, vgrid, local, j, grid[rows], np.asarray(ccost, dtype=np.float64)
    if cost is not None:
        cost = np.asarray(cost, dtype=np.float64)
    elif table is None:
        cost = pts.cost(grid, l)
    else:
        u = l[None, :] - table
        u = u - u.mean(axis=1, keepdims=True)
        cost = np.sum(u * u, axis=1)
    i0 = int(np.argmin(cost))
    return i0, grid, cost, i0, grid, cost


def fit_lm(
    l: ArrayLike,
    theta: ArrayLike,
    gamma: ArrayLike,
    lo: float,
    hi: float,
    *,
    blocks: Index | None = None,
    grid: F64 | None = None,
    table: F64 | None = None,
    quick: bool = False,
    cost: F64 | None = None,
    coarse: Coarse | None = None,
) -> FitResult:
    """Fit T in [lo, hi] to log luminances ``l`` at (theta, gamma).

    A coarse scan over a geometric grid picks the start, Levenberg-Marquardt
    (:func:`.optimize.levenberg_marquardt`, numpy only; scipy's
    ``least_squares(method="lm")`` is its test oracle) refines it; an optimum
    outside [lo, hi] is clipped to the bound and reported.

    Parameters
    ----------
    l, theta, gamma : ndarray (n,)
        Photo log luminance and sample geometry (radians).
    lo, hi : float
        Allowed turbidity range (the model's valid range within [1, 20]).
    blocks : ndarray of int, optional
        Spatial block label per sample for the jackknife uncertainty.
    grid, table : ndarray, optional
        The coarse-scan T grid and, to skip recomputing it, the model's log
        luminance on it, ``log_luminance_model(grid[:, None], theta, gamma)``.
    cost : ndarray, optional
        The coarse scan itself (:func:`coarse_scan` on ``grid``), when the caller has it.
    coarse : (rows, costs), optional
        The scan at ``grid[rows]`` only (:data:`COARSE_STEP`): the grid is then scanned between the
        neighbours of its minimum (the same minimum as a whole-grid scan where the cost has one
        minimum per coarse cell, for a fraction of the model evaluations).
    quick : bool
        Refine the coarse minimum by a parabola through the three grid
        points around it instead of running LM, and skip the uncertainty
        (for RANSAC's intermediate refits and the split-half checks; the
        reported estimate always comes from LM).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> th, ga = rng.uniform(0, 1.3, 300), rng.uniform(0.3, 2.5, 300)
    >>> l = log_luminance_model(2.7, th, ga)
    >>> round(fit_lm(l, th, ga, 1.65, 20.0).turbidity, 6)
    2.7
    """
    l = np.asarray(l, dtype=np.float64)
    n = len(l)
    if grid is None:
        grid = turbidity_grid(lo, hi)
    pts = _Points.of(theta, gamma)
    i0, vgrid, vcost, vj, sgrid, scost = _scan(l, pts, grid, table, cost, coarse)
    T0 = float(grid[i0])

    def fun(t: float) -> F64:
        return pts.residual(t, l)

    if quick:
        T = grid_vertex(vgrid, vcost, vj)
        r = fun(T)
        return FitResult(T, float("nan"), float("nan"), float("nan"), float(np.sqrt(np.mean(r * r))), None, None, 0, T0)

    T, nfev = _refine(fun, grid, i0, lo, hi)
    at_bound = None
    if lo + 1e-6 >= T:
        T, at_bound = lo, "lower"
    elif hi - 1e-6 <= T:
        T, at_bound = hi, "upper"
    r = fun(T)
    h = 1e-5 * max(T, 1.0)
    J = (pts.residual(T + h, l) - pts.residual(T - h, l)) / (2 * h)
    dof = max(n - 2, 1)
    s2 = float(r @ r) / dof
    jj = float(J @ J)
    sig_gn = float(np.sqrt(s2 / jj)) if jj > 0 else float("inf")
    sig_jk = _jackknife_sigma(T, l, pts, blocks) if blocks is not None else float("nan")
    sigma = float(np.nanmax([sig_gn, sig_jk]))
    second = _secondary_minimum(sgrid, scost, T, sigma, float(np.sum(r * r)), s2)
    return FitResult(T, sigma, sig_gn, sig_jk, float(np.sqrt(np.mean(r * r))), at_bound, second, nfev, T0)


def _with_split_sigma(
    fit: FitResult,
    l: F64,
    theta: F64,
    gamma: F64,
    lo: float,
    hi: float,
    grid: F64,
    table: F64 | None = None,
    min_half: int = 30,
    *,
    costs: Callable[[Mask], Coarse] | None = None,
) -> FitResult:
    """Add a model-consistency term to the uncertainty.

    The inliers are split in halves near/far from the sun and high/low in
    the sky, each half is fitted alone; half the largest disagreement is a
    systematic error (lens vignetting, tone curve, model mismatch) that the
    statistical errors miss. For a sky the model explains, it is at the
    noise level. ``costs(mask)``, when given, is the coarse scan of the samples ``mask``
    (:func:`_masked_costs`); else ``table`` (the model on ``grid``) or the model itself is scanned.
    """
    diffs = []
    for key in (gamma, theta):
        med = np.median(key)
        a, b = key <= med, key > med
        if a.sum() >= min_half and b.sum() >= min_half:
            ta, tb = (_half_T(l, theta, gamma, m, lo, hi, grid, table, costs) for m in (a, b))
            diffs.append(abs(ta - tb))
    if not diffs:
        return fit
    fit.sigma_split = 0.5 * max(diffs)
    fit.sigma = float(max(fit.sigma, fit.sigma_split))
    return fit


def _half_T(
    l: F64,
    theta: F64,
    gamma: F64,
    m: Mask,
    lo: float,
    hi: float,
    grid: F64,
    table: F64 | None,
    costs: Callable[[Mask], Coarse] | None,
) -> float:
    """The quick fit of T on the samples ``m``."""
    if costs is not None:
        return fit_lm(l[m], theta[m], gamma[m], lo, hi, grid=grid, coarse=costs(m), quick=True).turbidity
    tab = None if table is None else table[:, m]
    return fit_lm(l[m], theta[m], gamma[m], lo, hi, grid=grid, table=tab, quick=True).turbidity


COARSE_STEP = 4
"""The fits inside the consensus scan every 4th T of the 121-point grid (where the chromaticity is
tabulated too) from a table of the model, then the grid between the neighbours of that minimum
from the model itself (:func:`fit_lm` ``coarse``)."""


def coarse_rows(n: int, step: int = COARSE_STEP) -> Index:
    """Grid indices of the coarse scan: every ``step``-th of ``n`` and the last.

    Examples
    --------
    >>> coarse_rows(121)[[0, 1, -1]].tolist(), len(coarse_rows(121)), coarse_rows(10).tolist()
    ([0, 4, 120], 31, [0, 4, 8, 9])
    """
    idx = np.arange(0, int(n), int(step))
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _masked_costs(tab: Tables, l: F64, w: Mask | Index) -> Coarse:
    """The coarse scan of the samples ``w`` (bool, or indices) as ``fit_lm``'s ``coarse``: the cost at
    every tabulated T from three matrix-vector products with the (row-centred) table."""
    M, M2 = tab["Mc"], tab["Mc2"]
    lc = l - tab["l_ref"]
    wf = np.zeros(len(l))
    wf[w] = 1.0
    lw = lc * wf
    nw = max(float(wf.sum()), 1.0)
    s_l = float(lw.sum())
    Mw = _matvec(M, wf)
    # sum_w (l - m)^2 - (sum_w (l - m))^2 / n_w for every row m of the table (a constant per row cancels)
    cost = float(lw @ lc) - 2.0 * _matvec(M, lw) + _matvec(M2, wf) - (s_l - Mw) ** 2 / nw
    return tab["rows"], np.maximum(cost, 0.0)


def _matvec(M: F64, v: F64) -> F64:
    """``M @ v`` without BLAS: a (31, n) table times a vector is microseconds of work, but OpenBLAS runs a
    product of that size on its threads, and on a busy machine waiting for them cost 10 ms a call
    (measured, 2 cores: ``_masked_costs`` took 2.4 of 8.2 s of three SKIPP'D estimates)."""
    return cast("F64", np.einsum("ij,j->i", M, v))


@dataclass
class RansacResult:
    """Clear-sky / cloud split.

    Attributes
    ----------
    inliers : ndarray of bool
    turbidity : float
        Best hypothesis (grid value) before the final fit.
    iterations : int
        Hypotheses drawn (adaptive).
    required_iterations : int
        The adaptive bound N = log(1-p)/log(1-w^s) at the end.
    tolerance, chroma_tolerance : float
        Final inlier thresholds.
    residual, chroma_residual : ndarray
        Residuals of all samples at the final estimate.
    candidates : list of (int, float, int)
        Every consensus the search refined (:data:`CONSENSUS_CANDIDATES`), the chosen one first:
        the grid index it started from, its refined T and its samples within the first-pass thresholds.
    rival : float
        The exhaustive first pass's count of the strongest other basin over the best's (0: one basin;
        NaN: the T grid was not searched exhaustively), whatever :data:`CANDIDATE_FRACTION` keeps. A
        rival below :data:`FIRST_PASS_REFINE` is searched on the coarse first pass's rows only (it may
        then read lower than a pass over every T would; from 0.5, where it runs the ensemble, the same).
    tables : dict
        The model tables of the search that :func:`complete_uncertainty` reuses (:data:`RESULT_TABLES`).
    """

    inliers: Mask
    turbidity: float
    iterations: int
    required_iterations: int
    tolerance: float
    chroma_tolerance: float
    residual: F64 | None = field(repr=False, default=None)
    chroma_residual: F64 | None = field(repr=False, default=None)
    fit: FitResult | None = None
    candidates: list[tuple[int, float, int]] = field(default_factory=list)
    rival: float = float("nan")
    tables: Tables | None = field(repr=False, default=None)


CONSENSUS_CANDIDATES = 4
"""The exhaustive search refines the best consensus of up to this many basins of the first-pass
inlier count over T (peaks :data:`BASIN_ROWS` apart, at least :data:`CANDIDATE_FRACTION` of the
best) and keeps the one that, refined, holds the most samples within the first-pass thresholds
(locally optimised RANSAC, Chum et al. 2003: hypotheses are compared after their local
optimisation, at one threshold). The first-pass count alone is a noisy choice between basins that
nearly tie: on the SKIPP'D photo the zenith (T 2.0) and the mid-sky (T 2.43) hold 159 and 154
samples, and moving the image circle by 2 pixels sent one ensemble member of five to the other basin
in 4 of 5 cases (sigma 0.18-0.21 instead of 0.06); refined and compared at the first-pass
thresholds (165-174 against 142-158 samples) none of 55 members of 11 perturbed runs flips
(tests/test_estimate_stability.py)."""

CANDIDATE_FRACTION = 0.7
"""A basin is refined when its first-pass count is at least this fraction of the best."""

BASIN_ROWS = 3
"""First-pass peaks closer than this many rows of the T grid (3 x 2.1 %) are one basin."""


def ransac(
    l: ArrayLike,
    chroma: F64,
    theta: F64,
    gamma: F64,
    sun_zenith: float,
    lo: float,
    hi: float,
    *,
    xyz_to_rgb: F64 | None = None,
    use_chroma: bool = True,
    confidence: float = 0.999,
    max_iterations: int = 1000,
    batch: int = 64,
    refinements: int = 3,
    seed: int = 0,
    blocks: Index | None = None,
    grid_size: int = 121,
    exhaustive: bool = True,
    start_rows: Iterable[int] | None = None,
    uncertainty: bool = True,
    every_row: bool = False,
) -> RansacResult:
    """Separate clear-sky samples (inliers) from clouds and obstacles.

    Each hypothesis takes 3 random samples, finds the grid T that explains
    their luminance ratios best (the reference is their geometric mean) and
    counts the samples that agree within the luminance tolerance and, when
    ``use_chroma``, whose chromaticity ratios (ln R/G, ln B/G, relative to the
    same 3 samples so the white balance cancels) also agree with the
    Preetham chromaticity. Hypotheses are drawn in batches until
    N = log(1-p)/log(1-w^3) is reached (w: best inlier ratio so far) or
    ``max_iterations``. The consensus set is then refined: LM fit, new
    thresholds from the inliers' robust spread, new inliers, repeated.

    Parameters
    ----------
    l : ndarray (n,)
        ln Y of the samples.
    chroma : ndarray (n, 2)
        ln(R/G), ln(B/G) of the samples (NaN allowed where unknown).
    theta, gamma : ndarray (n,)
    sun_zenith : float
    lo, hi : float
        Allowed T range.
    xyz_to_rgb : ndarray (3, 3)
        Of the photo's colourspace (required when ``use_chroma``).
    exhaustive : bool
        Search the consensus deterministically instead of by random minimal sets
        (:func:`_grid_hypotheses`): every T of the grid with the reference that puts the most
        samples within the luminance tolerance; the best of each basin is refined and the one
        that then holds the most samples kept (:data:`CONSENSUS_CANDIDATES`). The same photo then
        always gives the same consensus, and a small change of the samples changes it little.
        ``iterations`` is then the number of grid rows searched.
    start_rows : sequence of int, optional
        Grid indices to start the refinement from (the basins another sample set of the same sky
        found) instead of searching every T; the first pass is then evaluated at those T only.
    every_row : bool
        The exhaustive search's first pass at every T of the grid (the reference), not coarse to fine
        (:func:`_coarse_to_fine_rows`: the same basins for a fraction of the rows).
    uncertainty : bool
        Give the final fit its jackknife and split-half sigma; without, only its T and Gauss-Newton
        sigma (an ensemble member whose sigma may not be reported: :func:`complete_uncertainty`).
    """
    l = np.asarray(l, dtype=np.float64)
    grid = turbidity_grid(lo, hi, grid_size)
    n = len(l)
    rows = np.asarray(list(start_rows), dtype=np.intp) if start_rows is not None and n >= 2 * _MIN_SET else None
    tab = _ransac_tables(l, chroma, theta, gamma, sun_zenith, grid, xyz_to_rgb, use_chroma, rows)
    if rows is not None:
        starts, it, required, rival = _first_pass(tab, l, theta, gamma, rows)
    elif exhaustive and n >= 2 * _MIN_SET:
        starts, it, required, rival = _grid_hypotheses(tab, l, theta, gamma, exhaustive=every_row)
    else:
        rival = float("nan")
        best, it, required = _ransac_hypotheses(tab, l, theta, gamma, confidence, max_iterations, batch, seed)
        starts = [best] if best is not None else []
    if not starts:
        starts = [(len(grid) // 2, np.ones(n, dtype=bool))]
    refined = _refine_all(tab, l, theta, gamma, sun_zenith, lo, hi, xyz_to_rgb, starts, refinements)
    order = sorted(range(len(refined)), key=lambda k: (-refined[k][6], k))  # ties: the first pass's best
    inliers, tolL, tolC, resid, cres, _, _ = refined[order[0]]
    fit = _final_fit(tab, l, theta, gamma, lo, hi, grid, inliers, blocks if uncertainty else None, uncertainty)
    cands = [(int(starts[k][0]), float(refined[k][5]), int(refined[k][6])) for k in order]
    kept = {k: tab[k] for k in RESULT_TABLES}  # the chroma tables end with the search
    return RansacResult(
        inliers,
        float(grid[starts[order[0]][0]]),
        it,
        int(min(required, 10**9)),
        tolL,
        tolC,
        resid,
        cres,
        fit,
        cands,
        rival,
        kept,
    )


RESULT_TABLES = ("grid", "rows", "Mc", "l_ref", "chroma_ok")
"""The tables of the search a :class:`RansacResult` keeps: the luminance table :func:`complete_uncertainty` fits
with (:func:`_masked_costs`; its square made again there, the same values). The chromaticity tables and the
square end with the search: an ensemble member's result crosses a pipe from its process (:mod:`.members`), and
the child's two members sent 3.6 MB with them, 1.5 MB without (SKIPP'D, 2000 samples a member)."""


def complete_uncertainty(
    R: RansacResult, l: ArrayLike, theta: F64, gamma: F64, lo: float, hi: float, blocks: Index | None = None
) -> RansacResult:
    """``R`` of :func:`ransac` with ``uncertainty=False``, its final fit given the jackknife and split-half
    sigma (the same fit as ``uncertainty=True`` gives)."""
    if R.fit is None or R.tables is None:
        return R
    tab = {**R.tables, "Mc2": R.tables["Mc"] * R.tables["Mc"]}  # as _ransac_tables made it (RESULT_TABLES)
    fit = _final_fit(tab, np.asarray(l, dtype=np.float64), theta, gamma, lo, hi, tab["grid"], R.inliers, blocks)
    return replace(R, fit=fit)


def _final_fit(
    tab: Tables,
    l: F64,
    theta: F64,
    gamma: F64,
    lo: float,
    hi: float,
    grid: F64,
    inliers: Mask,
    blocks: Index | None,
    uncertainty: bool = True,
) -> FitResult | None:
    """LM on the inliers with its uncertainty (Gauss-Newton, jackknife, split halves; only the first
    without ``uncertainty``); None for < 5."""
    if inliers.sum() < 5:
        return None
    idx = np.flatnonzero(inliers)
    li, ti, gi = l[idx], theta[idx], gamma[idx]
    fit = fit_lm(
        li, ti, gi, lo, hi, grid=grid, coarse=_masked_costs(tab, l, idx), blocks=None if blocks is None else blocks[idx]
    )
    if not uncertainty:
        return fit
    return _with_split_sigma(fit, li, ti, gi, lo, hi, grid, costs=lambda m: _masked_costs(tab, l, idx[m]))


def _refine_all(
    tab: Tables,
    l: F64,
    theta: F64,
    gamma: F64,
    sun_zenith: float,
    lo: float,
    hi: float,
    xyz_to_rgb: F64 | None,
    starts: list[Start],
    refinements: int,
) -> list[tuple[Mask, float, float, F64, F64, float, int]]:
    """:func:`_ransac_refine` of every start, with its support (:func:`_support`) appended; a start whose
    first refinement gives an inlier set already refined is not refined again."""
    out = []
    seen: dict[bytes, Refined] = {}
    for _, inl in starts:
        r = _ransac_refine(tab, l, theta, gamma, sun_zenith, lo, hi, xyz_to_rgb, inl.copy(), refinements, seen)
        out.append(r + (_support(tab, r[3], r[4]),))
    return out


def _support(tab: Tables, resid: F64, cres: F64) -> int:
    """Samples of a refined consensus within the first-pass thresholds of its own model and offsets:
    one yardstick for consensus sets whose refined thresholds differ."""
    ok = np.abs(resid) < LUMINANCE_TOLERANCE[1]
    if tab["chroma_ok"]:
        ok &= (np.abs(cres) < CHROMA_TOLERANCE[1]).all(axis=1) | ~tab["cvalid"]
    return int(ok.sum())


def _ransac_tables(
    l: F64,
    chroma: F64,
    theta: F64,
    gamma: F64,
    sun_zenith: float,
    grid: F64,
    xyz_to_rgb: F64 | None,
    use_chroma: bool,
    start_rows: Index | None = None,
) -> Tables:
    """Model tables of every sample on the coarse T grid (:func:`coarse_rows`): luminance (rows centred,
    and squared, for :func:`_masked_costs`) and chromaticity. With ``start_rows`` (the only grid rows the first
    pass will test, ``ransac(start_rows=...)``) the chromaticity is tabulated at their nearest coarse rows alone
    (the same values: 0.35 against 1.3 ms for 31 rows of 1900 samples); ``nearest`` is then -1 elsewhere."""
    rows = coarse_rows(len(grid))
    Mt = log_luminance_model(grid[rows][:, None], theta[None, :], gamma[None, :])  # (Gc, n)
    Mc = Mt - Mt.mean(axis=1, keepdims=True)
    tab: Tables = {
        "grid": grid,
        "rows": rows,
        "Mc": Mc,
        "Mc2": Mc * Mc,
        "l_ref": float(np.mean(l)),
        "chroma_ok": bool(use_chroma and xyz_to_rgb is not None),
    }
    if tab["chroma_ok"]:
        tab["cvalid"] = np.isfinite(chroma).all(axis=1)
        rgb_of = cast("F64", xyz_to_rgb)  # chroma_ok: given
        # nearest chroma-grid row for every luminance-grid row
        nearest = np.abs(np.log(grid)[:, None] - np.log(grid[rows])[None, :]).argmin(axis=1)
        crows = np.arange(len(rows)) if start_rows is None else np.unique(nearest[start_rows])
        if start_rows is not None:  # only the start rows' own: an index into crows, -1 (none) for the others
            nearest = np.where(np.isin(nearest, crows), np.searchsorted(crows, nearest), -1)
        tab["C0"], tab["C1"] = _chroma_model32(grid[rows[crows]], theta, gamma, sun_zenith, rgb_of)  # (Gc, n) each
        tab["nearest"] = nearest
        tab["cobs"] = np.where(np.isfinite(chroma), chroma, 0.0)
        for c in (0, 1):
            tab[f"cobs{c}"] = tab["cobs"][:, c].astype(np.float32)
    return tab


def _score_batch(tab: Tables, Mt: F64, l: F64, idx: Index, tolL: float, tolC: float) -> tuple[Index, Mask, F64]:
    """Inliers and truncated (MSAC) cost of a batch of minimal sets ``idx`` (B, s); ``Mt`` the model on the grid."""
    B = idx.shape[0]
    D = l[idx][None, :, :] - Mt[:, idx]  # (G, B, s)
    Dc = D - D.mean(axis=2, keepdims=True)
    g = np.argmin(np.sum(Dc * Dc, axis=2), axis=0)  # (B,)
    off = D[g, np.arange(B)].mean(axis=1)  # (B,)
    d = l[None, :] - Mt[g] - off[:, None]  # (B, n)
    inl = np.abs(d) < tolL
    score = np.sum(np.minimum(d * d, tolL * tolL), axis=1)
    if tab["chroma_ok"]:
        cobs = tab["cobs"]
        near = tab["nearest"][g]
        Cg = np.stack([tab["C0"][near], tab["C1"][near]], axis=-1).astype(np.float64)  # (B, n, 2)
        cm = np.take_along_axis(Cg, idx[:, :, None], axis=1)
        coff = np.nan_to_num((cobs[idx] - cm).mean(axis=1), nan=0.0)  # (B, 2)
        dc = cobs[None] - Cg - coff[:, None, :]
        cbad = ~(np.abs(dc) < tolC).all(axis=2) & tab["cvalid"][None, :]
        dc = np.nan_to_num(dc, nan=10.0 * tolC)
        inl &= ~cbad
        score = score + np.sum(np.minimum(np.sum(dc * dc, axis=2), tolC * tolC), axis=1) * (tolL / tolC) ** 2
    return g, inl, score


def _window_offsets(u: F32) -> F32:
    """For each row of ``u`` (G, n): the mean of the members of its densest window of width twice the
    first-pass luminance tolerance (the first of the densest windows starting at a member)."""
    G, n = u.shape
    us = _sorted_rows(u)
    ends = us + u.dtype.type(2 * LUMINANCE_TOLERANCE[1])
    end = np.empty((G, n), dtype=np.intp)
    for r in range(G):  # the end of every member's window, row by row (a sorted row: fast)
        end[r] = us[r].searchsorted(ends[r], side="right")
    end -= np.arange(n)  # the window counts
    j = np.argmax(end, axis=1)
    rows = np.arange(G)
    c = end[rows, j]
    # the window's mean: its members are contiguous in the sorted row
    edges = np.stack([rows * n + j, rows * n + j + c], axis=1).ravel()
    flat = np.append(us.ravel(), us.dtype.type(0)).astype(np.float64)
    return cast("F32", (np.add.reduceat(flat, np.minimum(edges, G * n))[0::2] / np.maximum(c, 1)).astype(u.dtype))


def _simd_sort() -> bool:
    """Whether numpy sorts float32 with SIMD here: numpy 2 on a CPU with AVX2, AVX-512 or NEON
    (x86-simd-sort, Highway VQSort)."""
    if int(np.__version__.split(".")[0]) < 2:
        return False
    import importlib

    try:
        features = importlib.import_module("numpy._core._multiarray_umath").__cpu_features__
    except (ImportError, AttributeError):  # pragma: no cover - numpy 2 has it
        return False
    return any(bool(features.get(k, False)) for k in ("AVX2", "AVX512_SKX", "ASIMD"))


SIMD_SORT = _simd_sort()
""":func:`_sorted_rows` is ``np.sort``: numpy 2's SIMD sort of 61 x 2000 float32 rows takes 0.5 ms against the
row-by-row merge's 3.1 ms (numpy 2.3, AVX2; measured), where numpy 1.26's quicksort takes 6.1 ms."""


def _sorted_rows(u: F32) -> F32:
    """``np.sort(u, axis=1)``: numpy's where it sorts with SIMD (:data:`SIMD_SORT`), else :func:`_merged_rows`."""
    return np.sort(u, axis=1) if SIMD_SORT else _merged_rows(u)


def _merged_rows(u: F32) -> F32:
    """``np.sort(u, axis=1)`` for rows that change little from one to the next (ln Y less the model at
    neighbouring T): each row is sorted starting from the previous row's order, and a stable sort (timsort)
    of nearly sorted values merges a few runs. The same values, 2x faster than numpy 1.26's sort on 61 x 2000
    (measured: 3.1 against 6.1 ms)."""
    G = u.shape[0]
    us = np.empty_like(u)
    if G == 0:
        return us
    p = np.argsort(u[0], kind="stable")
    u[0].take(p, out=us[0])
    for r in range(1, G):
        v = u[r].take(p)
        q = v.argsort(kind="stable")
        p = p.take(q)
        v.take(q, out=us[r])
    return us


def _row_medians(v: F32, mask: Mask) -> F64:
    """Median of ``v`` (G, n) over ``mask`` in each row; 0 for a row without any (or a NaN median).

    The first half of each row's unmasked entries become -inf and the rest +inf, so that the masked
    samples' two middle order statistics lie at the same one or two places of every row whatever its
    count: one partial sort (``np.partition``) of all rows finds them, the values a full sort of the
    masked values gives (NaN sorts last; a median that reaches it, or the +inf, is 0)."""
    G, n = v.shape
    k = mask.sum(axis=1)
    a = (n - k) // 2  # the -inf entries of each row
    free = ~mask
    w = np.where(mask, v, v.dtype.type(np.inf))
    w[free & (np.cumsum(free, axis=1, dtype=np.int32) <= a[:, None])] = -np.inf
    lo = np.clip(a + (k - 1) // 2, 0, n - 1)  # the masked ((k-1)//2)-th and (k//2)-th
    hi = np.clip(a + k // 2, 0, n - 1)
    w.partition(np.unique(np.concatenate([lo, hi])), axis=1)
    rows = np.arange(G)
    with np.errstate(invalid="ignore"):
        med = 0.5 * (w[rows, lo].astype(np.float64) + w[rows, hi])
    return np.where((k > 0) & np.isfinite(med), med, 0.0)


def _grid_hypotheses(
    tab: Tables, l: F64, theta: F64, gamma: F64, *, exhaustive: bool = False
) -> tuple[list[Start], int, int, float]:
    """The first pass (:func:`_first_pass_rows`) over the T grid, coarse to fine (:func:`_coarse_to_fine_rows`;
    every row with ``exhaustive``, its reference); the best of each basin of its count
    (:func:`_basin_peaks`) start the refinement.

    Returns ([(grid index, inliers)] best first, grid rows searched, grid rows searched, the rival basin's
    count over the best's (:func:`_rival`))."""
    G = len(tab["grid"])
    if exhaustive:
        inl, score = _first_pass_rows(tab, l, theta, gamma, np.arange(G))
        key = _first_pass_key(inl, score)
        searched = G
    else:
        key, inl, searched = _coarse_to_fine_rows(tab, l, theta, gamma)
    return [(int(g), inl[g].copy()) for g in _basin_peaks(key)], searched, searched, _rival(key)


FIRST_PASS_STEP = 2
"""The first pass evaluates every 2nd T of the grid, then every other T next to one whose count
reaches :data:`FIRST_PASS_REFINE` of the best (:func:`_coarse_to_fine_rows`)."""

FIRST_PASS_REFINE = 0.4
"""A T of the grid the coarse first pass skipped is evaluated when a neighbour's count is at least this
fraction of the best: every basin that can be refined (:data:`CANDIDATE_FRACTION`) or can run the
ensemble (``ensemble.ENSEMBLE_RIVAL``, 0.5) is then searched row by row, as the exhaustive pass does,
unless the count jumps by more than a tenth of the best between neighbouring T (2 % apart; measured
on the real captures and the bench skies: the same basins, the same consensus)."""


def _first_pass_key(inl: Mask, score: F64, done: Mask | None = None) -> F64:
    """Most inliers win, the truncated cost (scaled below 0.5 by the largest of the rows evaluated) breaks
    ties; -inf at the rows not ``done`` (default: every row)."""
    done = np.ones(len(score), dtype=bool) if done is None else done
    top = float(score[done].max()) if done.any() else 0.0
    key = np.full(len(score), -np.inf)
    key[done] = inl[done].sum(axis=1) - 0.5 * score[done] / (top + 1e-300)
    return key


def _coarse_to_fine_rows(tab: Tables, l: F64, theta: F64, gamma: F64) -> tuple[F64, Mask, int]:
    """The first pass at every :data:`FIRST_PASS_STEP`-th T of the grid and the last, then (repeated until
    none is left) at every skipped T next to an evaluated one whose key is at least
    :data:`FIRST_PASS_REFINE` of the best: (key per row, -inf where skipped; inliers (G, n); rows evaluated).

    A skipped row lies between two evaluated ones below that fraction of the best; unless the count jumps
    by more than a tenth of the best from both neighbours, no basin peak that is refined
    (:data:`CANDIDATE_FRACTION`) or runs the ensemble (0.5) lies there, nor does any row that would beat one
    within :data:`BASIN_ROWS`: the same peaks as the pass over every row
    (``_grid_hypotheses(exhaustive=True)``)."""
    G = len(tab["grid"])
    inl = np.zeros((G, len(l)), dtype=bool)
    score = np.zeros(G)
    done = np.zeros(G, dtype=bool)
    todo = coarse_rows(G, FIRST_PASS_STEP)
    while todo.size:
        inl[todo], score[todo] = _first_pass_rows(tab, l, theta, gamma, todo)
        done[todo] = True
        key = _first_pass_key(inl, score, done)
        high = key >= FIRST_PASS_REFINE * max(float(key.max()), 0.0)
        near = np.zeros(G, dtype=bool)
        for d in range(1, FIRST_PASS_STEP):
            near[d:] |= high[:-d]
            near[:-d] |= high[d:]
        todo = np.flatnonzero(near & ~done)
    return key, inl, int(done.sum())


def _first_pass(tab: Tables, l: F64, theta: F64, gamma: F64, rows: Index) -> tuple[list[Start], int, int, float]:
    """:func:`_first_pass_rows` at ``rows`` (the grid indices to start from, ``ransac(start_rows=...)``).

    Returns ([(grid index, inliers)] of every row; rows searched; rows searched; NaN: no rival searched)."""
    inl, _ = _first_pass_rows(tab, l, theta, gamma, rows)
    G = len(rows)
    return [(int(g), inl[k].copy()) for k, g in enumerate(rows)], G, G, float("nan")


def _first_pass_rows(tab: Tables, l: F64, theta: F64, gamma: F64, rows: Index) -> tuple[Mask, F64]:
    """For each grid T of ``rows`` the densest luminance window (width twice the tolerance) of ln Y -
    model, then the chromaticity test of its samples with their median chromaticity offset: (inliers
    (G, n), truncated cost (G,)). In float32 (counts are decided here, not the fit)."""
    f32 = np.float32
    u = _log_model32(tab["grid"][rows], theta, gamma)
    np.subtract(l.astype(f32)[None, :], u, out=u)  # (G, n): ln Y - model
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    d = u - _window_offsets(u)[:, None]
    np.abs(d, out=d)
    inl = d < tolL
    np.minimum(d, f32(tolL), out=d)
    d *= d
    score = d.sum(axis=1, dtype=np.float64)
    if tab["chroma_ok"]:
        cv = tab["cvalid"]
        near = tab["nearest"][rows]
        assert (near >= 0).all()  # the rows ransac(start_rows=...) tabulated, or every row
        d0 = tab["cobs0"][None, :] - tab["C0"][near]  # (G, n): NaN where the model has no colour
        d1 = tab["cobs1"][None, :] - tab["C1"][near]
        valid = inl & cv[None, :]
        for dd in (d0, d1):
            np.subtract(dd, _row_medians(dd, valid).astype(f32)[:, None], out=dd)
            np.abs(dd, out=dd)
        bad = ~((d0 < tolC) & (d1 < tolC)) & cv[None, :]
        inl &= ~bad
        np.fmin(d0, f32(10 * tolC), out=d0)  # NaN -> 10 tol, then truncated
        np.fmin(d1, f32(10 * tolC), out=d1)
        d0 *= d0
        d1 *= d1
        d0 += d1
        np.minimum(d0, f32(tolC * tolC), out=d0)
        score = score + d0.sum(axis=1, dtype=np.float64) * (tolL / tolC) ** 2
    return inl, score


def _perez32(coeffs: F64, sec: F32, g32: F32, cg2: F32) -> F32:
    """The Perez function for coefficient vectors (5, G) at precomputed geometry (1, n), float32 (G, n)."""
    f32 = np.float32
    A, B, C, D, E = (np.asarray(v, dtype=f32)[:, None] for v in coeffs)
    p: F32 = B * sec
    np.exp(p, out=p)
    p *= A
    p += f32(1.0)
    q = D * g32
    np.exp(q, out=q)
    q *= C
    q += E * cg2
    q += f32(1.0)
    p *= q
    return p


def _geometry32(theta: ArrayLike, gamma: ArrayLike) -> tuple[F32, F32, F32]:
    """(sec theta, gamma, cos^2 gamma) as float32 rows (1, n), theta clamped as the model clamps it."""
    th = np.minimum(np.asarray(theta, dtype=np.float64), HORIZON_CLAMP)
    ga = np.asarray(gamma, dtype=np.float64)
    f32 = np.float32
    return (1.0 / np.cos(th)).astype(f32)[None, :], ga.astype(f32)[None, :], (np.cos(ga) ** 2).astype(f32)[None, :]


def _chroma_model32(
    T: ArrayLike, theta: ArrayLike, gamma: ArrayLike, sun_zenith: float, xyz_to_rgb: ArrayLike
) -> tuple[F32, F32]:
    """:func:`chroma_model` for a vector of T (G,) at samples (n,): (ln R/G, ln B/G), each float32 (G, n),
    NaN out of gamut (the first pass's chromaticity table)."""
    T = np.asarray(T, dtype=np.float64)
    sky = _SKY.get()
    if sky is not None:
        c = sky.chroma(T[:, None], np.asarray(theta)[None, :], np.asarray(gamma)[None, :], xyz_to_rgb)
        return c[..., 0].astype(np.float32), c[..., 1].astype(np.float32)
    coeffs = perez_coefficients(T)
    cx, cy = coeffs["x"], coeffs["y"]
    xz, yz = zenith_chromaticity(T, sun_zenith)
    sec, g32, cg2 = _geometry32(theta, gamma)
    norm = [perez_function(np.zeros_like(T), sun_zenith, c) for c in (cx, cy)]  # F(0, theta_s), per T
    x = _perez32(cx, sec, g32, cg2)
    x *= (xz / norm[0]).astype(np.float32)[:, None]
    y = _perez32(cy, sec, g32, cg2)
    y *= (yz / norm[1]).astype(np.float32)[:, None]
    X = x / y
    Z = (1.0 - x - y) / y
    M = np.asarray(xyz_to_rgb, dtype=np.float32)
    r = M[0, 0] * X + M[0, 1] + M[0, 2] * Z
    g = M[1, 0] * X + M[1, 1] + M[1, 2] * Z
    b = M[2, 0] * X + M[2, 1] + M[2, 2] * Z
    bad = (r <= 0) | (g <= 0) | (b <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r /= g
        b /= g
        np.log(r, out=r)
        np.log(b, out=b)
    r[bad] = np.nan
    b[bad] = np.nan
    return r, b


def _log_model32(T: ArrayLike, theta: ArrayLike, gamma: ArrayLike) -> F32:
    """:func:`log_luminance_model` for a vector of T (G,) at samples (n,), as float32 (G, n): the
    first pass's table, in place where it can."""
    f32 = np.float32
    if _SKY.get() is not None:
        T = np.asarray(T, dtype=np.float64)
        return log_luminance_model(T[:, None], np.asarray(theta)[None, :], np.asarray(gamma)[None, :]).astype(f32)
    p = _perez32(perez_coefficients(np.asarray(T, dtype=np.float64))["Y"], *_geometry32(theta, gamma))
    np.maximum(p, f32(1e-12), out=p)
    return cast("F32", np.log(p, out=p))


def _basin_peaks(key: F64, fraction: float = CANDIDATE_FRACTION, limit: int = CONSENSUS_CANDIDATES) -> list[int]:
    """Rows of the best of each basin of ``key`` (best first): each the largest within
    :data:`BASIN_ROWS` of it, at least ``fraction`` of the best, at most ``limit``."""
    order = np.argsort(-key, kind="stable")
    top = float(key[order[0]])
    peaks: list[int] = []
    for g in (int(v) for v in order):
        if len(peaks) >= limit or key[g] < fraction * top:
            break
        near = key[max(g - BASIN_ROWS, 0) : g + BASIN_ROWS + 1]
        if all(abs(g - p) > BASIN_ROWS for p in peaks) and key[g] >= near.max():
            peaks.append(g)
    return peaks or [int(order[0])]


def _rival(key: F64) -> float:
    """The first-pass count of the strongest basin after the best, over the best's (0 for one basin;
    1 when the best holds nothing): how near the consensus came to another answer.

    Examples
    --------
    >>> _rival(np.array([1.0, 5, 9, 5, 1, 1, 1, 1, 6, 2])), _rival(np.array([1.0, 4, 9, 4, 1]))
    (0.6666666666666666, 0.0)
    """
    top = float(np.max(key))
    if not top > 0:
        return 1.0
    peaks = _basin_peaks(np.asarray(key, dtype=np.float64), fraction=-np.inf, limit=2)
    return float(key[peaks[1]]) / top if len(peaks) > 1 else 0.0


def _ransac_hypotheses(
    tab: Tables, l: F64, theta: F64, gamma: F64, confidence: float, max_iterations: int, batch: int, seed: int
) -> tuple[Start | None, int, int]:
    """Draw minimal sets in batches until the adaptive count or the cap: (best (g, inliers), iterations, required)."""
    rng = np.random.default_rng(seed)
    n = len(l)
    Mt = log_luminance_model(tab["grid"][:, None], theta[None, :], gamma[None, :])
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    best_score, best, it, need = -1.0, None, 0, max_iterations
    logp = np.log(1.0 - confidence)
    while it < min(need, max_iterations):
        B = min(batch, max_iterations - it)  # a small cap is a small first batch
        idx = _minimal_sets(rng, B, n)
        g, inl, score = _score_batch(tab, Mt, l, idx, tolL, tolC)
        # most inliers wins; the truncated (MSAC) cost, scaled below 1, breaks ties
        counts = inl.sum(axis=1)
        j = int(np.argmax(counts - 0.5 * score / (score.max() + 1e-300)))
        if counts[j] > best_score:
            best_score = float(counts[j])
            best = (int(g[j]), inl[j].copy())
            w = best_score / n
            if w >= 1.0:
                need = it + B
            elif w > 0:
                need = int(np.ceil(logp / np.log(1.0 - w**_MIN_SET)))
        it += B
    return best, it, need


def _minimal_sets(rng: np.random.Generator, B: int, n: int) -> Index:
    """``B`` random sets of :data:`_MIN_SET` distinct sample indices (B, s)."""
    if n <= _MIN_SET:
        return np.tile(np.arange(n), (B, 1))
    if n < 4 * _MIN_SET * _MIN_SET:
        return np.argsort(rng.random((B, n)), axis=1)[:, :_MIN_SET]
    # draw with replacement, redraw the (rare) sets with a repeated index
    idx = rng.integers(0, n, (B, _MIN_SET))
    while True:
        s = np.sort(idx, axis=1)
        dup = (s[:, 1:] == s[:, :-1]).any(axis=1)
        if not dup.any():
            return idx
        idx[dup] = rng.integers(0, n, (int(dup.sum()), _MIN_SET))


def _ransac_refine(
    tab: Tables,
    l: F64,
    theta: F64,
    gamma: F64,
    sun_zenith: float,
    lo: float,
    hi: float,
    xyz_to_rgb: F64 | None,
    inliers: Mask,
    refinements: int,
    seen: dict[bytes, Refined] | None = None,
) -> Refined:
    """LM fit, thresholds from the inliers' robust spread, new inliers; repeated until stable.

    ``seen`` maps the first refined inlier set of earlier starts (as bytes) to their results: a start
    that reaches one of them ends there. Returns (inliers, tolL, tolC, residuals, chroma residuals,
    T of the last refit)."""
    grid, chroma_ok = tab["grid"], tab["chroma_ok"]
    n = len(l)
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    resid, cres = np.zeros(n), np.zeros((n, 2))
    T = float("nan")
    first = None
    pts = _Points.of(theta, gamma)
    for it in range(refinements):
        if inliers.sum() < 5:
            break
        T = fit_lm(
            l[inliers],
            theta[inliers],
            gamma[inliers],
            lo,
            hi,
            grid=grid,
            coarse=_masked_costs(tab, l, inliers),
            quick=True,
        ).turbidity
        u = l - pts.log_luminance(T)
        resid = u - u[inliers].mean()
        sL = 1.4826 * np.median(np.abs(resid[inliers] - np.median(resid[inliers])))
        tolL = float(np.clip(3.5 * sL, LUMINANCE_TOLERANCE[0], LUMINANCE_TOLERANCE[2]))
        new = np.abs(resid) < tolL
        if chroma_ok:
            cvalid = tab["cvalid"]
            cu = tab["cobs"] - pts.chroma(T, sun_zenith, cast("F64", xyz_to_rgb))  # chroma_ok: given
            sel = inliers & cvalid & np.isfinite(cu).all(axis=1)
            if sel.sum() >= 5:
                cres = cu - np.median(cu[sel], axis=0)
                sC = 1.4826 * np.median(np.abs(cres[sel]), axis=0).max()
                tolC = float(np.clip(3.5 * sC, CHROMA_TOLERANCE[0], CHROMA_TOLERANCE[2]))
                new &= ~(~(np.abs(cres) < tolC).all(axis=1) & cvalid)
            else:
                new &= ~cvalid
        if seen is not None and it == 0:
            first = new.tobytes()
            if first in seen:
                return seen[first]
        if np.array_equal(new, inliers):
            break
        inliers = new
    out = (inliers, tolL, tolC, resid, cres, T)
    if seen is not None and first is not None:
        seen[first] = out
    return out
