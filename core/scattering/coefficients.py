"""
Scattering coefficients
=======================

The paper's improved Rayleigh and Mie total scattering coefficients and the
visibility they imply.

- :func:`beta_rayleigh`: Eq. 5, m^-1.
- :func:`beta_mie`: Eq. 6, m^-1.
- :func:`beta_total`: beta_R + beta_M.
- :func:`haze_concentration`: c(T) = (0.65 T - 0.65) 1e-16.
- :func:`visibility_km`: Koschmieder's 3.912 / beta at 550 nm.
- :func:`turbidity_for_visibility`: its inverse in closed form (beta_M is linear
  in T - 1); :func:`visibility_limits_km`: what T in [1, 20] can reach at h0.
- :func:`check_turbidity`, :func:`check_height`: domain guards (one-line
  :class:`~core.errors.KasumiInputError`).

All constants live in :mod:`core.scattering.constants`.

References
----------
- Morales, Oishi, Ikeuchi, Eqs. 5 and 6.
- Preetham, Shirley, Smits 1999, Appendix 3.
- Koschmieder 1924; McCartney 1976 (visibility classes).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError
from . import constants as C

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "beta_mie",
    "beta_rayleigh",
    "beta_total",
    "check_height",
    "check_turbidity",
    "haze_concentration",
    "mie_factor",
    "rayleigh_factor",
    "turbidity_for_visibility",
    "visibility_km",
    "visibility_limits_km",
]


def check_turbidity(turbidity: float) -> float:
    """Return ``turbidity`` as a float, or raise a one-line error outside [1, 20].

    Raises
    ------
    KasumiInputError
        For non-numeric, NaN, or out-of-range values.
    """
    try:
        t = float(turbidity)
    except (TypeError, ValueError):
        raise KasumiInputError(f"turbidity {turbidity!r} is not a number; give T between 1 and 20") from None
    if not math.isfinite(t) or not (C.TURBIDITY_MIN <= t <= C.TURBIDITY_MAX):
        raise KasumiInputError(
            f"turbidity {turbidity} is outside the model's range [{C.TURBIDITY_MIN:g}, {C.TURBIDITY_MAX:g}] "
            "(1 = pure air, 2 = clear, 7 = light haze, 20 = haze)"
        )
    return t


def check_height(height_m: float) -> float:
    """Return the observer height as a float, or raise outside the accepted range."""
    try:
        h = float(height_m)
    except (TypeError, ValueError):
        raise KasumiInputError(f"height {height_m!r} is not a number; give the observer height in metres") from None
    if not math.isfinite(h) or not (C.HEIGHT_MIN_M <= h <= C.HEIGHT_MAX_M):
        raise KasumiInputError(
            f"observer height {height_m} m is outside [{C.HEIGHT_MIN_M:g}, {C.HEIGHT_MAX_M:g}] m; "
            "give the height above sea level in metres"
        )
    return h


def _wavelength(wavelength_m: ArrayLike) -> NDArray[np.float64]:
    lam = np.asarray(wavelength_m, dtype=np.float64)
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise KasumiInputError("wavelengths must be positive and finite, in metres (e.g. 550e-9)")
    if np.any(lam > 1e-3):
        raise KasumiInputError("wavelengths look like nanometres; pass metres (550 nm = 550e-9)")
    return lam


def rayleigh_factor() -> float:
    """The wavelength-free part of Eq. 5: 8 pi^3 (n^2-1)^2 / (3 N) (6+3p)/(6-7p) K_R (m^3).

    beta_R(lambda, h0) = rayleigh_factor() / lambda^4 * exp(-h0 / H_R).
    """
    n2m1 = C.REFRACTIVE_INDEX_AIR**2 - 1.0
    p = C.DEPOLARISATION_FACTOR
    return 8.0 * math.pi**3 * n2m1**2 / (3.0 * C.MOLECULAR_DENSITY) * (6.0 + 3.0 * p) / (6.0 - 7.0 * p) * C.K_RAYLEIGH


def haze_concentration(turbidity: float) -> float:
    """The paper's concentration factor c(T) = (0.65 T - 0.65) 1e-16 (m^-2).

    Examples
    --------
    >>> haze_concentration(1.0)
    0.0
    >>> round(haze_concentration(3.0) * 1e16, 6)
    1.3
    """
    t = check_turbidity(turbidity)
    return (C.HAZE_CONCENTRATION_SLOPE * t + C.HAZE_CONCENTRATION_OFFSET) * C.HAZE_CONCENTRATION_UNIT


def mie_factor(turbidity: float) -> float:
    """The wavelength-free part of Eq. 6: 0.434 c(T) pi (2 pi)^(nu-2) K_M.

    beta_M(lambda, T, h0) = mie_factor(T) / lambda^(nu-2) * exp(-h0 / H_M).
    """
    nu = C.JUNGE_EXPONENT
    return C.MIE_PREFACTOR * haze_concentration(turbidity) * math.pi * math.pow(2.0 * math.pi, nu - 2.0) * C.K_MIE


def beta_rayleigh(wavelength_m: ArrayLike, height_m: float = 0.0) -> float | NDArray[np.float64]:
    """Rayleigh total scattering coefficient, paper Eq. 5 (m^-1).

    beta_R = 8 pi^3 (n^2 - 1)^2 / (3 N lambda^4) (6 + 3 p_n)/(6 - 7 p_n) K_R exp(-h0 / H_R)

    Parameters
    ----------
    wavelength_m : float or array_like
        Wavelength(s) in metres.
    height_m : float
        Observer height h0 above sea level (m).

    Returns
    -------
    float or ndarray (float64), same shape as ``wavelength_m``.

    Examples
    --------
    >>> f"{beta_rayleigh(550e-9):.4e}"
    '1.4100e-05'
    """
    lam = _wavelength(wavelength_m)
    h = check_height(height_m)
    out = rayleigh_factor() / lam**4 * math.exp(-h / C.RAYLEIGH_SCALE_HEIGHT_M)
    return float(out) if out.ndim == 0 else out


def beta_mie(wavelength_m: ArrayLike, turbidity: float, height_m: float = 0.0) -> float | NDArray[np.float64]:
    """Mie (haze) total scattering coefficient, paper Eq. 6 (m^-1).

    beta_M = 0.434 c(T) pi (2 pi / lambda)^(nu - 2) K_M exp(-h0 / H_M), with
    c(T) = (0.65 T - 0.65) 1e-16, nu = 4, K_M = 0.0092, H_M = 1200 m.

    Parameters
    ----------
    wavelength_m : float or array_like
        Wavelength(s) in metres.
    turbidity : float
        T in [1, 20]; T = 1 gives no haze.
    height_m : float
        Observer height h0 (m).

    Examples
    --------
    >>> f"{beta_mie(550e-9, 2.0):.4e}"
    '1.0641e-04'
    >>> beta_mie(550e-9, 1.0)
    0.0
    """
    lam = _wavelength(wavelength_m)
    h = check_height(height_m)
    nu = C.JUNGE_EXPONENT
    out = mie_factor(turbidity) / lam ** (nu - 2.0) * math.exp(-h / C.MIE_SCALE_HEIGHT_M)
    return float(out) if out.ndim == 0 else out


def beta_total(wavelength_m: ArrayLike, turbidity: float, height_m: float = 0.0) -> float | NDArray[np.float64]:
    """beta_sc = beta_R + beta_M (m^-1), the extinction used in Eq. 3."""
    return beta_rayleigh(wavelength_m, height_m) + beta_mie(wavelength_m, turbidity, height_m)


def visibility_km(turbidity: float, height_m: float = 0.0) -> float:
    """Meteorological range implied by the model: 3.912 / beta_sc(550 nm) in km.

    Compare with McCartney's classes: very clear 20-50 km, clear 10-20, light
    haze 4-10, haze 2-4.

    Examples
    --------
    >>> round(visibility_km(2.0), 1)
    32.5
    >>> round(visibility_km(1.0))
    277
    """
    b = float(beta_total(C.VISIBILITY_WAVELENGTH_NM * 1e-9, turbidity, height_m))
    return C.KOSCHMIEDER_CONSTANT / b / 1000.0


def visibility_limits_km(height_m: float = 0.0) -> tuple[float, float]:
    """(lowest, highest) visibility T in [1, 20] gives at observer height h0 (km).

    Visibility grows with altitude (both scale heights), so the reachable
    range moves with h0.

    >>> [round(v, 1) for v in visibility_limits_km(0.0)]
    [1.9, 277.4]
    """
    return (visibility_km(C.TURBIDITY_MAX, height_m), visibility_km(C.TURBIDITY_MIN, height_m))


def turbidity_for_visibility(visibility: float, height_m: float = 0.0) -> float:
    """T whose Koschmieder visibility at 550 nm and height h0 is ``visibility`` km (exact inverse).

    beta(550) = beta_R + (T - 1) beta_M(T = 2), so T = 1 + (3.912 / V - beta_R) / beta_M(T = 2).

    Raises
    ------
    KasumiInputError
        Not a positive number, or outside what T in [1, 20] reaches at h0
        (the message gives the reachable range there).

    Examples
    --------
    >>> round(turbidity_for_visibility(visibility_km(3.7, 250.0), 250.0), 9)
    3.7
    """
    try:
        v = float(visibility)
    except (TypeError, ValueError):
        raise KasumiInputError(f"visibility {visibility!r} is not a number; give kilometres") from None
    h = check_height(height_m)
    lo, hi = visibility_limits_km(h)
    if not math.isfinite(v) or not (lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)):
        raise KasumiInputError(
            f"visibility {visibility} km is out of the model's reach at h0 = {h:g} m "
            f"(T 20 to 1 gives {lo:.3g} to {hi:.4g} km)"
        )
    lam = C.VISIBILITY_WAVELENGTH_NM * 1e-9
    beta = C.KOSCHMIEDER_CONSTANT / (v * 1000.0)
    t = 1.0 + (beta - float(beta_rayleigh(lam, h))) / float(beta_mie(lam, 2.0, h))
    return min(max(t, C.TURBIDITY_MIN), C.TURBIDITY_MAX)  # only float rounding at the two ends
