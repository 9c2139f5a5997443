"""
A batch run: check, prepare, estimate, render every frame, one JSON line each
=============================================================================

:func:`main` is ``addon/batch.py``: the options are checked before Blender
opens the .blend (:mod:`.args`), the scene prepared (:mod:`.scene`), T
estimated once, per frame from a sky sequence, or given; Match the Lighting
run once when asked; then every frame rendered through the Kasumi group and
re-composited at each ``--turbidity`` (the extension's
:mod:`addon.pipeline.render`). stdout carries only the JSON lines (Blender's
render log goes to stderr); errors are one line and an exit code
(:mod:`.common`); Ctrl-C is :mod:`.interrupts`'.

Public: :func:`main`, :func:`run`, :func:`script_main`.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import sys
import time
import warnings

from .args import build_parser, check_options, sequence_options
from .common import EXIT_BAD_INPUT, EXIT_IMPOSSIBLE, EXIT_INTERNAL_ERROR, EXIT_INTERRUPTED, core_module, one_line
from .interrupts import Interrupted, Interrupts, purge_session_tempdir
from .outputs import frame_outputs, make_folders, publish_cache
from .scene import prepare

__all__ = ["main", "run", "script_main"]


def _argv() -> list[str]:
    argv = sys.argv
    if "--" in argv:
        return argv[argv.index("--") + 1 :]
    # Blender's binary imports bpy before it runs a --python script; under a plain Python (pip bpy) it is not
    # imported yet, and importing it here (0.7 s) would only delay the option checks that come before it
    bpy = sys.modules.get("bpy")
    if (
        bpy is not None
        and bpy.app.background
        and getattr(bpy.app, "binary_path", "")
        and os.path.basename(argv[0]).startswith("blender")
    ):
        return []  # inside Blender without "--": no options
    return argv[1:]


def _estimate_sequence(state, a, interrupts):
    """Estimate the sky sequence and key T per frame (addon/sky/sequence.py); returns frame -> the JSON line's fields.

    A Ctrl-C stops it before the next photo (``interrupts.check`` raises from the core's cancel hook)."""
    seq = importlib.import_module(state["addon"] + ".sky.sequence")
    return seq.estimate_for_batch(
        state["scene"],
        os.path.abspath(a.sky),
        state["overrides"],
        sequence_options(a),
        state["frames"],
        cancel=lambda: interrupts.check() or False,
    )


def _estimate(state) -> dict:
    t0 = time.perf_counter()
    res = importlib.import_module(state["addon"] + ".sky.estimate").estimate(
        state["scene"], overrides=state["overrides"]
    )
    return {
        "turbidity_sigma": res.get("turbidity_sigma"),
        "inlier_fraction": res.get("inlier_fraction"),
        "sun_source": res.get("sun_source"),
        "estimate_seconds": time.perf_counter() - t0,
    }


def _match_lighting(state, estimate):
    """Match the Lighting (addon/sky/lighting.py) once, before the first render; its summary joins every JSON line."""
    lighting = importlib.import_module(state["addon"] + ".sky.lighting")
    errors = importlib.import_module(state["addon"].rsplit(".", 1)[0] + ".core.errors")
    try:
        lighting.resolve_sun(state["scene"])
    except errors.KasumiInputError:  # the sidebar's words name its buttons: say it in the batch's
        raise errors.KasumiInputError(
            "--match-lighting needs the sun: give --sun-zenith and --sun-azimuth, or --lat, --lon and --time, "
            "or --sky SKY to estimate T and find the sun in it (--turbidity sets T only)"
        ) from None
    res = lighting.match_lighting(state["scene"])
    extra = {"lighting": res["summary"], "lighting_changes": res["changes"]}
    if callable(estimate):
        return lambda f: {**estimate(f), **extra}
    return {**(estimate or {}), **extra}


def _render_all(state, a, emit, interrupts, estimate) -> None:
    """One render per frame through the Kasumi group; several T of one frame re-composite one render.

    Frame by frame from the lazy range: the first frame starts at once whatever the range's length."""
    scene, render, frames = state["scene"], state["render"], state["frames"]
    Bad = core_module("errors").KasumiInputError
    t0 = time.perf_counter()
    for i, f in enumerate(frames):
        outs = frame_outputs(state["template"], frames, state["turbidities"], f)
        partials = [state["verify"].partial_path(o) for _, _, o in outs]
        interrupts.temp += partials
        make_folders([o for _, _, o in outs], Bad)
        scene.frame_set(f)  # the frame handler prepares a moving camera's maps
        if i == 0:
            render.setup(scene)  # wires the group (no render)
        # several T re-composite one render; with --cache the last frame's passes stay too (as --help says)
        last = a.cache and f == frames[-1]
        passes = render.render_passes(scene) if len(outs) > 1 or last else None
        if passes:
            _warn_invalid_depth(passes, f)
        interrupts.check()
        for _, t, out in outs:
            t0 = _render_one(state, emit, interrupts, estimate, (f, t, out, passes), t0)
        for p in partials:
            interrupts.temp.remove(p)


def _warn_invalid_depth(passes: str, frame: int) -> None:
    """The CLI's warning for NaN or negative depth (pixel count and share), read from the frame's passes."""
    _, dpass, kind, _ = core_module("compositing.pipeline").load_render(passes)
    check = core_module("compositing.depth_check")
    warning = check.invalid_depth_warning(check.count_invalid_depth(dpass), int(dpass.size), kind=kind)
    if warning:
        sys.stderr.write(f"kasumi batch: warning: frame {frame}: {warning}\n")


def _render_one(state, emit, interrupts, estimate, job, t0) -> float:
    """One output of a frame (rendered, or re-composited from the frame's passes); its JSON line."""
    import bpy

    scene, render = state["scene"], state["render"]
    f, t, out, passes = job
    if t is not None:
        render.override_turbidity(scene, t)
    check = interrupts.check  # a Ctrl-C during the render: no output
    res = render.recomposite(scene, passes, out, check) if passes else render.render_frame(scene, out, check)
    interrupts.check()
    line = {
        "frame": f,
        "turbidity": _turbidity_now(scene, state["wiring"]),
        "seconds": time.perf_counter() - t0,
        "output": res["output"],
        "seconds_composite": res["seconds"],
        "airlight_from": scene.kasumi.airlight_from,
        "height_m": state["compat"].observer_height(scene),
        "blender": ".".join(map(str, bpy.app.version)),
    }
    if estimate:
        line.update(estimate(f) if callable(estimate) else estimate)  # a sequence: this frame's own
    emit(line)
    return time.perf_counter()


def _turbidity_now(scene, wiring) -> float:
    """T as this frame's render used it (keys and drivers evaluated)."""
    owner, prop = wiring.turbidity_owner(scene)
    return float(getattr(owner, prop))


def run(a, emit, interrupts=None) -> int:
    interrupts = interrupts or Interrupts()
    overrides = check_options(a)
    interrupts.check()
    try:
        state = prepare(a, interrupts, overrides)
        turbidities = list(a.turbidity or [])
        estimate = None if turbidities else _estimate_sequence(state, a, interrupts) if a.sequence else _estimate(state)
        interrupts.check()
        if a.match_lighting:
            estimate = _match_lighting(state, estimate)
        _render_all(state, a, emit, interrupts, estimate)
        if a.cache:
            publish_cache(state["cache"], a.cache)
    finally:
        interrupts.remove_temp()
    return 0


def _exit_code(exc: BaseException) -> int:
    code = getattr(exc, "exit_code", None)
    if code is not None:
        return int(code)
    if isinstance(exc, (OSError, ValueError)):  # a missing/unwritable file, a bad value
        return EXIT_BAD_INPUT
    if isinstance(exc, RuntimeError):  # Blender refused (a render or operator failed)
        return EXIT_IMPOSSIBLE
    return EXIT_INTERNAL_ERROR  # a bug, as the kasumi CLI reports it


def main(argv: list[str] | None = None) -> int:
    warnings.filterwarnings("ignore", message=".*Matplotlib.*")  # colour-science's, as in the kasumi CLI
    interrupts = Interrupts()
    interrupts.install()
    try:
        try:
            a = build_parser().parse_args(_argv() if argv is None else argv)
        except SystemExit as exc:  # --help (0) or a bad option (2, one line written)
            return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        return _main(a, interrupts)
    finally:
        interrupts.uninstall()


def _main(a, interrupts) -> int:
    # stdout is for the JSON lines only: send Blender's render log to stderr
    sys.stdout.flush()
    json_fd = os.dup(1)
    os.dup2(2, 1)

    def emit(obj):
        # strict JSON for pipeline parsers: a NaN/inf (an undefined sigma) becomes null
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in obj.items()}
        os.write(json_fd, (json.dumps(clean, allow_nan=False) + "\n").encode())

    try:
        return run(a, emit, interrupts)
    except (Interrupted, KeyboardInterrupt):
        if interrupts.announce():
            sys.stderr.write("kasumi batch: interrupted\n")
        return EXIT_INTERRUPTED
    except Exception as exc:
        sys.stderr.write(f"kasumi batch: error: {one_line(exc)}\n")
        if os.environ.get("KASUMI_DEBUG"):
            import traceback

            traceback.print_exc()
        return _exit_code(exc)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()


def script_main() -> None:
    """``python addon/batch.py ...`` / ``blender --python addon/batch.py -- ...``: run, then exit at once."""
    try:
        rc = main()
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    sys.stdout.flush()
    sys.stderr.flush()
    purge_session_tempdir()
    os._exit(rc)  # skip interpreter teardown: a pip-bpy process once hung at exit
