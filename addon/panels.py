"""
Kasumi sidebar panels
=====================

The same three panels in the 3D Viewport sidebar (N panel, tab "Kasumi") and
in the Compositor's sidebar: Sky Photo (photo, fisheye geometry, sun),
Atmosphere (turbidity, estimate, observer, camera sensitivity) and Compositing
(background photo, airlight, set-up). The draw code lives in plain functions
shared by both spaces.
"""

from __future__ import annotations

import bpy

from .operators import VISIBILITY_PRESET_DIR

__all__ = ["CLASSES", "draw_sky", "draw_atmosphere", "draw_compositing"]


def draw_sky(layout, context) -> None:
    st = context.scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(st, "sky_path")
    col = layout.column(align=True)
    col.prop(st, "projection")
    col.prop(st, "fov_deg")
    col.prop(st, "decode")
    if st.decode == "GAMMA":
        col.prop(st, "gamma")
    col = layout.column(heading="Image Circle")
    col.prop(st, "auto_circle", text="Detect")
    if not st.auto_circle:
        sub = col.column(align=True)
        sub.prop(st, "center")
        sub.prop(st, "radius")
    col = layout.column(align=True)
    col.prop(st, "north_offset_deg")
    col.prop(st, "mirror")
    layout.prop(st, "sun_mode")
    col = layout.column(align=True)
    if st.sun_mode == "MANUAL":
        col.prop(st, "sun_zenith_deg")
        col.prop(st, "sun_azimuth_deg")
    elif st.sun_mode == "PIXEL":
        col.prop(st, "sun_pixel")
    elif st.sun_mode == "GEO":
        col.prop(st, "latitude")
        col.prop(st, "longitude")
        col.prop(st, "site_elevation_m")
        col.prop(st, "date")
        col.prop(st, "time")
        col.prop(st, "utc_offset_h")


def draw_atmosphere(layout, context) -> None:
    scene = context.scene
    st = scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    from . import wiring  # noqa: PLC0415

    owner, prop = wiring.turbidity_owner(scene)
    layout.prop(owner, prop, text="Turbidity")
    if owner is not st:
        layout.label(text="T is animated on the node's Turbidity socket", icon="DECORATE_KEYFRAME")
    row = layout.row(align=True)
    row.prop(st, "visibility_km")
    row.menu("KASUMI_MT_visibility_presets", text="", icon="PRESET")
    row.operator("kasumi.visibility_preset_add", text="", icon="ADD")
    from .compat import observer_height  # noqa: PLC0415

    layout.label(text=f"Visibility at h0 = {observer_height(scene):.0f} m (550 nm)")
    row = layout.row(align=True)
    row.operator("kasumi.estimate_turbidity", icon="WORLD")
    row.operator("kasumi.show_diagnostics", text="", icon="IMAGE_DATA")
    if st.estimated:
        box = layout.box()
        col = box.column(align=True)
        col.label(text=f"T = {st.turbidity:.3f} ± {st.turbidity_sigma:.3f}")
        col.label(text=f"Inliers: {100.0 * st.inlier_fraction:.0f}%   Sun: {st.sun_source or '?'}")
    col = layout.column(align=True)
    col.prop(st, "samples")
    col.prop(st, "seed")
    col.prop(st, "write_diagnostics")
    col = layout.column(align=True)
    col.prop(st, "height_from_camera")
    sub = col.column(align=True)
    sub.enabled = not st.height_from_camera
    sub.prop(st, "height_m")
    if st.height_from_camera:
        from .compat import observer_height  # noqa: PLC0415

        col.label(text=f"h0 = {observer_height(scene):.1f} m (camera)")
    layout.prop(st, "camera")
    layout.prop(st, "camera_file")
    if st.status:
        layout.label(text=st.status, icon="INFO")


def draw_compositing(layout, context) -> None:
    from . import wiring  # noqa: PLC0415

    scene = context.scene
    st = scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(st, "background_path")
    layout.prop(st, "airlight_from")
    if st.airlight_from == "color":
        layout.prop(st, "airlight_color")
    layout.prop(st, "cache_dir")
    col = layout.column(align=True)
    set_up = wiring.is_set_up(scene)
    col.operator("kasumi.setup_compositor", icon="NODETREE",
                 text="Update Aerial Perspective" if set_up else "Set Up Aerial Perspective")
    if "kasumi_setup" in scene:
        col.operator("kasumi.remove_compositor", icon="X")
    warning = wiring.colour_warning(scene)
    if warning:
        box = layout.box()
        box.label(text=f"View transform {scene.view_settings.view_transform}: the plate is tone-mapped again",
                  icon="ERROR")
        box.operator("kasumi.use_standard_view", icon="COLOR")
    if set_up:
        layout.label(text="F12 / Ctrl+F12 render the haze; T and h0 animate", icon="CHECKMARK")


class KASUMI_MT_visibility_presets(bpy.types.Menu):
    """McCartney's visibility classes, then the presets you saved"""

    bl_label = "Visibility Presets"
    bl_idname = "KASUMI_MT_visibility_presets"
    preset_subdir = VISIBILITY_PRESET_DIR
    preset_operator = "script.execute_preset"

    def draw(self, context):
        from ..core.scattering.constants import VISIBILITY_CLASSES  # noqa: PLC0415

        layout = self.layout
        for name, lo, hi, km in VISIBILITY_CLASSES:
            span = f"> {lo:g} km" if hi is None else f"{lo:g}-{hi:g} km"
            op = layout.operator("kasumi.visibility_class", text=f"{name} ({span})")
            op.name = name
        layout.separator()
        bpy.types.Menu.draw_preset(self, context)


class _Base:
    bl_region_type = "UI"
    bl_category = "Kasumi"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "kasumi")


class _View3D(_Base):
    bl_space_type = "VIEW_3D"


class _Compositor(_Base):
    bl_space_type = "NODE_EDITOR"

    @classmethod
    def poll(cls, context):
        space = getattr(context, "space_data", None)
        return super().poll(context) and getattr(space, "tree_type", "") == "CompositorNodeTree"


def _panels(base, suffix, label_prefix=""):
    class Sky(base, bpy.types.Panel):
        bl_label = "Sky Photo"
        bl_idname = f"KASUMI_PT_sky_{suffix}"

        def draw(self, context):
            draw_sky(self.layout, context)

    class Atmosphere(base, bpy.types.Panel):
        bl_label = "Atmosphere"
        bl_idname = f"KASUMI_PT_atmosphere_{suffix}"

        def draw(self, context):
            draw_atmosphere(self.layout, context)

    class Compositing(base, bpy.types.Panel):
        bl_label = "Aerial Perspective"
        bl_idname = f"KASUMI_PT_compositing_{suffix}"

        def draw(self, context):
            draw_compositing(self.layout, context)

    for cls in (Sky, Atmosphere, Compositing):
        cls.__name__ = cls.bl_idname
        cls.__qualname__ = cls.bl_idname
    return (Sky, Atmosphere, Compositing)


CLASSES = (KASUMI_MT_visibility_presets,) + _panels(_View3D, "view3d") + _panels(_Compositor, "compositor")
