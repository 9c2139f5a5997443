"""
``kasumi estimate SKY``: turbidity from a fisheye sky photo
===========================================================

A thin wrapper around :func:`core.estimation.estimate_turbidity` (the same
function the Blender add-on and batch script call).

- :func:`add_parser`: registers the sub-command.
- :func:`options_from_args`: argparse namespace -> EstimateOptions.
- :func:`run`: the sub-command (returns the result dict).
- :func:`summary`: the short human summary printed without ``--json``.
"""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "options_from_args", "run", "summary"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="estimate the atmospheric turbidity T from an upward fisheye sky photo",
        description=(
            "Fit the Preetham sky model's luminance ratios to a fisheye sky photo (Levenberg-Marquardt "
            "after a coarse scan, RANSAC against clouds). Sun: --sun-pixel, else --sun-zenith/--sun-azimuth, "
            "else --lat/--lon/--time, else detected in the image. Exit 2: bad input; 3: no honest estimate."
        ),
    )
    p.add_argument("sky", metavar="SKY", help="sky photo: EXR, HDR, PNG, JPEG or TIFF (8/16 bit)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    g = p.add_argument_group("fisheye")
    g.add_argument("--projection", default="equidistant", choices=("equidistant", "equisolid", "orthographic", "stereographic"))
    g.add_argument("--fov", type=float, default=180.0, metavar="DEG", help="full field of view (default 180)")
    g.add_argument("--center", type=float, nargs=2, metavar=("X", "Y"), help="image-circle centre in pixels (default: detected)")
    g.add_argument("--radius", type=float, metavar="R", help="image-circle radius in pixels at the FOV edge (default: detected)")
    g.add_argument("--north-offset", type=float, default=0.0, metavar="DEG", help="north is rotated DEG clockwise from image-up (default 0)")
    g.add_argument("--mirror", action="store_true", help="east is image-right (default: east image-left, the sky seen from below)")
    s = p.add_argument_group("sun")
    s.add_argument("--sun-pixel", type=float, nargs=2, metavar=("X", "Y"), help="sun position in pixels (OpenCV: (0,0) = centre of the top-left pixel)")
    s.add_argument("--sun-zenith", type=float, metavar="DEG")
    s.add_argument("--sun-azimuth", type=float, metavar="DEG", help="from north towards east")
    s.add_argument("--lat", type=float, metavar="DEG", help="latitude, north positive")
    s.add_argument("--lon", type=float, metavar="DEG", help="longitude, east positive")
    s.add_argument("--time", metavar="ISO8601", help="e.g. 2017-05-20T08:00:00-07:00 (the UTC offset is required)")
    s.add_argument("--elevation", type=float, default=0.0, metavar="M", help="observer elevation in metres")
    d = p.add_argument_group("decoding")
    d.add_argument("--gamma", type=float, metavar="G", help="decode 8/16-bit images as code**G instead of sRGB")
    d.add_argument("--linear", action="store_true", help="8/16-bit images are already linear")
    d.add_argument("--colourspace", "--colorspace", default="sRGB", help="RGB primaries for luminance (colour-science name, default sRGB)")
    e = p.add_argument_group("estimation")
    e.add_argument("--samples", type=int, default=600, help="sample points on the dome (default 600)")
    e.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    e.add_argument("--diagnostics", metavar="PNG", help="write a diagnostics image")
    p.set_defaults(func=run, summary=summary)


def options_from_args(args: argparse.Namespace):
    from ..estimation import EstimateOptions  # noqa: PLC0415

    return EstimateOptions(
        projection=args.projection,
        fov_deg=args.fov,
        center=tuple(args.center) if args.center else None,
        radius=args.radius,
        north_offset_deg=args.north_offset,
        mirror=args.mirror,
        sun_pixel=tuple(args.sun_pixel) if args.sun_pixel else None,
        sun_zenith_deg=args.sun_zenith,
        sun_azimuth_deg=args.sun_azimuth,
        latitude=args.lat,
        longitude=args.lon,
        time=args.time,
        elevation_m=args.elevation,
        gamma=args.gamma,
        linear=args.linear,
        colourspace=args.colourspace,
        samples=args.samples,
        seed=args.seed,
        diagnostics=args.diagnostics,
    )


def run(args: argparse.Namespace) -> dict:
    from ..estimation import estimate_turbidity  # noqa: PLC0415

    return estimate_turbidity(args.sky, options_from_args(args))


def summary(r: dict) -> str:
    lines = [
        f"turbidity T = {r['turbidity']:.3f} +- {r['turbidity_sigma']:.3f} (1 sigma)",
        f"sun: zenith {r['sun_zenith_deg']:.2f} deg, azimuth {r['sun_azimuth_deg']:.2f} deg, "
        f"pixel ({r['sun_pixel'][0]:.1f}, {r['sun_pixel'][1]:.1f}), from {r['sun_source']}",
        f"clear sky: {100 * r['inlier_fraction']:.0f} % of {r['samples_used']} samples, residual RMS {r['residual_rms']:.4f}",
        f"time: {r['seconds'] * 1000:.0f} ms (decode {r.get('decode_seconds', 0) * 1000:.0f} ms)",
    ]
    if r.get("sun_disagreement_deg") is not None:
        lines.append(f"sun found in the image is {r['sun_disagreement_deg']:.2f} deg from the place/time position")
    lines += [f"warning: {w}" for w in r.get("warnings", [])]
    if r.get("diagnostics"):
        lines.append(f"diagnostics: {r['diagnostics']}")
    return "\n".join(lines)
