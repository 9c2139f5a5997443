"""
Robust, sigma-weighted smoothing of a turbidity sequence
========================================================

The filter, exactly
-------------------
Sky frames sit at positions ``t_1 < ... < t_n`` (their render frames). Frame
``i`` has an estimate ``T_i`` with the estimator's 1-sigma ``sigma_i``, or none
(the estimator refused it). Each estimate's variance is taken as
``v_i = sigma_i**2 + SIGMA_MODEL**2``: :data:`SIGMA_MODEL` is the estimator's
own accuracy floor on clean skies, so a sigma of 0.0004 on one 8-bit frame
does not make its rounding look like an outlier.

1. **Curve** (a discrete cubic smoothing spline, i.e. the posterior mean of an
   integrated random walk): with ``G`` the frames in the fit, the smoothed
   values ``x`` minimise

       J(x) = sum_{i in G} (T_i - x_i)**2 / v_i  +  lam * sum_j c_j (D2 x)_j**2,

   ``(D2 x)_j`` the second divided difference of ``x`` at ``t_j`` (from
   ``t_{j-1}, t_j, t_{j+1}``) and ``c_j = (t_{j+1} - t_{j-1}) / 2``, so the
   second term is ``lam`` times the trapezoid rule of the integral of
   ``x''**2``. Constants and straight lines cost nothing, so a constant or a
   linear ramp is returned unchanged; frames outside ``G`` (refused,
   outliers) have no data term and are bridged by the curve (cubic between
   frames in ``G``, straight beyond the ends). ``J`` is minimised by solving
   ``A x = W T`` with ``A = W + lam K`` (``W = diag(1/v_i)`` on ``G``, ``K`` the
   penalty's pentadiagonal matrix) by a banded LDL' factorisation (for the
   departure from the weighted straight-line fit, which ``K`` leaves alone,
   so a ramp survives any stiffness to rounding error); the
   smoothed 1-sigma is ``s_i = sqrt((A^-1)_ii)`` (the posterior standard
   deviation), from the same factor by the Takahashi recursion.
2. **Stiffness**: ``lam = span**4 * dt**3 / v_ref`` with ``dt`` the median
   spacing of the frames and ``v_ref`` the median ``v_i``; then the curve's
   equivalent kernel (Silverman 1984) has a half-width of about ``span``
   frames at the median uncertainty, whatever the units of ``t``. A frame
   with a smaller sigma pulls the curve harder (its weight is ``1/v_i``).
3. **Outlier test**: the normalised leave-one-out residual
   ``z_i = (T_i - x_{-i}) / sqrt(v_i + s_{-i}**2)``: how many of its own
   predictive standard deviations frame i lies from what the other frames of
   ``G`` predict for it. For frames in ``G`` it is computed in closed form as
   ``(T_i - x_i) / sqrt(v_i - s_i**2)``; for frames outside ``G`` as
   ``(T_i - x_i) / sqrt(v_i + s_i**2)``. (0 where ``v_i - s_i**2`` vanishes:
   the frame alone decides the curve there, nothing else predicts it.)
4. **Robust loop** (backward elimination, as in Rosner's generalised ESD
   test): start with ``G`` = every estimated frame; fit; if the frame of
   ``G`` with the largest ``|z_i|`` has ``|z_i| > k``, it is an outlier:
   remove it from ``G`` and fit again; stop when no ``|z_i|`` exceeds ``k``
   or when ``(n_estimated - 1) // 2`` frames are out (a majority of the
   estimates always stays in ``G``).
5. **The others must know better** (few frames, confident fits): a frame of
   ``G`` can be removed only where the other frames predict it at least as
   well as its own estimate does, ``s_{-i}**2 <= v_i``. With the posterior
   combining the others' prediction and the frame's own estimate,
   ``1/s_i**2 = 1/s_{-i}**2 + 1/v_i``, so the condition is ``s_i**2 <= v_i / 2``:
   the frame's own weight in the curve at its position (its hat value
   ``h_i = s_i**2 / v_i``) is at most one half. An end photo of a short
   sequence, which the others reach only by extrapolation (three photos: the
   end one predicted with variance ``5 v`` from its two neighbours), or a
   photo whose sigma is much smaller than its neighbours', keeps its own T
   even at a large ``|z|``; it is reported in :attr:`Smoothed.unconfirmed`.
   And no frame is removed while fewer than :data:`MIN_SUPPORT` other frames
   are in ``G``: three or four photos are too few to call one of them wrong.
   Nor does the curve overrule such a frame: while the curve at an
   unconfirmed frame lies more than that frame's own ``sqrt(v_i)`` from its
   T, ``lam`` is divided by 4 (at most :data:`MAX_RELAX` times), so the
   keyed value stays within one sigma of the frame's own estimate.

With a single estimated frame the curve is that frame's T, constant, with its
sigma. Pure numpy, float64; the banded solves are O(n).

Public: :func:`smooth_sequence`, :class:`Smoothed`, :func:`penalty_bands`,
:func:`banded_solve`, :data:`SIGMA_MODEL`, :data:`DEFAULT_SPAN`,
:data:`DEFAULT_OUTLIER_SIGMA`.

References
----------
- B. W. Silverman (1984), Spline smoothing: the equivalent variable kernel
  method, Ann. Statist. 12, 898-916.
- B. Rosner (1983), Percentage points for a generalized ESD many-outlier
  procedure, Technometrics 25, 165-172.
- K. Takahashi, J. Fagan, M.-S. Chen (1973), Formation of a sparse bus
  impedance matrix and its application to short circuit study.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from numpy.typing import ArrayLike, NDArray

    F64 = NDArray[np.float64]
    Mask = NDArray[np.bool_]
    Bands = tuple[F64, F64, F64]  # :func:`penalty_bands`: the diagonals of K

__all__ = [
    "DEFAULT_OUTLIER_SIGMA",
    "DEFAULT_SPAN",
    "MAX_RELAX",
    "MIN_SUPPORT",
    "SIGMA_MODEL",
    "Smoothed",
    "banded_solve",
    "penalty_bands",
    "smooth_sequence",
]

SIGMA_MODEL = 0.01
"""Added in quadrature to every frame's sigma (T units): the estimator's accuracy on clean skies
(README: |dT| <= 0.0067 on 8-bit JPEGs at T <= 4; measured 0.0004-0.013 sigmas on 256 px frames)."""

MIN_SUPPORT = 4
"""Other frames that must be in the fit before any frame can be removed as an outlier (rule 5)."""

MAX_RELAX = 40
"""Divisions of ``lam`` by 4 allowed to bring the curve within one sigma of an unconfirmed frame."""

DEFAULT_SPAN = 3.0
"""Default half-width of the curve's equivalent kernel, in frames (at the median spacing)."""

DEFAULT_OUTLIER_SIGMA = 3.5
"""Default outlier threshold k on the normalised leave-one-out residual |z| (two-sided
Gaussian tail 4.7e-4 per frame: about one false alarm in 2000 clean frames, and a
false alarm is only bridged by its neighbours)."""


@dataclasses.dataclass(frozen=True)
class Smoothed:
    """The smoothed sequence (arrays over the frames, in the order given).

    Attributes
    ----------
    value, sigma : ndarray
        The curve ``x_i`` and its posterior 1-sigma ``s_i`` at every frame.
    z : ndarray
        Normalised leave-one-out residual of every estimated frame (NaN without an estimate).
    used : ndarray of bool
        Frames in the final fit (``G``).
    outlier : ndarray of bool
        Estimated frames the robust loop removed.
    lam : float
        The stiffness ``lam`` (in the units of ``t``).
    variance_ref : float
        ``v_ref``, the median variance of the estimated frames.
    iterations : int
        Fits made (1 + the outliers removed).
    unconfirmed : ndarray of bool
        Frames of ``G`` with ``|z| > k`` that were kept because the other frames do not predict them
        better than their own estimate (rule 5 of the module docstring): worth a look, not replaced.
    """

    value: F64
    sigma: F64
    z: F64
    used: Mask
    outlier: Mask
    lam: float
    variance_ref: float
    iterations: int
    unconfirmed: Mask = dataclasses.field(default_factory=lambda: np.zeros(0, bool))


def penalty_bands(t: ArrayLike) -> Bands:
    """Diagonals (offsets 0, 1, 2) of ``K = D2' C D2``: ``x' K x = sum_j c_j (D2 x)_j**2``.

    Examples
    --------
    >>> d0, d1, d2 = penalty_bands(np.arange(4.0))
    >>> d0.tolist(), d1.tolist(), d2.tolist()
    ([1.0, 5.0, 5.0, 1.0], [-2.0, -4.0, -2.0, 0.0], [1.0, 1.0, 0.0, 0.0])
    """
    t = np.asarray(t, np.float64)
    n = t.size
    d0, d1, d2 = np.zeros(n), np.zeros(n), np.zeros(n)
    if n < 3:
        return d0, d1, d2
    h1, h2 = np.diff(t)[:-1], np.diff(t)[1:]
    a = np.stack([2.0 / (h1 * (h1 + h2)), -2.0 / (h1 * h2), 2.0 / (h2 * (h1 + h2))], axis=1)  # (n-2, 3)
    c = 0.5 * (h1 + h2)
    j = np.arange(n - 2)
    for p in range(3):  # the 3x3 block c_j a_j' a_j on rows/columns j .. j+2
        np.add.at(d0, j + p, c * a[:, p] ** 2)
        if p < 2:
            np.add.at(d1, j + p, c * a[:, p] * a[:, p + 1])
    np.add.at(d2, j, c * a[:, 0] * a[:, 2])
    return d0, d1, d2


def _ldl(d0: Sequence[float], d1: Sequence[float], d2: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
    """Banded LDL' of the symmetric pentadiagonal matrix: (D, L1, L2), ``L1[i] = L[i+1, i]``, ``L2[i] = L[i+2, i]``."""
    n = len(d0)
    D, L1, L2 = [0.0] * n, [0.0] * (n + 1), [0.0] * (n + 2)
    for i in range(n):
        di = d0[i] - (L1[i - 1] ** 2 * D[i - 1] if i >= 1 else 0.0) - (L2[i - 2] ** 2 * D[i - 2] if i >= 2 else 0.0)
        if not di > 0.0:
            raise np.linalg.LinAlgError("the smoothing system is not positive definite")
        D[i] = di
        L1[i] = (d1[i] - (L2[i - 1] * L1[i - 1] * D[i - 1] if i >= 1 else 0.0)) / di if i + 1 < n else 0.0
        L2[i] = d2[i] / di if i + 2 < n else 0.0
    return D, L1, L2


def _solve(D: list[float], L1: list[float], L2: list[float], b: list[float]) -> F64:
    n = len(D)
    y = [0.0] * n
    for i in range(n):
        y[i] = b[i] - (L1[i - 1] * y[i - 1] if i >= 1 else 0.0) - (L2[i - 2] * y[i - 2] if i >= 2 else 0.0)
    x = [0.0] * (n + 2)
    for i in range(n - 1, -1, -1):
        x[i] = y[i] / D[i] - L1[i] * x[i + 1] - L2[i] * x[i + 2]
    return np.array(x[:n])


def _inverse_diagonal(D: list[float], L1: list[float], L2: list[float]) -> F64:
    """diag(A^-1) from A's LDL' factor (Takahashi's recursion restricted to the band)."""
    n = len(D)
    s0, s1 = [0.0] * (n + 2), [0.0] * (n + 2)  # (A^-1)_ii, (A^-1)_{i,i+1}
    for i in range(n - 1, -1, -1):
        s02 = -(L1[i] * s1[i + 1] + L2[i] * s0[i + 2])  # (A^-1)_{i,i+2}
        s1[i] = -(L1[i] * s0[i + 1] + L2[i] * s1[i + 1])
        s0[i] = 1.0 / D[i] - L1[i] * s1[i] - L2[i] * s02
    return np.array(s0[:n])


def banded_solve(d0: Iterable[float], d1: Iterable[float], d2: Iterable[float], b: Iterable[float]) -> tuple[F64, F64]:
    """``(A^-1 b, diag(A^-1))`` of the symmetric positive-definite pentadiagonal ``A`` with diagonals d0, d1, d2.

    >>> x, s = banded_solve(np.array([2.0, 2.0]), np.array([1.0, 0.0]), np.zeros(2), np.array([3.0, 3.0]))
    >>> x.round(12).tolist(), s.round(12).tolist()
    ([1.0, 1.0], [0.666666666667, 0.666666666667])
    """
    factor = _ldl(list(map(float, d0)), list(map(float, d1)), list(map(float, d2)))
    return _solve(*factor, list(map(float, b))), _inverse_diagonal(*factor)


def _fit(u: F64, T: F64, v: F64, used: Mask, lam: float, bands: Bands) -> tuple[F64, F64]:
    """Curve and posterior variance with the frames ``used`` in the data term."""
    w = np.where(used, 1.0 / v, 0.0)
    if used.sum() == 1:  # one estimate: a constant with its variance (a line needs two)
        j = int(np.flatnonzero(used)[0])
        return np.full(u.size, T[j]), np.full(u.size, v[j])
    # Solve for the departure from the weighted straight-line fit y0 (K y0 = 0, so A (x - y0) = W (T - y0)):
    # the same x, but a ramp or a constant comes back to rounding error however stiff A is.
    Tu, wu, uu = np.nan_to_num(T)[used], w[used], u[used]
    X = np.stack([np.ones_like(uu), uu - np.average(uu, weights=wu)], axis=1)
    coef = np.linalg.lstsq(X * np.sqrt(wu)[:, None], Tu * np.sqrt(wu), rcond=None)[0]
    y0 = coef[0] + coef[1] * (u - np.average(uu, weights=wu))
    d0, d1, d2 = bands
    r, var = banded_solve(w + lam * d0, lam * d1, lam * d2, np.where(used, w * (np.nan_to_num(T) - y0), 0.0))
    return y0 + r, np.maximum(var, 0.0)


def _z(T: F64, v: F64, x: F64, var: F64, used: Mask) -> F64:
    e = T - x
    inside = v - var
    loo = np.where(inside > 1e-12 * v, e / np.sqrt(np.where(inside > 0, inside, 1.0)), 0.0)
    return cast("F64", np.where(used, loo, e / np.sqrt(v + var)))


def _relax(u: F64, T: F64, v: F64, used: Mask, unconfirmed: Mask, lam: float, bands: Bands) -> tuple[F64, F64, float]:
    """Rule 5's last sentence: the fit with ``lam`` divided by 4 until every unconfirmed frame's curve value
    lies within its own ``sqrt(v)``; returns (x, var, lam)."""
    x, var = _fit(u, T, v, used, lam, bands)
    for _ in range(MAX_RELAX):
        if not unconfirmed.any() or (np.abs(x - T)[unconfirmed] <= np.sqrt(v[unconfirmed])).all():
            break
        lam *= 0.25
        x, var = _fit(u, T, v, used, lam, bands)
    return x, var, lam


def smooth_sequence(
    t: ArrayLike,
    T: ArrayLike,
    sigma: ArrayLike,
    *,
    span: float = DEFAULT_SPAN,
    k: float = DEFAULT_OUTLIER_SIGMA,
    sigma_model: float = SIGMA_MODEL,
    variance_ref: float | None = None,
) -> Smoothed:
    """Smooth a turbidity sequence with its per-frame sigma (the filter in the module docstring).

    Parameters
    ----------
    t : array (n,)
        Strictly increasing positions (render frames).
    T, sigma : array (n,)
        Raw turbidity and its 1-sigma; NaN where the estimator refused the frame.
    span : float
        Half-width of the equivalent kernel in frames (> 0).
    k : float
        Outlier threshold on ``|z|`` (> 0).
    sigma_model : float
        Added in quadrature to every sigma (>= 0; :data:`SIGMA_MODEL`).
    variance_ref : float, optional
        ``v_ref`` of the stiffness (> 0); default the median variance of the estimated frames.

    Raises
    ------
    ValueError
        No estimated frame, positions not strictly increasing, or a bad parameter.
    """
    t = np.asarray(t, np.float64)
    T = np.asarray(T, np.float64)
    sigma = np.asarray(sigma, np.float64)
    if not (t.ndim == 1 and t.shape == T.shape == sigma.shape):
        raise ValueError("t, T and sigma must be 1-d arrays of one length")
    if t.size and not (np.isfinite(t).all() and (np.diff(t) > 0).all()):
        raise ValueError("the positions must be finite and strictly increasing")
    if not (span > 0 and k > 0 and sigma_model >= 0):
        raise ValueError("span and k must be positive, sigma_model not negative")
    has = np.isfinite(T) & np.isfinite(sigma) & (sigma >= 0)
    if not has.any():
        raise ValueError("no frame has an estimate to smooth")
    v = np.where(has, sigma**2 + sigma_model**2, np.nan)
    v = np.where(has & (v <= 0), np.finfo(float).tiny, v)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    u = (t - t[0]) / dt
    v_ref = float(np.median(v[has])) if variance_ref is None else float(variance_ref)
    if not v_ref > 0:
        raise ValueError("variance_ref must be positive")
    lam_u = span**4 / v_ref  # in units of the median spacing
    bands = penalty_bands(u)
    used = has.copy()
    max_out = (int(has.sum()) - 1) // 2
    iterations = 0
    while True:
        x, var = _fit(u, T, np.where(has, v, 1.0), used, lam_u, bands)
        iterations += 1
        z = np.where(has, _z(T, np.where(has, v, 1.0), x, var, used), np.nan)
        removable = used & (var <= 0.5 * np.where(has, v, np.inf))  # rule 5: the others know better
        removable &= int(used.sum()) - 1 >= MIN_SUPPORT
        score = np.where(removable, np.abs(z), -1.0)
        worst = int(np.argmax(score))
        if score[worst] <= k or int((has & ~used).sum()) >= max_out:
            break
        used[worst] = False
    unconfirmed = used & ~removable & (np.abs(np.nan_to_num(z)) > k)
    if unconfirmed.any():
        vv = np.where(has, v, 1.0)
        x, var, lam_u = _relax(u, np.nan_to_num(T), vv, used, unconfirmed, lam_u, bands)
        z = np.where(has, _z(T, vv, x, var, used), np.nan)
    return Smoothed(
        value=x,
        sigma=np.sqrt(var),
        z=z,
        used=used,
        outlier=has & ~used,
        lam=lam_u * dt**3,
        variance_ref=v_ref,
        iterations=iterations,
        unconfirmed=unconfirmed,
    )
