"""
Hosek and Wilkie (2012) analytic sky-dome model, CIE XYZ version
================================================================

The second sky model Kasumi fits beside Preetham 1999: fitted by its authors to brute-force path-traced
skies for turbidity 1-10, ground albedo 0-1 and every solar elevation, it keeps the low-sun sky and the
circumsolar region that Preetham's model misses.

Evaluated from the authors' published coefficient data (``data/hosek_wilkie_xyz_*.csv``, the CIE XYZ
dataset v1.4a that Blender's ``HOSEK_WILKIE`` Sky Texture evaluates; citation, licence and how it was
carried over in ``data/PROVENANCE.md``). For each channel c in X, Y, Z:

    c(theta, gamma) = F_c(theta, gamma) * L_c,
    F(theta, gamma) = (1 + A e^{B / (cos theta + 0.01)})
                      * (C + D e^{E gamma} + F cos^2 gamma + G chi(H, gamma) + I sqrt(cos theta)),
    chi(H, gamma)   = (1 + cos^2 gamma) / (1 + H^2 - 2 H cos gamma)^{3/2},

where the nine parameters A..I and the scale L_c are, per channel, a quintic Bezier (Bernstein) curve
in e = (solar elevation / (pi/2))^{1/3} through the six control points tabulated for each integer
turbidity and albedo 0 and 1, blended linearly between neighbouring integer turbidities and between
the two albedos.

- :func:`load_dataset`: the coefficient tables.
- :func:`coefficients`: A..I and L of X, Y, Z for a turbidity, sun zenith and albedo.
- :func:`radiance_distribution`: F(theta, gamma) for one channel's parameters.
- :func:`sky_XYZ`: the sky's X, Y, Z (radiometric, W m^-2 sr^-1 per CIE channel; 683 Y is luminance
  in cd/m^2).
- :func:`log_luminance`, :func:`chroma`: ln Y and ln(R/G), ln(B/G) at the samples, what the turbidity
  fit compares with a photo.
- :func:`render_fisheye_sky`: a fisheye picture as Blender's Sky Texture renders it (XYZ -> linear
  Rec.709 with no chromatic adaptation, times :data:`BLENDER_RGB_SCALE`).

Blender's conventions (Cycles ``sky_texture_precompute_hosek`` and the ``sky_radiance_hosek`` kernel):
the turbidity is clamped to [0, 10] (here it must lie in :data:`TURBIDITY_RANGE`), the sun zenith to
[0, pi/2], the view zenith to pi/2 - 0.001 (:data:`HORIZON_CLAMP`); the output is
``xyz_to_rgb(X, Y, Z) * 2 pi / 683``.

Angles are radians, arrays broadcast.

References
----------
- L. Hosek and A. Wilkie, "An Analytic Model for Full Spectral Sky-Dome Radiance", ACM TOG 31(4)
  (SIGGRAPH 2012), Eq. 8-9 (the model) and Sec. 5 (the fitted data and its interpolation).
- L. Hosek and A. Wilkie, "Adding a Solar-Radiance Function to the Hosek-Wilkie Skylight Model",
  IEEE CG&A 33(3), 2013 (version 1.4 of the data, used here).
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .chroma import log_chroma_ratios
from .preetham import angle_between

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from .preetham import _PixelCamera

__all__ = [
    "BLENDER_RGB_SCALE",
    "DATA_DIR",
    "DEFAULT_ALBEDO",
    "HORIZON_CLAMP",
    "TURBIDITY_RANGE",
    "HosekWilkieDataset",
    "chroma",
    "coefficients",
    "load_dataset",
    "log_luminance",
    "radiance_distribution",
    "render_fisheye_sky",
    "sky_XYZ",
]

DATA_DIR = Path(__file__).resolve().parent / "data"

TURBIDITY_RANGE = (1.0, 10.0)
"""The turbidities the authors' data covers (one table per integer T)."""

DEFAULT_ALBEDO = 0.3
"""Ground albedo of Blender's Sky Texture default (``ground_albedo``)."""

HORIZON_CLAMP = np.pi / 2 - 0.001
"""View zenith angles are clamped to this value, as Blender Cycles does."""

BLENDER_RGB_SCALE = 2.0 * np.pi / 683.0
"""Blender multiplies the XYZ -> RGB of the model by this factor (``M_2PI_F / 683``)."""

PARAMETERS = "ABCDEFGIH"
"""The order of the nine parameters in the published arrays (index 7 is I, the sqrt(cos theta)
term; index 8 is H, the anisotropy of the circumsolar term)."""


@dataclass(frozen=True)
class HosekWilkieDataset:
    """The CIE XYZ coefficient tables.

    Attributes
    ----------
    config : ndarray (3, 2, 10, 6, 9)
        [channel X/Y/Z, albedo 0/1, turbidity 1..10, Bezier control point, parameter (A..G, I, H)].
    radiance : ndarray (3, 2, 10, 6)
        The scale L per channel, albedo, turbidity and control point.
    """

    config: NDArray[np.float64]
    radiance: NDArray[np.float64]


def _read_rows(path: Path) -> list[list[str]]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    return rows[1:]


@functools.lru_cache(maxsize=1)
def load_dataset(data_dir: str | None = None) -> HosekWilkieDataset:
    """The coefficient tables from ``data/hosek_wilkie_xyz_config.csv`` and ``..._radiance.csv``.

    Examples
    --------
    >>> ds = load_dataset()
    >>> ds.config.shape, ds.radiance.shape, float(ds.config[0, 0, 0, 0, 0])
    ((3, 2, 10, 6, 9), (3, 2, 10, 6), -1.117001)
    """
    d = Path(data_dir) if data_dir else DATA_DIR
    config = np.full((3, 2, 10, 6, 9), np.nan)
    radiance = np.full((3, 2, 10, 6), np.nan)
    for r in _read_rows(d / "hosek_wilkie_xyz_config.csv"):
        config["XYZ".index(r[0]), int(r[1]), int(r[2]) - 1, int(r[3])] = [float(v) for v in r[4:13]]
    for r in _read_rows(d / "hosek_wilkie_xyz_radiance.csv"):
        radiance["XYZ".index(r[0]), int(r[1]), int(r[2]) - 1] = [float(v) for v in r[3:9]]
    if not (np.isfinite(config).all() and np.isfinite(radiance).all()):
        raise ValueError(f"{d}: the Hosek-Wilkie tables are incomplete")
    config.setflags(write=False)
    radiance.setflags(write=False)
    return HosekWilkieDataset(config, radiance)


def _bernstein(sun_zenith: float) -> NDArray[np.float64]:
    """The six quintic Bernstein weights at e = (elevation / (pi/2))^{1/3}."""
    elev = np.pi / 2 - min(max(float(sun_zenith), 0.0), np.pi / 2)
    e = (elev / (np.pi / 2)) ** (1.0 / 3.0)
    binom = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0])
    k = np.arange(6)
    basis: NDArray[np.float64] = binom * e**k * (1.0 - e) ** (5 - k)
    return basis


def _check(turbidity: NDArray[np.float64], albedo: float) -> None:
    lo, hi = TURBIDITY_RANGE
    if not (np.all(np.isfinite(turbidity)) and np.all(turbidity >= lo) and np.all(turbidity <= hi)):
        raise ValueError(f"Hosek-Wilkie turbidity must lie in [{lo:g}, {hi:g}]")
    if not (np.isfinite(albedo) and 0.0 <= albedo <= 1.0):
        raise ValueError(f"ground albedo {albedo!r}: expected a value in [0, 1]")


@functools.lru_cache(maxsize=32)
def _integer_tables(sun_zenith: float, albedo: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A..I (3, 9, 10) and L (3, 10) at every integer turbidity 1-10 for this sun and albedo: the
    elevation curve and the albedo blend, which :func:`coefficients` then interpolates in T (a fit
    evaluates hundreds of T for one sun: made once, read-only)."""
    ds = load_dataset()
    w = _bernstein(sun_zenith)
    cfg_t = np.einsum("k,catkp->capt", w, ds.config)  # (3, 2, 9, 10): the elevation curve at every table T
    rad_t = np.einsum("k,catk->cat", w, ds.radiance)  # (3, 2, 10)
    a_w = np.array([1.0 - albedo, albedo])
    cfg_a = np.einsum("a,capt->cpt", a_w, cfg_t)
    rad_a = np.einsum("a,cat->ct", a_w, rad_t)
    cfg_a.setflags(write=False)
    rad_a.setflags(write=False)
    return cfg_a, rad_a


def coefficients(
    turbidity: ArrayLike, sun_zenith: float, albedo: float = DEFAULT_ALBEDO, *, extrapolate: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Parameters A..I and scales L of the X, Y and Z channels.

    Parameters
    ----------
    turbidity : array_like
        T in :data:`TURBIDITY_RANGE` (any shape S).
    sun_zenith : float
        Radians (clamped to [0, pi/2], as Blender does).
    albedo : float
        Ground albedo in [0, 1].
    extrapolate : bool
        Accept any finite T, continuing the first and last linear segments beyond [1, 10] (for the
        turbidity fit, whose steps and finite differences may leave the range by a little; the values
        inside the range are the same).

    Returns
    -------
    config : ndarray (3, 9, *S)
        Per channel the nine parameters in the published order (A..G, I, H).
    radiance : ndarray (3, *S)
        Per channel the scale L.

    Examples
    --------
    >>> cfg, rad = coefficients(3.0, np.radians(40.0))
    >>> cfg.shape, rad.shape
    ((3, 9), (3,))
    """
    T = np.asarray(turbidity, dtype=np.float64)
    albedo = float(albedo)
    _check(np.clip(T, *TURBIDITY_RANGE) if extrapolate else T, albedo)
    cfg_a, rad_a = _integer_tables(float(sun_zenith), albedo)
    i0 = np.clip(np.floor(T).astype(int), 1, 9 if extrapolate else 10)
    rem = T - i0  # in [0, 1), or beyond it on the end segments when extrapolating
    i1 = np.minimum(i0 + 1, 10)  # T = 10 (not extrapolating): rem = 0, the upper table has no weight
    config = cfg_a[:, :, i0 - 1] * (1.0 - rem) + cfg_a[:, :, i1 - 1] * rem
    radiance = rad_a[:, i0 - 1] * (1.0 - rem) + rad_a[:, i1 - 1] * rem
    return config, radiance


def radiance_distribution(config: ArrayLike, theta: ArrayLike, gamma: ArrayLike) -> NDArray[np.float64]:
    """F(theta, gamma) of one channel (``config`` (9, ...) in the published order, broadcasting with
    theta and gamma); theta clamped to :data:`HORIZON_CLAMP`.

    Examples
    --------
    >>> cfg, _ = coefficients(2.0, np.radians(45.0))
    >>> bool(radiance_distribution(cfg[1], 0.2, 0.1) > radiance_distribution(cfg[1], 0.2, 1.5))
    True
    """
    return _distribution(np.asarray(config, dtype=np.float64), _geometry(theta, gamma))


def _geometry(theta: ArrayLike, gamma: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """What F needs of the view alone, once for every channel and T: 1 / (cos theta + 0.01), sqrt(cos
    theta), gamma, cos gamma and 1 + cos^2 gamma (theta clamped to :data:`HORIZON_CLAMP`)."""
    ct = np.cos(np.minimum(np.asarray(theta, dtype=np.float64), HORIZON_CLAMP))
    ga = np.asarray(gamma, dtype=np.float64)
    cg = np.cos(ga)
    cg2 = cg * cg
    return 1.0 / (ct + 0.01), np.sqrt(ct), ga, cg, cg2, 1.0 + cg2


def _distribution(config: NDArray[np.float64], geometry: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
    """F of one channel's parameters (9, ...) at a :func:`_geometry`: the same formula, each term once
    (a power of 1.5 as d * sqrt(d), five times cheaper)."""
    A, B, C, D, E, F, G, I, H = config
    inv, sct, ga, cg, cg2, one_cg2 = geometry
    den = (1.0 + H * H) - (2.0 * H) * cg
    f: NDArray[np.float64] = (1.0 + A * np.exp(B * inv)) * (
        C + D * np.exp(E * ga) + F * cg2 + G * (one_cg2 / (den * np.sqrt(den))) + I * sct
    )
    return f


def _channels(
    turbidity: ArrayLike,
    theta: ArrayLike,
    gamma: ArrayLike,
    sun_zenith: float,
    albedo: float,
    extrapolate: bool = False,
) -> NDArray[np.float64]:
    """X, Y, Z (..., 3) at (theta, gamma) for T broadcasting with them."""
    return np.stack(_planes(turbidity, theta, gamma, sun_zenith, albedo, extrapolate), axis=-1)


def _planes(
    turbidity: ArrayLike, theta: ArrayLike, gamma: ArrayLike, sun_zenith: float, albedo: float, extrapolate: bool
) -> list[NDArray[np.float64]]:
    """[X, Y, Z] at (theta, gamma), each channel's F times its L (the view's terms computed once)."""
    config, radiance = coefficients(
        np.asarray(turbidity, dtype=np.float64), sun_zenith, albedo, extrapolate=extrapolate
    )
    geometry = _geometry(theta, gamma)
    return [_distribution(config[c], geometry) * radiance[c] for c in range(3)]


def sky_XYZ(
    turbidity: ArrayLike,
    view_zenith: ArrayLike,
    view_azimuth: ArrayLike,
    sun_zenith: float,
    sun_azimuth: float,
    albedo: float = DEFAULT_ALBEDO,
) -> NDArray[np.float64]:
    """CIE X, Y, Z of the sky (the authors' units: 683 Y is the luminance in cd/m^2).

    Examples
    --------
    >>> XYZ = sky_XYZ(3.0, np.radians([0.0, 60.0]), 0.0, np.radians(45.0), 0.0)
    >>> XYZ.shape, bool((XYZ > 0).all())
    ((2, 3), True)
    """
    gamma = angle_between(view_zenith, view_azimuth, sun_zenith, sun_azimuth)
    return _channels(turbidity, view_zenith, gamma, sun_zenith, albedo)


def log_luminance(
    turbidity: ArrayLike,
    theta: ArrayLike,
    gamma: ArrayLike,
    sun_zenith: float,
    albedo: float = DEFAULT_ALBEDO,
    *,
    extrapolate: bool = False,
) -> NDArray[np.float64]:
    """ln Y at (theta, gamma) (T a scalar or a column (k, 1) against samples (n,)); Y floored at 1e-12.
    ``extrapolate``: see :func:`coefficients`.

    Examples
    --------
    >>> v = log_luminance(np.array([[2.0], [3.0]]), np.array([0.1, 0.5]), np.array([0.8, 1.2]), 0.7)
    >>> v.shape
    (2, 2)
    """
    config, radiance = coefficients(
        np.asarray(turbidity, dtype=np.float64), sun_zenith, albedo, extrapolate=extrapolate
    )
    Y = radiance_distribution(config[1], theta, gamma) * radiance[1]
    logY: NDArray[np.float64] = np.log(np.maximum(Y, 1e-12))
    return logY


def chroma(
    turbidity: ArrayLike,
    theta: ArrayLike,
    gamma: ArrayLike,
    sun_zenith: float,
    xyz_to_rgb: ArrayLike,
    albedo: float = DEFAULT_ALBEDO,
    *,
    extrapolate: bool = False,
) -> NDArray[np.float64]:
    """ln(R/G), ln(B/G) of the sky (..., 2) through ``xyz_to_rgb``; NaN where a channel is <= 0.
    ``extrapolate``: see :func:`coefficients`.

    Examples
    --------
    >>> M = np.linalg.inv(np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]))
    >>> c = chroma(3.0, 0.0, 0.8, 0.8, M)
    >>> bool(c[1] > 0)  # a blue zenith
    True
    """
    X, Y, Z = _planes(turbidity, theta, gamma, sun_zenith, albedo, extrapolate)
    return log_chroma_ratios(X, Y, Z, xyz_to_rgb)


def render_fisheye_sky(
    camera: _PixelCamera,
    turbidity: float,
    sun_zenith: float,
    sun_azimuth: float,
    albedo: float = DEFAULT_ALBEDO,
    colourspace: str = "ITU-R BT.709",
    scale: float = BLENDER_RGB_SCALE,
    supersample: int = 1,
) -> NDArray[np.float64]:
    """The sky as a fisheye image in linear RGB, as Blender's ``HOSEK_WILKIE`` Sky Texture renders it.

    Parameters
    ----------
    camera : FisheyeCamera
    turbidity, albedo : float
    sun_zenith, sun_azimuth : float
        Radians (azimuth from north towards east).
    colourspace : str
        XYZ -> RGB with this colourspace's matrix and no chromatic adaptation.
    scale : float
        Multiplies the RGB (:data:`BLENDER_RGB_SCALE` matches Blender).
    supersample : int
        Average ``supersample``^2 evenly spaced points per pixel (a box-filtered render).

    Returns
    -------
    ndarray (H, W, 3) float32
        Zero outside the image circle and below the horizon.

    Examples
    --------
    >>> from core.fisheye import FisheyeCamera
    >>> img = render_fisheye_sky(FisheyeCamera.centered(16, 16), 3.0, 0.6, 1.0)
    >>> img.shape, float(img[0, 0].sum()), bool(img[8, 8, 2] > img[8, 8, 0])
    ((16, 16, 3), 0.0, True)
    """
    from ..io.colour import rgb_to_XYZ_matrix

    M = np.linalg.inv(rgb_to_XYZ_matrix(colourspace))
    yy, xx = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    s = max(int(supersample), 1)
    acc = np.zeros((camera.height, camera.width, 3))
    hits = np.zeros((camera.height, camera.width))
    for oy in (np.arange(s) + 0.5) / s - 0.5:
        for ox in (np.arange(s) + 0.5) / s - 0.5:
            zen, az, inside = camera.pixel_to_direction(xx + ox, yy + oy)
            inside = inside & (zen <= np.pi / 2)
            XYZ = sky_XYZ(float(turbidity), np.where(inside, zen, 0.0), az, sun_zenith, sun_azimuth, albedo)
            acc += np.where(inside[..., None], XYZ @ M.T, 0.0)
            hits += inside
    rgb = np.where(hits[..., None] > 0, acc / (s * s) * scale, 0.0)
    return rgb.astype(np.float32)
