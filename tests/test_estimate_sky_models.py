"""The estimator over either sky model (--sky-model preetham|hosek-wilkie|auto, core.estimation.sky_models):
T recovered from Blender's own HOSEK_WILKIE renders, auto keeping Preetham on Blender's PREETHAM renders with
the default's T, the JSON's sky_model / models / attenuation_turbidity, the fit's model scope."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from conftest import HOSEK_CASES, PREETHAM_CASES, SKY_SIZE
from skyrender import SkySpec, blender_camera, render_skies

from core.cli.main import main
from core.estimation import EstimateOptions, estimate_turbidity
from core.estimation import fit as F
from core.estimation.sky_models import TIE, _choose, explained_residual, models_asked
from core.sky import hosek_wilkie as hw
from core.sky.models import SKY_MODELS, sky_model

CAM = blender_camera(SKY_SIZE)
# Hosek-Wilkie renders with the sun 15 and 30 deg above the horizon (rendered by test_sky_hosek_wilkie.py too)
LOW_SUN_CASES = [(T, z, 200.0) for T in (2.0, 5.0, 8.0) for z in (75.0, 60.0)]


def opts(case, **kw):
    _, sz, sa = case
    base = dict(
        sun_zenith_deg=sz, sun_azimuth_deg=sa, north_offset_deg=180.0, center=(CAM.cx, CAM.cy), radius=CAM.radius
    )
    return EstimateOptions(**base, **kw)


def tolerance(T: float) -> float:
    return 0.05 if T <= 4 else 0.15


@pytest.fixture(scope="module")
def low_sun_skies(blender_skies, sky_cache, sky_renderer):
    specs = [SkySpec("HOSEK_WILKIE", *c, size=SKY_SIZE, samples=4) for c in LOW_SUN_CASES]
    return dict(zip(LOW_SUN_CASES, render_skies(specs, sky_cache, timeout=600, **sky_renderer), strict=True))


@pytest.mark.parametrize("case", [c for c in HOSEK_CASES if c[0] <= 8], ids=lambda c: f"T{c[0]}-sz{c[1]:g}")
def test_hosek_wilkie_recovers_blender_hosek_renders(blender_skies, case):
    r = estimate_turbidity(blender_skies[("HOSEK_WILKIE", *case)], opts(case, sky_model="hosek-wilkie"))
    assert abs(r["turbidity"] - case[0]) <= tolerance(case[0]), r["turbidity"]
    assert r["sky_model"] == "hosek-wilkie" and r["turbidity_range"] == [1.0, 10.0]
    assert r["ground_albedo"] == 0.3 and r["attenuation_turbidity"] < r["turbidity"] + 0.05
    assert r["models"]["hosek-wilkie"]["turbidity"] == r["turbidity"] and "preetham" not in r["models"]
    assert r["inlier_fraction"] > 0.9 and r["turbidity_sigma"] < 0.05
    assert r["model"].startswith("Hosek-Wilkie 2012")


@pytest.mark.parametrize("case", LOW_SUN_CASES, ids=lambda c: f"T{c[0]}-sz{c[1]:g}")
def test_hosek_wilkie_recovers_low_sun_renders(low_sun_skies, case):
    r = estimate_turbidity(low_sun_skies[case], opts(case, sky_model="hosek-wilkie"))
    assert abs(r["turbidity"] - case[0]) <= tolerance(case[0]), r["turbidity"]


@pytest.mark.parametrize("case", HOSEK_CASES[::2], ids=lambda c: f"T{c[0]}-sz{c[1]:g}")
def test_auto_keeps_hosek_wilkie_on_its_renders(blender_skies, case):
    r = estimate_turbidity(blender_skies[("HOSEK_WILKIE", *case)], opts(case, sky_model="auto"))
    assert r["sky_model"] == "hosek-wilkie" and abs(r["turbidity"] - case[0]) <= tolerance(case[0])
    m = r["models"]
    assert m["hosek-wilkie"]["residual"] < 0.5 * m["preetham"]["residual"]


@pytest.mark.parametrize("case", PREETHAM_CASES, ids=lambda c: f"T{c[0]}-sz{c[1]:g}")
def test_auto_keeps_preetham_on_its_renders(blender_skies, case):
    path = blender_skies[("PREETHAM", *case)]
    default = estimate_turbidity(path, opts(case))
    r = estimate_turbidity(path, opts(case, sky_model="auto"))
    assert r["sky_model"] == "preetham" and abs(r["turbidity"] - case[0]) <= 0.01
    assert r["turbidity"] == default["turbidity"] and r["turbidity_sigma"] == default["turbidity_sigma"]
    assert r["model"] == default["model"] == "Preetham 1999 (paper Appendix A.2 coefficients)"
    assert set(r["models"]) == {"preetham", "hosek-wilkie"} and default["sky_model"] == "preetham"
    hwm = r["models"]["hosek-wilkie"]
    assert "refused" in hwm or hwm["residual"] > 10 * r["models"]["preetham"]["residual"]


def test_cli_sky_model_flags(blender_skies, capsys):
    case = HOSEK_CASES[1]
    path = str(blender_skies[("HOSEK_WILKIE", *case)])
    geo = ["--sun-zenith", str(case[1]), "--sun-azimuth", str(case[2]), "--north-offset", "180"]
    got = {}
    for albedo in ("0.3", "0.5"):
        assert main(["estimate", path, *geo, "--sky-model", "hosek-wilkie", "--ground-albedo", albedo, "--json"]) == 0
        r = json.loads(capsys.readouterr().out)
        assert r["sky_model"] == "hosek-wilkie" and r["ground_albedo"] == float(albedo)
        got[albedo] = r["turbidity"]
    assert abs(got["0.3"] - case[0]) <= 0.01  # the render's albedo
    assert abs(got["0.5"] - case[0]) > 0.05  # another albedo is another sky (measured: T 3.24)
    assert main(["estimate", path, *geo, "--sky-model", "hosek", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sky-model" in err[0]
    assert main(["estimate", path, *geo, "--ground-albedo", "1.5", "--json"]) == 2
    assert "--ground-albedo" in capsys.readouterr().err


def test_option_schema_lists_every_model():
    from core import options as O

    assert O.option("sky_model").choices == (*SKY_MODELS, "auto")
    assert O.option("sky_model").default == EstimateOptions().sky_model == "preetham"
    assert O.option("ground_albedo").default == EstimateOptions().ground_albedo == hw.DEFAULT_ALBEDO
    assert [m.name for m in models_asked("auto")] == ["preetham", "hosek-wilkie"]
    with pytest.raises(Exception, match="unknown sky model"):
        sky_model("nishita")


def test_fit_scope_switches_the_model_and_restores_it():
    th, ga = np.array([0.1, 0.6, 1.2]), np.array([0.5, 1.0, 2.0])
    pre = F.log_luminance_model(3.0, th, ga)
    with F.sky_scope(SKY_MODELS["hosek-wilkie"].bind(0.8, 0.3)):
        np.testing.assert_allclose(F.log_luminance_model(3.0, th, ga), hw.log_luminance(3.0, th, ga, 0.8), rtol=1e-14)
        with F.sky_scope(SKY_MODELS["preetham"].bind(0.8)):  # the native Perez code again
            np.testing.assert_array_equal(F.log_luminance_model(3.0, th, ga), pre)
    np.testing.assert_array_equal(F.log_luminance_model(3.0, th, ga), pre)


def test_preetham_entry_equals_the_fits_perez_code():
    """The mapping's Preetham functions (for any caller) and fit.py's fast path are one model."""
    from core.io.colour import rgb_to_XYZ_matrix

    M = np.linalg.inv(rgb_to_XYZ_matrix("sRGB"))
    rng = np.random.default_rng(3)
    th, ga, sz = rng.uniform(0, 1.4, 40), rng.uniform(0.2, 2.8, 40), 0.9
    m = SKY_MODELS["preetham"]
    for T in (1.8, 4.0, 9.5):
        np.testing.assert_allclose(m.log_luminance(T, th, ga, sz, 0.3), F.log_luminance_model(T, th, ga), rtol=1e-13)
        np.testing.assert_allclose(m.chroma(T, th, ga, sz, M, 0.3), F.chroma_model(T, th, ga, sz, M), atol=1e-12)


def test_hosek_wilkie_first_pass_tables_equal_the_model():
    from core.io.colour import rgb_to_XYZ_matrix

    M = np.linalg.inv(rgb_to_XYZ_matrix("sRGB"))
    th, ga, grid = np.array([0.2, 0.9, 1.3]), np.array([0.4, 1.5, 2.5]), np.array([1.5, 4.0, 9.9])
    with F.sky_scope(SKY_MODELS["hosek-wilkie"].bind(1.1, 0.3)):
        tab = F._log_model32(grid, th, ga)
        c0, c1 = F._chroma_model32(grid, th, ga, 1.1, M)
        pts = F._Points.of(th, ga)
        np.testing.assert_allclose(pts.log_luminance(4.0), hw.log_luminance(4.0, th, ga, 1.1), rtol=1e-14)
    want = hw.log_luminance(grid[:, None], th, ga, 1.1)
    np.testing.assert_allclose(tab, want, rtol=1e-6)
    np.testing.assert_allclose(np.stack([c0, c1], -1), hw.chroma(grid[:, None], th, ga, 1.1, M), atol=1e-6)


def test_explained_residual_and_the_tie_rule():
    th, ga = np.linspace(0.1, 1.3, 80), np.linspace(0.3, 2.6, 80)
    l = F.log_luminance_model(2.5, th, ga) + 3.0
    l[:8] += 1.0  # clouds: truncated, the same for every model
    r0 = explained_residual(l, th, ga, 2.5)
    assert math.isclose(r0, math.sqrt(8 / 80) * F.LUMINANCE_TOLERANCE[2], rel_tol=1e-9)
    assert explained_residual(l, th, ga, 5.0) > r0
    assert _choose({"preetham": 0.050, "hosek-wilkie": 0.050 * (1 - TIE / 2)}) == "preetham"
    assert _choose({"preetham": 0.050, "hosek-wilkie": 0.030}) == "hosek-wilkie"
    assert _choose({"hosek-wilkie": 0.030}) == "hosek-wilkie"


@pytest.mark.parametrize("case", [c for c in HOSEK_CASES if c[0] <= 8], ids=lambda c: f"T{c[0]}-sz{c[1]:g}")
def test_attenuation_turbidity_is_the_preetham_fit_of_the_same_sky(blender_skies, case):
    """A Hosek-Wilkie estimate drives the haze with the T that Preetham, fitted to the same render by the
    estimator, gives (measured: within 0.04 for T 2-8; the mapping sees the model's sky, the estimator the
    render's samples with RANSAC)."""
    path = blender_skies[("HOSEK_WILKIE", *case)]
    r = estimate_turbidity(path, opts(case, sky_model="auto"))
    pre = r["models"]["preetham"]
    assert r["sky_model"] == "hosek-wilkie" and pre["attenuation_turbidity"] == pre["turbidity"]
    assert abs(r["attenuation_turbidity"] - pre["turbidity"]) <= 0.05, (r["attenuation_turbidity"], pre)


def test_preetham_equivalent_turbidity():
    from core.scattering.coefficients import beta_mie
    from core.sky.models import preetham_equivalent_turbidity

    sz = math.radians(45.0)
    assert SKY_MODELS["preetham"].attenuation_turbidity(2.7, sz, 0.3) == 2.7
    from core.sky import models as Mo

    th, ga = Mo._mapping_dome(sz)
    assert len(th) > 1000 and ga.min() >= Mo.MAPPING_SUN_EXCLUSION and th.max() <= Mo.MAPPING_ZENITH
    for T in (1.8, 3.3, 7.5):  # the mapping's least squares gives a Preetham sky its own T back
        target = F.log_luminance_model(T, th, ga) + 2.0
        assert Mo._closest_preetham(target, sz) == pytest.approx(T, abs=2e-3)
    ts = [preetham_equivalent_turbidity(T, sz) for T in (2.0, 4.0, 6.0, 8.0, 10.0)]
    assert all(a < b for a, b in itertools.pairwise(ts))  # monotone in T
    assert all(1.7 < t < 3.2 for t in ts)  # Hosek-Wilkie's skies look clear to Preetham
    b = beta_mie(550e-9, preetham_equivalent_turbidity(8.0, sz))
    assert b < 0.3 * beta_mie(550e-9, 8.0)  # unmapped, T 8 would be over 3x the haze


def test_auto_refuses_what_preetham_refuses():
    """The overcast bpy city HDRI: Preetham refuses it (grey); Hosek-Wilkie's T 10 sky would 'explain' it."""
    from hdri import load

    from core.errors import KasumiEstimationError

    with pytest.raises(KasumiEstimationError, match="grey"):
        estimate_turbidity(load("city"), EstimateOptions(projection="equirectangular", sky_model="auto"))


ZENITH_BANDS_DEG = [(0, 30), (30, 45), (45, 60), (60, 70), (70, 80)]
BPY_SKY_HDRIS = ["city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset"]


def _part_turbidities(pano, r) -> dict:
    """T of the estimate's clear-sky samples in each part of the sky, fitted alone with the kept model, read
    from the panorama here (not from the estimator's samples): {"bands": the zenith bands, "zenith halves":
    above / below the samples' median zenith, "sides": either side of the sun's vertical, "sun": towards /
    away from the sun}; a part with under 15 clear samples is left out."""
    import cv2

    from core.fisheye import EquirectCamera
    from core.sky import angle_between

    pts = np.array(r["sample_points"])
    x, y, inl = pts[:, 0], pts[:, 1], pts[:, 2].astype(bool)
    zen, az, _ = EquirectCamera(pano.shape[1], pano.shape[0]).pixel_to_direction(x, y)
    lum = np.ascontiguousarray(pano @ np.array([0.2126, 0.7152, 0.0722], np.float32))
    Y = cv2.remap(lum, x.astype(np.float32)[None], y.astype(np.float32)[None], cv2.INTER_LINEAR)[0]
    sz, sa = math.radians(r["sun_zenith_deg"]), math.radians(r["sun_azimuth_deg"])
    ga = angle_between(zen, az, sz, sa)
    rel = np.mod(az - sa, 2 * math.pi)
    towards = np.cos(rel) > 0
    med = np.median(zen[inl])
    parts = {
        "bands": [(zen >= math.radians(a)) & (zen < math.radians(b)) for a, b in ZENITH_BANDS_DEG],
        "zenith halves": [zen <= med, zen > med],
        "sides": [rel < math.pi, rel >= math.pi],
        "sun": [towards, ~towards],
    }
    out = {}
    with F.sky_scope(SKY_MODELS[r["sky_model"]].bind(sz, r.get("ground_albedo", 0.3))):
        for family, masks in parts.items():
            ms = [inl & m & (Y > 0) for m in masks]
            out[family] = [
                F.fit_lm(np.log(Y[m]), zen[m], ga[m], *r["turbidity_range"], quick=True).turbidity
                for m in ms
                if m.sum() >= 15
            ]
    return out


def test_auto_on_the_sunset_hdri():
    """The bpy sunset (sun 3.7 deg above the horizon): measured, auto keeps Preetham (residual 0.076 against
    Hosek-Wilkie's 0.094; T 2.43 +- 0.233 against 8.9 +- 0.85), its zenith bands inside 2 sigma; both
    models' attenuation turbidity agree within that sigma."""
    from hdri import load

    pano = load("sunset")
    r = estimate_turbidity(pano, EstimateOptions(projection="equirectangular", sky_model="auto", details=True))
    m = r["models"]
    assert r["sky_model"] == min(m, key=lambda k: m[k]["residual"]) == "preetham"
    assert "screened" in m["hosek-wilkie"]  # even its best T explains the sunset worse: not fitted
    bands = _part_turbidities(pano, r)["bands"]
    assert len(bands) == 5 and max(bands) - min(bands) <= 2 * r["turbidity_sigma"], (bands, r["turbidity_sigma"])
    hw = estimate_turbidity(pano, EstimateOptions(projection="equirectangular", sky_model="hosek-wilkie"))
    att = [r["attenuation_turbidity"], hw["attenuation_turbidity"]]
    assert max(att) - min(att) <= r["turbidity_sigma"], att


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_auto_screen_gives_the_answer_of_both_fits(name, monkeypatch):
    """``auto`` skips a model that even at its best T cannot be kept (sky_models.SCREEN_MARGIN): the answer is
    the one of both models fitted in full, bit for bit, and the screened model's best residual is (within the
    search's resolution) a lower bound of the residual its full fit gets. Measured: both bpy skies screen
    Hosek-Wilkie (its full fit runs 5 members on each)."""
    from hdri import load

    from core.estimation import sky_models

    pano = load(name)
    o = EstimateOptions(projection="equirectangular", sky_model="auto")
    fast = estimate_turbidity(pano, o)
    monkeypatch.setattr(sky_models, "SCREEN_MARGIN", math.inf)  # never screen: every model fitted
    full = estimate_turbidity(pano, o)
    keys = ("sky_model", "turbidity", "turbidity_sigma", "attenuation_turbidity", "attenuation_turbidity_sigma")
    assert [fast[k] for k in keys] == [full[k] for k in keys]
    assert fast["models"]["preetham"] == full["models"]["preetham"]
    screened = fast["models"]["hosek-wilkie"]
    assert "screened" in screened and "screened" not in full["models"]["hosek-wilkie"]
    if "refused" not in full["models"]["hosek-wilkie"]:
        assert screened["residual"] <= full["models"]["hosek-wilkie"]["residual"] * (1 + 1e-5)


def test_best_residual_finds_the_model_sky_own_turbidity():
    """On samples of a model's own sky (plus an exposure and 10 % clouds) the best residual is its T's."""
    from core.estimation.sky_models import best_residual

    th, ga = np.linspace(0.05, 1.35, 400), np.linspace(0.3, 2.8, 400)
    with F.sky_scope(SKY_MODELS["hosek-wilkie"].bind(0.9, 0.3)):
        l = F.log_luminance_model(4.3, th, ga) + 1.5
        l[::10] += 0.8
        r, t_best = best_residual(l, th, ga, (1.0, 10.0))
        assert abs(t_best - 4.3) <= 0.01, t_best
        assert r == pytest.approx(explained_residual(l, th, ga, 4.3), abs=1e-6)
        # within the search's resolution of the true minimum, far inside SCREEN_MARGIN (0.01 relative)
        assert r <= explained_residual(l, th, ga, 4.3) * (1 + 1e-5)


@pytest.mark.xfail(
    strict=True,
    reason="issue 21's number is not reached: Preetham's zenith halves of the sunset are 0.46 apart (T 2.17 | 2.64, "
    "0-44 | 44-80 deg, jackknife 0.07 | 0.05), so an honest sigma is >= 0.23; Hosek-Wilkie's bands span T 1-9.2",
)
def test_sunset_sigma_reaches_the_issue_number():
    """Issue 21: the bpy sunset with --sky-model auto, sigma <= 0.2 with its zenith-band spread inside 2 sigma."""
    from hdri import load

    pano = load("sunset")
    r = estimate_turbidity(pano, EstimateOptions(projection="equirectangular", sky_model="auto", details=True))
    bands = _part_turbidities(pano, r)["bands"]
    assert r["turbidity_sigma"] <= 0.2 and max(bands) - min(bands) <= 2 * r["turbidity_sigma"]


@pytest.mark.parametrize("sky_model", ["preetham", "auto"])
def test_sigma_covers_the_parts_of_every_accepted_bpy_hdri(sky_model):
    """Issue 21: sigma is honest, the spread of T between independent parts of the sky (the zenith bands, the
    zenith halves, the halves either side of the sun's vertical and towards / away from it) inside 2 sigma on
    every bpy HDRI that is not refused (sunrise and sunset; measured, sunrise's bands 2.44 (0-30 deg) to 1.92
    with sigma 0.026 before the bands entered it, 0.26 now). The parts are fitted here from the panorama."""
    from hdri import load

    from core.errors import KasumiEstimationError

    accepted = []
    for name in BPY_SKY_HDRIS:
        pano = load(name)
        try:
            r = estimate_turbidity(
                pano, EstimateOptions(projection="equirectangular", sky_model=sky_model, details=True)
            )
        except KasumiEstimationError:
            continue
        accepted.append(name)
        parts = r["sigma_parts"]
        assert r["turbidity_sigma"] >= parts["consistency"] >= max(parts["sky_parts"], parts["split_halves"])
        for family, ts in _part_turbidities(pano, r).items():
            assert len(ts) >= 2, (name, family)
            assert max(ts) - min(ts) <= 2 * r["turbidity_sigma"], (name, family, ts, r["turbidity_sigma"])
    assert {"sunrise", "sunset"} <= set(accepted), accepted


def test_a_part_of_the_sky_keeps_the_whole_sky_basin():
    """sky_parts_sigma's T of a part: the minimum of its cost downhill from the whole sky's T, the parabola in ln T
    through it exact for a cost quadratic in ln T; a deeper minimum in another basin is not taken."""
    from types import SimpleNamespace

    from core.estimation.uncertainty import _basin_turbidity

    grid = F.turbidity_grid(1.65, 20.0)
    x = np.log(grid)
    near, far = (x - math.log(3.0)) ** 2, (x - math.log(12.0)) ** 2 - 0.5
    cost = np.minimum(near, far)  # the deeper minimum at T 12
    assert _basin_turbidity(grid, cost, SimpleNamespace(turbidity=2.5)) == pytest.approx(3.0, rel=1e-9)
    assert _basin_turbidity(grid, cost, SimpleNamespace(turbidity=10.0)) == pytest.approx(12.0, rel=1e-9)
    assert _basin_turbidity(grid, -x, SimpleNamespace(turbidity=4.0)) == grid[-1]  # falling to the bound


@pytest.mark.parametrize("name", ["preetham", "hosek-wilkie"])
def test_sky_parts_evaluate_the_model_only_where_their_search_goes(name, monkeypatch):
    """sky_parts_sigma evaluates the model one grid row at a time where a part's downhill search goes (a
    fraction of the 121) and gives the parts' T and the term of the formula over the whole grid (the
    implementation it replaced), to float rounding."""
    from types import SimpleNamespace

    from core.estimation import uncertainty
    from core.sky import angle_between

    rng = np.random.default_rng(5)
    th, ph = np.arccos(rng.uniform(0.05, 1.0, 1500)), rng.uniform(0.0, 2 * math.pi, 1500)
    sun = (math.radians(40.0), 0.7)
    gam = np.asarray(angle_between(th, ph, *sun))
    bound = SKY_MODELS[name].bind(sun[0])
    with F.sky_scope(bound):
        l = F.log_luminance_model(3.0, th, gam) + 0.05 * rng.standard_normal(len(th)) + 0.3 * (th > 1.0)
        grid = F.turbidity_grid(1.7, 9.5)
        resid = l[None, :] - F.log_luminance_model(grid[:, None], th, gam)
    run = SimpleNamespace(
        camera=SimpleNamespace(projection="fisheye"),
        consensus=SimpleNamespace(inliers=np.ones(len(th), bool)),
        used=lambda: (l, th, gam, ph, None),
        sun_azimuth=sun[1],
        t_range=(1.7, 9.5),
    )
    fit = SimpleNamespace(turbidity=3.0)
    calls = []
    real = F.log_luminance_model

    def counted(T, theta, gamma):
        calls.append(np.size(T))
        return real(T, theta, gamma)

    monkeypatch.setattr(F, "log_luminance_model", counted)
    with F.sky_scope(bound):
        worst, parts = uncertainty.sky_parts_sigma(run, fit)
    assert 0 < len(calls) <= 60 and set(calls) == {1}  # rows, one at a time, at most half the grid
    rel = np.mod(ph - sun[1], 2 * math.pi)
    sunward = (rel < 0.5 * math.pi) | (rel >= 1.5 * math.pi)
    bands = {f"{a:g}-{b:g}": (th >= math.radians(a)) & (th < math.radians(b)) for a, b in uncertainty.ZENITH_BANDS_DEG}
    masks = {
        "zenith_bands": bands,
        "azimuth_sides": {"0-180": rel < math.pi, "180-360": rel >= math.pi},
        "azimuth_sun": {"towards": sunward, "away": ~sunward},
    }
    spread = 0.0
    for family, ms in masks.items():
        ts = {}
        for part, m in ms.items():
            u = resid[:, m]
            ts[part] = uncertainty._basin_turbidity(grid, np.sum((u - u.mean(axis=1, keepdims=True)) ** 2, axis=1), fit)
        assert parts[family].keys() == ts.keys()
        for part, t in ts.items():
            assert parts[family][part] == pytest.approx(t, rel=1e-12, abs=0), (family, part)
        spread = max(spread, 0.5 * (max(ts.values()) - min(ts.values())))
    assert worst == pytest.approx(spread, rel=1e-12) and worst > 0.01
