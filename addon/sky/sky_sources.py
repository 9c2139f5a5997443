"""
Where Estimate Turbidity reads the sky
======================================

``scene.kasumi.sky_source`` picks one reader from :data:`READERS`; each
returns the image file and the ``core.estimation.EstimateOptions`` fields for
it (the sidebar's sun, sampling and decoding settings plus what the source
fixes):

- ``PHOTO``: the Sky Photo file with the Sky Photo panel's geometry; a
  perspective photo's focal length, sensor width, tilt, roll and heading come
  from the scene camera while *From Scene Camera* is on (the default), else
  from the panel.
- ``WORLD``: the Environment Texture of the scene's world, read as an
  equirectangular panorama in Blender's own layout; a Mapping node's Z
  rotation becomes the north offset
  (:func:`core.fisheye.equirect.north_offset_of_mapping`), so the sun Kasumi
  reports is where that world lights the scene from.
- ``BACKGROUND``: the background photo (or the camera's own background
  image), as a perspective photo taken by the scene camera: its focal length,
  sensor fit, tilt, roll and heading (:func:`core.compositing.camera_view.
  perspective_pose`), or the panel's values with *From Scene Camera* off. The
  photo is assumed to fill the camera frame.

Every image is read where Blender keeps it: a packed image from its packed
data (copied to a temporary file that :func:`discard` removes once the
estimate is done), a linked one relative to its library. Only the options
that apply to the projection are passed on (:func:`applicable`), so the
core's :func:`core.options.check_projection` never meets one the panel hides.
Every refusal is a one-line :class:`core.errors.KasumiInputError`.

Public: :data:`READERS`, :func:`estimate_inputs`, :func:`estimate_options_kwargs` (``scene.kasumi`` ->
``EstimateOptions`` fields), :func:`applicable`, :func:`image_file`, :func:`discard`,
:func:`world_environment`, :func:`mapping_north`.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile

import bpy

from ...core import options as _options
from ...core.errors import KasumiInputError
from ..compat import abspath
from ..compositor.view_maps import camera_view

__all__ = [
    "READERS",
    "applicable",
    "discard",
    "estimate_inputs",
    "estimate_options_kwargs",
    "image_file",
    "mapping_north",
    "world_environment",
]

_PACKED_PREFIX = "kasumi_packed_"
"""Temporary folders holding a packed image's bytes while an estimate reads them."""

_EXTENSIONS = {"OPEN_EXR": ".exr", "HDR": ".hdr", "PNG": ".png", "JPEG": ".jpg", "TIFF": ".tif", "TARGA": ".tga"}
"""File type of a packed image without a file name extension, from its ``file_format``."""

_LEVEL_TOL = 1e-4
"""Radians / units: a Mapping within this of level, unscaled and unmoved counts as such."""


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
        from ...core.options import compose_iso_time

        kw["time"] = compose_iso_time(settings.date, settings.time, settings.utc_offset_h)
        kw["elevation_m"] = float(settings.site_elevation_m)
    if settings.samples >= 50:  # a .blend of 0.1.0 may hold 0 ("the core's default")
        kw["samples"] = int(settings.samples)
    kw["max_pixels"] = int(settings.max_pixels)
    kw["seed"] = int(settings.seed)
    kw["sky_model"] = settings.sky_model  # generated from the schema (_complete_from_schema)
    kw["ground_albedo"] = float(settings.ground_albedo)
    if diagnostics:
        kw["diagnostics"] = diagnostics
    return kw


def applicable(kw: dict) -> dict:
    """``kw`` without the options of another projection (the panel hides them: they are not passed on)."""
    projection = kw.get("projection") or _options.option("projection").default
    only = {o.key: o.projections for o in _options.OPTIONS if o.projections}
    return {k: v for k, v in kw.items() if k not in only or projection in only[k]}


def perspective_options(scene) -> dict:
    """Focal length, sensor width, tilt, roll and heading of a perspective photo: the scene camera's
    (*From Scene Camera*, the default) or the panel's."""
    from ...core.compositing.camera_view import perspective_pose

    st = scene.kasumi
    if st.perspective_from_camera:
        return perspective_pose(camera_view(scene))  # no camera, an orthographic one, a shifted lens: refused
    return {
        "focal_length_mm": float(st.focal_length_mm),
        "sensor_width_mm": float(st.sensor_width_mm),
        "tilt_deg": float(st.tilt_deg),
        "roll_deg": float(st.roll_deg),
        "north_offset_deg": float(st.north_offset_deg),
    }


def _packed_copy(img) -> str:
    """A temporary file holding a packed image's bytes (removed by :func:`discard`)."""
    ext = os.path.splitext(bpy.path.basename(img.filepath) or "")[1] or _EXTENSIONS.get(img.file_format, ".png")
    folder = tempfile.mkdtemp(prefix=_PACKED_PREFIX)
    path = os.path.join(folder, bpy.path.clean_name(os.path.splitext(img.name)[0]) + ext.lower())
    with open(path, "wb") as f:
        f.write(bytes(img.packed_file.data))
    return path


def image_file(img, what: str) -> str:
    """The file to read of Image ``img``: its packed data (a temporary copy), else its file (relative to
    its library when linked); a missing file is refused naming ``what``."""
    if img.packed_file is not None:
        return _packed_copy(img)
    path = abspath(bpy.path.abspath(img.filepath, library=img.library)) if img.filepath else ""
    if img.source != "FILE" or not path:
        raise KasumiInputError(f"{what} {img.name!r} is not an image file; choose a photo file")
    if not os.path.isfile(path):
        raise KasumiInputError(
            f"{path}: {what} not found (File > External Data > Find Missing Files searches a folder for it)"
        )
    return path


def discard(path: str) -> None:
    """Remove ``path``'s temporary folder when it is a packed image's copy (:func:`image_file`); else nothing."""
    folder = os.path.dirname(path or "")
    if os.path.basename(folder).startswith(_PACKED_PREFIX) and os.path.dirname(folder) == tempfile.gettempdir():
        shutil.rmtree(folder, ignore_errors=True)


def _photo(scene, diagnostics):
    st = scene.kasumi
    if st.sky_image is None and not st.sky_path:
        raise KasumiInputError(
            "no sky photo: choose one in the Kasumi panel (Sky Photo), or set Sky From to "
            "World HDRI or Background Photo"
        )
    kw = estimate_options_kwargs(st, diagnostics)
    if st.projection == "perspective":
        kw.update(perspective_options(scene))
    if st.sky_image is not None:
        return image_file(st.sky_image, "sky photo"), applicable(kw)
    sky = abspath(st.sky_path)  # a file of an older Kasumi, not converted yet
    if not os.path.isfile(sky):
        raise KasumiInputError(f"{sky}: sky photo not found")
    return sky, applicable(kw)


def _linked_from(socket):
    return socket.links[0].from_node if socket.is_linked else None


def _active_output(tree):
    outs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"]
    return next((n for n in outs if n.is_active_output), outs[0] if outs else None)


def world_environment(world):
    """(Environment Texture node, Mapping node or None) feeding the world's active output; None if none.

    Follows the links upstream from the output's Surface input, so an unused
    texture elsewhere in the tree is not taken for the sky.
    """
    tree = getattr(world, "node_tree", None) if world is not None else None
    out = _active_output(tree) if tree is not None else None
    if out is None:
        return None
    todo, seen = [out], set()
    while todo:
        node = todo.pop()
        if node.name in seen:
            continue
        seen.add(node.name)
        if node.bl_idname == "ShaderNodeTexEnvironment":
            mapping = _linked_from(node.inputs["Vector"])
            return node, mapping if getattr(mapping, "bl_idname", "") == "ShaderNodeMapping" else None
        todo.extend(_linked_from(s) for s in node.inputs if s.is_linked)
    return None


def mapping_north(mapping) -> float:
    """North offset (degrees) of the world's Mapping node; a tilt, scale or shift of the sky is refused."""
    if mapping is None:
        return 0.0
    rot = mapping.inputs["Rotation"]
    if rot.is_linked:
        raise KasumiInputError(
            f"world Mapping node {mapping.name!r}: its Rotation is linked; Kasumi needs a "
            "plain value to know where north is"
        )
    rx, ry, rz = (float(v) for v in rot.default_value)
    if abs(rx) > _LEVEL_TOL or abs(ry) > _LEVEL_TOL:
        raise KasumiInputError(
            f"world Mapping node {mapping.name!r} tilts the sky (X {math.degrees(rx):.2f}°, "
            f"Y {math.degrees(ry):.2f}°); Kasumi needs a level horizon: set X and Y to 0"
        )
    if mapping.vector_type in ("POINT", "TEXTURE"):
        sc = [float(v) for v in mapping.inputs["Scale"].default_value]
        loc = [float(v) for v in mapping.inputs["Location"].default_value]
        if any(abs(v - 1.0) > _LEVEL_TOL for v in sc) or any(abs(v) > _LEVEL_TOL for v in loc):
            raise KasumiInputError(
                f"world Mapping node {mapping.name!r} scales or moves the sky; Kasumi reads "
                "only a Z rotation: set Location to 0 and Scale to 1"
            )
    from ...core.fisheye.equirect import north_offset_of_mapping

    return north_offset_of_mapping(rz, mapping.vector_type)


def _world(scene, diagnostics):
    found = world_environment(scene.world)
    if found is None:
        raise KasumiInputError(
            f"the world of scene {scene.name!r} has no Environment Texture feeding its output; "
            "add one with an HDRI, or set Sky From to Sky Photo"
        )
    env, mapping = found
    img = env.image
    if img is None:
        raise KasumiInputError(f"world Environment Texture {env.name!r} has no image; open an HDRI in it")
    if env.projection != "EQUIRECTANGULAR":
        raise KasumiInputError(
            f"world Environment Texture {env.name!r} is a {env.projection.lower()} map; "
            "Kasumi reads equirectangular panoramas"
        )
    kw = estimate_options_kwargs(scene.kasumi, diagnostics)
    for key in ("center", "radius"):  # a fisheye's; the sun pixel (if given) is a pixel of this HDRI
        kw.pop(key, None)
    kw.update(
        projection="equirectangular",
        north_offset_deg=mapping_north(mapping),
        mirror=False,
        linear=bool(img.colorspace_settings.is_data) or kw.get("linear", False),
    )
    kw = applicable(kw)  # (checked before the HDRI is copied out of the .blend)
    return image_file(img, f"world Environment Texture {env.name!r} image"), kw


def background_image(scene):
    """The background photo's Image datablock: the sidebar's, else the scene camera's first shown background
    image (Camera properties > Background Images); None when there is none."""
    st = scene.kasumi
    if st.background_image is not None:
        return st.background_image
    data = getattr(scene.camera, "data", None)
    for bg in getattr(data, "background_images", ()):
        img = getattr(bg, "image", None)
        if bg.show_background_image and bg.source == "IMAGE" and img is not None:
            return img
    return None


def _background(scene, diagnostics):
    pose = perspective_options(scene)  # the camera's: no camera, an orthographic one, a shifted lens refused first
    img = background_image(scene)
    legacy = abspath(scene.kasumi.background_path) if img is None else ""  # a file of an older Kasumi
    if img is None and not legacy:
        raise KasumiInputError(
            "no background photo: choose one in Aerial Perspective (or give the camera a "
            "background image), or set Sky From to Sky Photo"
        )
    if img is None and not os.path.isfile(legacy):
        raise KasumiInputError(f"{legacy}: background photo not found")
    kw = estimate_options_kwargs(scene.kasumi, diagnostics)
    kw.update(projection="perspective", mirror=False, **pose)
    kw = applicable(kw)  # a fisheye's field of view and circle do not apply: the camera fixes them
    return (image_file(img, "background photo") if img is not None else legacy), kw


READERS = {"photo": _photo, "world": _world, "background": _background}
"""``scene.kasumi.sky_source`` -> reader(scene, diagnostics path or None) -> (image path, options)."""


def estimate_inputs(scene, diagnostics: str | None = None) -> tuple[str, dict]:
    """(image path, ``EstimateOptions`` keyword arguments) of the scene's chosen sky source."""
    return READERS[scene.kasumi.sky_source](scene, diagnostics)
