"""core.sky.blender_sky: the table of Blender's physical sky, its interpolation and the density fit.

The fit against Blender's own renders off the table's grid (the issue's 3 % / 0.005 xy) runs in bpy:
tests/blender/test_lighting.py::test_sky_densities_reproduce_off_grid_skies. Here: what holds without bpy.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from core.errors import KasumiEstimationError, KasumiInputError
from core.sky import blender_sky as bs

SKIES = bs.SKY_TYPES


def test_the_table_is_small_and_says_where_it_came_from():
    doc = json.loads(bs.TABLE_PATH.read_text(encoding="utf-8"))
    assert bs.TABLE_PATH.stat().st_size < 100_000
    assert sorted(doc["skies"]) == sorted(SKIES)
    for sky_type, sec in doc["skies"].items():
        assert sec["sky_type"] == sky_type and sec["bpy_version"].split(".")[0] == ("5" if sky_type[0] == "M" else "4")
        assert "tools/sky_density_table.py" in sec["command"] and len(sec["date"]) == 10
        t = bs.load_table(sky_type)
        grid = (len(t.elevations), len(t.aerosols), len(t.airs))
        assert t.ln_ratio.shape == (*grid, len(bs.DIRECTIONS))
        assert t.xy.shape == (*grid, len(bs.CHROMA_DIRECTIONS), 2)


@pytest.mark.parametrize("sky_type", SKIES)
def test_the_interpolation_returns_the_table_at_its_nodes(sky_type):
    t = bs.load_table(sky_type)
    for i, j, k in ((3, 2, 1), (0, 0, 0), (len(t.elevations) - 1, len(t.aerosols) - 1, len(t.airs) - 1)):
        ln_r, x, y = bs.predict(sky_type, t.elevations[i], t.aerosols[j], t.airs[k])
        np.testing.assert_allclose(ln_r, t.ln_ratio[i, j, k], atol=1e-9)
        np.testing.assert_allclose(x, t.xy[i, j, k, :, 0], atol=1e-9)
        np.testing.assert_allclose(y, t.xy[i, j, k, :, 1], atol=1e-9)
        assert ln_r[0] == pytest.approx(0.0, abs=1e-12)  # the ratios are to the zenith


def _full(sky_type, e, a, r, exposure=7.5):
    """(luminance, x, y) at every direction of the table, as a photo read by resample gives them."""
    ln_r, xc, yc = bs.predict(sky_type, e, a, r)
    x, y = np.full(len(bs.DIRECTIONS), np.nan), np.full(len(bs.DIRECTIONS), np.nan)
    x[list(bs.CHROMA_DIRECTIONS)], y[list(bs.CHROMA_DIRECTIONS)] = xc, yc
    return exposure * np.exp(ln_r), x, y


TRUTHS = {
    "NISHITA": [(12.0, 1.3, 1.1), (37.0, 3.0, 0.8), (70.0, 0.7, 1.3)],
    "MULTIPLE_SCATTERING": [(12.0, 9.0, 1.1), (37.0, 21.0, 0.8), (70.0, 6.0, 1.3)],
}
"""(sun elevation, aerosol, air) between the nodes; 5.x's aerosol is thinner per unit (0.013 vs 0.027 of
optical depth), so its cases are denser."""


@pytest.mark.parametrize(("sky_type", "truth"), [(k, c) for k, v in TRUTHS.items() for c in v])
def test_the_fit_recovers_the_densities_of_a_table_sky(sky_type, truth):
    """The table's own sky between its nodes (any exposure): the fit returns its densities, residual ~0."""
    e, a, r = truth
    fit = bs.fit_densities(sky_type, e, *_full(sky_type, e, a, r))
    assert fit.aerosol_density == pytest.approx(a, rel=0.02) and fit.air_density == pytest.approx(r, abs=0.01)
    assert fit.luminance_rms < 2e-3 and fit.xy_rms < 2e-4 and not fit.at_bound
    assert fit.density_property == bs.DENSITY_PROPERTY[sky_type]
    assert 20 < fit.samples < len(bs.DIRECTIONS)  # the directions near the sun are left out


def test_unseen_directions_are_left_out():
    lum, x, y = _full("NISHITA", 30.0, 2.0, 1.0)
    all_seen = bs.fit_densities("NISHITA", 30.0, lum, x, y)
    lum[10:30] = np.nan  # a cloud bank
    part = bs.fit_densities("NISHITA", 30.0, lum, x, y)
    assert part.samples < all_seen.samples
    assert part.aerosol_density == pytest.approx(2.0, abs=0.03) and part.air_density == pytest.approx(1.0, abs=0.02)


def test_resample_reads_a_photo_at_the_table_directions():
    """Samples scattered around each table direction: the mean within the cone, NaN where no sample is."""
    d = np.asarray(bs.DIRECTIONS)
    rng = np.random.default_rng(1)
    z = np.abs(np.repeat(d[:, 0], 5) + rng.normal(0, 0.5, 5 * len(d)))
    a = np.repeat(d[:, 1], 5) + rng.normal(0, 0.5, 5 * len(d))
    keep = np.repeat(np.arange(len(d)) != 7, 5)  # direction 7 unseen
    n = int(keep.sum())
    got, gx, gy = bs.resample(z[keep], a[keep], np.exp(0.01 * z[keep]), np.full(n, 0.3), np.full(n, 0.31))
    assert np.isnan(got[7]) and np.isnan(gx[7]) and np.all(np.isfinite(np.delete(got, 7)))
    np.testing.assert_allclose(np.delete(got, 7), np.delete(np.exp(0.01 * d[:, 0]), 7), rtol=0.01)
    np.testing.assert_allclose(np.delete(gy, 7), 0.31)


def test_the_fit_refuses_bad_samples_in_one_line():
    lum, x, y = _full("NISHITA", 30.0, 2.0, 1.0)
    with pytest.raises(KasumiInputError, match="table's 46 directions"):
        bs.fit_densities("NISHITA", 30.0, lum[:-1], x[:-1], y[:-1])
    with pytest.raises(KasumiInputError, match="positive"):
        bs.fit_densities("NISHITA", 30.0, -lum, x, y)
    lum[5:] = np.nan
    with pytest.raises(KasumiEstimationError, match="too few"):
        bs.fit_densities("NISHITA", 30.0, lum, x, y)
    with pytest.raises(KasumiInputError, match="outside"):
        bs.predict("NISHITA", 0.2, 1.0, 1.0)


def test_the_horizontal_illuminance_rises_with_aerosol_and_sun():
    for sky_type in SKIES:
        e = [bs.sky_irradiance(sky_type, 30.0, a, 1.0) for a in (0.0, 1.0, 3.0)]
        assert e == sorted(e) and e[0] > 0
        assert bs.sky_irradiance(sky_type, 60.0, 1.0, 1.0) > bs.sky_irradiance(sky_type, 10.0, 1.0, 1.0)


def test_the_aerosol_optical_depth_is_angstroms():
    """Kasumi's sun model at air mass 1: tau = beta(T) * 0.55 um ** -1.3 at the luminance's middle (550 nm)."""
    for T in (2.0, 3.0, 6.0, 10.0):
        beta = 0.04608 * T - 0.04586
        assert bs.aerosol_optical_depth(T) == pytest.approx(beta * 0.55**-1.3, rel=0.03)


@pytest.mark.parametrize("sky_type", SKIES)
def test_the_t_mapping_matches_the_optical_depth(sky_type):
    """T -> the density whose zenith optical depth (measured on Blender's sun disc) is Kasumi's for T; air 1;
    more T, more aerosol; beyond the table's densities, its last one, flagged."""
    t = bs.load_table(sky_type)
    assert np.all(np.diff(t.depths) > 0) and t.depths[0] == 0.0
    dens = []
    for T in (1.8, 2.0, 2.5, 3.0):
        f = bs.densities_for_turbidity(sky_type, T, math.radians(40.0))
        assert f.air_density == 1.0 and not f.at_bound
        assert np.interp(f.aerosol_density, t.aerosols, t.depths) == pytest.approx(
            bs.aerosol_optical_depth(T), rel=1e-6
        )
        assert 0 < f.luminance_rms < 0.5 and f.samples > 20
        dens.append(f.aerosol_density)
    assert dens == sorted(dens)
    high = bs.densities_for_turbidity(sky_type, 14.0, math.radians(40.0))
    assert high.at_bound and high.aerosol_density == t.aerosols[-1]


def test_the_hosek_wilkie_turbidity_inverts_the_preetham_equivalent():
    from core.sky.models import preetham_equivalent_turbidity

    zen = math.radians(40.0)
    t_hw, clamped = bs.hosek_wilkie_turbidity(2.2, zen)
    assert not clamped and 1.0 < t_hw < 10.0
    assert preetham_equivalent_turbidity(t_hw, zen) == pytest.approx(2.2, abs=0.005)
    assert bs.hosek_wilkie_turbidity(9.0, zen) == (10.0, True)


def test_write_table_replaces_one_section_and_keeps_the_other(tmp_path):
    path = tmp_path / "t.json"
    shape = (2, 2, 1)
    section = {
        "sky_type": "NISHITA",
        "bpy_version": "4.5.15",
        "date": "2026-12-22",
        "command": "x/bin/python tools/sky_density_table.py",
        "sun_elevation_deg": [10.0, 20.0],
        "aerosol_density": [0.0, 1.0],
        "air_density": [1.0],
        "aerosol_optical_depth": [0.0, 0.03],
        "ln_luminance_ratio": np.full((*shape, len(bs.DIRECTIONS)), 0.5),
        "x": np.full((*shape, len(bs.CHROMA_DIRECTIONS)), 0.25),
        "y": np.full((*shape, len(bs.CHROMA_DIRECTIONS)), 0.27),
        "ln_zenith_luminance": np.zeros(shape),
        "ln_horizontal_illuminance": np.ones(shape),
    }
    bs.write_table(path, section)
    bs.write_table(path, {**section, "sky_type": "MULTIPLE_SCATTERING", "bpy_version": "5.3.1"})
    t = bs.load_table("NISHITA", str(path))
    assert t.bpy_version == "4.5.15" and bs.load_table("MULTIPLE_SCATTERING", str(path)).bpy_version == "5.3.1"
    np.testing.assert_allclose(t.ln_ratio, 0.5, atol=1e-3)
    np.testing.assert_allclose(t.xy[..., 0], 0.25, atol=1e-4)
    with pytest.raises(KasumiInputError, match="cannot store"):
        bs.encode(np.array([100.0]), 1e-3, 0.0)
    with pytest.raises(KasumiInputError, match="no SINGLE_SCATTERING section"):
        bs.load_table("SINGLE_SCATTERING", str(path))
