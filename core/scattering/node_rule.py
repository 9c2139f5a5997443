"""
A T-independent exponential rule for Gamma_c(T, s, h0), for node graphs
=======================================================================

Eq. 3 with Eqs. 5 and 6 has a structure a node graph can use: both
coefficients are power laws in the wavelength, and only their amplitudes
depend on T and h0::

    beta(lambda, T, h0) = a(h0) x^2 + b(T, h0) x,     x = lambda^-2
    a(h0)    = R exp(-h0 / H_R)                       (Eq. 5, R = rayleigh_factor())
    b(T, h0) = M (T - 1) exp(-h0 / H_M)               (Eq. 6, c(T) linear in T - 1)

so each channel's Gamma is an integral over x of exp(-s (a x^2 + b x))
against the camera's sensitivity measure. A K-point Gauss rule *in x* of that
measure (nodes x_ck, weights w_ck) does not depend on T or h0::

    Gamma_c(T, s, h0) ~= sum_k w_ck exp(-s (a(h0) p_ck + b(T, h0) q_ck)),
    p_ck = x_ck^2,  q_ck = x_ck

The Blender node group stores w, p and q as constants and computes a, b and
the exponentials from its Turbidity and Observer Height sockets. The rule is
exact for polynomials of degree 2K - 1 in x; measured worst error against the
1 nm reference over T in [1, 20], h0 in [-500, 9000] m, s in [0, 100 km]
(``tests/test_scattering_node_rule.py``): K = 3: 3.0e-5, K = 4: 2.4e-6 (Canon
EOS 5D); :data:`NODE_TERMS` = 3 keeps every shipped camera within
:data:`NODE_TOLERANCE`.

Working colour spaces: a render in other primaries than Rec.709 (Blender 5.x
can work in ACEScg or Rec.2020) has channels ``W = M @ RGB_709``. For a grey
object the attenuated working channel is ``sum_j M_cj Gamma_j``, the Laplace
transform of the measure ``sum_j M_cj mu_j`` (mu_j the camera's normalised
channel measures, rows of M summing to 1): :func:`node_rule` takes M and
builds the rule of those mixed measures. Their masses must be non-negative
(true for Rec.709 -> ACEScg and -> Rec.2020).

Public: :data:`NODE_TERMS`, :data:`NODE_TOLERANCE`, :class:`NodeRule`,
:func:`node_rule`, :func:`rule_amplitudes`, :func:`rule_gamma`,
:func:`channel_measures`.

References
----------
- Morales, Oishi, Ikeuchi, Eqs. 3, 5, 6.
- G. H. Golub, J. H. Welsch (1969), Calculation of Gauss quadrature rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError
from . import constants as C
from .cameras import DEFAULT_CAMERA
from .coefficients import check_height, check_turbidity, mie_factor, rayleigh_factor
from .mixture import gauss_rule

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from .cameras import CameraSpec

__all__ = [
    "NODE_TERMS",
    "NODE_TOLERANCE",
    "NodeRule",
    "channel_measures",
    "node_rule",
    "rule_amplitudes",
    "rule_gamma",
]

NODE_TERMS: int = 3
"""Exponential terms per channel in the node group (3e-5 worst error, Canon EOS 5D)."""

NODE_TOLERANCE: float = 1e-4
"""What the rule must stay within of the reference Gamma (absolute)."""

_X_SCALE: float = 1e12
"""x = lambda^-2 is ~3e12 m^-2; the Gauss recurrence runs on x / 1e12."""


@dataclass(frozen=True)
class NodeRule:
    """Constants of the node group's Gamma: three channels of K terms each.

    Attributes
    ----------
    weights : tuple of 3 tuples of K floats
        w_ck, each channel summing to 1.
    rayleigh : tuple of 3 tuples of K floats
        p_ck = x_ck^2 (m^-4): multiplies a(h0) = R exp(-h0 / H_R).
    mie : tuple of 3 tuples of K floats
        q_ck = x_ck (m^-2): multiplies b(T, h0) = M (T - 1) exp(-h0 / H_M).
    """

    weights: tuple[tuple[float, ...], ...]
    rayleigh: tuple[tuple[float, ...], ...]
    mie: tuple[tuple[float, ...], ...]

    @property
    def n_terms(self) -> int:
        return len(self.weights[0])


def channel_measures(
    camera: CameraSpec = DEFAULT_CAMERA, matrix: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """x = lambda^-2 (m^-2) of the 1 nm grid and the (L, 3) channel masses.

    ``matrix``: 3x3 from Rec.709 to the working space (None: Rec.709). Rows
    are renormalised to sum to 1; a negative mass is refused.
    """
    from .attenuation import spectral_weights

    lam_nm, w = spectral_weights(camera)
    x = (np.asarray(lam_nm, dtype=np.float64) * 1e-9) ** -2.0
    masses = np.asarray(w, dtype=np.float64)
    if matrix is not None:
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)):
            raise KasumiInputError("the working-space matrix must be 3x3 finite numbers")
        masses = masses @ m.T
        if np.any(masses < -1e-12):
            raise KasumiInputError(
                "this working space has negative primaries relative to Rec.709; "
                "Kasumi's attenuation needs non-negative channel mixes"
            )
        masses = np.maximum(masses, 0.0) / masses.sum(axis=0)
    return x, masses


def node_rule(
    camera: CameraSpec = DEFAULT_CAMERA, n_terms: int = NODE_TERMS, matrix: ArrayLike | None = None
) -> NodeRule:
    """The K-point Gauss rule in x = lambda^-2 of each channel's measure.

    Examples
    --------
    >>> r = node_rule()
    >>> r.n_terms, [round(sum(w), 12) for w in r.weights]
    (3, [1.0, 1.0, 1.0])
    """
    if C.JUNGE_EXPONENT != 4.0:  # beta_M ~ lambda^(2 - nu) is linear in x only for nu = 4
        raise KasumiInputError(f"the node rule needs Junge exponent 4, not {C.JUNGE_EXPONENT}")
    x, masses = channel_measures(camera, matrix)
    ws: list[tuple[float, ...]] = []
    ps: list[tuple[float, ...]] = []
    qs: list[tuple[float, ...]] = []
    for c in range(3):
        w, xk = gauss_rule(x / _X_SCALE, masses[:, c], n_terms)
        xk = xk * _X_SCALE
        ws.append(tuple(float(v) for v in w))
        ps.append(tuple(float(v) for v in xk**2))
        qs.append(tuple(float(v) for v in xk))
    return NodeRule(tuple(ws), tuple(ps), tuple(qs))


def rule_amplitudes(turbidity: float, height_m: float = 0.0) -> tuple[float, float]:
    """(a(h0), b(T, h0)): the amplitudes the nodes compute from their sockets.

    >>> a, b = rule_amplitudes(1.0, 0.0)
    >>> b
    0.0
    """
    t = check_turbidity(turbidity)
    h = check_height(height_m)
    a = rayleigh_factor() * math.exp(-h / C.RAYLEIGH_SCALE_HEIGHT_M)
    b = mie_per_turbidity() * (t - 1.0) * math.exp(-h / C.MIE_SCALE_HEIGHT_M)
    return a, b


def mie_per_turbidity() -> float:
    """M: Eq. 6's wavelength-free factor per unit of (T - 1) (c(T) = 0.65 (T - 1) 1e-16)."""
    return mie_factor(2.0)


def rule_gamma(rule: NodeRule, turbidity: float, height_m: float, distance_m: ArrayLike) -> NDArray[np.float64]:
    """Gamma of the rule, (..., 3), the value the node group computes (float64)."""
    a, b = rule_amplitudes(turbidity, height_m)
    s = np.asarray(distance_m, dtype=np.float64)[..., None]
    out = []
    for c in range(3):
        rate = a * np.asarray(rule.rayleigh[c]) + b * np.asarray(rule.mie[c])
        out.append(np.sum(np.asarray(rule.weights[c]) * np.exp(-s * rate), axis=-1))
    return np.stack(out, axis=-1)
