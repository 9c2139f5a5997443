"""
Kasumi sidebar panels
=====================

The same panels in the 3D Viewport sidebar (N panel, tab "Kasumi") and in the
Compositor's sidebar: a main "Kasumi" panel (what happened last) with
sub-panels (``bl_parent_id``) in the order of the work (:data:`SUB_PANELS`):
Sky (where the sky comes from: a photo and its geometry, the world's HDRI or
the background photo), Sun, Atmosphere (T, visibility, estimate, observer,
camera sensitivity; Estimation Settings closed), Aerial
Perspective (background photo, airlight, Set Up / Remove) and Lighting (Match
the Lighting, closed by default). The draw code lives
in plain functions shared by both spaces.
"""

from __future__ import annotations

import bpy

from .. import compat
from ..compositor import wiring
from ..sky import sequence
from . import farm_export
from .operators import VISIBILITY_PRESET_DIR

__all__ = [
    "CLASSES",
    "SUB_PANELS",
    "draw_atmosphere",
    "draw_compositing",
    "draw_estimation",
    "draw_lighting",
    "draw_main",
    "draw_packed",
    "draw_perspective",
    "draw_plate_source",
    "draw_sky",
    "draw_sun",
    "draw_world_source",
]


def draw_sky(layout, context) -> None:
    st = context.scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(st, "sky_source")
    if st.sky_source == "world":
        draw_world_source(layout, context)
        return
    if st.sky_source == "background":
        draw_plate_source(layout, context)
        return
    layout.prop(st, "sky_path")
    draw_packed(layout, st.sky_image)
    col = layout.column(align=True)
    col.prop(st, "projection")
    fisheye = st.projection not in ("perspective", "equirectangular")
    if fisheye:
        col.prop(st, "fov")
    col.prop(st, "decode")
    if st.decode == "GAMMA":
        col.prop(st, "gamma")
    if st.projection == "perspective":
        draw_perspective(layout, context)
    if fisheye:
        col = layout.column(heading="Image Circle")
        col.prop(st, "auto_circle", text="Detect")
        if not st.auto_circle:
            sub = col.column(align=True)
            sub.prop(st, "center")
            sub.prop(st, "radius")
    col = layout.column(align=True)
    if st.projection != "perspective":
        col.prop(st, "north_offset")
    col.prop(st, "mirror")
    sequence.draw(layout, context)  # the sky sequence (time-lapse) of the same camera


def draw_packed(layout, img) -> None:
    """A line saying the photo is read from the .blend (packed), where it is."""
    if img is not None and img.packed_file is not None:
        layout.label(text=f"{img.name}: packed in the .blend", icon="PACKAGE")


def draw_perspective(layout, context) -> None:
    """A perspective photo's lens and pose: the scene camera's (the default) or typed in."""
    st = context.scene.kasumi
    col = layout.column(align=True)
    col.prop(st, "perspective_from_camera")
    if st.perspective_from_camera:
        cam = context.scene.camera
        if cam is None or cam.type != "CAMERA":
            col.label(text="No scene camera", icon="ERROR")
        else:
            col.label(text=f"{cam.name}: {cam.data.lens:.1f} mm, pose from its rotation", icon="CAMERA_DATA")
        return
    for name in ("focal_length_mm", "sensor_width_mm", "tilt", "roll"):
        col.prop(st, name)
    col.prop(st, "north_offset", text="Heading")


def draw_world_source(layout, context) -> None:
    """What Estimate reads from the world: its HDRI and the north offset of its Mapping node."""
    from ...core.errors import KasumiError
    from ..sky import sky_sources

    found = sky_sources.world_environment(context.scene.world)
    box = layout.box()
    if found is None:
        box.label(text="The world has no Environment Texture", icon="ERROR")
        return
    env, mapping = found
    box.label(text=f"HDRI: {env.image.name if env.image else 'no image'}", icon="WORLD")
    draw_packed(box, env.image)
    try:
        north = sky_sources.mapping_north(mapping)  # what Estimate will use
        box.label(text=f"North offset from Mapping: {north:.1f}°")
    except KasumiError as exc:
        box.label(text=str(exc).split(";")[0], icon="ERROR")


def draw_plate_source(layout, context) -> None:
    """The background photo and the lens and pose that Estimate reads it with."""
    from ..sky.sky_sources import background_image

    scene = context.scene
    img = background_image(scene)
    box = layout.box()
    box.label(text=f"Photo: {img.name if img else 'none (Aerial Perspective panel)'}", icon="IMAGE_DATA")
    draw_packed(box, img)
    draw_perspective(layout, context)
    st = scene.kasumi
    col = layout.column(align=True)
    col.prop(st, "decode")
    if st.decode == "GAMMA":
        col.prop(st, "gamma")


def draw_sun(layout, context) -> None:
    st = context.scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(st, "sun_mode")
    col = layout.column(align=True)
    if st.sun_mode == "MANUAL":
        col.prop(st, "sun_zenith")
        col.prop(st, "sun_azimuth")
    elif st.sun_mode == "PIXEL":
        col.prop(st, "sun_pixel")
    elif st.sun_mode == "GEO":
        col.prop(st, "latitude")
        col.prop(st, "longitude")
        col.prop(st, "site_elevation")
        col.prop(st, "date")
        col.prop(st, "time")
        col.prop(st, "utc_offset_h")


def draw_atmosphere(layout, context) -> None:
    scene = context.scene
    st = scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    owner, prop = wiring.turbidity_owner(scene)
    layout.prop(owner, prop, text="Turbidity")
    if owner is not st:
        layout.label(text="T is animated on the node's Turbidity socket", icon="DECORATE_KEYFRAME")
    height_problem = wiring.observer_height_problem(scene)
    if height_problem:  # no visibility to show (never "0.0 km"): say why
        layout.label(text=f"No visibility: {height_problem}", icon="ERROR")
    else:
        row = layout.row(align=True)
        row.prop(st, "visibility_km")
        row.menu("KASUMI_MT_visibility_presets", text="", icon="PRESET")
        row.operator("kasumi.visibility_preset_add", text="", icon="ADD")
        layout.label(text=f"Visibility at h0 = {compat.observer_height(scene):.0f} m (550 nm)")
    g = wiring.gamma_preview(scene, 1000.0)
    if g is not None:  # what T does to an object 1 km away: the share of its light that arrives
        layout.label(text=f"Γ at 1 km: R {g[0]:.3f}  G {g[1]:.3f}  B {g[2]:.3f}")
    row = layout.row(align=True)
    row.operator("kasumi.estimate_turbidity", icon="WORLD")
    row.operator("kasumi.show_diagnostics", text="", icon="IMAGE_DATA")
    if st.estimated:
        box = layout.box()
        col = box.column(align=True)
        col.label(text=f"T = {st.turbidity:.3f} ± {st.turbidity_sigma:.3f}")
        col.label(text=f"Inliers: {100.0 * st.inlier_fraction:.0f}%   Sun: {st.sun_source or '?'}")
    col = layout.column(align=True)
    col.prop(st, "height_from_camera")
    sub = col.column(align=True)
    sub.enabled = not st.height_from_camera
    sub.prop(st, "height")
    if st.height_from_camera:
        col.label(text=f"h0 = {compat.observer_height(scene):.1f} m (camera)")
    layout.prop(st, "camera")
    camera = compat.camera_source(st)
    if not (st.camera_file or "").strip() and camera != st.camera:
        layout.label(text=f"Preferences default: {camera}", icon="PREFERENCES")
    layout.prop(st, "camera_file")


def draw_estimation(layout, context) -> None:
    st = context.scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column(align=True)
    col.prop(st, "samples")
    col.prop(st, "seed")
    col.prop(st, "sky_model")
    if st.sky_model != "preetham":
        col.prop(st, "ground_albedo")
    col.prop(st, "colourspace")
    col.prop(st, "max_pixels")
    col.prop(st, "write_diagnostics")


def draw_main(layout, context) -> None:
    """The parent panel: what Kasumi did last (or the next step)."""
    st = context.scene.kasumi
    if st.status:
        layout.prop(st, "status", text="", icon="INFO", emboss=False)
    else:
        layout.label(text="1 Sky · 2 Sun · 3 Estimate T · 4 Aerial perspective · 5 Lighting")


def draw_compositing(layout, context) -> None:
    scene = context.scene
    st = scene.kasumi
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(st, "background_path")
    draw_packed(layout, st.background_image)
    plate = compat.background_photo(scene)
    if not (st.background_path or "").strip() and plate:
        layout.label(text=f"From the camera: {bpy.path.basename(plate)}", icon="CAMERA_DATA")
    layout.prop(st, "airlight_from")
    if st.airlight_from == "color":
        layout.prop(st, "airlight_color")
    layout.prop(st, "cache_dir")
    col = layout.column(align=True)
    set_up = wiring.is_set_up(scene)
    col.operator(
        "kasumi.setup_compositor",
        icon="NODETREE",
        text="Update Aerial Perspective" if set_up else "Set Up Aerial Perspective",
    )
    if "kasumi_setup" in scene:
        col.operator("kasumi.remove_compositor", icon="X")
    warning = wiring.colour_warning(scene)
    if warning:
        box = layout.box()
        box.label(
            text=f"View transform {scene.view_settings.view_transform}: the plate is tone-mapped again", icon="ERROR"
        )
        box.operator("kasumi.use_standard_view", icon="COLOR")
    if set_up:
        layout.label(text="F12 / Ctrl+F12 render the haze; T and h0 animate", icon="CHECKMARK")
    farm_export.draw(layout, context)  # the farm job bundle (docs/farm.md)


def draw_lighting(layout, context) -> None:
    """Match the Lighting: the button and what it set last."""
    scene = context.scene
    st = scene.kasumi
    layout.operator("kasumi.match_lighting", icon="LIGHT_SUN")
    if st.lighting_status:
        layout.label(text=st.lighting_status, icon="CHECKMARK")
    elif st.estimated or st.sun_mode in ("MANUAL", "GEO"):
        layout.label(text="A Sun lamp and sky at T with the sky model's sun/sky ratio", icon="INFO")
    else:
        layout.label(text="Estimate T first (or set the sun in the Sun panel)", icon="INFO")
    if getattr(scene, "sun_pos_properties", None) is not None:
        layout.label(text="Sun Position add-on: its North Offset turns the scene's north", icon="ORIENTATION_GLOBAL")


class KASUMI_MT_visibility_presets(bpy.types.Menu):
    """McCartney's visibility classes, then the presets you saved"""

    bl_label = "Visibility Presets"
    bl_idname = "KASUMI_MT_visibility_presets"
    preset_subdir = VISIBILITY_PRESET_DIR
    preset_operator = "script.execute_preset"

    def draw(self, context):
        from ...core.scattering.constants import VISIBILITY_CLASSES

        layout = self.layout
        for name, lo, hi, _km in VISIBILITY_CLASSES:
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


SUB_PANELS = (
    # (name, label, draw function, parent (None: the main panel), closed by default), in the order of the work
    ("sky", "Sky", draw_sky, None, False),
    ("sun", "Sun", draw_sun, None, False),
    ("atmosphere", "Atmosphere", draw_atmosphere, None, False),
    ("estimation", "Estimation Settings", draw_estimation, "atmosphere", True),
    ("compositing", "Aerial Perspective", draw_compositing, None, False),
    ("lighting", "Lighting", draw_lighting, None, True),
)
"""The sidebar's sub-panels (``bl_parent_id``) under the main "Kasumi" panel."""


def _panel(base, idname, label, draw_fn, parent, closed):
    cls = type(
        idname,
        (base, bpy.types.Panel),
        {
            "bl_label": label,
            "bl_idname": idname,
            "bl_options": {"DEFAULT_CLOSED"} if closed else set(),
            "draw": lambda self, context: draw_fn(self.layout, context),
            "__doc__": f"Kasumi: {label}",
            **({"bl_parent_id": parent} if parent is not None else {}),
        },
    )
    return cls


def _panels(base, suffix):
    main = _panel(base, f"KASUMI_PT_main_{suffix}", "Kasumi", draw_main, None, False)
    subs = [
        _panel(
            base,
            f"KASUMI_PT_{key}_{suffix}",
            label,
            fn,
            f"KASUMI_PT_{parent}_{suffix}" if parent else main.bl_idname,
            closed,
        )
        for key, label, fn, parent, closed in SUB_PANELS
    ]
    return (main, *subs)  # parents before children


CLASSES = (KASUMI_MT_visibility_presets,) + _panels(_View3D, "view3d") + _panels(_Compositor, "compositor")
