"""
Sunlight and skylight of the Preetham model, and what Blender needs to match them
=================================================================================

The sun's spectral radiance at the ground after the atmosphere at turbidity T
(Preetham, Shirley and Smits 1999, Appendix A.1, after Iqbal 1983), the sky's
illuminance on a horizontal plane from the Preetham sky luminance, their
ratio, and the Sun lamp and Sky Texture settings that reproduce that ratio in
a Cycles render.

Sun (one function per factor; wavelengths in nm, air mass dimensionless):

- :func:`relative_air_mass`: m(theta_s), Kasten (1966) as Preetham uses it.
- :func:`rayleigh_transmittance`, :func:`angstrom_beta`,
  :func:`aerosol_transmittance`, :func:`ozone_transmittance`,
  :func:`mixed_gas_transmittance`, :func:`water_vapour_transmittance`: the
  five transmittances; :func:`sun_transmittance`, their product.
- :func:`sun_spectral_radiance`: the extraterrestrial spectrum
  (:data:`core.sky._sun_tables.SOLAR_RADIANCE`) times the transmittance.
- :func:`spectrum_to_XYZ`: 683 lm/W times the CIE 1931 integrals.
- :func:`sun_normal_XYZ`, :func:`sun_normal_illuminance`: the direct sun's
  tristimulus values and illuminance on a plane facing it (lux).
- :func:`sun_colour`: its chromaticity as linear RGB, brightest channel 1.

Sky:

- :func:`hemisphere_illuminance`: the illuminance of a radiance (luminance)
  distribution on a horizontal plane, a float64 Gauss-Legendre x midpoint
  product rule.
- :func:`sky_horizontal_illuminance`: that of the Preetham sky (lux), scaled
  by the absolute zenith luminance Y_z(T, theta_s).
- :func:`sun_sky_ratio`: E_sun cos(theta_s) / E_sky on a horizontal white plane.

Blender (+X east, +Y north, +Z up; azimuth from north towards east):

- :func:`blender_sun_direction`: the unit vector towards the sun.
- :class:`BlenderLighting`, :func:`blender_lighting`: Sun lamp strength
  (W/m^2 in Blender's units) and colour, Sky Texture (PREETHAM) turbidity and
  Background strength, so that a Cycles render gets the model's ratio.
- :func:`lamp_strength_for_sky`: the lamp strength that gives the model's
  ratio against any sky irradiance (an HDRI world).
- :func:`equirect_horizontal_irradiance`: the horizontal irradiance of an
  equirectangular world image (Blender's Environment Texture layout), with
  the part within a cone around the sun apart.
- :func:`saturation_luminance`, :func:`plate_light_scale`: the luminance a
  photo's exposure (time, f-number, ISO) clips at (ISO 12232), and the factor
  on the lamp and sky that renders the CG at the background photo's exposure.

Constants: :data:`WAVELENGTHS_NM`, :data:`RAYLEIGH_COEFFICIENT`,
:data:`RAYLEIGH_EXPONENT`, :data:`ANGSTROM_ALPHA`, :data:`ANGSTROM_BETA_SLOPE`,
:data:`ANGSTROM_BETA_OFFSET`, :data:`OZONE_THICKNESS_CM`,
:data:`PRECIPITABLE_WATER_CM`, :data:`SUN_ANGULAR_RADIUS`,
:data:`SUN_SOLID_ANGLE_SR`, :data:`LUMINOUS_EFFICACY`,
:data:`SKY_QUADRATURE`, :data:`BLENDER_SKY_TURBIDITY_RANGE`,
:data:`BLENDER_RENDER_UNITS_PER_LUX`, :data:`ISO_SATURATION_CONSTANT`,
:data:`LENS_TRANSMISSION_Q`.

Angles are radians, arrays broadcast (the sky integral takes scalars).

Units in Blender
----------------
Blender's Preetham Sky Texture is the model's luminance in kcd/m^2 times
:data:`core.sky.preetham.BLENDER_LUMINANCE_SCALE` (0.06), so one lux of the
model is 0.06e-3 render units of irradiance (:data:`BLENDER_RENDER_UNITS_PER_LUX`).
A Sun lamp of strength S and colour c gives the irradiance S c on a plane
facing it (the manual: "Sunlight strength in W/m^2"). The lamp gets the same
scale, so the sky keeps its familiar Blender brightness; exposure is the
artist's (or the background photo's, where it can be measured).

References
----------
- A. J. Preetham, P. Shirley and B. Smits, "A practical analytic model for
  daylight", SIGGRAPH 1999, Appendix A.1 (sun) and A.2 (sky).
- M. Iqbal, "An Introduction to Solar Radiation", Academic Press 1983,
  Chapter 6 (transmittances).
- F. Kasten, "A new table and approximation formula for the relative optical
  air mass", Arch. Meteor. Geophys. Bioklim. B14, 1966 (the formula with
  0.15 and 93.885 deg that Preetham's code uses).
- ISO 12232:2006, Photography — Digital still cameras — Determination of
  exposure index, ISO speed ratings (saturation-based speed, S = 78 / H_sat;
  q = 0.65).
- IAU 2015 Resolution B3 (nominal solar radius 695 700 km) and the IAU 2012
  astronomical unit (149 597 870.7 km): the sun's mean angular radius.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiEstimationError, KasumiInputError
from . import _sun_tables as _tables
from .preetham import BLENDER_LUMINANCE_SCALE, sky_xyY, validity

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ANGSTROM_ALPHA",
    "ANGSTROM_BETA_OFFSET",
    "ANGSTROM_BETA_SLOPE",
    "BLENDER_RENDER_UNITS_PER_LUX",
    "BLENDER_SKY_TURBIDITY_RANGE",
    "ISO_SATURATION_CONSTANT",
    "LENS_TRANSMISSION_Q",
    "LUMINOUS_EFFICACY",
    "OZONE_THICKNESS_CM",
    "PRECIPITABLE_WATER_CM",
    "RAYLEIGH_COEFFICIENT",
    "RAYLEIGH_EXPONENT",
    "SKY_QUADRATURE",
    "SUN_ANGULAR_RADIUS",
    "SUN_SOLID_ANGLE_SR",
    "WAVELENGTHS_NM",
    "BlenderLighting",
    "aerosol_transmittance",
    "angstrom_beta",
    "blender_lighting",
    "blender_sun_direction",
    "equirect_horizontal_irradiance",
    "hemisphere_illuminance",
    "lamp_strength_for_sky",
    "mixed_gas_transmittance",
    "ozone_transmittance",
    "plate_light_scale",
    "rayleigh_transmittance",
    "relative_air_mass",
    "saturation_luminance",
    "sky_horizontal_illuminance",
    "spectrum_to_XYZ",
    "sun_colour",
    "sun_normal_XYZ",
    "sun_normal_illuminance",
    "sun_sky_ratio",
    "sun_spectral_radiance",
    "sun_transmittance",
    "water_vapour_transmittance",
]

WAVELENGTHS_NM: NDArray[np.float64] = _tables.SOLAR_RADIANCE_START_NM + _tables.SOLAR_RADIANCE_STEP_NM * np.arange(
    len(_tables.SOLAR_RADIANCE), dtype=np.float64
)
"""380, 390, ..., 750 nm: the grid of the solar spectrum and of every spectral result here."""
WAVELENGTHS_NM.flags.writeable = False

RAYLEIGH_COEFFICIENT: float = 0.008735
"""Rayleigh optical thickness of the standard atmosphere at 1 um (Leckner 1978, Iqbal Eq. 6.12.7)."""

RAYLEIGH_EXPONENT: float = 4.08
"""Wavelength exponent of the Rayleigh optical thickness, tau_R = 0.008735 lambda_um^-4.08."""

ANGSTROM_ALPHA: float = 1.3
"""Angstrom wavelength exponent of the aerosol (ratio of small to large particles; Preetham's value)."""

ANGSTROM_BETA_SLOPE: float = 0.04608365822050
"""Preetham A.1: Angstrom's turbidity coefficient beta = 0.04608 T - 0.04586 (digits of the paper's code)."""

ANGSTROM_BETA_OFFSET: float = -0.04586025928522
"""Offset of beta(T); beta(1) = 0.00022, almost no aerosol in pure air."""

OZONE_THICKNESS_CM: float = 0.35
"""Total ozone, cm (NTP): Preetham's l = 0.35 cm."""

PRECIPITABLE_WATER_CM: float = 2.0
"""Precipitable water vapour, cm: Preetham's standard w = 2 cm."""

SUN_ANGULAR_RADIUS: float = math.asin(695700.0 / 149597870.7)
"""The sun's mean angular radius (radians, 0.2666 deg): IAU nominal radius over one au."""

SUN_SOLID_ANGLE_SR: float = 2.0 * math.pi * (1.0 - math.cos(SUN_ANGULAR_RADIUS))
"""Solid angle of the solar disc (6.794e-5 sr): radiance x this = irradiance."""

LUMINOUS_EFFICACY: float = 683.0
"""Maximum luminous efficacy K_m, lm/W (CIE photometry, 555 nm)."""

SKY_QUADRATURE: tuple[int, int] = (96, 192)
"""Gauss-Legendre nodes in cos(zenith) and midpoint nodes in azimuth of :func:`sky_horizontal_illuminance`
(relative error below 1e-5 of the Preetham sky's illuminance against an adaptive quadrature and a
400 x 800 rule, tests/test_sky_sunlight.py; the sun's position is a kink of the integrand)."""

BLENDER_SKY_TURBIDITY_RANGE: tuple[float, float] = (1.0, 10.0)
"""The turbidity Blender's Sky Texture accepts (its RNA hard limits on 4.2-5.3)."""

BLENDER_RENDER_UNITS_PER_LUX: float = BLENDER_LUMINANCE_SCALE / 1000.0
"""Render units of irradiance per lux of the model: Blender's Preetham sky is 0.06 per kcd/m^2."""

_NM_PER_UM = 1000.0


def relative_air_mass(zenith: ArrayLike) -> NDArray[np.float64]:
    """Relative optical air mass m(theta_s), Kasten (1966) as in Preetham's code.

    m = 1 / (cos theta + 0.15 (93.885 - theta_deg)^-1.253), for 0 <= theta <= 90 deg
    (NaN beyond): 0.9995 at the zenith, 1.993 at 60 deg, 36.51 at the horizon.

    Examples
    --------
    >>> [round(float(relative_air_mass(np.radians(z))), 4) for z in (0.0, 60.0, 90.0)]
    [0.9995, 1.9928, 36.5103]
    """
    z = np.asarray(zenith, dtype=np.float64)
    ok = (z >= 0.0) & (z <= np.pi / 2)
    zd = np.degrees(np.where(ok, z, 0.0))
    m = 1.0 / (np.cos(np.radians(zd)) + 0.15 * (93.885 - zd) ** -1.253)
    return np.where(ok, m, np.nan)


def rayleigh_transmittance(wavelength_nm: ArrayLike, air_mass: ArrayLike) -> NDArray[np.float64]:
    """Rayleigh (molecular) transmittance exp(-m 0.008735 lambda_um^-4.08) (Iqbal 6.12.7).

    Examples
    --------
    >>> round(float(rayleigh_transmittance(500.0, 1.0)), 4)
    0.8627
    """
    lam = np.asarray(wavelength_nm, dtype=np.float64) / _NM_PER_UM
    return np.exp(-np.asarray(air_mass, dtype=np.float64) * RAYLEIGH_COEFFICIENT * lam**-RAYLEIGH_EXPONENT)


def angstrom_beta(turbidity: ArrayLike) -> NDArray[np.float64]:
    """Angstrom's turbidity coefficient beta(T) = 0.04608 T - 0.04586 (Preetham A.1).

    Examples
    --------
    >>> round(float(angstrom_beta(2.0)), 5)
    0.04631
    """
    return ANGSTROM_BETA_SLOPE * np.asarray(turbidity, dtype=np.float64) + ANGSTROM_BETA_OFFSET


def aerosol_transmittance(wavelength_nm: ArrayLike, turbidity: ArrayLike, air_mass: ArrayLike) -> NDArray[np.float64]:
    """Aerosol transmittance exp(-m beta(T) lambda_um^-alpha), alpha = 1.3 (Angstrom; Iqbal 6.13).

    Examples
    --------
    >>> round(float(aerosol_transmittance(1000.0, 2.0, 1.0)), 5)  # tau_a(1 um) = beta
    0.95475
    """
    lam = np.asarray(wavelength_nm, dtype=np.float64) / _NM_PER_UM
    beta = angstrom_beta(turbidity)
    return np.exp(-np.asarray(air_mass, dtype=np.float64) * beta * lam**-ANGSTROM_ALPHA)


def _absorption(table: Sequence[tuple[float, float]], wavelength_nm: ArrayLike) -> NDArray[np.float64]:
    """k(lambda) of an irregular (wavelength, k) table: linear in between, zero outside."""
    w = np.array([p[0] for p in table], dtype=np.float64)
    k = np.array([p[1] for p in table], dtype=np.float64)
    return np.interp(np.asarray(wavelength_nm, dtype=np.float64), w, k, left=0.0, right=0.0)


def ozone_transmittance(
    wavelength_nm: ArrayLike, air_mass: ArrayLike, thickness_cm: float = OZONE_THICKNESS_CM
) -> NDArray[np.float64]:
    """Ozone transmittance exp(-m k_o(lambda) l) (Iqbal 6.14; k_o from Iqbal p. 127, l = 0.35 cm).

    Examples
    --------
    >>> round(float(ozone_transmittance(600.0, 1.0)), 5)  # the Chappuis band
    0.95719
    """
    k = _absorption(_tables.OZONE_ABSORPTION, wavelength_nm)
    t: NDArray[np.float64] = np.exp(-np.asarray(air_mass, dtype=np.float64) * k * float(thickness_cm))
    return t


def mixed_gas_transmittance(wavelength_nm: ArrayLike, air_mass: ArrayLike) -> NDArray[np.float64]:
    """Uniformly mixed gases (O2): exp(-1.41 k_g m / (1 + 118.93 k_g m)^0.45) (Iqbal 6.15).

    Examples
    --------
    >>> round(float(mixed_gas_transmittance(760.0, 1.0)), 4), float(mixed_gas_transmittance(550.0, 1.0))
    (0.7408, 1.0)
    """
    km = _absorption(_tables.MIXED_GAS_ABSORPTION, wavelength_nm) * np.asarray(air_mass, dtype=np.float64)
    return np.exp(-1.41 * km / (1.0 + 118.93 * km) ** 0.45)


def water_vapour_transmittance(
    wavelength_nm: ArrayLike, air_mass: ArrayLike, water_cm: float = PRECIPITABLE_WATER_CM
) -> NDArray[np.float64]:
    """Water vapour: exp(-0.2385 k_wa w m / (1 + 20.07 k_wa w m)^0.45) (Iqbal 6.16; w = 2 cm).

    Examples
    --------
    >>> round(float(water_vapour_transmittance(720.0, 1.0)), 4)
    0.9143
    """
    kwm = (
        _absorption(_tables.WATER_VAPOUR_ABSORPTION, wavelength_nm)
        * float(water_cm)
        * np.asarray(air_mass, dtype=np.float64)
    )
    return np.exp(-0.2385 * kwm / (1.0 + 20.07 * kwm) ** 0.45)


def sun_transmittance(wavelength_nm: ArrayLike, turbidity: ArrayLike, sun_zenith: ArrayLike) -> NDArray[np.float64]:
    """Spectral transmittance of the direct sun along its path: the product of the five factors.

    Parameters
    ----------
    wavelength_nm : array_like
    turbidity : array_like
    sun_zenith : array_like
        Radians, 0 to pi/2 (NaN beyond, through :func:`relative_air_mass`).

    Examples
    --------
    >>> round(float(sun_transmittance(550.0, 2.0, 0.0)), 4)
    0.7941
    """
    m = relative_air_mass(sun_zenith)
    w = np.asarray(wavelength_nm, dtype=np.float64)
    return (
        rayleigh_transmittance(w, m)
        * aerosol_transmittance(w, turbidity, m)
        * ozone_transmittance(w, m)
        * mixed_gas_transmittance(w, m)
        * water_vapour_transmittance(w, m)
    )


def sun_spectral_radiance(turbidity: ArrayLike, sun_zenith: ArrayLike) -> NDArray[np.float64]:
    """The sun's mean disc radiance at the ground, W m^-2 sr^-1 nm^-1, on :data:`WAVELENGTHS_NM`.

    Returns
    -------
    ndarray, (..., 38)
        Broadcast shape of ``turbidity`` and ``sun_zenith``, wavelengths last.

    Examples
    --------
    >>> L = sun_spectral_radiance(2.0, 0.0)
    >>> L.shape, round(float(L[17]), 1)  # 550 nm
    ((38,), 20250.4)
    """
    T = np.asarray(turbidity, dtype=np.float64)[..., None]
    z = np.asarray(sun_zenith, dtype=np.float64)[..., None]
    return np.asarray(_tables.SOLAR_RADIANCE, dtype=np.float64) * sun_transmittance(WAVELENGTHS_NM, T, z)


def _cmfs() -> NDArray[np.float64]:
    return np.array([row[1:] for row in _tables.CIE_1931_CMFS], dtype=np.float64)


def spectrum_to_XYZ(spectrum: ArrayLike) -> NDArray[np.float64]:
    """CIE XYZ of a spectral quantity on :data:`WAVELENGTHS_NM`: 683 sum(S x_bar) d_lambda, ...

    Radiance in W m^-2 sr^-1 nm^-1 gives cd/m^2, irradiance gives lux.

    Examples
    --------
    >>> flat = np.ones(len(WAVELENGTHS_NM))
    >>> round(float(spectrum_to_XYZ(flat)[1]), 2)  # 683 x 10 nm x sum(y_bar)
    72983.16
    """
    s = np.asarray(spectrum, dtype=np.float64)
    return LUMINOUS_EFFICACY * _tables.SOLAR_RADIANCE_STEP_NM * (s @ _cmfs())


def sun_normal_XYZ(turbidity: ArrayLike, sun_zenith: ArrayLike) -> NDArray[np.float64]:
    """XYZ (lux) of the direct sun on a plane facing it: the disc radiance times its solid angle.

    Examples
    --------
    >>> round(float(sun_normal_XYZ(2.0, 0.0)[1]))
    101684
    """
    return SUN_SOLID_ANGLE_SR * spectrum_to_XYZ(sun_spectral_radiance(turbidity, sun_zenith))


def sun_normal_illuminance(turbidity: ArrayLike, sun_zenith: ArrayLike) -> NDArray[np.float64]:
    """Direct-normal illuminance of the sun (lux) after the atmosphere at turbidity T.

    Examples
    --------
    >>> round(float(sun_normal_illuminance(3.0, np.radians(60.0))))
    66598
    """
    return sun_normal_XYZ(turbidity, sun_zenith)[..., 1]


def sun_colour(turbidity: ArrayLike, sun_zenith: ArrayLike, colourspace: str = "ITU-R BT.709") -> NDArray[np.float64]:
    """The direct sun's colour as linear RGB of ``colourspace``, brightest channel 1.

    XYZ -> RGB with the colourspace's matrix (:func:`core.io.images.rgb_to_XYZ_matrix`,
    no chromatic adaptation, as Blender converts the sky's XYZ). Negative
    channels (out of gamut) are clipped to 0.

    Examples
    --------
    >>> [round(float(v), 3) for v in sun_colour(3.0, np.radians(80.0))]
    [1.0, 0.584, 0.23]
    """
    from ..io.colour import rgb_to_XYZ_matrix

    rgb = sun_normal_XYZ(turbidity, sun_zenith) @ np.linalg.inv(rgb_to_XYZ_matrix(colourspace)).T
    rgb = np.clip(rgb, 0.0, None)
    colour: NDArray[np.float64] = rgb / np.max(rgb, axis=-1, keepdims=True)
    return colour


def hemisphere_illuminance(
    radiance: Callable[[NDArray[np.float64], NDArray[np.float64]], ArrayLike],
    n_zenith: int = SKY_QUADRATURE[0],
    n_azimuth: int = SKY_QUADRATURE[1],
) -> float:
    """Illuminance on a horizontal plane, the integral of L(theta, phi) cos(theta) over the upper hemisphere.

    Gauss-Legendre in mu = cos(theta) on [0, 1] times the midpoint rule in
    phi (exact for trigonometric polynomials below ``n_azimuth``), float64.

    Parameters
    ----------
    radiance : callable
        ``radiance(theta, phi)`` on broadcast arrays (zenith angle, azimuth; radians).

    Examples
    --------
    >>> round(hemisphere_illuminance(lambda t, p: np.ones_like(t * p)) / np.pi, 12)  # uniform: pi L
    1.0
    """
    x, w = np.polynomial.legendre.leggauss(int(n_zenith))  # type: ignore[no-untyped-call]  # numpy 1.26 leaves it unannotated
    mu, wmu = 0.5 * (x + 1.0), 0.5 * w
    phi = (np.arange(int(n_azimuth), dtype=np.float64) + 0.5) * (2.0 * np.pi / int(n_azimuth))
    L = np.asarray(radiance(np.arccos(mu)[:, None], phi[None, :]), dtype=np.float64)
    L = np.broadcast_to(L, (mu.size, phi.size))
    return float(np.sum((L * (mu * wmu)[:, None]).sum(axis=0)) * (2.0 * np.pi / int(n_azimuth)))


def _check_sky(turbidity: float, sun_zenith: float) -> None:
    """One-line refusals where the Preetham model has no daylight to integrate."""
    if not (np.isfinite(turbidity) and np.isfinite(sun_zenith)):
        raise KasumiInputError("turbidity and sun zenith must be finite numbers")
    v = validity(turbidity, sun_zenith)
    if not v.valid:
        raise KasumiEstimationError(v.reasons[0])


def sky_horizontal_illuminance(
    turbidity: float, sun_zenith: float, quadrature: tuple[int, int] = SKY_QUADRATURE
) -> float:
    """Illuminance (lux) of the Preetham sky on a horizontal plane, sun excluded.

    The model's luminance Y = Y_z F(theta, gamma) / F(0, theta_s) (kcd/m^2,
    :func:`core.sky.preetham.sky_xyY`) integrated by :func:`hemisphere_illuminance`.

    Raises
    ------
    KasumiEstimationError
        Where the model is invalid (sun below the horizon, T < 1.643, negative Y_z).

    Examples
    --------
    >>> round(sky_horizontal_illuminance(3.0, np.radians(30.0)))
    31531
    """
    T, sz = float(turbidity), float(sun_zenith)
    _check_sky(T, sz)
    return 1000.0 * hemisphere_illuminance(lambda t, p: sky_xyY(T, t, p, sz, 0.0)[..., 2], *quadrature)


def sun_sky_ratio(turbidity: float, sun_zenith: float) -> float:
    """The model's sun/sky illuminance ratio on a horizontal white plane, E_sun cos(theta_s) / E_sky.

    Examples
    --------
    >>> round(sun_sky_ratio(3.0, np.radians(30.0)), 3)
    2.405
    """
    T, sz = float(turbidity), float(sun_zenith)
    sky = sky_horizontal_illuminance(T, sz)
    return float(sun_normal_illuminance(T, sz)) * math.cos(sz) / sky


def blender_sun_direction(
    sun_zenith: float, sun_azimuth: float, north_offset: float = 0.0
) -> tuple[float, float, float]:
    """Unit vector towards the sun in Blender's world axes (+X east, +Y north, +Z up).

    ``sun_azimuth`` is from north towards east; ``north_offset`` turns the
    scene's north away from +Y towards +X, as the Sun Position add-on's
    North Offset does (scene azimuth = azimuth + north_offset).

    Examples
    --------
    >>> [round(v, 6) for v in blender_sun_direction(np.pi / 2, np.pi / 2)]  # east, on the horizon
    [1.0, 0.0, 0.0]
    """
    z, a = float(sun_zenith), float(sun_azimuth) + float(north_offset)
    return (math.sin(z) * math.sin(a), math.sin(z) * math.cos(a), math.cos(z))


@dataclass(frozen=True)
class BlenderLighting:
    """What Blender needs to light a scene like the model's sun and sky.

    Attributes
    ----------
    sun_direction : tuple
        Unit vector towards the sun (world axes); the lamp's local -Z points along minus this.
    lamp_strength : float
        Sun lamp strength, W/m^2 in Blender's units.
    lamp_colour : tuple
        Linear Rec.709 RGB of the lamp, brightest channel 1.
    lamp_angle : float
        The sun's angular diameter (radians), for the lamp's soft shadows.
    sky_turbidity : float
        The Sky Texture's turbidity (T clamped to :data:`BLENDER_SKY_TURBIDITY_RANGE`).
    sky_strength : float
        The world's Background strength: 1 unless T was clamped, then E_sky(T) / E_sky(T_sky).
    ratio : float
        The model's E_sun cos(theta_s) / E_sky on a horizontal plane.
    sun_illuminance_lux, sky_illuminance_lux : float
        Direct-normal sun and horizontal sky illuminance of the model at T.
    """

    sun_direction: tuple[float, float, float]
    lamp_strength: float
    lamp_colour: tuple[float, ...]
    lamp_angle: float
    sky_turbidity: float
    sky_strength: float
    ratio: float
    sun_illuminance_lux: float
    sky_illuminance_lux: float


def _luminance(rgb: ArrayLike, colourspace: str) -> float:
    from ..io.colour import rgb_to_XYZ_matrix

    return float(rgb_to_XYZ_matrix(colourspace)[1] @ np.asarray(rgb, dtype=np.float64))


def blender_lighting(
    turbidity: float,
    sun_zenith: float,
    sun_azimuth: float,
    north_offset: float = 0.0,
    colourspace: str = "ITU-R BT.709",
) -> BlenderLighting:
    """Sun lamp and Preetham Sky Texture settings with the model's sun/sky ratio at T.

    Both use Blender's sky scale (:data:`BLENDER_RENDER_UNITS_PER_LUX`): the
    lamp's luminous irradiance is E_sun x that scale, the sky's is E_sky x
    that scale (Background strength 1). Above T = 10, which Blender's Sky
    Texture refuses, the sky is T = 10 scaled to the model's E_sky(T).

    Raises
    ------
    KasumiEstimationError
        Where the model is invalid for this T and sun.

    Examples
    --------
    >>> b = blender_lighting(3.0, np.radians(30.0), np.radians(135.0))
    >>> round(b.lamp_strength, 3), round(b.ratio, 3), b.sky_strength
    (6.082, 2.405, 1.0)
    """
    T, sz = float(turbidity), float(sun_zenith)
    sky = sky_horizontal_illuminance(T, sz)
    sun = float(sun_normal_illuminance(T, sz))
    lo, hi = BLENDER_SKY_TURBIDITY_RANGE
    t_sky = min(max(T, lo), hi)
    strength = 1.0 if t_sky == T else sky / sky_horizontal_illuminance(t_sky, sz)
    colour = sun_colour(T, sz, colourspace)
    lamp = BLENDER_RENDER_UNITS_PER_LUX * sun / _luminance(colour, colourspace)
    return BlenderLighting(
        blender_sun_direction(sz, sun_azimuth, north_offset),
        float(lamp),
        tuple(float(c) for c in colour),
        2.0 * SUN_ANGULAR_RADIUS,
        t_sky,
        float(strength),
        sun * math.cos(sz) / sky,
        sun,
        sky,
    )


ISO_SATURATION_CONSTANT: float = 78.0
"""ISO 12232 saturation-based speed: S_sat = 78 / H_sat, H_sat the focal-plane exposure (lx s) that clips."""

LENS_TRANSMISSION_Q: float = 0.65
"""ISO 12232's standard q = (pi/4) T v cos^4: focal-plane illuminance = q L / N^2 for scene luminance L."""


def saturation_luminance(exposure_time_s: float, f_number: float, iso: float) -> float:
    """Scene luminance (cd/m^2) that just saturates a camera at this exposure (ISO 12232, saturation speed).

    H = q L t / N^2 and S = 78 / H_sat give L_sat = 78 N^2 / (q S t).

    >>> round(saturation_luminance(1 / 250, 8.0, 100), 1)  # a sunny-day exposure
    19200.0
    """
    t, n, s = float(exposure_time_s), float(f_number), float(iso)
    if not (t > 0 and n > 0 and s > 0 and math.isfinite(t * n * s)):
        raise KasumiInputError(f"exposure {t:g} s, f/{n:g}, ISO {s:g}: all three must be positive numbers")
    return ISO_SATURATION_CONSTANT * n * n / (LENS_TRANSMISSION_Q * s * t)


def plate_light_scale(exposure_time_s: float, f_number: float, iso: float) -> float:
    """Factor on the model's lamp and sky strengths that renders the CG at the plate's exposure.

    A photo decoded to linear values with 1 at saturation shows luminance L
    as L / L_sat; Blender's Preetham scale shows it as
    L x :data:`BLENDER_RENDER_UNITS_PER_LUX` (per cd/m^2, as per lux). The
    factor is the ratio, 1 / (L_sat x that scale); the sun/sky ratio is kept.

    >>> round(plate_light_scale(1 / 250, 8.0, 100), 3)
    0.868
    """
    return 1.0 / (saturation_luminance(exposure_time_s, f_number, iso) * BLENDER_RENDER_UNITS_PER_LUX)


def lamp_strength_for_sky(ratio: float, sun_zenith: float, sky_irradiance: float, colour_luminance: float) -> float:
    """Lamp strength S with S Y_c cos(theta_s) / E_world = ``ratio``.

    ``sky_irradiance`` is the world's luminous irradiance on a horizontal plane
    in render units (e.g. :func:`equirect_horizontal_irradiance` of an HDRI),
    ``colour_luminance`` the luminance Y_c of the lamp's colour.

    Examples
    --------
    >>> round(lamp_strength_for_sky(4.0, np.radians(60.0), 0.5, 1.0), 6)
    4.0
    """
    c = math.cos(float(sun_zenith))
    if not (c > 1e-6 and colour_luminance > 0.0 and sky_irradiance > 0.0 and math.isfinite(ratio)):
        raise KasumiEstimationError("no lamp strength: the sun is on or below the horizon, or the world is black")
    return float(ratio) * float(sky_irradiance) / (float(colour_luminance) * c)


def equirect_horizontal_irradiance(
    luminance: ArrayLike,
    north_offset: float = 0.0,
    sun: tuple[float, float] | None = None,
    cone: float = math.radians(3.0),
) -> tuple[float, float]:
    """Horizontal irradiance of an equirectangular world image, and the part of it near the sun.

    Parameters
    ----------
    luminance : ndarray, (H, W)
        Radiance (or luminance) per pixel, row 0 at the top (the zenith),
        Blender's Environment Texture layout (:class:`core.fisheye.equirect.EquirectCamera`).
    north_offset : float
        Radians: the world azimuth of the image's north column (a Mapping node's Z rotation,
        :func:`core.fisheye.equirect.north_offset_of_mapping`).
    sun : (zenith, azimuth) or None
        World direction of the sun (radians); pixels within ``cone`` of it are summed apart.
    cone : float
        Radius of that cone (radians).

    Returns
    -------
    (total, near_sun) : tuple of float
        Sum of L cos(theta) d_omega over the upper hemisphere; its share within the cone.

    Examples
    --------
    >>> E, near = equirect_horizontal_irradiance(np.ones((64, 128)))
    >>> round(E / np.pi, 3), near
    (1.0, 0.0)
    """
    from ..fisheye.equirect import EquirectCamera
    from .preetham import angle_between

    L = np.asarray(luminance, dtype=np.float64)
    cam = EquirectCamera(L.shape[1], L.shape[0], north_offset_deg=math.degrees(north_offset))
    yy, xx = np.mgrid[0 : L.shape[0], 0 : L.shape[1]].astype(np.float64)
    zen, az, _ = cam.pixel_to_direction(xx, yy)
    s = cam.pixel_scale()
    # exact solid angle of each pixel row (a band between two zenith angles), times its cos-weighted mean
    top, bottom = np.clip(yy * s, 0, np.pi / 2), np.clip((yy + 1) * s, 0, np.pi / 2)
    weight = 0.5 * (np.sin(bottom) ** 2 - np.sin(top) ** 2) * s  # integral of cos sin d_theta, times d_phi
    contrib = L * weight
    near = 0.0
    if sun is not None:
        near = float(contrib[angle_between(zen, az, float(sun[0]), float(sun[1])) <= cone].sum())
    return float(contrib.sum()), near
