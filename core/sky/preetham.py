"""
Preetham, Shirley and Smits (1999) analytic daylight model
==========================================================

The sky model the turbidity estimate is fitted to, with guards for the
parameter ranges where the published fit produces negative (unphysical) sky.

- :func:`perez_coefficients`: Perez A..E of the Y, x and y channels for a
  turbidity (paper Appendix A.2).
- :func:`perez_function`: the Perez luminance distribution F(theta, gamma).
- :func:`perez_luminance_gradient`: the gradation factor 1 + A_Y e^{B_Y/cos theta}
  (the term of the Kasumi paper's Eq. 4).
- :func:`zenith_luminance`, :func:`zenith_chromaticity`: Y_z (kcd/m^2) and
  (x_z, y_z) for a turbidity and sun zenith angle.
- :func:`angle_between`: great-circle angle between two directions.
- :func:`sky_xyY`: CIE xyY of the sky in given view directions.
- :func:`sky_luminance_ratio`: Y(view) / Y(reference), which depends on T and
  the geometry only (Y_z and the normalisation cancel).
- :func:`xyY_to_XYZ`: CIE xyY -> XYZ.
- :func:`validity`, :func:`valid_turbidity_range`,
  :func:`perez_Y_gradient_minimum`: the model's documented failure domains.
- :func:`render_fisheye_sky`: a linear-RGB fisheye picture of the model sky.

Angles are radians, turbidity is dimensionless (1 = pure air), arrays broadcast.

References
----------
- A. J. Preetham, P. Shirley and B. Smits, "A practical analytic model for
  daylight", SIGGRAPH 1999, Appendix A.2 (coefficients used digit for digit as
  in Blender Cycles ``sky_texture_precompute_preetham``, Bruneton's
  clear-sky-models and Lalonde's skyModel).
- R. Perez, R. Seals and J. Michalsky, "All-weather model for sky luminance
  distribution", Solar Energy 50(3), 1993.
- G. Zotti, A. Wilkie and W. Purgathofer, "A critical review of the Preetham
  skylight model", WSCG 2007 (the validity limits guarded here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..options import TURBIDITY_MAX, TURBIDITY_MIN

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BLENDER_LUMINANCE_SCALE",
    "HORIZON_CLAMP",
    "PEREZ_COEFFICIENTS",
    "PEREZ_Y_MIN_TURBIDITY",
    "SAFE_MIN_TURBIDITY",
    "TURBIDITY_RANGE",
    "ZENITH_CHROMATICITY_MATRICES",
    "SkyValidity",
    "angle_between",
    "max_valid_turbidity",
    "perez_Y_gradient_minimum",
    "perez_coefficients",
    "perez_function",
    "perez_luminance_gradient",
    "render_fisheye_sky",
    "sky_luminance_ratio",
    "sky_xyY",
    "valid_turbidity_range",
    "validity",
    "xyY_to_XYZ",
    "zenith_chromaticity",
    "zenith_luminance",
]

PEREZ_COEFFICIENTS = {
    "Y": np.array([[0.1787, -1.4630], [-0.3554, 0.4275], [-0.0227, 5.3251], [0.1206, -2.5771], [-0.0670, 0.3703]]),
    "x": np.array([[-0.0193, -0.2592], [-0.0665, 0.0008], [-0.0004, 0.2125], [-0.0641, -0.8989], [-0.0033, 0.0452]]),
    "y": np.array([[-0.0167, -0.2608], [-0.0950, 0.0092], [-0.0079, 0.2102], [-0.0441, -1.6537], [-0.0109, 0.0529]]),
}
"""Preetham 1999 Appendix A.2: rows A..E, columns (slope, intercept) so that
coefficient = slope * T + intercept."""

ZENITH_CHROMATICITY_MATRICES = {
    "x": np.array(
        [
            [0.00166, -0.00375, 0.00209, 0.0],
            [-0.02903, 0.06377, -0.03202, 0.00394],
            [0.11693, -0.21196, 0.06052, 0.25886],
        ]
    ),
    "y": np.array(
        [
            [0.00275, -0.00610, 0.00317, 0.0],
            [-0.04214, 0.08970, -0.04153, 0.00516],
            [0.15346, -0.26756, 0.06670, 0.26688],
        ]
    ),
}
"""Zenith chromaticity: x_z = [T^2, T, 1] M_x [theta_s^3, theta_s^2, theta_s, 1]^T."""

PEREZ_Y_MIN_TURBIDITY = 1.6431
"""Below this turbidity the Y gradation factor at the zenith,
1 + A_Y e^{B_Y}, is negative: the model predicts negative sky luminance
(root of 1 + (0.1787T - 1.4630) e^{-0.3554T + 0.4275}; tested with brentq)."""

SAFE_MIN_TURBIDITY = 1.7
"""Lowest turbidity with a comfortable positive margin of the Y gradation
factor (its minimum over the sky is about +0.03 here, Zotti et al. 2007)."""

TURBIDITY_RANGE = (TURBIDITY_MIN, TURBIDITY_MAX)
"""The search range of the estimate (the paper's Eq. 1): the turbidities every interface accepts
(:data:`core.options.TURBIDITY_MIN`, :data:`core.options.TURBIDITY_MAX`)."""

HORIZON_CLAMP = np.pi / 2 - 0.001
"""View zenith angles are clamped to this value, as Blender Cycles does, so
1 / cos(theta) stays finite at the horizon."""

BLENDER_LUMINANCE_SCALE = 0.06
"""Blender multiplies the Preetham zenith luminance (kcd/m^2) by this
arbitrary factor; use it in :func:`render_fisheye_sky` to match a Cycles
Preetham sky texture."""


def _T(turbidity: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(turbidity, dtype=np.float64)


def perez_coefficients(turbidity: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Perez coefficients A..E of the Y, x and y channels.

    Parameters
    ----------
    turbidity : array_like
        Turbidity T (any shape).

    Returns
    -------
    dict
        ``{"Y": (5, ...), "x": (5, ...), "y": (5, ...)}`` float64, rows A..E.

    Examples
    --------
    >>> c = perez_coefficients(2.0)
    >>> [round(float(v), 4) for v in c["Y"]]
    [-1.1056, -0.2833, 5.2797, -2.3359, 0.2363]
    """
    T = _T(turbidity)
    return {
        k: m[:, 0].reshape((5,) + (1,) * T.ndim) * T + m[:, 1].reshape((5,) + (1,) * T.ndim)
        for k, m in PEREZ_COEFFICIENTS.items()
    }


def perez_function(theta: ArrayLike, gamma: ArrayLike, coeffs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Perez distribution F(theta, gamma) = (1 + A e^{B/cos theta})(1 + C e^{D gamma} + E cos^2 gamma).

    Parameters
    ----------
    theta : array_like
        View zenith angle (radians); clamped to :data:`HORIZON_CLAMP`.
    gamma : array_like
        Angle between the view direction and the sun (radians).
    coeffs : ndarray, (5, ...)
        One channel of :func:`perez_coefficients`; broadcasts with theta/gamma.

    Examples
    --------
    >>> c = perez_coefficients(3.0)["Y"]
    >>> round(float(perez_function(0.0, 0.5, c)), 4)
    1.4639
    """
    theta = np.minimum(np.asarray(theta, dtype=np.float64), HORIZON_CLAMP)
    gamma = np.asarray(gamma, dtype=np.float64)
    A, B, C, D, E = coeffs
    cg = np.cos(gamma)
    f: NDArray[np.float64] = (1.0 + A * np.exp(B / np.cos(theta))) * (1.0 + C * np.exp(D * gamma) + E * cg * cg)
    return f


def perez_luminance_gradient(turbidity: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
    """The Y gradation factor 1 + A_Y(T) exp(B_Y(T) / cos theta).

    This is the factor of the Kasumi paper's Eq. 4 (A_Y = 0.1787T - 1.4630,
    B_Y = -0.3554T + 0.4275). It is negative for T < :data:`PEREZ_Y_MIN_TURBIDITY`
    near the zenith.

    Parameters
    ----------
    turbidity : array_like
    theta : array_like
        View zenith angle (radians), clamped to :data:`HORIZON_CLAMP`.

    Examples
    --------
    >>> round(float(perez_luminance_gradient(2.0, 0.0)), 4)
    0.1672
    """
    T = _T(turbidity)
    theta = np.minimum(np.asarray(theta, dtype=np.float64), HORIZON_CLAMP)
    (a1, a0), (b1, b0) = PEREZ_COEFFICIENTS["Y"][:2]
    A = a1 * T + a0
    B = b1 * T + b0
    grad: NDArray[np.float64] = 1.0 + A * np.exp(B / np.cos(theta))
    return grad


def zenith_luminance(turbidity: ArrayLike, sun_zenith: ArrayLike) -> NDArray[np.float64]:
    """Zenith luminance Y_z in kcd/m^2 (Preetham 1999, Appendix A.2).

    Y_z = (4.0453 T - 4.9710) tan(chi) - 0.2155 T + 2.4192 with
    chi = (4/9 - T/120)(pi - 2 theta_s). Negative for large T with the sun
    near the horizon (see :func:`validity`).

    Examples
    --------
    >>> round(float(zenith_luminance(2.0, np.radians(45.0))), 4)
    4.4696
    """
    T = _T(turbidity)
    ts = np.asarray(sun_zenith, dtype=np.float64)
    chi = (4.0 / 9.0 - T / 120.0) * (np.pi - 2.0 * ts)
    Yz: NDArray[np.float64] = (4.0453 * T - 4.9710) * np.tan(chi) - 0.2155 * T + 2.4192
    return Yz


def zenith_chromaticity(turbidity: ArrayLike, sun_zenith: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Zenith chromaticity (x_z, y_z) (Preetham 1999, Appendix A.2).

    Examples
    --------
    >>> x, y = zenith_chromaticity(2.0, np.radians(30.0))
    >>> round(float(x), 4), round(float(y), 4)
    (0.2514, 0.2559)
    """
    T = _T(turbidity)
    ts = np.asarray(sun_zenith, dtype=np.float64)
    out = []
    for k in ("x", "y"):
        m = ZENITH_CHROMATICITY_MATRICES[k]
        rows = [((m[i, 0] * ts + m[i, 1]) * ts + m[i, 2]) * ts + m[i, 3] for i in range(3)]
        out.append((rows[0] * T + rows[1]) * T + rows[2])
    return out[0], out[1]


def angle_between(
    zenith_a: ArrayLike, azimuth_a: ArrayLike, zenith_b: ArrayLike, azimuth_b: ArrayLike
) -> NDArray[np.float64]:
    """Great-circle angle (radians) between two directions given by zenith and
    azimuth angles (radians); numerically safe near 0 and pi.

    Examples
    --------
    >>> round(float(np.degrees(angle_between(0.0, 0.0, np.pi / 2, 1.0))), 6)
    90.0
    """
    za, aa, zb, ab = (np.asarray(v, dtype=np.float64) for v in (zenith_a, azimuth_a, zenith_b, azimuth_b))
    # haversine form: accurate for small angles, unlike arccos of a dot product
    h = np.sin((zb - za) / 2) ** 2 + np.sin(za) * np.sin(zb) * np.sin((ab - aa) / 2) ** 2
    angle: NDArray[np.float64] = 2.0 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))
    return angle


def sky_xyY(
    turbidity: ArrayLike, view_zenith: ArrayLike, view_azimuth: ArrayLike, sun_zenith: ArrayLike, sun_azimuth: ArrayLike
) -> NDArray[np.float64]:
    """CIE xyY of the Preetham sky (Y in kcd/m^2).

    Y = Y_z F_Y(theta, gamma) / F_Y(0, theta_s), and likewise for x and y.

    Parameters
    ----------
    turbidity : array_like
    view_zenith, view_azimuth : array_like
        View direction (radians; azimuth from north towards east).
    sun_zenith, sun_azimuth : array_like
        Sun direction (radians).

    Returns
    -------
    ndarray, (..., 3) float64
        x, y, Y.

    Examples
    --------
    >>> xyY = sky_xyY(2.0, 0.0, 0.0, np.radians(45.0), 0.0)
    >>> round(float(xyY[2]), 4)  # the zenith gets exactly Y_z
    4.4696
    """
    T = _T(turbidity)
    vz, va, sz, sa = (np.asarray(v, dtype=np.float64) for v in (view_zenith, view_azimuth, sun_zenith, sun_azimuth))
    gamma = angle_between(vz, va, sz, sa)
    coeffs = perez_coefficients(T)
    Yz = zenith_luminance(T, sz)
    xz, yz = zenith_chromaticity(T, sz)
    zero = np.zeros_like(sz)
    out = []
    for k, z in (("x", xz), ("y", yz), ("Y", Yz)):
        c = coeffs[k]
        out.append(z * perez_function(vz, gamma, c) / perez_function(zero, sz, c))
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def sky_luminance_ratio(
    turbidity: ArrayLike, view_zenith: ArrayLike, view_gamma: ArrayLike, ref_zenith: ArrayLike, ref_gamma: ArrayLike
) -> NDArray[np.float64]:
    """Y(view) / Y(reference) of the Preetham sky for the same sun.

    Y_z and the normalisation F(0, theta_s) cancel, so the ratio is
    F_Y(theta, gamma) / F_Y(theta_ref, gamma_ref): the quantity Eq. 1 of the
    Kasumi paper compares with the photo.

    Parameters
    ----------
    turbidity : array_like
    view_zenith, view_gamma : array_like
        Zenith angle of the view and its angle to the sun (radians).
    ref_zenith, ref_gamma : array_like
        The same for the reference direction.

    Examples
    --------
    >>> r = sky_luminance_ratio(3.0, 0.3, 0.5, 0.3, 0.5)
    >>> float(r)
    1.0
    """
    c = perez_coefficients(turbidity)["Y"]
    return perez_function(view_zenith, view_gamma, c) / perez_function(ref_zenith, ref_gamma, c)


def xyY_to_XYZ(xyY: ArrayLike) -> NDArray[np.float64]:
    """CIE xyY -> XYZ (X = x Y / y, Z = (1 - x - y) Y / y; zero where y = 0).

    Examples
    --------
    >>> xyY_to_XYZ(np.array([0.3127, 0.3290, 1.0])).round(4).tolist()
    [0.9505, 1.0, 1.0891]
    """
    xyY = np.asarray(xyY, dtype=np.float64)
    x, y, Y = xyY[..., 0], xyY[..., 1], xyY[..., 2]
    safe = np.where(y != 0, y, 1.0)
    s = np.where(y != 0, Y / safe, 0.0)
    return np.stack([x * s, Y, (1.0 - x - y) * s], axis=-1)


# --------------------------------------------------------------------------
# Validity guards
# --------------------------------------------------------------------------


def perez_Y_gradient_minimum(turbidity: ArrayLike) -> NDArray[np.float64]:
    """Minimum over view zenith angles in [0, :data:`HORIZON_CLAMP`] of the Y
    gradation factor 1 + A_Y e^{B_Y/cos theta}.

    With B_Y < 0 (T > 1.203) and A_Y < 0 (T < 8.19) the minimum is at the
    zenith; with B_Y > 0 it is at the clamped horizon; with A_Y >= 0 the factor
    exceeds 1. Negative values mean the model predicts negative luminance.

    Examples
    --------
    >>> round(float(perez_Y_gradient_minimum(1.5)), 3)
    -0.075
    """
    T = _T(turbidity)
    return np.minimum(perez_luminance_gradient(T, 0.0), perez_luminance_gradient(T, HORIZON_CLAMP))


def max_valid_turbidity(sun_zenith: ArrayLike, upper: float = TURBIDITY_RANGE[1]) -> NDArray[np.float64]:
    """Largest T <= ``upper`` with a positive zenith luminance for this sun.

    Y_z(T) is checked on a fine grid (0.001) because it is not monotone in T
    near the horizon; returns NaN when no T in [1.65, upper] is valid.

    Examples
    --------
    >>> round(float(max_valid_turbidity(np.pi / 2)), 3)  # sun on the horizon
    11.225
    """
    sz = np.asarray(sun_zenith, dtype=np.float64)
    grid = np.round(np.arange(1.65, upper + 1e-9, 0.001), 3)
    ok = zenith_luminance(grid.reshape((-1,) + (1,) * sz.ndim), sz) > 0
    # the first invalid T above the low bound ends the valid interval
    bad = ~ok
    first_bad = np.where(bad.any(axis=0), bad.argmax(axis=0), len(grid))
    out = np.where(first_bad > 0, grid[np.maximum(first_bad - 1, 0)], np.nan)
    return out


def valid_turbidity_range(
    sun_zenith: float, lower: float = TURBIDITY_RANGE[0], upper: float = TURBIDITY_RANGE[1]
) -> tuple[float, float] | None:
    """(T_min, T_max) inside [lower, upper] where the model gives positive sky
    luminance for this sun zenith angle (radians), or ``None`` when empty.

    T_min is :data:`PEREZ_Y_MIN_TURBIDITY` rounded up (negative luminance
    below); T_max is where the zenith luminance turns negative (low sun).

    Examples
    --------
    >>> lo, hi = valid_turbidity_range(np.radians(89.5))
    >>> round(lo, 2), round(hi, 2)
    (1.65, 12.48)
    """
    lo = max(float(lower), round(float(np.ceil(PEREZ_Y_MIN_TURBIDITY * 100)) / 100, 2))
    hi = float(max_valid_turbidity(float(sun_zenith), upper))
    if not np.isfinite(hi) or hi < lo:
        return None
    return lo, hi


@dataclass
class SkyValidity:
    """Where the Preetham model is valid for a (T, sun zenith) pair.

    Attributes
    ----------
    valid : bool
        True when the sky luminance is positive everywhere.
    gradient_minimum : float
        :func:`perez_Y_gradient_minimum` (must be > 0).
    zenith_luminance : float
        Y_z in kcd/m^2 (must be > 0).
    reasons : list of str
        One line per violated condition.
    """

    valid: bool
    gradient_minimum: float
    zenith_luminance: float
    reasons: list[str] = field(default_factory=list)


def validity(turbidity: float, sun_zenith: float) -> SkyValidity:
    """Check the documented failure domains of the Preetham model.

    - the Y gradation factor 1 + A_Y e^{B_Y/cos theta} < 0 for T below about
      1.643 (negative luminance near the zenith);
    - the zenith luminance Y_z < 0 for large T with a low sun (for T > 11.23
      with the sun on the horizon);
    - the sun below the horizon (sun zenith > 90 deg) is outside the model.

    Parameters
    ----------
    turbidity : float
    sun_zenith : float
        Radians.

    Examples
    --------
    >>> validity(1.5, 0.5).valid, validity(3.0, 0.5).valid
    (False, True)
    >>> validity(20.0, np.radians(89.0)).reasons[0][:22]
    'zenith luminance is ne'
    """
    T = float(turbidity)
    sz = float(sun_zenith)
    gmin = float(perez_Y_gradient_minimum(T))
    yz = float(zenith_luminance(T, sz))
    reasons: list[str] = []
    if not (np.isfinite(T) and np.isfinite(sz)):
        reasons.append("turbidity and sun zenith must be finite")
    if sz > np.pi / 2:
        reasons.append(f"the sun is {np.degrees(sz) - 90:.2f} deg below the horizon; the Preetham model needs daylight")
    if not gmin > 0:
        reasons.append(
            f"Perez Y gradation factor is {gmin:.3f} < 0 at T = {T:.3f} (T < {PEREZ_Y_MIN_TURBIDITY}): "
            "negative sky luminance"
        )
    if not yz > 0:
        reasons.append(
            f"zenith luminance is negative ({yz:.3f} kcd/m^2) at T = {T:.3f} with the sun at zenith "
            f"{np.degrees(sz):.2f} deg (large T, low sun)"
        )
    return SkyValidity(not reasons, gmin, yz, reasons)


# --------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------


class _PixelCamera(Protocol):
    """A camera :func:`render_fisheye_sky` renders through (``FisheyeCamera``, ``EquirectCamera``, ...)."""

    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    def pixel_to_direction(
        self, x: Any, y: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]: ...


def render_fisheye_sky(
    camera: _PixelCamera,
    turbidity: float,
    sun_zenith: float,
    sun_azimuth: float,
    colourspace: str = "sRGB",
    *,
    luminance_scale: float = 1.0,
) -> NDArray[np.float32]:
    """Render the Preetham sky as a fisheye image in linear RGB.

    Parameters
    ----------
    camera : FisheyeCamera
        Geometry (size, centre, radius, projection, orientation).
    turbidity : float
    sun_zenith, sun_azimuth : float
        Radians (azimuth from north towards east).
    colourspace : str
        colour-science RGB colourspace of the output (XYZ -> RGB with its
        matrix, no chromatic adaptation: the model's xy are CIE 1931 values).
    luminance_scale : float
        Multiplies Y (kcd/m^2); :data:`BLENDER_LUMINANCE_SCALE` matches the
        brightness of Blender's Preetham sky texture.

    Returns
    -------
    ndarray, (H, W, 3) float32
        Linear RGB, zero outside the image circle and below the horizon;
        negative RGB (out-of-gamut) is clipped to 0.

    Examples
    --------
    >>> from core.fisheye import FisheyeCamera
    >>> img = render_fisheye_sky(FisheyeCamera.centered(32, 32), 3.0, 0.6, 1.0)
    >>> img.shape, img.dtype, float(img[0, 0].sum())
    ((32, 32, 3), dtype('float32'), 0.0)
    """
    from ..io.colour import rgb_to_XYZ_matrix

    yy, xx = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    zen, az, inside = camera.pixel_to_direction(xx, yy)
    inside = inside & (zen <= np.pi / 2)
    xyY = sky_xyY(turbidity, np.where(inside, zen, 0.0), np.where(inside, az, 0.0), sun_zenith, sun_azimuth)
    xyY[..., 2] *= luminance_scale
    XYZ = xyY_to_XYZ(xyY)
    M = np.linalg.inv(rgb_to_XYZ_matrix(colourspace))
    rgb = XYZ @ M.T
    rgb = np.where(inside[..., None], np.clip(rgb, 0.0, None), 0.0)
    return rgb.astype(np.float32)
