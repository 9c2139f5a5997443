"""
Kasumi batch renders: estimate T, set up the compositor, render, write
=====================================================================

Runs inside Blender::

    blender --background SCENE.blend --python addon/batch.py -- \\
        --sky SKY --background PHOTO --output OUT [--turbidity T [T ...]] \\
        [--airlight-from background|sky|color] [--airlight-color R G B] [--frames A-B]

or with the pip bpy module (same options plus ``--blend``)::

    .venv/bin/python addon/batch.py --blend SCENE.blend --sky SKY --background PHOTO --output OUT

It uses the installed Kasumi extension (enabling it when needed) and, in a
repository checkout only, otherwise loads the checkout's copy as a local
extension (:mod:`addon.devload`, which the extension zip does not carry). For every
frame it renders the passes once (Combined + Depth), composites with the
"Kasumi Aerial Perspective" node group over the background photo and writes
``OUT`` (``#`` in the name becomes the zero-padded frame number; several
frames without ``#`` get ``_NNNN`` before the extension). Several values after
``--turbidity`` re-composite the same passes at each T without re-rendering
(``_T<T>`` is added before the extension: two decimals, more where two
values would share a name). Outputs appear only once complete. stdout carries only one JSON line
per frame and T (``frame``, ``turbidity``, ``seconds``, ``output``, ...);
Blender's own render log goes to stderr. Exit codes as in the
``kasumi`` CLI: 0 success, 2 bad input, 3 impossible, 1 an internal error
(one line; ``KASUMI_DEBUG=1`` adds the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import re
import sys
import time

__all__ = ["main", "build_parser", "output_path", "turbidity_output_path", "name_digits", "parse_frames"]

EXIT_BAD_INPUT = 2
EXIT_IMPOSSIBLE = 3
EXIT_BUG = 1


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"kasumi batch: error: {message} (see --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="kasumi batch", description="Estimate T, composite with aerial perspective, render frames.")
    p.add_argument("--blend", help="the .blend to render (required with the pip bpy module)")
    p.add_argument("--sky", help="fisheye sky photo (for estimating T or --airlight-from sky)")
    p.add_argument("--background", required=True, help="background photo the render is composited over")
    p.add_argument("--output", required=True, help="output image (.png, .exr or .jpg); '#' -> frame number")
    p.add_argument("--turbidity", type=float, nargs="+", metavar="T",
                   help="use this T instead of estimating it from --sky; several values re-composite the "
                        "same render at each T (outputs get _T<T> before the extension)")
    p.add_argument("--airlight-from", choices=("background", "sky", "color"), default="background")
    p.add_argument("--airlight-color", type=float, nargs=3, metavar=("R", "G", "B"),
                   help="linear airlight colour for --airlight-from color")
    p.add_argument("--frames", help="frame or range A-B (default: the current frame)")
    p.add_argument("--scene", help="scene name (default: the active scene)")
    p.add_argument("--height", type=float, help="observer height h0 in metres (default: the camera's height)")
    p.add_argument("--camera", help="camera sensitivity name (default Canon EOS 5D)")
    p.add_argument("--cache", help="folder for the cached passes (default: next to the output)")
    g = p.add_argument_group("sky photo (as for kasumi estimate)")
    g.add_argument("--projection", choices=("equidistant", "equisolid", "orthographic", "stereographic"))
    g.add_argument("--fov", type=float)
    g.add_argument("--center", type=float, nargs=2, metavar=("X", "Y"))
    g.add_argument("--radius", type=float)
    g.add_argument("--north-offset", type=float)
    g.add_argument("--mirror", action="store_true", default=None)
    g.add_argument("--sun-pixel", type=float, nargs=2, metavar=("X", "Y"))
    g.add_argument("--sun-zenith", type=float)
    g.add_argument("--sun-azimuth", type=float)
    g.add_argument("--lat", type=float)
    g.add_argument("--lon", type=float)
    g.add_argument("--time", help="ISO 8601 with UTC offset, e.g. 2026-05-01T10:30:00+09:00")
    g.add_argument("--elevation", type=float)
    g.add_argument("--gamma", type=float)
    g.add_argument("--linear", action="store_true", default=None)
    g.add_argument("--samples", type=int)
    g.add_argument("--seed", type=int)
    return p


def parse_frames(spec: str | None, current: int) -> list[int]:
    """``"12"`` -> [12]; ``"1-4"`` -> [1, 2, 3, 4]; None -> [current]."""
    if not spec:
        return [current]
    m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", spec)
    if not m:
        raise ValueError(f"--frames {spec!r}: use a frame number or a range A-B")
    a = int(m.group(1))
    b = int(m.group(2)) if m.group(2) is not None else a
    if b < a:
        raise ValueError(f"--frames {spec!r}: the range ends before it starts")
    return list(range(a, b + 1))


def output_path(template: str, frame: int, several: bool) -> str:
    """The output file of ``frame``."""
    if "#" in template:
        return re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", template)
    if several:
        stem, ext = os.path.splitext(template)
        return f"{stem}_{frame:04d}{ext}"
    return template


def turbidity_output_path(path: str, turbidity: float, several: bool, digits: int = 2) -> str:
    """The output file for one of several ``--turbidity`` values (``digits`` decimals in the name)."""
    if not several:
        return path
    stem, ext = os.path.splitext(path)
    return f"{stem}_T{turbidity:.{digits}f}{ext}"


def name_digits(turbidities: list[float]) -> int:
    """Decimals (2 to 6) that give every T its own output name; ValueError for repeated values."""
    for d in range(2, 7):
        if len({f"{t:.{d}f}" for t in turbidities}) == len(turbidities):
            return d
    raise ValueError("--turbidity: repeated values; give each T once")


OUTPUT_TYPES = (".exr", ".png", ".jpg", ".jpeg")
"""Output file types (as ``pipeline.configure_output`` writes them)."""


def _check_output(out: str, inputs, error) -> None:
    """Refuse a bad ``--output`` before anything renders: type, folder, an input's name."""
    if os.path.isdir(out):
        raise error(f"--output {out}: is a folder; give a file name such as {os.path.join(out, 'frame_####.png')}")
    ext = os.path.splitext(out)[1].lower()
    if ext not in OUTPUT_TYPES:
        raise error(f"--output {out}: unsupported type {ext or '(none)'!r}; use .exr, .png or .jpg")
    for i in inputs:
        if i and os.path.abspath(i) == out:
            raise error(f"--output {out}: refusing to overwrite an input file; choose another name")
    parent = os.path.dirname(out)
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as exc:
        raise error(f"--output {out}: cannot create the folder {parent} ({exc.strerror or exc})") from None
    if not os.access(parent, os.W_OK):
        raise error(f"--output {out}: the folder {parent} is not writable")


def _argv() -> list[str]:
    argv = sys.argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    import bpy  # noqa: PLC0415

    if bpy.app.background and getattr(bpy.app, "binary_path", "") and os.path.basename(argv[0]).startswith("blender"):
        return []  # inside Blender without "--": no options
    return argv[1:]


PACKAGE_ID = "kasumi"
"""The manifest's ``id``: an installed package is ``bl_ext.<repository>.kasumi``."""


def _find_enabled():
    """``(module_name, module)`` of an enabled Kasumi extension, or ``(None, None)``."""
    import bpy  # noqa: PLC0415

    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == PACKAGE_ID and name in sys.modules:
            return name, sys.modules[name]
    return None, None


def _enable_installed():
    """Enable an installed (not enabled) Kasumi extension; ``(name, module)`` or ``(None, None)``."""
    import addon_utils  # noqa: PLC0415

    for mod in addon_utils.modules(refresh=False):
        name = mod.__name__
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == PACKAGE_ID and ".kasumi_dev." not in name:
            enabled = addon_utils.enable(name, default_set=True)
            if enabled is not None:
                return name, enabled
    return None, None


def _load_repository_copy():
    """The repository's Kasumi as a local extension (a checkout only: tools/devload.py)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "devload.py")
    if not os.path.isfile(path):
        raise ValueError("the Kasumi extension is not installed in this Blender: install the zip "
                           "(Edit > Preferences > Get Extensions > Install from Disk) and run again")
    spec = importlib.util.spec_from_file_location("kasumi_devload", path)
    devload = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(devload)
    return devload.load(devload.stage())


def ensure_kasumi():
    """The enabled Kasumi: the user's installed extension, else a checkout's own copy."""
    name, mod = _find_enabled()
    if mod is None:
        name, mod = _enable_installed()
    if mod is None:
        name, mod = _load_repository_copy()
    return name, mod


def _apply(st, a) -> None:
    """Command-line options onto ``scene.kasumi`` (only those given)."""
    from os.path import abspath  # noqa: PLC0415

    if a.sky:
        st.sky_path = abspath(a.sky)
    st.background_path = abspath(a.background)
    st.airlight_from = a.airlight_from
    if a.airlight_color is not None:
        st.airlight_color = a.airlight_color
    if a.height is not None:
        st.height_from_camera = False
        st.height_m = a.height
    if a.camera:
        st.camera = a.camera
    if a.projection:
        st.projection = a.projection
    if a.fov is not None:
        st.fov_deg = a.fov
    if a.center is not None or a.radius is not None:
        if a.center is None or a.radius is None:
            raise ValueError("--center and --radius go together")
        st.auto_circle = False
        st.center = a.center
        st.radius = a.radius
    if a.north_offset is not None:
        st.north_offset_deg = a.north_offset
    if a.mirror:
        st.mirror = True
    if a.linear:
        st.decode = "LINEAR"
    elif a.gamma is not None:
        st.decode = "GAMMA"
        st.gamma = a.gamma
    if a.samples is not None:
        st.samples = a.samples
    if a.seed is not None:
        st.seed = a.seed
    if a.sun_pixel is not None:
        st.sun_mode = "PIXEL"
        st.sun_pixel = a.sun_pixel
    elif a.sun_zenith is not None or a.sun_azimuth is not None:
        if a.sun_zenith is None or a.sun_azimuth is None:
            raise ValueError("give both --sun-zenith and --sun-azimuth")
        st.sun_mode = "MANUAL"
        st.sun_zenith_deg = a.sun_zenith
        st.sun_azimuth_deg = a.sun_azimuth
    elif a.lat is not None or a.lon is not None or a.time is not None:
        if a.lat is None or a.lon is None or a.time is None:
            raise ValueError("the sun from place and time needs --lat, --lon and --time")
        m = re.fullmatch(r"(\d{4}-\d{2}-\d{2})[T ](\d{2}:\d{2}(?::\d{2}(?:\.\d+)?)?)(Z|[+-]\d{2}:?\d{2})", a.time.strip())
        if not m:
            raise ValueError(f"--time {a.time!r}: use ISO 8601 with a UTC offset, e.g. 2026-05-01T10:30:00+09:00")
        off = m.group(3)
        hours = 0.0 if off == "Z" else (1 if off[0] == "+" else -1) * (int(off[1:3]) + int(off[-2:]) / 60.0)
        st.sun_mode = "GEO"
        st.latitude, st.longitude = a.lat, a.lon
        st.date, st.time, st.utc_offset_h = m.group(1), m.group(2), hours
        if a.elevation is not None:
            st.site_elevation_m = a.elevation
    else:
        st.sun_mode = "IMAGE"


def run(a, emit) -> int:
    import bpy  # noqa: PLC0415

    if a.blend:
        if not os.path.isfile(a.blend):
            raise FileNotFoundError(f"{a.blend}: no such .blend")
        try:
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(a.blend), load_ui=False)
        except RuntimeError as exc:  # not a .blend, truncated, or from a newer Blender
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else "unreadable"
            raise ValueError(f"{a.blend}: cannot open it as a .blend ({msg.removeprefix('Error: ')})") from None
    elif not bpy.data.filepath and not bpy.app.binary_path:
        raise ValueError("give --blend SCENE.blend (the pip bpy module starts with an empty scene)")
    name, _mod = ensure_kasumi()
    pipeline = importlib.import_module(name + ".addon.pipeline")
    errors = importlib.import_module(name + ".core.errors")
    scene = bpy.data.scenes.get(a.scene) if a.scene else bpy.context.scene
    if scene is None:
        raise errors.KasumiInputError(f"--scene {a.scene!r}: no such scene")
    out_abs = os.path.abspath(a.output)
    _check_output(out_abs, [a.background, a.sky, a.blend], errors.KasumiInputError)
    st = scene.kasumi
    # the cache first: option changes below may update an already set-up
    # .blend's nodes, and must not write into the folder next to that .blend
    st.cache_dir = os.path.abspath(a.cache) if a.cache else os.path.join(os.path.dirname(out_abs), "kasumi_cache", "")
    try:
        _apply(st, a)
        frames = parse_frames(a.frames, scene.frame_current)
    except (ValueError, TypeError) as exc:
        raise errors.KasumiInputError(str(exc).splitlines()[0]) from None
    if not os.path.isfile(st.background_path):
        raise errors.KasumiInputError(f"{a.background}: background photo not found")
    pipeline.camera_view_dict(scene)  # a perspective camera, or exit 2 now
    if a.airlight_from == "sky" and not a.sky:
        raise errors.KasumiInputError("--airlight-from sky needs --sky SKY (the fisheye sky photo)")
    if a.turbidity is None and not a.sky:
        raise errors.KasumiInputError("give --sky SKY (to estimate T) or --turbidity T")
    if a.sky and not os.path.isfile(st.sky_path):
        raise errors.KasumiInputError(f"{a.sky}: sky photo not found")
    if a.airlight_from == "color" and a.airlight_color is None:
        raise errors.KasumiInputError("--airlight-from color needs --airlight-color R G B")
    estimate = None
    turbidities = list(a.turbidity or [])
    for t in turbidities:
        if not (1.0 <= t <= 20.0):
            raise errors.KasumiInputError(f"--turbidity {t}: expected a value in [1, 20]")
    if turbidities:
        st.turbidity = turbidities[0]
    else:
        t0 = time.perf_counter()
        estimate = pipeline.estimate(scene)
        estimate = {"turbidity_sigma": estimate.get("turbidity_sigma"), "inlier_fraction": estimate.get("inlier_fraction"),
                    "sun_source": estimate.get("sun_source"), "estimate_seconds": time.perf_counter() - t0}
    several = len(frames) > 1
    several_t = len(turbidities) > 1
    try:
        digits = name_digits(turbidities) if several_t else 2
    except ValueError as exc:
        raise errors.KasumiInputError(str(exc)) from None
    for f in frames:
        t0 = time.perf_counter()
        scene.frame_set(f)
        pipeline.setup(scene, render=True)  # the only Cycles render of this frame
        for t in turbidities or [None]:
            if t is not None:
                st.turbidity = t  # the property update rewrites the node group; no re-render
            name_t = float(st.turbidity) if t is None else t  # the value as given (the property is float32)
            res = pipeline.recomposite(scene, turbidity_output_path(output_path(out_abs, f, several), name_t, several_t,
                                                                 digits))
            line = {"frame": f, "turbidity": float(st.turbidity), "seconds": time.perf_counter() - t0,
                    "output": res["output"], "seconds_composite": res["seconds"],
                    "airlight_from": st.airlight_from, "height_m": pipeline.node_group.observer_height(scene),
                    "blender": ".".join(map(str, bpy.app.version))}
            if estimate:
                line.update(estimate)
            emit(line)
            t0 = time.perf_counter()
    return 0


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(_argv() if argv is None else argv)
    # stdout is for the JSON lines only: send Blender's render log to stderr
    sys.stdout.flush()
    json_fd = os.dup(1)
    os.dup2(2, 1)

    def emit(obj):
        # strict JSON for pipeline parsers: a NaN/inf (an undefined sigma) becomes null
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in obj.items()}
        os.write(json_fd, (json.dumps(clean, allow_nan=False) + "\n").encode())

    try:
        return run(a, emit)
    except Exception as exc:  # noqa: BLE001  (one line and an exit code, never a traceback)
        code = getattr(exc, "exit_code", None)
        if code is None:
            if isinstance(exc, (OSError, ValueError)):  # a missing/unwritable file, a bad value
                code = EXIT_BAD_INPUT
            elif isinstance(exc, RuntimeError):  # Blender refused (a render or operator failed)
                code = EXIT_IMPOSSIBLE
            else:  # a bug, as the kasumi CLI reports it
                code = EXIT_BUG
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"kasumi batch: error: {msg}\n")
        if os.environ.get("KASUMI_DEBUG"):
            import traceback  # noqa: PLC0415

            traceback.print_exc()
        return int(code)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()


def _purge_session_tempdir() -> None:
    """Remove Blender's session temp folder, which os._exit would leave behind."""
    bpy = sys.modules.get("bpy")
    d = getattr(getattr(bpy, "app", None), "tempdir", "") if bpy else ""
    if d and os.path.basename(os.path.normpath(d)).startswith("blender_") and os.path.isdir(d):
        import shutil  # noqa: PLC0415

        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    try:
        rc = main()
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    sys.stdout.flush()
    sys.stderr.flush()
    _purge_session_tempdir()
    os._exit(rc)  # skip interpreter teardown: a pip-bpy process once hung at exit
