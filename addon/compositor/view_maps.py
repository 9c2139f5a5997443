"""
Per-camera inputs of the node group, prepared where nodes cannot
================================================================

What the group needs besides the render depends only on the camera and the
photos, never on T, so it is prepared here and re-prepared only when one of
those changes (a moving camera: every frame):

- **Kasumi View** (Non-Color float image): R = ray length per unit of planar
  depth (the camera's intrinsics), G = zenith angle of each pixel's ray
  (clamped just above the horizon as the core clamps it), B = zenith angle of
  the airlight reference (Eq. 4's theta_b).
- **Kasumi Sky Reference** (working space): the clear-sky colour I_inf^b
  the core finds above the skyline of the background photo (per column) or
  in the fisheye sky photo (at each pixel's azimuth).
- **Kasumi Plate** (working space): the background photo decoded and
  resized exactly as ``kasumi composite`` does it.

Colours are converted from the core's linear Rec.709 to the scene-linear
working space (Blender 5.x: Rec.709, Rec.2020 or ACEScg) before upload:
Blender takes a generated float image as scene-linear whatever its tag.

The images are packed into the .blend when it is saved (lossless 32-bit
ZIP EXR; :func:`pack`), so a file renders the same in a Blender without Kasumi.
Nothing stored is trusted after a reload or an undo: each image carries the
key of what it was made from (:func:`key_parts`: the camera, its projection
and the inputs) and a fingerprint of its pixels; :func:`state` compares both
with the scene as it is now (the evaluated camera), and
:mod:`addon.compositor.handlers` rebuilds or refuses before a render.

Public: :func:`camera_view_dict`, :func:`camera_view`, :func:`evaluated_camera`,
:func:`maps_key`, :func:`key_parts`, :func:`stored_key`, :func:`state`,
:func:`intact`, :func:`forget_verified`, :func:`prepare`, :func:`prepare_steps`, :func:`pack`,
:func:`image_names`, :func:`read_photo`.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time

import bpy

from ...core.errors import KasumiInputError
from .. import compat
from ..compat import abspath

__all__ = [
    "camera_view",
    "camera_view_dict",
    "evaluated_camera",
    "forget_verified",
    "image_names",
    "intact",
    "key_parts",
    "maps_key",
    "max_pixels",
    "pack",
    "prepare",
    "prepare_steps",
    "read_photo",
    "sky_options",
    "state",
    "stored_key",
]


def evaluated_camera(scene):
    """The scene camera as the depsgraph evaluated it: an object's world matrix is not stored in the file,
    so the unevaluated camera of a fresh load, an undo or a script's edit has an identity or stale matrix."""
    cam = scene.camera
    if cam is None or threading.current_thread() is not threading.main_thread():
        return cam  # a render thread (F12 in the interface): the interface evaluated the camera already
    try:
        layer = bpy.context.view_layer
        if bpy.context.scene != scene or layer is None:
            layer = next((vl for vl in scene.view_layers if vl.use), scene.view_layers[0])
            depsgraph = layer.depsgraph
            depsgraph.update()
        else:
            depsgraph = bpy.context.evaluated_depsgraph_get()
        return cam.evaluated_get(depsgraph)
    except (RuntimeError, ReferenceError, AttributeError, IndexError):
        return cam


def camera_view_dict(scene, camera=None) -> dict:
    """The ``CameraView`` JSON of the scene camera (the ``--view`` file of ``kasumi composite``).

    ``camera``: an (evaluated) camera object; default the evaluated ``scene.camera``.
    """
    cam = camera or evaluated_camera(scene)
    if cam is None or cam.type != "CAMERA":
        raise KasumiInputError(f"scene {scene.name!r} has no camera; add one and make it the scene camera")
    data = cam.data
    if data.type != "PERSP":
        raise KasumiInputError(f"camera {cam.name!r} is {data.type.lower()}; Kasumi needs a perspective camera")
    w, h = compat.resolution(scene)
    return {
        "width": w,
        "height": h,
        "focal_mm": float(data.lens),
        "sensor_width_mm": float(data.sensor_width),
        "sensor_height_mm": float(data.sensor_height),
        "sensor_fit": data.sensor_fit,
        "shift_x": float(data.shift_x),
        "shift_y": float(data.shift_y),
        "matrix_world": [[float(v) for v in row] for row in cam.matrix_world],
        "unit_scale": float(scene.unit_settings.scale_length or 1.0),
    }


def camera_view(scene, camera=None):
    """``core.compositing.CameraView`` of the scene camera."""
    from ...core.compositing import CameraView

    return CameraView(**camera_view_dict(scene, camera))


MAP_KINDS = ("View", "Sky Reference", "Plate", "Reference Zenith")
"""The prepared images of a scene (the last only as one row, Blender 5.x, airlight from the background)."""

REDUCTION = 4
"""The View map holds one sample per 4 x 4 pixels, scaled up bilinearly in the compositor."""

REDUCE_FROM = (1024, 512)
"""Renders at least this wide and high get the reduced View map: there the bilinear interpolation and
its clamped first and last half-sample change Gamma by under 2e-4 (a 64-pixel-wide render: 4e-3)."""


ROWS_FROM = (5, 1, 0)
"""One-row maps from Blender 5.1 on (tested on 5.3): 5.0.1 rendered the frame up to 0.6 off at 1286 of
921600 pixels with them (airlight from the background, 1280x720), so 5.0 keeps them at full size."""

PADDED_4X = ((4, 2), (4, 4), (4, 5))
"""Blender 4.x series whose Scale node was measured (pip bpy 4.2.0, 4.4.0 and 4.5.15): a map padded with one
sample beyond the frame on every side and scaled by a constant factor (Relative) about the frame's centre
renders exactly (bilinear between real samples, no fade at the edge). 4.3.0 clamps the first two pixels at
its left and bottom edges instead (the padding unread there), so 4.3 keeps full-size maps."""

CORNER_SAMPLES = ((4, 2),)
"""Series whose Scale node puts sample j of a map scaled by s at pixel j s (4.2); later ones put it at
(j + 0.5) s - 0.5, as 5.x's Stretch does."""

PAD_4X_FROM = 2560 * 1440
"""Blender 4.x pads and reduces its maps from this many pixels up (1440p, 4K, 8K), where full-size float maps
cost memory (8K: 2.4 GB and 440 MB of .blend); below, the maps stay at the render's size, since 4.5's Scale
nodes cost per frame (1080p, airlight from the background: +0.29 s with full-size maps, +0.62 s padded)."""


def map_layout(w: int, h: int, source: str) -> dict:
    """Sizes of the maps for a w x h render: ``view`` (width, height of the samples inside the frame),
    ``row`` (True: the Sky Reference and Reference Zenith are one row of per-column values), ``pad``
    (samples stored beyond the frame on each side), ``scale`` (the View map's scale factor; None: stored
    at the render's size) and ``corner`` (:data:`CORNER_SAMPLES`).

    Blender 5.x scales its maps to the render (Scale node, Render Size,
    Stretch, Extend: sample j of n lies at pixel (j + 0.5) W / n - 0.5, for
    even n). 4.x's Stretch fades to zero at the frame's edge, so a 4.x map
    (:data:`PADDED_4X`, from :data:`PAD_4X_FROM` pixels; w and h multiples
    of 4) holds one sample more on every side and is scaled by a constant
    factor about the centre; its per-column sky reference is then a map of
    the same layout (the columns interpolated at the samples: the reference
    is box-smoothed over 5+ columns), not a row. A photo's per-column sky reference is
    exact as a row; a sky photo's reference is looked up by the nearest
    azimuth bin per pixel (steps, not smooth), so it stays full size; the
    plate is the plate.
    """
    big = w >= REDUCE_FROM[0] and h >= REDUCE_FROM[1]
    full = {"view": (w, h), "row": False, "pad": 0, "scale": None, "corner": False}
    if not compat.IS50:
        series = tuple(bpy.app.version[:2])
        if series not in PADDED_4X or w * h < PAD_4X_FROM or w % REDUCTION or h % REDUCTION:
            return full
        corner = series in CORNER_SAMPLES
        return {"view": (w // REDUCTION, h // REDUCTION), "row": False, "pad": 1, "scale": REDUCTION, "corner": corner}
    row = bpy.app.version >= ROWS_FROM and source == "background" and w % 2 == 0
    if not (big and (row or source != "background")):
        return {**full, "row": row}
    even = [2 * -(-n // (2 * REDUCTION)) for n in (w, h)]
    return {**full, "view": (even[0], even[1]), "row": row, "scale": REDUCTION}


def sample_positions(w: int, h: int, lw: int, lh: int, pad: int = 0, corner: bool = False):
    """(columns, rows): the pixel coordinates (0 = first pixel's centre) of an lw x lh map's samples, with
    ``pad`` more beyond each edge (:func:`map_layout`)."""
    import numpy as np

    return tuple(
        (j * (full / n)) if corner else (j + 0.5) * (full / n) - 0.5
        for full, n in ((w, lw), (h, lh))
        for j in (np.arange(-pad, n + pad, dtype=np.float64),)
    )


def at_columns(values, at, width: int):
    """Per-column values (1, W[, C]) at a reduced map's sample columns (``at``: :func:`sample_positions`;
    linear between columns, the edge value beyond), as (1, n[, C]); ``values`` as they are at full size (or a
    scalar, which has no columns)."""
    import numpy as np

    v = np.asarray(values, dtype=np.float32)
    if at is None or v.ndim < 2 or v.shape[1] != width:
        return v
    cols, x = np.asarray(at[0], dtype=np.float64), np.arange(width, dtype=np.float64)
    if v.ndim == 2:
        return np.interp(cols, x, v[0]).astype(np.float32)[None, :]
    return np.stack([np.interp(cols, x, v[0, :, c]) for c in range(v.shape[2])], axis=-1).astype(np.float32)[None]


SCALE_PROP = "kasumi_scale"
"""Custom property of a padded Blender 4.x map: the (x, y) factor of its Scale node (Relative)."""


def map_scale(img):
    """The (x, y) factor a padded 4.x map is scaled by (:data:`SCALE_PROP`), or None (render size)."""
    v = img.get(SCALE_PROP) if img is not None else None
    return None if v is None else (float(v[0]), float(v[1]))


def image_names(scene) -> dict:
    """Names of the scene's prepared images (one set per scene)."""
    return {k: f"{compat.NODE_PREFIX}{k} · {scene.name}" for k in MAP_KINDS}


def sky_options(st) -> dict:
    """``sky_options`` of the core's airlight (fisheye settings of the sky photo)."""
    opts = {
        "projection": st.projection,
        "fov_deg": float(st.fov_deg),
        "north_offset_deg": float(st.north_offset_deg),
        "mirror": bool(st.mirror),
    }
    if not st.auto_circle:
        opts.update(cx=float(st.center[0]), cy=float(st.center[1]), radius=float(st.radius))
    return opts


def _file_stamp(path: str):
    try:
        info = os.stat(path)
    except OSError:
        return None
    return [info.st_mtime_ns, info.st_size]


def _camera_part(scene, camera=None) -> dict:
    """Which camera and projection the maps are for (raises for no or a non-perspective camera)."""
    cam = camera or evaluated_camera(scene)
    view = camera_view_dict(scene, cam)
    view.pop("unit_scale")  # the group's Metres per Unit socket follows it (a driver)
    return {
        "camera": getattr(cam, "name", ""),
        "projection": cam.data.type,
        "view": [[round(v, 7) for v in row] for row in view.pop("matrix_world")],
        **view,
    }


def key_parts(scene, camera=None) -> dict:
    """What the maps depend on: ``camera`` (camera, projection, view), ``inputs`` (photos chosen, airlight
    source, working space) and ``stamps`` (modification time and size of each photo; None: missing)."""
    st = scene.kasumi
    bg, sky = compat.background_photo(scene), abspath(st.sky_path)
    inputs = {"background": bg, "airlight_from": st.airlight_from, "space": compat.working_space_name()}
    cam_part = _camera_part(scene, camera)
    if "width" in cam_part:  # padded 4.x maps are not what 5.x scales up: a file opened in another series rebuilds
        layout = map_layout(cam_part["width"], cam_part["height"], st.airlight_from)
        if layout["pad"]:
            inputs["layout"] = {k: layout[k] for k in ("view", "row", "pad", "corner")}
    stamps = {"background": _file_stamp(bg) if bg else None}
    if st.airlight_from == "sky":
        inputs["sky"] = [sky, sky_options(st)]
        stamps["sky"] = _file_stamp(sky) if sky else None
    return {"camera": cam_part, "inputs": inputs, "stamps": stamps}


def maps_key(scene, camera=None) -> str:
    """JSON of everything the prepared images depend on (:func:`key_parts`)."""
    return json.dumps(key_parts(scene, camera), sort_keys=True)


def _fingerprint(img) -> str:
    """A hash of the image's pixels (reading them loads a packed image): a map whose pixels were lost
    (an undo, a generated image regenerated) no longer matches. Made as the stored one was made."""
    import numpy as np

    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    stored = str(img.get("kasumi_sum", ""))
    return _hash(px, legacy=":" not in stored)


def _hash(px, legacy: bool = False) -> str:
    """``sha1:<hex>`` of the float32 pixels, read in place (twice blake2b's speed here: 0.18 against 0.38 s
    for a 1080p RGBA map); ``legacy``: the bare blake2b digest of files saved before."""
    import hashlib

    data = memoryview(px).cast("B")  # no copy of the pixels
    if legacy:
        return hashlib.blake2b(data, digest_size=12).hexdigest()
    return "sha1:" + hashlib.sha1(data).hexdigest()


_verified: set = set()
"""(image pointer, key, fingerprint) of maps whose pixels were checked (or written) in this session:
hashing a 1080p set costs about 0.6 s, so it is done once after a load, an undo or a redo
(:func:`forget_verified`), not before every frame."""


def forget_verified() -> None:
    """Check every map's pixels again before it is next used (after a load, an undo or a redo)."""
    _verified.clear()


def _pixels_match(img) -> bool:
    if str(img.get("kasumi_sum", "")).startswith(_FILE_SUM):  # the photo itself: Blender reloads it
        return img.packed_file is not None or os.path.isfile(abspath(img.filepath))
    mark = (img.as_pointer(), img.get("kasumi_key"), img.get("kasumi_sum"))
    if mark in _verified:
        return True
    if img.get("kasumi_sum") != _fingerprint(img):
        return False
    _verified.add(mark)
    return True


def stored_key(scene):
    """The :func:`key_parts` the scene's View map was made from, or None (no map, or not Kasumi's)."""
    img = bpy.data.images.get(image_names(scene)["View"])
    try:
        return json.loads(img["kasumi_key"]) if img is not None and "kasumi_key" in img else None
    except (TypeError, ValueError):
        return None


def state(scene, camera=None) -> tuple:
    """(``"current"``, None), (``"stale"``, now) or (``"unusable"``, error) of the scene's maps.

    Current: every map was made from the scene as it is (``camera``: the
    evaluated camera) and still holds those pixels. ``now``: the
    :func:`key_parts` of the scene; ``error``: why no key can be made
    (no or a non-perspective camera).
    """
    try:
        now = key_parts(scene, camera)
    except KasumiInputError as exc:
        return "unusable", exc
    key = json.dumps(now, sort_keys=True)
    for img in (bpy.data.images.get(n) for n in image_names(scene).values()):
        if img is None:
            continue
        if img.get("kasumi_key") != key or not _pixels_match(img):
            return "stale", now
    if bpy.data.images.get(image_names(scene)["View"]) is None:
        return "stale", now
    return "current", None


def intact(scene) -> bool:
    """True when every map still holds the pixels it was made with (a missing photo cannot rebuild them)."""
    imgs = [img for img in (bpy.data.images.get(n) for n in image_names(scene).values()) if img is not None]
    return bool(imgs) and all(_pixels_match(img) for img in imgs)


def pack(scene) -> list:
    """Pack the scene's maps into the .blend where their pixels changed since the last pack; returns names.

    A plate that is the photo itself (:func:`plate_file`) goes in as its file;
    each other map as a ZIP-compressed 32-bit float RGB EXR (lossless: the
    reloaded pixels hash the same; about a fifth of Blender's own uncompressed
    RGBA packing of a generated image) and becomes a packed file image.
    """
    done = []
    for img in (bpy.data.images.get(n) for n in image_names(scene).values()):
        if img is None or (img.packed_file is not None and img.get("kasumi_packed") == img.get("kasumi_sum")):
            continue
        if str(img.get("kasumi_sum", "")).startswith(_FILE_SUM):
            img.pack()  # the photo file as it is (a few MB), not a float copy
            img["kasumi_packed"] = img["kasumi_sum"]
        else:
            _pack_exr(img)
        done.append(img.name)
    return done


def _pack_exr(img) -> None:
    import tempfile

    import numpy as np

    from ...core.io.outputs import write_exr

    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    fd, path = tempfile.mkstemp(prefix="kasumi_map_", suffix=".exr")
    os.close(fd)
    try:
        write_exr(path, px.reshape(h, w, 4)[::-1, :, :3])  # alpha is 1 everywhere: Blender restores it
        with open(path, "rb") as fh:
            data = fh.read()
    finally:
        os.remove(path)
    img.pack(data=data, data_len=len(data))
    img.filepath_raw = f"//kasumi_maps/{bpy.path.clean_name(img.name)}.exr"  # where File > Unpack would write
    img.source = "FILE"
    img["kasumi_packed"] = img.get("kasumi_sum", "")


_photo_cache: dict = {}

max_pixels: int | None = None
"""Pixel limit of the photos read here (None: the core's default,
``core.options.MAX_PIXELS_DEFAULT``); addon/batch.py sets its ``--max-pixels``."""


def read_photo(path: str):
    """(rgb, unusable) of a photo, cached by path, modification time, size and pixel limit."""
    from ...core.io.images import read_image

    key = (os.path.getmtime(path), os.path.getsize(path), max_pixels)
    hit = _photo_cache.get(path)
    if hit is None or hit[0] != key:
        img = read_image(path) if max_pixels is None else read_image(path, max_pixels=max_pixels)
        hit = (key, img.rgb, img.saturated | img.invalid)
        if len(_photo_cache) > 4:
            _photo_cache.clear()
        _photo_cache[path] = hit
    return hit[1], hit[2]


def _reference(scene, view, plate):
    """(ref, theta_b) of the airlight source, or None for a constant colour: background (1, W, 3) and
    (1, W), one per column; sky (H, W, 3) and a scalar.

    ``plate``: :func:`_plate`'s fitted background (read and resized once for both uses).
    """
    import numpy as np

    from ...core.compositing.airlight import airlight_reference

    st = scene.kasumi
    if st.airlight_from == "color":
        return None
    if st.airlight_from == "background":
        if plate is None:
            raise KasumiInputError("airlight from the background photo, but none is set; choose one or use a color")
        kw = {"background": plate[0], "background_unusable": plate[1]}
    else:
        sky = abspath(st.sky_path)
        if not sky:
            raise KasumiInputError("airlight from the sky photo, but none is set; choose one or use a color")
        if not os.path.isfile(sky):
            raise KasumiInputError(f"{sky}: sky photo not found")
        rgb, un = read_photo(sky)
        kw = {"sky": rgb, "sky_unusable": un, "sky_options": sky_options(st)}
    ref, theta_b, _notes = airlight_reference(view, st.airlight_from, **kw)
    theta = np.asarray(theta_b, dtype=np.float32)
    if st.airlight_from == "sky":
        return np.asarray(ref, dtype=np.float32), np.float32(theta.flat[0])  # one reference zenith for the whole sky
    return np.asarray(ref, dtype=np.float32), theta


def _upload(name: str, planes, colorspace: str, key: str, scale=None):
    """Write (h, w) planes (top row first; broadcastable) into a float image ``name`` (RGBA, rows bottom-up);
    ``scale``: the (x, y) factor a Blender 4.x Scale node applies to this padded map (``kasumi_scale``)."""
    import numpy as np

    h, w = planes[0].shape
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (w, h) or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    with contextlib.suppress(TypeError):  # an OCIO config without the name: keep Blender's
        img.colorspace_settings.name = colorspace
    rgba = np.empty((h, w, 4), np.float32)
    rgba[..., 3] = 1.0
    for c, p in enumerate(planes):
        rgba[..., c] = p[::-1]
    flat = rgba.reshape(-1)
    img.pixels.foreach_set(flat)
    img.update()
    img["kasumi_key"] = key
    if scale is not None:
        img[SCALE_PROP] = [float(v) for v in scale]
    elif SCALE_PROP in img:
        del img[SCALE_PROP]
    img["kasumi_sum"] = _hash(flat)  # foreach_set copies the float32 values exactly
    del rgba, flat
    _verified.add((img.as_pointer(), key, img["kasumi_sum"]))
    img["kasumi_built"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    return img


def _colour_planes(rgb, m) -> list:
    """The three working-space planes of linear Rec.709 ``rgb`` (..., 3): views when ``m`` is the identity."""
    import numpy as np

    if np.array_equal(m, np.eye(3, dtype=np.float32)):
        return [rgb[..., c] for c in range(3)]
    return [rgb[..., 0] * m[c, 0] + rgb[..., 1] * m[c, 1] + rgb[..., 2] * m[c, 2] for c in range(3)]  # no matmul:
    # numpy 1.26's (H, W, 3) @ (3,) is 40x slower than these plane sums


def _view_planes(view, layout, ref) -> list:
    """R = ray length factor, G = view zenith, B = reference zenith at the View map's samples."""
    import numpy as np

    from ...core.compositing.airlight import cached_view_zenith
    from ...core.compositing.camera_view import ray_length_factor, view_zenith
    from ...core.sky.preetham import HORIZON_CLAMP

    lw, lh = layout["view"]
    full = (lw, lh) == (view.width, view.height) and not layout["pad"]
    at = None if full else sample_positions(view.width, view.height, lw, lh, layout["pad"], layout["corner"])
    if at is None:  # the airlight's own (cached) zenith at full size
        zen = np.minimum(cached_view_zenith(view), np.float32(HORIZON_CLAMP))
    else:
        zen = view_zenith(view, np.float32, at=at)
        np.minimum(zen, np.float32(HORIZON_CLAMP), out=zen)
    if ref is None or layout["row"]:
        theta_b = zen  # colour: unused; background: the Reference Zenith row
    else:
        theta_b = np.minimum(at_columns(ref[1], at, view.width), np.float32(HORIZON_CLAMP))
        theta_b = np.broadcast_to(theta_b, zen.shape)
    return [ray_length_factor(view, at=at), zen, theta_b]


PLATE_FILE_TYPES = (".png", ".jpg", ".jpeg")
"""Photos Blender decodes as the core does (measured on 4.5 and 5.3: 8- and 16-bit PNG, JPEG within
2.4e-5): at the render's size the Plate is the photo itself, a file image (packed on save), not a float
copy (an 8K float copy: 530 MB in memory and about 300 MB in the .blend)."""

_FILE_SUM = "file:"
"""``kasumi_sum`` prefix of a plate that is the photo file: its stamp, not a hash of pixels."""


def plate_file(path: str, w: int, h: int):
    """The photo at ``path`` as a Blender file image when it can be the plate as it is, else None: a type of
    :data:`PLATE_FILE_TYPES`, 8 bits, exactly w x h and upright (Blender ignores EXIF orientation), all read
    from the header, so Set Up does not make Blender decode it (the render does). Loaded apart from the
    scene's Plate map."""
    from ...core.errors import KasumiInputError
    from ...core.io.headers import read_header
    from ...core.io.orientation import orientation_of

    if not path or os.path.splitext(path)[1].lower() not in PLATE_FILE_TYPES or not os.path.isfile(path):
        return None
    try:
        head = read_header(path)
        upright = head.format != "jpeg" or orientation_of(path) == 1
    except (KasumiInputError, OSError):
        return None
    if head.format not in ("png", "jpeg") or (head.width, head.height) != (w, h) or head.bits != 8 or not upright:
        return None
    try:
        img = bpy.data.images.load(path, check_existing=False)
    except RuntimeError:
        return None
    _plate_settings(img)  # before anything decodes it: a colour space set later frees and decodes it again
    return img


def _plate_settings(img) -> None:
    """sRGB, and opaque (a photo's alpha is not the plate's coverage, as the float copy was); each set only
    when it differs, since setting either frees the decoded pixels (a 4K PNG: 0.17 s to decode again)."""
    if img.colorspace_settings.name != "sRGB":
        with contextlib.suppress(TypeError):
            img.colorspace_settings.name = "sRGB"
    if img.alpha_mode != "NONE":
        img.alpha_mode = "NONE"


def _same_plate_file(img, path: str, w: int, h: int):
    """The scene's Plate map when it already is the file image of this photo, unchanged on disk (a moving
    camera re-prepares the maps every frame: the photo is not loaded again)."""
    if img is None or not str(img.get("kasumi_sum", "")).startswith(_FILE_SUM) or not path:
        return None
    stamp = _file_stamp(path)
    same = stamp is not None and img["kasumi_sum"] == f"{_FILE_SUM}{stamp[0]}:{stamp[1]}"
    same = same and abspath(img.filepath) == os.path.abspath(path) and tuple(img.size) == (w, h)
    return img if same else None


def _upload_plate_file(name: str, img, path: str, key: str):
    """The file image ``img`` of the photo becomes the scene's Plate map (the previous one removed)."""
    old = bpy.data.images.get(name)
    if old is not None and old != img:
        bpy.data.images.remove(old)
    img.name = name
    _plate_settings(img)
    stamp = _file_stamp(path)
    img["kasumi_key"] = key
    img["kasumi_sum"] = f"{_FILE_SUM}{stamp[0]}:{stamp[1]}" if stamp else _FILE_SUM
    img["kasumi_built"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    return img


def prepare(scene, camera=None, *, force: bool = False) -> dict:
    """Make the scene's maps current: View, and as the inputs ask Sky Reference, Reference Zenith, Plate.

    ``camera``: the evaluated camera object (frame handlers pass it); returns
    ``{kind: image or None}`` for :data:`MAP_KINDS`. Sizes follow
    :func:`map_layout`. Raises KasumiInputError before touching anything when
    a photo cannot be used. :func:`prepare_steps` is the same in steps.
    """
    return compat.run_steps(prepare_steps(scene, camera, force=force))


def prepare_steps(scene, camera=None, *, force: bool = False):
    """:func:`prepare` as a generator of ``(fraction, message)`` (``addon.sky.jobs.SteppedJob``): it reads the
    photos and computes between its yields and writes the maps after the last; closed at a yield (a cancel),
    it leaves the images as they were."""
    import numpy as np

    from ...core.sky.preetham import HORIZON_CLAMP

    names = image_names(scene)
    camera = camera or evaluated_camera(scene)
    key = maps_key(scene, camera)
    out = {k: bpy.data.images.get(n) for k, n in names.items()}
    view_img = out["View"]
    if not force and view_img is not None and view_img.get("kasumi_key") == key and len(view_img.pixels):
        return out
    view = camera_view(scene, camera)
    photo = compat.background_photo(scene)
    as_file = _same_plate_file(out["Plate"], photo, view.width, view.height)
    fresh = as_file is None
    as_file = as_file or plate_file(photo, view.width, view.height)
    source = scene.kasumi.airlight_from
    try:  # the decoded photo only where the core needs it: the float plate, the sky above the skyline
        yield 0.1, "reading the background photo"
        plate = _plate(scene, view) if as_file is None or source == "background" else None
        yield 0.35, "finding the sky reference"
        ref = _reference(scene, view, plate)
        layout = map_layout(view.width, view.height, scene.kasumi.airlight_from)
        yield 0.6, "computing the view map"
        view_planes = _view_planes(view, layout, ref)
        yield 0.85, "storing the maps"
    except BaseException:  # an error, or GeneratorExit: the cancel of a stepped job
        if as_file is not None and fresh:
            bpy.data.images.remove(as_file)
        raise
    pad = layout["pad"]
    view_scale = (layout["scale"],) * 2 if pad else None
    out["View"] = _upload(names["View"], view_planes, "Non-Color", key, view_scale)
    # Blender takes a generated float image as scene-linear whatever its tag, so the colours go in
    # converted from the core's linear Rec.709 to the working space (ACEScg, Rec.2020 on 5.x; the
    # identity before) and tagged Non-Color: the values are final, and Blender 5.x then skips a per-run
    # colour conversion that cost 0.2 s per 1080p image
    m = np.asarray(compat.working_space_matrix(), dtype=np.float32)
    sky_ref, sky_scale = _sky_reference_map(view, layout, ref)
    zen_row = None
    if ref is not None and layout["row"]:
        zen_row = np.minimum(ref[1], np.float32(HORIZON_CLAMP))
    sources = {
        "Sky Reference": None if sky_ref is None else _colour_planes(sky_ref, m),
        "Plate": None if plate is None or as_file is not None else _colour_planes(plate[0], m),
        "Reference Zenith": None if zen_row is None else [zen_row] * 3,
    }
    if as_file is not None:
        out["Plate"] = _upload_plate_file(names["Plate"], as_file, photo, key)
    for kind, planes in sources.items():
        if kind == "Plate" and as_file is not None:
            continue
        if planes is not None:
            out[kind] = _upload(names[kind], planes, "Non-Color", key, sky_scale if kind == "Sky Reference" else None)
        elif out[kind] is not None:  # no longer an input (plate cleared, airlight a color): never left stale
            bpy.data.images.remove(out[kind])
            out[kind] = None
    return out


def _sky_reference_map(view, layout: dict, ref):
    """(the Sky Reference map's linear Rec.709 values, the scale its image is stored at): None for a constant
    colour; a sky photo's at full size; a background photo's per-column reference as one row (5.1+), in the
    padded View map's layout (4.x from :data:`PAD_4X_FROM`, stored at the View map's scale) or broadcast to the
    render's size. The scale is None where the image is the render's size."""
    import numpy as np

    if ref is None:
        return None, None
    if layout["row"] or ref[0].shape[0] > 1:
        return ref[0], None
    if not layout["pad"]:
        return np.broadcast_to(ref[0], (view.height, view.width, 3)), None
    (lw, lh), pad = layout["view"], layout["pad"]
    at = sample_positions(view.width, view.height, lw, lh, pad, layout["corner"])
    return np.broadcast_to(at_columns(ref[0], at, view.width), (lh + 2 * pad, lw + 2 * pad, 3)), (layout["scale"],) * 2


def _plate(scene, view):
    """(rgb, unusable) of the background photo decoded and resized to the render exactly as ``kasumi
    composite`` does (None: no photo).

    Always the core's decode (sRGB curve, 16-bit, EXR, RAW...) rather than
    Blender's, so the group's result matches ``kasumi composite``.
    """
    from ...core.compositing.pipeline import fit_background

    bg = compat.background_photo(scene)
    if not bg:
        return None
    if not os.path.isfile(bg):
        raise KasumiInputError(f"{bg}: background photo not found")
    rgb, un = read_photo(bg)
    return fit_background(rgb, un, view.width, view.height, [])
