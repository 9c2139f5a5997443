"""
Exponential sums for the compositor: Gauss quadrature of the spectral measure
=============================================================================

Eq. 3 is a weighted sum of exponentials, one per wavelength::

    Gamma_c(s) = sum_l w_lc exp(-beta_l s),   sum_l w_lc = 1

i.e. the Laplace transform of the discrete measure ``mu_c = sum_l w_lc
delta(beta_l)``. Its n-point Gauss rule (nodes r_k, weights v_k) matches the
first 2n moments of mu_c, so ``sum_k v_k exp(-r_k s)`` reproduces Gamma_c for
small s exactly to order s^(2n-1) and, because exp(-beta s) is completely
monotone, stays close for all s. With n = 3 the largest error over
T in [1, 20], h0 in [0, 3000] m, s in [0, 100 km] is 8e-5 (n = 4: 1e-5),
measured against the 1 nm reference integral (tests/test_scattering_mixture.py).
The rule costs microseconds, so the node group follows a T slider live,
where a least-squares fit takes about a second.

Public: :func:`gauss_rule`, :func:`exponential_sum`, :func:`gauss_mixture`.

References
----------
- G. H. Golub, J. H. Welsch (1969), Calculation of Gauss quadrature rules,
  Math. Comp. 23, 221-230.
- W. Gautschi (2004), Orthogonal Polynomials: Computation and Approximation,
  Sec. 2.2 (discretised Stieltjes procedure).

Pure numpy (no scipy), so the Blender node group can follow a T slider live;
:func:`core.scattering.exponential_mixture` is the slower least-squares fit
(about 3e-6 with 3 terms) kept for comparison in ``kasumi bench composite``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from .cameras import CameraSpec

__all__ = ["exponential_sum", "gauss_mixture", "gauss_rule"]


def gauss_rule(nodes: ArrayLike, masses: ArrayLike, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """n-point Gauss rule of the discrete measure ``sum_i masses_i delta(nodes_i)``.

    Parameters
    ----------
    nodes : array_like (L,)
        Support points (here extinction coefficients, 1/m), positive.
    masses : array_like (L,)
        Non-negative masses.
    n : int
        Number of points (at most the number of support points with mass).

    Returns
    -------
    weights, points : ndarray (n,)
        ``sum(weights) == sum(masses)``; points ascending, inside the support's hull.

    Examples
    --------
    >>> w, x = gauss_rule([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], 3)
    >>> np.round(x, 12).tolist(), np.round(w, 12).tolist()
    ([1.0, 2.0, 3.0], [1.0, 1.0, 1.0])
    """
    x = np.asarray(nodes, dtype=np.float64).ravel()
    p = np.asarray(masses, dtype=np.float64).ravel()
    if x.shape != p.shape:
        raise ValueError("nodes and masses differ in length")
    keep = p > 0
    x, p = x[keep], p[keep]
    if x.size == 0:
        raise ValueError("the measure has no mass")
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(p)):
        raise ValueError("nodes and masses must be finite")
    m = int(min(max(int(n), 1), x.size))
    total = float(p.sum())
    q = p / total
    # scale to O(1) so the recurrence does not over/underflow (beta ~ 1e-5/m)
    scale = float(np.sum(q * np.abs(x))) or 1.0
    xs = x / scale
    a = np.zeros(m)
    b = np.zeros(m)
    pi_prev = np.zeros_like(xs)
    pi = np.ones_like(xs)
    norm_prev = 1.0
    for k in range(m):
        norm = float(np.sum(q * pi * pi))
        if norm <= 0.0:  # fewer distinct points than asked for
            m = k
            break
        a[k] = float(np.sum(q * xs * pi * pi)) / norm
        if k > 0:
            b[k] = norm / norm_prev
        pi_next = (xs - a[k]) * pi - (b[k] * pi_prev if k > 0 else 0.0)
        pi_prev, pi, norm_prev = pi, pi_next, norm
    a, b = a[:m], b[:m]
    off = np.sqrt(np.maximum(b[1:], 0.0))
    jac = np.diag(a) + np.diag(off, 1) + np.diag(off, -1)
    ev, vec = np.linalg.eigh(jac)
    w = total * vec[0] ** 2
    return w, ev * scale


def exponential_sum(
    beta: ArrayLike, weights: ArrayLike, n_terms: int = 3
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-channel exponential sums from spectral extinction and weights.

    Parameters
    ----------
    beta : array_like (L,)
        beta_sc(lambda) in 1/m at the quadrature wavelengths.
    weights : array_like (L, 3)
        Normalised sensitivity weights (columns sum to 1).
    n_terms : int

    Returns
    -------
    w, r : ndarray (3, n_terms)
        Gamma_c(s) ~= sum_k w[c, k] exp(-r[c, k] s); unused terms are 0.

    Examples
    --------
    >>> w, r = exponential_sum([1e-5, 2e-5], [[1, 0, 0.5], [0, 1, 0.5]], 2)
    >>> np.round(r * 1e5, 9).tolist()
    [[1.0, 0.0], [2.0, 0.0], [1.0, 2.0]]
    """
    bt = np.asarray(beta, dtype=np.float64).ravel()
    wt = np.asarray(weights, dtype=np.float64)
    if wt.ndim != 2 or wt.shape[0] != bt.size:
        raise ValueError("weights must be (L, channels) with L = len(beta)")
    ch = wt.shape[1]
    w_out = np.zeros((ch, n_terms))
    r_out = np.zeros((ch, n_terms))
    for c in range(ch):
        w, r = gauss_rule(bt, wt[:, c], n_terms)
        w_out[c, : w.size] = w
        r_out[c, : r.size] = r
    return w_out, r_out


def gauss_mixture(
    turbidity: float, height_m: float = 0.0, camera: CameraSpec = None, n_terms: int = 3
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(weights (3, K), rates_per_m (3, K))`` with
    Gamma_c(s) ~= sum_k w_ck exp(-r_ck s) for the paper's Eq. 3.

    The K-point Gauss rule of each channel's spectral measure: its support
    is beta_sc(lambda, T, h0), its masses the camera's normalised sensitivity.

    Examples
    --------
    >>> w, r = gauss_mixture(2.94, 40.0)
    >>> w.shape, bool(np.allclose(w.sum(axis=1), 1.0))
    ((3, 3), True)
    """
    from .attenuation import spectral_weights
    from .cameras import DEFAULT_CAMERA
    from .coefficients import beta_total

    lam_nm, wq = spectral_weights(DEFAULT_CAMERA if camera is None else camera)
    beta = beta_total(np.asarray(lam_nm) * 1e-9, float(turbidity), float(height_m))
    return exponential_sum(beta, wq, n_terms)
