"""
Background plate for the sample scene
=====================================

Renders the "background photo" of the demo with the bpy module: the view of
the Asukadera scene (same camera, same sun, same exposure) *without* the
temple -- the ground, fields, tree groves and the hills of Asuka under
Blender's physically based Preetham sky texture (the world of the .blend,
T = ``sky_turbidity`` of the builder, 2.94 by default). The result stands in
for a telephoto photo taken from the observer's position today; the CG temple
is composited over it.

Why rendered and not extracted from a real fisheye photo: the horizon of the
shipped all-sky photos (../shared/data/sky_photos/) is a thin, distorted rim
at 180 degrees over 1500-2000 px, so a 4-degree telephoto crop would be about
40 px wide. Rendering from the same .blend keeps sky and background in one
exposure (what Eq. 4 of the paper wants when the airlight is taken from the
sky in the background, ``--airlight-from background``) and makes the
composite's geometry consistent (same horizon, same camera).

Run::

    .venv/bin/python sample_scenes/make_background.py --blend SCENE.blend --out plate.png \
        [--resolution W H] [--samples N]

Writes an 8-bit sRGB PNG (like a camera's JPEG, but lossless so that
"untouched background" can be checked exactly) and prints one JSON line.

Public functions: :func:`render_plate`, :func:`main`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["main", "render_plate"]


def _haze(rgb, depth, turbidity: float, height_m: float):
    """Aerial perspective of the plate itself (a real photo has it): Eq. 2
    with the core's spectral attenuation Gamma_c(T, s) (Eq. 3, Canon EOS 5D
    default sensitivities) and, as airlight, the colour of the plate's own
    sky at the top of each column (the same azimuth, about 1 degree above
    the horizon). Sky pixels (no depth) are left as rendered."""
    import numpy as np

    from core.scattering.attenuation import gamma_spectral

    sky = depth > 1e9
    h, w = depth.shape
    rows = max(1, h // 20)
    top = rgb[:rows]
    top_sky = sky[:rows]
    col_air = np.where(
        top_sky.any(axis=0)[:, None],
        (top * top_sky[..., None]).sum(axis=0) / np.maximum(top_sky.sum(axis=0), 1)[:, None],
        np.nan,
    )
    if np.all(np.isnan(col_air)):
        air = np.median(rgb[sky], axis=0) if sky.any() else np.full(3, 0.5)
        col_air = np.broadcast_to(air, (w, 3))
    else:
        fill = np.nanmean(col_air, axis=0)
        col_air = np.where(np.isnan(col_air), fill, col_air)
    # The Z pass is not anti-aliased: an edge pixel that mixes hill and sky
    # has the sky's 1e10. Give such pixels their nearest object's depth; the
    # sky part of the mix is ~ the airlight already, so hazing it is harmless.
    import cv2

    near = cv2.erode(np.where(sky, np.float32(3e10), depth.astype(np.float32)), np.ones((3, 3), np.uint8))
    edge = sky & (near < 1e9)
    depth = np.where(edge, near, depth)
    sky = sky & ~edge
    s = np.where(sky, 0.0, depth).astype(np.float64)
    g = gamma_spectral(turbidity, s, height_m)
    out = rgb * g + col_air[None, :, :] * (1.0 - g)
    return np.where(sky[..., None], rgb, out).astype(np.float32)


def render_plate(blend: str, out: str, resolution=None, samples: int | None = None, haze: bool = True) -> dict:
    """Render the temple-less view of ``blend`` to ``out`` (PNG, 8-bit sRGB)."""
    import bpy

    repo = Path(__file__).resolve().parents[1]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    from core.io import exr_find_channel, exr_layer_rgba, read_exr_channels, write_png

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    sc = bpy.context.scene
    temple = bpy.data.collections.get("Asukadera")
    env = bpy.data.collections.get("Environment")
    if temple is None or env is None:
        raise SystemExit(f"error: {blend} is not a Kasumi sample scene (no Asukadera/Environment collections)")
    # (Collection.all_objects segfaults in bpy 4.5 right after open_mainfile; .objects is safe)
    temple.hide_render = True
    for ob in env.objects:
        ob.visible_camera = True
    r = sc.render
    r.film_transparent = False
    if resolution:
        r.resolution_x, r.resolution_y = resolution
    if samples:
        sc.cycles.samples = samples
    vl = sc.view_layers[0]
    vl.use_pass_z = True
    if hasattr(r.image_settings, "media_type"):  # Blender 5.0
        r.image_settings.media_type = "MULTI_LAYER_IMAGE"
    r.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    r.image_settings.color_depth = "32"
    outp = Path(out).resolve()
    tmp_exr = outp.with_name(outp.stem + ".part.exr")
    r.filepath = str(tmp_exr)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    ch = read_exr_channels(tmp_exr)
    rgb, _alpha, _prefix = exr_layer_rgba(ch)
    zname = exr_find_channel(ch, "Depth.Z", "ViewLayer.Depth.Z", "Z", "Depth.V", "ViewLayer.Depth.V")
    if zname is None:
        raise SystemExit(f"error: no depth pass in the plate render (channels: {sorted(ch)[:8]})")
    turbidity = float(sc.world.node_tree.nodes["Sky Texture"].turbidity) if sc.world else 2.94
    height = float(sc.get("kasumi_observer_height_m", 40.0))
    if haze:
        rgb = _haze(rgb, ch[zname], turbidity, height)
    write_png(outp, rgb)
    tmp_exr.unlink()
    return {
        "output": str(outp),
        "seconds": round(time.perf_counter() - t0, 2),
        "resolution": [r.resolution_x, r.resolution_y],
        "samples": sc.cycles.samples,
        "haze_turbidity": turbidity if haze else None,
        "observer_height_m": height,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Render the background plate of the Asukadera sample scene.")
    p.add_argument("--blend", required=True)
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"))
    p.add_argument("--samples", type=int)
    p.add_argument("--no-haze", action="store_true", help="skip the plate's own aerial perspective")
    a = p.parse_args(argv)
    if not Path(a.blend).is_file():
        p.error(f"{a.blend}: no such .blend")
    info = render_plate(a.blend, a.out, a.resolution, a.samples, haze=not a.no_haze)
    print(json.dumps(info), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] if "--" not in sys.argv else sys.argv[sys.argv.index("--") + 1 :]))
