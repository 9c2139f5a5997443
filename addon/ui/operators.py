"""
Kasumi operators
================

- :class:`KASUMI_OT_estimate_turbidity`: T from the sky source. Interactive
  runs estimate in a worker thread (:func:`estimate_job`) and show progress in
  the status bar (:mod:`addon.sky.jobs`); Esc cancels between the estimator's
  stages and changes nothing; background runs (batch, tests) estimate synchronously. Failures
  become an error report and change nothing.
- :class:`KASUMI_OT_setup_compositor`: wire the "Kasumi Aerial Perspective"
  group between Render Layers and the artist's plate comp or the output (no
  render); safe to run again; an ERROR report (a RuntimeError for scripts)
  names the node when it cannot tell where the group goes. Interactive runs
  step through :func:`setup_job` with the progress bar (Esc cancels before
  anything changes).
- :class:`KASUMI_OT_remove_compositor`: undo Set Up, settings included; the
  artist's nodes stay; on a scene Kasumi did not change it succeeds doing nothing.
- :class:`KASUMI_OT_use_standard_view`: the explicit choice of the Standard
  view transform (Set Up never changes colour management).
- :class:`KASUMI_OT_show_diagnostics`: the last estimate's diagnostics image
  in an Image Editor.

Every operator that changes the scene refuses one linked from a library
(:func:`refused_linked`: one line that says to make it local), before
anything changes, and none leaves orphan data; reports are in the sidebar's
words (:func:`addon.sky.jobs.report_line`).
"""

from __future__ import annotations

import os

import bpy
from bl_operators.presets import AddPresetBase

from ..sky.jobs import Job, ModalJobOperator, SteppedJob, SteppedJobOperator, report_line, run_in_foreground

__all__ = ["CLASSES", "VISIBILITY_PRESET_DIR", "estimate_job", "refused_linked", "setup_job"]

VISIBILITY_PRESET_DIR = "kasumi/visibility"
"""Visibility presets saved by the artist, under Blender's user presets folder."""


def refused_linked(op, scene, what: str) -> bool:
    """True (after an ERROR report) when ``scene`` is linked from a library: its changes would be lost."""
    from ...core.errors import KasumiError
    from ..sky.jobs import refuse_linked

    try:
        refuse_linked(scene, what)
    except KasumiError as exc:
        op.report({"ERROR"}, report_line(exc))
        return True
    return False


class KASUMI_OT_estimate_turbidity(ModalJobOperator, bpy.types.Operator):
    """Estimate the atmospheric turbidity from the sky (Sky From: the sky photo, the world's HDRI or the
    background photo); Esc cancels and changes nothing"""

    bl_idname = "kasumi.estimate_turbidity"
    bl_label = "Estimate Turbidity"
    bl_description = (
        "Estimate the atmospheric turbidity T from the sky chosen in Sky From (Esc cancels and changes nothing)"
    )
    bl_options = {"REGISTER", "UNDO"}

    job_title = "estimating turbidity"
    cancelled_report = "estimate cancelled; nothing changed"
    _diag = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        from ..sky import estimate

        ok, result = run_in_foreground(
            self, context, lambda progress: estimate.estimate(context.scene, progress), "estimation failed"
        )
        if not ok:
            return result
        self.report({"INFO"}, context.scene.kasumi.status or f"T = {result['turbidity']:.3f}")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        from ...core.errors import KasumiError
        from ..sky import estimate

        try:  # every input problem (a linked scene, no photo, a bad option, no camera) is reported before starting
            self._diag = estimate.diagnostics_path(context.scene)
            sky, kwargs = estimate.checked_inputs(context.scene, self._diag)
        except KasumiError as exc:
            self.report({"ERROR"}, report_line(exc))
            return {"CANCELLED"}
        return self.start_job(context, estimate_job(sky, kwargs))

    def job_finished(self, context, result):
        from ...core.errors import KasumiError
        from ..sky.estimate import store_result

        try:
            store_result(context.scene, result or {}, self._diag)
        except KasumiError as exc:
            self.report({"ERROR"}, report_line(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, context.scene.kasumi.status)
        return {"FINISHED"}


def estimate_job(sky: str, kwargs: dict) -> Job:
    """The core's estimate of ``sky`` with ``EstimateOptions(**kwargs)`` as a :class:`addon.sky.jobs.Job`
    (a packed image's temporary copy is removed when the work ends, however it ends)."""

    def work(progress, cancelled):
        from ...core.estimation import EstimateOptions, estimate_turbidity
        from ..sky.sky_sources import discard

        try:
            return estimate_turbidity(sky, EstimateOptions(**kwargs), progress=progress)
        finally:
            discard(sky)

    return Job(work)


class KASUMI_OT_setup_compositor(SteppedJobOperator, bpy.types.Operator):
    """Wire the Kasumi Aerial Perspective group between Render Layers and the output (no render): F12 and
    animation renders then composite the haze, driven by T; Esc cancels and changes nothing"""

    bl_idname = "kasumi.setup_compositor"
    bl_label = "Set Up Aerial Perspective"
    bl_description = (
        "Insert the Kasumi Aerial Perspective group between Render Layers and your compositing, so"
        " every render hazes the CG by T (Esc cancels while the maps are made)"
    )
    bl_options = {"REGISTER", "UNDO"}

    job_title = "setting up the aerial perspective"
    job_failure = "set-up failed"
    cancelled_report = "set-up cancelled; nothing changed"

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    @staticmethod
    def job_steps(scene):
        from ..compositor import wiring

        return wiring.setup_steps(scene)

    def job_finished(self, context, result):
        st = context.scene.kasumi
        changed = "; ".join(result["changes"]) or "no settings changed"
        st.status = f"Set up. Changed: {changed}"
        where = {"layer": "before your Alpha Over (its Layer output)", "keep": "where it was"}.get(result["mode"], "")
        self.report({"INFO"}, f"Kasumi aerial perspective is set up{' ' + where if where else ''}; changed: {changed}")
        for line in result["warnings"]:
            self.report({"WARNING"}, line)
        if result["left"]:
            self.report({"INFO"}, f"left to your animation: {', '.join(result['left'])}")
        return {"FINISHED"}


def setup_job(scene) -> SteppedJob:
    """Set Up of ``scene`` as a :class:`addon.sky.jobs.SteppedJob` (the operator's modal run; a cancel before
    its last step changes nothing)."""
    return KASUMI_OT_setup_compositor.stepped_job(scene)


class KASUMI_OT_remove_compositor(bpy.types.Operator):
    """Remove Kasumi's nodes, drivers and maps, restore every setting Set Up changed and keep your own nodes"""

    bl_idname = "kasumi.remove_compositor"
    bl_label = "Remove Aerial Perspective"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        from ...core.errors import KasumiError
        from ..compositor import wiring

        if refused_linked(self, context.scene, "the removal"):
            return {"CANCELLED"}
        if not wiring.touched(context.scene):
            self.report({"INFO"}, "Kasumi has not changed this scene's compositor; nothing to remove")
            return {"FINISHED"}
        try:
            restored = wiring.remove(context.scene)
        except KasumiError as exc:
            self.report({"ERROR"}, report_line(exc))
            return {"CANCELLED"}
        context.scene.kasumi.status = f"Removed; restored {len(restored)} setting(s)"
        self.report({"INFO"}, context.scene.kasumi.status)
        return {"FINISHED"}


class KASUMI_OT_use_standard_view(bpy.types.Operator):
    """Set the view transform to Standard (look None), so PNG/JPEG output shows the background photo as shot"""

    bl_idname = "kasumi.use_standard_view"
    bl_label = "Use Standard View"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        if refused_linked(self, context.scene, "the view transform"):
            return {"CANCELLED"}
        vs = context.scene.view_settings
        old = vs.view_transform
        vs.view_transform = "Standard"
        vs.look = "None"
        self.report({"INFO"}, f"view transform {old} → Standard (your choice; Remove does not undo it)")
        return {"FINISHED"}


class KASUMI_OT_show_diagnostics(bpy.types.Operator):
    """Show the last estimate's diagnostics image in an Image Editor"""

    bl_idname = "kasumi.show_diagnostics"
    bl_label = "Show Diagnostics"

    @classmethod
    def poll(cls, context):
        s = getattr(context.scene, "kasumi", None)
        return s is not None and bool(s.diagnostics_path)

    def execute(self, context):
        path = bpy.path.abspath(context.scene.kasumi.diagnostics_path)
        if not os.path.isfile(path):
            self.report({"ERROR"}, f"{path}: no diagnostics image; estimate the turbidity first")
            return {"CANCELLED"}
        img = next((im for im in bpy.data.images if bpy.path.abspath(im.filepath) == path), None)
        if img is None:
            img = bpy.data.images.load(path)
            img.name = "Kasumi Diagnostics"
        else:
            img.reload()
        area = None
        screen = getattr(context, "screen", None)
        if screen is not None and not bpy.app.background:
            area = next((a for a in screen.areas if a.type == "IMAGE_EDITOR"), None)
            if area is None and context.window is not None:
                # a new window with an Image Editor, leaving the user's layout alone
                try:
                    bpy.ops.wm.window_new()
                    area = context.window_manager.windows[-1].screen.areas[0]
                    area.type = "IMAGE_EDITOR"
                except (RuntimeError, IndexError, AttributeError):
                    area = None
        if area is not None:
            area.spaces.active.image = img
        elif img.users == 0:  # nowhere to show it (background): held as an Image Editor holds it, no orphan
            img.use_extra_user = True
        self.report({"INFO"}, f"diagnostics: {path}")
        return {"FINISHED"}


class KASUMI_OT_visibility_class(bpy.types.Operator):
    """Set T to one of McCartney's visibility classes at the observer height h0"""

    bl_idname = "kasumi.visibility_class"
    bl_label = "Visibility Class"
    bl_options = {"REGISTER", "UNDO"}

    name: bpy.props.StringProperty(name="Class", description="McCartney's visibility class, e.g. Light Haze")

    def execute(self, context):
        from ...core.scattering.constants import VISIBILITY_CLASSES

        cls = next((c for c in VISIBILITY_CLASSES if c[0] == self.name), None)
        if cls is None:
            self.report({"ERROR"}, f"no visibility class {self.name!r}")
            return {"CANCELLED"}
        if refused_linked(self, context.scene, "the turbidity"):
            return {"CANCELLED"}
        from ...core.errors import KasumiError
        from ...core.scattering.coefficients import turbidity_for_visibility
        from ..compat import observer_height

        try:  # out of reach at this h0: say why and leave T alone
            turbidity_for_visibility(cls[3], observer_height(context.scene))
        except KasumiError as exc:
            self.report({"ERROR"}, report_line(exc))
            return {"CANCELLED"}
        st = context.scene.kasumi
        st.visibility_km = cls[3]
        self.report({"INFO"}, f"{cls[0]}: {cls[3]:g} km, T = {st.turbidity:.3f}")
        return {"FINISHED"}


class KASUMI_OT_visibility_preset_add(AddPresetBase, bpy.types.Operator):
    """Save the current visibility as a preset (or remove the chosen one)"""

    bl_idname = "kasumi.visibility_preset_add"
    bl_label = "Add Visibility Preset"
    preset_menu = "KASUMI_MT_visibility_presets"
    preset_subdir = VISIBILITY_PRESET_DIR
    preset_defines = ["kasumi = bpy.context.scene.kasumi"]
    preset_values = ["kasumi.visibility_km"]


CLASSES = (
    KASUMI_OT_estimate_turbidity,
    KASUMI_OT_visibility_class,
    KASUMI_OT_visibility_preset_add,
    KASUMI_OT_setup_compositor,
    KASUMI_OT_remove_compositor,
    KASUMI_OT_use_standard_view,
    KASUMI_OT_show_diagnostics,
)
