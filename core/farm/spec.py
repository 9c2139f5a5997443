"""
``kasumi farm bundle``'s options -> a checked :class:`core.farm.bundle.JobSpec`
===============================================================================

The options are the batch script's (``addon/batch.py``: its files and frames
and every sky-photo, sequence and compositing option of the one schema in
:mod:`core.options`) plus the farm's own (``--chunk``, ``--sky-chunk``,
``--blender``, ``--extension-zip``, ``--work-dir``, ``--name``). They are
checked as the batch checks them, with its messages and exit code 2, before
the bundle is written: the frames, the output's type, the inputs, a sky
sequence's photos, times and frames (:func:`core.sequence.plan_sequence`), the
estimate's options. The estimate runs on the farm with the options given here
(the schema's defaults for the rest), not with the .blend's sidebar values:
*Export farm job...* in Blender passes the sidebar's values as options.

Public: :data:`FARM_ONLY_KEYS`, :func:`add_farm_arguments`, :func:`option_words`, :func:`make_spec`.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Container, Mapping
from typing import TYPE_CHECKING, Any, NoReturn

from .. import options as O
from ..errors import KasumiInputError
from .bundle import JobSpec

if TYPE_CHECKING:
    from ..sequence.estimate import SequencePlan

__all__ = ["OUTPUT_TYPES", "add_farm_arguments", "make_spec", "option_words", "parse_bundle_words"]

OUTPUT_TYPES = (".exr", ".png", ".jpg", ".jpeg")
"""The batch script's output types."""

SEQUENCE_KEYS = ("map_by", "start_frame", "start_time", "utc_offset_h", "smoothing", "outlier_sigma", "fps")


def add_farm_arguments(p: argparse.ArgumentParser) -> None:
    """The batch's files-and-frames options, the schema's batch options and ``--fps``, and the farm's own."""
    g = p.add_argument_group("files and frames (as addon/batch.py takes them)")
    g.add_argument("--blend", required=True, help="the .blend to render (self-contained: packed or relative files)")
    g.add_argument("--sky", help="a sky photo, or a sky sequence: a folder or a pattern such as 'sky_####.jpg'")
    g.add_argument("--background", required=True, help="background photo the render is composited over")
    g.add_argument("--output", required=True, help="output image (.png, .exr or .jpg); '#' -> frame number")
    O.add_arguments(p, "batch", overrides={"turbidity": {"nargs": 1}, "frames": {"required": True}})
    fps = O.option("fps")
    p.add_argument(*fps.flags, dest=fps.key, type=O._SchemaType(fps), metavar="X", help=fps.help + " (default 24)")
    f = p.add_argument_group("farm")
    f.add_argument("--chunk", type=int, default=1, metavar="N", help="frames per Render task (default 1)")
    f.add_argument("--sky-chunk", type=int, default=4, metavar="N", help="photos per Estimate sky task (default 4)")
    f.add_argument(
        "--blender", required=True, metavar="EXE", help="Blender on the workers, or a Python with the bpy module"
    )
    f.add_argument(
        "--blender-version",
        metavar="X.Y",
        help="the workers' Blender version when --blender is not on this machine (no probe; a name starting with "
        "'blender' is a Blender binary, anything else a Python with bpy)",
    )
    f.add_argument("--extension-zip", metavar="ZIP", help="the Kasumi extension zip (default: found in dist/ or built)")
    f.add_argument("--work-dir", metavar="DIR", help="the sky records and T curve (default: OUTPUT_DIR/kasumi_sky)")
    f.add_argument("--name", help="the job's name (default: the .blend's name)")


def option_words(values: Mapping[str, Any], keys: Container[str]) -> list[str]:
    """Command-line words of the schema options in ``keys`` that are given in ``values`` (floats exactly)."""
    words: list[str] = []
    for opt in O.OPTIONS:
        v = values.get(opt.key)
        if opt.key not in keys or v is None or v is False:
            continue
        if opt.kind == "bool":
            words.append(opt.flag)
            continue
        items = v if isinstance(v, (list, tuple)) else [v]
        words += [opt.flag, *(repr(float(x)) if isinstance(x, float) else str(x) for x in items)]
    return words


def _frames(spec: object) -> range:
    """The schema's ``--frames`` (:func:`core.options.parse_frames`): Blender's frames, as a lazy range."""
    return O.parse_frames(spec)


def _check_files(a: argparse.Namespace, sequence: bool) -> None:
    ext = os.path.splitext(a.output)[1].lower()
    if os.path.isdir(a.output):
        raise KasumiInputError(
            f"--output {a.output}: is a folder; give a file name such as {os.path.join(a.output, 'frame_####.png')}"
        )
    if ext not in OUTPUT_TYPES:
        raise KasumiInputError(f"--output {a.output}: unsupported type {ext or '(none)'!r}; use .exr, .png or .jpg")
    for path, what in (
        (a.blend, "no such .blend"),
        (a.background, "background photo not found"),
        (None if sequence else a.sky, "sky photo not found"),
    ):
        if path and not os.path.isfile(path):
            raise KasumiInputError(f"{path}: {what}")


def _check_compositing(a: argparse.Namespace) -> None:
    if a.airlight_color is not None and a.airlight_from not in (None, "color"):
        raise KasumiInputError("--airlight-color is only used with --airlight-from color")
    if a.airlight_from == "color" and a.airlight_color is None:
        raise KasumiInputError("--airlight-from color needs --airlight-color R G B")
    if a.airlight_from == "sky" and not a.sky:
        raise KasumiInputError("--airlight-from sky needs --sky SKY (the fisheye sky photo)")
    if (a.center is None) != (a.radius is None):
        raise KasumiInputError("--center and --radius go together")
    if a.camera is not None and (os.path.exists(a.camera) or os.path.splitext(a.camera)[1].lower() in (".csv", ".txt")):
        raise KasumiInputError(f"--camera {a.camera}: on the farm give a camera's name (a CSV file is not carried)")
    if a.turbidity is None and not a.sky and a.sky_from in (None, "photo"):
        raise KasumiInputError("give --sky SKY (to estimate T), --sky-from world or background, or --turbidity T")


def _check_sequence(a: argparse.Namespace, frames: range) -> SequencePlan:
    """The sequence's plan (photos, times, frames), checked as ``estimate-sequence`` and the batch check it."""
    from ..estimation import EstimateOptions
    from ..sequence import SequenceOptions, plan_sequence

    if a.turbidity:
        raise KasumiInputError("--turbidity and a sky sequence exclude each other: the sequence keys T per frame")
    if a.airlight_from == "sky":
        raise KasumiInputError("--airlight-from sky takes one sky photo, not a sequence; use background or color")
    if a.sky_from in ("world", "background"):
        raise KasumiInputError(f"--sky-from {a.sky_from} estimates T once: it excludes --turbidity and a sky sequence")
    seq = SequenceOptions.from_mapping(vars(a))
    plan = plan_sequence(a.sky, EstimateOptions.from_namespace(a), seq)
    keyed = sorted(s.frame for s in plan.slots if s.frame is not None)
    outside = [f for f in frames if not keyed[0] <= f <= keyed[-1]]
    if outside:
        raise KasumiInputError(
            f"--frames: frame(s) {outside[0]}-{outside[-1]} lie outside the sky sequence's frames "
            f"{keyed[0]}-{keyed[-1]}; change --frames or --start-frame"
        )
    return plan


def _sequence_source(sky: str) -> tuple[str, str]:
    """``(folder, pattern)`` of a sequence ('.' for a folder's every photo)."""
    path = os.path.abspath(sky)
    if os.path.isdir(path):
        return path, "."
    return os.path.dirname(path), os.path.basename(path)


def make_spec(a: argparse.Namespace, *, kind: str, extension_zip: str | None) -> JobSpec:
    """The checked job of ``kasumi farm bundle``'s namespace (``kind``: blender | python; ``extension_zip`` None:
    checked later, the spec's is then "")."""
    from ..sequence import is_sequence

    if a.chunk < 1 or a.sky_chunk < 1:
        raise KasumiInputError(f"--chunk {a.chunk} / --sky-chunk {a.sky_chunk}: expected whole numbers >= 1")
    frames = _frames(a.frames)
    sequence = bool(a.sky) and is_sequence(a.sky)
    if not sequence:
        given = [O.option(k).flag for k in SEQUENCE_KEYS if getattr(a, k, None) is not None]
        if given:
            raise KasumiInputError(f"{given[0]} is for a sky sequence: give --sky FOLDER or --sky 'sky_####.jpg'")
    _check_compositing(a)
    _check_files(a, sequence)
    if extension_zip is not None and not os.path.isfile(extension_zip):
        raise KasumiInputError(f"--extension-zip {extension_zip}: no such file")
    values = vars(a)
    estimate_keys = {o.key for o in O.options_for("estimate-sequence")}
    batch_keys = {o.key for o in O.options_for("batch")} - {"frames"}  # (each Render task gives its own)
    out = os.path.abspath(a.output)
    common: dict[str, Any] = {
        "name": a.name or os.path.splitext(os.path.basename(a.blend))[0],
        "blend": os.path.abspath(a.blend),
        "background": os.path.abspath(a.background),
        "output_dir": os.path.dirname(out),
        "output_name": os.path.basename(out),
        "frames": f"{frames[0]}-{frames[-1]}",
        "blender": a.blender,
        "kind": kind,
        "extension_zip": os.path.abspath(extension_zip) if extension_zip else "",
        "chunk": a.chunk,
        "sky_chunk": a.sky_chunk,
    }
    if not sequence:
        from ..estimation import EstimateOptions

        EstimateOptions.from_namespace(a).check()
        words = option_words(values, batch_keys)
        return JobSpec(**common, render_args=tuple(words), sky_photo=os.path.abspath(a.sky) if a.sky else None)
    plan = _check_sequence(a, frames)
    folder, pattern = _sequence_source(a.sky)
    return JobSpec(
        **common,
        render_args=tuple(option_words(values, batch_keys - estimate_keys)),
        estimate_args=tuple(option_words(values, estimate_keys)),
        sky_folder=folder,
        sky_pattern=pattern,
        photos=len(plan.photos),
        work_dir=os.path.abspath(a.work_dir) if a.work_dir else os.path.join(os.path.dirname(out), "kasumi_sky"),
    )


def parse_bundle_words(words: list[str]) -> argparse.Namespace:
    """``kasumi farm bundle``'s namespace of command-line words (without OUT_DIR), or KasumiInputError with
    argparse's one line (the *Export farm job...* operator: Blender must not exit on a bad value)."""

    class _Parser(argparse.ArgumentParser):
        def error(self, message: str) -> NoReturn:
            raise KasumiInputError(O.argparse_message(message))

    p = _Parser(prog="kasumi farm bundle", add_help=False)
    add_farm_arguments(p)
    return p.parse_args(words)
