"""
Kasumi operators
================

- :class:`KASUMI_OT_estimate_turbidity`: T from the sky photo. Interactive
  runs estimate in a worker thread (the core is pure numpy and touches no
  Blender data) and show progress in the status bar; background runs (batch,
  tests) estimate synchronously. Failures become an error report and change
  nothing.
- :class:`KASUMI_OT_setup_compositor`: wire the "Kasumi Aerial Perspective"
  group between Render Layers and the output (no render); safe to run again.
- :class:`KASUMI_OT_remove_compositor`: undo Set Up, settings included.
- :class:`KASUMI_OT_use_standard_view`: the explicit choice of the Standard
  view transform (Set Up never changes colour management).
- :class:`KASUMI_OT_show_diagnostics`: the last estimate's diagnostics image
  in an Image Editor.
"""

from __future__ import annotations

import os
import threading

import bpy
from bl_operators.presets import AddPresetBase

__all__ = ["CLASSES", "VISIBILITY_PRESET_DIR"]

VISIBILITY_PRESET_DIR = "kasumi/visibility"
"""Visibility presets saved by the artist, under Blender's user presets folder."""


def _one_line(exc: BaseException) -> str:
    s = str(exc)
    return s.splitlines()[0] if s else type(exc).__name__


def _status(context, text):
    ws = getattr(context, "workspace", None)
    if ws is not None:
        try:
            ws.status_text_set(text)
        except (AttributeError, RuntimeError, TypeError):
            pass


class KASUMI_OT_estimate_turbidity(bpy.types.Operator):
    """Estimate the atmospheric turbidity from the fisheye sky photo"""

    bl_idname = "kasumi.estimate_turbidity"
    bl_label = "Estimate Turbidity"
    bl_options = {"REGISTER", "UNDO"}

    _timer = None
    _thread = None
    _state = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        from ..core.errors import KasumiError  # noqa: PLC0415
        from . import pipeline  # noqa: PLC0415

        wm = context.window_manager
        wm.progress_begin(0, 100)

        def progress(fraction, message=""):
            wm.progress_update(int(100 * min(max(float(fraction), 0.0), 1.0)))

        try:
            result = pipeline.estimate(context.scene, progress=progress)
        except KasumiError as exc:
            self.report({"ERROR"}, _one_line(exc))
            return {"CANCELLED"}
        except Exception as exc:  # noqa: BLE001  (a report, never a traceback)
            self.report({"ERROR"}, f"estimation failed: {_one_line(exc)}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        self.report({"INFO"}, context.scene.kasumi.status or f"T = {result['turbidity']:.3f}")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        from ..core.errors import KasumiError, KasumiInputError  # noqa: PLC0415
        from . import pipeline  # noqa: PLC0415
        from .properties import estimate_options_kwargs  # noqa: PLC0415

        scene = context.scene
        st = scene.kasumi
        sky = pipeline.abspath(st.sky_path)
        if not sky or not os.path.isfile(sky):
            self.report({"ERROR"}, f"{sky or 'no sky photo'}: choose an existing sky photo in the Kasumi panel")
            return {"CANCELLED"}
        diag = os.path.join(pipeline.cache_paths(scene)["dir"], "diagnostics.png") if st.write_diagnostics else None
        try:
            kwargs = estimate_options_kwargs(st, diag)
        except KasumiError as exc:  # e.g. a malformed date or time in the panel
            self.report({"ERROR"}, _one_line(exc))
            return {"CANCELLED"}
        state = {"fraction": 0.0, "message": "starting", "result": None, "error": None}

        def work():
            try:
                from ..core.estimation import EstimateOptions, estimate_turbidity  # noqa: PLC0415

                def progress(fraction, message=""):
                    state["fraction"], state["message"] = float(fraction), str(message)

                state["result"] = estimate_turbidity(sky, EstimateOptions(**kwargs), progress=progress)
            except KasumiError as exc:
                state["error"] = exc
            except Exception as exc:  # noqa: BLE001  (report, never a traceback)
                state["error"] = KasumiInputError(f"estimation failed: {_one_line(exc)}")

        self._state = state
        self._diag = diag
        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        _status(context, "Kasumi: estimating turbidity…")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        st = self._state
        wm = context.window_manager
        wm.progress_update(int(100 * min(max(st["fraction"], 0.0), 1.0)))
        _status(context, f"Kasumi: {st['message']} ({100 * st['fraction']:.0f}%)")
        if self._thread.is_alive():
            return {"RUNNING_MODAL"}
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        _status(context, None)
        if st["error"] is not None:
            self.report({"ERROR"}, _one_line(st["error"]))
            return {"CANCELLED"}
        T = (st["result"] or {}).get("turbidity")
        if T is None or not (1.0 <= float(T) <= 20.0):  # as pipeline.estimate: store nothing unusable
            self.report({"ERROR"}, f"the estimator returned no usable turbidity ({T!r})")
            return {"CANCELLED"}
        self._store(context.scene, st["result"])
        self.report({"INFO"}, context.scene.kasumi.status)
        return {"FINISHED"}

    def _store(self, scene, result):
        s = scene.kasumi
        s.turbidity_sigma = float(result.get("turbidity_sigma") or 0.0)
        s.inlier_fraction = min(max(float(result.get("inlier_fraction") or 0.0), 0.0), 1.0)
        s.sun_source = str(result.get("sun_source") or "")
        s.diagnostics_path = self._diag if self._diag and os.path.isfile(self._diag) else ""
        s.estimated = True
        s.status = (f"T = {float(result['turbidity']):.3f} ± {s.turbidity_sigma:.3f}, "
                    f"{100 * s.inlier_fraction:.0f}% inliers, sun from {s.sun_source}")
        from .pipeline import store_turbidity  # noqa: PLC0415

        store_turbidity(scene, float(result["turbidity"]))


class KASUMI_OT_setup_compositor(bpy.types.Operator):
    """Wire the Kasumi Aerial Perspective group between Render Layers and the output (no render): F12 and
    animation renders then composite the haze, driven by T"""

    bl_idname = "kasumi.setup_compositor"
    bl_label = "Set Up Aerial Perspective"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        from ..core.errors import KasumiError  # noqa: PLC0415
        from . import wiring  # noqa: PLC0415

        try:
            res = wiring.setup(context.scene)
        except KasumiError as exc:
            self.report({"ERROR"}, _one_line(exc))
            return {"CANCELLED"}
        except (RuntimeError, OSError) as exc:
            self.report({"ERROR"}, f"set-up failed: {_one_line(exc)}")
            return {"CANCELLED"}
        st = context.scene.kasumi
        changed = "; ".join(res["changes"]) or "no settings changed"
        st.status = f"Set up. Changed: {changed}"
        self.report({"INFO"}, f"Kasumi aerial perspective is set up; changed: {changed}")
        for line in res["warnings"]:
            self.report({"WARNING"}, line)
        if res["left"]:
            self.report({"INFO"}, f"left to your animation: {', '.join(res['left'])}")
        return {"FINISHED"}


class KASUMI_OT_remove_compositor(bpy.types.Operator):
    """Remove Kasumi's nodes, drivers and maps and restore every setting Set Up changed"""

    bl_idname = "kasumi.remove_compositor"
    bl_label = "Remove Aerial Perspective"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and "kasumi_setup" in context.scene

    def execute(self, context):
        from . import wiring  # noqa: PLC0415

        restored = wiring.remove(context.scene)
        context.scene.kasumi.status = f"Removed; restored {len(restored)} setting(s)"
        self.report({"INFO"}, context.scene.kasumi.status)
        return {"FINISHED"}


class KASUMI_OT_use_standard_view(bpy.types.Operator):
    """Set the view transform to Standard (look None), so PNG/JPEG output shows the background photo as shot"""

    bl_idname = "kasumi.use_standard_view"
    bl_label = "Use Standard View"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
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
        self.report({"INFO"}, f"diagnostics: {path}")
        return {"FINISHED"}


class KASUMI_OT_visibility_class(bpy.types.Operator):
    """Set T to one of McCartney's visibility classes at the observer height h0"""

    bl_idname = "kasumi.visibility_class"
    bl_label = "Visibility Class"
    bl_options = {"REGISTER", "UNDO"}

    name: bpy.props.StringProperty(name="Class", description="McCartney's visibility class, e.g. Light Haze")

    def execute(self, context):
        from ..core.scattering.constants import VISIBILITY_CLASSES  # noqa: PLC0415

        cls = next((c for c in VISIBILITY_CLASSES if c[0] == self.name), None)
        if cls is None:
            self.report({"ERROR"}, f"no visibility class {self.name!r}")
            return {"CANCELLED"}
        from ..core.errors import KasumiError  # noqa: PLC0415
        from ..core.scattering.coefficients import turbidity_for_visibility  # noqa: PLC0415
        from .compat import observer_height  # noqa: PLC0415

        try:  # out of reach at this h0: say why and leave T alone
            turbidity_for_visibility(cls[3], observer_height(context.scene))
        except KasumiError as exc:
            self.report({"ERROR"}, _one_line(exc))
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
