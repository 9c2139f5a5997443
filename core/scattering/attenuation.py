"""
Spectral attenuation
====================

The paper's attenuation factor Gamma_c(T, s), Eq. 3, exactly and fast:

    Gamma_c(T, s) = int exp(-beta_sc(lambda, T, h0) s) q_c(lambda) dlambda / int q_c(lambda) dlambda

over 380-780 nm, with beta_sc = beta_R + beta_M (Eqs. 5, 6) and q_c the
camera's spectral sensitivity of channel c.

- :func:`spectral_weights`: the quadrature (wavelengths, beta(lambda), normalised
  weights) behind every evaluation. Gamma_c(s) = sum_l w_lc exp(-beta_l s): a
  mixture of exponentials.
- :func:`gamma_spectral`: the reference, a 1 nm trapezoid integral of the
  sensitivities linearly interpolated to 1 nm (float64).
- :class:`AttenuationTable`, :func:`attenuation_table`: the fast path, a
  float32 lookup table uniform in sqrt(s), nearest-cell lookup (one sqrt, one
  multiply, one integer cast and one row gather per pixel), built from the
  exact mixture and cached per (T, h0, camera).
- :func:`exponential_mixture`: a 3-term-per-channel exponential fit
  Gamma_c(s) ~ sum_k w_ck exp(-r_ck s) for the Blender compositor node group.

Accuracy of the fast path (by construction, and checked in the tests and in
``kasumi bench composite``): at most :data:`TABLE_TOLERANCE` from the reference
for every s >= 0 (including s = inf -> 0), T in [1, 20], h0 in [-500, 10000] m.

Why sqrt(s): for any exponential, |dGamma/d sqrt(s)| = 2 sqrt(s) beta exp(-beta s)
peaks at sqrt(2 beta / e) ~ 0.858 sqrt(beta), independent of where the decay
happens, so a uniform grid in u = sqrt(s) has the same worst-case step error
near the camera and far away; a grid uniform in s would need ~20x more cells.

References
----------
- Morales, Oishi, Ikeuchi, Eq. 3.
- Preetham, Shirley, Smits 1999 (scattering coefficients).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError
from . import constants as C
from .cameras import DEFAULT_CAMERA, CameraSensitivity, CameraSpec, load_camera
from .coefficients import beta_mie, beta_rayleigh, check_height, check_turbidity

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

_CameraKey = tuple[str, bytes, bytes]

__all__ = [
    "TABLE_TAIL",
    "TABLE_TOLERANCE",
    "AttenuationTable",
    "attenuation_table",
    "exponential_mixture",
    "gamma_spectral",
    "spectral_weights",
]

TABLE_TOLERANCE = 5e-5
"""Worst-case absolute error the table is sized for (half the required 1e-4,
leaving room for float32 rounding and the tail)."""

TABLE_TAIL = 1e-6
"""The table ends where every channel's Gamma falls below this; beyond it
(and for s = inf) the table returns 0."""

_PEAK_SLOPE = math.sqrt(2.0 / math.e)
"""max over s of 2 sqrt(s) beta exp(-beta s) = sqrt(2 beta / e)."""

_MAX_TABLE_CELLS = 400_000
"""Safety cap on the table size (the worst case in the accepted domain is ~150k)."""


def _camera(camera: CameraSpec) -> CameraSensitivity:
    return load_camera(camera)


@functools.lru_cache(maxsize=64)
def _weights_cached(key: _CameraKey, step_nm: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    cam = _WEIGHT_CAMERAS[key]
    lam_nm = np.arange(C.WAVELENGTH_MIN_NM, C.WAVELENGTH_MAX_NM + 0.5 * step_nm, step_nm)
    lam_nm = lam_nm[lam_nm <= C.WAVELENGTH_MAX_NM + 1e-9]
    q = cam.resample(lam_nm)
    trap = np.full(lam_nm.shape, step_nm)
    trap[0] = trap[-1] = 0.5 * step_nm
    w = q * trap[:, None]
    norm = w.sum(axis=0)
    if np.any(norm <= 0):
        raise KasumiInputError(f"camera {cam.name!r}: a channel has zero sensitivity over 380-780 nm")
    w = w / norm
    lam_nm.setflags(write=False)
    w.setflags(write=False)
    return lam_nm, w


_WEIGHT_CAMERAS: dict[_CameraKey, CameraSensitivity] = {}


def spectral_weights(
    camera: CameraSpec = DEFAULT_CAMERA, step_nm: float = C.REFERENCE_STEP_NM
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Quadrature of Eq. 3: wavelengths (nm) and normalised trapezoid weights.

    Returns
    -------
    wavelengths_nm : ndarray (L,)
    weights : ndarray (L, 3), each column sums to 1
        w_lc = q_c(lambda_l) dlambda_l / sum_l q_c(lambda_l) dlambda_l, with the
        sensitivities linearly interpolated to the ``step_nm`` grid.
    """
    cam = _camera(camera)
    if not (0 < step_nm <= 10):
        raise KasumiInputError(f"wavelength step {step_nm} nm: expected 0 < step <= 10")
    key = cam.key()
    _WEIGHT_CAMERAS.setdefault(key, cam)
    return _weights_cached(key, float(step_nm))


def _betas(lam_nm: NDArray[np.float64], turbidity: float, height_m: float) -> NDArray[np.float64]:
    lam = lam_nm * 1e-9
    return np.asarray(beta_rayleigh(lam, height_m) + beta_mie(lam, turbidity, height_m), dtype=np.float64)


def _check_distance(distance_m: ArrayLike) -> NDArray[np.float64]:
    s = np.asarray(distance_m, dtype=np.float64)
    if np.any(np.isnan(s)):
        raise KasumiInputError("distance is NaN; give distances in metres (inf for the sky)")
    if np.any(s < 0):
        raise KasumiInputError("distance must be >= 0 metres")
    return s


def gamma_spectral(
    turbidity: float,
    distance_m: ArrayLike,
    height_m: float = 0.0,
    camera: CameraSpec = DEFAULT_CAMERA,
    *,
    step_nm: float = C.REFERENCE_STEP_NM,
) -> NDArray[np.float64]:
    """Reference attenuation Gamma_c(T, s), Eq. 3, by a trapezoid integral.

    Parameters
    ----------
    turbidity : float
        T in [1, 20].
    distance_m : float or array_like
        Path length(s) s >= 0 in metres; ``inf`` (sky) gives 0.
    height_m : float
        Observer height h0 (m).
    camera : str, path or CameraSensitivity
        See :func:`core.scattering.load_camera`.
    step_nm : float
        Wavelength step of the quadrature (default 1 nm).

    Returns
    -------
    ndarray, shape ``distance.shape + (3,)``, float64 in [0, 1].

    Raises
    ------
    KasumiInputError
        T outside [1, 20], NaN or negative distance.

    Examples
    --------
    >>> gamma_spectral(2.0, 0.0).tolist()
    [1.0, 1.0, 1.0]
    >>> g = gamma_spectral(2.0, 3500.0)
    >>> bool(g[0] > g[1] > g[2])  # blue is attenuated most
    True
    """
    t = check_turbidity(turbidity)
    h = check_height(height_m)
    s = _check_distance(distance_m)
    lam_nm, w = spectral_weights(camera, step_nm)
    beta = _betas(lam_nm, t, h)
    flat = s.reshape(-1)
    out = np.empty((flat.size, 3))
    chunk = 4096
    for i in range(0, flat.size, chunk):
        e = np.exp(-np.multiply.outer(flat[i : i + chunk], beta))
        out[i : i + chunk] = e @ w
    np.clip(out, 0.0, 1.0, out=out)
    out[flat == 0] = 1.0  # exact, rather than 1 - (rounding of the weights' sum)
    return out.reshape(s.shape + (3,))


class AttenuationTable:
    """Fast Gamma_c(T, s) lookup for one (turbidity, height, camera).

    The table holds Gamma at the midpoints of K cells uniform in u = sqrt(s);
    a distance maps to row ``min(floor(sqrt(s) * scale), K)`` of
    :attr:`rows`, an (K + 1, 4) float32 array ``[Gamma_r, Gamma_g, Gamma_b, 1]``
    whose last row ``[0, 0, 0, 1]`` stands for "beyond the table" (including
    s = inf). The cell count follows from the worst-case slope of an
    exponential in sqrt(s) so that the error stays below
    :data:`TABLE_TOLERANCE` for any s.

    Calling the table on distances returns (..., 3) float32. NaN distances are
    treated as infinitely far (Gamma = 0); negative distances are rejected.

    Attributes
    ----------
    turbidity, height_m : float
    camera : CameraSensitivity
    scale : float32
        Cells per sqrt(metre).
    cells : int
        K.
    max_distance_m : float
        Distance at which the table ends (Gamma < :data:`TABLE_TAIL` beyond).
    rows : ndarray (K + 1, 4) float32, read-only.
    channels : tuple of 3 ndarrays (K + 1,) float32
        The same values per channel (contiguous, for the compositing kernel).
    beta_min, beta_max : float
        Extremes of beta_sc over 380-780 nm (m^-1).
    """

    def __init__(self, turbidity: float, height_m: float = 0.0, camera: CameraSpec = DEFAULT_CAMERA) -> None:
        self.turbidity = check_turbidity(turbidity)
        self.height_m = check_height(height_m)
        self.camera = _camera(camera)
        lam_nm, w = spectral_weights(self.camera)
        beta = _betas(lam_nm, self.turbidity, self.height_m)
        # Only wavelengths the camera sees matter for the bounds.
        seen = w.max(axis=1) > 0
        self.beta_min = float(beta[seen].min())
        self.beta_max = float(beta[seen].max())
        self.max_distance_m = math.log(1.0 / TABLE_TAIL) / self.beta_min
        du = 2.0 * TABLE_TOLERANCE / (_PEAK_SLOPE * math.sqrt(self.beta_max))
        cells = int(math.ceil(math.sqrt(self.max_distance_m) / du))
        if cells > _MAX_TABLE_CELLS:  # pragma: no cover - outside the accepted domain
            raise KasumiInputError("attenuation table would be too large; check turbidity and height")
        self.cells = cells
        self.scale = np.float32(cells / math.sqrt(self.max_distance_m))
        u_mid = (np.arange(cells) + 0.5) / float(self.scale)
        s_mid = u_mid * u_mid
        rows = np.empty((cells + 1, 4), dtype=np.float32)
        rows[:, 3] = 1.0
        # exp(-beta s) mixture in chunks (float64, then rounded once).
        chunk = 8192
        for i in range(0, cells, chunk):
            e = np.exp(-np.multiply.outer(s_mid[i : i + chunk], beta))
            rows[i : i + e.shape[0], :3] = e @ w
        rows[cells, :3] = 0.0
        rows.setflags(write=False)
        self.rows = rows
        # Per-channel contiguous copies: a 1-D gather into a contiguous plane
        # is cheaper downstream than strided reads of the gathered rows.
        self.channels = tuple(np.ascontiguousarray(rows[:, c]) for c in range(3))
        for ch in self.channels:
            ch.setflags(write=False)
        self._beta = beta
        self._weights = w

    def __repr__(self) -> str:
        return (
            f"AttenuationTable(turbidity={self.turbidity:g}, height_m={self.height_m:g}, "
            f"camera={self.camera.name!r}, cells={self.cells})"
        )

    def index(self, distance_m: ArrayLike, out: NDArray[np.int32] | None = None) -> NDArray[np.int32]:
        """Row index (int32) of each distance; no validation (internal fast path).

        NaN and inf map to the last row (Gamma = 0). ``distance_m`` must be
        float32 and non-negative for full speed.
        """
        s = np.asarray(distance_m, dtype=np.float32)
        u = np.sqrt(s.reshape(-1))
        np.multiply(u, self.scale, out=u)
        np.fmin(u, np.float32(self.cells), out=u)  # fmin: NaN -> cells too
        if out is None:
            out = np.empty(s.shape, dtype=np.int32)
        np.copyto(out.reshape(-1), u, casting="unsafe")
        return out

    def __call__(self, distance_m: ArrayLike) -> NDArray[np.float32]:
        """Gamma for distances in metres, shape ``distance.shape + (3,)`` float32."""
        s = np.asarray(distance_m, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            if np.any(s < 0):
                raise KasumiInputError("distance must be >= 0 metres")
        idx = self.index(s)
        return self.rows.take(idx, axis=0, mode="clip")[..., :3]

    def skip_distance(self, tolerance: float) -> float:
        """Largest distance below which 1 - Gamma_c < ``tolerance`` for every
        channel (0 when even the first cell exceeds it)."""
        g = self.rows[:-1, :3].min(axis=1)
        bad = np.nonzero(1.0 - g.astype(np.float64) >= tolerance)[0]
        first = int(bad[0]) if bad.size else self.cells
        return float((first / float(self.scale)) ** 2)


@functools.lru_cache(maxsize=16)
def _table_cached(turbidity: float, height_m: float, key: _CameraKey) -> AttenuationTable:
    return AttenuationTable(turbidity, height_m, _WEIGHT_CAMERAS[key])


def attenuation_table(turbidity: float, height_m: float = 0.0, camera: CameraSpec = DEFAULT_CAMERA) -> AttenuationTable:
    """Cached :class:`AttenuationTable`: rebuilt only when T, h0 or the camera change.

    Examples
    --------
    >>> attenuation_table(3.0) is attenuation_table(3.0)
    True
    """
    t = check_turbidity(turbidity)
    h = check_height(height_m)
    cam = _camera(camera)
    key = cam.key()
    _WEIGHT_CAMERAS.setdefault(key, cam)
    return _table_cached(t, h, key)


def _fit_grid(beta_min: float, s_max: float) -> NDArray[np.float64]:
    u = np.linspace(0.0, math.sqrt(s_max), 600)
    s = np.concatenate([u * u, np.geomspace(1e-2 / beta_min, s_max, 100)])
    grid: NDArray[np.float64] = np.unique(s)
    return grid


def _nonneg_lstsq(A: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least squares with non-negative coefficients (tiny active-set loop;
    numpy only, so it runs inside Blender without scipy)."""
    active = np.ones(A.shape[1], bool)
    x = np.zeros(A.shape[1])
    for _ in range(A.shape[1]):
        sol = np.linalg.lstsq(A[:, active], y, rcond=None)[0]
        if np.all(sol >= 0):
            x[:] = 0.0
            x[active] = sol
            return x
        idx = np.flatnonzero(active)
        active[idx[np.argmin(sol)]] = False
        if not active.any():
            break
    return x


def _levenberg_marquardt(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]], p0: NDArray[np.float64], iterations: int = 100
) -> NDArray[np.float64]:
    """Minimise ||fun(p)||^2 (forward-difference Jacobian; numpy only)."""
    p = np.asarray(p0, dtype=np.float64).copy()
    r = fun(p)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(iterations):
        J = np.empty((r.size, p.size))
        for j in range(p.size):
            dp = np.zeros_like(p)
            dp[j] = 1e-6 * max(1.0, abs(p[j]))
            J[:, j] = (fun(p + dp) - r) / dp[j]
        g = J.T @ r
        JTJ = J.T @ J
        improved = False
        for _ in range(12):
            try:
                step = np.linalg.solve(JTJ + lam * np.diag(np.diag(JTJ) + 1e-30), -g)
            except np.linalg.LinAlgError:
                lam *= 4.0
                continue
            r_new = fun(p + step)
            c_new = float(r_new @ r_new)
            if c_new < cost:
                p, r, lam = p + step, r_new, max(lam / 3.0, 1e-12)
                improved = cost - c_new > 1e-14 * cost
                cost = c_new
                break
            lam *= 4.0
        if not improved:
            break
    return p


def _fit_channel(
    s: NDArray[np.float64],
    y: NDArray[np.float64],
    beta: NDArray[np.float64],
    w_c: NDArray[np.float64],
    bmin: float,
    bmax: float,
    n: int,
    anchor: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One channel of :func:`exponential_mixture`: (weights, rates) of the ``n`` terms fitted to
    ``y`` = Gamma_c(s), rates increasing (``w_c`` the channel's spectral weights over ``beta``)."""
    y2 = np.concatenate([y, [anchor]])
    # Start: rate quantiles of the channel's spectral weight distribution.
    order = np.argsort(beta)
    cdf = np.cumsum(w_c[order])
    r0 = np.interp((np.arange(n) + 0.5) / n, cdf, beta[order])

    # The best exponential sums of a mixture with rates in [bmin, bmax] keep their
    # rates inside that range: a bounded (logistic) parametrisation keeps LM there.
    lo, span = math.log(bmin), max(math.log(bmax / bmin), 1e-9)

    def rates_of(p: NDArray[np.float64]) -> NDArray[np.float64]:
        rates: NDArray[np.float64] = np.exp(lo + span / (1.0 + np.exp(-np.clip(p, -30, 30))))
        return rates

    def solve(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        A = np.exp(-np.multiply.outer(s, rates_of(p)))
        wk = _nonneg_lstsq(np.vstack([A, np.full((1, n), anchor)]), y2)
        return wk, A @ wk - y

    def to_p(r: NDArray[np.float64]) -> NDArray[np.float64]:
        q = np.clip((np.log(r) - lo) / span, 1e-4, 1 - 1e-4)
        p: NDArray[np.float64] = np.log(q / (1 - q))
        return p

    starts = [to_p(r0), to_p(np.exp(lo + span * (np.arange(n) + 0.5) / n))]
    best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
    for p0 in starts:
        p = _levenberg_marquardt(lambda q: solve(q)[1], p0)
        wk, res = solve(p)
        e = float(np.abs(res).max())
        if best is None or e < best[0]:
            best = (e, wk, rates_of(p))
    assert best is not None  # two starts, so the first one always sets it
    _, wk, r = best
    k = np.argsort(r)
    return wk[k], r[k]


def exponential_mixture(
    turbidity: float,
    height_m: float = 0.0,
    camera: CameraSpec = DEFAULT_CAMERA,
    n_terms: int = 3,
    *,
    max_distance_m: float = C.FAST_PATH_MAX_DISTANCE_M,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Fit Gamma_c(s) ~ sum_k w_ck exp(-r_ck s) for each channel.

    Meant for the Blender compositor node group, which can evaluate a few
    exponentials per channel with Math nodes but no table lookup. Numpy only
    (no scipy), about 50 ms per call.

    The rates are optimised in log space by Levenberg-Marquardt with variable
    projection (for given rates the non-negative weights follow by linear
    least squares, with Gamma(0) = 1 as a heavily weighted row) over s in
    [0, ``max_distance_m``], sampled uniformly in sqrt(s) plus geometrically.
    With 3 terms the worst error found over T in [1, 20], h0 in [0, 3000 m]
    and the shipped cameras is ~3e-6, far below the 1e-4 needed.

    Parameters
    ----------
    turbidity, height_m, camera
        As for :func:`gamma_spectral`.
    n_terms : int
        Exponentials per channel (1-6).
    max_distance_m : float
        End of the fitted range (default 100 km).

    Returns
    -------
    weights : ndarray (3, n_terms)
    rates_per_m : ndarray (3, n_terms)
        Row c holds channel c's terms: Gamma_c(s) ~ sum_k weights[c, k] exp(-rates_per_m[c, k] s),
        rates increasing along k, weights >= 0.
    max_abs_error : float
        Largest |fit - reference| over a dense grid on [0, ``max_distance_m``]
        (all channels), measured after the fit on points it did not use.

    Examples
    --------
    >>> w, r, err = exponential_mixture(3.0, 40.0)
    >>> w.shape, r.shape, bool(err < 1e-4)
    ((3, 3), (3, 3), True)
    """
    t = check_turbidity(turbidity)
    h = check_height(height_m)
    n = int(n_terms)
    if not 1 <= n <= 6:
        raise KasumiInputError(f"n_terms {n_terms}: expected 1 to 6")
    if not (0 < max_distance_m <= 1e7):
        raise KasumiInputError("max_distance_m must be in (0, 1e7] m")
    lam_nm, w = spectral_weights(camera)
    beta = _betas(lam_nm, t, h)
    seen = w.max(axis=1) > 0
    bmin, bmax = float(beta[seen].min()), float(beta[seen].max())
    s = _fit_grid(bmin, max_distance_m)
    ref = np.exp(-np.multiply.outer(s, beta)) @ w  # (S, 3)
    weights = np.zeros((3, n))
    rates = np.zeros((3, n))
    anchor = 1e3  # weight of the Gamma(0) = 1 row
    for c in range(3):
        weights[c], rates[c] = _fit_channel(s, ref[:, c], beta, w[:, c], bmin, bmax, n, anchor)
    # Check on a denser grid than the fit used.
    s_chk = np.unique(np.concatenate([np.linspace(0, max_distance_m, 4001), np.linspace(0, 5.0 / bmin, 4001)]))
    s_chk = s_chk[s_chk <= max_distance_m]
    ref_chk = np.exp(-np.multiply.outer(s_chk, beta)) @ w
    fit_chk = np.stack([np.exp(-np.multiply.outer(s_chk, rates[c])) @ weights[c] for c in range(3)], axis=-1)
    worst = float(np.abs(fit_chk - ref_chk).max())
    return weights, rates, worst
