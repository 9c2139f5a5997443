"""
One-parameter optimisers
========================

The two minimisers the turbidity fit needs, in numpy alone so that the same
code runs in the CLI, batch scripts and inside Blender (which does not bundle
scipy). scipy stays a *test oracle*: ``tests/test_estimate_lm.py`` checks
these against ``scipy.optimize.least_squares(method="lm")`` and
``scipy.optimize.minimize_scalar(method="bounded")``.

- :func:`levenberg_marquardt`: least squares of a residual vector r(x) over
  one scalar x: MINPACK's ``lmdif`` written out for one unknown (damped
  Gauss-Newton in a trust region, forward-difference or analytic Jacobian,
  step acceptance, damping up/down, ftol/xtol/gtol tests), so it retraces
  scipy's ``least_squares(method="lm")``.
- :func:`minimize_scalar_bounded`: Brent's method (golden section plus
  parabolic interpolation) for a scalar function on [a, b], the algorithm of
  scipy's ``fminbound`` step for step.
- :func:`forward_difference`: the Jacobian column the LM uses by default.
- :class:`LMResult`, :class:`ScalarResult`.

References
----------
- K. Levenberg, "A method for the solution of certain non-linear problems in
  least squares", Quart. Appl. Math. 2, 1944; D. W. Marquardt, SIAM J. Appl.
  Math. 11, 1963.
- J. J. Moré, "The Levenberg-Marquardt algorithm: implementation and
  theory", Numerical Analysis, LNM 630, Springer, 1978.
- J. J. Moré, B. S. Garbow and K. E. Hillstrom, *User guide for MINPACK-1*,
  ANL-80-74, 1980 (``lmdif``, ``lmpar``, ``qrfac``, ``qrsolv``, ``fdjac2``).
- R. P. Brent, *Algorithms for minimization without derivatives*,
  Prentice-Hall, 1973, ch. 5; G. E. Forsythe, M. A. Malcolm and C. B. Moler,
  *Computer methods for mathematical computations*, 1977 (``fmin``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike, NDArray

    F64 = NDArray[np.float64]
    Residuals = Callable[[float], ArrayLike]

__all__ = [
    "LMResult",
    "ScalarResult",
    "forward_difference",
    "levenberg_marquardt",
    "minimize_scalar_bounded",
]

_EPS = float(np.finfo(np.float64).eps)
_DWARF = float(np.finfo(np.float64).tiny)  # MINPACK's dpmpar(2)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))  # 0.381966..., the golden-section fraction
_SQRT_EPS = math.sqrt(2.2e-16)  # Brent's relative tolerance (as scipy's fminbound)

_LM_MESSAGES = {
    -1: "the residuals are not finite at the starting point",
    0: "the maximum number of function evaluations is exceeded",
    1: "gtol termination condition is satisfied",
    2: "ftol termination condition is satisfied",
    3: "xtol termination condition is satisfied",
    4: "both ftol and xtol termination conditions are satisfied",
}


@dataclass
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x : float
        The solution.
    fun : ndarray
        Residuals at ``x``.
    cost : float
        ``0.5 * sum(fun**2)`` (scipy's convention).
    nfev : int
        Residual evaluations, those of the finite-difference Jacobian included.
    status : int
        As scipy's ``least_squares``: -1 bad start, 0 ``max_nfev`` reached,
        1 gtol, 2 ftol, 3 xtol, 4 ftol and xtol.
    """

    x: float
    fun: F64 = field(repr=False)
    cost: float
    nfev: int
    status: int

    @property
    def success(self) -> bool:
        return self.status > 0

    @property
    def message(self) -> str:
        return _LM_MESSAGES[self.status]


@dataclass
class ScalarResult:
    """Outcome of :func:`minimize_scalar_bounded`: ``x``, ``fun`` = f(x), ``nfev``, ``success``."""

    x: float
    fun: float
    nfev: int
    success: bool


class _Counted:
    """Wrap a residual function: float in, float64 vector out, calls counted."""

    def __init__(self, fun: Residuals) -> None:
        self.fun = fun
        self.nfev = 0

    def __call__(self, x: float) -> F64:
        self.nfev += 1
        return np.atleast_1d(np.asarray(self.fun(x), dtype=np.float64)).ravel()


def forward_difference(fun: Residuals, x: float, r0: F64, rel_step: float = math.sqrt(_EPS)) -> F64:
    """dr/dx by MINPACK's forward difference (``fdjac2``): step h = rel_step * |x|, rel_step at x = 0.

    Examples
    --------
    >>> j = forward_difference(lambda x: np.array([x * x, 3.0 * x]), 2.0, np.array([4.0, 6.0]))
    >>> [round(float(v), 6) for v in j]
    [4.0, 3.0]
    """
    h = rel_step * abs(x)
    if h == 0.0:
        h = rel_step
    return (np.asarray(fun(x + h), dtype=np.float64) - r0) / h


def _jacobian(f: _Counted, jac: Residuals | None, x: float, r: F64) -> F64:
    """dr/dx at x: ``jac`` or a forward difference (backward where the forward one is not finite).

    A Jacobian that is finite neither way is taken as zero: the gtol test
    then stops at x, the last point with finite residuals.
    """
    if jac is not None:
        return np.atleast_1d(np.asarray(jac(x), dtype=np.float64)).ravel()
    J = forward_difference(f, x, r)
    if not np.all(np.isfinite(J)):
        J = forward_difference(f, x, r, rel_step=-math.sqrt(_EPS))
    return J if np.all(np.isfinite(J)) else np.zeros_like(r)


def _qr_1d(J: F64, r: F64) -> tuple[float, float, float]:
    """MINPACK ``qrfac`` + Q^T r for one column: (R's diagonal, (Q^T r)_1, ||J||)."""
    acnorm = float(np.linalg.norm(J))
    if acnorm == 0.0:
        return -0.0, float(r[0]), 0.0
    alpha = -acnorm if J[0] < 0 else acnorm
    v = J / alpha
    v[0] += 1.0
    qtf = float(r[0] + v[0] * (-float(v @ r) / v[0]))
    return -alpha, qtf, acnorm


def _qrsolv_1d(r11: float, s: float, qtb: float) -> tuple[float, float]:
    """MINPACK ``qrsolv`` for one unknown: x minimising (r11 x - qtb)^2 + (s x)^2, and the new diagonal."""
    wa, sdiag = qtb, s
    if s != 0.0:
        if abs(r11) < abs(s):
            cotan = r11 / s
            sin = 0.5 / math.sqrt(0.25 + 0.25 * cotan**2)
            cos = sin * cotan
        else:
            tan = s / r11
            cos = 0.5 / math.sqrt(0.25 + 0.25 * tan**2)
            sin = cos * tan
        sdiag, wa = cos * r11 + sin * s, cos * qtb
    else:
        sdiag = r11
    return (wa / sdiag if sdiag != 0.0 else 0.0), sdiag


def _lmpar_1d(r11: float, d: float, qtb: float, delta: float, par: float) -> tuple[float, float]:
    """MINPACK ``lmpar`` for one unknown: the damping par and the step x with |d x| ~ delta.

    The Gauss-Newton step when it fits in the trust region (par = 0), else
    par from MINPACK's safeguarded Newton iteration on |d x(par)| = delta.
    """
    x = qtb / r11 if r11 != 0.0 else 0.0
    dxnorm = abs(d * x)
    fp = dxnorm - delta
    if fp <= 0.1 * delta:
        return 0.0, x
    parl = 0.0
    if r11 != 0.0:  # full rank: a lower bound from the Newton step at par = 0
        w = abs(d * (d * x / dxnorm) / r11)
        parl = ((fp / delta) / w) / w
    gnorm = abs(r11 * qtb / d)
    paru = gnorm / delta
    if paru == 0.0:
        paru = _DWARF / min(delta, 0.1)
    par = min(max(par, parl), paru)
    if par == 0.0:
        par = gnorm / dxnorm
    for it in range(1, 11):
        if par == 0.0:
            par = max(_DWARF, 0.001 * paru)
        x, sdiag = _qrsolv_1d(r11, math.sqrt(par) * d, qtb)
        dxnorm, fp_old = abs(d * x), fp
        fp = dxnorm - delta
        if abs(fp) <= 0.1 * delta or (parl == 0.0 and fp <= fp_old < 0.0) or it == 10:
            break
        w = abs(d * (d * x / dxnorm) / sdiag)
        parc = ((fp / delta) / w) / w
        parl = max(parl, par) if fp > 0.0 else parl
        paru = min(paru, par) if fp < 0.0 else paru
        par = max(parl, par + parc)
    return par, x


@dataclass
class _LM:
    """MINPACK ``lmdif``'s state, scaled variable d*x (d = 1 / x_scale)."""

    x: float
    r: F64
    fnorm: float
    d: float
    delta: float = 0.0
    par: float = 0.0
    xnorm: float = 0.0
    iteration: int = 1


def _update_bound(
    s: _LM, actred: float, prered: float, dirder: float, ratio: float, pnorm: float, fnorm1: float
) -> None:
    """MINPACK's trust-region update: shrink delta (raise par) on a poor step, widen it on a good one."""
    if ratio <= 0.25:
        temp = 0.5 if actred >= 0.0 else 0.5 * dirder / (dirder + 0.5 * actred)
        if 0.1 * fnorm1 >= s.fnorm or temp < 0.1:
            temp = 0.1
        s.delta = temp * min(s.delta, pnorm / 0.1)
        s.par = s.par / temp
    elif s.par == 0.0 or ratio >= 0.75:
        s.delta = pnorm / 0.5
        s.par = 0.5 * s.par


def _inner_step(s: _LM, f: _Counted, r11: float, qtf: float, ftol: float, xtol: float) -> tuple[int, bool]:
    """One trial step of the inner loop; returns (MINPACK info, step accepted)."""
    s.par, step = _lmpar_1d(r11, s.d, qtf, s.delta, s.par)
    p = -step
    x_new, pnorm = s.x + p, abs(s.d * p)
    if s.iteration == 1:
        s.delta = min(s.delta, pnorm)
    r_new = f(x_new)
    fnorm1 = float(np.linalg.norm(r_new))
    actred = 1.0 - (fnorm1 / s.fnorm) ** 2 if 0.1 * fnorm1 < s.fnorm else -1.0
    temp1, temp2 = abs(r11 * p) / s.fnorm, (math.sqrt(s.par) * pnorm) / s.fnorm
    prered, dirder = temp1**2 + temp2**2 / 0.5, -(temp1**2 + temp2**2)
    ratio = actred / prered if prered != 0.0 else 0.0
    _update_bound(s, actred, prered, dirder, ratio, pnorm, fnorm1)
    accepted = ratio >= 1e-4
    if accepted:
        s.x, s.r, s.fnorm, s.xnorm = x_new, r_new, fnorm1, abs(s.d * x_new)
        s.iteration += 1
    small_f = abs(actred) <= ftol and prered <= ftol and 0.5 * ratio <= 1.0
    small_x = s.delta <= xtol * s.xnorm
    return (3 if small_f and small_x else 1 if small_f else 2 if small_x else 0), accepted


_MINPACK_TO_STATUS = {1: 2, 2: 3, 3: 4, 4: 1, 5: 0}  # as scipy's least_squares reports them


def levenberg_marquardt(
    fun: Residuals,
    x0: float,
    *,
    jac: Residuals | None = None,
    x_scale: float = 1.0,
    xtol: float = 1e-12,
    ftol: float = 1e-12,
    gtol: float = 1e-12,
    max_nfev: int = 200,
    factor: float = 100.0,
) -> LMResult:
    """Minimise 0.5 * sum(fun(x)**2) over a scalar x by Levenberg-Marquardt.

    MINPACK's ``lmdif`` (``lmder`` with ``jac``) for one unknown: a
    Gauss-Newton step inside a trust region |x_step / x_scale| <= delta,
    damped (par > 0) where it does not fit; delta shrinks and par grows
    after a poor step, the reverse after a good one; a step is taken when
    it achieves 1e-4 of the predicted reduction. A trial point with
    non-finite residuals counts as a poor step. So it retraces scipy's
    ``least_squares(method="lm")``, the test oracle.

    Parameters
    ----------
    fun : callable
        ``fun(x: float) -> array`` of residuals.
    x0 : float
        Start.
    jac : callable, optional
        ``jac(x) -> array`` dr/dx; default :func:`forward_difference` (one
        evaluation of ``fun`` per Jacobian, counted in ``nfev``).
    x_scale : float
        Characteristic scale of x (MINPACK's ``diag`` is 1 / x_scale).
    xtol, ftol, gtol : float
        MINPACK's tests: trust region relative to |x|, relative reduction
        of the sum of squares (actual and predicted), cosine between r and
        J; each at least the machine epsilon.
    max_nfev : int
        Evaluations of ``fun`` after which it stops (checked after each trial).
    factor : float
        Initial trust region, ``factor * |x0 / x_scale|``.

    Examples
    --------
    >>> t = np.linspace(0.0, 4.0, 30)
    >>> y = np.exp(-0.7 * t)
    >>> res = levenberg_marquardt(lambda k: y - np.exp(-k * t), 2.0)
    >>> round(res.x, 10), res.success
    (0.7, True)
    """
    if min(xtol, ftol, gtol) < _EPS:
        raise ValueError("xtol, ftol and gtol must be at least the machine epsilon (2.2e-16)")
    f = _Counted(fun)
    r = f(float(x0))
    if not np.all(np.isfinite(r)):
        return LMResult(float(x0), r, math.inf, f.nfev, -1)
    s = _LM(float(x0), r, float(np.linalg.norm(r)), 1.0 / float(x_scale))
    info = 0
    while info == 0:
        J = _jacobian(f, jac, s.x, s.r)
        r11, qtf, acnorm = _qr_1d(J, s.r)
        if s.iteration == 1:
            s.xnorm = abs(s.d * s.x)
            s.delta = factor * s.xnorm if s.xnorm != 0.0 else factor
        gnorm = abs(r11 * (qtf / s.fnorm) / acnorm) if s.fnorm != 0.0 and acnorm != 0.0 else 0.0
        if gnorm <= gtol:
            info = 4
            break
        accepted = False
        while info == 0 and not accepted:
            info, accepted = _inner_step(s, f, r11, qtf, ftol, xtol)
            if info == 0 and f.nfev >= max_nfev:
                info = 5
    return LMResult(s.x, s.r, 0.5 * float(s.r @ s.r), f.nfev, _MINPACK_TO_STATUS[info])


# --------------------------------------------------------------------------
# Brent's bounded scalar minimisation
# --------------------------------------------------------------------------


@dataclass
class _Brent:
    """Brent's bracket [a, b]; best x, second best w, previous w v; last step d and the one before, e."""

    a: float
    b: float
    x: float
    w: float
    v: float
    fx: float
    fw: float
    fv: float
    d: float = 0.0
    e: float = 0.0


def _sign1(y: float) -> float:
    """sign(y), with +1 for 0."""
    return 1.0 if y >= 0.0 else -1.0


def _parabolic_step(s: _Brent, xm: float, tol1: float, tol2: float) -> bool:
    """Try the parabola through (x, w, v); set s.d and return True when it is acceptable."""
    r = (s.x - s.w) * (s.fx - s.fv)
    q = (s.x - s.v) * (s.fx - s.fw)
    p = (s.x - s.v) * q - (s.x - s.w) * r
    q = 2.0 * (q - r)
    if q > 0.0:
        p = -p
    q = abs(q)
    e_old, s.e = s.e, s.d
    if abs(p) < abs(0.5 * q * e_old) and q * (s.a - s.x) < p < q * (s.b - s.x):
        s.d = p / q
        u = s.x + s.d
        if (u - s.a) < tol2 or (s.b - u) < tol2:
            s.d = tol1 * _sign1(xm - s.x)
        return True
    return False


def _golden_step(s: _Brent, xm: float) -> None:
    """Golden-section step into the larger part of the bracket."""
    s.e = (s.a - s.x) if s.x >= xm else (s.b - s.x)
    s.d = _GOLDEN * s.e


def _accept(s: _Brent, u: float, fu: float) -> None:
    """Shrink the bracket around the best point and update x, w, v."""
    if fu <= s.fx:
        if u >= s.x:
            s.a = s.x
        else:
            s.b = s.x
        s.v, s.fv, s.w, s.fw, s.x, s.fx = s.w, s.fw, s.x, s.fx, u, fu
        return
    if u < s.x:
        s.a = u
    else:
        s.b = u
    if fu <= s.fw or s.w == s.x:
        s.v, s.fv, s.w, s.fw = s.w, s.fw, u, fu
    elif fu <= s.fv or s.v == s.x or s.v == s.w:
        s.v, s.fv = u, fu


def minimize_scalar_bounded(
    func: Callable[[float], float], bounds: tuple[float, float], *, xatol: float = 1e-5, maxiter: int = 500
) -> ScalarResult:
    """Minimise a scalar function on [a, b] by Brent's method.

    Golden-section steps, parabolic interpolation where it is safe; every
    evaluation is strictly inside [a, b] (the function may be undefined
    beyond). The same iteration as scipy's ``minimize_scalar(method="bounded")``.

    Parameters
    ----------
    func : callable
        ``func(x: float) -> float``.
    bounds : (float, float)
        Finite a <= b.
    xatol : float
        Absolute tolerance on x.
    maxiter : int
        Evaluations allowed.

    Examples
    --------
    >>> res = minimize_scalar_bounded(lambda x: (x - 1.3) ** 2 + 2.0, (0.0, 5.0), xatol=1e-10)
    >>> round(res.x, 8), round(res.fun, 12)
    (1.3, 2.0)
    """
    a, b = (float(v) for v in bounds)
    if not (math.isfinite(a) and math.isfinite(b)) or a > b:
        raise ValueError(f"bounds must be finite with a <= b, got {bounds!r}")
    x0 = a + _GOLDEN * (b - a)
    fx = float(func(x0))
    s, nfev = _Brent(a, b, x0, x0, x0, fx, fx, fx), 1
    while True:
        xm = 0.5 * (s.a + s.b)
        tol1 = _SQRT_EPS * abs(s.x) + xatol / 3.0
        tol2 = 2.0 * tol1
        if abs(s.x - xm) <= tol2 - 0.5 * (s.b - s.a) or nfev >= maxiter:
            break
        if not (abs(s.e) > tol1 and _parabolic_step(s, xm, tol1, tol2)):
            _golden_step(s, xm)
        u = s.x + _sign1(s.d) * max(abs(s.d), tol1)
        _accept(s, u, float(func(u)))
        nfev += 1
    ok = nfev < maxiter and math.isfinite(s.x) and math.isfinite(s.fx)
    return ScalarResult(s.x, s.fx, nfev, ok)
