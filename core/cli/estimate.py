"""
``kasumi estimate SKY``: turbidity from a fisheye sky photo
===========================================================

A thin wrapper around :func:`core.estimation.estimate_turbidity` (the same
function the Blender add-on and batch script call). Its options come from the
schema in :mod:`core.options`.

- :func:`add_parser`: registers the sub-command.
- :func:`options_from_args`: argparse namespace -> EstimateOptions.
- :func:`run`: the sub-command (returns the result dict).
- photo input (:func:`core.estimation.sky_input.load_sky`): several photos are an
  exposure bracket merged (:mod:`core.io.hdr`), a camera RAW is decoded
  linearly (:mod:`core.io.raw`), an 8-bit photo through a calibrated camera
  response, then vignetting divided out (:mod:`core.io.vignetting`).

Several photos (``kasumi estimate A B C``) are one exposure bracket of one
sky: merged at the resolution the estimate needs (JPEGs decoded reduced; the
full size with ``--save-hdr``), pixel options (``--center``, ``--radius``,
``--sun-pixel``) are taken in the photos' own pixels and the result's pixel
positions are given back in them.
- :func:`summary`: the short human summary printed without ``--json``.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from ..options import add_arguments
from .main import SUBCOMMANDS

if TYPE_CHECKING:
    from ..estimation import EstimateOptions

__all__ = ["add_parser", "options_from_args", "run", "summary"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "estimate",
        help=SUBCOMMANDS["estimate"][1],
        description=(
            "Fit the Preetham sky model's luminance ratios to a fisheye sky photo (Levenberg-Marquardt "
            "after a coarse scan, RANSAC against clouds). Sun: --sun-pixel, else --sun-zenith/--sun-azimuth, "
            "else --lat/--lon/--time, else detected in the image. Exit 2: bad input; 3: no honest estimate."
        ),
    )
    p.add_argument(
        "sky",
        metavar="SKY",
        nargs="+",
        help="sky photo: EXR, HDR, PNG, JPEG, TIFF (8/16 bit) or camera RAW (.dng, .cr2, .nef, .arw, ...); "
        "several photos are an exposure bracket of one sky, merged into one linear HDR",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_arguments(p, "estimate")
    p.add_argument("--diagnostics", metavar="PNG", help="write a diagnostics image")
    p.set_defaults(func=run, summary=summary)


def options_from_args(args: argparse.Namespace) -> EstimateOptions:
    """EstimateOptions of the options given (the schema's defaults for the rest), checked."""
    from ..estimation import EstimateOptions
    from ..options import check_projection

    check_projection(vars(args))  # an option of another projection is refused, not ignored
    opts = EstimateOptions.from_namespace(args)
    opts.check()
    return opts


def run(args: argparse.Namespace) -> dict[str, Any]:
    from ..estimation import estimate_turbidity
    from ..estimation.sky_input import load_sky, unscale_result
    from ..threads import pin_opencv

    opts = options_from_args(args)
    pin_opencv()  # one thread: the ensemble's members may then run in a second process (core.estimation.members)
    paths = list(args.sky) if isinstance(args.sky, (list, tuple)) else [args.sky]
    extra = {
        k: getattr(args, k, None)
        for k in ("exposures", "save_hdr", "response", "vignetting", "lens", "focal_length_mm", "aperture")
    }
    if len(paths) == 1 and not any(v for k, v in extra.items() if k != "focal_length_mm") and not _is_raw(paths[0]):
        return _with_orientation(estimate_turbidity(paths[0], opts), paths[0])  # the plain path
    if opts.diagnostics:
        from ..io.outputs import check_output_path

        check_output_path(opts.diagnostics, paths)
    img, eopts, scale, info = load_sky(paths, opts, **extra)
    r = estimate_turbidity(img, eopts)
    r = unscale_result(r, scale)
    r["decode_seconds"] = info["load_seconds"]
    r["seconds"] = float(r.get("seconds", 0.0)) + info["load_seconds"]
    if len(paths) > 1:
        r["bracket"] = {k: v for k, v in info.items() if k not in ("load_seconds", "warnings")}
    elif info.get("vignetting") or info.get("lens"):
        r["vignetting_correction"] = info.get("lens") or info.get("vignetting")
    warnings = list(r.get("warnings", []))
    if extra["response"]:  # linearized with the camera's own curve, not the sRGB guess the estimator warns about
        warnings = [w for w in warnings if "decoded as sRGB" not in w]
    r["warnings"] = warnings + list(info.get("warnings", [])) + [n for n in img.notes if "left out" in n]
    return r


def _with_orientation(r: dict[str, Any], path: str) -> dict[str, Any]:
    """``exif_orientation`` of an 8/16-bit JPEG or TIFF (its pixels were turned as viewers show them)."""
    from ..io.orientation import describe, orientation_of

    if str(path).lower().endswith((".jpg", ".jpeg", ".tif", ".tiff")):
        code = orientation_of(path)
        r["exif_orientation"] = {"tag": code, "applied": describe(code)}
    return r


def _is_raw(path: str) -> bool:
    from ..io.raw import is_raw

    return is_raw(path)


def summary(r: dict[str, Any]) -> str:
    lines = [
        f"turbidity T = {r['turbidity']:.3f} +- {r['turbidity_sigma']:.3f} (1 sigma)",
        f"sun: zenith {r['sun_zenith_deg']:.2f} deg, azimuth {r['sun_azimuth_deg']:.2f} deg, "
        f"pixel ({r['sun_pixel'][0]:.1f}, {r['sun_pixel'][1]:.1f}), from {r['sun_source']}",
        f"clear sky: {100 * r['inlier_fraction']:.0f} % of {r['samples_used']} samples, "
        f"residual RMS {r['residual_rms']:.4f}",
        f"time: {r['seconds'] * 1000:.0f} ms (decode {r.get('decode_seconds', 0) * 1000:.0f} ms)",
    ]
    if r.get("sun_disagreement_deg") is not None:
        lines.append(f"sun found in the image is {r['sun_disagreement_deg']:.2f} deg from the place/time position")
    b = r.get("bracket")
    if b:
        t = ", ".join(f"{x:.4g}" for x in b["exposures"])
        lines.append(
            f"bracket: {len(b['exposures'])} photos merged at {b['merged_size'][0]}x{b['merged_size'][1]}, "
            f"exposures {t} ({b['exposures_from']}), {b['response_from']} response"
        )
    if r.get("diagnostics"):
        lines.append(f"diagnostics: {r['diagnostics']}")
    return "\n".join(lines)
