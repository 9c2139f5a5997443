"""
``kasumi calibrate-response BRACKET... --out response.json``
===========================================================

Recovers a camera's response curve (code -> linear light per channel) from
an exposure bracket of a static scene, e.g. a clear sky (:mod:`core.io.hdr`),
and writes it as JSON atomically; ``kasumi estimate PHOTO --response
response.json`` then linearizes that camera's single 8-bit photos with it.

Exposure times: ``--exposures``, else EXIF (ExposureTime x ISO / F-number^2);
a bracket without either cannot be calibrated (a response and its power fit
the same photos equally well), exit 2.

- :func:`add_parser`, :func:`run`, :func:`summary`.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..options import add_arguments
from .main import SUBCOMMANDS

__all__ = ["add_parser", "run", "summary"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "calibrate-response",
        help=SUBCOMMANDS["calibrate-response"][1],
        description=(
            "Recover the inverse response curve of an 8-bit camera from three or more photos of one static "
            "scene at different exposures (times from --exposures or EXIF), and write it as JSON for "
            "kasumi estimate --response. Exit 2: bad input (unreadable photos, no exposure times)."
        ),
    )
    p.add_argument("bracket", metavar="PHOTO", nargs="+", help="8-bit photos (JPEG, PNG, TIFF) of one static scene")
    p.add_argument("--out", required=True, metavar="JSON", help="response file to write (atomically)")
    p.add_argument(
        "--degree",
        type=int,
        default=5,
        choices=range(3, 10),
        metavar="N",
        help="degree of the response polynomial, 3-9 (default 5)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_arguments(p, "calibrate-response")
    p.set_defaults(func=run, summary=summary)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import time

    import numpy as np

    from ..errors import KasumiInputError
    from ..io import hdr
    from ..io.outputs import check_output_path

    t0 = time.perf_counter()
    paths = [str(x) for x in args.bracket]
    check_output_path(args.out, paths)
    if not str(args.out).lower().endswith(".json"):
        raise KasumiInputError(f"--out {args.out}: the response is written as JSON; use a .json path")
    if len(paths) < 3:
        raise KasumiInputError(f"a response needs at least three photos at different exposures, got {len(paths)}")
    br = hdr.read_bracket(paths, work_side=hdr.WORK_SIDE)
    times, source = hdr.exposure_times(br, args.exposures, curve=None) if args.exposures else (None, "")
    if times is None:
        from ..io.exif import relative_exposure

        times = relative_exposure(br.exif)
        source = "exif"
        if times is None:
            raise KasumiInputError(
                "the photos carry no EXIF exposure time; give them with --exposures T1 T2 ... "
                "(a response cannot be recovered from estimated exposures)"
            )
    if len(set(times)) < len(times):
        raise KasumiInputError("two photos of the bracket have the same exposure; give --exposures")
    curve = hdr.calibrate_response(br, times, degree=int(args.degree))
    hdr.save_response(args.out, curve, photos=paths, times=times, times_source=source, inputs=paths)
    mid = curve[128]
    return {
        "out": str(args.out),
        "photos": len(paths),
        "exposures": [float(t) for t in times],
        "exposures_from": source,
        "method": "polynomial",
        "degree": int(args.degree),
        "code_128": [float(v) for v in mid],
        "gamma_equivalent": float(np.log(max(float(np.mean(mid)), 1e-9)) / np.log(128 / 255)),
        "seconds": time.perf_counter() - t0,
    }


def summary(r: dict[str, Any]) -> str:
    return (
        f"response written to {r['out']}: {r['photos']} photos, "
        f"exposures {', '.join(f'{t:.4g}' for t in r['exposures'])} "
        f"({r['exposures_from']}); code 128 -> {r['code_128'][1]:.4f} (a gamma of about {r['gamma_equivalent']:.2f}); "
        f"{r['seconds'] * 1000:.0f} ms"
    )
