"""
Outputs: atomic writes
======================

- :func:`write_exr`, :func:`write_png`, :func:`write_image`, :func:`write_bytes_atomic`: atomic
  writes that never leave a half-written file and refuse to overwrite an input.
- :func:`check_output_path`, :func:`make_output_folder`. Output policy (the CLI and the batch
  script alike): missing output folders are created (as Blender's render output does), an output
  that is an input, or a symlink or hard link to one, is refused (exit 2).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError, one_line
from .files import c_stderr_silenced

__all__ = [
    "check_output_path",
    "make_output_folder",
    "write_bytes_atomic",
    "write_exr",
    "write_image",
    "write_png",
]


def check_output_path(out: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str] | None] = ()) -> Path:
    """Validate an output path before any work is done.

    The output must not be a folder, nor one of ``inputs``, nor a symlink or
    hard link to one (``os.path.samefile`` on existing files, resolved paths
    otherwise). A missing folder is fine when it can be created: the writers
    (:func:`write_bytes_atomic`, :func:`write_exr`) create it when they write
    (:func:`make_output_folder`), so a run refused before writing leaves
    nothing behind.

    Raises
    ------
    KasumiInputError
        When ``out`` is a folder or an input, or its folder cannot be created
        (a file in the way, no permission).
    """
    o = Path(out)
    if o.is_dir():
        raise KasumiInputError(f"{o}: is a folder; give a file name for the output")
    parent = o.resolve().parent
    if not parent.is_dir():
        _check_creatable(o, parent)
    for i in inputs:
        if i is None:
            continue
        ip = Path(i)
        if ip.exists() and o.exists() and os.path.samefile(ip, o):
            raise KasumiInputError(f"{o}: refusing to overwrite the input file; choose another --out")
        if ip.resolve() == o.resolve():
            raise KasumiInputError(f"{o}: refusing to overwrite the input file; choose another --out")
    return o


def _check_creatable(o: Path, parent: Path) -> None:
    """A missing output folder: the nearest existing ancestor must be a folder we may write in."""
    anc = parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise KasumiInputError(f"{o}: cannot create the folder {parent}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise KasumiInputError(
            f"{o}: cannot create the folder {parent} (no permission to write in {anc}); choose another output path"
        )


def make_output_folder(path: str | os.PathLike[str]) -> list[Path]:
    """Create the missing folders above the file ``path``; returns those created (outermost first).

    Raises
    ------
    KasumiInputError
        When a folder cannot be created (one line, exit 2).
    """
    parent = Path(path).resolve().parent
    missing = []
    d = parent
    while not d.exists() and d != d.parent:
        missing.append(d)
        d = d.parent
    missing.reverse()
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _remove_folders(missing)
        why = exc.strerror or one_line(exc)
        raise KasumiInputError(
            f"{path}: cannot create the folder {parent} ({why}); check the path and its permissions"
        ) from None
    return missing


def _remove_folders(created: list[Path]) -> None:
    """Remove folders :func:`make_output_folder` created, innermost first, when still empty."""
    for d in reversed(created):
        with contextlib.suppress(OSError):
            d.rmdir()


def _new_file_mode() -> int:
    """Permission bits a plainly created file gets (0o666 minus the umask).

    ``tempfile.mkstemp`` creates files 0o600; an output renamed from it would
    be unreadable to other users (render-farm nodes, a shared project folder).
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write bytes to ``path`` via a temporary file in the same folder and
    an atomic rename, so readers never see a partial file. Missing folders
    are created (and removed again when the write fails)."""
    p = Path(path)
    created = make_output_folder(p)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=str(p.resolve().parent))
    except OSError as exc:
        _remove_folders(created)
        raise _cannot_write(p, exc) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, p)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_folders(created)
        if isinstance(exc, OSError):
            raise _cannot_write(p, exc) from None
        raise
    return p


def _cannot_write(p: Path, exc: BaseException) -> KasumiInputError:
    """One-line error for a write that the file system refused (permissions, full disk)."""
    why = getattr(exc, "strerror", None) or one_line(exc)
    return KasumiInputError(f"{p}: cannot write the file ({why}); check the folder's permissions and free space")


def write_exr(
    path: str | os.PathLike[str],
    channels: Mapping[str, NDArray[np.floating[Any]]] | NDArray[np.floating[Any]],
    *,
    half: bool = False,
) -> Path:
    """Write an OpenEXR file atomically.

    Parameters
    ----------
    channels : mapping or ndarray
        Either ``{name: (H, W) array}`` or an (H, W, 3|4) RGB(A) array.
    half : bool
        Store 16-bit half floats instead of 32-bit floats.
    """
    import OpenEXR

    p = Path(path)
    dtype = np.float16 if half else np.float32
    if isinstance(channels, np.ndarray):
        arr = channels
        names = "RGBA"[: arr.shape[-1]] if arr.ndim == 3 else "Y"
        chans = {
            n: np.ascontiguousarray(arr[..., i] if arr.ndim == 3 else arr, dtype=dtype) for i, n in enumerate(names)
        }
    else:
        chans = {n: np.ascontiguousarray(a, dtype=dtype) for n, a in channels.items()}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    created = make_output_folder(p)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=".part.exr", dir=str(p.resolve().parent))
    except OSError as exc:
        _remove_folders(created)
        raise _cannot_write(p, exc) from None
    os.close(fd)
    try:
        with c_stderr_silenced():
            OpenEXR.File(header, chans).write(tmp)
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, p)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_folders(created)
        if isinstance(exc, (OSError, RuntimeError)):  # OpenEXR reports I/O failures as RuntimeError
            raise _cannot_write(p, exc) from None
        raise
    return p


def write_png(
    path: str | os.PathLike[str],
    image: NDArray[np.floating[Any] | np.unsignedinteger[Any]],
    *,
    encode_srgb: bool = True,
    bits: int = 8,
) -> Path:
    """Write an RGB(A) image as PNG atomically.

    Parameters
    ----------
    image : ndarray
        (H, W, 3|4) float in [0, 1] (linear when ``encode_srgb``) or uint8.
    encode_srgb : bool
        Apply the sRGB encoding to float input (alpha stays linear).
    bits : int
        8 or 16.
    """
    import cv2

    arr = np.asarray(image)
    if arr.dtype != np.uint8 and arr.dtype != np.uint16:
        x = np.nan_to_num(arr.astype(np.float32), nan=0.0, posinf=1.0, neginf=0.0)
        x = np.clip(x, 0.0, 1.0)
        if encode_srgb:
            c = x[..., :3]
            c = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
            x = np.concatenate([c, x[..., 3:]], axis=-1) if x.shape[-1] == 4 else c
        full = 255 if bits == 8 else 65535
        arr = np.round(x * full).astype(np.uint8 if bits == 8 else np.uint16)
    if arr.ndim == 3:
        arr = arr[..., [2, 1, 0, 3][: arr.shape[-1]]] if arr.shape[-1] == 4 else arr[..., ::-1]
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:  # pragma: no cover
        raise KasumiInputError(f"{path}: PNG encoding failed")
    return write_bytes_atomic(path, buf.tobytes())


def write_image(
    path: str | os.PathLike[str], rgba: NDArray[np.floating[Any]], inputs: Iterable[str | os.PathLike[str] | None] = ()
) -> Path:
    """Write linear RGB(A) to ``.exr`` (float) or ``.png`` (sRGB 8-bit)
    depending on the extension, refusing to overwrite any of ``inputs``."""
    p = check_output_path(path, inputs)
    ext = p.suffix.lower()
    if ext == ".exr":
        return write_exr(p, rgba)
    if ext == ".png":
        return write_png(p, rgba)
    raise KasumiInputError(f"{p}: unsupported output type {ext!r}; use .exr or .png")
