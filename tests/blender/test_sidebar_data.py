"""Issue 18 in the sidebar: parity with the batch, and Blender's data rules (4.5 and 5.3).

- A perspective photo (the plate's own sky) estimated from the sidebar, from the scene camera (the default)
  and typed in, gives the batch's T and the CLI's T for the same photo and camera; the same inputs are
  refused with the same words (the batch's flags become the sidebar's labels).
- The sky and background photos are Blender paths held by Image datablocks: Save As to another folder,
  Make Paths Relative/Absolute and Find Missing Files keep them resolving (a plain FILE_PATH string
  property is left alone by Blender: measured here); the sequence folder and the sensitivity CSV are
  rebased on Save As by Kasumi itself.
- Packed images (world HDRI, sky photo, background photo) are read from the .blend with their files gone.
- Every operator refuses a scene linked from a library and leaves no orphan data.

The Blender halves are in ``sidebar_checks.py``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess

import numpy as np
import pytest

from tests.core_cli import run_core

from .bpy_harness import LINES, ROOT, run_check
from .test_sidebar import SUN_AZIMUTH, SUN_ZENITH, T_TRUE, _euler_matrix, _sky_rgb

W, H, LENS, ROT = 480, 270, 20.0, (102.0, -3.0, -150.0)
"""The plate: about 12 degrees up, rolled, a 20 mm lens on a 36 mm sensor."""


@pytest.fixture(scope="module")
def skies(tmp_path_factory):
    """A Preetham fisheye sky and panorama at T_TRUE (the sun at SUN_ZENITH, SUN_AZIMUTH), linear EXR."""
    from core.fisheye import EquirectCamera, FisheyeCamera
    from core.io import write_exr
    from core.sky.preetham import render_fisheye_sky

    d = tmp_path_factory.mktemp("sidebar_data_skies")
    sun = (math.radians(SUN_ZENITH), math.radians(SUN_AZIMUTH))
    write_exr(d / "fisheye.exr", render_fisheye_sky(FisheyeCamera.centered(160, 160), T_TRUE, *sun))
    pano = EquirectCamera(512, 256)
    yy, xx = np.mgrid[0:256, 0:512].astype(np.float64)
    zen, az, _ = pano.pixel_to_direction(xx, yy)
    write_exr(d / "pano.exr", _sky_rgb(zen, np.mod(az, 2 * np.pi)))
    return d


def _plate(path):
    from core.compositing.camera_view import CameraView, world_directions
    from core.io import write_exr

    view = CameraView(
        width=W, height=H, focal_mm=LENS, sensor_width_mm=36.0, matrix_world=_euler_matrix(*map(math.radians, ROT))
    )
    d = world_directions(view)
    zen = np.arccos(np.clip(d[..., 2], -1, 1))
    az = np.mod(np.arctan2(d[..., 0], d[..., 1]), 2 * np.pi)
    write_exr(path, _sky_rgb(zen, az))
    return str(path)


def _args(tmp_path, **kw):
    return {
        "cache": str(tmp_path),
        "width": 64,  # the render's size (16:9 like the plate: the pose is the same at any resolution)
        "height": 36,
        "rotation_deg": list(ROT),
        "lens_mm": LENS,
        "sun_zenith_deg": SUN_ZENITH,
        "sun_azimuth_deg": SUN_AZIMUTH,
        **kw,
    }


def _batch(python, *args):
    proc = subprocess.run(
        [python, str(ROOT / "addon" / "batch.py"), *map(str, args)],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=300,
    )
    return proc, [json.loads(ln) for ln in proc.stdout.splitlines() if ln.strip()]


def _cli_estimate(plate, pose):
    argv = ["estimate", plate, "--projection", "perspective", "--linear", "--json"]
    argv += ["--focal-length", repr(pose["focal_length_mm"]), "--sensor-width", repr(pose["sensor_width_mm"])]
    argv += ["--tilt", repr(pose["tilt_deg"]), "--roll", repr(pose["roll_deg"])]
    argv += ["--north-offset", repr(pose["north_offset_deg"])]
    argv += ["--sun-zenith", repr(SUN_ZENITH), "--sun-azimuth", repr(SUN_AZIMUTH)]
    proc = run_core(argv)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("python", LINES)
def test_perspective_photo_from_the_sidebar_is_the_batch_and_cli_estimate(python, tmp_path):
    plate = _plate(tmp_path / "plate.exr")
    blend = tmp_path / "plate.blend"
    r = run_check(python, "perspective_parity", _args(tmp_path, plate=plate, blend=str(blend)))
    assert r["default_from_camera"] is True
    assert r["units"]["focal_length_mm"] == ["DISTANCE_CAMERA", "CAMERA"], r["units"]  # shown in mm
    assert r["units"]["sensor_width_mm"] == ["DISTANCE_CAMERA", "CAMERA"], r["units"]
    assert r["units"]["tilt"] == ["ANGLE", "ROTATION"] and r["units"]["roll"] == ["ANGLE", "ROTATION"]
    pose = r["pose"]
    assert pose["focal_length_mm"] == pytest.approx(LENS) and 11.0 < pose["tilt_deg"] < 13.0, pose
    runs = r["runs"]
    for label, run in runs.items():
        assert run["error"] is None, (label, run)
    ref = runs["background_camera"]
    assert abs(ref["T"] - T_TRUE) <= max(0.05, ref["sigma"]), ref  # the model's sky: the T it was made with
    for label in ("background_typed", "photo_typed", "photo_camera", "photo_camera_other_typed"):
        assert runs[label]["T"] == pytest.approx(ref["T"], abs=1e-6), (label, runs[label], ref)
    cli = _cli_estimate(plate, pose)
    assert cli["turbidity"] == pytest.approx(ref["T"], abs=1e-6), (cli["turbidity"], ref)
    common = ["--blend", blend, "--background", plate, "--linear", "--sun-zenith", SUN_ZENITH]
    common += ["--sun-azimuth", SUN_AZIMUTH, "--airlight-from", "color", "--airlight-color", 0.6, 0.65, 0.8]
    proc, lines = _batch(python, *common, "--sky-from", "background", "--output", tmp_path / "out.exr")
    assert proc.returncode == 0, proc.stderr[-3000:]
    (line,) = lines
    assert line["turbidity"] == pytest.approx(ref["T"], abs=1e-6), (line, ref)
    # the plate as a Sky Photo with Projection Perspective: the batch has no --focal-length, so it takes the
    # lens and pose from the scene camera, as the sidebar's From Scene Camera does
    proc, lines = _batch(python, *common, "--sky", plate, "--projection", "perspective", "--output", tmp_path / "p.exr")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert lines[0]["turbidity"] == pytest.approx(ref["T"], abs=1e-6), (lines, ref)
    proc, lines = _batch(
        python, *common, "--sky-from", "background", "--max-pixels", 1024, "--output", tmp_path / "no.exr"
    )
    assert proc.returncode == 2 and not lines, proc.stderr[-2000:]
    batch_words = proc.stderr.strip().splitlines()[-1].removeprefix("kasumi batch: error: ")
    assert "--max-pixels" in batch_words, batch_words
    assert r["max_pixels_refusal"].removeprefix("Error: ") == batch_words.replace("--max-pixels", "Largest Photo"), (
        r["max_pixels_refusal"],
        batch_words,
    )
    proc, _ = _batch(python, *common, "--sky-from", "background", "--samples", 60, "--output", tmp_path / "no.exr")
    assert proc.returncode == 2, proc.stderr[-2000:]
    batch_words = proc.stderr.strip().splitlines()[-1].removeprefix("kasumi batch: error: ")
    batch_words = batch_words.removesuffix(" (see --help)")  # argparse's pointer to the batch's own help
    assert r["samples_refusal"].removeprefix("Error: ") == batch_words.replace("--samples", "Samples"), (
        r["samples_refusal"],
        batch_words,
    )
    assert "heading is undefined" in r["straight_up_refusal"] and "--" not in r["straight_up_refusal"]


@pytest.mark.parametrize("python", LINES)
def test_photo_paths_survive_save_as_make_relative_absolute_and_find_missing(python, skies, tmp_path):
    os.makedirs(tmp_path / "photos")
    sky = str(shutil.copy(skies / "fisheye.exr", tmp_path / "photos" / "sky.exr"))
    plate = str(shutil.copy(skies / "pano.exr", tmp_path / "photos" / "plate.exr"))
    r = run_check(
        python,
        "blend_paths",
        {
            "dir": str(tmp_path),
            "sky": sky,
            "plate": plate,
            "sun_zenith_deg": SUN_ZENITH,
            "sun_azimuth_deg": SUN_AZIMUTH,
        },
    )
    real = {p: v[1] for p, v in r["set"].items()}
    assert real["sky_path"] == sky and real["background_path"] == plate
    # Make Paths Relative: the photos (Image datablocks) become //-relative; Blender leaves a plain
    # FILE_PATH string property absolute (bpath walks datablocks only)
    assert r["relative"]["sky_path"][0] == "//../photos/sky.exr", r["relative"]
    assert r["relative"]["background_path"][0] == "//../photos/plate.exr", r["relative"]
    assert r["probe_relative"] == sky
    # Save As two folders down: every path still names the same file, the relative ones rebased
    for stage in ("relative", "saved_as", "after_copy", "reopened", "absolute", "relative_again"):
        assert {p: v[1] for p, v in r[stage].items()} == real, (stage, r[stage])
    assert r["saved_as"]["sky_path"][0] == "//../../photos/sky.exr", r["saved_as"]
    assert r["saved_as"]["sequence_path"][0] == "//../../photos/", r["saved_as"]
    assert r["saved_as"]["camera_file"][0] == "//../../photos/camera.csv", r["saved_as"]
    assert r["after_copy"]["sequence_path"][0] == "//../../photos/"  # Save Copy: the session's file is the same
    assert r["absolute"]["sky_path"][0] == sky and r["absolute"]["background_path"][0] == plate
    assert r["relative_again"]["sky_path"][0] == "//../../photos/sky.exr"
    est = r["estimate_reopened"]
    assert est["error"] is None and abs(est["T"] - T_TRUE) < 0.02, est
    assert "sky photo not found" in r["missing"]["error"] and "Find Missing Files" in r["missing"]["error"]
    assert r["found"]["sky_path"][1] == str(tmp_path / "moved" / "sky.exr"), r["found"]
    assert r["estimate_found"]["error"] is None and abs(r["estimate_found"]["T"] - T_TRUE) < 0.02
    assert r["orphans_after_clear"] == 0


@pytest.mark.parametrize("python", LINES)
def test_packed_images_are_read_from_the_blend(python, skies, tmp_path):
    plate = _plate(tmp_path / "plate.exr")
    sky = str(shutil.copy(skies / "fisheye.exr", tmp_path / "sky.exr"))
    pano = str(shutil.copy(skies / "pano.exr", tmp_path / "pano.exr"))
    r = run_check(python, "packed_images", _args(tmp_path, plate=plate, sky=sky, pano=pano))
    assert not any(os.path.exists(p) for p in (plate, sky, pano))
    for source, run in r["runs"].items():
        assert run["error"] is None, (source, run)
        assert abs(run["T"] - T_TRUE) <= max(0.05, run["sigma"]), (source, run)
    assert len(r["packed"]) >= 3 and all(r["packed"]), r["packed"]
    assert r["temp_left"] == []  # the packed bytes' temporary copies are gone
    assert r["orphans"] == [0, 0], r["orphans"]


@pytest.mark.parametrize("python", LINES)
def test_linked_world_hdri_is_read_relative_to_its_library(python, skies, tmp_path):
    os.makedirs(tmp_path / "lib" / "hdri")
    pano = str(shutil.copy(skies / "pano.exr", tmp_path / "lib" / "hdri" / "pano.exr"))
    os.makedirs(tmp_path / "shots" / "deep")
    r = run_check(python, "linked_world", _args(tmp_path, pano=pano))
    assert r["linked"] and r["image_path"] == "//hdri/pano.exr", r  # relative to the library, not the shot
    assert r["run"]["error"] is None and abs(r["run"]["T"] - T_TRUE) < 0.02, r["run"]


MINE = (
    "estimate_turbidity",
    "visibility_class",
    "use_standard_view",
    "setup_compositor",
    "remove_compositor",
    "match_lighting",
    "estimate_sequence",
)
"""Every Kasumi operator that changes the scene: each refuses a linked scene before it makes anything."""


@pytest.mark.parametrize("python", LINES)
def test_linked_scene_is_refused_without_orphans(python, tmp_path):
    plate = _plate(tmp_path / "plate.exr")
    r = run_check(python, "linked_scene_operators", _args(tmp_path, plate=plate))
    assert r["library"]
    for op in MINE:
        res = r["ops"][op]
        assert res["error"] and "make it local" in res["error"], (op, res)
        assert res["orphans"] == 0 and not any(res["new"].values()), (op, res)
    assert r["turbidity"] == pytest.approx(4.0)
