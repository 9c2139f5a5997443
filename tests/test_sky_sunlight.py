"""Preetham's sun model, the sky's horizontal illuminance, their ratio and the Blender settings (core.sky.sunlight).

Every formula is checked against a value it was not computed from: colour-science's CIE 1931 table and
Bodhaine's Rayleigh optical depth, Kasten & Young's air mass and an exponential spherical atmosphere,
Preetham's own definition of turbidity, the ozone cross-section, the luminous solar constant, closed-form
hemisphere integrals and an adaptive quadrature of a plain-math sky, and the Sun Position add-on's
direction convention.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from core.errors import KasumiError, KasumiEstimationError
from core.sky import _sun_tables as tables
from core.sky import preetham as P
from core.sky import sunlight as S

RAD = math.radians


# ------------------------------------------------------------------ tables
def test_cmfs_are_colour_sciences_cie_1931_table():
    from core.colour_tables import import_colour

    cmfs = import_colour().MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    ours = np.array(tables.CIE_1931_CMFS)
    np.testing.assert_array_equal(ours[:, 0], S.WAVELENGTHS_NM)
    np.testing.assert_allclose(ours[:, 1:], cmfs[S.WAVELENGTHS_NM], rtol=1e-8, atol=1e-12)


def test_extraterrestrial_illuminance_is_the_luminous_solar_constant():
    """683 lm/W x Omega_sun x the table's radiance: within 5 % of 133.8 klx (Darula, Kittler & Gueymard 2005)."""
    e0 = S.SUN_SOLID_ANGLE_SR * S.spectrum_to_XYZ(np.array(tables.SOLAR_RADIANCE))[1]
    print(f"extraterrestrial solar illuminance of the table: {e0:.0f} lx")
    assert e0 == pytest.approx(133.8e3, rel=0.05)
    assert pytest.approx(6.794e-5, rel=1e-3) == S.SUN_SOLID_ANGLE_SR
    assert math.degrees(S.SUN_ANGULAR_RADIUS) == pytest.approx(0.2665, abs=1e-3)


# ---------------------------------------------------------------- air mass
def _air_mass_exponential_atmosphere(zenith, radius_km=6371.0, scale_km=8.0):
    """Slant over vertical column of an exponential atmosphere on a sphere (no refraction), by quadrature."""
    s2 = (radius_km * math.sin(zenith)) ** 2

    def integrand(h):
        return math.exp(-h / scale_km) * (radius_km + h) / math.sqrt((radius_km + h) ** 2 - s2)

    return integrate.quad(integrand, 0.0, 25 * scale_km, epsabs=0, epsrel=1e-10, limit=200)[0] / scale_km


@pytest.mark.parametrize("zenith_deg,tol", [(0, 1e-3), (30, 1e-3), (60, 2e-3), (70, 3e-3), (80, 7e-3), (85, 0.02)])
def test_air_mass_against_a_spherical_atmosphere(zenith_deg, tol):
    assert float(S.relative_air_mass(RAD(zenith_deg))) == pytest.approx(
        _air_mass_exponential_atmosphere(RAD(zenith_deg)), rel=tol
    )


@pytest.mark.parametrize("zenith_deg", [0, 20, 45, 60, 75, 80, 85, 88])
def test_air_mass_against_kasten_young_1989(zenith_deg):
    """Kasten & Young's later fit, m = 1 / (cos z + 0.50572 (96.07995 - z)^-1.6364): within 0.7 % to 88 deg."""
    ky = 1.0 / (math.cos(RAD(zenith_deg)) + 0.50572 * (96.07995 - zenith_deg) ** -1.6364)
    assert float(S.relative_air_mass(RAD(zenith_deg))) == pytest.approx(ky, rel=7e-3)


def test_air_mass_outside_the_sky_is_nan():
    assert np.isnan(S.relative_air_mass(RAD(90.5)))
    assert np.isnan(S.relative_air_mass(-0.1))
    assert float(S.relative_air_mass(RAD(90.0))) == pytest.approx(36.51, abs=0.01)


# -------------------------------------------------------- transmittances
@pytest.mark.parametrize("wavelength_nm", [400.0, 450.0, 500.0, 550.0, 600.0, 650.0, 700.0, 750.0])
def test_rayleigh_optical_depth_against_bodhaine_1999(wavelength_nm):
    """-ln tau_R at m = 1 against colour-science's Bodhaine et al. (1999) optical depth: within 4 %."""
    from core.colour_tables import import_colour

    ref = float(import_colour().phenomena.rayleigh_optical_depth(wavelength_nm * 1e-7))
    ours = -math.log(float(S.rayleigh_transmittance(wavelength_nm, 1.0)))
    assert ours == pytest.approx(ref, rel=0.04)


@pytest.mark.parametrize("T", [1.7, 2.0, 3.0, 5.0, 10.0, 20.0])
def test_beta_is_preethams_definition_of_turbidity(T):
    """T = (t_m + t_h) / t_m (Preetham A.1): the optical thickness of molecules and haze over molecules at 550 nm."""
    tau_r = -math.log(float(S.rayleigh_transmittance(550.0, 1.0)))
    tau_h = -math.log(float(S.aerosol_transmittance(550.0, T, 1.0)))
    assert (tau_r + tau_h) / tau_r == pytest.approx(T, rel=0.01)


def test_angstrom_law_at_one_micrometre():
    for T in (2.0, 7.0):
        tau = -math.log(float(S.aerosol_transmittance(1000.0, T, 1.0)))
        assert tau == pytest.approx(0.04608 * T - 0.04586, abs=1e-4)


def test_ozone_chappuis_band_against_its_cross_section():
    """k_o peaks in the Chappuis band near 600 nm; sigma ~ 5.1e-21 cm^2 there (Burrows 1999, Serdyuchenko 2014)
    times Loschmidt's 2.687e19 cm^-3 is 0.137 per atm-cm: the table is within 10 %."""
    wl = np.arange(500.0, 700.0, 1.0)
    k = -np.log(S.ozone_transmittance(wl, 1.0, thickness_cm=1.0))
    assert 595.0 <= wl[np.argmax(k)] <= 610.0
    assert float(k.max()) == pytest.approx(5.1e-21 * 2.687e19, rel=0.10)
    assert float(S.ozone_transmittance(600.0, 2.0)) == pytest.approx(math.exp(-2 * 0.125 * 0.35), rel=1e-12)


def test_gas_and_water_bands_only_where_iqbal_puts_them():
    wl = S.WAVELENGTHS_NM
    np.testing.assert_array_equal(S.mixed_gas_transmittance(wl[wl < 759], 5.0), 1.0)
    np.testing.assert_array_equal(S.water_vapour_transmittance(wl[wl < 689], 5.0), 1.0)
    # Leckner's forms evaluated by hand at the band centres (k_g = 3 at 760 nm, k_wa = 1 at 720 nm, w = 2 cm)
    assert float(S.mixed_gas_transmittance(760.0, 2.0)) == pytest.approx(math.exp(-1.41 * 6 / (1 + 118.93 * 6) ** 0.45))
    assert float(S.water_vapour_transmittance(720.0, 2.0)) == pytest.approx(
        math.exp(-0.2385 * 4 / (1 + 20.07 * 4) ** 0.45)
    )


def test_transmittance_is_the_product_of_its_factors():
    wl, T, z = 610.0, 4.0, RAD(50.0)
    m = float(S.relative_air_mass(z))
    expected = (
        S.rayleigh_transmittance(wl, m)
        * S.aerosol_transmittance(wl, T, m)
        * S.ozone_transmittance(wl, m)
        * S.mixed_gas_transmittance(wl, m)
        * S.water_vapour_transmittance(wl, m)
    )
    assert float(S.sun_transmittance(wl, T, z)) == pytest.approx(float(expected), rel=1e-14)


@settings(max_examples=60, deadline=None)
@given(
    T=st.floats(1.0, 20.0),
    z=st.floats(0.0, RAD(89.0)),
    dT=st.floats(0.05, 5.0),
    dz=st.floats(RAD(0.5), RAD(20.0)),
    wl=st.sampled_from(list(S.WAVELENGTHS_NM)),
)
def test_transmittance_in_unit_interval_and_decreasing(T, z, dT, dz, wl):
    t = float(S.sun_transmittance(wl, T, z))
    assert 0.0 < t <= 1.0
    assert float(S.sun_transmittance(wl, T + dT, z)) < t
    assert float(S.sun_transmittance(wl, T, min(z + dz, RAD(90.0)))) < t


# ------------------------------------------------------------ sun light
@pytest.mark.parametrize("T", [2.0, 3.0, 5.0, 10.0])
@pytest.mark.parametrize("zenith_deg", [0.0, 30.0, 45.0, 60.0])
def test_direct_illuminance_against_the_luminous_extinction_law(T, zenith_deg):
    """Broadband E_v = E_v0 exp(-a_v m T) with the Rayleigh luminous extinction a_v = 1 / (9.9 + 0.043 m)
    (Kittler; CIE 110): within 6 % of the spectral model for m <= 2 (it has no ozone, no reddening)."""
    e0 = S.SUN_SOLID_ANGLE_SR * S.spectrum_to_XYZ(np.array(tables.SOLAR_RADIANCE))[1]
    m = float(S.relative_air_mass(RAD(zenith_deg)))
    ref = e0 * math.exp(-m * T / (9.9 + 0.043 * m))
    assert float(S.sun_normal_illuminance(T, RAD(zenith_deg))) == pytest.approx(ref, rel=0.06)


def test_sun_reddens_with_air_mass_and_haze():
    high, low = S.sun_colour(3.0, RAD(20.0)), S.sun_colour(3.0, RAD(80.0))
    assert high[0] == 1.0 and low[0] == 1.0  # red is the brightest channel of the direct sun
    assert low[2] < high[2] and low[1] < high[1]
    assert S.sun_colour(8.0, RAD(60.0))[2] < S.sun_colour(2.0, RAD(60.0))[2]
    XYZ = S.sun_normal_XYZ(2.0, RAD(30.0))
    x, y = XYZ[0] / XYZ.sum(), XYZ[1] / XYZ.sum()
    assert 0.32 < x < 0.36 and 0.32 < y < 0.36  # a high clear-sky sun is near white (D50 .. D65 chromaticities)


# ------------------------------------------------------------- sky light
@pytest.mark.parametrize(
    "radiance,exact",
    [
        (lambda t, p: np.ones_like(t * p), math.pi),  # uniform sky: pi L
        (lambda t, p: np.cos(t) + 0 * p, 2 * math.pi / 3),  # L cos(theta)
        (lambda t, p: np.cos(t) ** 4 + 0 * p, 2 * math.pi / 6),  # L cos^n: 2 pi / (n + 2)
        (lambda t, p: 1.0 + np.cos(p) * np.sin(t), math.pi),  # azimuthal harmonics vanish
        (lambda t, p: np.sin(t) ** 2 + 0 * p, math.pi / 2),  # int (1 - mu^2) mu d mu = 1/4
    ],
)
def test_hemisphere_illuminance_closed_forms(radiance, exact):
    assert S.hemisphere_illuminance(radiance) == pytest.approx(exact, rel=1e-12)


def _plain_luminance(T, theta, gamma, sun_zenith):
    """Y (kcd/m^2) from Preetham's Appendix A.2 with math only: Y_z F(theta, gamma) / F(0, theta_s)."""
    A, B, C, D, E = (a * T + b for a, b in P.PEREZ_COEFFICIENTS["Y"])

    def F(t, g):
        t = min(t, math.pi / 2 - 0.001)
        return (1 + A * math.exp(B / math.cos(t))) * (1 + C * math.exp(D * g) + E * math.cos(g) ** 2)

    chi = (4 / 9 - T / 120) * (math.pi - 2 * sun_zenith)
    Yz = (4.0453 * T - 4.9710) * math.tan(chi) - 0.2155 * T + 2.4192
    return Yz * F(theta, gamma) / F(0.0, sun_zenith)


def _slow_sky_illuminance(T, sz):
    """Adaptive quadrature (scipy dblquad) of Y cos(theta) sin(theta) over half the sky, doubled (symmetry)."""

    def f(theta, phi):
        c = math.sin(theta) * math.sin(sz) * math.cos(phi) + math.cos(theta) * math.cos(sz)
        return _plain_luminance(T, theta, math.acos(max(-1.0, min(1.0, c))), sz) * math.cos(theta) * math.sin(theta)

    val, _ = integrate.dblquad(f, 0.0, math.pi, 0.0, math.pi / 2, epsabs=0, epsrel=1e-9)
    return 2000.0 * val


@pytest.mark.parametrize("T,zenith_deg", [(2.0, 0.0), (3.0, 30.0), (6.0, 60.0), (12.0, 80.0), (1.8, 85.0)])
def test_sky_illuminance_against_an_adaptive_quadrature(T, zenith_deg):
    ref = _slow_sky_illuminance(T, RAD(zenith_deg))
    ours = S.sky_horizontal_illuminance(T, RAD(zenith_deg))
    print(f"T={T} sun zenith {zenith_deg}: E_sky = {ours:.1f} lx, adaptive {ref:.1f} lx, rel {ours / ref - 1:.1e}")
    assert ours == pytest.approx(ref, rel=1e-5)


def test_sky_illuminance_scales_with_the_zenith_luminance():
    """A Y_z-normalised sky: E / Y_z is the integral of F / F(0, theta_s), independent of Y_z's formula."""
    T, sz = 4.0, RAD(40.0)
    c = P.perez_coefficients(T)["Y"]
    shape = S.hemisphere_illuminance(
        lambda t, p: P.perez_function(t, P.angle_between(t, p, sz, 0.0), c) / P.perez_function(0.0, sz, c)
    )
    assert S.sky_horizontal_illuminance(T, sz) == pytest.approx(
        1000 * float(P.zenith_luminance(T, sz)) * shape, rel=1e-12
    )


@settings(max_examples=40, deadline=None)
@given(T=st.floats(1.7, 20.0), z=st.floats(0.0, RAD(85.0)))
def test_ratio_finite_and_positive(T, z):
    r = S.sun_sky_ratio(T, z)
    assert math.isfinite(r) and r > 0.0


def test_ratio_falls_with_haze_and_low_sun():
    assert S.sun_sky_ratio(2.0, RAD(30.0)) > S.sun_sky_ratio(6.0, RAD(30.0)) > S.sun_sky_ratio(15.0, RAD(30.0))
    assert S.sun_sky_ratio(3.0, RAD(20.0)) > S.sun_sky_ratio(3.0, RAD(60.0)) > S.sun_sky_ratio(3.0, RAD(80.0))


@pytest.mark.parametrize(
    "T,zenith_deg,why",
    [(3.0, 91.0, "below the horizon"), (1.5, 30.0, "negative sky"), (20.0, 89.9, "zenith luminance is negative")],
)
def test_invalid_sky_is_one_line_error(T, zenith_deg, why):
    with pytest.raises(KasumiEstimationError) as exc:
        S.sun_sky_ratio(T, RAD(zenith_deg))
    assert why in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(KasumiError):
        S.blender_lighting(T, RAD(zenith_deg), 0.0)


# ------------------------------------------------------------------ Blender
def _sun_position_vector(azimuth, elevation):
    """The Sun Position add-on's get_sun_vector (sun_calc.py): phi = -azimuth, theta = pi/2 - elevation."""
    phi, theta = -azimuth, math.pi / 2 - elevation
    return (math.sin(phi) * math.sin(-theta), math.sin(theta) * math.cos(phi), math.cos(theta))


@settings(max_examples=50, deadline=None)
@given(z=st.floats(0.0, math.pi / 2), a=st.floats(0.0, 2 * math.pi), north=st.floats(-math.pi, math.pi))
def test_direction_matches_the_sun_position_add_on(z, a, north):
    d = S.blender_sun_direction(z, a, north)
    assert math.fsum(v * v for v in d) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(d, _sun_position_vector(a + north, math.pi / 2 - z), atol=1e-12)


def test_direction_axes():
    np.testing.assert_allclose(S.blender_sun_direction(RAD(90), 0.0), (0, 1, 0), atol=1e-15)  # north = +Y
    np.testing.assert_allclose(S.blender_sun_direction(RAD(90), RAD(90)), (1, 0, 0), atol=1e-15)  # east = +X
    np.testing.assert_allclose(S.blender_sun_direction(0.0, 1.0), (0, 0, 1), atol=1e-15)


@pytest.mark.parametrize("T,zenith_deg", [(2.5, 25.0), (4.0, 55.0), (9.0, 75.0)])
def test_lighting_gives_the_model_ratio_in_blender_units(T, zenith_deg):
    from core.io import rgb_to_XYZ_matrix

    b = S.blender_lighting(T, RAD(zenith_deg), RAD(200.0))
    y_c = float(rgb_to_XYZ_matrix("ITU-R BT.709")[1] @ np.array(b.lamp_colour))
    lamp_h = b.lamp_strength * y_c * math.cos(RAD(zenith_deg))
    sky_h = (
        P.BLENDER_LUMINANCE_SCALE
        * b.sky_strength
        * S.sky_horizontal_illuminance(b.sky_turbidity, RAD(zenith_deg))
        / 1000
    )
    assert lamp_h / sky_h == pytest.approx(S.sun_sky_ratio(T, RAD(zenith_deg)), rel=1e-9)
    assert b.sky_turbidity == T and b.sky_strength == 1.0 and max(b.lamp_colour) == 1.0
    assert b.lamp_angle == pytest.approx(RAD(0.533), rel=2e-3)


def test_lighting_above_blenders_turbidity_limit():
    """Blender's Sky Texture stops at T = 10: the world is T = 10 scaled to the model's E_sky(T)."""
    T, sz = 14.0, RAD(35.0)
    b = S.blender_lighting(T, sz, 0.0)
    assert b.sky_turbidity == 10.0
    assert b.sky_strength == pytest.approx(S.sky_horizontal_illuminance(T, sz) / S.sky_horizontal_illuminance(10.0, sz))
    sky_h = P.BLENDER_LUMINANCE_SCALE * b.sky_strength * S.sky_horizontal_illuminance(10.0, sz) / 1000
    assert sky_h == pytest.approx(S.BLENDER_RENDER_UNITS_PER_LUX * b.sky_illuminance_lux, rel=1e-12)


def test_lamp_strength_for_an_hdri_sky():
    s = S.lamp_strength_for_sky(3.0, RAD(60.0), 2.0, 0.8)
    assert s * 0.8 * 0.5 / 2.0 == pytest.approx(3.0)
    with pytest.raises(KasumiEstimationError):
        S.lamp_strength_for_sky(3.0, RAD(90.0), 2.0, 0.8)


def test_equirect_irradiance_closed_forms():
    h, w = 90, 180
    zen = (np.arange(h) + 0.5) * (math.pi / h)
    E, _ = S.equirect_horizontal_irradiance(np.ones((h, w)))
    assert pytest.approx(math.pi, rel=1e-12) == E  # uniform upper hemisphere; the lower half is ignored
    # L = cos(theta) per row centre: the row sums of cos x band weight approach 2 pi / 3
    E2, _ = S.equirect_horizontal_irradiance(np.repeat(np.clip(np.cos(zen), 0, None)[:, None], w, axis=1))
    assert pytest.approx(2 * math.pi / 3, rel=1e-3) == E2


def test_equirect_sun_cone_and_north_offset():
    from core.fisheye.equirect import EquirectCamera

    h, w = 256, 512
    img = np.full((h, w), 0.1)
    cam = EquirectCamera(w, h, north_offset_deg=30.0)
    x, y = cam.direction_to_pixel(RAD(40.0), RAD(100.0))
    img[int(round(float(y))), int(round(float(x)))] = 500.0
    total, near = S.equirect_horizontal_irradiance(img, north_offset=RAD(30.0), sun=(RAD(40.0), RAD(100.0)))
    base, base_near = S.equirect_horizontal_irradiance(
        np.full((h, w), 0.1), north_offset=RAD(30.0), sun=(RAD(40.0), RAD(100.0))
    )
    assert near - base_near == pytest.approx(total - base, rel=1e-9) and total > base  # the bright pixel is in the cone
    assert base_near == pytest.approx(0.1 * math.pi * math.sin(RAD(3.0)) ** 2 * math.cos(RAD(40.0)), rel=0.05)
    _, missed = S.equirect_horizontal_irradiance(img, north_offset=0.0, sun=(RAD(40.0), RAD(100.0)))
    assert missed < 1.2 * base_near  # a wrong north puts it 30 deg away, outside the cone
