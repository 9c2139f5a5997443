"""
The batch's render steps in Blender: frames through the Kasumi group, written checked
=====================================================================================

What ``addon/batch.py`` (:mod:`.run`) does with a set-up scene, and what the
tests and the re-composite benchmark call directly. Each step raises
:class:`core.errors.KasumiError` subclasses with a one-line message.

- :func:`setup`: Set Up (wires the group, never renders).
- :func:`render_frame`: render the current frame through the compositor (the
  Kasumi group in the loop) and write it atomically.
- :func:`render_passes`, :func:`cached_passes`, :func:`recomposite`: render
  the passes once and re-run only the compositor on them (several T values of
  one frame, the benchmark).
- :func:`override_turbidity`: a T given on the command line wins over keys.
- :func:`configure_output`: the render's output settings for a file type.

Every file is written under a temporary name
(:func:`core.io.verify.partial_path`), checked
(:func:`core.io.verify.verify_image_file`: Blender's own writes fail silently
on a full disk) and renamed once complete, so no half-written file ever
carries a final name.

Public: the functions above.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import time
from typing import Any

import bpy

from ...core.errors import KasumiInputError, one_line
from ...core.io.verify import partial_path, remove_file, verify_image_file
from .. import compat
from ..compositor import handlers, wiring
from ..compositor.view_maps import camera_view

__all__ = [
    "cached_passes",
    "configure_output",
    "override_turbidity",
    "recomposite",
    "render_frame",
    "render_passes",
    "setup",
]


def _set_attr(obj, name, value, saved):
    saved.append((obj, name, getattr(obj, name)))
    setattr(obj, name, value)


def render_passes(scene) -> str:
    """Render the hazed view layer's passes (Combined, Depth) once into the cache; returns the EXR path.

    For re-compositing one frame at several T (:func:`cached_passes`); the
    artist's settings are restored afterwards.
    """
    path = compat.cache_paths(scene)["render"]
    tmp = partial_path(path)
    remove_file(tmp)
    saved: list = []
    r = scene.render
    try:
        layer = wiring.render_layer(scene)
        for vl in scene.view_layers:  # one layer in the file: the compositor's Image node reads one
            if vl.use and vl != layer:
                _set_attr(vl, "use", False, saved)
        _set_attr(r, "use_compositing", False, saved)
        _set_attr(r, "use_sequencer", False, saved)
        _set_attr(r, "filepath", tmp, saved)
        _set_attr(r, "use_file_extension", False, saved)
        if hasattr(r.image_settings, "media_type"):  # 5.x: multilayer is a media type
            _set_attr(r.image_settings, "media_type", "MULTI_LAYER_IMAGE", saved)
        _set_attr(r.image_settings, "file_format", "OPEN_EXR_MULTILAYER", saved)
        _set_attr(r.image_settings, "color_depth", "32", saved)
        _set_attr(r.image_settings, "exr_codec", "ZIP", saved)
        _render_write(scene, tmp, path)
        os.replace(tmp, path)
    finally:
        _restore(saved)
        remove_file(tmp)
    from ...core.io.outputs import write_bytes_atomic

    # the camera beside its passes: `kasumi composite --render passes.exr --view camera_view.json` matches
    write_bytes_atomic(compat.cache_paths(scene)["view"], (camera_view(scene).to_json() + "\n").encode("utf-8"))
    return path


class cached_passes:
    """Context: the compositor reads ``path`` (cached passes) instead of rendering.

    Every link from the hazed layer's Render Layers node is moved to an Image
    node of the cached EXR (same outputs: Image/Combined, Alpha, Depth) and
    the Render Layers nodes are muted, so ``render.render`` only composites;
    the artist's nodes between Render Layers and the group stay in the chain.
    """

    def __init__(self, scene, path: str):
        self.scene, self.path = scene, path
        self.node: Any = None
        self.moved: list = []
        self.muted: list = []

    def __enter__(self):
        nt = compat.compositor_tree(self.scene)
        img = bpy.data.images.load(self.path, check_existing=False)
        self.node = n = compat.node(nt, "CompositorNodeImage", "Cached Passes", (-900.0, 300.0))
        n.image = img
        for rl in [x for x in nt.nodes if x.bl_idname == "CompositorNodeRLayers"]:
            for lk in list(nt.links):
                if lk.from_node == rl:
                    name = {"Image": "Combined"}.get(lk.from_socket.name, lk.from_socket.name)
                    src = n.outputs.get(name) or n.outputs.get(lk.from_socket.name)
                    if src is not None:
                        self.moved.append((lk.from_socket, lk.to_socket))
                        nt.links.new(src, lk.to_socket)
            if not rl.mute:
                rl.mute = True
                self.muted.append(rl)
        return self

    def __exit__(self, *exc):
        nt = compat.compositor_tree(self.scene)
        for src, dst in self.moved:
            nt.links.new(src, dst)
        for rl in self.muted:
            rl.mute = False
        img = self.node.image
        nt.nodes.remove(self.node)
        if img is not None and img.users == 0:
            bpy.data.images.remove(img)
        return False


def override_turbidity(scene, T: float) -> None:
    """Make T the value every render uses, whatever the file's keys say (batch ``--turbidity``)."""
    owner, prop = wiring.turbidity_owner(scene)
    tree = owner.id_data
    path = owner.path_from_id(prop)
    ad = tree.animation_data
    for fc in compat.fcurves_of(tree) + (list(ad.drivers) if ad is not None else []):
        if fc.data_path == path:
            fc.mute = True
    setattr(owner, prop, float(T))


def _restore(saved) -> None:
    """Put back the settings ``_set_attr`` changed (the media type first: on 5.0 it decides the valid formats)."""
    saved = sorted(saved, key=lambda item: item[1] != "media_type")
    for obj, name, value in saved[:1] + list(reversed(saved[1:])):
        with contextlib.suppress(TypeError, AttributeError):
            setattr(obj, name, value)


def _render_write(scene, path: str, final: str) -> None:
    """``render.render(write_still=True)`` into ``path``, then :func:`verify_image_file`.

    A write Blender does notice (e.g. the JPEG writer) raises RuntimeError
    "Render error (No space left on device) cannot save: ..."; it becomes the
    same one-line "cannot write" input error as a write it does not notice.
    """
    try:
        bpy.ops.render.render(write_still=True, scene=scene.name)
    except RuntimeError as exc:
        msg = one_line(exc, "")
        if not re.search(r"cannot save|cannot write|no space|write error", msg, re.I):
            raise
        why = re.search(r"\(([^)]+)\)", msg)
        remove_file(path)
        raise KasumiInputError(
            f"cannot write {final}: {why.group(1) if why else msg.removeprefix('Error: ')} (disk full?)"
        ) from None
    verify_image_file(path, final, compat.resolution(scene))


def configure_output(scene, out_path: str) -> None:
    """Render output settings for ``out_path`` (.exr: 32-bit RGBA float, .png: 8-bit RGBA)."""
    ext = os.path.splitext(out_path)[1].lower()
    s = scene.render.image_settings
    if ext in (".exr", ".png", ".jpg", ".jpeg") and hasattr(s, "media_type"):
        # 5.0: a scene set to multilayer EXR only accepts OPEN_EXR_MULTILAYER until this is IMAGE
        s.media_type = "IMAGE"
    if ext == ".exr":
        s.file_format = "OPEN_EXR"
        s.color_depth = "32"
        s.color_mode = "RGBA"
    elif ext == ".png":
        s.file_format = "PNG"
        s.color_depth = "8"
        s.color_mode = "RGBA"
    elif ext in (".jpg", ".jpeg"):
        s.file_format = "JPEG"
        s.color_mode = "RGB"
    else:
        raise KasumiInputError(f"{out_path}: unsupported output type {ext!r}; use .exr, .png or .jpg")


def _frame_path(scene, out_path: str) -> str:
    out = compat.abspath(out_path)
    if "#" in os.path.basename(out):  # Blender's frame-number placeholder, filled in here as Blender would
        head, tail = os.path.split(out)
        out = os.path.join(head, re.sub(r"#+", lambda m: f"{scene.frame_current:0{len(m.group(0))}d}", tail))
    return out


def render_frame(scene, out_path: str, before_publish=None) -> dict:
    """Render the current frame through the compositor into ``out_path``; returns the batch JSON fields.

    The Kasumi group is in the loop (Render Layers -> group -> output). The
    result is written under a temporary name next to ``out_path`` and renamed
    once complete and checked (:func:`verify_image_file`); the scene's own
    output settings are restored afterwards. ``before_publish()`` runs just
    before the rename and may raise (the batch script's Ctrl-C check): then
    no output appears.
    """
    if wiring.group_node(scene) is None:
        raise KasumiInputError("the compositor is not set up; run Set Up Aerial Perspective first")
    verdict, line = handlers.ensure_current(scene)  # render_pre checks again; here a refusal is one error
    if verdict == "refused":
        raise KasumiInputError(line)
    if verdict == "warning":
        sys.stderr.write(line + "\n")
    out = _frame_path(scene, out_path)
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    tmp = partial_path(out)
    t0 = time.perf_counter()
    r = scene.render
    s = r.image_settings
    saved = [
        (s, name, getattr(s, name))
        for name in ("media_type", "file_format", "color_mode", "color_depth")
        if hasattr(s, name)
    ] + [(r, "filepath", r.filepath), (r, "use_file_extension", r.use_file_extension)]
    configure_output(scene, out)
    r.filepath = tmp
    r.use_file_extension = False
    try:
        remove_file(tmp)
        _render_write(scene, tmp, out)
        if before_publish is not None:
            before_publish()
        os.replace(tmp, out)
    finally:
        for obj, name, value in saved:  # in order: the media type decides the valid formats (5.0)
            with contextlib.suppress(TypeError, AttributeError):
                setattr(obj, name, value)
        remove_file(tmp)
    return {"turbidity": float(scene.kasumi.turbidity), "output": out, "seconds": time.perf_counter() - t0}


def recomposite(scene, passes: str, out_path: str, before_publish=None) -> dict:
    """Re-run only the compositor on cached ``passes`` (:func:`render_passes`) into ``out_path``."""
    with cached_passes(scene, passes):
        return render_frame(scene, out_path, before_publish)


def setup(scene) -> dict:
    """Set Up (:func:`addon.compositor.wiring.setup`): wires the group; never renders."""
    return wiring.setup(scene)
