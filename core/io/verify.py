"""
Is a written image complete? Temporary names and the check before the rename
============================================================================

Blender's image writers report a failed write (a full disk) only in its log:
the file is left empty, truncated or unreadable and the render "succeeds".
So every file the add-on has Blender write is written under a temporary name
(:func:`partial_path`), checked here (:func:`verify_image_file`) and only then
renamed to its final name: no half-written file ever carries a final name.

The check decodes the file by its final name's type:

- PNG: every chunk's CRC, IHDR present and IEND last (:func:`png_size`, pure
  Python, no decoder);
- OpenEXR: read whole (:func:`core.io.exr.read_exr_channels`);
- JPEG: the end marker present, then decoded with OpenCV.

Headless (no bpy): the add-on's render steps (``addon/pipeline/render.py``)
and the batch script call it.

Public: :func:`partial_path`, :func:`png_size`, :func:`decoded_size`,
:func:`verify_image_file`, :func:`remove_file`, :data:`RENDER_MAX_PIXELS`.

Examples
--------
>>> import struct, zlib
>>> def chunk(kind, body):
...     return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
>>> png = b"\\x89PNG\\r\\n\\x1a\\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 3, 2, 8, 2, 0, 0, 0)) + chunk(b"IEND", b"")
>>> png_size(png)
(3, 2)
>>> png_size(png[:-4])
'truncated'
"""

from __future__ import annotations

import os
import struct
import zlib

from ..errors import KasumiInputError

__all__ = ["RENDER_MAX_PIXELS", "decoded_size", "partial_path", "png_size", "remove_file", "verify_image_file"]

RENDER_MAX_PIXELS = 2_000_000_000
"""Pixel limit for reading back Blender's own renders (the largest ``--max-pixels``): a .blend's
render size is its own business, not a photo's limit."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def partial_path(path: str) -> str:
    """The temporary name a file is written under before it is checked and renamed to ``path``.

    >>> partial_path("/out/frame_0001.png").startswith("/out/frame_0001.kasumi-partial-")
    True
    >>> partial_path("/out/frame.exr").endswith(".exr")
    True
    """
    stem, ext = os.path.splitext(path)
    return f"{stem}.kasumi-partial-{os.getpid()}{ext}"


def remove_file(path: str) -> None:
    """Remove ``path`` (a file or a link) if it is there; a failure to remove it is ignored."""
    try:
        if os.path.lexists(path):
            os.unlink(path)
    except OSError:
        pass


def png_size(data: bytes) -> tuple[int, int] | str:
    """``(width, height)`` of a complete PNG (every chunk's CRC checked, IEND last), else the reason it is not one."""
    if data[:8] != PNG_SIGNATURE:
        return "no PNG signature"
    pos, size = 8, None
    while pos + 12 <= len(data):
        n, kind = struct.unpack(">I4s", data[pos : pos + 8])
        if pos + 12 + n > len(data):
            break
        if zlib.crc32(data[pos + 4 : pos + 8 + n]) != struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])[0]:
            return f"a corrupt {kind.decode('latin-1')} chunk"
        if kind == b"IHDR":
            size = struct.unpack(">II", data[pos + 8 : pos + 16])
        pos += 12 + n
        if kind == b"IEND":
            return ("data after the end" if pos != len(data) else size) if size else "no IHDR chunk"
    return "truncated"


def decoded_size(path: str, ext: str) -> tuple[int, int] | str:
    """``(width, height)`` of a complete image file of type ``ext`` (``.exr``, ``.png``, ``.jpg``), or the reason
    why it is not one."""
    if ext == ".exr":
        from .exr import read_exr_channels

        try:
            h, w = next(iter(read_exr_channels(path, max_pixels=RENDER_MAX_PIXELS).values())).shape
        except KasumiInputError:
            return "not a readable OpenEXR"
        return (w, h)
    with open(path, "rb") as fh:
        data = fh.read()
    if ext == ".png":
        return png_size(data)
    if not (data[:2] == b"\xff\xd8" and data.rstrip(b"\x00")[-2:] == b"\xff\xd9"):
        return "truncated (no JPEG end marker)"
    import cv2
    import numpy as np

    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return "undecodable" if arr is None else (arr.shape[1], arr.shape[0])


def verify_image_file(path: str, final: str, size: tuple[int, int]) -> None:
    """Raise :class:`KasumiInputError` unless ``path`` (to become ``final``) is a complete ``size`` = (w, h) image.

    The file is decoded as ``final``'s type (EXR), checked chunk by chunk
    (PNG) or checked for its end marker and decoded (JPEG). A file that fails
    is removed, and the message is one line: ``cannot write FINAL: why (disk
    full?)``.
    """
    if not os.path.isfile(path):
        why = "Blender wrote no file"
    else:
        n = os.path.getsize(path)
        got = decoded_size(path, os.path.splitext(final)[1].lower()) if n else None
        if isinstance(got, tuple) and tuple(got) == tuple(size):
            return
        if got is None:
            why = "Blender wrote an empty file"
        elif isinstance(got, tuple):
            why = f"Blender wrote a {got[0]}x{got[1]} image instead of {size[0]}x{size[1]}"
        else:
            why = f"the {n}-byte file Blender wrote is {got}"
    remove_file(path)
    raise KasumiInputError(f"cannot write {final}: {why} (disk full?)")
