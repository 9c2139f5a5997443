"""
Match the Lighting: light the CG with the sun and sky Kasumi measured
=====================================================================

:class:`KASUMI_OT_match_lighting` (``kasumi.match_lighting``) aims a Sun lamp
"Kasumi Sun" along the estimated sun, gives it the strength and colour that
the atmosphere at the estimated T transmits along the sun's path (Preetham's
sun model, :mod:`core.sky.sunlight`), and sets the world to the measured sky,
so that the sun/sky illuminance ratio on a horizontal white plane is the
model's:

- a world whose sky is an Environment Texture (an HDRI) is kept; only the lamp
  is set, against the HDRI's own irradiance on a horizontal plane (its pixels
  near the sun count as sun, so a clipped HDRI sun is topped up, not doubled);
- otherwise a separate world "Kasumi Sky" becomes the scene's world; the artist's world is kept (with a
  fake user, so saving does not drop it). Its Sky Texture is the preferences' Sky Texture
  (:func:`sky_texture_choice`): by default this Blender's physical sky, MULTIPLE_SCATTERING on 5.x and
  NISHITA on 4.x, with the aerosol (dust) density whose optical depth is the measured T's
  (:func:`core.sky.blender_sky.densities_for_turbidity`, from a table of Blender's own renders; how far that
  sky is from the Preetham sky of T is reported); or PREETHAM at T (above T = 10, which it refuses,
  T = 10 at the model's E_sky(T)), or HOSEK_WILKIE at the T whose Preetham-equivalent is T. The sun disc
  is off: the sun is the lamp. The Background strength gives the model's sky illuminance on a horizontal
  plane, so the sun/sky ratio holds.

The sun comes from the last estimate, else from the Sun panel (Manual, or
Place and Time), else from the Sun Position add-on's place and time; the Sun
Position add-on's North Offset (when it is enabled) turns the scene's north.
Exposure: when the background photo's EXIF gives its exposure time, f-number
and ISO, the lamp and sky are scaled together so the CG renders at the plate's
brightness (ISO 12232 saturation luminance, :func:`plate_exposure`); otherwise
they keep Blender's sky scale and the report says why. Every change is reported in one line and undoable.

Imports point down (``compat``, ``wiring``, ``sky_sources``, the core);
only ``__init__`` and the batch script import this module.

Public: :data:`CLASSES`, :data:`LAMP_NAME`, :data:`WORLD_NAME`,
:func:`match_lighting`, :func:`resolve_sun`, :func:`sky_texture_choice`, :func:`sun_position_settings`.
"""

from __future__ import annotations

import dataclasses
import math

import bpy

from .. import compat
from .jobs import SteppedJob, SteppedJobOperator

__all__ = [
    "CLASSES",
    "HDRI_SUN_CONE_DEG",
    "LAMP_NAME",
    "WORLD_NAME",
    "lighting_job",
    "match_lighting",
    "match_lighting_steps",
    "plate_exposure",
    "resolve_sun",
    "sky_texture_choice",
    "sun_position_settings",
]

LAMP_NAME = "Kasumi Sun"
"""The Sun lamp object (and its light data) Match the Lighting creates or updates."""

WORLD_NAME = "Kasumi Sky"
"""The world Match the Lighting creates for its sky; the artist's world is never edited."""

HDRI_SUN_CONE_DEG = 3.0
"""Pixels of an HDRI world within this of the sun count as its sun, not its sky."""

_SKY, _BACKGROUND, _OUTPUT = "Sky Texture", "Background", "World Output"


# ------------------------------------------------------------------ sun
def sun_position_settings(scene):
    """The Sun Position add-on's ``scene.sun_pos_properties`` when it is enabled, else None."""
    return getattr(scene, "sun_pos_properties", None)


def _sun_position_time(sp) -> str:
    """ISO time with offset of the Sun Position add-on's date, local time and UTC zone (+1 h daylight saving)."""
    from ...core.options import compose_iso_time

    seconds = int(round(min(max(float(sp.time), 0.0), 24.0 - 1.0 / 3600) * 3600))
    clock = f"{seconds // 3600:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"
    zone = float(sp.UTC_zone) + (1.0 if getattr(sp, "use_daylight_savings", False) else 0.0)
    return compose_iso_time(f"{int(sp.year):04d}-{int(sp.month):02d}-{int(sp.day):02d}", clock, zone)


def _solar(when: str, latitude: float, longitude: float, elevation_m: float = 0.0):
    from ...core.sun.position import solar_position

    pos = solar_position(when, latitude, longitude, elevation_m=elevation_m)
    return math.radians(float(pos.zenith_deg)), math.radians(float(pos.azimuth_deg))


def resolve_sun(scene) -> dict:
    """The sun to light with: ``zenith``, ``azimuth`` (radians, from north towards east), ``north`` (the
    scene's north offset, radians) and ``source``/``north_source`` (words for the report).

    Raises
    ------
    KasumiInputError
        When no sun is known yet.
    """
    from ...core.errors import KasumiInputError
    from ...core.options import compose_iso_time

    st = scene.kasumi
    sp = sun_position_settings(scene)
    north = float(sp.north_offset) if sp is not None else 0.0
    out = {"north": north, "north_source": "the Sun Position add-on's North Offset" if sp is not None else ""}
    if st.estimated and st.estimated_sun_zenith_deg >= 0.0:
        z, a, src = (
            math.radians(st.estimated_sun_zenith_deg),
            math.radians(st.estimated_sun_azimuth_deg),
            f"the last estimate (sun from {st.sun_source or 'the sky'})",
        )
        if getattr(st, "sky_source", "photo") == "world":  # read off the world itself: already in scene axes
            out.update(north=0.0, north_source="")
    elif st.sun_mode == "MANUAL":
        z, a, src = math.radians(st.sun_zenith_deg), math.radians(st.sun_azimuth_deg), "the Sun panel (manual)"
    elif st.sun_mode == "GEO":
        z, a = _solar(
            compose_iso_time(st.date, st.time, st.utc_offset_h), st.latitude, st.longitude, st.site_elevation_m
        )
        src = "the Sun panel's place and time"
    elif sp is not None:
        z, a = _solar(_sun_position_time(sp), float(sp.latitude), float(sp.longitude))
        src = "the Sun Position add-on's place and time"
    elif st.estimated:
        raise KasumiInputError(
            "the last estimate stored no sun (a file from an older Kasumi): click Estimate "
            "Turbidity again, or set the sun by place and time or by hand in the Sun panel"
        )
    else:
        raise KasumiInputError(
            "no turbidity estimated yet: click Estimate Turbidity first (or set the sun by place "
            "and time or by hand in the Sun panel)"
        )
    out.update(zenith=z, azimuth=a, source=src)
    return out


# ------------------------------------------------------------------ lamp
def _working_colour(rgb709) -> tuple:
    """A linear Rec.709 colour in the scene-linear working space (Blender 5.x may work in ACEScg)."""
    m = compat.working_space_matrix()
    return tuple(sum(m[i][j] * rgb709[j] for j in range(3)) for i in range(3))


def _existing_lamp():
    """The "Kasumi Sun" object, or None; another kind of object of that name is refused (before any change)."""
    from ...core.errors import KasumiInputError

    obj = bpy.data.objects.get(LAMP_NAME)
    if obj is not None and (obj.type != "LIGHT" or obj.data.type != "SUN"):
        raise KasumiInputError(f"an object named {LAMP_NAME!r} exists and is not a Sun lamp: rename it")
    return obj


def _lamp(scene, direction, strength: float, colour709, angle: float) -> list:
    """Create or update the Sun lamp; returns what changed (words)."""
    from mathutils import Matrix, Vector

    obj = _existing_lamp()
    created = obj is None
    if created:
        obj = bpy.data.objects.new(LAMP_NAME, bpy.data.lights.new(LAMP_NAME, "SUN"))
    linked = obj.name not in scene.objects
    if linked:
        scene.collection.objects.link(obj)
    d = Vector(direction).normalized()
    loc = obj.matrix_world.to_translation() if not created else d * (10.0 / (scene.unit_settings.scale_length or 1.0))
    # a sun lamp shines along its local -Z: point local +Z at the sun
    obj.matrix_world = Matrix.Translation(loc) @ d.to_track_quat("Z", "Y").to_matrix().to_4x4()
    obj.data.energy = float(strength)
    obj.data.color = _working_colour(colour709)
    obj.data.angle = float(angle)
    obj.hide_render = False
    what = "created" if created else ("linked into the scene" if linked else "updated")
    return [
        f"Sun lamp {LAMP_NAME!r} {what}: strength {strength:.3g} W/m², color "
        f"({colour709[0]:.3f}, {colour709[1]:.3f}, {colour709[2]:.3f}) (linear Rec.709)"
    ]


# ----------------------------------------------------------------- world
SKY_LABELS = {
    "MULTIPLE_SCATTERING": "Multiple Scattering",
    "NISHITA": "Nishita",
    "PREETHAM": "Preetham",
    "HOSEK_WILKIE": "Hosek / Wilkie",
}


def sky_texture_choice() -> str:
    """The sky type Match the Lighting builds: the preferences' Sky Texture, Automatic (the default, also
    without preferences) being this Blender's physical sky (MULTIPLE_SCATTERING on 5.x, NISHITA on 4.x)."""
    choice = getattr(compat.preferences(), "sky_texture", "AUTO") or "AUTO"
    if choice == "AUTO":
        return "MULTIPLE_SCATTERING" if compat.IS50 else "NISHITA"
    return choice


def _densities(sky_type: str, T: float, sun: dict, profile: dict | None):
    """(densities, what they were fitted to): to the photo's own clear sky (the estimate's ``sky_profile``,
    :func:`core.sky.blender_sky.fit_densities`) while T and the sun are that estimate's, else the T mapping
    (:func:`core.sky.blender_sky.densities_for_turbidity`)."""
    from ...core.errors import KasumiEstimationError
    from ...core.sky import blender_sky as bs

    if profile is not None:
        values = [[float("nan") if v is None else v for v in profile[k]] for k in ("luminance", "x", "y")]
        try:
            fit = bs.fit_densities(sky_type, 90.0 - math.degrees(sun["zenith"]), *values)
        except KasumiEstimationError:  # too little of the photo's sky at the table's directions
            pass
        else:
            return fit, "photo"
    return bs.densities_for_turbidity(sky_type, T, sun["zenith"]), "model"


def _physical_sky(sky, b, T: float, sun: dict, scale: float, densities: tuple) -> tuple:
    """A MULTIPLE_SCATTERING / NISHITA texture with the densities that fit the photo's sky or, when there is
    none, those of the measured T (``densities``: :func:`_densities`' answer); returns (Background strength,
    words, status words) -- the strength gives the model's sky illuminance on a horizontal plane."""
    from ...core.sky import blender_sky as bs
    from ...core.sky.sunlight import BLENDER_RENDER_UNITS_PER_LUX

    fit, against = densities
    elevation = math.pi / 2 - sun["zenith"]
    sky.sun_disc = False  # the lamp is the sun
    sky.sun_elevation, sky.sun_rotation = elevation, sun["world_az"]
    sky.altitude, sky.air_density, sky.ozone_density = bs.SKY_ALTITUDE_M[sky.sky_type], fit.air_density, 1.0
    setattr(sky, fit.density_property, fit.aerosol_density)
    e_sky = bs.sky_irradiance(sky.sky_type, math.degrees(elevation), fit.aerosol_density, fit.air_density)
    strength = scale * b.sky_illuminance_lux * BLENDER_RENDER_UNITS_PER_LUX / e_sky
    residual = (
        f"luminance ratios {100 * fit.luminance_rms:.1f} % RMS (worst {100 * fit.luminance_max:.1f} %), "
        f"xy {fit.xy_rms:.4f} RMS (worst {fit.xy_max:.4f})"
    )
    bound = ", a density at the table's range" if fit.at_bound else ""
    if against == "photo":
        words = (
            f"sky: {SKY_LABELS[sky.sky_type]} Sky Texture fitted to the photo's clear sky at {fit.samples} "
            f"directions, {fit.density_property.replace('_', ' ')} {fit.aerosol_density:.3f}, air density "
            f"{fit.air_density:.3f}{bound}; {residual}; Background strength {strength:.3g}"
        )
        return strength, words, f"sky vs photo {100 * fit.luminance_rms:.1f} % / xy {fit.xy_rms:.4f}"
    words = (
        f"sky: {SKY_LABELS[sky.sky_type]} Sky Texture, {fit.density_property.replace('_', ' ')} "
        f"{fit.aerosol_density:.3f} (the aerosol optical depth {bs.aerosol_optical_depth(T):.3f} of T = {T:.3f}"
        + (", beyond the table's densest, which is used" if fit.at_bound else "")
        + f"), air density {fit.air_density:.3f}; against the Preetham sky of T over {fit.samples} directions: "
        f"{residual}; Background strength {strength:.3g}"
    )
    return strength, words, f"sky vs Preetham {100 * fit.luminance_rms:.1f} % / xy {fit.xy_rms:.4f}"


def _legacy_sky(sky, b, T: float, sun: dict, scale: float) -> tuple:
    """A PREETHAM texture at T, or a HOSEK_WILKIE one at the T with T's Preetham look; (strength, words)."""
    sky.sun_direction = b.sun_direction
    if sky.sky_type == "PREETHAM":
        sky.turbidity = float(b.sky_turbidity)
        words = f"sky: Preetham Sky Texture at T = {b.sky_turbidity:.3f}, Background strength {b.sky_strength:.3g}"
        return float(b.sky_strength), words, f"Preetham T {b.sky_turbidity:.2f}"
    from ...core.sky import blender_sky as bs
    from ...core.sky.sunlight import BLENDER_RENDER_UNITS_PER_LUX

    t_hw, clamped = bs.hosek_wilkie_turbidity(T, sun["zenith"])
    sky.turbidity, sky.ground_albedo = t_hw, 0.3
    strength = (
        scale * b.sky_illuminance_lux * BLENDER_RENDER_UNITS_PER_LUX / bs.hosek_wilkie_irradiance(t_hw, sun["zenith"])
    )
    words = (
        f"sky: Hosek / Wilkie Sky Texture at T = {t_hw:.3f} (the look of Preetham's T = {T:.3f}"
        + (", clamped to its 1-10" if clamped else "")
        + f"), Background strength {strength:.3g}"
    )
    return strength, words, f"Hosek / Wilkie T {t_hw:.2f}"


def _sky_densities(scene, T: float, sun: dict):
    """:func:`_densities` of the preferences' physical sky (the fit to the photo's sky), or None for the
    Preetham and Hosek / Wilkie textures."""
    sky_type = sky_texture_choice()
    if sky_type in ("PREETHAM", "HOSEK_WILKIE"):
        return None
    from .estimate import sky_profile

    return _densities(sky_type, T, sun, sky_profile(scene.kasumi, T, math.degrees(sun["zenith"])))


def _sky_world(scene, b, T: float, sun: dict, scale: float, densities) -> tuple:
    """Create or update the "Kasumi Sky" world (Sky Texture -> Background -> output) with the preferences'
    sky (:func:`sky_texture_choice`); make it the scene's world, keeping the artist's world with a fake user.
    Returns (what changed, a few words for the status line)."""
    changes = []
    world = bpy.data.worlds.get(WORLD_NAME)
    if world is None:
        world = bpy.data.worlds.new(WORLD_NAME)
        if not compat.IS50:
            world.use_nodes = True  # 5.x worlds always have nodes (use_nodes is deprecated there)
        for n in list(world.node_tree.nodes):  # Blender's default Background + output
            world.node_tree.nodes.remove(n)
        changes.append(f"world {WORLD_NAME!r} created")
    nt = world.node_tree
    sky = compat.node(nt, "ShaderNodeTexSky", _SKY, (-400.0, 0.0))
    bg = compat.node(nt, "ShaderNodeBackground", _BACKGROUND, (-150.0, 0.0))
    out = compat.node(nt, "ShaderNodeOutputWorld", _OUTPUT, (100.0, 0.0))
    sky.sky_type = sky_texture_choice()
    if sky.sky_type in ("PREETHAM", "HOSEK_WILKIE"):
        strength, words, status = _legacy_sky(sky, b, T, sun, scale)
    else:
        strength, words, status = _physical_sky(sky, b, T, sun, scale, densities)
    bg.inputs["Strength"].default_value = float(strength)
    compat.link(nt, sky.outputs["Color"], bg.inputs["Color"])
    compat.link(nt, bg.outputs["Background"], out.inputs["Surface"])
    out.is_active_output = True
    changes.append(words)
    previous = scene.world
    if previous is not world:
        if previous is not None:
            previous.use_fake_user = True
            changes.append(f"scene world {previous.name!r} -> {WORLD_NAME!r} ({previous.name!r} kept, fake user)")
        else:
            changes.append(f"scene world set to {WORLD_NAME!r}")
        scene.world = world
    return changes, status


def _luminance_image(image, max_width: int = 1024):
    """(H, W) float64 Rec.709 luminance of an image's scene-linear pixels, row 0 at the top, block-averaged
    to at most ``max_width`` columns (an 8k HDRI would otherwise cost gigabytes in float64)."""
    import numpy as np

    w, h = image.size
    buf = np.empty(w * h * image.channels, dtype=np.float32)
    image.pixels.foreach_get(buf)
    rgb = buf.reshape(h, w, image.channels)[::-1, :, :3]
    del buf
    if not image.is_float and not image.colorspace_settings.is_data:  # 8-bit pixels come sRGB-encoded
        rgb = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.linalg.inv(np.array(compat.working_space_matrix(), dtype=np.float64))  # working space -> Rec.709
    lum = rgb @ (m.T @ np.array([0.2126, 0.7152, 0.0722])).astype(np.float32)
    k = max(1, -(-w // max_width))
    if k > 1:  # k x k blocks (a multiple of k rows and columns; the rest is a few pixels at the nadir/edge)
        hh, ww = (h // k) * k, (w // k) * k
        lum = lum[:hh, :ww].reshape(hh // k, k, ww // k, k).mean(axis=(1, 3))
    return lum.astype(np.float64)


def _hdri_strength(env) -> tuple:
    """(Background strength, note) of the Background node the Environment Texture feeds."""
    for lk in env.outputs["Color"].links:
        node = lk.to_node
        if node.bl_idname == "ShaderNodeBackground" and not node.inputs["Strength"].is_linked:
            return float(node.inputs["Strength"].default_value), ""
    return 1.0, "the HDRI reaches the output through other nodes: taken at strength 1"


def _hdri_irradiance(env, mapping, sun) -> dict:
    """The HDRI world's luminous irradiance on a horizontal plane (render units): ``sky`` (away from the sun),
    ``sun`` (within :data:`HDRI_SUN_CONE_DEG` of it), ``north`` (degrees) and ``note``."""
    from ...core.errors import KasumiInputError
    from ...core.sky.sunlight import equirect_horizontal_irradiance
    from .sky_sources import mapping_north

    img = env.image
    if img is None or img.size[0] < 8 or img.size[1] < 4:
        raise KasumiInputError(f"world Environment Texture {env.name!r} has no image to measure")
    if env.projection != "EQUIRECTANGULAR":
        raise KasumiInputError(
            f"world Environment Texture {env.name!r} is a {env.projection.lower()} map; "
            "Kasumi measures equirectangular panoramas"
        )
    north = mapping_north(mapping)  # a tilted or scaled sky is refused in one line
    lum = _luminance_image(img)
    strength, note = _hdri_strength(env)
    total, near = equirect_horizontal_irradiance(
        lum * strength, math.radians(north), (sun["zenith"], sun["world_az"]), math.radians(HDRI_SUN_CONE_DEG)
    )
    return {"sky": total - near, "sun": near, "north": north, "note": note}


def _match_hdri(scene, env, e: dict, sun: dict, b) -> tuple:
    """Lamp strength against the HDRI world (kept as it is; ``e``: its :func:`_hdri_irradiance`); returns
    (strength, notes)."""
    from ...core.sky.sunlight import lamp_strength_for_sky

    y_c = 0.2126 * b.lamp_colour[0] + 0.7152 * b.lamp_colour[1] + 0.0722 * b.lamp_colour[2]
    # the HDRI's own sun pixels count as sun: the lamp makes up the rest of the model's ratio
    wanted = lamp_strength_for_sky(b.ratio, sun["zenith"], e["sky"], y_c)
    have = e["sun"] / (y_c * math.cos(sun["zenith"]))
    strength = max(wanted - have, 0.0)
    notes = [
        f"kept the world {scene.world.name!r} (Environment Texture {env.name!r}, north offset "
        f"{e['north']:.1f}°): its sky gives {e['sky']:.4g} on a horizontal plane"
    ]
    if have > 0.05 * wanted:
        notes.append(
            f"its own sun disc gives {100 * have / wanted:.0f}% of the model's sun"
            + ("; the lamp adds the rest" if strength > 0 else "; the lamp is off (0 W/m²)")
        )
    if e["note"]:
        notes.append(e["note"])
    return strength, notes


def plate_exposure(scene) -> tuple:
    """(factor on lamp and sky, note): the background photo's EXIF exposure (time, f-number, ISO) puts the CG
    at the plate's brightness (:func:`core.sky.sunlight.plate_light_scale`); (None, why not) without it."""
    from ...core.io.exif import read_exif
    from ...core.sky.sunlight import plate_light_scale

    path = compat.background_photo(scene)
    if not path:
        return None, "exposure left alone: no background photo to match"
    ext = path.rsplit(".", 1)[-1].lower()
    if ext in ("exr", "hdr"):
        return None, "exposure left alone: an HDR background photo has no absolute scale Kasumi can read"
    tags = read_exif(path)
    t, n, iso = tags.get("exposure_time"), tags.get("f_number"), tags.get("iso")
    if not (t and n and iso):
        return None, (
            "exposure left alone: the background photo's EXIF lacks "
            + ", ".join(k for k, v in (("exposure time", t), ("f-number", n), ("ISO", iso)) if not v)
        )
    k = plate_light_scale(float(t), float(n), float(iso))
    shutter = f"1/{1 / float(t):.0f} s" if float(t) < 1 else f"{float(t):g} s"
    return (
        k,
        f"exposure matched to the background photo ({shutter}, f/{float(n):g}, ISO {float(iso):g}): "
        f"lamp and sky × {k:.3g}",
    )


def match_lighting(scene) -> dict:
    """Match the scene's lighting to the model's sun and sky; returns ``changes``, ``notes`` and ``summary``.

    Raises
    ------
    KasumiError
        With a one-line reason, before anything changed.
    """
    return compat.run_steps(match_lighting_steps(scene))


def match_lighting_steps(scene):
    """:func:`match_lighting` as a generator of ``(fraction, message)`` (``addon.sky.jobs.SteppedJob``): the
    sun, the model, the HDRI's light or the sky texture's fit before its last yield, the lamp and the world
    after it (a cancel changes nothing)."""
    from ...core.sky.sunlight import blender_lighting
    from ..compositor import wiring
    from . import sky_sources
    from .jobs import refuse_linked

    refuse_linked(scene, "the lighting")  # before any lamp or world is made: nothing left orphaned
    _existing_lamp()
    owner, prop = wiring.turbidity_owner(scene)
    T = float(getattr(owner, prop))
    sun = resolve_sun(scene)
    sun["world_az"] = sun["azimuth"] + sun["north"]
    b = blender_lighting(T, sun["zenith"], sun["azimuth"], sun["north"])  # refuses an invalid model first
    found = (
        sky_sources.world_environment(scene.world)
        if scene.world is not None and scene.world.name != WORLD_NAME
        else None
    )
    notes = [
        f"T = {T:.3f} ({'estimated' if scene.kasumi.estimated else 'set in the sidebar'}); sun at zenith "
        f"{math.degrees(sun['zenith']):.2f}°, azimuth {math.degrees(sun['azimuth']) % 360:.2f}° from "
        f"{sun['source']}"
        + (
            f", scene north from {sun['north_source']} ({math.degrees(sun['north']):.1f}°)"
            if sun["north_source"]
            else ""
        )
    ]
    sky_status = ""
    yield 0.2, "measuring the world's light" if found is not None else "fitting the sky texture"
    e = _hdri_irradiance(found[0], found[1], sun) if found is not None else None
    densities = _sky_densities(scene, T, sun) if found is None else None
    yield 0.8, "lighting the scene"
    if found is not None:
        assert e is not None
        strength, hdri_notes = _match_hdri(scene, found[0], e, sun, b)
        notes += hdri_notes
        world_changes = []
        notes.append("exposure: your HDRI world's brightness is kept (the lamp is set against it)")
    else:
        scale, exposure_note = plate_exposure(scene)
        notes.append(exposure_note)
        if scale is not None:
            b = dataclasses.replace(b, lamp_strength=b.lamp_strength * scale, sky_strength=b.sky_strength * scale)
        world_changes, sky_status = _sky_world(scene, b, T, sun, 1.0 if scale is None else scale, densities)
        strength = b.lamp_strength
        if b.sky_turbidity != T and sky_texture_choice() == "PREETHAM":
            notes.append(
                f"Blender's Sky Texture stops at T = {b.sky_turbidity:g}: the sky is T = "
                f"{b.sky_turbidity:g} at the model's brightness for T = {T:.3f}"
            )
    changes = _lamp(scene, b.sun_direction, strength, b.lamp_colour, b.lamp_angle) + world_changes
    notes.append(f"sun/sky illuminance on a horizontal white plane: {b.ratio:.3f} (Preetham at T = {T:.3f})")
    summary = (
        f"Sun {strength:.3g} W/m² at {math.degrees(sun['zenith']):.1f}°/"
        f"{math.degrees(sun['azimuth']) % 360:.1f}°, "
        f"{'HDRI world kept' if found is not None else WORLD_NAME}; sun/sky {b.ratio:.2f}"
        + (f"; {sky_status}" if found is None else "")
    )
    scene.kasumi.lighting_status = summary
    return {"changes": changes, "notes": notes, "summary": summary, "strength": strength, "lighting": b}


class KASUMI_OT_match_lighting(SteppedJobOperator, bpy.types.Operator):
    """Light the scene with the sun and sky Kasumi measured: a Sun lamp along the estimated sun with the
    strength and color the atmosphere at T transmits, and a sky matched to T (Blender's physical sky, or the
    Sky Texture of the preferences; or your HDRI world kept), so that the sun/sky ratio on a horizontal white
    plane is the sky model's; reports what it changed (Esc cancels and changes nothing)"""

    bl_idname = "kasumi.match_lighting"
    bl_label = "Match the Lighting"
    bl_description = (
        "Light the scene with the measured sun and sky: a Sun lamp along the estimated sun and a sky matched "
        "to T, at the model's sun/sky ratio"
    )
    bl_options = {"REGISTER", "UNDO"}

    job_title = "matching the lighting"
    job_failure = "match the lighting failed"
    cancelled_report = "match the lighting cancelled; nothing changed"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "kasumi")

    job_steps = staticmethod(match_lighting_steps)

    def job_finished(self, context, result):
        self.report(
            {"INFO"},
            "Matched the lighting. Changed: " + "; ".join(result["changes"]) + ". " + "; ".join(result["notes"]),
        )
        return {"FINISHED"}


def lighting_job(scene) -> SteppedJob:
    """Match the Lighting of ``scene`` as a :class:`addon.sky.jobs.SteppedJob` (a cancel before its last step
    changes nothing)."""
    return KASUMI_OT_match_lighting.stepped_job(scene)


CLASSES = (KASUMI_OT_match_lighting,)
