"""
Blender halves of tests/blender/test_own_file.py (imported by bpy_checks.py)
===========================================================================

The artist's own file: saved and reopened, Set Up undone and redone, rendered
where Kasumi is not installed, and refused when its maps were made for another
camera. Renders are F12 (``bpy.ops.render.render(write_still=True)``) into
32-bit EXR files that the pytest side compares. Each ``check_*`` prints one
``RESULT`` line.
"""

from __future__ import annotations

import os

import bpy
from check_io import load_kasumi
from check_io import result as _result
from small_scene import build_test_scene

__all__ = ["check_own_file_plain", "check_own_file_refusals", "check_own_file_save", "check_own_file_undo"]


def _f12(scene, path: str):
    """F12 into a 32-bit RGBA EXR at ``path``; returns None, or Blender's error line when it refused."""
    ims = scene.render.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "IMAGE"
    ims.file_format, ims.color_depth, ims.color_mode = "OPEN_EXR", "32", "RGBA"
    scene.render.filepath = path
    scene.render.use_file_extension = False
    try:
        bpy.ops.render.render(write_still=True)
    except RuntimeError as exc:
        return str(exc).strip()
    return None


def _scene(args):
    sc = build_test_scene()
    st = sc.kasumi
    st.cache_dir = os.path.join(args["dir"], "cache", "")
    st.background_path = args["background"]
    st.airlight_from = args["airlight_from"]
    if args["airlight_from"] == "sky":
        st.sky_path = args["sky"]
    st.airlight_color = (0.5, 0.6, 0.8)
    st.turbidity = 4.0
    if args.get("keyed"):  # T keyed in the sidebar: 3 at frame 1, 9 at frame 20
        st.turbidity = 3.0
        st.keyframe_insert("turbidity", frame=1)
        st.turbidity = 9.0
        st.keyframe_insert("turbidity", frame=20)
        sc.frame_set(10)
    return sc


def _maps(sc):
    return {
        img.name: [img.source, bool(img.packed_file), list(img.size)]
        for img in bpy.data.images
        if img.name.startswith("Kasumi ")
    }


def check_own_file_save(args):
    """Set Up, F12, save, reopen (open_mainfile), F12 again; the file's size, maps and text block."""
    _name, mod = load_kasumi()
    d = args["dir"]
    sc = _scene(args)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(d, "bare.blend"))
    bare = os.path.getsize(os.path.join(d, "bare.blend"))
    assert "FINISHED" in bpy.ops.kasumi.setup_compositor()
    before = os.path.join(d, "before.exr")
    err_before = _f12(sc, before)
    if args.get("keyed"):  # another frame, another T: the keys must travel, not only the value at save time
        sc.frame_set(20)
        _f12(sc, os.path.join(d, "before_f20.exr"))
        sc.frame_set(10)
    blend = os.path.join(d, "own.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    live_paths = sorted(v.targets[0].data_path for v in _variables(mod, sc))
    bpy.ops.wm.open_mainfile(filepath=blend)
    sc = bpy.context.scene
    text = bpy.data.texts.get(mod.addon.compositor.handlers.TEXT_NAME)
    maps = _maps(sc)
    reopened = os.path.join(d, "reopened.exr")
    err_after = _f12(sc, reopened)
    _result(
        before=before,
        reopened=reopened,
        errors=[err_before, err_after],
        bare_size=bare,
        size=os.path.getsize(blend),
        blend=blend,
        maps=maps,
        blender=list(bpy.app.version),
        text=text.as_string() if text else None,
        live_paths=live_paths,
        reopened_paths=sorted(v.targets[0].data_path for v in _variables(mod, sc)),
        status=sc.kasumi.status,
    )


def _variables(mod, sc):
    nt = mod.addon.compat.compositor_tree(sc, create=False)
    return [v for fc in nt.animation_data.drivers for v in fc.driver.variables if v.type == "SINGLE_PROP"]


def check_own_file_plain(args):
    """A fresh Blender where Kasumi is neither installed nor enabled (``with_kasumi``: a fresh one where it
    is): open the saved file and F12."""
    if args.get("with_kasumi"):
        load_kasumi()
    else:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=args["blend"])
    sc = bpy.context.scene
    out = os.path.join(args["dir"], "fresh_kasumi.exr" if args.get("with_kasumi") else "plain.exr")
    err = _f12(sc, out)
    if args.get("frame"):
        sc.frame_set(args["frame"])
        err = err or _f12(sc, os.path.join(args["dir"], f"plain_f{args['frame']}.exr"))
    nt = sc.node_tree if bpy.app.version < (5, 0, 0) else sc.compositing_node_group
    drivers = [[fc.data_path, fc.array_index, fc.driver.is_valid] for fc in nt.animation_data.drivers]
    _result(
        plain=out,
        error=err,
        kasumi_registered=hasattr(bpy.types.Scene, "kasumi"),
        addons=sorted(bpy.context.preferences.addons.keys()),
        drivers=drivers,
    )


def check_own_file_undo(args):
    """Set Up, F12; undo (Set Up gone), redo, F12; and a reopened file whose Set Up is undone and redone."""
    _name, mod = load_kasumi()
    d = args["dir"]
    _scene(args)
    bpy.ops.ed.undo_push(message="scene built")
    assert "FINISHED" in bpy.ops.kasumi.setup_compositor()
    bpy.ops.ed.undo_push(message="Set Up Aerial Perspective")
    first = os.path.join(d, "first.exr")
    errors = [_f12(bpy.context.scene, first)]
    bpy.ops.ed.undo()
    undone = "kasumi_setup" in bpy.context.scene
    bpy.ops.ed.redo()
    redone = "kasumi_setup" in bpy.context.scene
    vm = mod.addon.compositor.view_maps
    after_redo = vm.state(bpy.context.scene)[0]  # what render_pre finds (informational)
    again = os.path.join(d, "redone.exr")
    errors.append(_f12(bpy.context.scene, again))
    blend = os.path.join(d, "undo.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    bpy.ops.wm.open_mainfile(filepath=blend)  # the reported session: reopened, Set Up undone and redone
    bpy.ops.ed.undo_push(message="opened")
    assert "FINISHED" in bpy.ops.kasumi.setup_compositor()
    bpy.ops.ed.undo_push(message="Set Up again")
    bpy.ops.ed.undo()
    bpy.ops.ed.redo()
    third = os.path.join(d, "reopened_redone.exr")
    errors.append(_f12(bpy.context.scene, third))
    _result(
        renders=[first, again, third],
        errors=errors,
        undone_setup_left=undone,
        redone_setup=redone,
        state_after_redo=after_redo,
        status=bpy.context.scene.kasumi.status,
    )


def _refused(sc, path):
    err = _f12(sc, path)
    return {"error": err, "written": os.path.exists(path), "status": sc.kasumi.status, "camera": bool(sc.camera)}


def check_own_file_refusals(args):
    """Orthographic camera or a cleared plate after Set Up: refused (camera kept); a missing plate file: warned."""
    name, _mod = load_kasumi()
    render = __import__(name + ".addon.pipeline.render", fromlist=["render_frame"])
    d = args["dir"]
    sc = _scene(args)
    bpy.ops.kasumi.setup_compositor()
    out = {"first": _f12(sc, os.path.join(d, "ok.exr"))}
    sc.camera.data.type = "ORTHO"
    out["ortho"] = _refused(sc, os.path.join(d, "ortho.exr"))
    try:
        render.render_frame(sc, os.path.join(d, "ortho_batch.exr"))
        out["ortho_batch"] = None
    except Exception as exc:  # the batch's one-line error
        out["ortho_batch"] = [type(exc).__name__, str(exc)]
    sc.camera.data.type = "PERSP"
    out["persp_again"] = _f12(sc, os.path.join(d, "persp_again.exr"))
    sc.kasumi.background_path = ""
    out["no_plate"] = _refused(sc, os.path.join(d, "no_plate.exr"))
    sc.kasumi.background_path = args["background"]
    blend = os.path.join(d, "refusals.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    moved = args["background"] + ".away"
    os.replace(args["background"], moved)
    try:
        bpy.ops.wm.open_mainfile(filepath=blend)
        sc = bpy.context.scene
        out["missing"] = {"error": _f12(sc, os.path.join(d, "missing.exr")), "status": sc.kasumi.status}
        sc.camera.rotation_euler.z += 0.1  # now the maps are for another view and the plate cannot be read
        out["missing_moved"] = _refused(sc, os.path.join(d, "missing_moved.exr"))
    finally:
        os.replace(moved, args["background"])
    bpy.ops.wm.open_mainfile(filepath=blend)  # a script turns the camera of the reopened file: rebuilt
    sc = bpy.context.scene
    sc.camera.rotation_euler.z += 0.1
    out["turned"] = _f12(sc, os.path.join(d, "turned.exr"))
    bpy.ops.kasumi.setup_compositor()  # Set Up again makes every map anew: the reference
    out["turned_setup"] = _f12(sc, os.path.join(d, "turned_setup.exr"))
    _result(**out)
