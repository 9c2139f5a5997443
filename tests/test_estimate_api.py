"""The Python API the Blender add-on and batch script call, and the benchmark."""

import csv
import math

import numpy as np
import pytest

from core.errors import KasumiEstimationError, KasumiInputError
from core.estimation import RESULT_KEYS, EstimateOptions, estimate_turbidity
from core.fisheye import FisheyeCamera, zenith_to_rho
from core.io.images import SkyImage
from core.sky import render_fisheye_sky

CAM = FisheyeCamera.centered(200, 200)


@pytest.fixture(scope="module")
def sky():
    return render_fisheye_sky(CAM, 4.0, math.radians(55), math.radians(200), luminance_scale=0.06)


def test_progress_callback_and_inputs(sky):
    calls = []
    opts = EstimateOptions(sun_zenith_deg=55, sun_azimuth_deg=200)
    r = estimate_turbidity(sky, opts, progress=lambda f, m: calls.append((f, m)))
    fr = [f for f, _ in calls]
    assert fr[0] == 0.0 and fr[-1] == 1.0 and fr == sorted(fr)
    assert all(isinstance(m, str) and m for _, m in calls)
    assert set(RESULT_KEYS) <= set(r)
    z = np.zeros(sky.shape[:2], bool)
    r2 = estimate_turbidity(SkyImage(sky, z, z.copy()), opts)
    assert r2["turbidity"] == pytest.approx(r["turbidity"], abs=1e-9)
    assert r["turbidity"] == pytest.approx(4.0, abs=0.01)


def test_options_from_mapping_ignores_unknown_keys():
    o = EstimateOptions.from_mapping({"samples": 300, "fov_deg": 170.0, "not_an_option": 1})
    assert o.samples == 300 and o.fov_deg == 170.0


def test_seed_changes_samples_not_answer(sky):
    a = estimate_turbidity(sky, EstimateOptions(sun_zenith_deg=55, sun_azimuth_deg=200, seed=1, details=True))
    b = estimate_turbidity(sky, EstimateOptions(sun_zenith_deg=55, sun_azimuth_deg=200, seed=2, details=True))
    assert a["sample_points"] != b["sample_points"]
    assert a["turbidity"] == pytest.approx(b["turbidity"], abs=0.01)


@pytest.mark.parametrize(
    "kw",
    [
        {"sun_zenith_deg": 30.0},
        {"latitude": 10.0, "longitude": 20.0},
        {"samples": 10},
        {"center": (1.0,), "radius": 3.0},
        {"latitude": 95.0, "longitude": 0.0, "time": "2024-01-01T12:00:00Z"},
    ],
)
def test_bad_options_raise_input_error(sky, kw):
    with pytest.raises(KasumiInputError):
        estimate_turbidity(sky, EstimateOptions(**kw))


def test_mirror_and_north_offset_matter(sky):
    """The wrong orientation puts the sun elsewhere: the fit gets much worse."""
    good = estimate_turbidity(sky, EstimateOptions(sun_zenith_deg=55, sun_azimuth_deg=200))
    try:
        bad = estimate_turbidity(sky, EstimateOptions(sun_zenith_deg=55, sun_azimuth_deg=200, mirror=True))
    except KasumiEstimationError:
        return  # refusing the mis-oriented sky is also right; any other exception is a bug
    assert bad["residual_rms"] > 5 * good["residual_rms"] or bad["inlier_fraction"] < 0.8


def test_bench_estimate_smoke(tmp_path, capsys):
    from benchmarks.__main__ import main as bench

    rc = bench(
        [
            "estimate",
            "--size",
            "256",
            "--samples",
            "150",
            "300",
            "--efforts",
            "64",
            "--turbidities",
            "3",
            "--repeats",
            "1",
            "--out",
            str(tmp_path),
            "--photos",  # none given: only the bench skies as files, not the shipped photos and HDRIs (40 s)
            "--rounds",
            "1",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "median ms" in out and "decode" in out
    with open(tmp_path / "bench_estimate.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and float(rows[0]["median_ms"]) > 0
    assert float(rows[1]["median_abs_dT"]) < 0.05
    with open(tmp_path / "bench_single.csv", newline="") as fh:
        single = list(csv.DictReader(fh))
    assert single and all(float(r["turbidity"]) == pytest.approx(3.0, abs=0.05) for r in single), single
    import cv2

    assert cv2.imread(str(tmp_path / "bench_estimate.png")) is not None


@pytest.mark.parametrize(
    "proj,fov", [("equidistant", 190.0), ("equisolid", 180.0), ("orthographic", 180.0), ("stereographic", 170.0)]
)
def test_projections_end_to_end_with_detected_circle(proj, fov):
    """A non-square frame, an off-centre circle, any projection: the circle is
    detected and T recovered on the model sky."""
    cam = FisheyeCamera(360, 300, 181.3, 148.6, 140.0, projection=proj, fov_deg=fov, north_offset_deg=37.0)
    img = render_fisheye_sky(cam, 2.8, math.radians(48), math.radians(300), luminance_scale=0.06)
    r = estimate_turbidity(
        img,
        EstimateOptions(projection=proj, fov_deg=fov, north_offset_deg=37.0, sun_zenith_deg=48, sun_azimuth_deg=300),
    )
    if fov > 180:  # the model sky is black below the horizon: the lit disc is the 90 deg circle
        horizon = cam.radius * float(zenith_to_rho(math.pi / 2, proj, math.radians(fov)))
        assert r["circle"]["radius"] == pytest.approx(horizon, abs=0.5)
        r = estimate_turbidity(
            img,
            EstimateOptions(
                projection=proj,
                fov_deg=fov,
                north_offset_deg=37.0,
                sun_zenith_deg=48,
                sun_azimuth_deg=300,
                center=(181.3, 148.6),
                radius=140.0,
            ),
        )
    else:
        assert r["circle"]["radius"] == pytest.approx(140.0, abs=0.5)
    assert (r["circle"]["cx"], r["circle"]["cy"]) == pytest.approx((181.3, 148.6), abs=0.5)
    assert r["turbidity"] == pytest.approx(2.8, abs=0.02)


def test_sky_profile_is_the_sky_at_the_blender_table_directions():
    """``details``' ``sky_profile`` (what Match the Lighting fits Blender's sky to): on a Preetham model sky, the
    luminance ratios and xy at the table's directions are the model's there (cone means of 4 deg)."""
    import math

    from core.fisheye import FisheyeCamera
    from core.io.colour import rgb_to_XYZ_matrix
    from core.sky.blender_sky import CHROMA_DIRECTIONS, DIRECTIONS, MIN_SUN_DISTANCE_DEG
    from core.sky.preetham import angle_between, render_fisheye_sky, sky_xyY, xyY_to_XYZ

    cam = FisheyeCamera.centered(384, 384)
    sz, sa = math.radians(45.0), math.radians(120.0)
    img = render_fisheye_sky(cam, 3.0, sz, sa)
    r = estimate_turbidity(img, EstimateOptions(sun_zenith_deg=45.0, sun_azimuth_deg=120.0, details=True))
    p = r["sky_profile"]
    assert [tuple(d) for d in p["directions"]] == list(DIRECTIONS) and p["sun_zenith_deg"] == pytest.approx(45.0)
    seen = [i for i, v in enumerate(p["luminance"]) if v is not None]
    assert len(seen) >= 30
    z = np.radians([DIRECTIONS[i][0] for i in seen])
    a = sa + np.radians([DIRECTIONS[i][1] for i in seen])
    far = np.degrees(angle_between(z, a, sz, sa)) >= MIN_SUN_DISTANCE_DEG
    model = sky_xyY(3.0, z, a, sz, sa)
    ln = np.log([p["luminance"][i] for i in seen]) - np.log(model[..., 2])
    ln -= ln[far].mean()
    assert np.abs(ln[far]).max() < 0.03  # within 3 % of the model's ratios, the exposure eliminated
    xs, ys = np.array([p["x"][i] for i in seen]), np.array([p["y"][i] for i in seen])
    # where fit_densities reads the chromaticity and the render kept the model's colour (it clips negative RGB)
    M = np.linalg.inv(rgb_to_XYZ_matrix("sRGB"))
    in_gamut = (xyY_to_XYZ(model) @ M.T >= 0).all(axis=-1)
    used = far & np.isin(seen, CHROMA_DIRECTIONS) & in_gamut
    assert used.sum() >= 6 and np.hypot(xs - model[..., 0], ys - model[..., 1])[used].max() < 0.005
