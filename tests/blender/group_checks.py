"""
Blender halves of tests/blender/test_node_group.py (imported by bpy_checks.py)
=============================================================================

The node group from Render Layers: animation, scene edits, Set Up + Remove,
colour management, Gamma in nodes, the 0.1.0 upgrade, a working space,
shadow catchers and holdouts. Each ``check_*`` prints one ``RESULT`` line.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from importlib import import_module

import bpy
from check_io import load_kasumi
from check_io import result as _result
from small_scene import build_test_scene

__all__ = [
    "check_animation",
    "check_colour_management",
    "check_descriptions",
    "check_eevee",
    "check_gamma_nodes",
    "check_rebuild_keeps_keys",
    "check_reduced_maps",
    "check_refusals",
    "check_scene_edit",
    "check_setup_remove",
    "check_shadow_catcher",
    "check_upgrade_010",
    "check_visibility",
    "check_working_space",
]


def _load():
    name, mod = load_kasumi()
    return name, mod, import_module(name + ".addon.pipeline.render")


def _exr_output(sc, path):
    """Set the scene's output to 32-bit RGBA EXR at ``path`` (frame numbers appended by Blender)."""
    ims = sc.render.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "IMAGE"
    ims.file_format = "OPEN_EXR"
    ims.color_depth = "32"
    ims.color_mode = "RGBA"
    sc.render.filepath = path


def _scene(args, name, pipeline):
    sc = build_test_scene()
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "cache", "")
    if args.get("background"):
        st.background_path = args["background"]
    st.airlight_from = args.get("airlight_from", "color")
    st.airlight_color = args.get("airlight_color", (0.55, 0.62, 0.8))
    return sc


def _passes_and_view(sc, pipeline, folder, tag):
    """This frame's passes and camera view, for `kasumi composite` on the pytest side."""
    passes = pipeline.render_passes(sc)
    keep = os.path.join(folder, f"passes_{tag}.exr")
    shutil.copyfile(passes, keep)
    view = os.path.join(folder, f"view_{tag}.json")
    with open(view, "w", encoding="utf-8") as fh:
        json.dump(import_module(pipeline.__name__.rsplit(".", 2)[0] + ".compositor.view_maps").camera_view_dict(sc), fh)
    return keep, view


# ---------------------------------------------------------------- animation
def check_animation(args):
    """Ctrl+F12 over 3 frames with T keyed 2 -> 4 -> 8 (and optionally a moving camera)."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    st = sc.kasumi
    for frame, T in zip((1, 2, 3), args["turbidities"], strict=True):
        st.turbidity = T
        st.keyframe_insert("turbidity", frame=frame)
    if args.get("moving_camera"):
        cam = sc.camera
        for frame, dz in ((1, -6.0), (2, 0.0), (3, 6.0)):
            cam.rotation_euler.z = math.radians(-10.0 + dz)
            cam.location.z = 40.0 + 20.0 * (frame - 1)
            cam.keyframe_insert("rotation_euler", frame=frame)
            cam.keyframe_insert("location", frame=frame)
    sc.frame_start, sc.frame_end = 1, 3
    sc.frame_set(1)
    res = mod.addon.compositor.wiring.setup(sc)
    _exr_output(sc, os.path.join(args["cache"], "anim_"))
    bpy.ops.render.render(animation=True)
    frames = [os.path.join(args["cache"], f"anim_{f:04d}.exr") for f in (1, 2, 3)]
    per_frame = []
    for f in (1, 2, 3):
        sc.frame_set(f)
        passes, view = _passes_and_view(sc, pipeline, args["cache"], f"f{f}")
        per_frame.append(
            {
                "passes": passes,
                "view": view,
                "turbidity": st.turbidity,
                "height_m": mod.addon.compat.observer_height(sc),
            }
        )
    _result(frames=frames, per_frame=per_frame, changes=res["changes"], lock_interface=sc.render.use_lock_interface)


def check_scene_edit(args):
    """A changed scene (object moved, lens changed) shows on the next render without Set Up."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    sc.kasumi.turbidity = 5.0
    mod.addon.compositor.wiring.setup(sc)
    first = pipeline.render_frame(sc, os.path.join(args["cache"], "before.exr"))["output"]
    box = min((ob for ob in sc.objects if ob.type == "MESH"), key=lambda ob: ob.dimensions.x)
    box.location.x -= 12.0
    sc.camera.data.lens = 50.0
    sc.unit_settings.scale_length = 2.0  # 1 unit = 2 m: the haze doubles
    bpy.context.view_layer.update()  # what an edit in the interface does (the depsgraph handler runs)
    second = pipeline.render_frame(sc, os.path.join(args["cache"], "after.exr"))["output"]
    passes, view = _passes_and_view(sc, pipeline, args["cache"], "after")
    nt = mod.addon.compat.compositor_tree(sc)
    drivers_before = sorted((d.data_path, d.array_index) for d in nt.animation_data.drivers)
    group_before = mod.addon.compositor.wiring.group_node(sc).node_tree.name
    sc.kasumi.camera = args["other_camera"]  # another sensitivity: another group variant
    group_after = mod.addon.compositor.wiring.group_node(sc).node_tree.name
    drivers_after = sorted((d.data_path, d.array_index) for d in nt.animation_data.drivers if d.driver.is_valid)
    _result(
        before=first,
        after=second,
        passes=passes,
        view=view,
        height_m=mod.addon.compat.observer_height(sc),
        turbidity=sc.kasumi.turbidity,
        groups=[group_before, group_after],
        drivers=[drivers_before, drivers_after],
    )


# ---------------------------------------------------------------- set up / remove
def _snapshot(sc, compat):
    vs, r = sc.view_settings, sc.render
    nt = compat.compositor_tree(sc, create=False)
    tree = None
    if nt is not None:
        tree = {
            "nodes": sorted(n.name for n in nt.nodes),
            "links": sorted(
                f"{lk.from_node.name}.{lk.from_socket.identifier}->{lk.to_node.name}.{lk.to_socket.identifier}"
                for lk in nt.links
            ),
        }
    return {
        "view_transform": vs.view_transform,
        "look": vs.look,
        "exposure": vs.exposure,
        "gamma": vs.gamma,
        "film_transparent": r.film_transparent,
        "use_compositing": r.use_compositing,
        "lock_interface": r.use_lock_interface,
        "use_nodes": getattr(sc, "use_nodes", None),
        "passes": {vl.name: [vl.use_pass_z, vl.use_pass_mist] for vl in sc.view_layers},
        "tree": tree,
        "images": sorted(i.name for i in bpy.data.images),
    }


def check_setup_remove(args):
    """Set Up then Remove leaves every setting (and the artist's tree) as it was; colour management untouched."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    compat = mod.addon.compat
    try:
        sc.view_settings.view_transform = "AgX"
    except TypeError:
        sc.view_settings.view_transform = "Filmic"
    sc.view_settings.exposure = 0.5
    for look in ("AgX - Punchy", "Punchy", "Filmic - High Contrast", "High Contrast"):
        try:
            sc.view_settings.look = look
            break
        except TypeError:
            continue
    sc.render.film_transparent = False
    if args.get("artist_tree"):
        nt = compat.compositor_tree(sc)
        blur = nt.nodes.new("CompositorNodeBlur")
        blur.name = "My Blur"
    if args.get("animated_camera"):
        sc.camera.keyframe_insert("location", frame=1)
    before = _snapshot(sc, compat)
    res = mod.addon.compositor.wiring.setup(sc)
    during = _snapshot(sc, compat)
    restored = mod.addon.compositor.wiring.remove(sc)
    after = _snapshot(sc, compat)
    _result(
        before=before,
        during=during,
        after=after,
        changes=res["changes"],
        warnings=res["warnings"],
        restored=restored,
        key_left="kasumi_setup" in sc,
    )


def check_colour_management(args):
    """The group works in scene-linear: its EXR output is the same under every view transform."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    sc.kasumi.turbidity = 4.0
    mod.addon.compositor.wiring.setup(sc)
    outs = {}
    for vt in ("Standard", "Filmic", "AgX"):
        try:
            sc.view_settings.view_transform = vt
        except TypeError:  # not in this Blender's OCIO config
            continue
        outs[vt] = pipeline.render_frame(sc, os.path.join(args["cache"], f"vt_{vt}.exr"))["output"]
    outs["AgX png"] = pipeline.render_frame(sc, os.path.join(args["cache"], "vt_agx.png"))["output"]
    _result(outputs=outs, warning=mod.addon.compositor.wiring.colour_warning(sc))


# ---------------------------------------------------------------- Gamma in nodes
def check_gamma_nodes(args):
    """The group's Gamma against the core: Layer = Gamma for a white, opaque layer and zero airlight.

    Compositor only (no Render Layers): Depth from an EXR of distances, Ray
    Factor 1, the sockets set directly for each (T, h0).
    """
    _name, mod, pipeline = _load()
    compat, wiring = mod.addon.compat, mod.addon.compositor.wiring
    sc = bpy.context.scene
    h, w = args["height"], args["width"]
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = w, h, 100
    if args.get("camera"):
        sc.kasumi.camera = args["camera"]
    group = wiring.group_for(sc)
    nt = compat.compositor_tree(sc)
    nt.nodes.clear()
    depth = nt.nodes.new("CompositorNodeImage")
    depth.image = bpy.data.images.load(args["depth"])
    depth.image.colorspace_settings.name = "Non-Color"
    sep = nt.nodes.new("CompositorNodeSeparateColor")
    nt.links.new(depth.outputs["Image"], sep.inputs[0])
    gn = nt.nodes.new("CompositorNodeGroup")
    gn.node_tree = group
    nt.links.new(sep.outputs["Red"], gn.inputs["Depth"])
    gn.inputs["Image"].default_value = (1.0, 1.0, 1.0, 1.0)
    gn.inputs["Airlight"].default_value = (0.0, 0.0, 0.0, 1.0)
    gn.inputs["Airlight Gradient"].default_value = 0.0
    out = _final(nt, compat)
    nt.links.new(gn.outputs["Layer"], out.inputs[0])
    outs = []
    for T, h0 in args["cases"]:
        gn.inputs["Turbidity"].default_value = T
        gn.inputs["Observer Height"].default_value = h0
        path = os.path.join(args["cache"], f"gamma_T{T:g}_h{h0:g}.exr")
        pipeline.configure_output(sc, path)
        sc.render.filepath = path
        sc.render.use_file_extension = False
        bpy.ops.render.render(write_still=True)
        outs.append({"T": T, "h0": h0, "path": path})
    _result(
        outputs=outs, group=group.name, inputs=[s.name for s in gn.inputs], outputs_names=[s.name for s in gn.outputs]
    )


def _final(nt, compat):
    if compat.IS50:
        nt.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        return nt.nodes.new("NodeGroupOutput")
    return nt.nodes.new("CompositorNodeComposite")


# ---------------------------------------------------------------- upgrade
def _curves(mod, sc):
    nt = mod.addon.compat.compositor_tree(sc, create=False)
    ad = nt.animation_data
    keys = [
        {"path": fc.data_path, "index": fc.array_index, "points": [[p.co[0], p.co[1]] for p in fc.keyframe_points]}
        for fc in mod.addon.compat.fcurves_of(nt)
    ]
    drivers = [
        {
            "path": fc.data_path,
            "index": fc.array_index,
            "valid": fc.driver.is_valid,
            "targets": [v.targets[0].data_path for v in fc.driver.variables],
            "names": [v.name for v in fc.driver.variables],
        }
        for fc in ad.drivers
    ]
    return keys, drivers


def check_upgrade_010(args):
    """Open the .blend saved by Kasumi 0.1.0 (keys on Turbidity, a driver on Airlight): upgraded on load."""
    _name, mod, _pipeline = _load()
    blend = os.path.join(args["cache"], "kasumi_010_keyed.blend")
    shutil.copyfile(args["blend"], blend)
    bpy.ops.wm.open_mainfile(filepath=blend)  # load_post upgrades
    sc = bpy.context.scene
    wiring = mod.addon.compositor.wiring
    gn = wiring.group_node(sc)
    keys, drivers = _curves(mod, sc)
    owner, _prop = wiring.turbidity_owner(sc)
    sc.kasumi.cache_dir = os.path.join(args["cache"], "cache", "")
    _exr_output(sc, os.path.join(args["cache"], "up_"))
    sc.frame_start, sc.frame_end = 1, 3
    bpy.ops.render.render(animation=True)
    frames = [os.path.join(args["cache"], f"up_{f:04d}.exr") for f in (1, 2, 3)]
    t_seen = []
    for f in (1, 2, 3):
        sc.frame_set(f)
        t_seen.append(gn.inputs["Turbidity"].default_value)
    nt = mod.addon.compat.compositor_tree(sc, create=False)
    _result(
        version=gn.node_tree.get("kasumi_version"),
        inputs=[s.name for s in gn.inputs],
        keys=keys,
        drivers=drivers,
        owner_is_socket=owner is not sc.kasumi,
        status=sc.kasumi.status,
        frames=frames,
        t_seen=t_seen,
        nodes=sorted(n.name for n in nt.nodes),
        render_layers=any(n.bl_idname == "CompositorNodeRLayers" for n in nt.nodes),
        airlight_channel0=gn.inputs["Airlight"].default_value[0],
        airlight_color0=sc.kasumi.airlight_color[0],
    )


# ---------------------------------------------------------------- working space
def check_working_space(args):
    """ACEScg (5.x): the group's constants are per ACEScg channel; the render and plate arrive in ACEScg."""
    name, mod, pipeline = _load()
    if not hasattr(bpy.data, "colorspace"):
        _result(skipped="no working-space choice before Blender 5.0")
        return
    ret = bpy.ops.wm.set_working_color_space(working_space=args["space"], convert_colors=False)
    sc = _scene(args, name, pipeline)
    sc.kasumi.turbidity = args["turbidity"]
    mod.addon.compositor.wiring.setup(sc)
    gn = mod.addon.compositor.wiring.group_node(sc)
    out = pipeline.render_frame(sc, os.path.join(args["cache"], "ws.exr"))["output"]
    passes, view = _passes_and_view(sc, pipeline, args["cache"], "ws")
    _result(
        ret=sorted(ret),
        space=bpy.data.colorspace.working_space,
        group=gn.node_tree.name,
        matrix=mod.addon.compat.working_space_matrix(),
        output=out,
        passes=passes,
        view=view,
        height_m=mod.addon.compat.observer_height(sc),
    )


# ---------------------------------------------------------------- shadow catcher / holdout
def check_shadow_catcher(args):
    """A Cycles shadow catcher ground and a holdout standing for real foreground."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    sc.cycles.samples = 16
    meshes = sorted((ob for ob in sc.objects if ob.type == "MESH"), key=lambda ob: ob.dimensions.x)
    ground = meshes[-1]
    ground.is_shadow_catcher = True
    near = meshes[0]
    bpy.ops.mesh.primitive_cube_add(size=12.0, location=(near.location.x + 25.0, 200.0, 6.0))
    holdout = bpy.context.active_object
    holdout.is_holdout = True
    sc.kasumi.turbidity = args["turbidity"]
    mod.addon.compositor.wiring.setup(sc)
    out = pipeline.render_frame(sc, os.path.join(args["cache"], "catcher.exr"))["output"]
    passes, view = _passes_and_view(sc, pipeline, args["cache"], "catcher")
    _result(output=out, passes=passes, view=view, height_m=mod.addon.compat.observer_height(sc))


# ---------------------------------------------------------------- EEVEE, refusals
def check_eevee(args):
    """The same group under EEVEE (its Depth pass says "no hit" with 2^20, not Cycles' 1e10)."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    items = [i.identifier for i in sc.render.bl_rna.properties["engine"].enum_items]
    sc.render.engine = "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in items else "BLENDER_EEVEE"
    # one sample: the group is compared with `kasumi composite` on the passes this render wrote, so more
    # samples test nothing more; EEVEE's default 64 on software GL took 6 min a render on the loaded machine
    sc.eevee.taa_render_samples = 1
    sc.kasumi.turbidity = args["turbidity"]
    mod.addon.compositor.wiring.setup(sc)
    out = pipeline.render_frame(sc, os.path.join(args["cache"], "eevee.exr"))["output"]
    passes, view = _passes_and_view(sc, pipeline, args["cache"], "eevee")
    _result(
        engine=sc.render.engine, output=out, passes=passes, view=view, height_m=mod.addon.compat.observer_height(sc)
    )


def check_refusals(args):
    """What the group cannot serve is refused with one line before anything changes."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    out = {}
    sc.render.use_border = True
    sc.render.use_crop_to_border = True
    out["crop"] = _try(mod, sc)
    sc.render.use_crop_to_border = False
    out["border"] = _try(mod, sc)  # a region alone is fine
    mod.addon.compositor.wiring.remove(sc)
    sc.render.use_border = False
    sc.view_layers.new("Second")
    out["layers"] = _try(mod, sc)
    mod.addon.compositor.wiring.remove(sc)
    sc.camera.data.type = "ORTHO"
    out["ortho"] = _try(mod, sc)
    _result(**out)


def _try(mod, sc):
    try:
        res = mod.addon.compositor.wiring.setup(sc)
    except Exception as exc:
        return {"error": str(exc), "type": type(exc).__name__, "set_up": "kasumi_setup" in sc}
    return {"warnings": res["warnings"], "set_up": "kasumi_setup" in sc}


def check_reduced_maps(args):
    """A render large enough for the reduced View map (5.x): the frame, its passes and view, the map sizes,
    and a group of the previous layout version rebuilt on load with its key on a socket kept."""
    _name, mod, pipeline = _load()
    sc = build_test_scene(args["width"], args["height"], 1)
    st = sc.kasumi
    st.cache_dir = os.path.join(args["cache"], "cache", "")
    st.background_path = args["background"]
    st.airlight_from = args["airlight_from"]
    st.airlight_color = (0.55, 0.62, 0.8)
    st.turbidity = args["turbidity"]
    mod.addon.compositor.wiring.setup(sc)
    out = pipeline.render_frame(sc, os.path.join(args["cache"], "reduced.exr"))["output"]
    passes, view = _passes_and_view(sc, pipeline, args["cache"], "reduced")
    sizes = {k: list(img.size) for k, img in _maps(mod, sc).items()}
    scales = {k: mod.addon.compositor.view_maps.map_scale(img) for k, img in _maps(mod, sc).items()}
    plate_is_file = not _maps(mod, sc)["Plate"].is_float
    resized = _resized_maps(mod, sc)
    gn = mod.addon.compositor.wiring.group_node(sc)
    gn.inputs["Airlight Gradient"].keyframe_insert("default_value", frame=1)
    g = gn.node_tree
    g["kasumi_version"] = 3  # as a file of the previous layout version is read
    g.nodes.remove(next(n for n in g.nodes if n.bl_idname == "CompositorNodeDilateErode"))
    blend = os.path.join(args["cache"], "old_layout.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    bpy.ops.wm.open_mainfile(filepath=blend)  # load_post rebuilds the layout in place
    sc = bpy.context.scene
    gn = mod.addon.compositor.wiring.group_node(sc)
    g = gn.node_tree
    _result(
        output=out,
        passes=passes,
        view=view,
        height_m=mod.addon.compat.observer_height(sc),
        sizes=sizes,
        scales={k: None if v is None else list(v) for k, v in scales.items()},
        resized=resized,
        plate_is_file=plate_is_file,
        blender=list(bpy.app.version),
        reloaded_version=g.get("kasumi_version"),
        reloaded_intact=g.get("kasumi_structure") == mod.addon.compositor.node_group.structure_key(g),
        reloaded_curves=[fc.data_path for fc in mod.addon.compat.fcurves_of(gn.id_data)],
    )


def _resized_maps(mod, sc):
    """The render made smaller than the reduced maps' size, then a frame change (whose handler rebuilds the maps
    alone): the maps' sizes, whether the Scale nodes agree before and after the next render's check; the size
    is put back (and its maps rebuilt) afterwards."""
    wiring, handlers = mod.addon.compositor.wiring, mod.addon.compositor.handlers
    w, h = sc.render.resolution_x, sc.render.resolution_y
    sc.render.resolution_x, sc.render.resolution_y = w // 2, h // 2
    sc.frame_set(sc.frame_current)
    out = {"sizes": {k: list(img.size) for k, img in _maps(mod, sc).items()}, "current": wiring.scales_current(sc)}
    out["verdict"] = handlers.ensure_current(sc)[0]
    out["current_after"] = wiring.scales_current(sc)
    nt = mod.addon.compat.compositor_tree(sc)
    out["scale_nodes"] = sorted(n.get(wiring.MARK) for n in nt.nodes if n.bl_idname == "CompositorNodeScale")
    sc.render.resolution_x, sc.render.resolution_y = w, h
    handlers.ensure_current(sc)
    return out


def _maps(mod, sc):
    names = mod.addon.compositor.view_maps.image_names(sc)
    return {k: bpy.data.images[n] for k, n in names.items() if n in bpy.data.images}


def check_rebuild_keeps_keys(args):
    """A rebuild of today's group (a new layout version) keeps the artist's keys on its sockets."""
    name, mod, pipeline = _load()
    sc = _scene(args, name, pipeline)
    mod.addon.compositor.wiring.setup(sc)
    gn = mod.addon.compositor.wiring.group_node(sc)
    sock = gn.inputs["Airlight Gradient"]
    for frame, v in ((1, 0.0), (3, 1.0)):
        sock.default_value = v
        sock.keyframe_insert("default_value", frame=frame)
    ident = [s.identifier for s in gn.inputs]
    del gn.node_tree["kasumi_version"]  # as a future layout version would find it
    mod.addon.compositor.wiring.refresh(sc)
    sc.frame_set(2)
    curves = [fc.data_path for fc in mod.addon.compat.fcurves_of(gn.id_data)]
    _result(
        version=gn.node_tree.get("kasumi_version"),
        curves=curves,
        value=gn.inputs["Airlight Gradient"].default_value,
        same_identifiers=ident == [s.identifier for s in gn.inputs],
        inputs=[s.name for s in gn.inputs],
    )


# ---------------------------------------------------------------- visibility
def check_visibility(args):
    """Visibility (km) <-> T both ways, McCartney classes, a saved preset loaded back."""
    name, mod, _pipeline = _load()
    sc = build_test_scene()
    st = sc.kasumi
    coeff = import_module(name + ".core.scattering.coefficients")
    h0 = mod.addon.compat.observer_height(sc)
    trips = []
    for v in args["visibilities"]:
        st.visibility_km = v
        trips.append([v, st.turbidity, st.visibility_km, coeff.turbidity_for_visibility(v, h0)])
    st.turbidity = 3.0
    st.status = ""
    st.visibility_km = 0.5  # thin fog: out of reach
    refused = [st.turbidity, st.status]
    classes = {}
    for cls in args["classes"]:
        bpy.ops.kasumi.visibility_class(name=cls)
        classes[cls] = st.turbidity
    st.visibility_km = 17.0
    bpy.ops.kasumi.visibility_preset_add(name="My Shot")
    folder = bpy.utils.user_resource("SCRIPTS", path=os.path.join("presets", "kasumi", "visibility"))
    files = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
    st.visibility_km = 5.0
    if files:
        bpy.ops.script.execute_preset(
            filepath=os.path.join(folder, files[0]), menu_idname="KASUMI_MT_visibility_presets"
        )
    prop = st.bl_rna.properties["visibility_km"]
    _result(
        h0=h0,
        trips=trips,
        refused=refused,
        classes=classes,
        files=files,
        after_preset=st.visibility_km,
        animatable=prop.is_animatable,
        folder=folder,
    )


def check_descriptions(args):
    """Every scene.kasumi property and every Kasumi operator (and its properties) has a tooltip."""
    _name, _mod, _pipeline = _load()
    st = bpy.context.scene.kasumi
    props = {
        p.identifier: {"description": p.description, "animatable": p.is_animatable}
        for p in st.bl_rna.properties
        if p.identifier not in ("rna_type", "name")
    }
    ops = {}
    for op in dir(bpy.ops.kasumi):
        rna = getattr(bpy.ops.kasumi, op).get_rna_type()
        ops[op] = {
            "description": rna.description,
            "properties": {
                p.identifier: p.description for p in rna.properties if p.identifier != "rna_type" and not p.is_hidden
            },
        }  # hidden: not in any UI
    paths = {
        p.identifier: getattr(p, "is_path_supports_blend_relative", None)
        for p in st.bl_rna.properties
        if getattr(p, "subtype", "") in ("FILE_PATH", "DIR_PATH")
    }
    _result(properties=props, operators=ops, paths=paths, version=list(bpy.app.version))
