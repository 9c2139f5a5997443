"""The sidebar's inputs and sky sources on every supported Blender (4.2, 4.5, 5.0, 5.3).

Preferences (cache folder, default camera), date/time fields that cannot hold
a bad value, ANGLE/DISTANCE fields, the plate from the camera's background
image, Esc on a running estimate, T from the world's HDRI (its Mapping
rotation as north) and from the background photo through the scene camera.
The skies are the core's Preetham model rendered through geometry that the
estimate does not share (the Blender camera's own ray directions,
``core.compositing.world_directions``; the panorama layout of
``EquirectCamera``, itself checked against a Cycles render in
test_equirect_convention.py).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from tests.core_cli import run_core

from .bpy_harness import INTERPRETERS, run_check

SUN_ZENITH, SUN_AZIMUTH, T_TRUE = 40.0, 135.0, 3.0


def _sky_rgb(zen, az):
    from core.io import rgb_to_XYZ_matrix
    from core.sky.preetham import sky_xyY, xyY_to_XYZ

    up = zen <= np.radians(89.5)
    xyY = sky_xyY(
        T_TRUE, np.where(up, zen, 0.0), np.where(up, az, 0.0), math.radians(SUN_ZENITH), math.radians(SUN_AZIMUTH)
    )
    rgb = xyY_to_XYZ(xyY) @ np.linalg.inv(rgb_to_XYZ_matrix("sRGB")).T
    return np.where(up[..., None], np.clip(rgb, 0, None), 0.0).astype(np.float32)


@pytest.fixture(scope="module")
def skies(tmp_path_factory):
    from core.fisheye import EquirectCamera, FisheyeCamera
    from core.io import write_exr
    from core.sky.preetham import render_fisheye_sky

    d = tmp_path_factory.mktemp("sidebar_skies")
    fish = FisheyeCamera.centered(160, 160)
    write_exr(d / "fisheye.exr", render_fisheye_sky(fish, T_TRUE, math.radians(SUN_ZENITH), math.radians(SUN_AZIMUTH)))
    # the panorama as the texture holds it (sun at SUN_AZIMUTH); a Mapping turn of R puts it at SUN_AZIMUTH + R
    pano = EquirectCamera(512, 256)
    yy, xx = np.mgrid[0:256, 0:512].astype(np.float64)
    zen, az, _ = pano.pixel_to_direction(xx, yy)
    write_exr(d / "pano.exr", _sky_rgb(zen, np.mod(az, 2 * np.pi)))
    return d


def _euler_matrix(rx, ry, rz, location=(0.0, 0.0, 1.6)):
    """Blender's XYZ Euler (R = Rz Ry Rx) camera-to-world matrix."""
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    rxm = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rym = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rzm = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rzm @ rym @ rxm
    m[:3, 3] = location
    return m


@pytest.mark.parametrize("python", INTERPRETERS)
def test_preferences(python, tmp_path):
    r = run_check(python, "preferences", {"cache": str(tmp_path), "other_camera": "Nikon D5100"})
    assert r["registered"] and r["bl_idname"].endswith(".kasumi")
    assert r["default_cache"] == "//kasumi_cache/" and r["default_camera"] == ""
    assert all(r["descriptions"].values()), r["descriptions"]
    # a scene without its own cache folder uses the studio's; its own wins
    assert os.path.realpath(r["cache"]) == os.path.realpath(tmp_path / "studio")
    assert os.path.realpath(r["scene_cache"]) == os.path.realpath(tmp_path / "own")
    assert r["camera_unset"] == "Canon EOS 5D"
    assert r["camera_pref"] == "Nikon D5100"  # never chosen in the scene: the preference
    assert r["camera_chosen"] == "Canon EOS 5D"  # chosen: the scene's
    assert r["camera_unknown"] == ""  # an unknown name is not kept


@pytest.mark.parametrize("python", INTERPRETERS)
def test_date_time_fields_refuse_bad_values(python, tmp_path):
    r = run_check(python, "date_time", {"cache": str(tmp_path)})
    t = r["trials"]
    assert t["date=2024-02-29"] == ["2024-02-29", ""]
    for bad in ("date=2026-02-30", "date=2026-5-1", "date=yesterday"):
        assert t[bad][0] == "2024-02-29" and t[bad][1].startswith("Not changed: date"), (bad, t[bad])
    assert t["time=9:05"] == ["09:05:00", ""]
    assert t["time=10:30:15"] == ["10:30:15", ""]
    for bad in ("time=25:00", "time=10:61"):
        assert t[bad][0] == "10:30:15" and "Not changed: time" in t[bad][1], (bad, t[bad])
    assert r["reloaded"] == ["2024-02-29", "10:30:15"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_angle_and_distance_fields(python):
    r = run_check(python, "unit_views")
    for view, (subtype, unit, _lo, _hi, same_help, animatable) in r["subtypes"].items():
        assert same_help and not animatable, view
        if view in ("height", "site_elevation"):
            assert (subtype, unit) == ("DISTANCE", "LENGTH"), view
        else:
            assert (subtype, unit) == ("ANGLE", "ROTATION"), view
    from core import options as O

    fov = O.option("fov_deg")
    assert r["subtypes"]["fov"][2:4] == pytest.approx([math.radians(fov.lo), math.radians(fov.hi)], rel=1e-6)
    assert r["stored_deg"] == pytest.approx([185.0, -30.0], abs=1e-4)
    assert r["view_rad"] == pytest.approx(math.radians(12.5), abs=1e-6)
    assert r["height_m"] == pytest.approx(40.0, rel=1e-6)  # 4000 cm-scene units are 40 m
    assert r["elevation_view"] == pytest.approx(12000.0, rel=1e-6)
    # the Γ shown beside T is the spectral integral of Eqs. 3, 5, 6 (the group's 3-term rule: 3e-5)
    from core.scattering import gamma_spectral

    assert r["gamma_1km"] == pytest.approx(list(gamma_spectral(3.0, 1000.0, 250.0, "Canon EOS 5D")), abs=2e-4)


@pytest.mark.parametrize("python", INTERPRETERS)
def test_plate_defaults_to_the_camera_background_image(python, skies):
    plate, other = skies / "fisheye.exr", skies / "pano.exr"
    r = run_check(python, "plate_from_camera", {"plate": str(plate), "other": str(other)})
    assert os.path.realpath(r["from_camera"]) == os.path.realpath(plate)
    assert r["hidden"] == ""
    assert os.path.realpath(r["sidebar_wins"]) == os.path.realpath(other)


@pytest.mark.parametrize("python", INTERPRETERS)
def test_escape_cancels_and_changes_nothing(python, skies):
    r = run_check(
        python,
        "cancel",
        {"sky": str(skies / "fisheye.exr"), "sun_zenith_deg": SUN_ZENITH, "sun_azimuth_deg": SUN_AZIMUTH},
    )
    assert r["first"] == ["PASS_THROUGH"]
    assert r["ret"] == ["CANCELLED"]
    # stopped at a stage boundary: no result, no error, the thread ended before the estimate's end
    assert not r["worker_alive"] and r["worker_result"] is None and r["worker_error"] is None
    assert r["worker_fraction"] < 1.0
    assert r["after"] == r["before"]
    assert r["reports"] == [[["WARNING"], "estimate cancelled; nothing changed"]]
    assert r["timers_removed"] == 1
    assert r["uncancelled_error"] is None and abs(r["uncancelled_T"] - T_TRUE) < 0.02


@pytest.mark.parametrize("python", INTERPRETERS)
def test_estimate_from_the_world_hdri(python, skies, tmp_path):
    r = run_check(
        python,
        "estimate_world",
        {
            "pano": str(skies / "pano.exr"),
            "cache": str(tmp_path),
            "sun_zenith_deg": SUN_ZENITH,
            "sun_azimuth_deg": SUN_AZIMUTH,
        },
    )
    assert "no Environment Texture" in r["no_world"]
    for label in ("point", "texture"):  # Point +30 and Texture -30 turn the world alike
        run = r["runs"][label]
        assert run["error"] is None, run
        assert abs(run["T"] - T_TRUE) < 0.02 and run["sigma"] < 0.01 and run["inliers"] > 0.95, run
    # the other sign puts the sun 60 degrees off the sky's brightness pattern: most samples disagree
    # (measured: 27 % inliers, sigma 0.11 against 100 % and 1e-4), or it is refused
    wrong = r["runs"]["wrong_sign"]
    assert wrong["error"] is not None or (wrong["inliers"] < 0.6 and wrong["sigma"] > 10 * r["runs"]["point"]["sigma"])
    assert "level horizon" in r["tilted"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_estimate_from_the_background_photo(python, skies, tmp_path):
    from core.compositing.camera_view import CameraView, world_directions
    from core.io import write_exr

    w, h, lens, rot = 480, 270, 20.0, (78.0, -3.0, -150.0)  # 12 degrees up, rolled, heading 150 (south-east)
    view = CameraView(
        width=w,
        height=h,
        focal_mm=lens,
        sensor_width_mm=36.0,
        matrix_world=_euler_matrix(*map(math.radians, rot)).tolist(),
    )
    d = world_directions(view)
    zen = np.arccos(np.clip(d[..., 2], -1, 1))
    az = np.mod(np.arctan2(d[..., 0], d[..., 1]), 2 * np.pi)
    plate = tmp_path / "plate.exr"
    write_exr(plate, _sky_rgb(zen, az))
    r = run_check(
        python,
        "estimate_plate",
        {
            "plate": str(plate),
            "cache": str(tmp_path),
            "width": w,
            "height": h,
            "rotation_deg": list(rot),
            "lens_mm": lens,
            "sun_zenith_deg": SUN_ZENITH,
            "sun_azimuth_deg": SUN_AZIMUTH,
        },
    )
    assert "no camera" in r["no_camera"]
    assert "no background photo" in r["no_photo"]
    # the plate was rendered for the camera Blender has
    assert np.allclose(np.asarray(r["view"]["matrix_world"]), view.matrix_world, atol=1e-5)
    assert r["error"] is None, r
    assert abs(r["T"] - T_TRUE) <= max(0.05, r["sigma"]), r
    assert "lens shift" in r["shifted"]


@pytest.mark.hdri
@pytest.mark.parametrize("python", INTERPRETERS)
def test_world_hdri_from_bpy_turned_by_a_mapping_node(python, tmp_path):
    """A real capture (bpy's CC0 `sunrise` studio light, linear HDR) as the world: Estimate from the World gives
    the CLI's T for the file, the same T turned by 90 degrees, and a sun that turns with the Mapping node."""
    import json

    from tests.hdri import hdri_path

    pano = hdri_path("sunrise")
    cli = run_core(["estimate", str(pano), "--projection", "equirectangular", "--json"])
    assert cli.returncode == 0, cli.stderr
    ref = json.loads(cli.stdout)
    r = run_check(python, "world_hdri_turns", {"pano": str(pano), "cache": str(tmp_path), "turns_deg": [0.0, 90.0]})
    plain, turned = r["runs"]
    for run in (plain, turned):
        assert run["error"] is None and run["source"] == "image", run
        assert abs(run["T"] - ref["turbidity"]) <= max(ref["turbidity_sigma"], 0.01), (run, ref["turbidity"])
    assert plain["sun_azimuth"] == pytest.approx(ref["sun_azimuth_deg"] % 360.0, abs=0.05)
    assert (turned["sun_azimuth"] - plain["sun_azimuth"] - 90.0 + 180.0) % 360.0 - 180.0 == pytest.approx(0, abs=0.3)
    assert turned["sun_zenith"] == pytest.approx(plain["sun_zenith"], abs=0.3)
