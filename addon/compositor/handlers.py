"""
Application handlers: the per-camera maps are derived, checked before every render, saved with the file
=======================================================================================================

- ``render_pre``: before every render (F12, Ctrl+F12, scripts, the batch)
  :func:`ensure_current` compares the maps with the scene as it is (the
  evaluated camera, the photos) and rebuilds them when they differ. When they
  were made for another camera or projection (or other inputs) and cannot be
  rebuilt, the render is refused: Kasumi prints one line, shows it in the
  sidebar's status and takes the scene camera away for that render, so
  Blender stops with "no camera"; ``render_post`` / ``render_cancel`` put the
  camera back. A photo that is missing while the maps match gives a warning
  and the saved maps are used.
- ``load_post``: upgrades 0.1.0 files (:mod:`addon.compositor.upgrade`) and
  points the drivers at the live settings again; it never builds maps (the
  camera is not evaluated yet on load: that built maps of an identity matrix).
- ``save_pre``: brings the maps up to date, packs them
  (:func:`view_maps.pack`), points Kasumi's drivers at plain custom
  properties of the scene (:func:`bake_drivers`: a Blender without Kasumi
  cannot resolve ``kasumi.turbidity``) and writes the text block
  :data:`TEXT_NAME`; ``save_post`` points the drivers back.
- ``frame_change_post``, ``depsgraph_update_post``, ``undo_post``,
  ``redo_post``: keep the maps current between renders (in the interface after
  the edit settles, a timer).

A failure never raises into Blender: it is shown in the sidebar's status.

Public: :data:`HANDLERS`, :data:`TEXT_NAME`, :func:`ensure_current`,
:func:`bake_drivers`, :func:`unbake_drivers`, :func:`register`, :func:`unregister`.
"""

from __future__ import annotations

import json
import re
import sys
import time

import bpy

from ...core.errors import KasumiInputError, one_line
from .. import compat
from . import upgrade, view_maps, wiring

__all__ = ["BAKED_KEY", "HANDLERS", "TEXT_NAME", "bake_drivers", "ensure_current", "register", "unbake_drivers"]

SETTLE_S = 0.25
"""Interactive edits: seconds of quiet before the maps are re-prepared."""

TEXT_NAME = "Kasumi Baked Maps"
"""The text block that says, in the file, what was baked and when."""

BAKED_KEY = "kasumi_baked_drivers"
"""Scene ID property (JSON {custom property: setting path}) while the drivers read custom properties."""


def _set_up(scene) -> bool:
    return compat.SETUP_KEY in scene and wiring.is_set_up(scene)


def _only_files_missing(old, now) -> bool:
    """The maps match the camera and the inputs; only photos that are no longer on disk stand in the way."""
    if old is None or old["camera"] != now["camera"] or old["inputs"] != now["inputs"]:
        return False
    return all(now["stamps"].get(k) in (None, v) for k, v in old["stamps"].items())


def _made_for(old) -> str:
    if old is None:
        return "no camera (none were made)"
    cam = old["camera"]
    return f"camera {cam['camera']!r} ({cam['projection'].lower()}, {cam['width']}x{cam['height']})"


def _failure(scene, camera, reason: str) -> tuple:
    """("warning" | "refused", line) when the maps cannot be rebuilt for ``reason``."""
    old = view_maps.stored_key(scene)
    try:
        now = view_maps.key_parts(scene, camera)
    except KasumiInputError:
        now = None
    if now is not None and _only_files_missing(old, now) and view_maps.intact(scene):
        return "warning", f"Kasumi: {reason}; rendering with the maps saved in the file (they match)"
    line = (
        f"Kasumi refuses to render scene {scene.name!r}: its maps were made for {_made_for(old)} and cannot "
        f"be rebuilt: {reason}; fix that, or Remove the aerial perspective"
    )
    return "refused", line


def ensure_current(scene, camera=None) -> tuple:
    """(verdict, line): make a set-up scene's maps current before a render.

    ``"ok"`` (already current), ``"rebuilt"``, ``"warning"`` (a photo is
    missing, the maps match: the saved ones are used) or ``"refused"``
    (made for another camera, projection or inputs and cannot be rebuilt).
    """
    camera = camera or view_maps.evaluated_camera(scene)
    verdict, detail = view_maps.state(scene, camera)
    if verdict == "current":
        if not wiring.scales_current(scene):  # a 4.x map a frame handler rebuilt at another size
            wiring.refresh(scene, camera)
            return "rebuilt", ""
        return "ok", ""
    if verdict == "unusable":
        return _failure(scene, camera, one_line(detail))
    try:
        view_maps.prepare(scene, camera, force=True)
        wiring.refresh(scene, camera)
    except KasumiInputError as exc:
        return _failure(scene, camera, one_line(exc))
    return "rebuilt", ""


def _update(scene, camera=None) -> None:
    camera = camera or view_maps.evaluated_camera(scene)
    try:
        if not wiring.is_set_up(scene):
            return
        view_maps.prepare(scene, camera)
        gn = wiring.group_node(scene)
        if not (wiring.height_driver_current(scene, gn) and wiring.scales_current(scene)):
            wiring.refresh(scene, camera)
    except KasumiInputError as exc:
        scene.kasumi.status = _failure(scene, camera, one_line(exc))[1]
    except Exception as exc:
        scene.kasumi.status = f"Kasumi could not update its maps: {one_line(exc)}"


# ------------------------------------------------------------------ render
_refused: dict = {}
"""Scene name -> the camera taken away for a refused render (put back when the render ends)."""


@bpy.app.handlers.persistent
def on_render_pre(scene, *_args) -> None:
    """Check (and rebuild) the maps before every render; refuse one that would use maps of another camera."""
    if not _set_up(scene):
        return
    try:
        verdict, line = ensure_current(scene)
    except Exception as exc:
        verdict, line = "refused", f"Kasumi refuses to render scene {scene.name!r}: {one_line(exc)}"
    if verdict in ("warning", "refused"):
        sys.stderr.write(line + "\n")
        scene.kasumi.status = line
    if verdict == "refused" and scene.camera is not None:
        _refused[scene.name] = scene.camera
        scene.camera = None  # Blender then refuses the render ("no camera") before anything is written


@bpy.app.handlers.persistent
def on_render_done(scene, *_args) -> None:
    cam = _refused.pop(scene.name, None)
    if cam is not None:
        scene.camera = cam


# ------------------------------------------------------------------ drivers
def _scene_variables(scene):
    """Single-property driver targets of the scene's compositor that read a setting of this scene."""
    nt = compat.compositor_tree(scene, create=False)
    ad = nt.animation_data if nt is not None else None
    for fc in ad.drivers if ad is not None else ():
        for v in fc.driver.variables:
            if v.type == "SINGLE_PROP" and v.targets[0].id == scene:
                yield v.targets[0]


def _remove_fcurves(id_data, data_path: str) -> None:
    ad = id_data.animation_data
    action = getattr(ad, "action", None) if ad is not None else None
    if action is None:
        return
    bags = [action] if getattr(action, "fcurves", None) is not None else []
    for layer in getattr(action, "layers", ()):
        for strip in layer.strips:
            bags.extend(getattr(strip, "channelbags", ()))
    for bag in bags:
        for fc in [fc for fc in bag.fcurves if fc.data_path == data_path]:
            bag.fcurves.remove(fc)


def _copy_keys(scene, path: str, prop: str) -> None:
    """Keys of the setting ``path`` (``kasumi.x`` or ``kasumi.x[i]``) copied onto the custom property."""
    m = re.fullmatch(r"(.+?)(?:\[(\d+)\])?", path)
    if m is None:  # the pattern matches every string; this keeps the type checker's None out
        return
    base, index = m.group(1), int(m.group(2) or 0)
    src = next((fc for fc in compat.fcurves_of(scene) if fc.data_path == base and fc.array_index == index), None)
    if src is None or not len(src.keyframe_points):
        return
    target = f'["{prop}"]'
    for kp in src.keyframe_points:
        scene[prop] = float(kp.co[1])
        scene.keyframe_insert(target, frame=kp.co[0])
    dst = next(fc for fc in compat.fcurves_of(scene) if fc.data_path == target)
    dst.extrapolation = src.extrapolation
    for a, b in zip(src.keyframe_points, dst.keyframe_points, strict=True):
        for attr in ("interpolation", "easing", "handle_left_type", "handle_right_type"):
            setattr(b, attr, getattr(a, attr))
        b.handle_left, b.handle_right = a.handle_left, a.handle_right
    dst.update()


def bake_drivers(scene) -> dict:
    """Point drivers that read ``kasumi.*`` settings at custom properties holding the same values and keys.

    A Blender without Kasumi resolves ``["kasumi_turbidity"]`` but not
    ``kasumi.turbidity`` (an invalid driver writes 0). Returns
    {custom property: setting path}; :func:`unbake_drivers` undoes it.
    """
    done = json.loads(scene.get(BAKED_KEY, "{}") or "{}")
    for t in _scene_variables(scene):
        path = t.data_path
        if not path.startswith("kasumi."):
            continue
        prop = "kasumi_" + re.sub(r"\[(\d+)\]", r"_\1", path[len("kasumi.") :])
        if prop not in done:
            scene[prop] = float(scene.path_resolve(path))
            _copy_keys(scene, path, prop)
            done[prop] = path
        t.data_path = f'["{prop}"]'
    if done:
        scene[BAKED_KEY] = json.dumps(done)
    return done


def unbake_drivers(scene) -> None:
    """Point the drivers back at the live ``kasumi.*`` settings and drop the custom properties."""
    if BAKED_KEY not in scene:
        return
    done = json.loads(scene[BAKED_KEY] or "{}")
    for t in _scene_variables(scene):
        m = re.fullmatch(r'\["(kasumi_\w+)"\]', t.data_path)
        if m and m.group(1) in done:
            t.data_path = done[m.group(1)]
    for prop in done:
        _remove_fcurves(scene, f'["{prop}"]')
        if prop in scene:
            del scene[prop]
    del scene[BAKED_KEY]


# ------------------------------------------------------------------ the text block
def _scene_lines(scene, verdict: str, line: str) -> list:
    st = scene.kasumi
    key = view_maps.stored_key(scene) or {"camera": {}, "inputs": {}}
    cam = key["camera"]
    maps = [img for img in (bpy.data.images.get(n) for n in view_maps.image_names(scene).values()) if img]
    out = [
        f"Scene {scene.name!r}: camera {cam.get('camera')!r} ({str(cam.get('projection', '?')).lower()}, "
        f"{cam.get('focal_mm', '?')} mm, {cam.get('width', '?')}x{cam.get('height', '?')} px), "
        f"airlight from {key['inputs'].get('airlight_from', st.airlight_from)}",
        f"  turbidity {st.turbidity:.3f} at save time (the drivers read the scene's custom properties "
        "kasumi_* in a Blender without Kasumi)",
    ]
    for name in ("background", "sky"):
        if key["inputs"].get(name):
            src = key["inputs"][name]
            out.append(f"  {name} photo: {src[0] if isinstance(src, list) else src}")
    for img in maps:
        out.append(f"  map {img.name!r}: {img.size[0]}x{img.size[1]}, built {img.get('kasumi_built', '?')}, packed")
    if verdict in ("warning", "refused"):
        out.append(f"  NOT CURRENT: {line}")
    return out


def _write_text(lines: list) -> None:
    txt = bpy.data.texts.get(TEXT_NAME) or bpy.data.texts.new(TEXT_NAME)
    head = [
        "Kasumi: what this file's aerial perspective was baked from",
        f"Written when the file was saved, {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}.",
        "Everything the compositor needs is in this file (native nodes, packed maps), so a Blender without",
        "Kasumi renders it the same. Without Kasumi nothing is recomputed: after a change of camera, lens,",
        "render size or photos, open the file where Kasumi is enabled; it rebuilds the maps before the next",
        "render and refuses to render with maps of another camera.",
        "",
    ]
    txt.from_string("\n".join(head + lines) + "\n")


@bpy.app.handlers.persistent
def on_save_pre(*_args) -> None:
    lines = []
    for scene in [s for s in bpy.data.scenes if _set_up(s)]:
        try:
            verdict, line = ensure_current(scene)
        except Exception as exc:  # the maps as they are still go into the file
            verdict, line = "refused", f"Kasumi could not update its maps: {one_line(exc)}"
        try:
            view_maps.pack(scene)
            bake_drivers(scene)
            lines += _scene_lines(scene, verdict, line)
        except Exception as exc:
            scene.kasumi.status = f"Kasumi could not store its maps in the file: {one_line(exc)}"
    if lines:
        _write_text(lines)


@bpy.app.handlers.persistent
def on_save_post(*_args) -> None:
    for scene in bpy.data.scenes:
        try:
            unbake_drivers(scene)
        except Exception as exc:
            sys.stderr.write(f"Kasumi could not restore its drivers: {one_line(exc)}\n")


# ------------------------------------------------------------------ load, frames, edits, undo
@bpy.app.handlers.persistent
def on_load_post(*_args) -> None:
    view_maps.forget_verified()
    upgrade.upgrade_file()
    for scene in bpy.data.scenes:
        try:
            unbake_drivers(scene)
        except Exception as exc:
            sys.stderr.write(f"Kasumi could not restore its drivers: {one_line(exc)}\n")
    _schedule([s for s in bpy.data.scenes if compat.SETUP_KEY in s])


@bpy.app.handlers.persistent
def on_frame_change_post(scene, depsgraph=None) -> None:
    if compat.SETUP_KEY not in scene or scene.camera is None:
        return
    cam = scene.camera.evaluated_get(depsgraph) if depsgraph is not None else None
    _update(scene, cam)


_pending: set = set()
"""Scenes waiting for the settle timer (names)."""


def _settled():
    for name in list(_pending):
        _pending.discard(name)
        scene = bpy.data.scenes.get(name)
        if scene is not None and _set_up(scene):
            verdict, line = ensure_current(scene)
            if verdict in ("warning", "refused"):
                scene.kasumi.status = line
    return None


def _schedule(scenes) -> None:
    """Interface only: check the scenes' maps once the edit, load or undo has settled (evaluated camera)."""
    if bpy.app.background or not scenes:
        return  # headless: render_pre checks before every render
    _pending.update(s.name for s in scenes)
    if not bpy.app.timers.is_registered(_settled):
        bpy.app.timers.register(_settled, first_interval=SETTLE_S)


@bpy.app.handlers.persistent
def on_depsgraph_update_post(scene, depsgraph=None) -> None:
    if compat.SETUP_KEY not in scene:
        return
    cam = scene.camera.evaluated_get(depsgraph) if depsgraph is not None and scene.camera is not None else None
    try:
        img = bpy.data.images.get(view_maps.image_names(scene)["View"])
        if img is not None and img.get("kasumi_key") == view_maps.maps_key(scene, cam):
            return
    except Exception:
        return
    if bpy.app.background:
        _update(scene, cam)
        return
    _schedule([scene])


@bpy.app.handlers.persistent
def on_undo_redo_post(*_args) -> None:
    view_maps.forget_verified()
    _schedule([s for s in bpy.data.scenes if compat.SETUP_KEY in s])


HANDLERS = (
    ("load_post", on_load_post),
    ("save_pre", on_save_pre),
    ("save_post", on_save_post),
    ("render_pre", on_render_pre),
    ("render_post", on_render_done),
    ("render_cancel", on_render_done),
    ("frame_change_post", on_frame_change_post),
    ("depsgraph_update_post", on_depsgraph_update_post),
    ("undo_post", on_undo_redo_post),
    ("redo_post", on_undo_redo_post),
)


def register() -> None:
    for name, fn in HANDLERS:
        getattr(bpy.app.handlers, name).append(fn)


def unregister() -> None:
    for name, fn in HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn in lst:
            lst.remove(fn)
    if bpy.app.timers.is_registered(_settled):
        bpy.app.timers.unregister(_settled)
