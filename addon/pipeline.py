"""
Kasumi's Blender-side steps, callable from operators and batch scripts
======================================================================

Each step raises :class:`core.errors.KasumiError` subclasses with a one-line
message; the operators turn them into reports, :mod:`addon.batch` into exit
codes.

- :func:`estimate`: run the core's turbidity estimator on ``scene.kasumi``'s
  sky photo and store T, its uncertainty and the inlier fraction.
- :func:`camera_view_dict`, :func:`camera_view`: the core's ``CameraView``
  (intrinsics, camera-to-world matrix, unit scale) of the scene camera.
- :func:`render_passes`: render Combined + Depth once into the cache
  (multilayer EXR) and derive the ray-distance map with the core.
- :func:`refresh_airlight`: the per-pixel airlight map (Eq. 4) for the current T.
- :func:`setup`: passes, maps and the compositor nodes, idempotent.
- :func:`recomposite`: re-run only the compositor and write the result.
- :func:`verify_image_file`: check that a file Blender wrote is complete
  (Blender's own writes fail silently on a full disk).

Every file is written under a temporary name and renamed once complete and
checked (:func:`partial_path`), so no half-written file ever carries a final
name.

Public: the functions above, :func:`cache_paths` and :func:`partial_path`.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

import bpy

from ..core.errors import KasumiEstimationError, KasumiInputError
from . import node_group

__all__ = [
    "abspath",
    "cache_paths",
    "camera_view_dict",
    "camera_view",
    "estimate",
    "render_passes",
    "refresh_airlight",
    "write_stale_airlight",
    "setup",
    "recomposite",
    "configure_output",
    "partial_path",
    "verify_image_file",
]


def abspath(path: str) -> str:
    """Absolute path of a Blender path (``//`` relative to the .blend)."""
    return os.path.abspath(bpy.path.abspath(path)) if path else ""


def _cache_dir(scene) -> str:
    d = scene.kasumi.cache_dir or "//kasumi_cache/"
    if d.startswith("//") and not bpy.data.filepath:
        # unsaved file: "//" has no anchor, use a per-session temp folder
        d = os.path.join(tempfile.gettempdir(), f"kasumi_cache_{os.getpid()}", bpy.path.clean_name(scene.name))
    d = abspath(d)
    os.makedirs(d, exist_ok=True)
    return d


def cache_paths(scene) -> dict:
    """Files of the scene's cache: passes, distance, airlight, view JSON."""
    d = _cache_dir(scene)
    return {
        "dir": d,
        "render": os.path.join(d, "passes.exr"),
        "distance": os.path.join(d, "distance.exr"),
        "airlight": os.path.join(d, "airlight.exr"),
        "view": os.path.join(d, "camera_view.json"),
    }


def _resolution(scene) -> tuple[int, int]:
    r = scene.render
    return (max(1, int(r.resolution_x * r.resolution_percentage / 100)),
            max(1, int(r.resolution_y * r.resolution_percentage / 100)))


def camera_view_dict(scene, camera=None) -> dict:
    """The ``CameraView`` JSON of the scene camera (the ``--view`` file of ``kasumi composite``)."""
    cam = camera or scene.camera
    if cam is None or cam.type != "CAMERA":
        raise KasumiInputError(f"scene {scene.name!r} has no camera; add one and make it the scene camera")
    data = cam.data
    if data.type != "PERSP":
        raise KasumiInputError(f"camera {cam.name!r} is {data.type.lower()}; Kasumi needs a perspective camera")
    w, h = _resolution(scene)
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
    from ..core.compositing import CameraView  # noqa: PLC0415

    return CameraView(**camera_view_dict(scene, camera))


def estimate(scene, progress=None, overrides: dict | None = None) -> dict:
    """Estimate T from ``scene.kasumi.sky_path``; on success store it in the scene.

    ``overrides``: ``EstimateOptions`` fields that replace those made from
    ``scene.kasumi`` (the batch script passes the options exactly as given,
    e.g. ``--time`` as typed, not rebuilt from the panel's date/time/offset).
    Nothing in the scene changes when the core raises.
    """
    from ..core.estimation import EstimateOptions, estimate_turbidity  # noqa: PLC0415
    from .properties import estimate_options_kwargs  # noqa: PLC0415

    st = scene.kasumi
    sky = abspath(st.sky_path)
    if not sky:
        raise KasumiInputError("no sky photo: choose one in the Kasumi panel (Sky Photo)")
    if not os.path.isfile(sky):
        raise KasumiInputError(f"{sky}: sky photo not found")
    diag = None
    if st.write_diagnostics:
        diag = os.path.join(cache_paths(scene)["dir"], "diagnostics.png")
    kwargs = estimate_options_kwargs(st, diag)
    kwargs.update(overrides or {})
    opts = EstimateOptions(**kwargs)
    result = estimate_turbidity(sky, opts, progress=progress)
    T = result.get("turbidity")
    if T is None or not (1.0 <= float(T) <= 20.0):
        raise KasumiEstimationError(f"the estimator returned no usable turbidity ({T!r})")
    st.turbidity_sigma = float(result.get("turbidity_sigma") or 0.0)
    st.inlier_fraction = min(max(float(result.get("inlier_fraction") or 0.0), 0.0), 1.0)
    st.sun_source = str(result.get("sun_source") or "")
    st.diagnostics_path = diag if diag and os.path.isfile(diag) else ""
    st.estimated = True
    st.status = (f"T = {float(T):.3f} ± {st.turbidity_sigma:.3f}, "
                 f"{100 * st.inlier_fraction:.0f}% inliers, sun from {st.sun_source}")
    st.turbidity = float(T)  # last: its update callback refreshes the node group
    return result


def _set_attr(obj, name, value, saved):
    saved.append((obj, name, getattr(obj, name)))
    setattr(obj, name, value)


def _render_layer(scene):
    """The view layer whose passes Kasumi uses: the active one if it renders, else the first that does."""
    active = getattr(bpy.context, "view_layer", None)
    if active is not None and scene.view_layers.get(active.name) == active and active.use:
        return active
    layer = next((vl for vl in scene.view_layers if vl.use), None)
    if layer is None:
        raise KasumiInputError(f"scene {scene.name!r} has no view layer enabled for rendering")
    return layer


def render_passes(scene) -> dict:
    """Render Combined + Depth to the cache and write the ray-distance map.

    This is the only step that runs the render engine; every later T change
    only re-runs the compositor on these files. The distance comes from the
    core exactly as ``kasumi composite`` derives it (ray length, unit scale,
    silhouette pixels given their covered neighbour's distance).
    """
    import numpy as np  # noqa: PLC0415

    from ..core.compositing import load_render, prepare_distance  # noqa: PLC0415
    from ..core.io.images import write_bytes_atomic, write_exr  # noqa: PLC0415

    view = camera_view(scene)
    paths = cache_paths(scene)
    tmp = partial_path(paths["render"])
    _remove(tmp)
    for vl in scene.view_layers:
        vl.use_pass_z = True
    scene.render.film_transparent = True
    saved = []
    r = scene.render
    try:
        # one view layer in the passes file: the compositor's Image node and
        # the core's reader would otherwise each pick a layer (maybe an empty one)
        layer = _render_layer(scene)
        for vl in scene.view_layers:
            if vl.use and vl != layer:
                _set_attr(vl, "use", False, saved)
        _set_attr(r, "use_compositing", False, saved)
        _set_attr(r, "use_sequencer", False, saved)
        _set_attr(r, "filepath", tmp, saved)
        _set_attr(r, "use_file_extension", False, saved)
        if hasattr(r.image_settings, "media_type"):  # 5.0: multilayer is a media type
            _set_attr(r.image_settings, "media_type", "MULTI_LAYER_IMAGE", saved)
        _set_attr(r.image_settings, "file_format", "OPEN_EXR_MULTILAYER", saved)
        _set_attr(r.image_settings, "color_depth", "32", saved)
        _set_attr(r.image_settings, "exr_codec", "ZIP", saved)
        _render_write(scene, tmp, paths["render"])
        os.replace(tmp, paths["render"])
    finally:
        _restore(saved)
        _remove(tmp)
    planes, dpass, kind, _notes = load_render(paths["render"], max_pixels=RENDER_MAX_PIXELS)
    dist, _stats = prepare_distance(dpass, view, alpha=planes[3], kind=kind)
    # background rays are infinite; the compositor's float maths wants a
    # finite "very far" (exp(-r*s) is exactly 0 either way)
    dist = np.nan_to_num(dist, nan=1e30, posinf=1e30, neginf=0.0).astype(np.float32)
    write_exr(paths["distance"], {"R": dist, "G": dist, "B": dist})
    write_bytes_atomic(paths["view"], (view.to_json() + "\n").encode("utf-8"))
    return paths


def _restore(saved) -> None:
    """Put back the settings ``_set_attr`` changed (the media type first: on 5.0 it decides the valid formats)."""
    saved = sorted(saved, key=lambda item: item[1] != "media_type")
    for obj, name, value in saved[:1] + list(reversed(saved[1:])):
        try:
            setattr(obj, name, value)
        except (TypeError, AttributeError):
            pass


def _remove(path: str) -> None:
    try:
        if os.path.lexists(path):
            os.unlink(path)
    except OSError:
        pass


def partial_path(path: str) -> str:
    """The temporary name a file is written under before it is checked and renamed to ``path``."""
    stem, ext = os.path.splitext(path)
    return f"{stem}.kasumi-partial-{os.getpid()}{ext}"


def _png_size(data: bytes):
    """(width, height) of a complete PNG (every chunk's CRC checked, IEND last), else a reason."""
    import struct  # noqa: PLC0415
    import zlib  # noqa: PLC0415

    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return "no PNG signature"
    pos, size = 8, None
    while pos + 12 <= len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if pos + 12 + n > len(data):
            break
        if zlib.crc32(data[pos + 4:pos + 8 + n]) != struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])[0]:
            return f"a corrupt {kind.decode('latin-1')} chunk"
        if kind == b"IHDR":
            size = struct.unpack(">II", data[pos + 8:pos + 16])
        pos += 12 + n
        if kind == b"IEND":
            return ("data after the end" if pos != len(data) else size) if size else "no IHDR chunk"
    return "truncated"


RENDER_MAX_PIXELS = 2_000_000_000
"""Pixel limit for reading back Blender's own renders (the largest ``--max-pixels``): a .blend's
render size is its own business, not a photo's limit."""


def _decoded_size(path: str, ext: str):
    """(width, height) of a complete image file, or a reason why it is not one."""
    if ext == ".exr":
        from ..core.errors import KasumiInputError as Bad  # noqa: PLC0415
        from ..core.io.images import read_exr_channels  # noqa: PLC0415

        try:
            h, w = next(iter(read_exr_channels(path, max_pixels=RENDER_MAX_PIXELS).values())).shape
        except Bad:
            return "not a readable OpenEXR"
        return (w, h)
    with open(path, "rb") as fh:
        data = fh.read()
    if ext == ".png":
        return _png_size(data)
    if not (data[:2] == b"\xff\xd8" and data.rstrip(b"\x00")[-2:] == b"\xff\xd9"):
        return "truncated (no JPEG end marker)"
    import cv2  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return "undecodable" if arr is None else (arr.shape[1], arr.shape[0])


def _render_write(scene, path: str, final: str) -> None:
    """``render.render(write_still=True)`` into ``path``, then :func:`verify_image_file`.

    A write Blender does notice (e.g. the JPEG writer) raises RuntimeError
    "Render error (No space left on device) cannot save: ..."; it becomes the
    same one-line "cannot write" input error as a write it does not notice.
    """
    import re  # noqa: PLC0415

    try:
        bpy.ops.render.render(write_still=True, scene=scene.name)
    except RuntimeError as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if not re.search(r"cannot save|cannot write|no space|write error", msg, re.I):
            raise
        why = re.search(r"\(([^)]+)\)", msg)
        _remove(path)
        raise KasumiInputError(f"cannot write {final}: {why.group(1) if why else msg.removeprefix('Error: ')} "
                               "(disk full?)") from None
    verify_image_file(path, final, _resolution(scene))


def verify_image_file(path: str, final: str, size) -> None:
    """Raise KasumiInputError unless ``path`` (to become ``final``) is a complete ``size`` = (w, h) image.

    Blender's image writers report a failed write (a full disk) only in its
    log: the file is left empty, truncated or unreadable and the render
    "succeeds". So every file Blender writes for Kasumi is decoded (EXR),
    checked chunk by chunk (PNG) or checked for its end marker and decoded
    (JPEG) before it gets its final name.
    """
    if not os.path.isfile(path):
        why = "Blender wrote no file"
    else:
        n = os.path.getsize(path)
        got = _decoded_size(path, os.path.splitext(final)[1].lower()) if n else None
        if isinstance(got, tuple) and tuple(got) == tuple(size):
            return
        if got is None:
            why = "Blender wrote an empty file"
        elif isinstance(got, tuple):
            why = f"Blender wrote a {got[0]}x{got[1]} image instead of {size[0]}x{size[1]}"
        else:
            why = f"the {n}-byte file Blender wrote is {got}"
    _remove(path)
    raise KasumiInputError(f"cannot write {final}: {why} (disk full?)")


_photo_cache: dict = {}

max_pixels: int | None = None
"""Pixel limit of the photos read here (None: the core's default,
``core.options.MAX_PIXELS_DEFAULT``); addon/batch.py sets its ``--max-pixels``."""


def _read_photo(path: str):
    """(rgb, unusable) of a photo, cached by path, modification time, size and the pixel limit."""
    from ..core.io.images import read_image  # noqa: PLC0415

    key = (path, os.path.getmtime(path), os.path.getsize(path), max_pixels)
    hit = _photo_cache.get(path)
    if hit is None or hit[0] != key:
        img = read_image(path) if max_pixels is None else read_image(path, max_pixels=max_pixels)
        hit = (key, img.rgb, img.saturated | img.invalid)
        _photo_cache[path] = hit
    return hit[1], hit[2]


def sky_options(st) -> dict:
    """``sky_options`` of the core's airlight (fisheye settings of the sky photo)."""
    opts = {"projection": st.projection, "fov_deg": float(st.fov_deg),
            "north_offset_deg": float(st.north_offset_deg), "mirror": bool(st.mirror)}
    if not st.auto_circle:
        opts.update(cx=float(st.center[0]), cy=float(st.center[1]), radius=float(st.radius))
    return opts


def _airlight_planes(scene):
    """Per-pixel airlight, three (H, W) planes, for the current T (the core's Eq. 4)."""
    from ..core.compositing import airlight_map  # noqa: PLC0415
    from ..core.compositing.pipeline import _fit_background  # noqa: PLC0415

    st = scene.kasumi
    view = camera_view(scene)
    kw = {}
    if st.airlight_from == "background":
        bg = abspath(st.background_path)
        if not bg or not os.path.isfile(bg):
            raise KasumiInputError("airlight from the background photo, but none is set; choose one or use a colour")
        rgb, un = _read_photo(bg)
        rgb, un = _fit_background(rgb, un, view.width, view.height, [])
        kw.update(background=rgb, background_unusable=un)
    else:
        sky = abspath(st.sky_path)
        if not sky or not os.path.isfile(sky):
            raise KasumiInputError("airlight from the sky photo, but none is set; choose one or use a colour")
        rgb, un = _read_photo(sky)
        kw.update(sky=rgb, sky_unusable=un, sky_options=sky_options(st))
    planes, _info = airlight_map(view, float(st.turbidity), source=st.airlight_from, **kw)
    return planes


_stale_airlight: set = set()
"""Scenes whose airlight image was updated in memory only (written on save)."""


def _write_airlight(path: str, planes) -> None:
    from ..core.io.images import write_exr  # noqa: PLC0415

    write_exr(path, {"R": planes[0], "G": planes[1], "B": planes[2]})


def refresh_airlight(scene) -> None:
    """Recompute the per-pixel airlight for the current T and push it to the image.

    The image datablock is updated in memory (writing a 1080p EXR would cost
    about 0.13 s of every T change); the cache file follows when the .blend is
    saved (:func:`write_stale_airlight`) or at the next set-up.
    """
    import numpy as np  # noqa: PLC0415

    planes = _airlight_planes(scene)
    h, w = planes[0].shape
    img = bpy.data.images.get("Kasumi Airlight")
    if img is not None and tuple(img.size) == (w, h):
        # Blender's pixel rows run bottom-up
        rgba = np.ones((h, w, 4), np.float32)
        for c in range(3):
            rgba[..., c] = planes[c][::-1]
        img.pixels.foreach_set(rgba.ravel())
        img.update()
        _stale_airlight.add(scene.name)
        return
    _write_airlight(cache_paths(scene)["airlight"], planes)
    if img is not None:
        img.reload()


def write_stale_airlight(*_args) -> None:
    """Write airlight maps that changed in memory only (a save_pre handler)."""
    for name in list(_stale_airlight):
        scene = bpy.data.scenes.get(name)
        _stale_airlight.discard(name)
        if scene is None or scene.kasumi.airlight_from == "color":
            continue
        try:
            _write_airlight(cache_paths(scene)["airlight"], _airlight_planes(scene))
            img = bpy.data.images.get("Kasumi Airlight")
            if img is not None:
                img.reload()  # file and memory agree again: no "modified images" prompt
        except Exception:  # noqa: BLE001  (saving the .blend must not fail because of the cache)
            pass


def _prepare_scene(scene) -> None:
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.film_transparent = True
    try:
        scene.render.compositor_precision = "FULL"
    except (AttributeError, TypeError):
        pass
    scene.render.use_compositing = True


def _fitted_background(scene, path: str) -> str:
    """The background photo at the render size.

    A photo of another size (same aspect ratio) is resized exactly as
    ``kasumi composite`` resizes it and cached as a linear EXR, so the
    compositor's output has the render's size and matches the core.
    """
    from ..core.compositing.pipeline import _fit_background  # noqa: PLC0415
    from ..core.io.images import write_exr  # noqa: PLC0415

    w, h = _resolution(scene)
    rgb, un = _read_photo(path)
    if rgb.shape[:2] == (h, w):
        return path
    fitted, _ = _fit_background(rgb, un, w, h, [])
    out = os.path.join(cache_paths(scene)["dir"], f"background_{w}x{h}.exr")
    write_exr(out, fitted)
    return out


def setup(scene, *, render: bool = True) -> dict:
    """Passes (rendered unless cached and ``render`` is False), maps and nodes.

    The airlight map and the fitted background are computed first: when the
    photos cannot be used (no clear sky for Eq. 4, another aspect ratio) the
    error comes before the scene or its compositor are touched.
    """
    st = scene.kasumi
    bg = abspath(st.background_path)
    if bg and not os.path.isfile(bg):
        raise KasumiInputError(f"{bg}: background photo not found")
    paths = cache_paths(scene)
    planes = _airlight_planes(scene) if st.airlight_from != "color" else None
    fitted_bg = _fitted_background(scene, bg) if bg else None
    if render or not (os.path.isfile(paths["render"]) and os.path.isfile(paths["distance"])):
        render_passes(scene)
    _prepare_scene(scene)
    airlight = None
    if planes is not None:
        _write_airlight(paths["airlight"], planes)
        _stale_airlight.discard(scene.name)
        airlight = paths["airlight"]
    node_group.setup_scene_tree(scene, render_exr=paths["render"], distance_exr=paths["distance"],
                                background=fitted_bg, airlight_exr=airlight)
    return paths


def configure_output(scene, out_path: str) -> None:
    """Render output settings for ``out_path`` (.exr: 32-bit RGBA float, .png: 8-bit RGBA)."""
    ext = os.path.splitext(out_path)[1].lower()
    s = scene.render.image_settings
    if ext in (".exr", ".png", ".jpg", ".jpeg") and hasattr(s, "media_type"):
        # 5.0: a scene set to multilayer EXR only accepts OPEN_EXR_MULTILAYER until this is IMAGE
        s.media_type = "IMAGE"
    if ext == ".exr":
        s.file_format = "OPEN_EXR"
        s.color_depth = "32"
        s.color_mode = "RGBA"
    elif ext == ".png":
        s.file_format = "PNG"
        s.color_depth = "8"
        s.color_mode = "RGBA"
    elif ext in (".jpg", ".jpeg"):
        s.file_format = "JPEG"
        s.color_mode = "RGB"
    else:
        raise KasumiInputError(f"{out_path}: unsupported output type {ext!r}; use .exr, .png or .jpg")


def recomposite(scene, out_path: str) -> dict:
    """Re-run only the compositor and write ``out_path``; returns the batch JSON fields.

    The compositor writes a temporary file next to ``out_path`` that replaces
    it only once complete and checked (:func:`verify_image_file`: no
    half-written or stale result on failure, e.g. a full disk), and the
    scene's own output settings are restored afterwards.
    """
    if node_group.find_group_node(scene) is None:
        raise KasumiInputError("the compositor is not set up; run Set Up Aerial Perspective first")
    out = abspath(out_path)
    if "#" in os.path.basename(out):  # Blender's frame-number placeholder, filled in here as Blender would
        import re  # noqa: PLC0415

        head, tail = os.path.split(out)
        out = os.path.join(head, re.sub(r"#+", lambda m: f"{scene.frame_current:0{len(m.group(0))}d}", tail))
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    tmp = partial_path(out)
    t0 = time.perf_counter()
    r = scene.render
    s = r.image_settings
    saved = [(s, name, getattr(s, name)) for name in ("media_type", "file_format", "color_mode", "color_depth")
             if hasattr(s, name)] + [(r, "filepath", r.filepath), (r, "use_file_extension", r.use_file_extension)]
    configure_output(scene, out)
    r.filepath = tmp
    r.use_file_extension = False
    # a Render Layers node of the user's (a default 4.x tree has one) makes
    # every compositor run re-render the scene; muted, it does not (4.2-5.0)
    nt = node_group.compositor_tree(scene, create=False)
    muted = [n for n in (nt.nodes if nt is not None else ()) if n.bl_idname == "CompositorNodeRLayers" and not n.mute]
    for n in muted:
        n.mute = True
    try:
        _remove(tmp)
        _render_write(scene, tmp, out)
        os.replace(tmp, out)
    finally:
        for n in muted:
            n.mute = False
        for obj, name, value in saved:  # in order: the media type decides the valid formats (5.0)
            try:
                setattr(obj, name, value)
            except (TypeError, AttributeError):
                pass
        _remove(tmp)
    return {"turbidity": float(scene.kasumi.turbidity), "output": out, "seconds": time.perf_counter() - t0}
