"""The fit: Eq. 1 residuals, LM with coarse scan, guards, RANSAC, sampling."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from core.errors import KasumiError, KasumiEstimationError
from core.estimation import EstimateOptions, estimate_turbidity
from core.estimation.fit import chroma_model, fit_lm, log_luminance_model, projected_residual, ransac
from core.estimation.sampling import dome_directions, patch_half_size
from core.fisheye import FisheyeCamera
from core.io import rgb_to_XYZ_matrix
from core.sky import angle_between, render_fisheye_sky, sky_xyY, valid_turbidity_range

XYZ_TO_RGB = np.linalg.inv(rgb_to_XYZ_matrix("sRGB"))


RAD80, RAD10 = np.radians(80), np.radians(10)


def geometry(n, sun_zenith, sun_azimuth=0.3, max_zenith=RAD80, seed=0, min_gamma=RAD10):
    z, a = dome_directions(n, max_zenith, seed)
    g = angle_between(z, a, sun_zenith, sun_azimuth)
    keep = g > min_gamma
    return z[keep], a[keep], g[keep]


def test_dome_directions_cover_cap_uniformly():
    z, a = dome_directions(4000, np.radians(60), seed=3)
    assert z.max() <= np.radians(60) + 1e-12
    # equal solid angle: half the points above the cap's half-area zenith
    half = math.acos(1 - (1 - math.cos(math.radians(60))) / 2)
    assert abs(np.mean(z < half) - 0.5) < 0.01
    assert abs(np.mean(a < np.pi) - 0.5) < 0.02


def test_patch_half_size_scales_with_image():
    assert patch_half_size(192, 600) == 0
    assert patch_half_size(1024, 600) == 2
    assert patch_half_size(4096, 600) == 8


def test_chroma_model_matches_xyY_through_colour_science():
    import colour

    T, sz = 3.5, math.radians(35)
    z, a, g = geometry(50, sz)
    xyY = sky_xyY(T, z, a, sz, 0.3)
    rgb = colour.XYZ_to_RGB(
        colour.xyY_to_XYZ(xyY), colour.RGB_COLOURSPACES["sRGB"], chromatic_adaptation_transform=None
    )
    ref = np.stack([np.log(rgb[:, 0] / rgb[:, 1]), np.log(rgb[:, 2] / rgb[:, 1])], axis=1)
    np.testing.assert_allclose(chroma_model(T, z, g, sz, XYZ_TO_RGB), ref, atol=2e-4)


def test_chroma_model_nan_out_of_gamut():
    z, _a, g = geometry(200, math.radians(30))
    c = chroma_model(20.0, z, g, math.radians(30), XYZ_TO_RGB)
    assert np.isnan(c).any()  # T = 20: the model's sky colour leaves the gamut


def test_projected_residual_is_exposure_free():
    z, _a, g = geometry(100, 0.7)
    l = log_luminance_model(4.0, z, g)
    np.testing.assert_allclose(projected_residual(4.0, l + 3.0, z, g), 0.0, atol=1e-12)
    assert np.abs(projected_residual(5.0, l, z, g)).max() > 1e-3


def test_fit_escapes_non_monotone_minimum():
    """Sun at 70 deg: T = 3 and T ~ 13.5 give similar ratios (background.md);
    the coarse scan starts LM in the right basin."""
    sz = math.radians(70)
    z, _a, g = geometry(500, sz)
    l = log_luminance_model(3.0, z, g)
    f = fit_lm(l, z, g, 1.65, 20.0)
    assert f.turbidity == pytest.approx(3.0, abs=1e-6)


def test_fit_reports_lower_bound_below_validity():
    """A sky 'clearer' than the model can represent (its ratios extrapolate
    past T = 1.65, where the Perez Y factor turns negative): the fit stops at
    the bound and says so instead of fitting garbage."""
    z, _a, g = geometry(300, 0.6)
    m0, m1 = log_luminance_model(1.65, z, g), log_luminance_model(1.9, z, g)
    l = m0 + 0.5 * (m0 - m1)
    f = fit_lm(l, z, g, 1.65, 20.0)
    assert f.at_bound == "lower" and f.turbidity == 1.65


@settings(max_examples=80, deadline=None)
@given(
    T=st.floats(1.0, 20.0),
    sun_zen=st.floats(0.0, math.radians(90.0)),
    max_zen=st.floats(math.radians(30), math.radians(90.0)),
    noise=st.sampled_from([0.0, 0.01]),
    seed=st.integers(0, 1000),
)
def test_property_fit_recovers_T_and_guards_hold(T, sun_zen, max_zen, noise, seed):
    rng = np.random.default_rng(seed)
    z, _a, g = geometry(400, sun_zen, max_zenith=max_zen, seed=seed + 1, min_gamma=0.0)
    rngT = valid_turbidity_range(sun_zen)
    assert rngT is not None
    lo, hi = rngT
    l = log_luminance_model(T, z, g) + noise * rng.standard_normal(len(z))
    f = fit_lm(l, z, g, lo, hi, blocks=rng.integers(0, 8, len(z)))
    vals = [f.turbidity, f.sigma, f.residual_rms, f.sigma_gauss_newton]
    assert all(math.isfinite(v) for v in vals)
    assert lo <= f.turbidity <= hi  # the guard: never a T where the model is invalid
    if lo + 0.01 <= T <= hi - 0.01 and noise == 0.0:
        assert f.turbidity == pytest.approx(T, rel=1e-4, abs=1e-4)
    if noise and lo <= T <= hi:
        assert abs(f.turbidity - T) <= max(5 * f.sigma, 0.02)  # the 1-sigma is honest


def test_ransac_rejects_bright_outliers():
    rng = np.random.default_rng(5)
    sz = math.radians(45)
    z, _a, g = geometry(600, sz)
    T = 2.6
    l = log_luminance_model(T, z, g) + 0.005 * rng.standard_normal(len(z))
    c = chroma_model(T, z, g, sz, XYZ_TO_RGB) + np.array([0.1, -0.2])  # any white balance
    bad = rng.random(len(z)) < 0.4
    l[bad] += np.log(rng.uniform(1.5, 3.0, bad.sum()))
    c[bad] = np.array([0.0, 0.0])  # neutral cloud colour
    r = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB, seed=1)
    assert r.fit.turbidity == pytest.approx(T, abs=0.01)
    assert np.mean(~r.inliers[bad]) > 0.97 and np.mean(r.inliers[~bad]) > 0.9
    assert r.iterations < 1000  # stopped adaptively


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    T=st.floats(1.7, 12.0),
    sun_zen=st.floats(0.0, 85.0),
    sun_az=st.floats(0.0, 360.0),
    north=st.sampled_from([0.0, 90.0, 180.0]),
    mirror=st.booleans(),
)
def test_property_end_to_end_on_model_skies(T, sun_zen, sun_az, north, mirror):
    rng = valid_turbidity_range(math.radians(sun_zen))
    assume(rng[0] + 0.05 <= T <= rng[1] - 0.05)
    cam = FisheyeCamera.centered(160, 160, north_offset_deg=north, mirror=mirror)
    img = render_fisheye_sky(cam, T, math.radians(sun_zen), math.radians(sun_az), luminance_scale=0.06)
    o = EstimateOptions(
        sun_zenith_deg=sun_zen,
        sun_azimuth_deg=sun_az,
        north_offset_deg=north,
        mirror=mirror,
        center=(cam.cx, cam.cy),
        radius=cam.radius,
    )
    try:
        r = estimate_turbidity(img, o)
    except KasumiEstimationError as exc:
        # only a sun so high that its aureole covers the dome may leave too little sky
        pytest.fail(f"refused a clean model sky: {exc}")
    for k in ("turbidity", "turbidity_sigma", "residual_rms", "inlier_fraction"):
        assert math.isfinite(r[k])
    assert abs(r["turbidity"] - T) <= max(0.01 * T, 3 * r["turbidity_sigma"])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["noise", "gradient", "spots", "model+junk"]),
    seed=st.integers(0, 10_000),
    sun_zen=st.floats(0.0, 89.0),
    scale=st.sampled_from([1e-6, 1.0, 1e4]),
)
def test_property_any_image_gives_answer_or_kasumi_error(kind, seed, sun_zen, scale):
    """Whatever the pixels, the result is finite or a one-line Kasumi error."""
    rng = np.random.default_rng(seed)
    n = 96
    cam = FisheyeCamera.centered(n, n)
    if kind == "noise":
        img = rng.random((n, n, 3))
    elif kind == "gradient":
        yy, xx = np.mgrid[0:n, 0:n] / n
        img = np.stack([xx, yy, xx * yy], axis=-1) + 0.01
    elif kind == "spots":
        img = np.zeros((n, n, 3))
        img[rng.integers(0, n, 40), rng.integers(0, n, 40)] = rng.random((40, 3)) * 10
    else:
        img = render_fisheye_sky(cam, float(rng.uniform(1.7, 10)), math.radians(sun_zen), 1.0).astype(np.float64)
        m = rng.random((n, n)) < 0.3
        img[m] = rng.random((int(m.sum()), 3)) * img.max() * 3
    img = (img * scale).astype(np.float32)
    opts = EstimateOptions(sun_zenith_deg=sun_zen, sun_azimuth_deg=57.0, center=(cam.cx, cam.cy), radius=cam.radius)
    try:
        r = estimate_turbidity(img, opts)
    except KasumiError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    for k in ("turbidity", "turbidity_sigma", "residual_rms", "inlier_fraction", "sun_zenith_deg"):
        assert math.isfinite(r[k]), (k, r[k])
    lo, hi = r["turbidity_range"]
    assert lo <= r["turbidity"] <= hi


def test_ransac_without_uncertainty_then_completed_is_the_full_fit():
    """An ensemble member is fitted without its jackknife and split-half sigma
    (``uncertainty=False``); completing it (:func:`complete_uncertainty`) gives exactly the fit the
    full search gives, and the skipped search already has the same T and inliers."""
    from core.estimation.fit import complete_uncertainty

    rng = np.random.default_rng(11)
    sz = math.radians(40)
    z, a, g = geometry(800, sz)
    l = log_luminance_model(3.1, z, g) + 0.01 * rng.standard_normal(len(z))
    c = chroma_model(3.1, z, g, sz, XYZ_TO_RGB)
    bad = rng.random(len(z)) < 0.3
    l[bad] += np.log(rng.uniform(1.5, 3.0, bad.sum()))
    blocks = (np.degrees(a) // 45).astype(int) + 8 * (z > 0.7)
    full = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB, blocks=blocks)
    quick = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB, blocks=blocks, uncertainty=False)
    assert quick.fit.turbidity == full.fit.turbidity and np.array_equal(quick.inliers, full.inliers)
    assert np.isnan(quick.fit.sigma_jackknife) and np.isnan(quick.fit.sigma_split)
    assert full.fit.sigma_jackknife > 0 and full.fit.sigma_split > 0
    from core.estimation.fit import RESULT_TABLES

    assert set(quick.tables) == set(RESULT_TABLES)  # what crosses the members' pipe: the chroma tables end here
    done = complete_uncertainty(quick, l, z, g, 1.65, 20.0, blocks=blocks).fit
    for k in ("turbidity", "sigma", "sigma_gauss_newton", "sigma_jackknife", "sigma_split"):
        assert getattr(done, k) == getattr(full.fit, k), k


def test_rival_basin_reported_by_the_consensus():
    """``RansacResult.rival``: a sky of one T has no second basin worth the name (the ensemble is
    skipped below 0.5); clouds fitting another T nearly as well as the clear sky give a rival near 1."""
    rng = np.random.default_rng(3)
    sz = math.radians(50)
    z, _a, g = geometry(1000, sz)
    l = log_luminance_model(2.5, z, g) + 0.01 * rng.standard_normal(len(z))
    c = chroma_model(2.5, z, g, sz, XYZ_TO_RGB)
    one = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB)
    assert 0.0 <= one.rival < 0.5
    half = rng.random(len(z)) < 0.48  # another sky, as large, at T 6 (and its colour)
    l2, c2 = l.copy(), c.copy()
    l2[half] = log_luminance_model(6.0, z[half], g[half]) + 0.01 * rng.standard_normal(half.sum())
    c2[half] = chroma_model(6.0, z[half], g[half], sz, XYZ_TO_RGB)
    two = ransac(l2, c2, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB)
    assert two.rival >= 0.7
    assert np.isnan(ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB, exhaustive=False).rival)


@settings(max_examples=40, deadline=None)
@given(T=st.floats(1.7, 20.0), sun_zen=st.floats(0.0, 85.0), seed=st.integers(0, 10**6))
def test_property_cached_geometry_is_the_model(T, sun_zen, seed):
    """The fits evaluate the model through core.estimation.fit._Points (the samples' sec theta and
    cos^2 gamma once): the same values as the public model functions, to rounding, including view
    angles past the horizon clamp."""
    from core.estimation.fit import _chroma_of, _Points, coarse_scan, turbidity_grid
    from core.sky import perez_coefficients, perez_function

    rng = np.random.default_rng(seed)
    th, ga = rng.uniform(0.0, np.pi / 2 + 0.2, 300), rng.uniform(0.0, np.pi, 300)
    sz = math.radians(sun_zen)
    l = log_luminance_model(T, th, ga) + 0.02 * rng.standard_normal(300)
    pts = _Points.of(th, ga)
    np.testing.assert_allclose(pts.log_luminance(T), log_luminance_model(T, th, ga), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(pts.residual(T, l), projected_residual(T, l, th, ga), rtol=1e-9, atol=1e-12)
    grid = turbidity_grid(1.7, 20.0, 13)
    np.testing.assert_allclose(pts.cost(grid, l), coarse_scan(grid, l, th, ga), rtol=1e-9)
    c = perez_coefficients(T)["x"]
    np.testing.assert_allclose(pts.perez(c), perez_function(th, ga, c), rtol=1e-12)
    np.testing.assert_allclose(
        _chroma_of(T, pts.perez, sz, XYZ_TO_RGB),
        chroma_model(T, th, ga, sz, XYZ_TO_RGB),
        rtol=1e-9,
        atol=1e-12,
        equal_nan=True,
    )


@pytest.mark.parametrize("T", [2.0, 4.0, 6.0])
def test_sun_at_the_zenith_keeps_a_tight_split_term(T):
    """A model sky with the sun exactly overhead (near and far from the sun = high and low in the sky): the
    lower half's fit once went to the wrong one of two coarse basins (T 15.5 for a T 4 sky), its split term to
    5.7 and the clean sky was refused (found by hypothesis, seed-dependent). Every coarse basin is now scanned."""
    cam = FisheyeCamera.centered(160, 160)
    img = render_fisheye_sky(cam, T, 0.0, 0.0, luminance_scale=0.06)
    o = EstimateOptions(sun_zenith_deg=0.0, sun_azimuth_deg=0.0, center=(cam.cx, cam.cy), radius=cam.radius)
    r = estimate_turbidity(img, o)
    assert r["turbidity"] == pytest.approx(T, abs=0.01 * T)
    assert r["turbidity_sigma"] < 0.05


@settings(max_examples=300, deadline=None)
@given(
    t0=st.floats(1.0, 20.0),
    ratio=st.floats(1.001, 1.5),
    costs=st.lists(st.floats(-1e3, 1e3, allow_subnormal=False), min_size=3, max_size=3),
)
def test_property_grid_vertex_is_the_fitted_parabola_s(t0, ratio, costs):
    """core.sky.models.grid_vertex (the consensus's quick fits, the sky parts' T, Hosek-Wilkie's Preetham T) is the
    vertex of numpy's least-squares parabola in ln T through the three points, kept within them; the middle T
    where that parabola does not open upwards."""
    from core.sky.models import grid_vertex

    grid = np.array([t0 / ratio, t0, t0 * ratio])
    x = np.log(grid)
    a, b, _ = np.polyfit(x - x[1], np.array(costs), 2)
    scale = max(abs(c) for c in costs)
    assume(abs(a) > 1e-9 * max(scale, 1.0) / (x[2] - x[1]) ** 2)  # clearly curved either way: the sign is numpy's too
    want = float(np.exp(x[1] + np.clip(-b / (2 * a), x[0] - x[1], x[2] - x[1]))) if a > 0 else t0
    assert grid_vertex(grid, costs, 1) == pytest.approx(want, rel=1e-9)
    assert grid_vertex(grid, costs, 0) == grid[0] and grid_vertex(grid, costs, 2) == grid[2]  # the ends: as given
