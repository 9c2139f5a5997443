"""
The scene a batch run renders: opened, the extension enabled, the options applied
=================================================================================

:func:`prepare` opens ``--blend`` (the pip bpy module), enables Kasumi
(:func:`.extension.ensure_kasumi`), checks the outputs, makes the run's
private cache and writes the given options onto ``scene.kasumi`` by the
schema's property names (:func:`apply_options`), refusing, never clamping, a
value a property does not hold.

Public: :func:`prepare`, :func:`apply_options`, :data:`EXTENSION_MODULES`.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

from .common import core_module, one_line
from .extension import ensure_kasumi
from .outputs import check_outputs, parse_frames, private_cache

__all__ = ["EXTENSION_MODULES", "apply_options", "prepare"]

EXTENSION_MODULES = {"render": "pipeline.render", "compat": "compat", "wiring": "compositor.wiring"}
"""The enabled extension's add-on modules a run calls (state key: module under ``<extension>.addon``)."""


_NOT_PROPERTIES = {"turbidity", "camera", "time", "linear", "max_pixels", "mirror"}
"""Schema options that are not one ``scene.kasumi`` property of the same value."""


def _set(st, prop: str, value, flag: str, error) -> None:
    """``st.<prop> = value``, refusing (never clamping) a value the property does not hold."""
    try:
        setattr(st, prop, value)
    except (TypeError, ValueError) as exc:
        raise error(f"{flag} {value}: {one_line(exc)}") from None
    got = getattr(st, prop)
    want = value if isinstance(value, (tuple, list)) else (value,)
    have = tuple(got) if not isinstance(got, (str, bool, int, float)) else (got,)
    ok = len(want) == len(have) and all(
        (abs(float(h) - float(w)) <= 1e-6 * max(1.0, abs(float(w))))
        if isinstance(w, (int, float)) and not isinstance(w, bool)
        else h == w
        for h, w in zip(have, want, strict=False)
    )
    if not ok:
        raise error(
            f"{flag} {value}: the Kasumi extension in this Blender holds it as {got!r} (an older "
            "version?); update the extension"
        )


def _apply_camera(st, a, props, error) -> None:
    if a.camera_csv:
        st.camera_file = a.camera_csv
        return
    if a.camera_name is None:
        return
    for attempt in range(2):
        try:
            st.camera = a.camera_name
            break
        except TypeError:  # the sidebar's list was made before colour-science's names were loaded
            if attempt or props is None:
                raise error(
                    f"--camera {a.camera!r}: this Blender's Kasumi does not list it; give the camera's CSV file instead"
                ) from None
            props.clear_camera_items()
    st.camera_file = ""


def apply_options(st, a, props) -> None:
    """The given options onto ``scene.kasumi``, by the schema's property names (checked already)."""
    O = core_module()
    Bad = core_module("errors").KasumiInputError
    _apply_camera(st, a, props, Bad)  # first: an update callback may read the camera list
    if a.height_m is not None:
        st.height_from_camera = False
    if a.center is not None:
        st.auto_circle = False
    for opt in O.options_for("batch"):
        value = getattr(a, opt.key, None)
        prop = opt.prop or opt.key
        if value is None or opt.key in _NOT_PROPERTIES or not hasattr(st, prop):
            continue
        _set(st, prop, tuple(value) if isinstance(value, (list, tuple)) else value, opt.flag, Bad)
    if a.mirror:
        st.mirror = True
    if a.linear:
        st.decode = "LINEAR"
    elif a.gamma is not None:
        st.decode = "GAMMA"
    if a.sun_pixel is not None:
        st.sun_mode = "PIXEL"
    elif a.sun_zenith_deg is not None:
        st.sun_mode = "MANUAL"
    elif a.latitude is not None:
        st.sun_mode = "GEO"
        if a.time is not None:  # (a sky sequence: each photo's own time)
            when = O.parse_iso_time(a.time)  # the one parser of every interface
            st.date, st.time = when.date().isoformat(), when.time().isoformat()
            st.utc_offset_h = when.utcoffset().total_seconds() / 3600.0
    else:
        st.sun_mode = "IMAGE"
    if a.sky and a.sequence:
        st.sequence_path = os.path.abspath(a.sky)
    elif a.sky:
        st.sky_path = os.path.abspath(a.sky)
    st.background_path = os.path.abspath(a.background)


def _open_scene(a, errors):
    """Open ``--blend`` (pip bpy) and return the scene to render."""
    import bpy

    if a.blend:
        try:
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(a.blend), load_ui=False)
        except RuntimeError as exc:  # not a .blend, truncated, or from a newer Blender
            msg = one_line(exc, "unreadable")
            msg = msg.removeprefix("Error: ")
            raise errors.KasumiInputError(f"{a.blend}: cannot open it as a .blend ({msg})") from None
    elif not bpy.data.filepath and not bpy.app.binary_path:
        raise errors.KasumiInputError("give --blend SCENE.blend (the pip bpy module starts with an empty scene)")
    scene = bpy.data.scenes.get(a.scene) if a.scene else bpy.context.scene
    if scene is None:
        raise errors.KasumiInputError(f"--scene {a.scene!r}: no such scene")
    return scene


def _check_height(scene, wiring, errors) -> None:
    """h0 inside the core's range (the sidebar's check, ``wiring.observer_height_problem``), else exit 2."""
    problem = wiring.observer_height_problem(scene)
    if problem:
        raise errors.KasumiInputError(f"{problem}; give --height")


def prepare(a, interrupts, overrides):
    """Scene, extension, outputs checked, private cache, options applied; returns the run's state.

    The state names the enabled extension's modules the run uses (``addon``:
    its add-on package; ``render``, ``compat``, ``wiring``, ``verify``) and what
    it renders: ``frames`` (a lazy range), ``template`` (the output path),
    ``turbidities``; each frame's outputs are named as it is rendered."""
    import bpy

    pre = core_module("errors")
    scene = _open_scene(a, pre)
    name, _mod = ensure_kasumi()
    addon = name + ".addon"
    ext = {k: importlib.import_module(f"{addon}.{m}") for k, m in EXTENSION_MODULES.items()}
    errors = importlib.import_module(name + ".core.errors")
    verify = importlib.import_module(name + ".core.io.verify")
    out_abs = os.path.abspath(a.output)
    frames = parse_frames(a.frames, scene.frame_current)  # a lazy range of Blender's frames
    turbidities = list(a.turbidity or [])
    inputs = [a.background, a.sky, a.blend, a.camera_csv, bpy.data.filepath or None]
    if a.sequence:  # every photo of the sequence is an input
        inputs += [p.path for p in core_module("sequence").expand_sequence(a.sky)]
    check_outputs(out_abs, frames, turbidities, inputs, errors.KasumiInputError)  # lazy in the frames
    cache = private_cache(a, out_abs, errors.KasumiInputError)
    interrupts.temp.append(cache)
    if a.max_pixels is not None:
        # the background (and sky) photos too, not only the estimate's sky
        view_maps: Any = importlib.import_module(addon + ".compositor.view_maps")
        view_maps.max_pixels = a.max_pixels
    st = scene.kasumi
    # the cache first: option changes below may update an already set-up
    # .blend's nodes, and must not write into the folder next to that .blend
    st.cache_dir = os.path.join(cache, "")
    apply_options(st, a, sys.modules.get(addon + ".ui.properties"))
    _check_height(scene, ext["wiring"], errors)
    ext["wiring"].check_scene(scene)  # a perspective camera, no crop-to-region, a view layer: or exit 2 now
    run = {"frames": frames, "template": out_abs, "turbidities": turbidities, "cache": cache, "overrides": overrides}
    return {"scene": scene, "addon": addon, **ext, "verify": verify, **run}
