"""
Blender half of ``kasumi bench recomposite`` (run by core/bench/recomposite.py)
===============================================================================

``python addon/bench_recomposite.py JSON_ARGS`` with a bpy interpreter. It

1. builds a scene (ground to the horizon and two boxes seen from 40 m) at
   the requested size, renders the passes once (Cycles, few samples) and sets
   up the Kasumi compositor;
2. times re-compositing after each change of T (the update callback that
   rewrites the node group, the compositor run and writing the file), for
   PNG and EXR output, first run (loads the cached EXRs) reported apart;
3. times the baseline in the same process: the stock compositor path, an
   Image node of the same cached passes straight to the output, same files;
4. times Estimate Turbidity click to result (``bpy.ops.kasumi.estimate_turbidity``)
   on the given JPEG, cold (first call: lazy imports) and warm, beside the
   core's ``estimate_turbidity`` called directly.

Prints one line ``RESULT {json}``.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import bpy  # noqa: E402

import devload  # noqa: E402


def build_test_scene(width=64, height=36, samples=4):
    """A ground plane to the horizon and two boxes, seen from 40 m up."""
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.samples = samples
    sc.cycles.use_denoising = False
    sc.cycles.device = "CPU"
    sc.render.threads_mode = "FIXED"
    sc.render.threads = 2
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = width, height, 100
    cam_data = bpy.data.cameras.new("Cam")
    cam_data.lens = 35.0
    cam_data.clip_end = 1e6
    cam = bpy.data.objects.new("Cam", cam_data)
    cam.location = (0.0, 0.0, 40.0)
    cam.rotation_euler = (math.radians(88.0), 0.0, math.radians(-10.0))
    sc.collection.objects.link(cam)
    sc.camera = cam
    bpy.ops.mesh.primitive_plane_add(size=60000.0, location=(0.0, 20000.0, 0.0))
    bpy.ops.mesh.primitive_cube_add(size=600.0, location=(-300.0, 3500.0, 300.0))
    bpy.ops.mesh.primitive_cube_add(size=30.0, location=(40.0, 300.0, 40.0))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40.0), 0.0, math.radians(30.0))
    sc.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    sc.world = world
    return sc


def main(args):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    name, mod = devload.load(devload.stage())
    import importlib  # noqa: PLC0415

    pipeline = importlib.import_module(name + ".addon.pipeline")
    node_group = importlib.import_module(name + ".addon.node_group")
    est = importlib.import_module(name + ".core.estimation")
    out = args["out"]
    sc = build_test_scene(args["width"], args["height"], args["samples"])
    st = sc.kasumi
    st.cache_dir = os.path.join(out, "cache", "")
    st.background_path = args["background"]
    st.airlight_from = "color"
    st.airlight_color = (0.6, 0.66, 0.8)
    res = {"blender": ".".join(map(str, bpy.app.version)), "width": args["width"], "height": args["height"]}
    # Estimate turbidity first, click (operator) to result: cold (nothing heavy imported yet), then warm
    if args.get("sky"):
        st.sky_path = args["sky"]
        st.sun_mode = "MANUAL"
        st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
        st.write_diagnostics = False
        res["heavy_before_estimate"] = [m for m in ("scipy", "cv2", "colour") if m in sys.modules]
        clicks = []
        for _ in range(args["repeat"] // 2 + 2):
            t0 = time.perf_counter()
            bpy.ops.kasumi.estimate_turbidity()
            clicks.append(time.perf_counter() - t0)
        opts = est.EstimateOptions(sun_zenith_deg=args["sun_zenith_deg"], sun_azimuth_deg=args["sun_azimuth_deg"])
        direct = []
        for _ in range(args["repeat"] // 2 + 1):
            t0 = time.perf_counter()
            r = est.estimate_turbidity(args["sky"], opts)
            direct.append(time.perf_counter() - t0)
        res["estimate"] = {"cold_s": clicks[0], "warm_median_s": statistics.median(clicks[1:]),
                           "core_direct_median_s": statistics.median(direct), "turbidity": st.turbidity,
                           "core_decode_s": r.get("decode_seconds"), "n": len(clicks) - 1}
    t0 = time.perf_counter()
    pipeline.setup(sc, render=True)
    res["setup_seconds"] = time.perf_counter() - t0
    Ts = [2.0 + 0.37 * i for i in range(args["repeat"] + 1)]
    rows = []
    for ext in ("png", "exr"):
        times, t_update = [], []
        for i, T in enumerate(Ts):
            t0 = time.perf_counter()
            st.turbidity = T  # update callback: new weights/rates into the group
            t1 = time.perf_counter()
            pipeline.recomposite(sc, os.path.join(out, f"kasumi_T.{ext}"))
            t2 = time.perf_counter()
            if i == 0 and ext == "png":
                res["first_run_seconds"] = t2 - t0
                continue
            times.append(t2 - t0)
            t_update.append(t1 - t0)
        rows.append({"case": f"kasumi_{ext}", "median_s": statistics.median(times), "min_s": min(times),
                     "max_s": max(times), "update_median_s": statistics.median(t_update), "n": len(times)})
    # per-pixel airlight (Eq. 4 from the photo's sky): a T change also recomputes the airlight map
    st.airlight_from = "background"
    pipeline.setup(sc, render=False)
    times, t_update = [], []
    for i, T in enumerate(Ts):
        t0 = time.perf_counter()
        st.turbidity = T + 0.11
        t1 = time.perf_counter()
        pipeline.recomposite(sc, os.path.join(out, "kasumi_airlight_bg.png"))
        if i:
            times.append(time.perf_counter() - t0)
            t_update.append(t1 - t0)
    rows.append({"case": "kasumi_png_airlight_photo", "median_s": statistics.median(times), "min_s": min(times),
                 "max_s": max(times), "update_median_s": statistics.median(t_update), "n": len(times)})
    st.airlight_from = "color"
    pipeline.setup(sc, render=False)
    # baseline: the stock path (cached passes -> output), no Kasumi group
    nt = node_group.compositor_tree(sc)
    gn = node_group.find_group_node(sc)
    src = gn.inputs["Image"].links[0].from_socket
    for n in nt.nodes:
        if n.bl_idname in ("CompositorNodeComposite", "NodeGroupOutput") and n.inputs and n.inputs[0].links:
            dst = n.inputs[0]
            nt.links.new(src, dst)
    for ext in ("png", "exr"):
        times = []
        for i in range(args["repeat"] + 1):
            t0 = time.perf_counter()
            pipeline.recomposite(sc, os.path.join(out, f"baseline.{ext}"))
            if i:
                times.append(time.perf_counter() - t0)
        rows.append({"case": f"stock_image_node_{ext}", "median_s": statistics.median(times), "min_s": min(times),
                     "max_s": max(times), "update_median_s": 0.0, "n": len(times)})
    res["recomposite"] = rows

    sys.stdout.write("RESULT " + json.dumps(res) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    # os._exit on every path: a pip-bpy process can hang in its normal interpreter exit
    try:
        main(json.loads(sys.argv[1]))
    except BaseException:  # noqa: BLE001
        import traceback

        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)
