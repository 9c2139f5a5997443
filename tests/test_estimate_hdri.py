"""The real world HDRIs that ship inside bpy (Poly Haven, CC0, 1024x512 linear EXR): as
equirectangular panoramas (``--projection equirectangular``), reprojected to fisheyes and
rotated, the clear skies give one T; the overcast and obstructed ones are refused (exit 3)."""

import json

import numpy as np
import pytest
from hdri import hdri_path, load, rotate, to_fisheye

from core.cli.main import main
from core.errors import KasumiEstimationError
from core.estimation import EstimateOptions, estimate_turbidity

pytestmark = pytest.mark.hdri

SPREAD = 0.05
"""Every view of one sky within this (issue 11)."""


def views(name):
    pano = load(name)
    circle = dict(center=(255.5, 255.5), radius=256.0)
    return {
        "equirectangular": (pano, EstimateOptions(projection="equirectangular")),
        "rotated 90": (rotate(pano), EstimateOptions(projection="equirectangular", north_offset_deg=-90.0)),
        "equidistant": (to_fisheye(pano, 512, "equidistant"), EstimateOptions(projection="equidistant", **circle)),
        "equisolid": (to_fisheye(pano, 512, "equisolid"), EstimateOptions(projection="equisolid", **circle)),
    }


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_clear_hdri_one_turbidity_for_every_view(name):
    res = {k: estimate_turbidity(img, o) for k, (img, o) in views(name).items()}
    Ts = np.array([r["turbidity"] for r in res.values()])
    assert Ts.max() - Ts.min() <= SPREAD, {k: r["turbidity"] for k, r in res.items()}
    for k, r in res.items():
        assert 1.7 <= r["turbidity"] <= 4.0, (k, r["turbidity"])
        assert 0 < r["turbidity_sigma"] <= 0.3, (k, r["turbidity_sigma"])
        assert r["sun_source"] == "image"
    # the same sun in every view (the detected disc, in Kasumi's azimuth convention)
    az = [r["sun_azimuth_deg"] for r in res.values()]
    zen = [r["sun_zenith_deg"] for r in res.values()]
    assert np.ptp(zen) < 0.6 and np.ptp(az) < 1.0


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_clear_hdri_seed_and_sun_pixel_within_sigma(name):
    pano, o = views(name)["equirectangular"]
    base = estimate_turbidity(pano, o)
    sx, sy = base["sun_pixel"]
    for kw in (dict(seed=1), dict(seed=2), dict(sun_pixel=(sx + 1.0, sy)), dict(sun_pixel=(sx, sy + 1.0))):
        r = estimate_turbidity(pano, EstimateOptions(projection="equirectangular", **kw))
        assert abs(r["turbidity"] - base["turbidity"]) < min(r["turbidity_sigma"], base["turbidity_sigma"]), (
            kw,
            r["turbidity"],
        )


@pytest.mark.parametrize(
    "name,reason", [("city", "grey"), ("courtyard", "too little clear sky"), ("forest", "too little clear sky")]
)
def test_unexplainable_hdri_is_refused(name, reason, capsys):
    rc = main(["estimate", str(hdri_path(name)), "--projection", "equirectangular", "--json"])
    out, err = capsys.readouterr()
    assert rc == 3, out
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1 and reason in lines[0], err


def test_hemisphere_crop_matches_full_panorama():
    pano = load("sunrise")
    full = estimate_turbidity(pano, EstimateOptions(projection="equirectangular"))
    half = estimate_turbidity(
        np.ascontiguousarray(pano[: pano.shape[0] // 2]), EstimateOptions(projection="equirectangular")
    )
    assert abs(half["turbidity"] - full["turbidity"]) <= SPREAD
    assert half["circle"]["max_zenith_deg"] == pytest.approx(90.0)


def test_cli_equirectangular_json_keys(capsys):
    rc = main(["estimate", str(hdri_path("sunrise")), "--projection", "equirectangular", "--json"])
    out, _ = capsys.readouterr()
    assert rc == 0
    r = json.loads(out)
    assert r["projection"] == "equirectangular" and r["circle"]["source"] == "equirectangular"
    # sunrise's consensus has one basin of T: the perturbed members are not needed (ENSEMBLE_RIVAL)
    assert 0 <= r["ensemble_rival"] < 0.5
    assert r["ensemble_turbidities"] == [r["turbidity"]] and r["sigma_perturbation"] is None


def test_perspective_view_of_sunrise():
    """A 60-deg-wide view cut from sunrise, horizon in frame, facing away from the sun (given by angles):
    T within its own sigma of the full sky's (other headings and sunset: test_perspective_views_around_the_horizon)."""
    import math

    from hdri import to_perspective

    from core.errors import KasumiInputError

    pano = load("sunrise")
    full = estimate_turbidity(pano, EstimateOptions(projection="equirectangular"))
    sz, sa = full["sun_zenith_deg"], full["sun_azimuth_deg"]
    yaw = (sa + 180.0) % 360.0
    f_mm = 18.0 / math.tan(math.radians(30.0))
    view = to_perspective(pano, 900, 600, 60.0, yaw, 18.0)
    o = dict(
        projection="perspective",
        focal_length_mm=f_mm,
        tilt_deg=18.0,
        north_offset_deg=yaw,
        sun_zenith_deg=sz,
        sun_azimuth_deg=sa,
    )
    r = estimate_turbidity(view, EstimateOptions(**o))
    assert abs(r["turbidity"] - full["turbidity"]) < r["turbidity_sigma"], (r["turbidity"], r["turbidity_sigma"])
    assert r["turbidity_sigma"] > full["turbidity_sigma"] and r["sigma_view"] >= 0
    assert r["circle"]["hfov_deg"] == pytest.approx(60.0)
    with pytest.raises(KasumiInputError, match="--focal-length"):
        estimate_turbidity(view, EstimateOptions(projection="perspective"))


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_perspective_views_around_the_horizon(name):
    """60-deg-wide views cut from the clear HDRIs at five headings, horizon in frame (sun given by
    angles): sigma_view includes the patch's parts (halves and zenith quarters), its own zenith trend
    extrapolated to the dome and the clear-coloured sky its consensus left out, so T lies within its
    own sigma of the full sky's in every view (8 of 10 with the halves and the trend alone: sunrise
    +144 deg kept 38 % of a clear frame, sunset +288 deg fits T 17.6 on its lowest zenith quarter). A view
    whose sigma reaches past T = 1 is no answer and is refused (issue 23; sunset's weakest view, 3.4 +- 14)."""
    import math

    from hdri import to_perspective

    pano = load(name)
    full = estimate_turbidity(pano, EstimateOptions(projection="equirectangular"))
    sz, sa = full["sun_zenith_deg"], full["sun_azimuth_deg"]
    f_mm = 18.0 / math.tan(math.radians(30.0))
    misses, sigmas, refused = [], [], []
    for k in range(5):
        yaw = (sa + 180.0 + 72.0 * k) % 360.0
        view = to_perspective(pano, 900, 600, 60.0, yaw, 18.0)
        try:
            r = estimate_turbidity(
                view,
                EstimateOptions(
                    projection="perspective",
                    focal_length_mm=f_mm,
                    tilt_deg=18.0,
                    north_offset_deg=yaw,
                    sun_zenith_deg=sz,
                    sun_azimuth_deg=sa,
                ),
            )
        except KasumiEstimationError as exc:  # a sigma reaching past T = 1 is no answer (issue 23)
            assert "reaches past the lower bound 1 " in str(exc), str(exc)
            refused.append(k)
            continue
        assert r["sigma_view"] >= max(r["sigma_view_trend"], r["sigma_view_parts"], r["sigma_view_unexplained"]) >= 0.0
        assert r["turbidity_sigma"] >= r["sigma_view"] - 1e-12
        sigmas.append(r["turbidity_sigma"])
        if not abs(r["turbidity"] - full["turbidity"]) < r["turbidity_sigma"]:
            misses.append((k, r["turbidity"], r["turbidity_sigma"]))
    assert not misses, misses
    assert len(refused) <= 2 and sorted(sigmas)[len(sigmas) // 2] < 1.0  # most views answer, the median well


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_sun_on_the_panorama_seam(name):
    """The panorama turned so that the sun sits on its left/right seam (u = 0 = 1): the sun is found
    whole (its blob and the aureole exclusion wrap around) and T is the one away from the seam."""
    pano = load(name)
    W = pano.shape[1]
    base = estimate_turbidity(pano, EstimateOptions(projection="equirectangular"))
    sx = base["sun_pixel"][0]
    for target in (0.0, W - 1.0, W / 2):
        k = int(round(target - sx))
        turned = np.ascontiguousarray(np.roll(pano, k, axis=1))
        r = estimate_turbidity(turned, EstimateOptions(projection="equirectangular", north_offset_deg=-360.0 * k / W))
        assert r["turbidity"] == pytest.approx(base["turbidity"], abs=1e-3), (target, r["turbidity"])
        assert r["sun_azimuth_deg"] == pytest.approx(base["sun_azimuth_deg"], abs=0.02)
        assert ((r["sun_pixel"][0] - sx - k + 0.5 * W) % W) - 0.5 * W == pytest.approx(0.0, abs=0.02)
        assert r["samples_excluded"]["outside"] == base["samples_excluded"]["outside"]


@pytest.mark.parametrize("name", ["sunrise", "sunset"])
def test_ensemble_skipped_only_where_it_changes_nothing(name, monkeypatch):
    """A view whose consensus has one basin of T keeps member 0 alone; forced to run all five members,
    its T moves by under a quarter of its sigma and its sigma by under 15 %. The equirectangular
    sunset, with two near-equal basins, runs all five."""
    import core.estimation.ensemble as E

    for view, (img, o) in views(name).items():
        auto = estimate_turbidity(img, o)
        if auto["ensemble_rival"] >= E.ENSEMBLE_RIVAL:
            assert len(auto["ensemble_turbidities"]) == E.ENSEMBLE_SIZE, view
            continue
        assert not (name == "sunset" and view == "equirectangular")
        assert auto["ensemble_turbidities"] == [auto["turbidity"]], view
        with monkeypatch.context() as m:
            m.setattr(E, "ENSEMBLE_RIVAL", 0.0)
            full = estimate_turbidity(img, o)
        assert len(full["ensemble_turbidities"]) == E.ENSEMBLE_SIZE
        assert abs(full["turbidity"] - auto["turbidity"]) <= 0.25 * auto["turbidity_sigma"], view
        # sigma's sky-parts term is the reporting member's own, and sunrise's rests on its 0-30 deg band (T 2.44
        # +- 0.15 alone): measured, the equidistant view 0.254 as member 0 and 0.240 as the median of five, the
        # equisolid view 0.215 and 0.237 (10.3 %)
        assert abs(full["turbidity_sigma"] - auto["turbidity_sigma"]) <= 0.15 * auto["turbidity_sigma"], view
