"""
Export farm job...: the open file as an Open Job Description job bundle
======================================================================

:class:`KASUMI_OT_export_farm_job` writes the bundle ``kasumi farm bundle``
writes (:mod:`core.farm`: ``template.yaml``, ``parameter_values.yaml``,
``asset_references.yaml``, ``openjd_params.yaml``; docs/farm.md) for the open
.blend: saved first, always (refused when it was never saved: the farm renders
the file on disk, and ``bpy.data.is_dirty`` misses changes made from Python on
some versions, 5.3's bpy among them), the sky from the sidebar (the sequence when one is set, else the sky
photo), the background photo, the scene's output path and frame range, and
every sidebar option as the command-line option it mirrors, checked by the
same code as the CLI. The workers' Blender is this Blender
(``bpy.app.binary_path``); the extension zip is chosen in the file browser's
side panel. The bundle lists every input in its asset references, so
Deadline Cloud's job attachments carry them.

:func:`bundle_words`: the sidebar as ``kasumi farm bundle`` words (no bpy
types; tested through the operator). :func:`draw`: the button, for the panel.
:data:`CLASSES`: this module's class (registered by :mod:`addon`).
"""

from __future__ import annotations

import os

import bpy
from bpy.props import IntProperty, StringProperty

from .. import compat
from ..sky import sequence
from ..sky.sky_sources import estimate_options_kwargs

__all__ = ["CLASSES", "KASUMI_OT_export_farm_job", "bundle_words", "draw"]

SEQUENCE_PROPS = {"map_by": "sequence_map_by", "start_frame": "sequence_start_frame"}
SEQUENCE_FLOATS = {"smoothing": "sequence_smoothing", "outlier_sigma": "sequence_outlier_sigma"}


def _output(scene) -> str:
    """The scene's output path as a file name with ``#`` and a type the batch writes."""
    path = bpy.path.abspath(scene.render.filepath or "//render/")
    if path.endswith(("/", os.sep)) or not os.path.splitext(path)[1]:
        path = path + ("" if "#" in os.path.basename(path) else "####") + ".png"
    return path


def _sky(st) -> tuple:
    """``(--sky, is_sequence)`` from the sidebar."""
    if (st.sequence_path or "").strip():
        return sequence.sequence_source(st), True
    sky = (st.sky_path or "").strip()
    return (bpy.path.abspath(sky) if sky else None), False


def bundle_words(scene, zip_path: str, chunk: int, sky_chunk: int) -> list:
    """The open file's ``kasumi farm bundle`` words (without OUT_DIR)."""
    from ...core.farm.spec import option_words
    from ...core.options import options_for

    st = scene.kasumi
    sky, is_seq = _sky(st)
    bg = bpy.path.abspath(st.background_path) if (st.background_path or "").strip() else compat.background_photo(scene)
    words = ["--blend", bpy.data.filepath, "--background", bg or "", "--output", _output(scene)]
    words += ["--frames", f"{scene.frame_start}-{scene.frame_end}", "--blender", bpy.app.binary_path or "blender"]
    words += ["--extension-zip", zip_path, "--chunk", str(chunk), "--sky-chunk", str(sky_chunk)]
    words += ["--sky", sky] if sky else []
    kw = estimate_options_kwargs(st, None)
    if is_seq:
        kw.pop("time", None)  # each photo's own time
        kw.update({k: getattr(st, p) for k, p in SEQUENCE_PROPS.items()})
        kw.update({k: float(getattr(st, p)) for k, p in SEQUENCE_FLOATS.items()})
        kw["fps"] = float(scene.render.fps) / float(scene.render.fps_base or 1.0)
        if "latitude" in kw:
            kw["utc_offset_h"] = float(st.utc_offset_h)
    kw["airlight_from"] = st.airlight_from
    if st.airlight_from == "color":
        kw["airlight_color"] = tuple(float(c) for c in st.airlight_color)
    if not st.height_from_camera:
        kw["height_m"] = float(st.height_m)
    if not sky:
        kw["turbidity"] = [float(st.turbidity)]
    keys = {o.key for o in options_for("batch")} | {"fps"}
    return words + option_words(kw, keys)


class KASUMI_OT_export_farm_job(bpy.types.Operator):
    """Write an Open Job Description job bundle (Deadline Cloud, openjd run) that estimates the sky sequence and
    renders this file's frames with Kasumi on a farm (the file is saved first)"""

    bl_idname = "kasumi.export_farm_job"
    bl_label = "Export Farm Job..."
    bl_description = (
        "Write an Open Job Description bundle that estimates the sky and renders this file on a farm"
        " (the file is saved first)"
    )
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Bundle Folder", subtype="DIR_PATH", description="Where the bundle is written")
    extension_zip: StringProperty(
        name="Extension Zip", subtype="FILE_PATH", description="The Kasumi extension zip the workers install"
    )
    chunk: IntProperty(
        name="Frames per Task",
        default=1,
        min=1,
        max=10000,
        description="How many frames one farm task renders, one after another",
    )
    sky_chunk: IntProperty(
        name="Photos per Task",
        default=4,
        min=1,
        max=10000,
        description="How many sky photos one farm task estimates before the curve is smoothed",
    )

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "kasumi")

    def invoke(self, context, event):
        if not bpy.data.filepath:
            self.report({"ERROR"}, "save the .blend first: the farm renders a saved file")
            return {"CANCELLED"}
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ...core.errors import KasumiError, one_line
        from ...core.farm.bundle import write_bundle
        from ...core.farm.spec import make_spec, parse_bundle_words

        if not bpy.data.filepath:
            self.report({"ERROR"}, "save the .blend first: the farm renders a saved file")
            return {"CANCELLED"}
        bpy.ops.wm.save_mainfile()  # what the workers render is what the artist sees
        try:
            words = bundle_words(context.scene, bpy.path.abspath(self.extension_zip), self.chunk, self.sky_chunk)
            spec = make_spec(
                parse_bundle_words(words), kind="blender", extension_zip=words[words.index("--extension-zip") + 1]
            )
            out = bpy.path.abspath(self.directory)
            write_bundle(out, spec)
        except KasumiError as exc:
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"farm job written to {out} (openjd run {os.path.join(out, 'template.yaml')} ...)")
        return {"FINISHED"}


def draw(layout, context) -> None:
    """The button (in the Kasumi panel's compositing section)."""
    layout.operator(KASUMI_OT_export_farm_job.bl_idname, icon="NETWORK_DRIVE")


CLASSES = (KASUMI_OT_export_farm_job,)
