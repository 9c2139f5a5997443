"""
Kasumi scene settings
=====================

:class:`KasumiSceneSettings`, a PropertyGroup stored on every scene as
``scene.kasumi``: the sky photo and its fisheye geometry, the sun, the
observer, the camera sensitivity, the background photo, the turbidity and the
last estimate's quality numbers.

The turbidity, the observer height and the airlight colour reach the
"Kasumi Aerial Perspective" group through single-property drivers (so they
animate, and work with auto-run scripts off); a change of camera sensitivity,
airlight source or height mode re-wires a set-up compositor
(:func:`_on_setup_input_changed`).

The sky and background photos are Blender paths held by Image datablocks
(``sky_image``, ``background_image``; ``sky_path`` and ``background_path``
read and write their path), because Blender's Save As remap, Make Paths
Relative/Absolute, Find Missing Files and packing walk datablocks and leave a
string property alone (measured on 4.5 and 5.3). The other paths (the sky
sequence, the sensitivity CSV, the diagnostics image) are rebased on Save As
by a ``save_pre`` handler (:func:`_rebase_on_save`); a file of an older Kasumi
is converted on load.

Public: :data:`CLASSES`, :data:`IMAGE_PATHS`, :data:`TEXT_PATHS`, :func:`image_for_path`,
:func:`register_properties`, :func:`unregister_properties` (the ``EstimateOptions`` fields of these
settings: :func:`addon.sky.sky_sources.estimate_options_kwargs`).
"""

from __future__ import annotations

import os

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ...core import options as _options  # the option schema: stdlib only
from ...core.errors import one_line

__all__ = [
    "CLASSES",
    "DEFAULT_CAMERA",
    "IMAGE_PATHS",
    "PATH_OPTIONS",
    "SKY_SOURCES",
    "TEXT_PATHS",
    "KasumiSceneSettings",
    "camera_names",
    "clear_camera_items",
    "image_for_path",
    "register_properties",
    "unregister_properties",
]

DEFAULT_CAMERA = _options.option("camera").default
"""The paper's camera (Canon EOS 5D), the schema's default sensitivity curves: the
first item of the dynamic camera menu, so its default."""

_camera_items_cache: list = []
_camera_enum_items: list = []

PATH_OPTIONS: set = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set()
"""Path properties accept "//" (relative to the .blend) without Blender 4.5+'s relative-path warning;
4.2 has no such flag. Strings are never animatable, so no ANIMATABLE either."""


PROJECTION_HELP = {
    "equidistant": ("Equidistant", "r proportional to the zenith angle (most fisheye lenses)"),
    "equisolid": ("Equisolid", "r proportional to sin(theta/2)"),
    "orthographic": ("Orthographic", "r proportional to sin(theta)"),
    "stereographic": ("Stereographic", "r proportional to tan(theta/2)"),
    "equirectangular": ("Equirectangular", "A 2:1 panorama in Blender's Environment Texture layout"),
    "perspective": ("Perspective", "An ordinary photo (focal length and sensor size)"),
}
"""Sidebar labels and tooltips of the schema's --projection words."""

AIRLIGHT_HELP = {
    "background": ("Background", "Clear-sky pixels of the background photo (Eq. 4)"),
    "sky": ("Sky Photo", "The fisheye sky photo at the same azimuth (Eq. 4)"),
    "color": ("Color", "A constant airlight color"),
}
"""Sidebar labels and tooltips of the schema's --airlight-from words."""

SEQUENCE_MAP_HELP = {
    "order": (
        "In Order",
        "One photo per frame from the start frame (a sky_####.jpg pattern keeps its numbers' spacing)",
    ),
    "time": (
        "By Time",
        "Each photo's time (EXIF, else its file name) from the first photo's, at the scene's frame rate",
    ),
}
"""Sidebar labels and tooltips of the schema's --map-by words (Estimate Sky Sequence)."""


SKY_SOURCES = {
    "photo": ("Sky Photo", "The sky photo below: an upward fisheye, a panorama or a perspective photo"),
    "world": (
        "World HDRI",
        "The Environment Texture of the scene's world; north from its Mapping rotation, so "
        "the sun Kasumi reports is the one that world lights the scene from",
    ),
    "background": (
        "Background Photo",
        "The sky in the background photo, seen through the scene camera (its "
        "lens, sensor, tilt, roll and heading); a narrow patch of sky: expect a "
        "larger uncertainty",
    ),
}
"""Sidebar labels and tooltips of the schema's --sky-from words (:mod:`addon.sky.sky_sources` reads each)."""


def _choices(key: str, labels: dict) -> list:
    """Enum items in the schema's order; a word without a label here still appears (title-cased)."""
    opt = _options.option(key)
    return [(w, *labels.get(w, (w.title(), opt.help))) for w in opt.choices]


ANIMATED = frozenset({"turbidity", "height_m", "airlight_color"})
"""The settings that may vary over a shot, so keep Blender's keyframe dot: the ones the group's drivers read.
Every other setting (the photo's geometry, the sun, the estimate's options) describes one photo or one run."""


def _schema(key: str, default: bool = True, unit: str = "") -> dict:
    """Name, tooltip, default and limits of a property from the core's option schema.

    Enum and string options keep their default in the schema: it is passed as
    the property default too. Only :data:`ANIMATED` settings can be keyframed.
    ``unit``: shown after the name ("Latitude (°)") where no unit view shows it.
    :mod:`core.options` imports only the standard library, so register() stays cheap.
    """
    kw = _options.blender_property_kwargs(key)
    opt = _options.option(key)
    if default and opt.kind in ("choice", "str") and opt.default is not None:
        kw["default"] = opt.default
    kw["options"] = {"ANIMATABLE"} if key in ANIMATED else set()
    if unit:
        kw["name"] = f"{kw['name']} ({unit})"
    return kw


def _unit_schema(key: str, name: str | None = None) -> dict:
    """:func:`_schema` (limits, default, the sidebar's tooltip), renamed when ``name`` is given."""
    kw = _schema(key)
    if name:
        kw["name"] = name
    return kw


# ------------------------------------------------------------------ paths held by Image datablocks
IMAGE_PATHS = {"sky_path": "sky_image", "background_path": "background_image"}
"""Path properties held by an Image datablock (string property -> its pointer): Blender's Save As remap,
File > External Data (Make Paths Relative/Absolute, Find Missing Files, Pack) walk datablocks only."""

TEXT_PATHS = ("sequence_path", "camera_file", "diagnostics_path")
"""Path properties that are not images (a folder or pattern, a CSV, an output): Kasumi rebases their
``//`` form on Save As itself (:func:`_rebase_on_save`)."""


def _resolved(path: str, library=None) -> str:
    return os.path.normpath(os.path.abspath(bpy.path.abspath(path, library=library))) if path else ""


def image_for_path(path: str, current=None):
    """The Image datablock of ``path``: ``current`` when it is that file, a local image of that file, the
    file loaded, or (no such file yet) an image that only names it, so Find Missing Files can fix it."""
    want = _resolved(path)
    if current is not None and current.library is None and _resolved(current.filepath) == want:
        if current.filepath != path:
            current.filepath = path
        return current
    for img in bpy.data.images:
        if img.library is None and img.source == "FILE" and img.filepath and _resolved(img.filepath) == want:
            return img
    if os.path.isfile(want):
        try:
            img = bpy.data.images.load(path, check_existing=True)
            return img if img.source == "FILE" else bpy.data.images.load(path)  # not a generated one
        except RuntimeError:  # a file Blender cannot open as an image: the estimate says why
            pass
    img = bpy.data.images.new(bpy.path.basename(path) or "Kasumi Photo", 1, 1)
    img.source = "FILE"
    img.filepath = path
    return img


def _image_path_getter(prop: str, pointer: str):
    def get(self) -> str:
        img = getattr(self, pointer)
        if img is not None:
            return img.filepath
        return str(self.get(prop, ""))  # a file of an older Kasumi (converted on load, see _convert_paths)

    return get


def _image_path_setter(prop: str, pointer: str):
    def set_(self, value) -> None:
        text = str(value).strip()
        old = getattr(self, pointer)
        if prop in self:
            del self[prop]
        new = image_for_path(text, old) if text else None
        if new is not old:
            setattr(self, pointer, new)
            if old is not None and old.users == 0 and old.library is None:
                bpy.data.images.remove(old)  # ours alone: no orphan left behind

    return set_


def _convert_paths(scene) -> None:
    """A file of an older Kasumi: its sky and background path strings become Image datablocks."""
    st = scene.kasumi
    for prop in IMAGE_PATHS:
        legacy = st.get(prop)
        if isinstance(legacy, str):
            setattr(st, prop, legacy)


def _rebase(path: str, old_blend: str, new_blend: str) -> str:
    """A ``//`` path relative to ``old_blend`` made relative to ``new_blend`` (absolute on another drive)."""
    trailing = path.endswith(("/", "\\"))
    absolute = os.path.normpath(os.path.join(os.path.dirname(old_blend), path[2:]))
    try:
        out = "//" + os.path.relpath(absolute, os.path.dirname(os.path.abspath(new_blend))).replace(os.sep, "/")
    except ValueError:  # another drive (Windows): there is no relative path
        out = absolute
    return out + ("/" if trailing and not out.endswith("/") else "")


_saved_paths: dict = {}
"""What :func:`_rebase_on_save` changed, to restore after a Save Copy (the session keeps its own file)."""


@bpy.app.handlers.persistent
def _rebase_on_save(filepath="", *_args) -> None:
    """Save As to another folder: the ``//`` text paths rebased so they still name the same files.

    Written as ID properties, so no update callback runs while the file is being saved."""
    old = bpy.data.filepath
    _saved_paths.clear()
    if not old or not filepath or os.path.dirname(os.path.abspath(filepath)) == os.path.dirname(old):
        return
    for scene in bpy.data.scenes:
        if scene.library is not None or not hasattr(scene, "kasumi"):
            continue
        st = scene.kasumi
        for prop in TEXT_PATHS:
            path = st.get(prop)
            if isinstance(path, str) and path.startswith("//"):
                _saved_paths[(scene.name, prop)] = path
                st[prop] = _rebase(path, old, filepath)


@bpy.app.handlers.persistent
def _after_save(filepath="", *_args) -> None:
    """Save Copy keeps the session on its own file: the rebased paths go back."""
    if filepath and os.path.abspath(filepath) != os.path.abspath(bpy.data.filepath or ""):
        for (name, prop), path in _saved_paths.items():
            scene = bpy.data.scenes.get(name)
            if scene is not None:
                scene.kasumi[prop] = path
    _saved_paths.clear()


@bpy.app.handlers.persistent
def _on_load(*_args) -> None:
    for scene in bpy.data.scenes:
        if scene.library is None and hasattr(scene, "kasumi"):
            _convert_paths(scene)


_HANDLERS = (("save_pre", _rebase_on_save), ("save_post", _after_save), ("load_post", _on_load))


def camera_names() -> list:
    """Names of the core's camera sensitivities, the schema's default (the paper's camera) first (cached)."""
    if not _camera_items_cache:
        import sys

        names = []
        try:
            from ...core import colour_tables
            from ...core.scattering.cameras import SHIPPED_CAMERAS

            names = [str(n) for n in SHIPPED_CAMERAS]
            if "colour" in sys.modules or colour_tables.DEFAULT_PATH.is_file():
                # colour-science's cameras from the extension's precomputed tables (a small
                # JSON), or from colour-science when it is loaded already: importing it (and
                # scipy) would stall the first draw of the panel
                from ...core.scattering.cameras import list_cameras

                names += [n for n in list_cameras() if n not in names]
        except Exception:
            names = []
        # the first item is the enum's default: the paper's camera
        _camera_items_cache.extend([DEFAULT_CAMERA] + [n for n in names if n != DEFAULT_CAMERA])
    return list(_camera_items_cache)


def clear_camera_items() -> None:
    """Forget the cached camera names (the batch script, after colour-science's names were loaded)."""
    _camera_items_cache.clear()


def _camera_items(self, context):
    """Enum items of :func:`camera_names` (Blender needs the list kept alive: module-level cache)."""
    if not _camera_enum_items:
        _camera_enum_items.extend((n, n, f"Spectral sensitivity of the {n}") for n in camera_names())
    return _camera_enum_items


def _on_setup_input_changed(self, context):
    """Re-wire a set-up compositor after a change the drivers do not carry (sensitivity, airlight source,
    height mode); T, h0 and the airlight colour reach the group through its drivers."""
    from ..compositor import wiring

    scene = self.id_data if isinstance(self.id_data, bpy.types.Scene) else context.scene
    try:
        wiring.refresh(scene)
    except Exception as exc:
        self.status = f"Could not update the compositor: {one_line(exc)}"


def _scene_of(settings):
    return settings.id_data if isinstance(settings.id_data, bpy.types.Scene) else bpy.context.scene


def _get_visibility(self) -> float:
    """Koschmieder visibility (km, 550 nm) of the scene's T at its observer height h0."""
    from ...core.errors import KasumiError
    from ...core.scattering.coefficients import visibility_km
    from .. import compat
    from ..compositor import wiring

    scene = _scene_of(self)
    owner, prop = wiring.turbidity_owner(scene)
    try:
        return float(visibility_km(getattr(owner, prop), compat.observer_height(scene)))
    except KasumiError:  # h0 outside the model's range: nothing to show
        return 0.0


def _set_visibility(self, value) -> None:
    """Set T so that the visibility at h0 is ``value`` km; out of reach there: T stays, the status says why."""
    from ...core.errors import KasumiError
    from ...core.scattering.coefficients import turbidity_for_visibility
    from .. import compat
    from ..compositor import wiring

    scene = _scene_of(self)
    try:
        T = turbidity_for_visibility(value, compat.observer_height(scene))
    except KasumiError as exc:
        self.status = one_line(exc)
        return
    owner, prop = wiring.turbidity_owner(scene)
    setattr(owner, prop, T)


DEFAULT_DATE, DEFAULT_TIME = "2026-05-01", "12:00:00"


def _parse_date(text: str) -> str:
    """``YYYY-MM-DD`` of a real calendar day, normalised; ValueError otherwise."""
    import datetime as dt
    import re

    t = str(text).strip()
    if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", t):
        raise ValueError(f"date {t!r}: expected YYYY-MM-DD, e.g. 2026-05-01")
    return dt.date.fromisoformat(t).isoformat()


def _parse_time(text: str) -> str:
    """``HH:MM:SS`` (24-hour) of ``HH:MM`` or ``HH:MM:SS``; ValueError otherwise."""
    import datetime as dt
    import re

    t = str(text).strip()
    if not re.fullmatch(r"\d{1,2}:\d{2}(:\d{2}(\.\d+)?)?", t):
        raise ValueError(f"time {t!r}: expected HH:MM or HH:MM:SS (24-hour), e.g. 10:30")
    return dt.time.fromisoformat(t.zfill(len(t) + (t.index(":") == 1))).isoformat()


def _date_getter(key: str, default: str):
    def get(self) -> str:
        return str(self.get(key, default))

    return get


def _date_setter(key: str, parse):
    def set_(self, value) -> None:
        try:
            self[key] = parse(value)
        except ValueError as exc:  # refused: the field keeps its last good value
            msg = str(exc)
            if "expected" not in msg:  # datetime's own words ("day is out of range for month")
                msg = f"{key} {str(value).strip()!r}: {msg}"
            self.status = f"Not changed: {msg}"

    return set_


class KasumiSceneSettings(bpy.types.PropertyGroup):
    """Everything Kasumi needs for one scene."""

    # --- sky photo ---------------------------------------------------------
    sky_source: EnumProperty(items=_choices("sky_from", SKY_SOURCES), **_schema("sky_from"))
    # Limits, defaults and tooltips of every option come from the core's option
    # schema (core/options.py), the same one the CLI and the batch script use.
    sky_path: StringProperty(
        name="Sky Photo",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        get=_image_path_getter("sky_path", "sky_image"),
        set=_image_path_setter("sky_path", "sky_image"),
        description="Photo of the sky: an upward fisheye, a panorama or a perspective photo",
    )
    # the image datablock behind Sky Photo: Blender's own path handling (Save As, Make Paths Relative,
    # Find Missing Files, packing) walks datablocks, never a string property
    sky_image: PointerProperty(
        type=bpy.types.Image, name="Sky Photo Image", options=set(), description="The image of the Sky Photo file"
    )
    # --- sky sequence (Estimate Sky Sequence, addon/sequence.py); the other fields come from the schema
    sequence_path: StringProperty(
        name="Sky Sequence",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        description="A folder of sky photos or a pattern such as sky_####.jpg ('#' run: the frame number); a "
        "picked photo of a numbered sequence stands for its pattern",
    )
    sequence_map_by: EnumProperty(items=_choices("map_by", SEQUENCE_MAP_HELP), **_schema("map_by"))
    projection: EnumProperty(items=_choices("projection", PROJECTION_HELP), **_schema("projection"))
    fov_deg: FloatProperty(**_schema("fov_deg"))
    # --- perspective photos (Projection: Perspective, and Sky From: Background Photo)
    perspective_from_camera: BoolProperty(
        name="From Scene Camera",
        default=True,
        options=set(),
        description="Take focal length, sensor width, tilt, roll and heading from the scene camera",
    )
    focal_length_mm: FloatProperty(
        **_unit_schema("focal_length_mm"),
        default=50.0,
        subtype="DISTANCE_CAMERA",
        unit="CAMERA",
    )
    sensor_width_mm: FloatProperty(
        **_unit_schema("sensor_width_mm"),
        subtype="DISTANCE_CAMERA",
        unit="CAMERA",
    )
    auto_circle: BoolProperty(
        name="Detect Image Circle", default=True, options=set(), description="Find the image circle automatically"
    )
    center: FloatVectorProperty(size=2, default=(0.0, 0.0), **_schema("center"))
    radius: FloatProperty(default=512.0, **_schema("radius"))
    north_offset_deg: FloatProperty(**_schema("north_offset_deg"))
    mirror: BoolProperty(**_schema("mirror"))
    decode: EnumProperty(
        name="Decode",
        items=[
            ("SRGB", "sRGB", "Decode 8/16-bit images with the sRGB curve"),
            ("GAMMA", "Gamma", "Decode with a plain gamma"),
            ("LINEAR", "Linear", "The pixel values are already linear"),
        ],
        default="SRGB",
        options=set(),
        description="How 8/16-bit photos are turned into linear light",
    )
    gamma: FloatProperty(default=2.2, **_schema("gamma"))
    colourspace: StringProperty(**_schema("colourspace"))

    # --- sun ---------------------------------------------------------------
    sun_mode: EnumProperty(
        name="Sun",
        items=[
            ("IMAGE", "From Image", "Detect the sun in the photo"),
            ("GEO", "From Place and Time", "Solar position from latitude, longitude, date and time"),
            ("MANUAL", "Manual", "Sun zenith angle and azimuth"),
            ("PIXEL", "Pixel", "The sun's pixel in the photo"),
        ],
        default="IMAGE",
        options=set(),
        description="Where the sun position comes from",
    )
    sun_zenith_deg: FloatProperty(default=45.0, **_schema("sun_zenith_deg"))
    sun_azimuth_deg: FloatProperty(default=180.0, **_schema("sun_azimuth_deg"))
    sun_pixel: FloatVectorProperty(size=2, default=(0.0, 0.0), **_schema("sun_pixel"))
    latitude: FloatProperty(default=34.47, **_schema("latitude", unit="°"))
    longitude: FloatProperty(default=135.82, **_schema("longitude", unit="°"))
    # validated on entry: a malformed or impossible value (2026-02-30, 25:00) is refused and the field keeps
    # its last good value (the status says why), so an estimate never meets a bad date
    date: StringProperty(
        name="Date",
        get=_date_getter("date", DEFAULT_DATE),
        set=_date_setter("date", _parse_date),
        description="Date of the sky photo, YYYY-MM-DD (a malformed or impossible date is refused)",
    )
    time: StringProperty(
        name="Time",
        get=_date_getter("time", DEFAULT_TIME),
        set=_date_setter("time", _parse_time),
        description="Local time of the sky photo, HH:MM or HH:MM:SS, 24-hour (a malformed time is refused)",
    )
    utc_offset_h: FloatProperty(
        name="UTC Offset (h)",
        default=9.0,
        min=-14.0,
        max=14.0,
        options=set(),
        description="Time zone of the time above, hours east of UTC",
    )
    site_elevation_m: FloatProperty(**_schema("elevation_m"))

    # --- estimation --------------------------------------------------------
    samples: IntProperty(**_schema("samples"))
    seed: IntProperty(**_schema("seed"))
    max_pixels: IntProperty(
        **_unit_schema("max_pixels", "Largest Photo"),
    )
    write_diagnostics: BoolProperty(
        name="Diagnostics Image", default=True, options=set(), description="Write the diagnostics PNG when estimating"
    )

    # --- observer / camera -------------------------------------------------
    height_from_camera: BoolProperty(
        name="Height from Camera",
        default=True,
        options=set(),
        description="Use the scene camera's world height as h0",
        update=_on_setup_input_changed,
    )
    # plain meters, no unit="LENGTH": Blender would show and parse that in the
    # scene's unit scale (scale_length 0.01: "40 m" stored as 4000)
    height_m: FloatProperty(**_schema("height_m"))
    # dynamic items: no default allowed; the first item is the schema's default camera
    camera: EnumProperty(items=_camera_items, update=_on_setup_input_changed, **_schema("camera", default=False))
    camera_file: StringProperty(
        name="Sensitivity CSV",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        update=_on_setup_input_changed,
        description="A CSV of camera spectral sensitivities (wavelength_nm,r,g,b); when "
        "set, it is used instead of Camera Sensitivity",
    )

    # --- compositing -------------------------------------------------------
    background_path: StringProperty(
        name="Background Photo",
        subtype="FILE_PATH",
        options=PATH_OPTIONS,
        get=_image_path_getter("background_path", "background_image"),
        set=_image_path_setter("background_path", "background_image"),
        description="Photo the render is composited over",
    )
    background_image: PointerProperty(
        type=bpy.types.Image,
        name="Background Photo Image",
        options=set(),
        description="The image of the Background Photo file",
    )
    airlight_from: EnumProperty(
        items=_choices("airlight_from", AIRLIGHT_HELP), update=_on_setup_input_changed, **_schema("airlight_from")
    )
    airlight_color: FloatVectorProperty(size=3, default=(0.7, 0.75, 0.85), soft_max=1.0, **_schema("airlight_color"))
    cache_dir: StringProperty(
        name="Cache",
        subtype="DIR_PATH",
        default="",
        options=PATH_OPTIONS,
        description="Folder for this scene's cached passes, maps and diagnostics (empty: the add-on's Cache "
        "Folder, by default //kasumi_cache/)",
    )

    # --- turbidity and the last estimate -----------------------------------
    turbidity: FloatProperty(precision=3, **_schema("turbidity"))
    # one get/set property, not a second stored value: always T's visibility at the current h0
    visibility_km: FloatProperty(
        name="Visibility (km)",
        get=_get_visibility,
        set=_set_visibility,
        min=0.01,
        soft_min=1.0,
        soft_max=300.0,
        precision=2,
        options=set(),
        description="Koschmieder visibility at 550 nm of this T at the observer height; setting it sets T (the "
        "same T sees farther higher up)",
    )
    # the last estimate's results and the sidebar's status: state, not settings (never animated)
    turbidity_sigma: FloatProperty(
        name="Uncertainty",
        default=0.0,
        min=0.0,
        precision=3,
        options=set(),
        description="1-sigma uncertainty of the last estimated T",
    )
    inlier_fraction: FloatProperty(
        name="Inliers",
        default=0.0,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
        options=set(),
        description="Fraction of the sky samples the last estimate's consensus kept",
    )
    sun_source: StringProperty(
        name="Sun Source",
        default="",
        options=set(),
        description="Where the last estimate's sun came from (image, place and time, given)",
    )
    estimated: BoolProperty(
        name="Estimated", default=False, options=set(), description="True once T has been estimated from the sky photo"
    )
    # the last estimate's sun (Match the Lighting aims the Sun lamp along it); -1: none stored yet
    estimated_sun_zenith_deg: FloatProperty(
        name="Estimated Sun Zenith (°)",
        default=-1.0,
        min=-1.0,
        max=180.0,
        precision=3,
        options=set(),
        description="Sun zenith angle of the last estimate, which Match the Lighting aims the Sun lamp along "
        "(-1 until an estimate has stored one)",
    )
    estimated_sun_azimuth_deg: FloatProperty(
        name="Estimated Sun Azimuth (°)",
        default=0.0,
        min=0.0,
        max=360.0,
        precision=3,
        options=set(),
        description="Sun azimuth of the last estimate, from north towards east",
    )
    lighting_status: StringProperty(
        name="Lighting",
        default="",
        options=set(),
        description="What Match the Lighting set last (lamp, world, sun/sky ratio)",
    )
    diagnostics_path: StringProperty(
        name="Diagnostics",
        subtype="FILE_PATH",
        default="",
        options=PATH_OPTIONS,
        description="The last estimate's diagnostics image",
    )
    status: StringProperty(
        name="Status", default="", options=set(), description="What Kasumi did last, or why it could not"
    )


def _generated_property(opt):
    """A property for a schema option the class above does not define by hand (same limits and tooltip)."""
    kw = _schema(opt.key, unit="mm" if opt.unit == "mm" else "")  # degrees and metres have unit views
    if opt.kind in ("float", "int") and "default" not in kw:
        kw["default"] = min(max(0, opt.lo), opt.hi)
    makers = {
        "float": lambda: FloatProperty(**kw),
        "int": lambda: IntProperty(**kw),
        "bool": lambda: BoolProperty(**kw),
        "choice": lambda: EnumProperty(items=_choices(opt.key, {}), **kw),
        "str": lambda: StringProperty(**kw),
        "path": lambda: StringProperty(subtype="FILE_PATH", **{**kw, "options": PATH_OPTIONS}),
        "pair": lambda: FloatVectorProperty(size=2, **kw),
        "rgb": lambda: FloatVectorProperty(size=3, **kw),
        "floats": lambda: FloatVectorProperty(size=3, **kw),
    }
    return makers[opt.kind]()


def _complete_from_schema(cls) -> None:
    """Give ``cls`` a property for every sidebar option of the schema it lacks, so none is missing."""
    for opt in _options.options_for("sidebar"):
        name = opt.prop or opt.key
        if name not in cls.__annotations__:
            cls.__annotations__[name] = _generated_property(opt)


_complete_from_schema(KasumiSceneSettings)

ANGLE_VIEWS = {
    "fov": "fov_deg",
    "north_offset": "north_offset_deg",
    "tilt": "tilt_deg",
    "roll": "roll_deg",
    "sun_zenith": "sun_zenith_deg",
    "sun_azimuth": "sun_azimuth_deg",
}
"""Sidebar fields (``subtype='ANGLE'``: degrees shown with the scene's rotation units, typed as "45°" or
"0.5r") over the schema's stored degree values, which the CLI, batch and core share."""

DISTANCE_VIEWS = {"height": "height_m", "site_elevation": "site_elevation_m"}
"""Sidebar fields (``subtype='DISTANCE'``, unit LENGTH) over the stored metres. Blender shows a length in the
scene's unit system times its Unit Scale, so the view holds metres / Unit Scale: "40 m" typed is 40 m at the
site whatever the scene's scale (the stored value stays plain metres)."""


def _unit_scale(settings) -> float:
    return float(_scene_of(settings).unit_settings.scale_length or 1.0)


def _view(stored: str, to_view, from_view, **kw):
    """A get/set property showing ``stored`` through ``to_view``/``from_view`` (no storage of its own)."""
    return FloatProperty(
        get=lambda self: to_view(self, getattr(self, stored)),
        set=lambda self, v: setattr(self, stored, from_view(self, v)),
        options=set(),
        **kw,
    )


def _limits(kw: dict, f) -> dict:
    return {k: f(v) for k, v in kw.items() if k in ("min", "max", "soft_min", "soft_max")}


def _add_unit_views(cls) -> None:
    """The ANGLE and DISTANCE views of :data:`ANGLE_VIEWS` and :data:`DISTANCE_VIEWS` (limits, name and
    tooltip from the stored property's schema option)."""
    import math

    for view, stored in ANGLE_VIEWS.items():
        kw = _schema(stored)
        cls.__annotations__[view] = _view(
            stored,
            lambda self, d: math.radians(d),
            lambda self, r: math.degrees(r),
            subtype="ANGLE",
            name=kw["name"],
            description=kw["description"],
            **_limits(kw, math.radians),
        )
    for view, stored in DISTANCE_VIEWS.items():
        kw = _options.blender_property_kwargs("elevation_m" if stored == "site_elevation_m" else stored)
        cls.__annotations__[view] = _view(
            stored,
            lambda self, m: m / _unit_scale(self),
            lambda self, v: v * _unit_scale(self),
            subtype="DISTANCE",
            unit="LENGTH",
            name=kw["name"],
            description=kw["description"],
        )


_add_unit_views(KasumiSceneSettings)

CLASSES = (KasumiSceneSettings,)


def register_properties() -> None:
    bpy.types.Scene.kasumi = PointerProperty(type=KasumiSceneSettings)
    for event, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, event)
        if fn not in handlers:
            handlers.append(fn)


def unregister_properties() -> None:
    for event, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, event)
        if fn in handlers:
            handlers.remove(fn)
    if hasattr(bpy.types.Scene, "kasumi"):
        del bpy.types.Scene.kasumi
