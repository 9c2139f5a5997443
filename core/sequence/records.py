"""
One JSON record per photo of a sky sequence: resumable, atomic, checked
=======================================================================

``kasumi estimate-sequence --frame-dir DIR`` and the farm's *Estimate sky*
step keep each photo's estimate in ``DIR/<photo file name>.json`` as soon as
it is done, so an interrupted run (Ctrl-C, a killed farm task) keeps every
finished photo and a rerun estimates only the others.

A record holds the estimate's outcome (the ``ok`` / ``refused`` dict of
:func:`core.sequence.estimate.estimate_photo`) and a ``fingerprint``: the
SHA-256 of the photo's bytes, its time and the estimate's options (every
field of ``EstimateOptions`` as that photo is estimated with it) and the
record format. A record is used only when its fingerprint is the one the
current run computes, so a changed photo, a changed option or an older Kasumi
estimates again; a record that is not complete JSON (there is none: records
are written under a temporary name and renamed) is estimated again too.

Public: :data:`RECORD_VERSION`, :func:`fingerprint`, :func:`options_key`, :func:`record_path`,
:func:`read_record`, :func:`write_record`, :func:`remove_stale`,
:func:`write_json_atomic`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from typing import TYPE_CHECKING, Any

from ..errors import KasumiInputError

if TYPE_CHECKING:
    import datetime as _dt
    from collections.abc import Iterable

    from ..estimation import EstimateOptions

    Folder = str | os.PathLike[str]

__all__ = [
    "RECORD_VERSION",
    "fingerprint",
    "options_key",
    "read_record",
    "record_path",
    "remove_stale",
    "write_json_atomic",
    "write_record",
]

RECORD_VERSION = 1
"""Format of a record; part of the fingerprint, so a new format estimates again."""

TEMP_MARK = ".kasumi-tmp-"
"""A file being written is ``.<name>.kasumi-tmp-<pid>``: never a record, removed by :func:`remove_stale`."""


def _file_digest(path: str) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise KasumiInputError(f"{path}: cannot read the photo ({exc.strerror or exc})") from None
    return h.hexdigest()


def options_key(when: _dt.datetime | None, options: EstimateOptions) -> str:
    """SHA-256 (hex) of the photo's time, the options it is estimated with and the record format."""
    opts = {k: v for k, v in dataclasses.asdict(options).items() if k != "diagnostics"}
    key = {"version": RECORD_VERSION, "time": when.isoformat() if when is not None else None, "options": opts}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()


def fingerprint(path: str, when: _dt.datetime | None, options: EstimateOptions) -> str:
    """``<options_key>-<SHA-256 of the photo's bytes>``: what a record must match to be used again."""
    return f"{options_key(when, options)}-{_file_digest(path)}"


def record_path(folder: Folder, photo_path: str) -> str:
    """``folder/<photo file name>.json``."""
    return os.path.join(os.fspath(folder), os.path.basename(photo_path) + ".json")


def write_json_atomic(path: str, obj: object) -> str:
    """Write ``obj`` as JSON under a temporary name in the same folder, then rename it to ``path``."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise KasumiInputError(f"{folder}: cannot create the folder ({exc.strerror or exc})") from None
    tmp = os.path.join(folder, f".{os.path.basename(path)}{TEMP_MARK}{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(obj, f, allow_nan=False, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:  # Ctrl-C in the middle too: no temporary file stays
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise KasumiInputError(f"cannot write {path}: {exc.strerror or exc} (disk full?)") from None
        raise
    return path


def write_record(folder: Folder, photo_path: str, fp: str, raw: dict[str, Any]) -> str:
    """The photo's record (``raw`` plus ``photo`` and ``fingerprint``), written atomically."""
    rec = {**raw, "photo": os.path.basename(photo_path), "fingerprint": fp, "record_version": RECORD_VERSION}
    return write_json_atomic(record_path(folder, photo_path), rec)


def read_record(folder: Folder, photo_path: str, fp: str) -> dict[str, Any] | None:
    """The photo's estimate from its record when the record is complete and matches ``fp``; else None.

    ``fp`` is a :func:`fingerprint` (the photo's bytes checked too) or an :func:`options_key` alone (the
    farm's Smooth step: the Estimate task that wrote the record read the photo; an archive's photos are
    not read again)."""
    path = record_path(folder, photo_path)
    try:
        with open(path, encoding="utf-8") as f:
            rec = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("status") not in ("ok", "refused"):
        return None
    have = str(rec.get("fingerprint", ""))
    if have != fp and have.partition("-")[0] != fp:
        return None
    if rec["status"] == "ok" and not all(isinstance(rec.get(k), (int, float)) for k in ("turbidity", "sigma")):
        return None
    return {k: v for k, v in rec.items() if k not in ("photo", "fingerprint", "record_version")}


def remove_stale(folder: Folder, photo_paths: Iterable[str]) -> list[str]:
    """Remove the temporary files a killed writer left for these photos' records; returns their paths.

    Only these photos' (each photo belongs to one task, so a task never removes another one's file)."""
    gone: list[str] = []
    try:
        names = os.listdir(os.fspath(folder))
    except OSError:
        return gone
    mine = {"." + os.path.basename(record_path(folder, p)) + TEMP_MARK for p in photo_paths}
    for name in names:
        if any(name.startswith(m) for m in mine):
            path = os.path.join(os.fspath(folder), name)
            try:
                os.unlink(path)
                gone.append(path)
            except OSError:
                pass
    return gone
