"""addon/batch.py --sky-from world|background and --match-lighting (issue 12, issue 11's plate estimate).

A test scene whose world is a Preetham panorama (T = 3) turned 30 degrees by a Mapping node: the batch
estimates T from the world with the sun given in scene axes, lights the scene with Match the Lighting
and renders through the Kasumi group; the JSON line carries T and the lighting summary. Blender 4.5 and
5.3 (the two Python lines); each run costs 3-6 s.
"""

from __future__ import annotations

import json
import math
import os
import subprocess

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, ROOT, run_check

SUN_ZENITH, SUN_AZIMUTH, T_TRUE, TURN = 40.0, 135.0, 3.0, 30.0
LINES = [p for p in INTERPRETERS if p.id in ("bpy45", "bpy53")]
COLOR = ["--airlight-from", "color", "--airlight-color", "0.6", "0.65", "0.8"]


@pytest.fixture(scope="module")
def world_blend(tmp_path_factory):
    from core.fisheye import EquirectCamera
    from core.io import write_exr
    from core.sky.preetham import render_fisheye_sky

    d = tmp_path_factory.mktemp("batch_sources")
    pano = EquirectCamera(512, 256)
    write_exr(d / "pano.exr", render_fisheye_sky(pano, T_TRUE, math.radians(SUN_ZENITH), math.radians(SUN_AZIMUTH)))
    write_exr(d / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    # any interpreter can write the .blend: 4.2+ files open in every later Blender
    import sys

    from .bpy_harness import BLENDERS  # noqa: F401  (the same harness decides which exist)

    run_check(
        sys.executable,
        "save_world_scene",
        {"pano": str(d / "pano.exr"), "turn_deg": TURN, "blend": str(d / "world.blend")},
    )
    return d


def _batch(python, *args, timeout=300):
    proc = subprocess.run(
        [python, str(ROOT / "addon" / "batch.py"), *map(str, args)],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc, [json.loads(ln) for ln in proc.stdout.splitlines() if ln.strip()]


@pytest.mark.parametrize("python", LINES)
def test_batch_estimates_from_the_world_and_matches_the_lighting(python, world_blend, tmp_path):
    d = world_blend
    proc, lines = _batch(
        python,
        "--blend",
        d / "world.blend",
        "--sky-from",
        "world",
        "--sun-zenith",
        SUN_ZENITH,
        "--sun-azimuth",
        SUN_AZIMUTH + TURN,
        "--background",
        d / "bg.exr",
        "--output",
        tmp_path / "out.exr",
        "--match-lighting",
        *COLOR,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (line,) = lines
    assert abs(line["turbidity"] - T_TRUE) < 0.02, line
    assert line["inlier_fraction"] > 0.95 and line["sun_source"] == "given", line
    assert "HDRI world kept" in line["lighting"], line
    assert any("Kasumi Sun" in c for c in line["lighting_changes"]), line
    assert os.path.isfile(line["output"])


@pytest.mark.parametrize("python", LINES[:1])
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--sky-from", "world", "--turbidity", "2"], "--sky-from world estimates T once"),
        ([], "give --sky SKY (to estimate T), --sky-from world or background, or --turbidity T"),
        (["--sky-from", "sideways"], "--sky-from"),
    ],
)
def test_batch_sky_from_refusals(python, extra, words, world_blend, tmp_path):
    d = world_blend
    proc, lines = _batch(
        python,
        "--blend",
        d / "world.blend",
        "--background",
        d / "bg.exr",
        "--output",
        tmp_path / "out.exr",
        *COLOR,
        *extra,
    )
    assert proc.returncode == 2 and not lines, proc.stderr[-2000:]
    assert words in proc.stderr
    assert not any(tmp_path.iterdir())
