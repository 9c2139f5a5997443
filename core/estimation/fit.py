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

from dataclasses import dataclass, field

import numpy as np

from ..sky.preetham import (
    perez_coefficients,
    perez_function,
    zenith_chromaticity,
)
from .optimize import levenberg_marquardt, minimize_scalar_bounded

__all__ = [
    "log_luminance_model",
    "chroma_model",
    "projected_residual",
    "turbidity_grid",
    "coarse_scan",
    "FitResult",
    "fit_lm",
    "RansacResult",
    "ransac",
    "LUMINANCE_TOLERANCE",
    "CHROMA_TOLERANCE",
]

LUMINANCE_TOLERANCE = (0.015, 0.08, 0.12)
"""(floor, first pass, ceiling) of the inlier threshold on |ln-ratio residual|.
The first RANSAC pass uses the middle value; refinements set 3.5 robust
sigmas of the inlier residuals, clipped to [floor, ceiling]."""

CHROMA_TOLERANCE = (0.012, 0.06, 0.10)
"""The same for the log-chromaticity residuals ln(R/G), ln(B/G)."""

_MIN_SET = 3  # minimal RANSAC set: T plus the per-image reference (2 unknowns), one spare against ambiguity


def log_luminance_model(T, theta, gamma) -> np.ndarray:
    """ln F_Y(theta, gamma; T): the model's log luminance up to a constant.

    The caller restricts T to the model's valid range; F is floored at 1e-12
    anyway so the value stays finite.

    Examples
    --------
    >>> v = log_luminance_model(np.array([[2.0], [3.0]]), np.array([0.1, 0.5]), np.array([0.8, 1.2]))
    >>> v.shape
    (2, 2)
    """
    c = perez_coefficients(np.asarray(T, dtype=np.float64))["Y"]
    return np.log(np.maximum(perez_function(theta, gamma, c), 1e-12))


def chroma_model(T, theta, gamma, sun_zenith: float, xyz_to_rgb: np.ndarray) -> np.ndarray:
    """ln(R/G), ln(B/G) of the Preetham sky (shape (..., 2)).

    Depends on the chromaticity only, so neither exposure nor Y_z matter;
    an unknown white balance adds a constant per channel ratio (eliminated by
    the caller). Where the model's RGB has a non-positive channel (its
    chromaticity leaves the gamut at very high T) the result is NaN.
    """
    T = np.asarray(T, dtype=np.float64)
    cx = perez_coefficients(T)["x"]
    cy = perez_coefficients(T)["y"]
    xz, yz = zenith_chromaticity(T, sun_zenith)
    zero = np.zeros_like(T)
    x = xz * perez_function(theta, gamma, cx) / perez_function(zero, sun_zenith, cx)
    y = yz * perez_function(theta, gamma, cy) / perez_function(zero, sun_zenith, cy)
    X = x / y
    Z = (1.0 - x - y) / y
    M = xyz_to_rgb
    r = M[0, 0] * X + M[0, 1] + M[0, 2] * Z
    g = M[1, 0] * X + M[1, 1] + M[1, 2] * Z
    b = M[2, 0] * X + M[2, 1] + M[2, 2] * Z
    # out of gamut (a channel <= 0): the model's colour is not physical there,
    # so it predicts nothing (NaN) and such samples cannot pass the colour test
    bad = (r <= 0) | (g <= 0) | (b <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.stack([np.log(r / g), np.log(b / g)], axis=-1)
    out[bad] = np.nan
    return out


def projected_residual(T, l, theta, gamma) -> np.ndarray:
    """Residuals r_i(T) of Eq. 1 in log form, reference = geometric mean.

    Examples
    --------
    >>> th, ga = np.array([0.2, 0.6, 1.0]), np.array([0.9, 0.5, 1.4])
    >>> l = log_luminance_model(3.0, th, ga) + 1.7  # exposure is arbitrary
    >>> bool(np.abs(projected_residual(3.0, l, th, ga)).max() < 1e-12)
    True
    """
    u = l - log_luminance_model(T, theta, gamma)
    return u - u.mean(axis=-1, keepdims=True)


def turbidity_grid(lo: float, hi: float, n: int = 121) -> np.ndarray:
    """Geometric grid on [lo, hi] (the ratio curves change fastest at low T).

    Examples
    --------
    >>> g = turbidity_grid(1.65, 20.0, 5)
    >>> round(float(g[0]), 2), round(float(g[-1]), 2)
    (1.65, 20.0)
    """
    return np.geomspace(lo, hi, int(n))


def coarse_scan(grid, l, theta, gamma):
    """Sum of squared projected residuals for every T of ``grid``.

    Returns
    -------
    cost : ndarray (len(grid),)
    """
    r = projected_residual(grid[:, None], l[None, :], theta[None, :], gamma[None, :])
    return np.sum(r * r, axis=1)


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


def _jackknife_sigma(T, l, theta, gamma, blocks, h=1e-4) -> float:
    """Delete-one-block jackknife standard error, one Gauss-Newton step per block."""
    u = l - log_luminance_model(T, theta, gamma)
    du = -(log_luminance_model(T + h, theta, gamma) - log_luminance_model(T - h, theta, gamma)) / (2 * h)
    ids = np.unique(blocks)
    if len(ids) < 4:
        return float("nan")
    ests = []
    for b in ids:
        keep = blocks != b
        if keep.sum() < 5:
            continue
        uk = u[keep] - u[keep].mean()
        jk = du[keep] - du[keep].mean()
        den = float(jk @ jk)
        if den <= 0:
            continue
        ests.append(T - float(jk @ uk) / den)
    ests = np.asarray(ests)
    k = len(ests)
    if k < 4:
        return float("nan")
    return float(np.sqrt((k - 1) / k * np.sum((ests - ests.mean()) ** 2)))


def _parabolic_vertex(grid, cost, i0: int) -> float:
    """T at the vertex of the parabola (in ln T) through the coarse minimum and its neighbours."""
    T = float(grid[i0])
    if 0 < i0 < len(grid) - 1:
        x = np.log(grid[i0 - 1 : i0 + 2])
        c2, c1, _ = np.polyfit(x - x[1], cost[i0 - 1 : i0 + 2], 2)
        if c2 > 0:
            T = float(np.exp(x[1] + np.clip(-c1 / (2 * c2), x[0] - x[1], x[2] - x[1])))
    return T


def _refine(fun, grid, i0: int, lo: float, hi: float) -> tuple[float, int]:
    """LM from the coarse minimum grid[i0]; Brent on its grid cell if LM leaves [lo, hi] or jumps basins.

    Returns (T, residual evaluations of the LM).
    """
    T0 = float(grid[i0])
    res = levenberg_marquardt(fun, T0, x_scale=max(T0, 1.0), xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    T, nfev = (res.x, res.nfev) if res.status >= 0 else (T0, 0)
    if not np.isfinite(T) or T < lo or T > hi or abs(T - T0) > 0.25 * (hi - lo):
        # LM left the valid range or jumped to a far basin: keep the bounded optimum
        a = float(grid[max(i0 - 1, 0)])
        b = float(grid[min(i0 + 1, len(grid) - 1)])
        T = minimize_scalar_bounded(lambda t: float(np.sum(fun(t) ** 2)), (a, b), xatol=1e-10).x
    return float(T), nfev


def _secondary_minimum(grid, cost, T: float, sigma: float, best: float, s2: float) -> float | None:
    """A local minimum of the coarse scan away from T whose cost is within the noise of the best, or None."""
    interior = (cost[1:-1] <= cost[:-2]) & (cost[1:-1] <= cost[2:])
    for j in np.flatnonzero(interior) + 1:
        if abs(grid[j] - T) > max(3 * sigma, 0.15 * T) and cost[j] <= best + 4.0 * s2:
            return float(grid[j])
    return None


def fit_lm(l, theta, gamma, lo: float, hi: float, *, blocks=None, grid=None, table=None, quick: bool = False) -> FitResult:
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
    if table is None:
        cost = coarse_scan(grid, l, theta, gamma)
    else:
        u = l[None, :] - table
        u = u - u.mean(axis=1, keepdims=True)
        cost = np.sum(u * u, axis=1)
    i0 = int(np.argmin(cost))
    T0 = float(grid[i0])

    def fun(t):
        return projected_residual(t, l, theta, gamma)

    if quick:
        T = _parabolic_vertex(grid, cost, i0)
        r = fun(T)
        return FitResult(T, float("nan"), float("nan"), float("nan"), float(np.sqrt(np.mean(r * r))), None, None, 0, T0)

    T, nfev = _refine(fun, grid, i0, lo, hi)
    at_bound = None
    if T <= lo + 1e-6:
        T, at_bound = lo, "lower"
    elif T >= hi - 1e-6:
        T, at_bound = hi, "upper"
    r = fun(T)
    h = 1e-5 * max(T, 1.0)
    J = (projected_residual(T + h, l, theta, gamma) - projected_residual(T - h, l, theta, gamma)) / (2 * h)
    dof = max(n - 2, 1)
    s2 = float(r @ r) / dof
    jj = float(J @ J)
    sig_gn = float(np.sqrt(s2 / jj)) if jj > 0 else float("inf")
    sig_jk = _jackknife_sigma(T, l, theta, gamma, blocks) if blocks is not None else float("nan")
    sigma = float(np.nanmax([sig_gn, sig_jk]))
    second = _secondary_minimum(grid, cost, T, sigma, float(np.sum(r * r)), s2)
    return FitResult(T, sigma, sig_gn, sig_jk, float(np.sqrt(np.mean(r * r))), at_bound, second, nfev, T0)


def _with_split_sigma(fit: FitResult, l, theta, gamma, lo, hi, grid, table=None, min_half: int = 30) -> FitResult:
    """Add a model-consistency term to the uncertainty.

    The inliers are split in halves near/far from the sun and high/low in
    the sky, each half is fitted alone; half the largest disagreement is a
    systematic error (lens vignetting, tone curve, model mismatch) that the
    statistical errors miss. For a sky the model explains, it is at the
    noise level.
    """
    diffs = []
    for key in (gamma, theta):
        med = np.median(key)
        a, b = key <= med, key > med
        if a.sum() >= min_half and b.sum() >= min_half:
            ta = fit_lm(l[a], theta[a], gamma[a], lo, hi, grid=grid, table=None if table is None else table[:, a], quick=True).turbidity
            tb = fit_lm(l[b], theta[b], gamma[b], lo, hi, grid=grid, table=None if table is None else table[:, b], quick=True).turbidity
            diffs.append(abs(ta - tb))
    if not diffs:
        return fit
    fit.sigma_split = 0.5 * max(diffs)
    fit.sigma = float(max(fit.sigma, fit.sigma_split))
    return fit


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
    """

    inliers: np.ndarray
    turbidity: float
    iterations: int
    required_iterations: int
    tolerance: float
    chroma_tolerance: float
    residual: np.ndarray = field(repr=False, default=None)
    chroma_residual: np.ndarray = field(repr=False, default=None)
    fit: FitResult | None = None


def ransac(
    l,
    chroma,
    theta,
    gamma,
    sun_zenith: float,
    lo: float,
    hi: float,
    *,
    xyz_to_rgb: np.ndarray | None = None,
    use_chroma: bool = True,
    confidence: float = 0.999,
    max_iterations: int = 1000,
    batch: int = 64,
    refinements: int = 3,
    seed: int = 0,
    blocks=None,
    grid_size: int = 121,
    exhaustive: bool = True,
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
        samples within the luminance tolerance. The same photo then always gives the same
        consensus, and a small change of the samples changes it little. ``iterations`` is
        then the number of grid rows searched.
    """
    l = np.asarray(l, dtype=np.float64)
    grid = turbidity_grid(lo, hi, grid_size)
    tab = _ransac_tables(l, chroma, theta, gamma, sun_zenith, grid, xyz_to_rgb, use_chroma)
    if exhaustive and len(l) >= 2 * _MIN_SET:
        best, it, required = _grid_hypotheses(tab, l)
    else:
        best, it, required = _ransac_hypotheses(tab, l, confidence, max_iterations, batch, seed)
    n = len(l)
    inliers = best[1] if best is not None else np.ones(n, dtype=bool)
    T_h = float(grid[best[0]]) if best is not None else float(grid[len(grid) // 2])
    inliers, tolL, tolC, resid, cres = _ransac_refine(tab, l, theta, gamma, sun_zenith, lo, hi, xyz_to_rgb, inliers, refinements)
    fit = None
    if inliers.sum() >= 5:
        Mt = tab["Mt"]
        fit = fit_lm(l[inliers], theta[inliers], gamma[inliers], lo, hi, grid=grid, table=Mt[:, inliers], blocks=None if blocks is None else blocks[inliers])
        fit = _with_split_sigma(fit, l[inliers], theta[inliers], gamma[inliers], lo, hi, grid, Mt[:, inliers])
    return RansacResult(inliers, T_h, it, int(min(required, 10**9)), tolL, tolC, resid, cres, fit)


def _ransac_tables(l, chroma, theta, gamma, sun_zenith, grid, xyz_to_rgb, use_chroma) -> dict:
    """Model tables of every sample on the T grid (luminance; chromaticity on every 4th T)."""
    tab = {"grid": grid, "Mt": log_luminance_model(grid[:, None], theta[None, :], gamma[None, :]),  # (G, n)
           "chroma_ok": bool(use_chroma and xyz_to_rgb is not None)}
    if tab["chroma_ok"]:
        cgrid_idx = np.arange(0, len(grid), 4)
        if cgrid_idx[-1] != len(grid) - 1:
            cgrid_idx = np.append(cgrid_idx, len(grid) - 1)
        tab["cvalid"] = np.isfinite(chroma).all(axis=1)
        tab["Ct"] = chroma_model(grid[cgrid_idx][:, None], theta[None, :], gamma[None, :], sun_zenith, xyz_to_rgb)  # (Gc, n, 2)
        # nearest chroma-grid row for every luminance-grid row
        tab["nearest"] = np.abs(np.log(grid)[:, None] - np.log(grid[cgrid_idx])[None, :]).argmin(axis=1)
        tab["cobs"] = np.where(np.isfinite(chroma), chroma, 0.0)
    return tab


def _score_batch(tab, l, idx, tolL: float, tolC: float):
    """Inliers and truncated (MSAC) cost of a batch of minimal sets ``idx`` (B, s)."""
    Mt = tab["Mt"]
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
        Cg = tab["Ct"][tab["nearest"][g]]  # (B, n, 2)
        cm = np.take_along_axis(Cg, idx[:, :, None], axis=1)
        coff = np.nan_to_num((cobs[idx] - cm).mean(axis=1), nan=0.0)  # (B, 2)
        dc = cobs[None] - Cg - coff[:, None, :]
        cbad = ~(np.abs(dc) < tolC).all(axis=2) & tab["cvalid"][None, :]
        dc = np.nan_to_num(dc, nan=10.0 * tolC)
        inl &= ~cbad
        score = score + np.sum(np.minimum(np.sum(dc * dc, axis=2), tolC * tolC), axis=1) * (tolL / tolC) ** 2
    return g, inl, score


def _masked_median(a, mask):
    """Median over axis 1 of ``a`` (G, n, k) where ``mask`` (G, n); 0 for a row without any."""
    k = mask.sum(axis=1)  # (G,)
    lo = np.clip((k - 1) // 2, 0, a.shape[1] - 1)
    hi = np.clip(k // 2, 0, a.shape[1] - 1)
    rows = np.arange(a.shape[0])
    med = np.empty((a.shape[0], a.shape[2]))
    for c in range(a.shape[2]):  # one contiguous (G, n) sort per channel: faster than a strided one
        v = np.sort(np.where(mask, a[..., c], np.inf), axis=1)
        med[:, c] = 0.5 * (v[rows, lo] + v[rows, hi])
    return np.where((k > 0)[:, None] & np.isfinite(med), med, 0.0)


def _grid_hypotheses(tab, l):
    """The consensus over every (T, reference): for each grid T the densest luminance window
    (width twice the tolerance) of ln Y - model, then the chromaticity test of its samples with
    their median chromaticity offset; the most inliers win, the truncated cost breaks ties.

    Returns (best (grid index, inliers), grid rows searched, grid rows searched)."""
    Mt = tab["Mt"]
    G, n = Mt.shape
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    u = l[None, :] - Mt  # (G, n)
    us = np.sort(u, axis=1)
    end = np.empty((G, n), dtype=np.intp)
    for r in range(G):  # the end of every sample's window, row by row (a sorted row: fast)
        end[r] = np.searchsorted(us[r], us[r] + 2 * tolL, side="right")
    count = end - np.arange(n)[None, :]
    j = np.argmax(count, axis=1)
    rows = np.arange(G)
    # the window's centre: the mean of its members (a half-open running sum)
    csum = np.concatenate([np.zeros((G, 1)), np.cumsum(us, axis=1)], axis=1)
    off = (csum[rows, end[rows, j]] - csum[rows, j]) / np.maximum(count[rows, j], 1)
    d = u - off[:, None]
    inl = np.abs(d) < tolL
    score = np.sum(np.minimum(d * d, tolL * tolL), axis=1)
    if tab["chroma_ok"]:
        Cg = tab["Ct"][tab["nearest"]]  # (G, n, 2)
        dc = tab["cobs"][None] - Cg
        valid = tab["cvalid"][None, :] & inl
        coff = _masked_median(dc, valid)  # (G, 2)
        # per channel, on contiguous (G, n) arrays (the same values as over axis 2)
        d0 = dc[..., 0] - coff[:, 0:1]
        d1 = dc[..., 1] - coff[:, 1:2]
        cbad = ~((np.abs(d0) < tolC) & (np.abs(d1) < tolC)) & tab["cvalid"][None, :]
        inl &= ~cbad
        np.nan_to_num(d0, copy=False, nan=10.0 * tolC)
        np.nan_to_num(d1, copy=False, nan=10.0 * tolC)
        score = score + np.sum(np.minimum(d0 * d0 + d1 * d1, tolC * tolC), axis=1) * (tolL / tolC) ** 2
    counts = inl.sum(axis=1)
    g = int(np.argmax(counts - 0.5 * score / (score.max() + 1e-300)))
    return (g, inl[g].copy()), G, G


def _ransac_hypotheses(tab, l, confidence: float, max_iterations: int, batch: int, seed: int):
    """Draw minimal sets in batches until the adaptive count or the cap: (best (g, inliers), iterations, required)."""
    rng = np.random.default_rng(seed)
    n = len(l)
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    best_score, best, it, need = -1.0, None, 0, max_iterations
    logp = np.log(1.0 - confidence)
    while it < min(need, max_iterations):
        B = min(batch, max_iterations - it)  # a small cap is a small first batch
        idx = _minimal_sets(rng, B, n)
        g, inl, score = _score_batch(tab, l, idx, tolL, tolC)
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


def _minimal_sets(rng, B: int, n: int) -> np.ndarray:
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


def _ransac_refine(tab, l, theta, gamma, sun_zenith, lo, hi, xyz_to_rgb, inliers, refinements: int):
    """LM fit, thresholds from the inliers' robust spread, new inliers; repeated until stable."""
    grid, Mt, chroma_ok = tab["grid"], tab["Mt"], tab["chroma_ok"]
    n = len(l)
    tolL, tolC = LUMINANCE_TOLERANCE[1], CHROMA_TOLERANCE[1]
    resid, cres = np.zeros(n), np.zeros((n, 2))
    for _ in range(refinements):
        if inliers.sum() < 5:
            break
        T = fit_lm(l[inliers], theta[inliers], gamma[inliers], lo, hi, grid=grid, table=Mt[:, inliers], quick=True).turbidity
        u = l - log_luminance_model(T, theta, gamma)
        resid = u - u[inliers].mean()
        sL = 1.4826 * np.median(np.abs(resid[inliers] - np.median(resid[inliers])))
        tolL = float(np.clip(3.5 * sL, LUMINANCE_TOLERANCE[0], LUMINANCE_TOLERANCE[2]))
        new = np.abs(resid) < tolL
        if chroma_ok:
            cvalid = tab["cvalid"]
            cu = tab["cobs"] - chroma_model(T, theta, gamma, sun_zenith, xyz_to_rgb)
            sel = inliers & cvalid & np.isfinite(cu).all(axis=1)
            if sel.sum() >= 5:
                cres = cu - np.median(cu[sel], axis=0)
                sC = 1.4826 * np.median(np.abs(cres[sel]), axis=0).max()
                tolC = float(np.clip(3.5 * sC, CHROMA_TOLERANCE[0], CHROMA_TOLERANCE[2]))
                new &= ~(~(np.abs(cres) < tolC).all(axis=1) & cvalid)
            else:
                new &= ~cvalid
        if np.array_equal(new, inliers):
            break
        inliers = new
    return inliers, tolL, tolC, resid, cres
