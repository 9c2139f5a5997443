"""
Turbidity over a sky sequence (time-lapse)
==========================================

- :class:`SequenceOptions`: how photos map to frames and how T is smoothed
  (the ``kasumi estimate-sequence`` options of the schema's "sky sequence" group).
- :func:`estimate_sequence`: a folder or a ``sky_####.jpg`` pattern -> T per
  photo by :func:`core.estimation.estimate_turbidity` (the sun of each photo
  from ``--lat``/``--lon`` and the photo's own time when given, else found in
  each image), a photo the estimator refuses recorded as refused (not fatal),
  then the robust sigma-weighted smoothing of :mod:`core.sequence.smooth`;
  returns a frozen :class:`SequenceResult`.
- :class:`SequenceFrame`: one photo's record (file, render frame, raw T and
  sigma, smoothed T and sigma, ``status`` ok | outlier | refused | skipped,
  reason). Refused and outlier frames are *bridged*: their smoothed T is the
  curve through the other frames.
- :class:`SequenceCancelled`: raised when ``cancel()`` turns true between photos.
- :func:`plan_sequence`: the photos, their frames and times, checked before any
  photo is estimated (the batch script checks a run with it before rendering).

Public: the names above.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time as _time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

from ..errors import KasumiEstimationError, KasumiInputError, one_line
from . import frames as _frames
from .smooth import DEFAULT_OUTLIER_SIGMA, DEFAULT_SPAN, SIGMA_MODEL, smooth_sequence

if TYPE_CHECKING:
    import datetime as _dt

    from ..estimation import EstimateOptions
    from .frames import FrameSlot, SkyPhoto
    from .smooth import Smoothed

    PathArg = str | os.PathLike[str]
    Progress = Callable[[float, str], object]  # progress(fraction, message)
    Record = dict[str, Any]  # one photo's estimate (:func:`estimate_photo`), as a --frame-dir JSON holds it

    from .pool import Workers

__all__ = [
    "FILTER_NAME",
    "STATUSES",
    "SequenceCancelled",
    "SequenceFrame",
    "SequenceOptions",
    "SequenceResult",
    "assemble_sequence",
    "estimate_photo",
    "estimate_sequence",
    "photo_options",
    "plan_sequence",
]

STATUSES = ("ok", "outlier", "refused", "skipped")
"""``ok``: estimated and in the fit; ``outlier``: estimated, failed the outlier test, bridged; ``refused``:
the estimator refused it (exit-3 class), bridged; ``skipped``: no render frame of its own, not keyed."""

FILTER_NAME = (
    "robust cubic smoothing spline: sigma-weighted penalised least squares on the second divided "
    "difference, leave-one-out outlier test |z| > k with backward elimination"
)
"""What :mod:`core.sequence.smooth` does, in one line (the JSON's ``filter.name``)."""


class SequenceCancelled(Exception):
    """The caller's ``cancel()`` asked to stop (between photos); nothing was returned."""


@dataclasses.dataclass(frozen=True)
class SequenceOptions:
    """How a sequence maps to render frames and is smoothed (the schema's "sky sequence" options).

    Attributes
    ----------
    map_by : str
        ``order`` or ``time`` (``--map-by``).
    start_frame : int
        Render frame of the first photo, or of ``start_time`` (``--start-frame``).
    fps : float
        Frame rate for ``map_by="time"`` (``--fps``; Blender: the scene's).
    start_time : str or None
        ISO 8601 time at ``start_frame`` (``--start-time``; default the first photo's).
    utc_offset_h : float or None
        Offset of the clock that stamped the photos (``--utc-offset``).
    smoothing, outlier_sigma : float
        ``span`` and ``k`` of :func:`core.sequence.smooth.smooth_sequence`.
    """

    map_by: str = "order"
    start_frame: int = 1
    fps: float = 24.0
    start_time: str | None = None
    utc_offset_h: float | None = None
    smoothing: float = DEFAULT_SPAN
    outlier_sigma: float = DEFAULT_OUTLIER_SIGMA

    def check(self) -> None:
        """Raise KasumiInputError for a value the option schema refuses (the CLI's messages)."""
        from .. import options as O

        for f in dataclasses.fields(self):
            O.check_value(O.option(f.name), getattr(self, f.name))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> SequenceOptions:
        """From a dict or argparse ``vars()``: the fields given (not None), the schema's defaults for the rest."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names and v is not None})


@dataclasses.dataclass(frozen=True)
class SequenceFrame:
    """One photo of a sequence and what became of it (T values in the model's units, sigma 1-sigma)."""

    path: str
    index: int
    frame: int | None
    time: str | None
    time_source: str
    status: str
    reason: str = ""
    turbidity: float | None = None
    sigma: float | None = None
    smoothed: float | None = None
    smoothed_sigma: float | None = None
    z: float | None = None
    sun_zenith_deg: float | None = None
    sun_azimuth_deg: float | None = None
    sun_source: str | None = None
    inlier_fraction: float | None = None
    seconds: float = 0.0

    @property
    def bridged(self) -> bool:
        """True when the key at this frame comes from the other frames only (refused or outlier)."""
        return self.status in ("outlier", "refused")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["file"] = os.path.basename(d.pop("path"))
        d["path"] = self.path
        d["bridged"] = self.bridged
        return d


@dataclasses.dataclass(frozen=True)
class SequenceResult:
    """The sequence's photos in their order, the settings used and the filter's numbers."""

    source: str
    frames: tuple[SequenceFrame, ...]
    options: SequenceOptions
    filter: dict[str, Any]
    seconds: float
    warnings: tuple[str, ...] = ()
    diagnostics: str | None = None

    def keyed(self) -> tuple[SequenceFrame, ...]:
        """The frames with a render frame (every status but ``skipped``), by render frame."""
        return tuple(sorted((f for f in self.frames if f.frame is not None), key=lambda f: cast(int, f.frame)))

    def counts(self) -> dict[str, int]:
        return {s: sum(1 for f in self.frames if f.status == s) for s in STATUSES}

    def at(self, frame: int) -> tuple[float, float, SequenceFrame | None] | None:
        """``(T, sigma, record)`` at a render frame: a keyed frame's own smoothed values (``record`` its
        :class:`SequenceFrame`), between two keyed frames their linear interpolation (``record`` None, as
        Blender's LINEAR keys give), outside the keyed frames None."""
        keys: tuple[Any, ...] = self.keyed()  # keyed frames: their frame and smoothed values are set
        for a, b in zip(keys, keys[1:] + (None,), strict=True):
            if a.frame == frame:
                return a.smoothed, a.smoothed_sigma, a
            if b is not None and a.frame < frame < b.frame:
                w = (frame - a.frame) / (b.frame - a.frame)
                return (
                    a.smoothed + w * (b.smoothed - a.smoothed),
                    a.smoothed_sigma + w * (b.smoothed_sigma - a.smoothed_sigma),
                    None,
                )
        return None

    def to_dict(self) -> dict[str, Any]:
        keys = self.keyed()
        return {
            "source": self.source,
            "frames": [f.to_dict() for f in self.frames],
            "counts": self.counts(),
            "frame_range": [keys[0].frame, keys[-1].frame] if keys else None,
            "skipped": [
                {"file": os.path.basename(f.path), "path": f.path, "reason": f.reason}
                for f in self.frames
                if f.status == "skipped"
            ],
            **dataclasses.asdict(self.options),
            "filter": dict(self.filter),
            "seconds": self.seconds,
            "warnings": list(self.warnings),
            "diagnostics": self.diagnostics,
        }


# ------------------------------------------------------------------ planning
@dataclasses.dataclass(frozen=True)
class _Plan:
    photos: tuple[SkyPhoto, ...]
    slots: tuple[FrameSlot, ...]
    times: tuple[_dt.datetime | None, ...]  # aware (or naive) datetimes or None, per photo


SequencePlan = _Plan
"""The plan's name for annotations outside this module (:func:`plan_sequence` returns one)."""


def _start_time(seq: SequenceOptions) -> _dt.datetime | None:
    if seq.start_time is None:
        return None
    from ..options import parse_iso_time

    return parse_iso_time(seq.start_time, flag="--start-time")


def _check_geo(options: EstimateOptions, plan: _Plan) -> None:
    """With --lat/--lon, every keyed photo needs its own time with a UTC offset."""
    if options.time is not None:
        raise KasumiInputError(
            "--time is one photo's; a sequence takes each photo's time from its EXIF or name "
            "(give --utc-offset for their clock, --start-time for the start frame)"
        )
    if options.latitude is None and options.longitude is None:
        options.check()
        return
    if options.latitude is None or options.longitude is None:
        raise KasumiInputError("the sun from place and time needs both --lat and --lon (each photo's time is its own)")
    first = None
    for p, s, t in zip(plan.photos, plan.slots, plan.times, strict=False):
        if s.frame is None:
            continue
        if t is None:
            raise KasumiInputError(
                f"{p.path}: no time for the sun from --lat/--lon (no EXIF DateTimeOriginal, no "
                "time like 20240503_103000 in its name)"
            )
        if t.tzinfo is None:
            raise KasumiInputError(
                f"{p.path}: its time {t.isoformat()} has no UTC offset; give --utc-offset H "
                "(the camera clock's time zone) for the sun from --lat/--lon"
            )
        first = first or t
    assert first is not None  # plan_sequence refused a sequence where no photo has a render frame
    dataclasses.replace(options, time=first.isoformat()).check()  # every other option, before any photo is read


def plan_sequence(source: PathArg, options: EstimateOptions, seq: SequenceOptions) -> _Plan:
    """The photos, their render frames and times, checked before any photo is estimated."""
    seq.check()
    photos = _frames.expand_sequence(source)
    start = _start_time(seq)
    times = _frames.aware_times(photos, seq.utc_offset_h, start.tzinfo if start is not None else None)
    slots = _frames.map_frames(
        photos, map_by=seq.map_by, start_frame=seq.start_frame, fps=seq.fps, start_time=start, times=times
    )
    plan = _Plan(tuple(photos), tuple(slots), tuple(times))
    if all(s.frame is None for s in slots):
        raise KasumiInputError(f"{source}: no photo of the sequence has a render frame ({slots[0].reason})")
    _check_geo(options, plan)
    return plan


# ---------------------------------------------------------------- estimating
def photo_options(options: EstimateOptions, when: _dt.datetime | None) -> EstimateOptions:
    """The options one photo of a sequence is estimated with: its own time (for --lat/--lon), no diagnostics."""
    return dataclasses.replace(
        options, diagnostics=None, time=cast("_dt.datetime", when).isoformat() if options.latitude is not None else None
    )


def estimate_photo(
    path: str, when: _dt.datetime | None, options: EstimateOptions, progress: Progress | None = None
) -> Record:
    """One photo's estimate as a record dict; a refusal (exit-3 class) is a record too, not an exception.

    ``options`` are the sequence's (:func:`photo_options` applies the photo's time); ``status`` is ``ok``
    (``turbidity``, ``sigma``, the sun, ``inlier_fraction``) or ``refused`` (``reason``); ``seconds``.
    Its ensemble members run one after another in this process (:func:`core.threads.one_core`):
    a sequence's parallelism is its photos, whichever process estimates them.
    """
    from ..estimation import estimate_turbidity
    from ..threads import one_core

    opts = photo_options(options, when)
    t0 = _time.perf_counter()
    try:
        with one_core():
            r = estimate_turbidity(path, opts, progress=progress)
    except KasumiEstimationError as exc:
        return {
            "status": "refused",
            "reason": one_line(exc, "refused"),
            "seconds": _time.perf_counter() - t0,
        }
    except KasumiInputError as exc:  # this photo cannot be read: skipped and reported, the run goes on
        msg = one_line(exc, "bad input")
        if path not in msg and os.path.basename(path) not in msg:
            msg = f"{path}: {msg}"
        return {"status": "skipped", "reason": msg, "seconds": _time.perf_counter() - t0}  # JSON: a --frame-dir record
    # the haze's T (a Hosek-Wilkie fit's Preetham-equivalent T, core.estimation.sky_models; else turbidity)
    T = r.get("attenuation_turbidity", r.get("turbidity"))
    s = r.get("attenuation_turbidity_sigma", r.get("turbidity_sigma"))
    if not (isinstance(T, (int, float)) and math.isfinite(T) and isinstance(s, (int, float)) and math.isfinite(s)):
        return {
            "status": "refused",
            "reason": f"the estimator returned no usable turbidity ({T!r} +- {s!r})",
            "seconds": _time.perf_counter() - t0,
        }
    return {
        "status": "ok",
        "turbidity": float(T),
        "sigma": float(s),
        "sun_zenith_deg": r.get("sun_zenith_deg"),
        "sun_azimuth_deg": r.get("sun_azimuth_deg"),
        "sun_source": r.get("sun_source"),
        "inlier_fraction": r.get("inlier_fraction"),
        "seconds": _time.perf_counter() - t0,
    }


def _load_records(
    plan: _Plan, options: EstimateOptions, todo: list[int], frame_dir: PathArg, raw: list[Record | None]
) -> dict[int, str]:
    """Fill ``raw`` from the valid records in ``frame_dir``; returns index -> fingerprint of every photo to do."""
    from . import records

    fps = {
        i: records.fingerprint(plan.photos[i].path, plan.times[i], photo_options(options, plan.times[i])) for i in todo
    }
    records.remove_stale(frame_dir, [plan.photos[i].path for i in todo])
    for i in todo:
        raw[i] = records.read_record(frame_dir, plan.photos[i].path, fps[i])
    return fps


def _estimate_all(
    plan: _Plan,
    options: EstimateOptions,
    progress: Progress | None,
    cancel: Callable[[], bool] | None,
    workers: int | Workers | None = None,
    frame_dir: PathArg | None = None,
) -> list[Record | None]:
    """Every keyed photo's record dict, by index: from ``frame_dir``'s valid records, else estimated (and recorded)
    in this process (``workers`` None or 1) or in it and ``workers - 1`` worker processes (an int, or
    :class:`.pool.Workers` already started)."""
    from . import records

    todo = [i for i, s in enumerate(plan.slots) if s.frame is not None]
    raw: list[Record | None] = [None] * len(plan.photos)
    fps = _load_records(plan, options, todo, frame_dir, raw) if frame_dir else {}
    left = [i for i in todo if raw[i] is None]
    count = {"done": len(todo) - len(left)}

    def done(i: int, r: Record) -> None:
        raw[i] = r
        if frame_dir:
            records.write_record(frame_dir, plan.photos[i].path, fps[i], r)
        count["done"] += 1
        if progress is not None:
            name = os.path.basename(plan.photos[i].path)
            progress(count["done"] / len(todo), f"photo {count['done']}/{len(todo)} {name}: {_said(r)}")

    if workers is not None:
        from .pool import Workers, estimate_photos, pin_threads

        if (isinstance(workers, Workers) or workers > 1) and len(left) > 1:
            estimate_photos(
                [(i, plan.photos[i].path, plan.times[i]) for i in left], options, workers, done=done, cancel=cancel
            )
            return raw
        pin_threads()
    for i in left:
        if cancel is not None and cancel():
            raise SequenceCancelled()
        done(i, estimate_photo(plan.photos[i].path, plan.times[i], options))
    return raw


def _said(r: Record) -> str:
    if r["status"] == "ok":
        return f"T {r['turbidity']:.3f} +- {r['sigma']:.3f} ({r['seconds']:.1f} s)"
    return f"{r['status']}: {r.get('reason', '')}"  # refused, or skipped (unreadable)


def _estimate_each(
    plan: _Plan, options: EstimateOptions, progress: Progress | None, cancel: Callable[[], bool] | None
) -> list[Record | None]:
    """The sequence's photos one after another in this process, with progress inside each photo."""
    todo = [i for i, s in enumerate(plan.slots) if s.frame is not None]
    raw: list[Record | None] = [None] * len(plan.photos)
    for n, i in enumerate(todo):
        if cancel is not None and cancel():
            raise SequenceCancelled()
        path = plan.photos[i].path
        name = os.path.basename(path)

        def sub(fraction: float, message: str = "", _n: int = n, _name: str = name) -> None:
            if progress is not None:
                progress(
                    (_n + min(max(float(fraction), 0.0), 1.0)) / len(todo),
                    f"photo {_n + 1}/{len(todo)} {_name}: {message}",
                )

        raw[i] = estimate_photo(path, plan.times[i], options, sub)
    if progress is not None:
        progress(1.0, "smoothing")
    return raw


# ----------------------------------------------------------------- assembling
def _smooth(plan: _Plan, raw: Sequence[Record], seq: SequenceOptions) -> tuple[list[int], Smoothed]:
    import numpy as np

    keyed = sorted(
        (i for i, s in enumerate(plan.slots) if s.frame is not None), key=lambda i: cast(int, plan.slots[i].frame)
    )
    _check_enough(plan, raw, keyed)
    keyed = [i for i in keyed if raw[i]["status"] != "skipped"]  # (unreadable photos: not keyed)
    ok = [i for i in keyed if raw[i]["status"] == "ok"]
    if not ok:
        first = keyed[0]
        raise KasumiEstimationError(
            f"the estimator refused every photo of the sequence ({len(keyed)}); the first, "
            f"{os.path.basename(plan.photos[first].path)}: {raw[first]['reason']}"
        )
    t = np.array([plan.slots[i].frame for i in keyed], np.float64)
    T = np.array([raw[i]["turbidity"] if raw[i]["status"] == "ok" else np.nan for i in keyed])
    s = np.array([raw[i]["sigma"] if raw[i]["status"] == "ok" else np.nan for i in keyed])
    sm = smooth_sequence(t, T, s, span=float(seq.smoothing), k=float(seq.outlier_sigma))
    return keyed, sm


def _check_enough(plan: _Plan, raw: Sequence[Record], keyed: list[int]) -> None:
    """A sequence loses a photo, not the run: refuse only when too few photos give an estimate.

    None readable: the first photo's input error (exit 2), as one unreadable photo is for ``kasumi estimate``;
    fewer than :data:`core.options.SEQUENCE_MIN_ESTIMATES` estimates: exit 3, counting the photos left out."""
    from ..options import SEQUENCE_MIN_ESTIMATES

    unreadable = [i for i in keyed if raw[i]["status"] == "skipped"]
    if unreadable and len(unreadable) == len(keyed):
        raise KasumiInputError(raw[unreadable[0]]["reason"])  # (the reason names the photo)
    n_ok = sum(1 for i in keyed if raw[i]["status"] == "ok")
    if unreadable and n_ok < SEQUENCE_MIN_ESTIMATES:
        raise KasumiEstimationError(
            f"only {n_ok} of {len(keyed)} photos of the sequence gave a turbidity (need {SEQUENCE_MIN_ESTIMATES}): "
            f"{len(unreadable)} could not be read (the first: {raw[unreadable[0]]['reason']}), the others were refused"
        )


def _record(
    i: int, plan: _Plan, raw: Sequence[Record], at: dict[int, tuple[float, float, float, bool]]
) -> SequenceFrame:
    p, slot, when = plan.photos[i], plan.slots[i], plan.times[i]
    base: dict[str, Any] = {
        "path": p.path,
        "index": i,
        "frame": slot.frame,
        "time": when.isoformat() if when else None,
        "time_source": p.time_source,
    }
    if slot.frame is None:
        return SequenceFrame(**base, status="skipped", reason=slot.reason)
    if raw[i]["status"] == "skipped":  # unreadable: not keyed (no frame), its frame in the reason
        base["frame"] = None
        return SequenceFrame(**base, status="skipped", reason=f"frame {slot.frame} left out: {raw[i]['reason']}")
    r, (x, s, z, outlier) = raw[i], at[i]
    fields: dict[str, Any] = {
        k: r.get(k)
        for k in ("turbidity", "sigma", "sun_zenith_deg", "sun_azimuth_deg", "sun_source", "inlier_fraction")
    }
    status, reason = r["status"], r.get("reason", "")
    if outlier:
        status = "outlier"
        reason = f"T {r['turbidity']:.3f} +- {r['sigma']:.3f} is {abs(z):.1f} sigma from the other frames' {x:.3f}"
    return SequenceFrame(
        **base,
        **fields,
        status=status,
        reason=reason,
        smoothed=x,
        smoothed_sigma=s,
        z=None if z is None or not math.isfinite(z) else z,
        seconds=r["seconds"],
    )


def _warning(f: SequenceFrame) -> str | None:
    name = os.path.basename(f.path)
    if f.status == "skipped":
        return f"{name}: not keyed: {f.reason}"
    if f.bridged:
        return f"{name} (frame {f.frame}): {f.status}: {f.reason}; bridged at T {f.smoothed:.3f} by the other frames"
    return None


def estimate_sequence(
    source: PathArg,
    options: EstimateOptions | None = None,
    seq: SequenceOptions | None = None,
    *,
    diagnostics: str | None = None,
    progress: Progress | None = None,
    cancel: Callable[[], bool] | None = None,
    workers: int | Workers | None = None,
    frame_dir: PathArg | None = None,
) -> SequenceResult:
    """T for every photo of a sky sequence, smoothed with each photo's sigma (see :mod:`core.sequence.smooth`).

    Parameters
    ----------
    source : str or Path
        A folder or a ``#`` pattern (:func:`core.sequence.frames.expand_sequence`).
    options : EstimateOptions, optional
        The estimate's options for every photo (``time`` must be None: each photo's own time is used
        with ``latitude``/``longitude``; ``diagnostics`` is ignored).
    seq : SequenceOptions, optional
    diagnostics : str, optional
        PNG of T and sigma over the frames (:func:`core.sequence.plot.write_sequence_diagnostics`).
    progress : callable(fraction, message), optional
    cancel : callable() -> bool, optional
        Checked before each photo; True raises :class:`SequenceCancelled`.
    workers : int or core.sequence.pool.Workers, optional
        None (default): the photos one after another in this process, as ever. 1: the same with one BLAS
        and OpenCV thread; N > 1: N photos at a time, in this process and N - 1 worker processes
        (:mod:`core.sequence.pool`), the same values bit for bit as 1; or workers started earlier
        (:func:`core.sequence.pool.start_workers`, which the CLI calls before it reads its inputs).
    frame_dir : str or Path, optional
        One JSON record per photo, written as each is done (:mod:`core.sequence.records`); photos whose
        record is there and valid are not estimated again (an interrupted run resumes).

    Raises
    ------
    KasumiInputError
        A bad option, no photos, a photo that cannot be read, a missing time (exit 2).
    KasumiEstimationError
        The estimator refused every photo (exit 3).
    """
    from ..estimation import EstimateOptions

    t0 = _time.perf_counter()
    options = options or EstimateOptions()
    seq = seq or SequenceOptions()
    plan = plan_sequence(source, options, seq)
    if diagnostics:
        from ..io.outputs import check_output_path

        check_output_path(diagnostics, [p.path for p in plan.photos])
    if workers is None and not frame_dir:
        raw = _estimate_each(plan, options, progress, cancel)
    else:
        raw = _estimate_all(plan, options, progress, cancel, workers, frame_dir)
    result = assemble_sequence(source, plan, raw, seq, diagnostics)
    return dataclasses.replace(result, seconds=_time.perf_counter() - t0)


def assemble_sequence(
    source: PathArg, plan: _Plan, raw: Sequence[Record | None], seq: SequenceOptions, diagnostics: str | None = None
) -> SequenceResult:
    """The smoothed :class:`SequenceResult` of every keyed photo's record dict (``raw``, by photo index).

    The second half of :func:`estimate_sequence`; the farm's *Smooth* step calls it on the records of the
    *Estimate sky* step's tasks. ``seconds`` is 0 (the caller times it).
    """
    got = cast("Sequence[Record]", raw)  # the keyed photos' records: the others (None) are never read
    keyed, sm = _smooth(plan, got, seq)
    at = {i: (float(sm.value[j]), float(sm.sigma[j]), float(sm.z[j]), bool(sm.outlier[j])) for j, i in enumerate(keyed)}
    records = tuple(_record(i, plan, got, at) for i in range(len(plan.photos)))
    filt = {
        "name": FILTER_NAME,
        "smoothing": float(seq.smoothing),
        "outlier_sigma": float(seq.outlier_sigma),
        "sigma_model": SIGMA_MODEL,
        "lambda": sm.lam,
        "variance_ref": sm.variance_ref,
        "iterations": sm.iterations,
        "unconfirmed": [records[i].frame for j, i in enumerate(keyed) if sm.unconfirmed[j]],
    }
    warns = [w for w in map(_warning, records) if w] + [
        f"{os.path.basename(records[i].path)} (frame {records[i].frame}): T {records[i].turbidity:.3f} lies "
        f"{abs(sm.z[j]):.1f} sigma from what the other photos predict; kept, keyed at {sm.value[j]:.3f}: too few "
        "or less certain photos around it to replace it"
        for j, i in enumerate(keyed)
        if sm.unconfirmed[j]
    ]
    result = SequenceResult(os.fspath(source), records, seq, filt, 0.0, tuple(warns))
    if diagnostics:
        from .plot import write_sequence_diagnostics

        result = dataclasses.replace(result, diagnostics=str(write_sequence_diagnostics(diagnostics, result)))
    return result
