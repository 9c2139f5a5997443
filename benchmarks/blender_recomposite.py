"""
Blender half of ``./dev.sh bench recomposite`` (run by benchmarks/recomposite.py)
===============================================================================

``python benchmarks/blender_recomposite.py JSON_ARGS`` with a bpy interpreter. It

1. builds a scene (ground to the horizon and two boxes seen from 40 m) at
   the requested size, sets up the Kasumi group (Render Layers -> group ->
   output) and renders the passes once (Cycles, few samples);
2. times the compositor alone on those cached passes (the render result
   cached, no file written): the Kasumi group after each change of T, and
   in the same process a stock haze comp (Mist -> Map Range -> Mix);
3. times writing the composite (PNG and 32-bit EXR) separately;
4. times an animation render (Ctrl+F12, 3 frames) with the group and with
   it bypassed: the group's per-frame overhead;
5. times Estimate Turbidity click to result (``bpy.ops.kasumi.estimate_turbidity``)
   on the given JPEG, cold (first call: lazy imports) and warm, beside the
   core's ``estimate_turbidity`` called directly.

Prints one line ``RESULT {json}``.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "sample_scenes")]

import bpy
import devload
from small_scene import build_test_scene


def _median_times(fn, repeat: int) -> dict:
    """Run ``fn(i)`` repeat + 1 times; the first (warm-up) is reported apart."""
    times = []
    for i in range(repeat + 1):
        t0 = time.perf_counter()
        fn(i)
        times.append(time.perf_counter() - t0)
    rest = times[1:]
    return {
        "median_s": statistics.median(rest),
        "min_s": min(rest),
        "max_s": max(rest),
        "first_s": times[0],
        "n": len(rest),
    }


def _estimate_timing(args, st, est):
    """Estimate Turbidity click (operator) to result, cold then warm, beside the core called directly."""
    st.sky_path = args["sky"]
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    st.write_diagnostics = False
    heavy = [m for m in ("scipy", "cv2", "colour") if m in sys.modules]
    clicks = _median_times(lambda i: bpy.ops.kasumi.estimate_turbidity(), args["repeat"] // 2 + 1)
    opts = est.EstimateOptions(sun_zenith_deg=args["sun_zenith_deg"], sun_azimuth_deg=args["sun_azimuth_deg"])
    direct = _median_times(lambda i: est.estimate_turbidity(args["sky"], opts), args["repeat"] // 2)
    return heavy, {
        "cold_s": clicks["first_s"],
        "warm_median_s": clicks["median_s"],
        "core_direct_median_s": direct["median_s"],
        "turbidity": st.turbidity,
        "n": clicks["n"],
    }


def stock_comp(nt, compat, image_out, mist_out):
    """The stock haze comp an artist builds by hand: Mist -> Map Range -> Mix(image, fog colour)."""
    mr = nt.nodes.new("CompositorNodeMapRange" if not compat.IS50 else "ShaderNodeMapRange")
    nt.links.new(mist_out, mr.inputs[0])
    mr.inputs[1].default_value, mr.inputs[2].default_value = 0.0, 1.0
    mr.inputs[3].default_value, mr.inputs[4].default_value = 0.0, 0.8
    if compat.IS50:
        mix = nt.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        nt.links.new(mr.outputs[0], mix.inputs["Factor"])
        nt.links.new(image_out, mix.inputs[6])
        mix.inputs[7].default_value = (0.6, 0.66, 0.8, 1.0)
        return mix.outputs[2]
    mix = nt.nodes.new("CompositorNodeMixRGB")
    nt.links.new(mr.outputs[0], mix.inputs[0])
    nt.links.new(image_out, mix.inputs[1])
    mix.inputs[2].default_value = (0.6, 0.66, 0.8, 1.0)
    return mix.outputs[0]


def _swap_output(nt, out_socket, sources):
    """Point the final output and the viewers at ``sources`` (one socket); returns the links it replaced."""
    old = []
    for sock in out_socket:
        old.append(sock.links[0].from_socket if sock.links else None)
        nt.links.new(sources, sock)
    return old


def _compositor_rows(sc, mod, pipeline, passes, out, repeat):
    """Compositor-only runs (cached passes, no file) with the Kasumi group and with the stock comp."""
    compat, st = mod.addon.compat, sc.kasumi
    nt = compat.compositor_tree(sc)
    targets = [
        n.inputs[0]
        for n in nt.nodes
        if n.bl_idname in ("CompositorNodeComposite", "NodeGroupOutput", "CompositorNodeViewer")
    ]
    rows = []
    with pipeline.cached_passes(sc, passes) as cache:

        def group_run(i):
            st.turbidity = 2.0 + 0.37 * i
            bpy.ops.render.render(write_still=False)

        rows.append({"case": "kasumi_group_compositor", **_median_times(group_run, repeat)})
        stock = stock_comp(nt, compat, cache.node.outputs["Combined"], cache.node.outputs["Mist"])
        old = _swap_output(nt, targets, stock)
        rows.append(
            {
                "case": "stock_mist_comp_compositor",
                **_median_times(lambda i: bpy.ops.render.render(write_still=False), repeat),
            }
        )
        for sock, src in zip(targets, old, strict=True):
            if src is not None:
                nt.links.new(src, sock)
        for ext in ("png", "exr"):
            path = os.path.join(out, f"kasumi.{ext}")
            rows.append(
                {
                    "case": f"kasumi_group_write_{ext}",
                    **_median_times(lambda i: pipeline.render_frame(sc, path), repeat),
                }
            )
    return rows


def _animation_rows(sc, mod, out, frames=3):
    """Ctrl+F12 over ``frames`` frames: with the group, then with the group bypassed (same render)."""
    compat = mod.addon.compat
    nt = compat.compositor_tree(sc)
    targets = [n.inputs[0] for n in nt.nodes if n.bl_idname in ("CompositorNodeComposite", "NodeGroupOutput")]
    gn = mod.addon.compositor.wiring.group_node(sc)
    ims = sc.render.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "IMAGE"
    ims.file_format = "PNG"
    sc.frame_start, sc.frame_end = 1, frames
    rows = []
    for case in ("kasumi_group_animation", "stock_no_haze_animation"):
        if case.startswith("stock"):
            _swap_output(nt, targets, gn.inputs["Image"].links[0].from_socket)
        sc.render.filepath = os.path.join(out, case + "_")
        t0 = time.perf_counter()
        bpy.ops.render.render(animation=True)
        per = (time.perf_counter() - t0) / frames
        rows.append({"case": case, "median_s": per, "min_s": per, "max_s": per, "first_s": per, "n": frames})
    return rows


def main(args):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    name, mod = devload.load(devload.stage())
    import importlib

    pipeline = importlib.import_module(name + ".addon.pipeline.render")
    est = importlib.import_module(name + ".core.estimation")
    out = args["out"]
    sc = build_test_scene(args["width"], args["height"], args["samples"])
    st = sc.kasumi
    st.cache_dir = os.path.join(out, "cache", "")
    st.background_path = args["background"]
    st.airlight_from = "color"
    st.airlight_color = (0.6, 0.66, 0.8)
    res = {"blender": ".".join(map(str, bpy.app.version)), "width": args["width"], "height": args["height"]}
    if args.get("sky"):
        res["heavy_before_estimate"], res["estimate"] = _estimate_timing(args, st, est)
    t0 = time.perf_counter()
    mod.addon.compositor.wiring.setup(sc)
    res["setup_seconds"] = time.perf_counter() - t0
    for vl in sc.view_layers:
        vl.use_pass_mist = True  # the stock comp's input, in the same cached render
    t0 = time.perf_counter()
    passes = pipeline.render_passes(sc)
    res["pass_render_seconds"] = time.perf_counter() - t0
    rows = _compositor_rows(sc, mod, pipeline, passes, out, args["repeat"])
    rows += _animation_rows(sc, mod, out)
    res["recomposite"] = rows
    by = {r["case"]: r["median_s"] for r in rows}
    res["group_over_stock"] = by["kasumi_group_compositor"] / by["stock_mist_comp_compositor"]
    res["group_overhead_per_frame_s"] = by["kasumi_group_animation"] - by["stock_no_haze_animation"]
    sys.stdout.write("RESULT " + json.dumps(res) + "\n")
    sys.stdout.flush()


def run_script(main) -> None:
    """``main(json.loads(argv[1]))``, then ``os._exit`` on every path: a pip-bpy process can hang in its normal
    interpreter exit (both Blender benchmark scripts end this way)."""
    try:
        main(json.loads(sys.argv[1]))
    except BaseException:
        import traceback

        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    run_script(main)
