"""
Kasumi scene settings
=====================

:class:`KasumiSceneSettings`, a PropertyGroup stored on every scene as
``scene.kasumi``: the sky photo and its fisheye geometry, the sun, the
observer, the camera sensitivity, the background photo, the turbidity and the
last estimate's quality numbers.

Changing the turbidity, the observer height or the camera sensitivity calls
:func:`_on_atmosphere_changed`, which writes the new attenuation into the
"Kasumi Aerial Perspective" node group at once (no driver, so it works with
auto-run scripts off).

Public: :data:`CLASSES`, :func:`register_properties`,
:func:`unregister_properties`, :func:`estimate_options_kwargs`.
"""

from __future__ import annotations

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

__all__ = [
    "KasumiSceneSettings",
    "CLASSES",
    "register_properties",
    "unregister_properties",
    "estimate_options_kwargs",
    "DEFAULT_CAMERA",
]

DEFAULT_CAMERA = "Canon EOS 5D"
"""The paper's camera; the core's default sensitivity curves."""

_camera_items_cache: list = []


def _camera_items(self, context):
    """Enum items of the core's camera sensitivities (cached; the list is static)."""
    if not _camera_items_cache:
        import sys  # noqa: PLC0415

        names = []
        try:
            from ..core.scattering.cameras import SHIPPED_CAMERAS  # noqa: PLC0415

            from ..core import colour_tables  # noqa: PLC0415  (numpy only)

            names = [str(n) for n in SHIPPED_CAMERAS]
            if "colour" in sys.modules or colour_tables.DEFAULT_PATH.is_file():
                # colour-science's cameras from the extension's precomputed tables (a small
                # JSON), or from colour-science when it is loaded already: importing it (and
                # scipy) would stall the first draw of the panel
                from ..core.scattering.cameras import list_cameras  # noqa: PLC0415

                names += [n for n in list_cameras() if n not in names]
        except Exception:  # noqa: BLE001  (data missing: keep the default)
            names = []
        # the first item is the enum's default: the paper's camera
        names = [DEFAULT_CAMERA] + [n for n in names if n != DEFAULT_CAMERA]
        _camera_items_cache.extend((n, n, f"Spectral sensitivity of the {n}") for n in names)
    return _camera_items_cache


def _on_atmosphere_changed(self, context):
    """Push T, h0 and the camera into the node group (no re-render)."""
    from . import node_group  # noqa: PLC0415

    scene = self.id_data if isinstance(self.id_data, bpy.types.Scene) else context.scene
    try:
        node_group.update_node_group(scene)
    except Exception as exc:  # noqa: BLE001  (an update callback must never raise into the UI)
        self.status = f"Could not update the node group: {str(exc).splitlines()[0] if str(exc) else exc}"


class KasumiSceneSettings(bpy.types.PropertyGroup):
    """Everything Kasumi needs for one scene."""

    # --- sky photo ---------------------------------------------------------
    sky_path: StringProperty(
        name="Sky Photo", subtype="FILE_PATH",
        description="Upward fisheye photo of the sky (EXR, HDR, PNG, JPEG, TIFF)",
    )
    projection: EnumProperty(
        name="Projection",
        items=[
            ("equidistant", "Equidistant", "r proportional to the zenith angle (most fisheye lenses)"),
            ("equisolid", "Equisolid", "r proportional to sin(theta/2)"),
            ("orthographic", "Orthographic", "r proportional to sin(theta)"),
            ("stereographic", "Stereographic", "r proportional to tan(theta/2)"),
        ],
        default="equidistant",
    )
    fov_deg: FloatProperty(name="Field of View", default=180.0, min=10.0, max=360.0,
                           description="Full field of view of the fisheye lens, degrees")
    auto_circle: BoolProperty(name="Detect Image Circle", default=True,
                              description="Find the image circle automatically")
    center: FloatVectorProperty(name="Centre", size=2, default=(0.0, 0.0),
                                description="Image-circle centre in pixels (OpenCV: top-left pixel centre is 0, 0)")
    radius: FloatProperty(name="Radius", default=0.0, min=0.0,
                          description="Image radius of the field-of-view edge, pixels")
    north_offset_deg: FloatProperty(name="North Offset", default=0.0, min=-360.0, max=360.0,
                                    description="Rotation of north clockwise on screen from image-up, degrees")
    mirror: BoolProperty(name="Mirror", default=False, description="Swap east and west")
    decode: EnumProperty(
        name="Decode",
        items=[("SRGB", "sRGB", "Decode 8/16-bit images with the sRGB curve"),
               ("GAMMA", "Gamma", "Decode with a plain gamma"),
               ("LINEAR", "Linear", "The pixel values are already linear")],
        default="SRGB",
    )
    gamma: FloatProperty(name="Gamma", default=2.2, min=0.1, max=5.0)
    colourspace: StringProperty(name="Colourspace", default="sRGB",
                                description="RGB colourspace of the sky photo (luminance primaries)")

    # --- sun ---------------------------------------------------------------
    sun_mode: EnumProperty(
        name="Sun",
        items=[("IMAGE", "From Image", "Detect the sun in the photo"),
               ("GEO", "From Place and Time", "Solar position from latitude, longitude, date and time"),
               ("MANUAL", "Manual", "Sun zenith angle and azimuth"),
               ("PIXEL", "Pixel", "The sun's pixel in the photo")],
        default="IMAGE",
    )
    sun_zenith_deg: FloatProperty(name="Sun Zenith", default=45.0, min=0.0, max=90.0)
    sun_azimuth_deg: FloatProperty(name="Sun Azimuth", default=180.0, min=-360.0, max=360.0,
                                   description="From north towards east, degrees")
    sun_pixel: FloatVectorProperty(name="Sun Pixel", size=2, default=(0.0, 0.0))
    latitude: FloatProperty(name="Latitude", default=34.47, min=-90.0, max=90.0)
    longitude: FloatProperty(name="Longitude", default=135.82, min=-180.0, max=180.0)
    date: StringProperty(name="Date", default="2026-05-01", description="YYYY-MM-DD")
    time: StringProperty(name="Time", default="12:00:00", description="Local time HH:MM[:SS]")
    utc_offset_h: FloatProperty(name="UTC Offset", default=9.0, min=-14.0, max=14.0,
                                description="Time zone of the time above, hours east of UTC")
    site_elevation_m: FloatProperty(name="Site Elevation", default=0.0, min=-500.0, max=9000.0)

    # --- estimation --------------------------------------------------------
    samples: IntProperty(name="Samples", default=0, min=0, max=100000,
                         description="Sample points on the sky (0: the core's default)")
    seed: IntProperty(name="Seed", default=0, min=0)
    write_diagnostics: BoolProperty(name="Diagnostics Image", default=True,
                                    description="Write the diagnostics PNG when estimating")

    # --- observer / camera -------------------------------------------------
    height_from_camera: BoolProperty(name="Height from Camera", default=True,
                                     description="Use the scene camera's world height as h0",
                                     update=_on_atmosphere_changed)
    # plain metres, no unit="LENGTH": Blender would show and parse that in the
    # scene's unit scale (scale_length 0.01: "40 m" stored as 4000)
    height_m: FloatProperty(name="Observer Height (m)", default=0.0, min=0.0, max=3000.0,
                            description="Observer height h0 above sea level, metres (whatever the scene's unit scale)",
                            update=_on_atmosphere_changed)
    camera: EnumProperty(name="Camera Sensitivity", items=_camera_items, update=_on_atmosphere_changed)

    # --- compositing -------------------------------------------------------
    background_path: StringProperty(name="Background Photo", subtype="FILE_PATH",
                                    description="Photo the render is composited over")
    airlight_from: EnumProperty(
        name="Airlight",
        items=[("background", "Background", "Clear-sky pixels of the background photo (Eq. 4)"),
               ("sky", "Sky Photo", "The fisheye sky photo at the same azimuth (Eq. 4)"),
               ("color", "Colour", "A constant airlight colour")],
        default="color",
        update=_on_atmosphere_changed,
    )
    airlight_color: FloatVectorProperty(name="Airlight Colour", subtype="COLOR", size=3, min=0.0,
                                        default=(0.7, 0.75, 0.85), update=_on_atmosphere_changed)
    cache_dir: StringProperty(name="Cache", subtype="DIR_PATH", default="//kasumi_cache/",
                              description="Folder for the cached render passes and maps")

    # --- turbidity and the last estimate -----------------------------------
    turbidity: FloatProperty(name="Turbidity", default=3.0, min=1.0, max=20.0, precision=3,
                             description="Atmospheric turbidity T (2 clear, 7 hazy, 20 foggy)",
                             update=_on_atmosphere_changed)
    turbidity_sigma: FloatProperty(name="Uncertainty", default=0.0, min=0.0, precision=3)
    inlier_fraction: FloatProperty(name="Inliers", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    sun_source: StringProperty(name="Sun Source", default="")
    estimated: BoolProperty(name="Estimated", default=False)
    diagnostics_path: StringProperty(name="Diagnostics", subtype="FILE_PATH", default="")
    status: StringProperty(name="Status", default="")


CLASSES = (KasumiSceneSettings,)


def register_properties() -> None:
    bpy.types.Scene.kasumi = PointerProperty(type=KasumiSceneSettings)


def unregister_properties() -> None:
    if hasattr(bpy.types.Scene, "kasumi"):
        del bpy.types.Scene.kasumi


def estimate_options_kwargs(settings, diagnostics: str | None = None) -> dict:
    """Keyword arguments of ``core.estimation.EstimateOptions`` from ``scene.kasumi``.

    Mirrors the ``kasumi estimate`` flags: geometry, decode, the sun (one
    source, by ``sun_mode``), sampling and the diagnostics path.
    """
    kw = {
        "projection": settings.projection,
        "fov_deg": float(settings.fov_deg),
        "north_offset_deg": float(settings.north_offset_deg),
        "mirror": bool(settings.mirror),
        "colourspace": settings.colourspace or "sRGB",
    }
    if not settings.auto_circle:
        kw["center"] = (float(settings.center[0]), float(settings.center[1]))
        kw["radius"] = float(settings.radius)
    if settings.decode == "LINEAR":
        kw["linear"] = True
    elif settings.decode == "GAMMA":
        kw["gamma"] = float(settings.gamma)
    mode = settings.sun_mode
    if mode == "PIXEL":
        kw["sun_pixel"] = (float(settings.sun_pixel[0]), float(settings.sun_pixel[1]))
    elif mode == "MANUAL":
        kw["sun_zenith_deg"] = float(settings.sun_zenith_deg)
        kw["sun_azimuth_deg"] = float(settings.sun_azimuth_deg)
    elif mode == "GEO":
        kw["latitude"] = float(settings.latitude)
        kw["longitude"] = float(settings.longitude)
        kw["time"] = iso_time(settings.date, settings.time, settings.utc_offset_h)
        kw["elevation_m"] = float(settings.site_elevation_m)
    if settings.samples > 0:
        kw["samples"] = int(settings.samples)
    kw["seed"] = int(settings.seed)
    if diagnostics:
        kw["diagnostics"] = diagnostics
    return kw


def iso_time(date: str, time: str, utc_offset_h: float) -> str:
    """``YYYY-MM-DDTHH:MM:SS+HH:MM`` from the panel's date, time and UTC offset."""
    t = time.strip()
    if t.count(":") == 1:
        t += ":00"
    sign = "+" if utc_offset_h >= 0 else "-"
    minutes = int(round(abs(utc_offset_h) * 60))
    return f"{date.strip()}T{t}{sign}{minutes // 60:02d}:{minutes % 60:02d}"
