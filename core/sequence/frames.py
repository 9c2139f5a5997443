"""
Sky sequences: the photos, their times and the render frames they key
=====================================================================

- :func:`is_sequence`: a folder or a name with a ``#`` run is a sequence.
- :func:`expand_sequence`: a ``sky_####.jpg`` pattern (Blender's convention:
  a run of ``#`` is the frame number, zero-padded to the run's length, longer
  numbers written in full) or a folder (its image files, in natural name
  order) -> :class:`SkyPhoto` items.
- :func:`pattern_of`: the pattern of a sequence one of whose photos was picked
  (``sky_0007.jpg`` -> ``sky_####.jpg``), for the sidebar's file browser.
- :func:`photo_time`: when a photo was taken: EXIF ``DateTimeOriginal`` (with
  ``SubSecTimeOriginal`` and ``OffsetTimeOriginal`` when present), else a time
  in the file name (``20240503_103000``, ``2024-05-03T10-30-00``), else none.
- :func:`aware_times`: the photos' times with a UTC offset (EXIF and file-name
  times carry none; ``--utc-offset`` gives the camera clock's).
- :func:`map_frames`: the render frame of every photo, in order from a start
  frame or by time (``frame = start_frame + round((t - start_time) * fps)``),
  with photos that land on a frame already taken or outside Blender's frame
  range reported, not keyed.

Public: the functions above, :class:`SkyPhoto`, :class:`FrameSlot`,
:data:`IMAGE_EXTENSIONS`, :data:`MAX_FRAME`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, cast

from ..errors import KasumiInputError
from ..options import MAX_FRAME

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    PathArg = str | os.PathLike[str]

__all__ = [
    "IMAGE_EXTENSIONS",
    "MAX_FRAME",
    "FrameSlot",
    "SkyPhoto",
    "aware_times",
    "expand_sequence",
    "is_sequence",
    "map_frames",
    "pattern_of",
    "photo_time",
    "time_from_exif",
    "time_from_name",
]

IMAGE_EXTENSIONS = (".exr", ".hdr", ".pic", ".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
"""Files a folder sequence takes (what :func:`core.io.images.read_image` decodes; camera RAW is left out)."""


@dataclasses.dataclass(frozen=True)
class SkyPhoto:
    """One photo of a sequence.

    Attributes
    ----------
    path : str
    number : int or None
        The number in a ``#`` pattern (None for a folder's photos).
    time : datetime or None
        When it was taken (aware when the offset is known).
    time_source : str
        ``exif``, ``name`` or ``none``.
    """

    path: str
    number: int | None = None
    time: _dt.datetime | None = None
    time_source: str = "none"


@dataclasses.dataclass(frozen=True)
class FrameSlot:
    """Where one photo goes: its render frame, or why it has none (``frame`` None, ``reason`` set)."""

    frame: int | None
    reason: str = ""


def is_sequence(path: PathArg) -> bool:
    """True for a folder or a file name with a ``#`` run (a pattern), False for one photo.

    >>> is_sequence("shots/sky_####.jpg"), is_sequence("sky_0001.jpg")
    (True, False)
    """
    return "#" in os.path.basename(os.fspath(path)) or os.path.isdir(os.fspath(path))


def _natural_key(name: str) -> list[tuple[int, int, str]]:
    return [(0, int(p), p) if p.isdigit() else (1, 0, p.lower()) for p in re.split(r"(\d+)", name) if p]


def _pattern_photos(pattern: str) -> list[SkyPhoto]:
    head, name = os.path.split(pattern)
    runs = list(re.finditer(r"#+", name))
    if len(runs) != 1:
        raise KasumiInputError(f"{pattern}: a sequence pattern has one run of '#' in the file name (sky_####.jpg)")
    run = runs[0]
    width = run.end() - run.start()
    rx = re.compile(re.escape(name[: run.start()]) + r"(\d+)" + re.escape(name[run.end() :]) + r"\Z")
    folder = head or "."
    if not os.path.isdir(folder):
        raise KasumiInputError(f"{pattern}: no such folder {folder}; check the path")
    found = []
    for entry in os.listdir(folder):
        m = rx.match(entry)
        # Blender's convention: zero-padded to the run's width; a longer number is written in full
        if m and (len(m.group(1)) == width or (len(m.group(1)) > width and m.group(1)[0] != "0")):
            path = os.path.join(head, entry)
            if os.path.isfile(path):
                found.append(SkyPhoto(path, int(m.group(1))))
    if not found:
        raise KasumiInputError(
            f"{pattern}: no file matches the pattern ('{'#' * width}' is a {width}-digit frame number); check the path"
        )
    return sorted(found, key=lambda p: p.number or 0)  # every photo of a pattern has its number


def _folder_photos(folder: str) -> list[SkyPhoto]:
    names = sorted(
        (
            e
            for e in os.listdir(folder)
            if not e.startswith(".")
            and os.path.splitext(e)[1].lower() in IMAGE_EXTENSIONS
            and os.path.isfile(os.path.join(folder, e))
        ),
        key=_natural_key,
    )
    if not names:
        raise KasumiInputError(f"{folder}: the folder holds no image files ({', '.join(IMAGE_EXTENSIONS)})")
    return [SkyPhoto(os.path.join(folder, n)) for n in names]


def expand_sequence(source: PathArg) -> list[SkyPhoto]:
    """The photos of a ``#`` pattern (by number) or a folder (natural name order), with their times.

    Raises
    ------
    KasumiInputError
        A missing folder, a pattern with no or several ``#`` runs, nothing matching.
    """
    src = os.fspath(source)
    if os.path.isdir(src):
        photos = _folder_photos(src)
    elif "#" in os.path.basename(src):
        photos = _pattern_photos(src)
    else:
        raise KasumiInputError(f"{src}: not a folder and not a pattern like sky_####.jpg; a sequence is one of them")
    return [dataclasses.replace(p, time=t, time_source=s) for p in photos for t, s in [photo_time(p.path)]]


def pattern_of(path: PathArg) -> str:
    """The ``#`` pattern of the sequence a photo belongs to (its last run of digits), or the path itself.

    >>> pattern_of("/shots/sky_0007.jpg")
    '/shots/sky_####.jpg'
    >>> pattern_of("/shots/")
    '/shots/'
    """
    p = os.fspath(path)
    head, name = os.path.split(p)
    if not name or "#" in name:
        return p
    runs = list(re.finditer(r"\d+", os.path.splitext(name)[0]))
    if not runs:
        return p
    r = runs[-1]
    return os.path.join(head, name[: r.start()] + "#" * (r.end() - r.start()) + name[r.end() :])


_OFFSET_RX = re.compile(r"([+-])(\d{2}):?(\d{2})\Z")


def _offset(text: object) -> _dt.timezone | None:
    m = _OFFSET_RX.match(str(text or "").strip())
    if not m:
        return None
    minutes = int(m.group(2)) * 60 + int(m.group(3))
    if minutes > 14 * 60:
        return None
    return _dt.timezone(_dt.timedelta(minutes=minutes if m.group(1) == "+" else -minutes))


def time_from_exif(tags: Mapping[str, object]) -> _dt.datetime | None:
    """The EXIF DateTimeOriginal of :func:`core.io.exif.read_exif`'s tags (aware with OffsetTimeOriginal).

    >>> time_from_exif({"datetime_original": "2024:05:03 10:30:00", "offset_time_original": "+09:00"}).isoformat()
    '2024-05-03T10:30:00+09:00'
    >>> time_from_exif({"datetime_original": "    :  :     :  :  "}) is None
    True
    """
    text = str(tags.get("datetime_original") or "").strip()
    m = re.fullmatch(r"(\d{4}):(\d{2}):(\d{2})[ T](\d{2}):(\d{2}):(\d{2})", text)
    if not m:
        return None
    try:
        year, month, day, hour, minute, second = map(int, m.groups())
        when = _dt.datetime(year, month, day, hour, minute, second)
    except ValueError:
        return None
    sub = str(tags.get("subsec_time_original") or "").strip()
    if sub.isdigit():
        when += _dt.timedelta(seconds=int(sub) / 10 ** len(sub))
    tz = _offset(tags.get("offset_time_original"))
    return when.replace(tzinfo=tz) if tz else when


_NAME_RX = re.compile(r"(?<!\d)(\d{4})-?(\d{2})-?(\d{2})[T_\- ]?(\d{2})[-_:h]?(\d{2})[-_:m]?(\d{2})(?!\d)")


def time_from_name(name: str) -> _dt.datetime | None:
    """A date and time written in a file name (the last one that is a real date), naive.

    >>> time_from_name("allsky_20240503_103000.jpg").isoformat()
    '2024-05-03T10:30:00'
    >>> time_from_name("sky_2024-05-03T10-30-15.exr").isoformat()
    '2024-05-03T10:30:15'
    >>> time_from_name("sky_0001.jpg") is None
    True
    """
    found = None
    for m in _NAME_RX.finditer(os.path.basename(name)):
        y, mo, d, h, mi, s = map(int, m.groups())
        if not 1900 <= y <= 2200:
            continue
        try:
            found = _dt.datetime(y, mo, d, h, mi, s)
        except ValueError:
            continue
    return found


def photo_time(path: PathArg) -> tuple[_dt.datetime | None, str]:
    """``(time, source)`` of a photo: EXIF DateTimeOriginal, else a time in its name, else ``(None, "none")``."""
    from ..io.exif import read_exif

    when = time_from_exif(read_exif(path)) if Path(path).suffix.lower() in (".jpg", ".jpeg", ".tif", ".tiff") else None
    if when is not None:
        return when, "exif"
    when = time_from_name(os.path.basename(os.fspath(path)))
    return (when, "name") if when is not None else (None, "none")


def aware_times(
    photos: Iterable[SkyPhoto], utc_offset_h: float | None, default_tz: _dt.tzinfo | None = None
) -> list[_dt.datetime | None]:
    """Every photo's time with a UTC offset: its own, else ``utc_offset_h``, else ``default_tz``; None stays None.

    A time that stays naive (no offset anywhere) is returned naive.
    """
    tz = _dt.timezone(_dt.timedelta(hours=float(utc_offset_h))) if utc_offset_h is not None else default_tz
    out = []
    for p in photos:
        t = p.time
        if t is not None and t.tzinfo is None and tz is not None:
            t = t.replace(tzinfo=tz)
        out.append(t)
    return out


def _in_order(photos: Sequence[SkyPhoto], start_frame: int) -> list[int]:
    if all(p.number is not None for p in photos):  # a pattern: the file numbers' own spacing
        first = photos[0].number
        return [start_frame + p.number - first for p in photos]  # type: ignore[operator]  # all numbers given
    return [start_frame + i for i in range(len(photos))]


def _by_time(
    photos: Sequence[SkyPhoto],
    times: Sequence[_dt.datetime | None],
    start_frame: int,
    fps: float,
    start_time: _dt.datetime | None,
) -> list[int]:
    missing = [p.path for p, t in zip(photos, times, strict=True) if t is None]
    if missing:
        raise KasumiInputError(
            f"{missing[0]}: no time (no EXIF DateTimeOriginal, no time like 20240503_103000 in "
            f"its name; {len(missing)} of {len(photos)} photos lack one); use --map-by order"
        )
    known = cast("Sequence[_dt.datetime]", times)  # none is missing
    t0 = start_time if start_time is not None else known[0]
    if any((t.tzinfo is None) != (t0.tzinfo is None) for t in known):
        raise KasumiInputError(
            "some photo times carry a UTC offset and others (or --start-time) do not; "
            "give --utc-offset H for the photos' clock"
        )
    return [start_frame + math.floor((t - t0).total_seconds() * fps + 0.5) for t in known]


def map_frames(
    photos: Sequence[SkyPhoto],
    *,
    map_by: str = "order",
    start_frame: int = 1,
    fps: float = 24.0,
    start_time: _dt.datetime | None = None,
    times: Iterable[_dt.datetime | None] | None = None,
) -> list[FrameSlot]:
    """The render frame of every photo.

    ``map_by="order"``: a pattern's photos keep their numbers' spacing from
    ``start_frame`` (``sky_0001`` .. ``sky_0010`` -> 1 .. 10, a missing number
    leaves a gap); a folder's photos take consecutive frames. ``map_by="time"``:
    ``start_frame + round((t - start_time) * fps)`` with ``start_time`` the
    first photo's time when None (``times``: the photos' times, default
    ``photo.time``). A photo on a frame an earlier photo took, or outside
    Blender's frames (+-:data:`MAX_FRAME`), gets ``frame=None`` and a reason.

    >>> [s.frame for s in map_frames([SkyPhoto("a", 3), SkyPhoto("b", 4), SkyPhoto("c", 7)], start_frame=10)]
    [10, 11, 14]
    """
    if not photos:
        raise KasumiInputError("the sequence holds no photos")
    if map_by == "order":
        frames = _in_order(photos, int(start_frame))
    elif map_by == "time":
        if not (fps > 0 and math.isfinite(fps)):
            raise KasumiInputError(f"--fps {fps}: expected a positive frame rate")
        frames = _by_time(
            photos,
            list(times) if times is not None else [p.time for p in photos],
            int(start_frame),
            float(fps),
            start_time,
        )
    else:
        raise KasumiInputError(f"--map-by {map_by!r}: use order or time")
    taken: dict[int, str] = {}
    out = []
    for p, f in zip(photos, frames, strict=True):
        if abs(f) > MAX_FRAME:
            out.append(FrameSlot(None, f"frame {f} is outside Blender's frames (-{MAX_FRAME} .. {MAX_FRAME})"))
        elif f in taken:
            out.append(FrameSlot(None, f"lands on frame {f} like {os.path.basename(taken[f])}"))
        else:
            taken[f] = p.path
            out.append(FrameSlot(f))
    return out
