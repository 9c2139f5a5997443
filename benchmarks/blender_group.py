"""
Blender half of ``python -m benchmarks group`` (run by benchmarks/group.py)
=========================================================================

``python benchmarks/blender_group.py JSON_ARGS`` with a bpy interpreter, one
of two jobs (``args["job"]``):

``cost``
    The test scene at the requested size, set up once per airlight source
    (color, background, sky). For each source, ``rounds`` interleaved pairs
    of F12 (``render.render()``, Cycles, no file written) with the group and
    with the group node muted, the order alternating each round; then the
    compositor alone (the passes cached, no Render Layers) with the group
    against a stock haze comp (Mist -> Map Range -> Mix), interleaved the same
    way; then (``ablate``) the compositor alone with parts of the group muted,
    each interleaved with the full group, to show which nodes cost.
``setup``
    Set Up on the scene at the requested size (airlight from the background
    photo, the plate at the render size): seconds, peak resident memory
    (``ru_maxrss``, before and after: C allocations included) and the size of
    the saved .blend without and with Kasumi's maps.

Prints one line ``RESULT {json}``.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "sample_scenes")]

import bpy
import devload
from blender_recomposite import run_script, stock_comp  # the same stock Mist comp both benchmarks time
from small_scene import build_test_scene

PIXEL_INPUTS = ("Image", "Depth", "Airlight", "Background", "Ray Factor", "View Zenith", "Reference Zenith")
"""Group inputs that carry an image (per pixel) once the group is wired."""


def _stats(times, cpu) -> dict:
    return {
        "min_s": min(times),
        "median_s": statistics.median(times),
        "cpu_min_s": min(cpu),
        "cpu_median_s": statistics.median(cpu),
        "n": len(times),
    }


def _interleaved(fns: dict, rounds: int) -> dict:
    """Each of ``fns`` (name -> callable) once per round, the order rotating; one warm-up call each first.

    Wall seconds and this process's CPU seconds (all its threads): on a shared,
    loaded machine the wall time of a frame swells with the other jobs, its CPU
    time much less.
    """
    names = list(fns)
    for n in names:
        fns[n]()
    times = {n: [] for n in names}
    cpu = {n: [] for n in names}
    for r in range(rounds):
        for n in names[r % len(names) :] + names[: r % len(names)]:
            c0, t0 = time.process_time(), time.perf_counter()
            fns[n]()
            times[n].append(time.perf_counter() - t0)
            cpu[n].append(time.process_time() - c0)
    return {n: _stats(times[n], cpu[n]) for n in names}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _load():
    name, mod = devload.load(devload.stage())
    import importlib

    return mod, importlib.import_module(name + ".addon.pipeline.render")


def _scene(args):
    sc = build_test_scene(args["width"], args["height"], args["samples"])
    st = sc.kasumi
    st.cache_dir = os.path.join(args["out"], "cache", "")
    st.background_path = args["background"]
    st.sky_path = args["sky"]
    st.airlight_color = (0.6, 0.66, 0.8)
    return sc


def _outputs(nt):
    kinds = ("CompositorNodeComposite", "NodeGroupOutput", "CompositorNodeViewer")
    return [n.inputs[0] for n in nt.nodes if n.bl_idname in kinds]


def _point(nt, targets, src) -> list:
    old = [s.links[0].from_socket if s.links else None for s in targets]
    for s in targets:
        nt.links.new(src, s)
    return old


def _pixel_nodes(g) -> set:
    """Names of the group's nodes that get a per-pixel input (the rest depend only on T, h0, g)."""
    pixel, changed = set(), True
    while changed:
        changed = False
        for n in g.nodes:
            if n.name in pixel:
                continue
            for s in n.inputs:
                for lk in s.links:
                    src = lk.from_node
                    if (src.bl_idname == "NodeGroupInput" and lk.from_socket.name in PIXEL_INPUTS) or (
                        src.name in pixel
                    ):
                        pixel.add(n.name)
                        changed = True
    return pixel


def _parts(g) -> dict:
    """Parts of the group to mute for the ablation: name -> node names."""
    pixel = _pixel_nodes(g)
    inner = [n for n in g.nodes if n.bl_idname not in ("NodeGroupInput", "NodeGroupOutput")]

    def op(n):
        return getattr(n, "operation", "")

    parts = {
        "T-only nodes": [n.name for n in inner if n.name not in pixel],
        "edge fill (Dilate/Erode)": [n.name for n in inner if n.bl_idname == "CompositorNodeDilateErode"],
        "exponentials": [
            n.name for n in inner if n.name in pixel and (op(n) in ("EXPONENT", "POWER") or "Gamma" in n.bl_idname)
        ],
        "every pixel node": [n.name for n in inner if n.name in pixel],
    }
    return {k: v for k, v in parts.items() if v}


def _ablation(g, run, rounds) -> list:
    rows = []
    for part, names in _parts(g).items():
        nodes = [g.nodes[n] for n in names]

        def muted(nodes=nodes):
            for n in nodes:
                n.mute = True
            try:
                run()
            finally:
                for n in nodes:
                    n.mute = False

        res = _interleaved({"group": run, "without": muted}, rounds)
        rows.append({"part": part, "nodes": len(nodes), "group": res["group"], "without": res["without"]})
    return rows


def _old_group(mod, path: str, like):
    """The group as another checkout's ``node_group.py`` builds it (the baseline of a before/after run)."""
    import types

    pkg = mod.__name__
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace("from .. import compat", f"from {pkg}.addon import compat").replace("from ...", f"from {pkg}.")
    old = types.ModuleType(f"{pkg}_old_node_group")
    exec(compile(text, path, "exec"), old.__dict__)
    import importlib

    rule = importlib.import_module(pkg + ".core.scattering.node_rule").node_rule()
    g = bpy.data.node_groups.new("Kasumi Aerial Perspective (before)", "CompositorNodeTree")
    old._build(g, rule)
    if [s.name for s in g.interface.items_tree] != [s.name for s in like.interface.items_tree]:
        raise RuntimeError(f"{path}: the baseline group has other sockets")
    return g


def _cost_source(args, mod, pipeline, sc, source) -> dict:
    wiring, compat = mod.addon.compositor.wiring, mod.addon.compat
    sc.kasumi.airlight_from = source
    wiring.setup(sc)
    for vl in sc.view_layers:
        vl.use_pass_mist = True  # the stock comp's input
    gn = wiring.group_node(sc)
    new = gn.node_tree
    old = _old_group(mod, args["before"], new) if args.get("before") else None
    st = sc.kasumi
    state = {"i": 0}

    def render(tree, mute=False):
        state["i"] += 1
        st.turbidity = 2.0 + 0.37 * (state["i"] % 9)
        if gn.node_tree != tree:
            gn.node_tree = tree
        gn.mute = mute
        try:
            bpy.ops.render.render()
        finally:
            gn.mute = False

    cases = {"group": lambda: render(new), "muted": lambda: render(new, True)}
    if old is not None:
        cases["before"] = lambda: render(old)
    out = {"source": source, "f12": _interleaved(cases, args["rounds"])}
    passes = pipeline.render_passes(sc)
    nt = compat.compositor_tree(sc)
    with pipeline.cached_passes(sc, passes) as cache:  # the Render Layers node muted: render() only composites
        targets = _outputs(nt)
        stock = stock_comp(nt, compat, cache.node.outputs["Combined"], cache.node.outputs["Mist"])
        kasumi_src = targets[0].links[0].from_socket

        def comp_stock():
            _point(nt, targets, stock)
            try:
                render(new)
            finally:
                _point(nt, targets, kasumi_src)

        cases = {"group": cases["group"], "stock": comp_stock} | ({"before": cases["before"]} if old else {})
        out["compositor"] = _interleaved(cases, args["rounds"])
        if args.get("ablate"):
            out["ablation"] = _ablation(new, cases["group"], max(3, args["rounds"] // 2))
    gn.node_tree = new
    out["group_nodes"] = len(new.nodes)
    out["before_nodes"] = len(old.nodes) if old is not None else None
    return out


def job_cost(args) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mod, pipeline = _load()
    sc = _scene(args)
    res = {"blender": ".".join(map(str, bpy.app.version)), "width": args["width"], "height": args["height"]}
    res["sources"] = [
        _cost_source({**args, "ablate": args.get("ablate") and s == "color"}, mod, pipeline, sc, s)
        for s in args["sources"]
    ]
    return res


def job_setup(args) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mod, _pipeline = _load()
    sc = _scene(args)
    sc.kasumi.airlight_from = args.get("source", "background")
    bare = os.path.join(args["out"], f"bare_{args['width']}x{args['height']}.blend")
    bpy.ops.wm.save_as_mainfile(filepath=bare, compress=False)
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    mod.addon.compositor.wiring.setup(sc)
    seconds = time.perf_counter() - t0
    rss1 = _rss_mb()
    saved = os.path.join(args["out"], f"setup_{args['width']}x{args['height']}.blend")
    t0 = time.perf_counter()
    bpy.ops.wm.save_as_mainfile(filepath=saved, compress=False)
    save_s = time.perf_counter() - t0
    rss2 = _rss_mb()
    maps = {
        k: list(img.size) if img is not None else None
        for k, img in ((k, bpy.data.images.get(n)) for k, n in mod.addon.compositor.view_maps.image_names(sc).items())
    }
    return {
        "blender": ".".join(map(str, bpy.app.version)),
        "width": args["width"],
        "height": args["height"],
        "source": sc.kasumi.airlight_from,
        "setup_s": seconds,
        "save_s": save_s,
        "rss_before_mb": rss0,
        "rss_peak_mb": rss1,
        "rss_peak_with_save_mb": rss2,
        "blend_bare_mb": os.path.getsize(bare) / 2**20,
        "blend_setup_mb": os.path.getsize(saved) / 2**20,
        "maps": maps,
    }


def main(args):
    res = {"cost": job_cost, "setup": job_setup}[args["job"]](args)
    sys.stdout.write("RESULT " + json.dumps(res) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    run_script(main)
