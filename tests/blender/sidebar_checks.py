"""
Blender halves of tests/blender/test_sidebar.py (imported by bpy_checks.py)
==========================================================================

The sidebar's inputs: add-on preferences, date/time fields that refuse bad
values, ANGLE/DISTANCE views, the background plate from the camera, Esc on a
running estimate, and the two new sky sources (the world's HDRI, the
background photo through the scene camera). Each ``check_*`` prints one
``RESULT`` line.
"""

from __future__ import annotations

import math
import os
from importlib import import_module

import bpy
from check_io import load_kasumi
from check_io import result as _result
from small_scene import build_test_scene

__all__ = [
    "check_blend_paths",
    "check_cancel",
    "check_date_time",
    "check_estimate_plate",
    "check_estimate_world",
    "check_linked_scene_operators",
    "check_linked_world",
    "check_packed_images",
    "check_perspective_parity",
    "check_plate_from_camera",
    "check_preferences",
    "check_save_world_scene",
    "check_unit_views",
    "check_world_hdri_turns",
]


_load = load_kasumi


LEVEL_CAMERA = (math.radians(90), 0.0, 0.0)
"""A camera looking at the horizon (Blender's camera looks down -Z; X rotated by 90 degrees)."""


def _camera(sc, rotation=LEVEL_CAMERA, location=(0.0, 0.0, 1.6)):
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    cam.rotation_euler = rotation
    cam.location = location
    bpy.context.view_layer.update()
    return cam


def _error(fn) -> str | None:
    try:
        fn()
    except RuntimeError as exc:  # background bpy.ops raises on an ERROR report
        return str(exc).strip()
    return None


def check_preferences(args):
    name, _mod = _load()
    compat = import_module(name + ".addon.compat")
    prefs = compat.preferences()
    sc = bpy.context.scene
    st = sc.kasumi
    out = {
        "registered": prefs is not None,
        "bl_idname": type(prefs).bl_idname if prefs else None,
        "default_cache": prefs.cache_dir,
        "default_camera": prefs.default_camera,
        "descriptions": {
            p.identifier: p.description
            for p in prefs.bl_rna.properties
            if p.identifier not in ("rna_type", "bl_idname")
        },
    }
    prefs.cache_dir = os.path.join(args["cache"], "studio", "")
    out["cache"] = compat.cache_paths(sc)["dir"]
    st.cache_dir = os.path.join(args["cache"], "own", "")
    out["scene_cache"] = compat.cache_paths(sc)["dir"]
    out["camera_unset"] = compat.camera_source(st)
    prefs.default_camera = args["other_camera"]
    out["camera_pref"] = compat.camera_source(st)
    st.camera = st.camera  # chosen explicitly (the paper's camera): the scene's choice wins
    out["camera_chosen"] = compat.camera_source(st)
    prefs.default_camera = "No Such Camera 9000"
    out["camera_unknown"] = prefs.default_camera
    search = type(prefs).bl_rna.properties["default_camera"]
    out["search"] = bool(getattr(search, "is_search", True))
    _result(**out)


def check_date_time(args):
    _load()
    st = bpy.context.scene.kasumi
    out = {"default": [st.date, st.time]}
    trials = {}
    for field, value in (
        ("date", "2024-02-29"),
        ("date", "2026-02-30"),
        ("date", "2026-5-1"),
        ("date", "yesterday"),
        ("time", "9:05"),
        ("time", "10:30:15"),
        ("time", "25:00"),
        ("time", "10:61"),
    ):
        st.status = ""
        setattr(st, field, value)
        trials[f"{field}={value}"] = [getattr(st, field), st.status]
    out["trials"] = trials
    path = os.path.join(args["cache"], "dt.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    st = bpy.context.scene.kasumi
    out["reloaded"] = [st.date, st.time]
    _result(**out)


def check_unit_views(args):
    name, _mod = _load()
    props = import_module(name + ".addon.ui.properties")
    sc = bpy.context.scene
    st = sc.kasumi
    rna = st.bl_rna.properties
    out = {
        "subtypes": {
            v: [
                rna[v].subtype,
                rna[v].unit,
                rna[v].hard_min,
                rna[v].hard_max,
                rna[v].description == rna[s].description,
                rna[v].is_animatable,
            ]
            for v, s in {**props.ANGLE_VIEWS, **props.DISTANCE_VIEWS}.items()
        }
    }
    st.fov = math.radians(185.0)
    st.sun_azimuth = math.radians(-30.0)
    out["stored_deg"] = [st.fov_deg, st.sun_azimuth_deg]
    st.north_offset_deg = 12.5
    out["view_rad"] = st.north_offset
    sc.unit_settings.scale_length = 0.01  # a centimetre scene: "40 m" typed is 4000 scene units
    st.height = 4000.0
    out["height_m"] = st.height_m
    st.site_elevation_m = 120.0
    out["elevation_view"] = st.site_elevation
    sc.unit_settings.scale_length = 1.0
    st.height_from_camera, st.height_m, st.turbidity = False, 250.0, 3.0
    out["gamma_1km"] = import_module(name + ".addon.compositor.wiring").gamma_preview(sc, 1000.0)
    _result(**out)


def check_plate_from_camera(args):
    name, _mod = _load()
    compat = import_module(name + ".addon.compat")
    sc = bpy.context.scene
    cam = _camera(sc)
    img = bpy.data.images.load(args["plate"])
    bg = cam.data.background_images.new()
    bg.image = img
    out = {"from_camera": compat.background_photo(sc)}
    bg.show_background_image = False
    out["hidden"] = compat.background_photo(sc)
    bg.show_background_image = True
    sc.kasumi.background_path = args["other"]
    out["sidebar_wins"] = compat.background_photo(sc)
    _result(**out)


class _Event:
    def __init__(self, kind, value="PRESS"):
        self.type, self.value = kind, value


class _Window:
    def __init__(self):
        self.removed = 0

    def event_timer_remove(self, timer):
        self.removed += 1

    def progress_update(self, value):
        pass

    def progress_end(self):
        pass


class _Context:
    def __init__(self, scene):
        self.scene, self.window_manager, self.workspace = scene, _Window(), None


def check_cancel(args):
    """Esc during a running estimate: the worker stops at its next stage and the scene keeps every value."""
    name, _mod = _load()
    ops = import_module(name + ".addon.ui.operators")
    sc = bpy.context.scene
    st = sc.kasumi
    st.turbidity, st.status = 7.5, "before"
    before = {k: getattr(st, k) for k in ("turbidity", "turbidity_sigma", "estimated", "status", "diagnostics_path")}
    kw = {"linear": True, "sun_zenith_deg": args["sun_zenith_deg"], "sun_azimuth_deg": args["sun_azimuth_deg"]}
    # the operator's modal step (addon/sky/jobs.py's mixin), driven with events as the window manager sends them
    op_cls = ops.KASUMI_OT_estimate_turbidity
    fake = type("Op", (), {k: getattr(op_cls, k) for k in ("modal", "end_job", "job_finished", "cancelled_report")})()
    fake._job, fake._timer, fake._diag = ops.estimate_job(args["sky"], kw).start(), object(), None
    reports = []
    fake.report = lambda kind, text: reports.append([sorted(kind), text])
    ctx = _Context(sc)
    first = sorted(fake.modal(ctx, _Event("MOUSEMOVE")))
    esc = sorted(fake.modal(ctx, _Event("ESC")))
    ret = esc
    if ret == ["RUNNING_MODAL"]:  # the worker stops at its next stage; the next timer tick ends the operator
        fake._job.thread.join(120)  # a hang guard, not a speed check
        ret = sorted(fake.modal(ctx, _Event("TIMER")))
    after = {k: getattr(st, k) for k in before}
    # the same job run to the end without Esc does finish (the cancel is what stopped it)
    job = ops.estimate_job(args["sky"], kw).start()
    job.thread.join(60)
    _result(
        first=first,
        ret=ret,
        worker_alive=fake._job.thread.is_alive(),
        worker_result=fake._job.result,
        worker_error=None if fake._job.error is None else str(fake._job.error),
        worker_fraction=fake._job.fraction,
        reports=reports,
        before=before,
        after=after,
        timers_removed=ctx.window_manager.removed,
        uncancelled_T=(job.result or {}).get("turbidity"),
        uncancelled_error=str(job.error) if job.error else None,
    )


def _world(sc, pano, rotation_deg, vector_type="POINT"):
    world = bpy.data.worlds.new("HDRI")
    sc.world = world
    world.use_nodes = True
    nt = world.node_tree
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(pano)
    nt.links.new(env.outputs["Color"], nt.nodes["Background"].inputs["Color"])
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = vector_type
    mapping.inputs["Rotation"].default_value[2] = math.radians(rotation_deg)
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    return world, mapping


def check_estimate_world(args):
    """T from the world's HDRI; the Mapping's Z turn is the north offset (sign checked by the sun given in
    world coordinates: only the right sign fits the model)."""
    _name, _mod = _load()
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "")
    st.sky_source = "world"
    out = {"no_world": _error(bpy.ops.kasumi.estimate_turbidity)}
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg = args["sun_zenith_deg"]
    runs = {}
    for label, rot, vtype, az in (
        ("point", 30.0, "POINT", args["sun_azimuth_deg"] + 30.0),
        ("texture", -30.0, "TEXTURE", args["sun_azimuth_deg"] + 30.0),
        ("wrong_sign", 30.0, "POINT", args["sun_azimuth_deg"] - 30.0),
    ):
        _world_data, mapping = _world(sc, args["pano"], rot, vtype)
        st.sun_azimuth_deg = az
        st.turbidity, st.status = 1.0, ""
        err = _error(bpy.ops.kasumi.estimate_turbidity)
        runs[label] = {
            "error": err,
            "T": st.turbidity,
            "sigma": st.turbidity_sigma,
            "status": st.status,
            "inliers": st.inlier_fraction,
        }
    out["runs"] = runs
    mapping.inputs["Rotation"].default_value[0] = math.radians(5.0)
    out["tilted"] = _error(bpy.ops.kasumi.estimate_turbidity)
    _result(**out)


def check_estimate_plate(args):
    """T from the background photo seen through the scene camera (a perspective view of a known sky)."""
    _name, mod = _load()
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "")
    sc.render.resolution_x, sc.render.resolution_y = args["width"], args["height"]
    sc.render.resolution_percentage = 100
    st.sky_source = "background"
    out = {"no_camera": _error(bpy.ops.kasumi.estimate_turbidity)}
    cam = _camera(sc, rotation=[math.radians(v) for v in args["rotation_deg"]])
    cam.data.lens = args["lens_mm"]
    out["no_photo"] = _error(bpy.ops.kasumi.estimate_turbidity)
    st.background_path = args["plate"]
    st.decode = "LINEAR"
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    view = import_module(mod.__name__ + ".addon.compositor.view_maps").camera_view_dict(sc)
    out["view"] = view
    out["error"] = _error(bpy.ops.kasumi.estimate_turbidity)
    out.update(T=st.turbidity, sigma=st.turbidity_sigma, status=st.status)
    cam.data.shift_x = 0.2
    out["shifted"] = _error(bpy.ops.kasumi.estimate_turbidity)
    _result(**out)


def check_save_world_scene(args):
    """The test scene with its world replaced by an HDRI turned by a Mapping node (no Kasumi in it)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = build_test_scene()
    _world(sc, args["pano"], args["turn_deg"])
    bpy.ops.wm.save_as_mainfile(filepath=args["blend"])
    _result(saved=args["blend"], objects=[o.name for o in sc.objects])


def check_world_hdri_turns(args):
    """A real HDRI as the world, turned by a Mapping node: the same T, the sun turned with it."""
    _load()
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "")
    st.sky_source = "world"
    runs = []
    for turn in args["turns_deg"]:
        _world(sc, args["pano"], turn)
        err = _error(bpy.ops.kasumi.estimate_turbidity)
        runs.append(
            {
                "turn": turn,
                "error": err,
                "T": st.turbidity,
                "sigma": st.turbidity_sigma,
                "sun_azimuth": st.estimated_sun_azimuth_deg,
                "sun_zenith": st.estimated_sun_zenith_deg,
                "source": st.sun_source,
            }
        )
    _result(runs=runs)


# ------------------------------------------------------------------ issue 18: parity and Blender data rules
def _estimate(st):
    """Estimate Turbidity; (error line or None, T, sigma)."""
    st.turbidity, st.turbidity_sigma = 1.0, 0.0
    err = _error(bpy.ops.kasumi.estimate_turbidity)
    return {"error": err, "T": st.turbidity, "sigma": st.turbidity_sigma}


def _plate_scene(args):
    """The camera of the perspective plate (lens, pose, render size) and the plate as the background photo."""
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "")
    sc.render.resolution_x, sc.render.resolution_y = args["width"], args["height"]
    sc.render.resolution_percentage = 100
    cam = _camera(sc, rotation=[math.radians(v) for v in args["rotation_deg"]])
    cam.data.lens = args["lens_mm"]
    cam.data.clip_end = 1e6
    st.background_path = args["plate"]
    st.decode = "LINEAR"
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    st.airlight_from, st.airlight_color = "color", (0.6, 0.65, 0.8)
    return sc, st, cam


def check_perspective_parity(args):
    """The plate's own sky as a perspective photo: from the scene camera (Sky From background, and Sky Photo
    with Projection perspective), and typed in with From Scene Camera off; the refusals' words."""
    name, _mod = _load()
    sources = import_module(name + ".addon.sky.sky_sources")
    sc, st, cam = _plate_scene(args)
    out = {"default_from_camera": st.perspective_from_camera}
    rna = st.bl_rna.properties
    out["units"] = {p: [rna[p].subtype, rna[p].unit] for p in ("focal_length_mm", "sensor_width_mm", "tilt", "roll")}
    pose = sources.perspective_options(sc)
    out["pose"] = pose
    bpy.ops.wm.save_as_mainfile(filepath=args["blend"])  # the batch's .blend: the same camera and plate
    runs = {}
    st.sky_source = "background"
    runs["background_camera"] = _estimate(st)
    st.perspective_from_camera = False
    st.focal_length_mm, st.sensor_width_mm = pose["focal_length_mm"], pose["sensor_width_mm"]
    st.tilt_deg, st.roll_deg, st.north_offset_deg = pose["tilt_deg"], pose["roll_deg"], pose["north_offset_deg"]
    runs["background_typed"] = _estimate(st)
    st.sky_source, st.sky_path, st.projection = "photo", args["plate"], "perspective"
    runs["photo_typed"] = _estimate(st)
    st.perspective_from_camera = True
    runs["photo_camera"] = _estimate(st)
    st.focal_length_mm = 2 * pose["focal_length_mm"]  # ignored while From Scene Camera is on
    runs["photo_camera_other_typed"] = _estimate(st)
    out["runs"] = runs
    st.max_pixels = 1024  # smaller than the plate: refused as the batch refuses --max-pixels 1024
    out["max_pixels_refusal"] = _error(bpy.ops.kasumi.estimate_turbidity)
    st.max_pixels = 100_000_000
    st["samples"] = 60  # a value the field cannot take (written past its limits, as an old file may hold)
    out["samples_refusal"] = _error(bpy.ops.kasumi.estimate_turbidity)
    st.samples = 2000
    cam.rotation_euler = (math.radians(180.0), 0.0, 0.0)  # looking straight up: the heading is undefined
    bpy.context.view_layer.update()
    out["straight_up_refusal"] = _error(bpy.ops.kasumi.estimate_turbidity)
    _result(**out)


def _orphans() -> int:
    return int(bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=True, do_recursive=True) or 0)


def _paths(st, compat):
    props = ("sky_path", "background_path", "sequence_path", "camera_file")
    return {p: [getattr(st, p), compat.abspath(getattr(st, p))] for p in props}


def check_blend_paths(args):
    """Sky and background photos as Blender paths: Save As to another folder, Make Paths Relative/Absolute,
    Find Missing Files, reopen; the text paths rebased on Save As; what Blender does with a plain
    FILE_PATH scene property (measured)."""
    name, _mod = _load()
    compat = import_module(name + ".addon.compat")
    d = args["dir"]
    for sub in ("a", "b/c", "copy"):
        os.makedirs(os.path.join(d, sub), exist_ok=True)
    bpy.types.Scene.kasumi_probe_path = bpy.props.StringProperty(subtype="FILE_PATH")  # a plain one
    sc = bpy.context.scene
    st = sc.kasumi
    st.cache_dir = os.path.join(d, "cache", "")
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "a", "shot.blend"))
    st.sky_path, st.background_path = args["sky"], args["plate"]
    st.sequence_path, st.camera_file = "//../photos/", "//../photos/camera.csv"
    sc.kasumi_probe_path = args["sky"]
    out = {"set": _paths(st, compat), "images": sorted(i.name for i in bpy.data.images)}
    bpy.ops.file.make_paths_relative()
    out["relative"], out["probe_relative"] = _paths(st, compat), sc.kasumi_probe_path
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "b", "c", "shot.blend"))
    out["saved_as"] = _paths(st, compat)
    sc.kasumi_probe_path = "//x.png"
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "copy", "shot.blend"), copy=True)
    out["after_copy"], out["probe_copy"] = _paths(st, compat), sc.kasumi_probe_path
    bpy.ops.wm.open_mainfile(filepath=os.path.join(d, "b", "c", "shot.blend"))
    st = bpy.context.scene.kasumi
    out["reopened"] = _paths(st, compat)
    st.sun_mode, st.decode = "MANUAL", "LINEAR"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    out["estimate_reopened"] = _estimate(st)
    bpy.ops.file.make_paths_absolute()
    out["absolute"] = _paths(st, compat)
    bpy.ops.file.make_paths_relative()
    out["relative_again"] = _paths(st, compat)
    bpy.ops.wm.save_mainfile()
    os.makedirs(os.path.join(d, "moved"), exist_ok=True)
    os.replace(args["sky"], os.path.join(d, "moved", os.path.basename(args["sky"])))
    out["missing"] = _estimate(st)
    bpy.ops.file.find_missing_files(directory=os.path.join(d, "moved"))
    out["found"] = _paths(st, compat)
    out["estimate_found"] = _estimate(st)
    st.background_path = ""  # cleared: the image it held goes with it (no orphan)
    out["orphans_after_clear"] = _orphans()
    del bpy.types.Scene.kasumi_probe_path  # registered here: a bpy server's next check must not see it
    _result(**out)


def _world_hdri(sc, pano):
    world, _mapping = _world(sc, pano, 0.0)
    env = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexEnvironment")
    return env.image


def _packed_folders():
    import tempfile

    return sorted(n for n in os.listdir(tempfile.gettempdir()) if n.startswith("kasumi_packed_"))


def check_packed_images(args):
    """A packed world HDRI, sky photo and background photo are read from the .blend with their files gone;
    the temporary copies are removed; nothing is left orphaned."""
    _name, _mod = _load()
    sc, st, _cam = _plate_scene(args)
    st.sky_path = args["sky"]
    hdri = _world_hdri(sc, args["pano"])
    for img in (hdri, st.sky_image, st.background_image):
        img.pack()
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(args["cache"], "packed.blend"))
    for path in (args["pano"], args["sky"], args["plate"]):
        os.remove(path)
    bpy.ops.wm.open_mainfile(filepath=os.path.join(args["cache"], "packed.blend"))
    st = bpy.context.scene.kasumi
    before = _packed_folders()
    orphans_before = _orphans()
    runs = {}
    for source, zenith, azimuth in (
        ("world", args["sun_zenith_deg"], args["sun_azimuth_deg"]),
        ("photo", args["sun_zenith_deg"], args["sun_azimuth_deg"]),
        ("background", args["sun_zenith_deg"], args["sun_azimuth_deg"]),
    ):
        st.sky_source, st.projection = source, "equidistant"
        st.sun_zenith_deg, st.sun_azimuth_deg = zenith, azimuth
        runs[source] = _estimate(st)
    _result(
        runs=runs,
        packed=[bool(i.packed_file) for i in bpy.data.images if i.users],
        temp_left=[n for n in _packed_folders() if n not in before],
        orphans=[orphans_before, _orphans()],
    )


def _linked_scene(args):
    """A scene linked from a library .blend that Kasumi set up (camera, plate, sun given)."""
    sc, st, _cam = _plate_scene(args)
    sc.name = "Shot"
    st.turbidity = 4.0
    lib = os.path.join(args["cache"], "library.blend")
    bpy.ops.wm.save_as_mainfile(filepath=lib)
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(lib, link=True) as (_src, dst):
        dst.scenes = ["Shot"]
    return bpy.data.scenes["Shot"]


def check_linked_scene_operators(args):
    """Every Kasumi operator on a scene linked from a library: refused (make it local), no orphan left."""
    _name, _mod = _load()
    linked = _linked_scene(args)
    _orphans()
    out = {"library": linked.library is not None, "ops": {}}
    for op, kw in (
        ("estimate_turbidity", {}),
        ("setup_compositor", {}),
        ("remove_compositor", {}),
        ("visibility_class", {"name": "Light Haze"}),
        ("use_standard_view", {}),
        ("match_lighting", {}),
        ("estimate_sequence", {}),
    ):
        n_before = {k: len(getattr(bpy.data, k)) for k in ("objects", "lights", "worlds", "images", "node_groups")}
        with bpy.context.temp_override(scene=linked):
            err = _error(lambda op=op, kw=kw: getattr(bpy.ops.kasumi, op)(**kw))
        n_after = {k: len(getattr(bpy.data, k)) for k in n_before}
        out["ops"][op] = {"error": err, "orphans": _orphans(), "new": {k: n_after[k] - n_before[k] for k in n_after}}
    out["turbidity"] = linked.kasumi.turbidity
    print("LINKED", out)
    _result(**out)


def check_linked_world(args):
    """A local scene whose world HDRI is linked from a library whose image path is relative to that library:
    Estimate from the World reads the file beside the library."""
    _name, _mod = _load()
    d = args["cache"]
    sc = bpy.context.scene
    _world_hdri(sc, args["pano"]).name = "Library HDRI"
    sc.world.name = "Library World"
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "lib", "library.blend"))
    bpy.ops.file.make_paths_relative()
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "shots", "deep", "shot.blend"))
    with bpy.data.libraries.load(os.path.join(d, "lib", "library.blend"), link=True, relative=True) as (_src, dst):
        dst.worlds = ["Library World"]
    sc.world = bpy.data.worlds["Library World"]
    st = sc.kasumi
    st.cache_dir = os.path.join(d, "cache", "")
    st.sky_source, st.sun_mode = "world", "MANUAL"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    img = bpy.data.images["Library HDRI"]
    _result(image_path=img.filepath, linked=img.library is not None, run=_estimate(st))
