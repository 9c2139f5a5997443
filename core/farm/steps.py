"""
The farm job's steps: Estimate sky, Smooth, Render
==================================================

What each task of the job bundle runs (:mod:`core.farm.bundle` writes the
template; :mod:`core.farm.runner` calls :func:`main` on the worker with the
installed extension's core). The steps use the one implementation of
:mod:`core.sequence` that ``kasumi estimate-sequence`` and ``addon/batch.py
--sky PATTERN`` use, and the batch script itself for the render:

``estimate --photos CHUNK --sky SOURCE --work-dir DIR --args JSON``
    The photos numbered CHUNK (``3-5``: the 3rd to 5th photo of the sequence
    in its order, 1-based) estimated by :func:`core.sequence.estimate_photo`,
    each written to ``DIR/frames/<photo>.json`` atomically
    (:mod:`core.sequence.records`). A photo whose record is there with the
    same fingerprint is skipped; a photo that cannot be read fails the task
    (exit 2, its one-line reason), the other tasks are unaffected.
``smooth --sky SOURCE --work-dir DIR --args JSON``
    Every photo's record -> :func:`core.sequence.assemble_sequence` (the
    sigma-aware smoothing of ``estimate-sequence``) -> ``DIR/sequence.json``
    (``estimate-sequence --json``'s object plus ``fingerprint``), skipped when
    it is there with the same fingerprint.
``render --frames CHUNK --all-frames SPEC --blend FILE --background FILE --output TEMPLATE``
``--blender EXE --kind blender|python [--work-dir DIR | --sky-photo FILE] --args JSON``
    One ``addon/batch.py`` run per frame of CHUNK (the installed
    extension's), with ``--frames F --output <F's file>`` and, for a sequence,
    ``--turbidity T`` (the curve's T at F: the key's value on a photo's frame,
    linear between, as Blender's LINEAR keys give). A frame whose output is
    there and complete is skipped; a killed task's leftovers of its frames
    (``*.kasumi-partial-*``) are removed first. A failed frame fails the task
    with the batch's exit code and one-line reason.

``--args`` is a JSON list of command-line words: the estimate and sequence
options (``estimate``/``smooth``) or the compositing options (``render``).
Exit codes are Kasumi's: 0, 2 bad input, 3 impossible, 130 interrupted, 1 a bug.

Public: :func:`main`, :func:`parse_chunk`, :func:`output_complete`, :func:`turbidity_at`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from typing import TYPE_CHECKING, Any, NoReturn, cast

from ..errors import EXIT_INTERRUPTED, KasumiError, KasumiInputError, one_line

if TYPE_CHECKING:
    from ..estimation import EstimateOptions
    from ..sequence import SequenceOptions
    from ..sequence.estimate import SequencePlan

__all__ = ["CURVE_NAME", "RECORDS_DIR", "main", "output_complete", "parse_chunk", "turbidity_at"]

RECORDS_DIR = "frames"
"""The Estimate sky step's records: ``WORK_DIR/frames/<photo>.json``."""
CURVE_NAME = "sequence.json"
"""The Smooth step's curve: ``WORK_DIR/sequence.json``."""


def parse_chunk(text: str) -> list[int]:
    """A task chunk's frames: ``"3-5"`` -> [3, 4, 5]; ``"1,4-5"`` -> [1, 4, 5]; ``"7"`` -> [7].

    >>> parse_chunk("1,4-5")
    [1, 4, 5]
    """
    import re

    out: list[int] = []
    for part in str(text).replace(" ", "").split(","):
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+))?", part)
        if not m:
            raise KasumiInputError(f"{text!r}: not a frame range such as 1-3 or 1,4-5")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise KasumiInputError(f"{text!r}: the range {part} ends before it starts")
        out += range(lo, hi + 1)
    return out


def _words(text: str) -> list[str]:
    try:
        words: object = json.loads(text)
    except ValueError:
        words = None
    if not isinstance(words, list) or not all(isinstance(w, str) for w in words):
        raise KasumiInputError(f"--args {text!r}: expected a JSON list of command-line words")
    return words


def _sequence_options(words: list[str]) -> tuple[EstimateOptions, SequenceOptions]:
    """``(EstimateOptions, SequenceOptions)`` of estimate-sequence's words, checked as the CLI checks them."""
    from ..estimation import EstimateOptions
    from ..options import add_arguments
    from ..sequence import SequenceOptions

    class _P(argparse.ArgumentParser):
        def error(self, message: str) -> NoReturn:
            from ..options import argparse_message

            raise KasumiInputError(argparse_message(message))

    p = _P(prog="kasumi farm", add_help=False)
    add_arguments(p, "estimate-sequence")
    ns = p.parse_args(words)
    seq = SequenceOptions.from_mapping(vars(ns))
    seq.check()
    return EstimateOptions.from_namespace(ns), seq


def _plan(a: argparse.Namespace) -> tuple[SequencePlan, EstimateOptions, SequenceOptions]:
    from ..sequence import plan_sequence

    opts, seq = _sequence_options(_words(a.args))
    return plan_sequence(a.sky, opts, seq), opts, seq


def _estimate(a: argparse.Namespace) -> int:
    from ..sequence import estimate_photo, photo_options
    from ..sequence import records as R

    plan, opts, _ = _plan(a)
    folder = os.path.join(a.work_dir, RECORDS_DIR)
    wanted = parse_chunk(a.photos)
    bad = [n for n in wanted if not 1 <= n <= len(plan.photos)]
    if bad:
        raise KasumiInputError(f"--photos {a.photos}: the sequence has photos 1-{len(plan.photos)}")
    mine = [n - 1 for n in wanted if plan.slots[n - 1].frame is not None]
    R.remove_stale(folder, [plan.photos[i].path for i in mine])
    for i in mine:
        path, when = plan.photos[i].path, plan.times[i]
        fp = R.fingerprint(path, when, photo_options(opts, when))
        name = os.path.basename(path)
        if R.read_record(folder, path, fp) is not None:
            print(f"kasumi farm: {name}: estimated already (record kept)", flush=True)
            continue
        raw = estimate_photo(path, when, opts)
        if raw["status"] == "skipped":  # unreadable: the task fails (exit 2) and no record is left for it
            raise KasumiInputError(raw["reason"])
        R.write_record(folder, path, fp, raw)
        said = (
            f"T {raw['turbidity']:.4f} +- {raw['sigma']:.4f}" if raw["status"] == "ok" else f"refused: {raw['reason']}"
        )
        print(f"kasumi farm: {name}: {said} ({raw['seconds']:.1f} s)", flush=True)
    return 0


def _records(plan: SequencePlan, opts: EstimateOptions, folder: str) -> tuple[list[dict[str, Any] | None], list[str]]:
    from ..sequence import photo_options
    from ..sequence import records as R

    raw: list[dict[str, Any] | None] = [None] * len(plan.photos)
    fps: list[str] = []
    for i, (p, slot, when) in enumerate(zip(plan.photos, plan.slots, plan.times, strict=True)):
        if slot.frame is None:
            continue
        fp = R.options_key(when, photo_options(opts, when))  # the photos are not read again
        raw[i] = R.read_record(folder, p.path, fp)
        if raw[i] is None:
            raise KasumiInputError(
                f"{os.path.basename(p.path)} (photo {i + 1}): no valid estimate in {folder}; run its Estimate sky task"
            )
        fps.append(fp)
    return raw, fps


def _smooth(a: argparse.Namespace) -> int:
    import dataclasses
    import hashlib

    from ..sequence import assemble_sequence
    from ..sequence import records as R

    plan, opts, seq = _plan(a)
    folder = os.path.join(a.work_dir, RECORDS_DIR)
    raw, _ = _records(plan, opts, folder)
    recs = [os.path.basename(R.record_path(folder, p.path)) for p, r in zip(plan.photos, raw, strict=True) if r]
    key = hashlib.sha256(json.dumps([raw, recs, dataclasses.asdict(seq)], sort_keys=True).encode()).hexdigest()
    curve = os.path.join(a.work_dir, CURVE_NAME)
    try:
        with open(curve, encoding="utf-8") as f:
            if json.load(f).get("fingerprint") == key:
                print(f"kasumi farm: {curve}: smoothed already (kept)", flush=True)
                return 0
    except (OSError, ValueError, AttributeError):
        pass
    result = assemble_sequence(a.sky, plan, raw, seq)
    for w in result.warnings:
        print(f"kasumi farm: warning: {w}", flush=True)
    cleaned = cast("dict[str, Any]", _clean(result.to_dict()))  # a dict comes back a dict
    R.write_json_atomic(curve, {**cleaned, "fingerprint": key})
    c = result.counts()
    print(f"kasumi farm: {curve}: {c['ok']} ok, {c['outlier']} outlier, {c['refused']} refused", flush=True)
    return 0


def _clean(obj: object) -> object:
    import math

    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def turbidity_at(curve_path: str, frame: int) -> float:
    """The curve's T at a render frame (:meth:`core.sequence.SequenceResult.at` of the Smooth step's JSON)."""
    import dataclasses

    from ..sequence import SequenceFrame, SequenceOptions, SequenceResult

    try:
        with open(curve_path, encoding="utf-8") as f:
            d = json.load(f)
        names = {f.name for f in dataclasses.fields(SequenceFrame)}
        frames = tuple(SequenceFrame(**{k: v for k, v in r.items() if k in names}) for r in d["frames"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise KasumiInputError(f"{curve_path}: no readable T curve ({exc}); run the Smooth step") from None
    at = SequenceResult(d.get("source", ""), frames, SequenceOptions(), {}, 0.0).at(frame)
    if at is None:
        raise KasumiInputError(f"frame {frame} lies outside the sky sequence's frames; change the job's Frames")
    return float(at[0])


# -------------------------------------------------------------------- render
def output_complete(path: str) -> bool:
    """True when ``path`` is a whole image of its type (PNG: IEND last; JPEG: EOI last; EXR: its magic number).

    The batch script writes each output under a temporary name and renames it only once checked, so a file
    under the final name is complete unless something else wrote it; this check catches that too."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(8)
            f.seek(max(0, size - 12))
            tail = f.read(12)
    except OSError:
        return False
    ext = os.path.splitext(path)[1].lower()
    if ext == ".png":
        return head == b"\x89PNG\r\n\x1a\n" and tail[4:8] == b"IEND"
    if ext in (".jpg", ".jpeg"):
        return head[:2] == b"\xff\xd8" and tail[-2:] == b"\xff\xd9"
    if ext == ".exr":
        return head[:4] == b"\x76\x2f\x31\x01" and size > 64
    return size > 0


def _remove_partials(out: str) -> None:
    """Remove what a killed batch left of this output (``STEM.kasumi-partial-PID.EXT``)."""
    import glob

    stem, ext = os.path.splitext(out)
    for p in glob.glob(glob.escape(stem) + ".kasumi-partial-*" + glob.escape(ext)):
        try:
            os.unlink(p)
            print(f"kasumi farm: removed a killed task's partial file {p}", flush=True)
        except OSError:
            pass


def _batch_command(a: argparse.Namespace, package: str, frame: int, out: str, cache: str) -> list[str]:
    batch = os.path.join(package, "addon", "batch.py")
    args = ["--background", a.background, "--output", out, "--frames", str(frame), "--cache", cache]
    if a.work_dir:
        args += ["--turbidity", repr(turbidity_at(os.path.join(a.work_dir, CURVE_NAME), frame))]
    elif a.sky_photo:
        args += ["--sky", a.sky_photo]
    args += _words(a.args)
    if a.kind == "python":
        return [a.blender, batch, "--blend", a.blend, *args]
    return [a.blender, "--background", a.blend, "--python", batch, "--", *args]


def _render_frame(a: argparse.Namespace, package: str, frame: int, out: str) -> int:
    import shutil

    cache = tempfile.mkdtemp(prefix="kasumi-farm-cache-")
    try:
        cmd = _batch_command(a, package, frame, out, cache)
        proc = subprocess.run(cmd, capture_output=True, text=True)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    for line in proc.stdout.splitlines():
        print(f"kasumi farm: frame {frame}: {line}", flush=True)
    if proc.returncode != 0:
        ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("kasumi")]
        why = ours[-1] if ours else (proc.stderr.strip().splitlines() or ["no message"])[-1]
        sys.stderr.write(f"kasumi farm: frame {frame} failed (exit {proc.returncode}): {why}\n")
        return proc.returncode
    if not output_complete(out):
        raise KasumiInputError(f"frame {frame}: the batch script left no complete {out}")
    return 0


def _render(a: argparse.Namespace, package: str) -> int:
    from .bundle import frame_output

    every = parse_chunk(a.all_frames)
    for frame in parse_chunk(a.frames):
        out = frame_output(a.output, frame, len(every) > 1)
        _remove_partials(out)
        if output_complete(out):
            print(f"kasumi farm: frame {frame}: {out} rendered already (kept)", flush=True)
            continue
        rc = _render_frame(a, package, frame, out)
        if rc:
            return rc
        print(f"kasumi farm: frame {frame}: wrote {out}", flush=True)
    return 0


# ---------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="kasumi farm step", description="One task of Kasumi's farm job.")
    sub = p.add_subparsers(dest="step", required=True)
    for name in ("estimate", "smooth", "render"):
        s = sub.add_parser(name)
        s.add_argument("--args", default="[]")
        s.add_argument("--work-dir", default="")
        if name in ("estimate", "smooth"):
            s.add_argument("--sky", required=True)
        if name == "estimate":
            s.add_argument("--photos", required=True)
    r = sub.choices["render"]
    for flag in ("--frames", "--all-frames", "--blend", "--background", "--output", "--blender"):
        r.add_argument(flag, required=True)
    r.add_argument("--kind", choices=("blender", "python"), required=True)
    r.add_argument("--sky-photo", default="")
    return p


def main(argv: list[str], package: str = "") -> int:
    """Run one step (the words after the runner's name); returns Kasumi's exit code, errors as one line."""
    a = build_parser().parse_args(argv)
    try:
        if a.step == "estimate":
            return _estimate(a)
        if a.step == "smooth":
            return _smooth(a)
        return _render(a, package)
    except KasumiError as exc:
        sys.stderr.write(f"kasumi farm {a.step}: error: {one_line(exc)}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"kasumi farm {a.step}: interrupted\n")
        return EXIT_INTERRUPTED
