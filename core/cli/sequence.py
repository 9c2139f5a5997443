"""
``kasumi estimate-sequence SOURCE``: turbidity over a sky sequence (time-lapse)
===============================================================================

A thin wrapper around :func:`core.sequence.estimate_sequence` (the same
function the Blender operator *Estimate Sky Sequence* and ``addon/batch.py
--sky PATTERN`` call). ``SOURCE`` is a folder (its image files in natural name
order) or a ``sky_####.jpg`` pattern. Every option comes from the schema in
:mod:`core.options`: the estimate's options (applied to every photo; the sun
from ``--lat``/``--lon`` and each photo's own time) and the "sky sequence"
group (``--map-by``, ``--start-frame``, ``--fps``, ``--start-time``,
``--utc-offset``, ``--smoothing``, ``--outlier-sigma``).

``--json`` prints one JSON object: ``frames`` (one per photo: ``file``,
``frame``, ``time``, ``turbidity``, ``sigma``, ``smoothed``,
``smoothed_sigma``, ``status`` ok | outlier | refused | skipped, ``reason``,
``z``, ``bridged``, the sun), ``counts``, ``frame_range``, the sequence
options, ``filter`` and ``diagnostics``. Exit 0 when at least one photo was
estimated; 2 bad input (no photos, a missing time, an unreadable photo); 3
when the estimator refused every photo; 130 interrupted (Ctrl-C: photos finished so
far stay in ``--frame-dir``, and a rerun with it estimates only the others).

``--workers N`` (default: the machine's cores) estimates N photos at a time,
one process each (this one and N - 1 workers it starts before it reads its
inputs), each pinned to one thread; ``--workers 1`` is one process and one
thread; every N gives the same values bit for bit, in the photos' order. On a
terminal, stderr shows one progress line.

- :func:`add_parser`, :func:`run`, :func:`summary`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from ..options import add_arguments
from .main import SUBCOMMANDS

if TYPE_CHECKING:
    from ..estimation import EstimateOptions
    from ..sequence import SequenceOptions

__all__ = ["add_parser", "run", "summary"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "estimate-sequence",
        help=SUBCOMMANDS["estimate-sequence"][1],
        description=(
            "Estimate T of every photo of an all-sky camera's sequence, map the photos to render frames (in order "
            "or by their times) and smooth T with each photo's 1-sigma (a robust cubic smoothing spline; photos "
            "the estimator refuses and outliers are bridged by the curve and marked). Exit 2: bad input; 3: every "
            "photo refused."
        ),
    )
    p.add_argument(
        "source",
        metavar="SOURCE",
        help="a folder of sky photos (natural name order) or a pattern such as sky_####.jpg ('#' run: the "
        "zero-padded frame number, as Blender writes it)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_arguments(p, "estimate-sequence")
    p.add_argument("--diagnostics", metavar="PNG", help="write a plot of T and sigma over the frames")
    g = p.add_argument_group("running")
    g.add_argument(
        "--workers",
        type=_workers,
        metavar="N",
        help="photos estimated at once, one process each (default: the machine's cores); 1: one process, one "
        "thread; the results are the same bit for bit",
    )
    g.add_argument(
        "--frame-dir",
        metavar="DIR",
        help="keep one JSON record per photo in DIR as each is done; a rerun (after Ctrl-C, say) estimates only "
        "the photos without a valid record",
    )
    p.set_defaults(func=run, summary=summary)


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers {text!r} is not a whole number") from None
    if not 1 <= n <= 256:
        raise argparse.ArgumentTypeError(f"--workers {n}: expected a whole number in [1, 256]")
    return n


def _progress() -> Callable[[float, str], None] | None:
    """A progress line per photo on stderr when it is a terminal (never mixed into stdout)."""
    if not sys.stderr.isatty():
        return None

    def show(fraction: float, message: str) -> None:
        sys.stderr.write(f"\r\x1b[Kkasumi estimate-sequence: {100 * fraction:3.0f}% {message}")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def options_from_args(args: argparse.Namespace) -> tuple[EstimateOptions, SequenceOptions]:
    """``(EstimateOptions, SequenceOptions)`` of the options given (the schema's defaults for the rest), checked."""
    from ..estimation import EstimateOptions
    from ..options import check_projection
    from ..sequence import SequenceOptions

    check_projection(vars(args))  # an option of another projection is refused, not ignored
    seq = SequenceOptions.from_mapping(vars(args))
    seq.check()
    return EstimateOptions.from_namespace(args), seq


def run(args: argparse.Namespace) -> dict[str, Any]:
    from ..sequence.pool import default_workers, start_workers

    # the other workers start first: they import the estimator while this process imports it and checks the inputs
    with start_workers(args.workers or default_workers()) as workers:
        from ..sequence import estimate_sequence

        opts, seq = options_from_args(args)
        opts.diagnostics = None  # --diagnostics is the sequence's plot
        return estimate_sequence(
            args.source,
            opts,
            seq,
            diagnostics=args.diagnostics,
            progress=_progress(),
            workers=workers,
            frame_dir=args.frame_dir,
        ).to_dict()


def summary(r: dict[str, Any]) -> str:
    c = r["counts"]
    lines = [
        f"{len(r['frames'])} photos: {c['ok']} ok, {c['outlier']} outlier, {c['refused']} refused, "
        f"{c['skipped']} skipped; frames {r['frame_range'][0]}-{r['frame_range'][1]} ({r['map_by']})",
        f"{'frame':>7}  {'T raw':>7} {'sigma':>6}  {'T smooth':>8} {'sigma':>6}  status    file",
    ]
    for f in r["frames"]:
        raw = f"{f['turbidity']:7.3f} {f['sigma']:6.3f}" if f["turbidity"] is not None else f"{'-':>7} {'-':>6}"
        sm = f"{f['smoothed']:8.3f} {f['smoothed_sigma']:6.3f}" if f["smoothed"] is not None else f"{'-':>8} {'-':>6}"
        frame = f"{f['frame']:7d}" if f["frame"] is not None else f"{'-':>7}"
        lines.append(f"{frame}  {raw}  {sm}  {f['status']:<8}  {os.path.basename(f['path'])}")
    lines.append(
        f"filter: smoothing {r['filter']['smoothing']:g} photos, outliers beyond "
        f"{r['filter']['outlier_sigma']:g} sigma; {r['seconds']:.1f} s"
    )
    if r.get("diagnostics"):
        lines.append(f"diagnostics: {r['diagnostics']}")
    return "\n".join(lines)
