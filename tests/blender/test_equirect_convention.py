"""Kasumi's equirectangular convention is Blender's: a world lit by an Environment Texture of a
panorama with one bright spot lights a diffuse sphere from the direction Kasumi reports for the
spot (issue 11).

The bpy side runs as a subprocess of this interpreter (bpy 4.5 in .venv) under a timeout: it
renders the sphere with Cycles from straight above with an orthographic camera (image right =
+X = east, image up = +Y = north), so the brightest point of the Lambertian sphere is where its
normal points at the light.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from core.fisheye import EquirectCamera
from core.io import SkyImage, read_image, write_exr
from core.sun.detect import detect_sun

from .bpy_harness import BPY_TIMEOUT_S, _has_bpy

SPOT_ZENITH_DEG, SPOT_AZIMUTH_DEG = 50.0, 60.0

SCRIPT = textwrap.dedent("""
    import json, sys
    import bpy
    pano, out, turn = sys.argv[-3], sys.argv[-2], float(sys.argv[-1])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = 64
    sc.render.resolution_x = sc.render.resolution_y = 96
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.view_settings.view_transform = "Standard"
    world = bpy.data.worlds.new("W")
    sc.world = world
    world.use_nodes = True
    nt = world.node_tree
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(pano)
    env.interpolation = "Closest"
    nt.links.new(env.outputs["Color"], nt.nodes["Background"].inputs["Color"])
    if turn:  # the world turned by a Mapping node, as artists rotate an HDRI
        coord, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value[2] = turn
        nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
        nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    bpy.ops.mesh.primitive_uv_sphere_add(segments=96, ring_count=48, radius=1.0)
    bpy.ops.object.shade_smooth()
    mat = bpy.data.materials.new("M")
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Roughness"].default_value = 1.0
    for name in ("Specular IOR Level", "Specular"):
        if name in bsdf.inputs:
            bsdf.inputs[name].default_value = 0.0
    bpy.context.object.data.materials.append(mat)
    cam = bpy.data.cameras.new("C")
    cam.type = "ORTHO"
    cam.ortho_scale = 2.0
    co = bpy.data.objects.new("C", cam)
    sc.collection.objects.link(co)
    co.location = (0.0, 0.0, 10.0)  # looking down -Z; image up = +Y
    sc.camera = co
    sc.render.filepath = out
    bpy.ops.render.render(write_still=True)
    print(json.dumps({"ok": True}))
""")


def _panorama(w=512, h=256):
    """A dim uniform sky with one small, very bright spot at (SPOT_ZENITH_DEG, SPOT_AZIMUTH_DEG)."""
    cam = EquirectCamera(w, h)
    rgb = np.full((h, w, 3), 0.02, np.float32)
    x, y = cam.direction_to_pixel(math.radians(SPOT_ZENITH_DEG), math.radians(SPOT_AZIMUTH_DEG))
    xi, yi = int(round(float(x))), int(round(float(y)))
    rgb[yi - 1 : yi + 2, xi - 1 : xi + 2] = 5000.0
    return rgb, cam


@pytest.mark.skipif(not _has_bpy(sys.executable), reason="bpy is not installed in this interpreter")
@pytest.mark.parametrize("turn_deg", [0.0, 40.0], ids=["plain", "mapping-turned"])
def test_world_lights_from_the_direction_kasumi_reports(tmp_path, turn_deg):
    """With a Mapping node turning the HDRI by R about Z, Kasumi reads it with north_offset_of_mapping(R)."""
    from core.fisheye.equirect import north_offset_of_mapping

    rgb, _ = _panorama()
    pano = tmp_path / "pano.exr"
    write_exr(pano, rgb)
    cam = EquirectCamera(rgb.shape[1], rgb.shape[0], north_offset_deg=north_offset_of_mapping(math.radians(turn_deg)))
    # Kasumi's reading of the panorama
    det = detect_sun(SkyImage(rgb, np.zeros(rgb.shape[:2], bool), np.zeros(rgb.shape[:2], bool)), cam)
    assert det is not None
    k = EquirectCamera.blender_direction(math.radians(det.zenith_deg), math.radians(det.azimuth_deg))
    # Blender's lighting of a diffuse sphere by that world
    script = tmp_path / "render.py"
    script.write_text(SCRIPT)
    out = tmp_path / "sphere.exr"
    p = subprocess.run(
        [sys.executable, str(script), str(pano), str(out), str(math.radians(turn_deg))],
        capture_output=True,
        text=True,
        timeout=BPY_TIMEOUT_S,
    )
    assert p.returncode == 0 and out.exists(), p.stderr[-2000:]
    img = read_image(out).rgb.mean(axis=2)
    n = img.shape[0]
    yy, xx = np.mgrid[:n, :n]
    px = (xx - (n - 1) / 2) / (n / 2)  # +X east
    py = -(yy - (n - 1) / 2) / (n / 2)  # +Y north (image up)
    on = px**2 + py**2 < 0.95
    hot = on & (img >= np.percentile(img[on], 99))
    w = img[hot]
    nx, ny = float(np.sum(w * px[hot]) / w.sum()), float(np.sum(w * py[hot]) / w.sum())
    nz = math.sqrt(max(0.0, 1 - nx * nx - ny * ny))
    b = np.array([nx, ny, nz]) / math.hypot(nx, ny, nz)
    angle = math.degrees(math.acos(float(np.clip(np.dot(b, k), -1, 1))))
    print("blender", b.round(3).tolist(), "kasumi", k.round(3).tolist(), "angle", round(angle, 2))
    assert angle < 6.0, (b.tolist(), k.tolist(), json.dumps({"zenith": det.zenith_deg, "azimuth": det.azimuth_deg}))
    assert abs(det.zenith_deg - SPOT_ZENITH_DEG) < 1.0
    assert abs((det.azimuth_deg - SPOT_AZIMUTH_DEG - turn_deg + 180) % 360 - 180) < 1.0
