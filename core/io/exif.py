"""
EXIF: exposure, lens and camera tags of JPEG and TIFF photos
============================================================

A small pure-Python reader (no PIL, which Blender does not ship) of the few
EXIF tags Kasumi uses: the exposure of each photo of a bracket and the camera
and lens for a lensfun vignetting profile.

- :func:`read_exif`: ``{"exposure_time": s, "f_number": N, "iso": S,
  "focal_length_mm": f, "make": ..., "model": ..., "lens_model": ...,
  "datetime_original": "YYYY:MM:DD HH:MM:SS", ...}`` (only the tags present)
  from a JPEG (APP1 ``Exif``) or TIFF/DNG file.
- :func:`relative_exposure`: ``t * ISO / N**2`` of several photos, the
  factor their linear values are divided by when they are merged.

References
----------
- CIPA DC-008-2019 (Exif 2.32): the IFD layout and tag numbers
  (ExposureTime 0x829A, FNumber 0x829D, PhotographicSensitivity 0x8827,
  FocalLength 0x920A, LensModel 0xA434, Make 0x010F, Model 0x0110,
  DateTimeOriginal 0x9003, OffsetTimeOriginal 0x9011, SubSecTimeOriginal 0x9291,
  ExifIFD pointer 0x8769).
"""

from __future__ import annotations

import os
import struct

__all__ = ["TAGS", "ExifTags", "read_exif", "relative_exposure"]

ExifValue = str | int | float
"""A tag's value: text (make, dates), an integer (orientation, ISO) or a rational read as a float."""
ExifTags = dict[str, ExifValue]
"""What :func:`read_exif` returns: :data:`TAGS` key -> value."""

TAGS = {
    0x010F: "make",
    0x0112: "orientation",  # 1-8: how to turn the stored rows upright (core/io/orientation.py)
    0x0110: "model",
    0x829A: "exposure_time",
    0x829D: "f_number",
    0x8827: "iso",
    0x920A: "focal_length_mm",
    0xA434: "lens_model",
    0x9003: "datetime_original",  # "YYYY:MM:DD HH:MM:SS", the camera's local clock (sky sequences)
    0x9011: "offset_time_original",  # "+09:00" (Exif 2.31), when the camera records it
    0x9291: "subsec_time_original",  # fraction of a second of DateTimeOriginal, as digits
}
"""EXIF tag number -> the key :func:`read_exif` returns it under."""

_EXIF_IFD = 0x8769
_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 7: 1, 9: 4, 10: 8, 11: 4, 12: 8, 16: 8}
_MAX_HEAD = 1 << 20  # EXIF lives in the first 64 KiB of a JPEG; TIFF IFDs near the start


def _value(tiff: bytes, endian: str, typ: int, count: int, raw: bytes) -> ExifValue | None:
    size = _TYPE_SIZES.get(typ, 1) * count
    data = raw if size <= 4 else None
    if data is None:
        off = struct.unpack(endian + "I", raw)[0]
        data = tiff[off : off + size]
        if len(data) < size:
            return None
    data = data[:size]
    if typ == 2:
        return data.split(b"\x00", 1)[0].decode("latin-1").strip() or None
    if typ in (5, 10):
        fmt = endian + ("%dI" if typ == 5 else "%di") % (2 * count)
        nums = struct.unpack(fmt, data)
        vals = [n / d if d else None for n, d in zip(nums[::2], nums[1::2], strict=False)]
        return vals[0]
    if typ == 3:
        return int(struct.unpack(f"{endian}{count}H", data)[0])
    if typ in (4, 9):
        return int(struct.unpack(endian + ("%dI" if typ == 4 else "%di") % count, data)[0])
    if typ in (11, 12):
        return float(struct.unpack(endian + ("%df" if typ == 11 else "%dd") % count, data)[0])
    return None


def _ifd(tiff: bytes, endian: str, offset: int, out: ExifTags, depth: int = 0) -> None:
    if depth > 2 or offset <= 0 or offset + 2 > len(tiff):
        return
    (n,) = struct.unpack(endian + "H", tiff[offset : offset + 2])
    for i in range(min(n, 512)):
        e = offset + 2 + 12 * i
        if e + 12 > len(tiff):
            return
        tag, typ, count = struct.unpack(endian + "HHI", tiff[e : e + 8])
        raw = tiff[e + 8 : e + 12]
        if tag == _EXIF_IFD:
            _ifd(tiff, endian, struct.unpack(endian + "I", raw)[0], out, depth + 1)
        elif tag in TAGS and count >= 1 and TAGS[tag] not in out:
            try:
                v = _value(tiff, endian, typ, count, raw)
            except struct.error:
                v = None
            if v is not None:
                out[TAGS[tag]] = v


def _tiff_block(head: bytes) -> bytes | None:
    """The TIFF structure of a JPEG's APP1 Exif segment, or of a TIFF/DNG file itself."""
    if head[:4] in (b"II*\x00", b"MM\x00*"):
        return head
    if head[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 4 <= len(head):
        if head[i] != 0xFF:
            return None
        marker = head[i + 1]
        if marker in (0xD9, 0xDA):  # end of image, start of scan: no EXIF before the data
            return None
        (length,) = struct.unpack(">H", head[i + 2 : i + 4])
        seg = head[i + 4 : i + 2 + length]
        if marker == 0xE1 and seg[:6] == b"Exif\x00\x00":
            return seg[6:]
        i += 2 + length
    return None


def read_exif(path: str | os.PathLike[str]) -> ExifTags:
    """The EXIF tags of :data:`TAGS` found in a JPEG, TIFF or DNG file ({} when there are none).

    Never raises for a malformed or missing EXIF block (the photo may still be
    usable); an unreadable file is the decoder's to report.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(_MAX_HEAD)
    except OSError:
        return {}
    tiff = _tiff_block(head)
    if not tiff or len(tiff) < 8:
        return {}
    endian = "<" if tiff[:2] == b"II" else ">" if tiff[:2] == b"MM" else None
    if endian is None:
        return {}
    out: ExifTags = {}
    try:
        _ifd(tiff, endian, struct.unpack(endian + "I", tiff[4:8])[0], out)
    except struct.error:
        return out
    for key in ("exposure_time", "f_number", "focal_length_mm"):
        v = out.get(key)
        if v is not None and not (isinstance(v, (int, float)) and v > 0):
            out.pop(key)
    return out


def relative_exposure(tags: list[ExifTags]) -> list[float] | None:
    """``t * ISO / N**2`` of each photo (only factors that every photo has), or None without ExposureTime.

    >>> relative_exposure([{"exposure_time": 0.01}, {"exposure_time": 0.04}])
    [0.01, 0.04]
    >>> relative_exposure([{"exposure_time": 0.01, "iso": 100}, {"exposure_time": 0.01, "iso": 400}])
    [0.01, 0.04]
    """
    if not tags or any("exposure_time" not in t for t in tags):
        return None
    out = [float(t["exposure_time"]) for t in tags]
    if all(t.get("iso") for t in tags):
        out = [e * float(t["iso"]) / 100.0 for e, t in zip(out, tags, strict=True)]
    if all(t.get("f_number") for t in tags) and len({round(float(t["f_number"]), 2) for t in tags}) > 1:
        out = [e / float(t["f_number"]) ** 2 for e, t in zip(out, tags, strict=True)]
    return out
