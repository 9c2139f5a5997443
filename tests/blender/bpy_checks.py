"""
Blender-side halves of the tests in tests/blender/ (run in a subprocess)
========================================================================

``python bpy_checks.py CHECK [JSON_ARGS]`` with the interpreter that has
the bpy module under test (4.5 or 5.0). Each check prints one line
``RESULT {json}`` that the pytest side asserts on; a failed assertion here
exits non-zero with the traceback on stderr.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "sample_scenes")]

import bpy
import devload
from artist_tree_checks import *  # noqa: F403  (the artist's own compositor: test_artist_tree.py)
from batch import purge_session_tempdir as _purge_session_tempdir
from check_io import load_kasumi
from check_io import result as _result
from group_checks import *  # noqa: F403  (the node-group checks: test_node_group.py)
from jobs_checks import *  # noqa: F403  (long work, progress and cancel: test_jobs.py)
from lighting_checks import *  # noqa: F403  (Match the Lighting: test_lighting.py)
from own_file_checks import *  # noqa: F403  (the artist's own file: test_own_file.py)
from sequence_checks import *  # noqa: F403  (Estimate Sky Sequence: test_sequence.py)
from sidebar_checks import *  # noqa: F403  (the sidebar's inputs and sky sources: test_sidebar.py)
from small_scene import build_test_scene
from words_checks import *  # noqa: F403  (the sidebar's words: test_words.py)

HEAVY = ("scipy", "colour", "cv2", "OpenEXR")


_load = load_kasumi


# ---------------------------------------------------------------- register
def _is_timer(f) -> bool:
    try:
        return bool(bpy.app.timers.is_registered(f))
    except (TypeError, ValueError):
        return False


def check_register(args):
    import addon_utils

    heavy_before = [m for m in HEAVY if m in sys.modules]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    directory = devload.stage()
    t0 = time.perf_counter()
    name, mod = devload.load(directory)
    t_register = time.perf_counter() - t0
    heavy_after = [m for m in HEAVY if m in sys.modules and m not in heavy_before]
    ids = [c.bl_idname for c in mod.addon._CLASSES if hasattr(c, "bl_idname")]
    cycles = []
    for _ in range(2):
        addon_utils.disable(name, default_set=True)
        gone = not hasattr(bpy.types.Scene, "kasumi") and "estimate_turbidity" not in dir(bpy.ops.kasumi)
        panels_gone = all(not hasattr(bpy.types, i) for i in ids if "_PT_" in i)
        addon_utils.enable(name, default_set=True)
        back = hasattr(bpy.types.Scene, "kasumi") and "estimate_turbidity" in dir(bpy.ops.kasumi)
        panels_back = all(hasattr(bpy.types, i) for i in ids if "_PT_" in i)
        cycles.append([gone, panels_gone, back, panels_back])
    # nothing deferred either: no timer of the add-on's (one used to import the heavy modules
    # 3 s after every GUI start)
    timers = sorted(
        f"{m}.{k}"
        for m, mm in list(sys.modules.items())
        if m.startswith(name) and mm
        for k, f in vars(mm).items()
        if callable(f) and _is_timer(f)
    )
    sc = bpy.context.scene
    _result(
        module=name,
        register_seconds=t_register,
        heavy=heavy_after,
        cycles=cycles,
        ids=ids,
        timers=timers,
        turbidity=sc.kasumi.turbidity,
        package=mod.__name__,
    )


# --------------------------------------------------- properties vs schema
def check_schema_properties(args):
    """Every sidebar option's RNA property: limits, default and tooltip as Blender holds them."""
    import importlib

    name, _mod = _load()
    options = importlib.import_module(name + ".core.options")
    rna = bpy.types.Scene.bl_rna.properties["kasumi"].fixed_type.properties
    out = {}
    for opt in options.options_for("sidebar"):
        p = rna[opt.prop or opt.key]
        rec = {"type": p.type, "description": p.description, "name": p.name, "animatable": p.is_animatable}
        if p.type in ("FLOAT", "INT"):
            rec.update(
                hard_min=p.hard_min,
                hard_max=p.hard_max,
                soft_min=p.soft_min,
                soft_max=p.soft_max,
                default=list(p.default_array) if p.is_array else p.default,
                subtype=p.subtype,
            )
        elif p.type == "ENUM":
            rec.update(items=[i.identifier for i in p.enum_items], default=p.default)
        elif p.type in ("STRING", "BOOLEAN"):
            rec.update(default=p.default)
        out[opt.key] = rec
    _result(properties=out)


# ------------------------------------------------------------------ panels
class RecordingLayout:
    """A stand-in for ``UILayout`` that records calls and checks names."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False
        self.use_property_decorate = True
        self.enabled = True
        self.active = True
        self.alignment = "EXPAND"
        self.scale_x = self.scale_y = 1.0

    def _child(self, kind, **kw):
        self.log.append((kind, kw))
        return RecordingLayout(self.log)

    def row(self, **kw):
        return self._child("row", **kw)

    def column(self, **kw):
        return self._child("column", **kw)

    def box(self):
        return self._child("box")

    def split(self, **kw):
        return self._child("split", **kw)

    def separator(self, **kw):
        self.log.append(("separator", kw))

    def label(self, *, text="", icon="NONE", **kw):
        self._icon(icon)
        self.log.append(("label", {"text": text}))

    def _icon(self, icon):
        if icon != "NONE":
            valid = bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys()
            assert icon in valid, f"unknown icon {icon!r}"

    def prop(self, data, prop, **kw):
        assert prop in data.bl_rna.properties, f"{type(data).__name__} has no property {prop!r}"
        self._icon(kw.get("icon", "NONE"))
        self.log.append(("prop", {"prop": prop}))

    def menu(self, idname, **kw):
        assert hasattr(bpy.types, idname), f"no menu {idname}"
        self._icon(kw.get("icon", "NONE"))
        self.log.append(("menu", {"idname": idname}))

    def operator(self, idname, **kw):
        cat, op = idname.split(".")
        assert op in dir(getattr(bpy.ops, cat)), f"no operator {idname}"
        self._icon(kw.get("icon", "NONE"))
        self.log.append(("operator", {"idname": idname}))
        rna = getattr(getattr(bpy.ops, cat), op).get_rna_type()

        class Props:
            def __setattr__(self, k, v):
                assert k in rna.properties, f"{idname} has no property {k!r}"

        return Props()


class FakeSpace:
    tree_type = "CompositorNodeTree"


class FakeContext:
    def __init__(self, scene):
        self.scene = scene
        self.space_data = FakeSpace()


def check_panels(args):
    _name, mod = _load()
    sc = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    st = sc.kasumi
    panels = [c for c in mod.addon._CLASSES if "_PT_" in getattr(c, "bl_idname", "")]
    variants = []
    world = bpy.data.worlds.new("W")  # a world with an HDRI node (no image): the World source's panel
    world.use_nodes = True
    env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    world.node_tree.links.new(env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    for sun, source in (
        ("IMAGE", "photo"),
        ("GEO", "world"),
        ("MANUAL", "background"),
        ("PIXEL", "photo"),
        ("IMAGE", "world"),
    ):
        sc.world = world if sun == "GEO" else None  # WORLD with and without an HDRI
        for decode, circle, estimated, air, hcam, proj in (
            ("SRGB", True, False, "color", True, "equidistant"),
            ("GAMMA", False, True, "background", False, "perspective"),
            ("LINEAR", True, True, "sky", True, "equirectangular"),
        ):
            st.sun_mode, st.decode, st.auto_circle, st.estimated = sun, decode, circle, estimated
            st.airlight_from, st.height_from_camera, st.sky_source, st.projection = air, hcam, source, proj
            st.status = "T = 3.000" if estimated else ""
            variants.append(sun + decode)
            for cls in panels:
                log = []
                ctx = FakeContext(sc)
                assert cls.poll(ctx), cls.bl_idname
                cls.draw(type("P", (), {"layout": RecordingLayout(log)})(), ctx)
                assert any(k in ("prop", "label") for k, _ in log), cls.bl_idname
    _result(
        panels=[c.bl_idname for c in panels],
        parents={c.bl_idname: getattr(c, "bl_parent_id", "") for c in panels},
        closed=[c.bl_idname for c in panels if "DEFAULT_CLOSED" in getattr(c, "bl_options", set())],
        registered=[c.bl_idname for c in panels if hasattr(bpy.types, c.bl_idname)],
        spaces=sorted({c.bl_space_type for c in panels}),
        categories=sorted({c.bl_category for c in panels}),
        variants=len(variants),
    )


def check_high_camera(args):
    """A camera above the model's heights: the sidebar says why it shows no visibility, Set Up refuses."""
    _name, mod = _load()
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y = 64, 36
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    sc.kasumi.airlight_from = "color"
    out = {}
    for height in (12000.0, 40.0):
        cam.location = (0.0, 0.0, height)
        bpy.context.view_layer.update()
        log = []
        mod.addon.ui.panels.draw_atmosphere(RecordingLayout(log), FakeContext(sc))
        error = None
        try:
            bpy.ops.kasumi.setup_compositor()
        except RuntimeError as exc:
            error = str(exc)
        out[str(int(height))] = {
            "labels": [kw["text"] for k, kw in log if k == "label"],
            "props": [kw["prop"] for k, kw in log if k == "prop"],
            "setup_error": error,
        }
    _result(**out)


# ---------------------------------------------------------------- estimate
def check_estimate(args):
    _name, _mod = _load()
    sc = bpy.context.scene
    st = sc.kasumi
    st.turbidity = 12.0
    st.cache_dir = args["cache"]
    # a missing file: an error report, nothing changed
    st.sky_path = os.path.join(args["cache"], "missing.exr")
    failed = None
    try:
        bpy.ops.kasumi.estimate_turbidity()
    except RuntimeError as exc:  # background bpy.ops raises on an ERROR report
        failed = str(exc)
    t_after_fail = st.turbidity
    # a readable but hopeless sky (uniform grey): an error report, nothing changed
    import numpy as np

    flat = bpy.data.images.new("flat", 64, 64, float_buffer=True)
    flat.pixels.foreach_set(np.full(64 * 64 * 4, 0.5, np.float32))
    flat.filepath_raw = os.path.join(args["cache"], "flat.exr")
    flat.file_format = "OPEN_EXR"
    flat.save()
    st.sky_path = flat.filepath_raw
    failed_flat = None
    try:
        bpy.ops.kasumi.estimate_turbidity()
    except RuntimeError as exc:
        failed_flat = str(exc)
    t_after_flat = st.turbidity
    st.sky_path = args["sky"]
    st.decode = "LINEAR"
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg = args["sun_zenith_deg"]
    st.sun_azimuth_deg = args["sun_azimuth_deg"]
    st.north_offset_deg = args.get("north_offset_deg", 0.0)
    t0 = time.perf_counter()
    ret = bpy.ops.kasumi.estimate_turbidity()
    seconds = time.perf_counter() - t0
    shown = sorted(bpy.ops.kasumi.show_diagnostics())
    shown_image = any(bpy.path.abspath(im.filepath) == bpy.path.abspath(st.diagnostics_path) for im in bpy.data.images)
    _result(
        ret=sorted(ret),
        turbidity=st.turbidity,
        sigma=st.turbidity_sigma,
        inliers=st.inlier_fraction,
        sun_source=st.sun_source,
        failed=failed,
        t_after_fail=t_after_fail,
        seconds=seconds,
        failed_flat=failed_flat,
        t_after_flat=t_after_flat,
        shown=shown,
        shown_image=shown_image,
        diagnostics=bpy.path.abspath(st.diagnostics_path),
        status=st.status,
    )


# --------------------------------------------------------------- composite
def _pipeline(name):
    from importlib import import_module

    return import_module(name + ".addon.pipeline.render")


def _cycles_stats():
    stats = []
    bpy.app.handlers.render_stats.append(lambda s, *a: stats.append(str(s)))
    return stats


def _used_cycles(stats) -> bool:
    return any(("Sample" in s or "Path Tracing" in s or "Synchroniz" in s) for s in stats)


def _write_view(name, sc, path):
    view = sys.modules[name + ".addon.compositor.view_maps"].camera_view_dict(sc)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(view, fh)
    return path


def check_composite(args):
    """Set Up, then F12 renders through Render Layers -> group at each T; the passes for the core's comparison."""
    name, mod = _load()
    pipeline = _pipeline(name)
    sc = build_test_scene()
    st = sc.kasumi
    st.cache_dir = args["cache"]
    st.background_path = args["background"]
    st.airlight_from = args.get("airlight_from", "color")
    st.airlight_color = args["airlight_color"]
    if args.get("sky"):
        st.sky_path = args["sky"]
    st.turbidity = args["turbidities"][0]
    nt = mod.addon.compat.compositor_tree(sc)
    mine = nt.nodes.new("CompositorNodeBlur")  # the artist's own node, which must survive the set-up
    mine.name = "My Blur"
    chain = None
    if args.get("user_chain"):  # the artist's Render Layers -> Blur -> Composite: the group goes after the Blur
        rl = next((n for n in nt.nodes if n.bl_idname == "CompositorNodeRLayers"), None) or nt.nodes.new(
            "CompositorNodeRLayers"
        )
        out = next((n for n in nt.nodes if n.bl_idname in ("CompositorNodeComposite", "NodeGroupOutput")), None)
        if out is None:  # 5.x: a new compositing group is empty
            nt.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
            out = nt.nodes.new("NodeGroupOutput")
        nt.links.new(rl.outputs["Image"], mine.inputs[0])
        nt.links.new(mine.outputs[0], out.inputs[0])
        chain = [rl.name, out.name]
    sc.render.filepath = "//my_renders/shot_"
    if args.get("user_multilayer"):  # a pipeline's multilayer EXR output setting (5.x: a media type)
        ims = sc.render.image_settings
        if hasattr(ims, "media_type"):
            ims.media_type = "MULTI_LAYER_IMAGE"
        ims.file_format = "OPEN_EXR_MULTILAYER"
    stats = _cycles_stats()
    t0 = time.perf_counter()
    ret = bpy.ops.kasumi.setup_compositor()
    t_setup = time.perf_counter() - t0
    setup_rendered = _used_cycles(stats)
    n_nodes = len(nt.nodes)
    ret2 = bpy.ops.kasumi.setup_compositor()  # again: no duplicates
    n_nodes2 = len(nt.nodes)
    groups = [g.name for g in bpy.data.node_groups if g.name.startswith("Kasumi Aerial")]
    gn = mod.addon.compositor.wiring.group_node(sc)
    after_blur = bool(chain) and gn.inputs["Image"].links[0].from_node.name == "My Blur"
    passes = pipeline.render_passes(sc)
    outs = []
    for T in args["turbidities"]:
        st.turbidity = T
        stats.clear()
        res = pipeline.render_frame(sc, os.path.join(args["cache"], f"blender_T{T:g}.exr"))
        res["cycles"] = _used_cycles(stats)
        outs.append(res)
    cached = pipeline.recomposite(sc, passes, os.path.join(args["cache"], "cached.exr"))["output"]
    png = None
    if args.get("user_multilayer"):
        png = pipeline.render_frame(sc, os.path.join(args["cache"], "blender.png"))["output"]
    user_settings = {
        "png": png,
        "filepath": sc.render.filepath,
        "file_format": sc.render.image_settings.file_format,
        "rl_muted": [n.mute for n in nt.nodes if n.bl_idname == "CompositorNodeRLayers"],
        "partial_files": sorted(f for f in os.listdir(args["cache"]) if "partial" in f),
    }
    removed = bpy.ops.kasumi.remove_compositor()
    chain_back = None
    if chain:
        out = nt.nodes[chain[1]]
        chain_back = [lk.from_node.name for lk in out.inputs[0].links]
    _result(
        user_settings=user_settings,
        ret=sorted(ret),
        ret2=sorted(ret2),
        nodes=n_nodes,
        user_node_kept="My Blur" in nt.nodes,
        nodes_again=n_nodes2,
        groups=groups,
        setup_seconds=t_setup,
        setup_rendered=setup_rendered,
        outputs=outs,
        cached=cached,
        passes=passes,
        view=_write_view(name, sc, os.path.join(args["cache"], "view.json")),
        after_blur=after_blur,
        removed=sorted(removed),
        chain_back=chain_back,
        blur_after_remove="My Blur" in nt.nodes,
        height_m=mod.addon.compat.observer_height(sc),
        version=list(bpy.app.version),
    )


def check_setup_fails_cleanly(args):
    """A background photo without clear sky for Eq. 4: an error report, the scene untouched."""
    _name, mod = _load()
    sc = build_test_scene()
    st = sc.kasumi
    st.cache_dir = args["cache"]
    st.background_path = args["background"]
    st.airlight_from = "background"
    sc.view_settings.view_transform = (
        "Filmic"
        if "Filmic" in [i.identifier for i in sc.view_settings.bl_rna.properties["view_transform"].enum_items]
        else "AgX"
    )
    sc.render.film_transparent = False
    before = (sc.view_settings.view_transform, sc.render.film_transparent)
    nt = mod.addon.compat.compositor_tree(sc, create=False)
    nodes_before = sorted(n.name for n in nt.nodes) if nt is not None else []
    error = None
    try:
        bpy.ops.kasumi.setup_compositor()
    except RuntimeError as exc:
        error = str(exc)
    nt = mod.addon.compat.compositor_tree(sc, create=False)
    _result(
        error=error,
        before=list(before),
        after=[sc.view_settings.view_transform, sc.render.film_transparent],
        nodes_before=nodes_before,
        nodes_after=sorted(n.name for n in nt.nodes) if nt is not None else [],
        passes=os.path.isfile(os.path.join(args["cache"], "passes.exr")),
        setup_key="kasumi_setup" in sc,
    )


def check_airlight_switch(args):
    """Switching the airlight source after the set-up relinks the group (no second set-up)."""
    name, mod = _load()
    pipeline = _pipeline(name)
    sc = build_test_scene()
    st = sc.kasumi
    st.cache_dir = args["cache"]
    st.background_path = args["background"]
    st.airlight_from = "color"
    bpy.ops.kasumi.setup_compositor()
    gn = mod.addon.compositor.wiring.group_node(sc)
    linked = [bool(gn.inputs["Airlight"].links)]
    outs = [pipeline.render_frame(sc, os.path.join(args["cache"], "color.exr"))["output"]]
    st.airlight_from = "background"
    linked.append(bool(gn.inputs["Airlight"].links))
    outs.append(pipeline.render_frame(sc, os.path.join(args["cache"], "background.exr"))["output"])
    st.airlight_from = "color"
    linked.append(bool(gn.inputs["Airlight"].links))
    n_nodes = len(mod.addon.compat.compositor_tree(sc).nodes)
    _result(linked=linked, outputs=outs, status=st.status, nodes=n_nodes)


def check_save_scene(args):
    """Save the test scene (and a camera-less one) as .blend files, without Kasumi."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    build_test_scene()
    bpy.ops.wm.save_as_mainfile(filepath=args["blend"])
    if args.get("blend_two_layers"):
        # a user's extra view layer (sorted first) that shows nothing: Kasumi must use the active one
        sc = bpy.context.scene
        stuff = bpy.data.collections.new("Stuff")
        sc.collection.children.link(stuff)
        for ob in list(sc.collection.objects):
            if ob.type == "MESH":
                stuff.objects.link(ob)
                sc.collection.objects.unlink(ob)
        empty = sc.view_layers.new("AAA Empty")
        empty.layer_collection.children["Stuff"].exclude = True
        bpy.ops.wm.save_as_mainfile(filepath=args["blend_two_layers"])
    changes = (("blend_other", _other_scene), ("blend_slow", _slow_scene), ("blend_slower", _slow_scene))
    for key, change in changes + (("blend_high", _high_scene),):
        if args.get(key):
            bpy.ops.wm.read_factory_settings(use_empty=True)
            change(build_test_scene(), args.get(key.replace("blend_", "") + "_samples"))
            bpy.ops.wm.save_as_mainfile(filepath=args[key])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    bpy.ops.wm.save_as_mainfile(filepath=args["blend_nocam"])
    _result(saved=[args["blend"], args["blend_nocam"]])


def _other_scene(sc, _samples):
    """The test scene with the near box moved and the camera turned: another image of the same size."""
    near = min((ob for ob in sc.objects if ob.type == "MESH"), key=lambda ob: ob.dimensions.x)
    near.location.x -= 60.0
    sc.camera.rotation_euler.z += math.radians(6.0)


def _high_scene(sc, _samples):
    """The test scene with its camera 12 km up (above the model's heights; the observer height from the camera)."""
    sc.camera.location.z = 12000.0


def _slow_scene(sc, samples):
    """The test scene at 320x180 with ``samples`` samples on one thread: a render of seconds (the Ctrl-C tests;
    about 25 samples a second on the 2-core machine)."""
    sc.render.resolution_x, sc.render.resolution_y = 320, 180
    sc.cycles.samples = int(samples or 200)
    sc.cycles.use_adaptive_sampling = False
    sc.render.threads = 1


def check_estimate_installed(args):
    """Clean room: install the built zip, enable it, estimate T."""
    heavy_at_start = [m for m in HEAVY + ("OpenEXR",) if m in sys.modules]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.extensions.package_install_files(filepath=args["zip"], repo="user_default", enable_on_install=True)
    name = "bl_ext.user_default.kasumi"
    enabled = name in bpy.context.preferences.addons
    heavy_after_enable = [m for m in HEAVY + ("OpenEXR",) if m in sys.modules]
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = args["cache"]
    st.sky_path = args["sky"]
    st.decode = "LINEAR"
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg = args["sun_zenith_deg"]
    st.sun_azimuth_deg = args["sun_azimuth_deg"]
    ret = bpy.ops.kasumi.estimate_turbidity()
    mods = {}
    for m in ("scipy", "cv2", "OpenEXR", "colour"):
        mm = sys.modules.get(m)
        mods[m] = getattr(mm, "__file__", None) if mm else None
    import numpy

    _result(
        enabled=enabled,
        ret=sorted(ret),
        turbidity=st.turbidity,
        modules=mods,
        heavy_at_start=heavy_at_start,
        heavy_after_enable=heavy_after_enable,
        numpy=numpy.__version__,
        python=list(sys.version_info[:2]),
        blender=list(bpy.app.version),
        user_resources=os.environ.get("BLENDER_USER_RESOURCES"),
    )


def check_install_refused(args):
    """A zip built for the other Python line must not install (or enable) at all."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    error = None
    try:
        ret = sorted(
            bpy.ops.extensions.package_install_files(filepath=args["zip"], repo="user_default", enable_on_install=True)
        )
    except RuntimeError as exc:
        ret, error = ["ERROR"], str(exc).strip()
    import addon_utils

    installed = [m.__name__ for m in addon_utils.modules(refresh=True) if m.__name__.endswith(".kasumi")]
    root = os.environ.get("BLENDER_USER_RESOURCES", "")
    files = [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs if "kasumi" in os.path.join(d, f)]
    _result(
        ret=ret,
        error=error,
        enabled="bl_ext.user_default.kasumi" in bpy.context.preferences.addons,
        installed=installed,
        files=files[:20],
        blender=list(bpy.app.version),
    )


# ---------------------------------------------------------------- the harness itself (test_harness.py)
def check_harness_pid(args):
    """This process's id and whether Kasumi's scene settings are registered (a bpy server's checks share it);
    with ``load``: the Kasumi load_kasumi enables (its module and files)."""
    out = {"pid": os.getpid(), "registered": hasattr(bpy.types.Scene, "kasumi"), "cwd": os.getcwd()}
    if args.get("load"):
        name, mod = load_kasumi()
        out.update(module=name, file=os.path.realpath(mod.__file__), user=os.environ.get("BLENDER_USER_RESOURCES"))
    _result(**out)
    if args.get("chdir"):
        os.chdir(args["chdir"])  # the server puts the working folder back for the next check


def check_harness_fail(args):
    """A check that fails: the server answers rc 1 and ends."""
    raise AssertionError("harness_fail: failed on purpose")


def check_harness_leak(args):
    """A check that leaves a property on bpy.types.Scene: the server reports it and ends."""
    bpy.types.Scene.kasumi_leak_probe = bpy.props.IntProperty()
    _result(pid=os.getpid())


def _serve() -> None:
    """``bpy_checks.py --serve``: run checks one after another in this one bpy process (bpy_harness.BpyServer).

    Each request is one JSON line on stdin: ``{"check", "args", "out", "err"}``. While the check runs, file
    descriptors 1 and 2 (Python's and Blender's own prints) go to the files ``out`` and ``err``; then the
    working folder, the environment and ``sys.path`` are put back, factory settings are read (which unregisters
    Kasumi: the next check enables it again, as a session that turns the add-on off and on does), and one line
    ``{"rc": 0 | 1}`` goes to the harness on the original stdout (1 also when the check left a property on
    ``bpy.types.Scene`` that factory settings do not remove). Between checks both descriptors point at
    /dev/null, so nothing else reaches the harness's pipe. A check that fails (rc 1) ends the process after its
    answer: the next check gets a fresh one.
    """
    import traceback

    proto = os.fdopen(os.dup(1), "w", buffering=1)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    cwd, env, path = os.getcwd(), dict(os.environ), list(sys.path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene_props = set(dir(bpy.types.Scene))
    for line in sys.stdin:
        req = json.loads(line)
        out = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        err = os.open(req["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(out, 1)
        os.dup2(err, 2)
        rc = 0
        try:
            globals()["check_" + req["check"]](req["args"])
        except BaseException:
            traceback.print_exc()
            rc = 1
        try:
            os.chdir(cwd)
            os.environ.clear()
            os.environ.update(env)
            sys.path[:] = path
            bpy.ops.wm.read_factory_settings(use_empty=True)
            left = sorted(set(dir(bpy.types.Scene)) ^ scene_props)
            if left:  # registered by the check (or left by Kasumi's unregister): the next check would see it
                raise RuntimeError(f"bpy.types.Scene differs from a fresh process's after the check: {left}")
        except BaseException:
            traceback.print_exc()
            rc = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(null, 1)
        os.dup2(null, 2)
        os.close(out)
        os.close(err)
        proto.write(json.dumps({"rc": rc}) + "\n")
        if rc:
            break
    proto.flush()
    _purge_session_tempdir()
    os._exit(0)


if __name__ == "__main__":
    # os._exit on every path: a pip-bpy process can hang in its normal interpreter exit
    if sys.argv[1:2] == ["--serve"]:
        _serve()
    try:
        check = sys.argv[1]
        arguments = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
        globals()["check_" + check](arguments)
    except BaseException:
        import traceback

        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        _purge_session_tempdir()
        os._exit(1)
    sys.stdout.flush()
    sys.stderr.flush()
    _purge_session_tempdir()
    os._exit(0)
