"""
``kasumi composite``: aerial perspective for a render over a photo
=================================================================

- :func:`add_parser`: registers the sub-command.
- :func:`run`: calls :func:`core.compositing.composite_files` and returns its
  JSON summary.
- :func:`summary`: one human-readable line.

The summary's ``warnings`` (what was wrong with the render and what was done
about it) are written to stderr by :func:`core.cli.main.main`, one ``kasumi composite: warning: ...``
line each, with or without ``--json``.

Exit codes: 0 success, 2 bad input, 3 impossible (e.g. no clear sky for the
airlight).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..options import add_arguments
from .main import SUBCOMMANDS

__all__ = ["add_parser", "run", "summary"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "composite",
        help=SUBCOMMANDS["composite"][1],
        description=(
            "Eq. 2-4 of the paper on a Blender render: RENDER.exr is Blender's multilayer EXR "
            "(Combined RGBA + Depth and/or Mist) or a plain RGBA EXR with --depth. Pass --view CAMERA.json "
            "(the Blender camera) for exact ray distances and airlight geometry. Exit 2: bad input; "
            "3: impossible (no clear sky for the airlight)."
        ),
    )
    p.add_argument("--render", required=True, metavar="RENDER.exr", help="premultiplied RGBA render with Depth/Mist")
    p.add_argument("--background", required=True, metavar="PHOTO", help="background photo (PNG/JPEG/TIFF/EXR)")
    p.add_argument("--view", default=None, metavar="CAMERA.json", help="Blender camera JSON (recommended)")
    p.add_argument("--depth", default=None, metavar="DEPTH.exr", help="planar depth EXR for a plain RGBA render")
    add_arguments(
        p,
        "composite",
        overrides={
            "turbidity": {"required": True},
            "airlight_from": {"default_text": "color with --airlight-color, sky with --sky, else background"},
        },
    )
    p.add_argument("--sky", default=None, metavar="SKY", help="fisheye sky photo (for --airlight-from sky)")
    p.add_argument(
        "--sky-options",
        default=None,
        metavar="JSON",
        help="fisheye settings for --sky, e.g. "
        '\'{"north_offset_deg": 180, "projection": "equidistant", "exposure": 1.0}\'',
    )
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")
    p.add_argument("--out", required=True, metavar="OUT.exr|OUT.png", help="output image (never an input file)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from ..compositing import composite_files
    from ..errors import KasumiInputError

    sky_options = None
    if args.sky_options:
        try:
            sky_options = json.loads(args.sky_options)
        except json.JSONDecodeError as exc:
            raise KasumiInputError(f"--sky-options: invalid JSON ({exc.msg})") from None
        if not isinstance(sky_options, dict):
            raise KasumiInputError("--sky-options must be a JSON object")
    source = args.airlight_from
    if source is None:
        source = "color" if args.airlight_color is not None else ("sky" if args.sky is not None else "background")
    if args.airlight_color is not None and source != "color":
        raise KasumiInputError("--airlight-color is only used with --airlight-from color")
    if args.sky is not None and source != "sky":
        raise KasumiInputError("--sky is only used with --airlight-from sky")
    if args.threads is not None and args.threads < 1:
        raise KasumiInputError("--threads must be at least 1")
    result = composite_files(
        args.render,
        args.background,
        args.turbidity,
        args.out,
        depth=args.depth,
        height_m=0.0 if args.height_m is None else args.height_m,
        camera=args.camera,
        view=args.view,
        airlight_from=source,
        sky=args.sky,
        sky_options=sky_options,
        airlight_color=args.airlight_color,
        threads=args.threads,
        max_pixels=args.max_pixels,
    )
    return result


def summary(result: dict[str, Any]) -> str:
    g = result["gamma_range"]
    gr = "n/a" if g["min"] is None else f"{min(g['min']):.3f}..{max(g['max']):.3f}"
    a = result["airlight"]
    return (
        f"wrote {result['output']} ({result['width']}x{result['height']}): T = {result['turbidity']:g}, "
        f"Gamma {gr}, airlight ({a[0]:.3f}, {a[1]:.3f}, {a[2]:.3f}) from {result['airlight_from']}, "
        f"{result['pixels_processed']} px processed, {result['pixels_skipped']} skipped, {result['seconds']:.2f} s"
    )
