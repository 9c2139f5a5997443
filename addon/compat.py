"""
Blender version switches and small node helpers (imports nothing of Kasumi)
===========================================================================

The bottom of the add-on's imports: every other module may import this one,
it imports only ``bpy`` (and ``mathutils``). What differs between Blender
4.2/4.5 and 5.x compositors lives here once:

- :data:`IS50`, :func:`math_node`: 5.0 dropped ``CompositorNodeMath`` (4.2
  refuses ``ShaderNodeMath`` in compositor trees).
- :func:`compositor_tree`: ``scene.node_tree`` (4.x) or
  ``scene.compositing_node_group`` (5.x).
- :func:`working_space_matrix`: Rec.709 -> the scene-linear working space.
- :func:`node`, :func:`link`: find-or-create a named node, relink a socket.
- :func:`run_steps`: a stepped job's generator (``addon.sky.jobs.SteppedJob``) run to its end at once.
- Names shared by several modules: :data:`GROUP_NAME`, :data:`NODE_PREFIX`,
  :data:`SETUP_KEY`.
- The scene's files and folders: :func:`abspath`, :func:`cache_paths` (the
  cache folder of the passes, the camera view and the diagnostics),
  :func:`background_photo`, :func:`camera_source`, :func:`preferences`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Generator
from typing import Any

import bpy

__all__ = [
    "ADDON_ID",
    "GROUP_NAME",
    "IS50",
    "NODE_PREFIX",
    "SETUP_KEY",
    "abspath",
    "background_photo",
    "cache_paths",
    "camera_source",
    "compositor_tree",
    "fcurves_of",
    "link",
    "math_node",
    "node",
    "observer_height",
    "preferences",
    "resolution",
    "run_steps",
    "working_space_matrix",
    "working_space_name",
]

ADDON_ID: str = __package__.rpartition(".")[0] or __package__
"""The extension's module name (``bl_ext.<repository>.kasumi``): the AddonPreferences' bl_idname."""

IS50: bool = bpy.app.version >= (5, 0, 0)
"""Blender 5.x compositor API (compositing_node_group, Group Output, ShaderNodeMath)."""

GROUP_NAME: str = "Kasumi Aerial Perspective"
"""Name of the node group (a variant per camera sensitivity and working space gets a suffix)."""

NODE_PREFIX: str = "Kasumi "
"""Every node Kasumi adds to a scene's compositor is named with this prefix."""

SETUP_KEY: str = "kasumi_setup"
"""Scene ID property holding what Set Up changed (JSON), so Remove can restore it."""


def math_node() -> str:
    """The Math node type a compositor tree accepts on this Blender."""
    return "ShaderNodeMath" if IS50 else "CompositorNodeMath"


def compositor_tree(scene, create: bool = True):
    """The scene's compositor node tree (created when ``create``), or None."""
    if IS50:
        if scene.compositing_node_group is None and create:
            scene.compositing_node_group = bpy.data.node_groups.new(f"{scene.name} Compositing", "CompositorNodeTree")
        return scene.compositing_node_group
    if create and not scene.use_nodes:
        scene.use_nodes = True
    return scene.node_tree


def working_space_name(scene=None) -> str:
    """The scene-linear working space's name ("Linear Rec.709" before 5.x's choice)."""
    settings = getattr(bpy.data, "colorspace", None)
    name = getattr(settings, "working_space", None) if settings is not None else None
    return str(name) if name else "Linear Rec.709"


def working_space_matrix():
    """3x3 (rows) from linear Rec.709 to the scene-linear working space, as Blender converts colours.

    Rec.709 itself comes back from Blender's OCIO round trip within ~1e-5 of
    the identity; that is snapped to the exact identity.
    """
    from mathutils import Color

    cols = []
    for unit in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        c = Color(unit)
        conv = getattr(c, "from_rec709_linear_to_scene_linear", None)
        cols.append(tuple(conv()) if conv is not None else unit)
    m = [[cols[j][i] for j in range(3)] for i in range(3)]
    if all(abs(m[i][j] - (i == j)) < 1e-4 for i in range(3) for j in range(3)):
        return [[float(i == j) for j in range(3)] for i in range(3)]
    return m


def node(nt, kind: str, name: str, location=(0.0, 0.0), parent=None):
    """The node ``NODE_PREFIX + name`` of ``kind`` in ``nt``, created if missing (wrong kind: replaced)."""
    full = NODE_PREFIX + name
    n = nt.nodes.get(full)
    if n is not None and n.bl_idname != kind:
        nt.nodes.remove(n)
        n = None
    if n is None:
        n = nt.nodes.new(kind)
        n.name = full
        n.label = full
        n.location = location
    if parent is not None and n.parent is None:
        n.parent = parent
    return n


def link(nt, out_sock, in_sock) -> None:
    """Link ``out_sock`` to ``in_sock``, replacing any other link into it."""
    for lk in list(in_sock.links):
        if lk.from_socket != out_sock:
            nt.links.remove(lk)
    if not in_sock.is_linked:
        nt.links.new(out_sock, in_sock)


def resolution(scene) -> tuple[int, int]:
    """The render's size in pixels (resolution times percentage)."""
    r = scene.render
    return (
        max(1, int(r.resolution_x * r.resolution_percentage / 100)),
        max(1, int(r.resolution_y * r.resolution_percentage / 100)),
    )


def fcurves_of(id_data) -> list:
    """Every keyframe F-curve of an ID (legacy and layered/slotted actions alike)."""
    ad = getattr(id_data, "animation_data", None)
    action = getattr(ad, "action", None) if ad is not None else None
    if action is None:
        return []
    legacy = getattr(action, "fcurves", None)
    if legacy is not None and (not hasattr(action, "layers") or len(legacy)):
        return list(legacy)
    out = []
    slot = getattr(ad, "action_slot", None)
    for layer in getattr(action, "layers", ()):
        for strip in layer.strips:
            bag = strip.channelbag(slot) if slot is not None else None
            if bag is not None:
                out.extend(bag.fcurves)
    return out


def observer_height(scene) -> float:
    """h0 in metres: the scene camera's world height times the unit scale, or the sidebar's value.

    Never clamped: a height outside the core's range (-500 to 9000 m) is
    refused by the core and the batch script with a one-line error.
    """
    st = scene.kasumi
    if st.height_from_camera and scene.camera is not None:
        return float(scene.camera.matrix_world.translation.z) * float(scene.unit_settings.scale_length or 1.0)
    return float(st.height_m)


def preferences():
    """The add-on's preferences (cache folder, default camera), or None when it is not enabled as an add-on."""
    addon = bpy.context.preferences.addons.get(ADDON_ID)
    return getattr(addon, "preferences", None)


def camera_source(settings) -> str:
    """The camera sensitivity: the ``camera_file`` CSV (absolute) when set, else the ``camera`` name.

    A scene whose Camera Sensitivity was never chosen uses the preferences' default camera (when one is set).
    """
    path = (settings.camera_file or "").strip()
    if path:
        return os.path.abspath(bpy.path.abspath(path))
    prefs = preferences()
    default = (getattr(prefs, "default_camera", "") or "").strip()
    if default and "camera" not in settings:  # never chosen in this scene: the stored enum is unset
        return default
    return settings.camera


def background_photo(scene) -> str:
    """Absolute path of the background photo: the sidebar's, else the scene camera's own background image.

    The camera's first shown background image with an image file (Camera properties > Background Images),
    so a plate already lined up in the camera view needs no second choice. "" when there is none.
    """
    path = (scene.kasumi.background_path or "").strip()
    if not path:
        cam = scene.camera
        data = getattr(cam, "data", None)
        for bg in getattr(data, "background_images", ()):
            img = getattr(bg, "image", None)
            if bg.show_background_image and bg.source == "IMAGE" and img is not None and img.filepath:
                path = bpy.path.abspath(img.filepath, library=img.library)
                break
    return os.path.abspath(bpy.path.abspath(path)) if path else ""


def abspath(path: str) -> str:
    """Absolute path of a Blender path (``//`` relative to the .blend)."""
    return os.path.abspath(bpy.path.abspath(path)) if path else ""


def _cache_dir(scene) -> str:
    prefs = preferences()
    d = scene.kasumi.cache_dir or getattr(prefs, "cache_dir", "") or "//kasumi_cache/"
    if d.startswith("//") and not bpy.data.filepath:
        # unsaved file: "//" has no anchor, use a per-session temp folder
        d = os.path.join(tempfile.gettempdir(), f"kasumi_cache_{os.getpid()}", bpy.path.clean_name(scene.name))
    d = abspath(d)
    os.makedirs(d, exist_ok=True)
    return d


def cache_paths(scene) -> dict:
    """Files of the scene's cache: the passes (several T of one frame) and their camera view JSON."""
    d = _cache_dir(scene)
    return {"dir": d, "render": os.path.join(d, "passes.exr"), "view": os.path.join(d, "camera_view.json")}


def run_steps(steps: Generator[tuple[float, str], None, Any], progress: Any = None) -> Any:
    """A :class:`SteppedJob` generator run to its end at once (scripts, background runs); ``progress(fraction,
    message)`` at each step. Returns what the generator returns."""
    while True:
        try:
            fraction, message = next(steps)
        except StopIteration as stop:
            return stop.value
        if progress is not None:
            progress(fraction, message)
