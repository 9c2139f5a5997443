"""
Image headers: the size of an image before any pixel is decoded
================================================================

Every image Kasumi reads goes through :func:`check_image_size` first: a small
pure-Python reader takes the width, height, channel count and (for OpenEXR)
the parts from the file's header, recognised by its signature (never by its
extension, since OpenCV picks its decoder by signature too), and refuses an
image larger than the pixel limit before OpenCV or OpenEXR allocate anything.

Policy (the guarantee: no image input makes Kasumi allocate more than the
documented limit, :data:`core.options.MAX_PIXELS_DEFAULT` unless
``--max-pixels`` raises it):

- ``width x height`` of the image (of every part of an OpenEXR file, of a
  TIFF tile or a strip) must not exceed ``max_pixels``;
- the values to decode (pixels x channels, summed over the parts of a
  multi-part EXR) must not exceed ``VALUES_PER_PIXEL x max_pixels``
  (4: as many values as ``max_pixels`` RGBA pixels);
- a file OpenCV decodes must not be larger than
  ``FILE_BYTES_PER_PIXEL x max_pixels + FILE_BYTES_SLACK`` (it is read into
  memory whole);
- formats without a reader here (JPEG 2000, Sun raster, GIF, ...) are refused
  as unsupported rather than decoded blind: a compressed file's size does not
  bound its decoded size;
- deep (multi-sample) OpenEXR is refused: its memory is not in the header.

Recognised: PNG (IHDR), JPEG (the first SOFn marker, segments skipped by
length), TIFF and BigTIFF (the first IFD, both byte orders), BMP (core and
info headers), WebP (VP8, VP8L, VP8X), Radiance HDR (the ``-Y H +X W``
resolution line in any orientation), OpenEXR (the ``dataWindow`` and
``channels`` of every part, single- and multi-part) and PNM/PAM/PFM.

Public: :class:`ImageHeader`, :func:`read_header`, :func:`check_image_size`,
:func:`check_max_pixels`, :data:`VALUES_PER_PIXEL`,
:data:`FILE_BYTES_PER_PIXEL`, :data:`FILE_BYTES_SLACK`, :data:`FORMATS`.

Examples
--------
>>> import struct, zlib, tempfile, os
>>> ihdr = struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
>>> png = b"\\x89PNG\\r\\n\\x1a\\n" + struct.pack(">I", 13) + b"IHDR" + ihdr
>>> png += struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
>>> fd, path = tempfile.mkstemp(suffix=".png"); _ = os.write(fd, png); os.close(fd)
>>> h = read_header(path)
>>> h.format, h.width, h.height, h.channels
('png', 100000, 100000, 3)
>>> check_image_size(path)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
core.errors.KasumiInputError: ...: the PNG image is 100000x100000 pixels (10000 Mpx), over the limit of 100 Mpx ...
>>> os.unlink(path)

References
----------
- PNG (ISO/IEC 15948:2004) 11.2.2 IHDR; JPEG (ITU-T T.81) B.2.2 frame header;
  TIFF 6.0 section 2 and BigTIFF; Microsoft BITMAPINFOHEADER; WebP container
  (RFC 9649); Radiance file format (Ward, Graphics Gems II); OpenEXR file
  layout (openexr.com, "OpenEXR File Layout"); Netpbm PNM/PAM, PFM.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from ..errors import KasumiInputError

__all__ = [
    "FILE_BYTES_PER_PIXEL",
    "FILE_BYTES_SLACK",
    "FORMATS",
    "VALUES_PER_PIXEL",
    "ImageHeader",
    "check_image_size",
    "check_max_pixels",
    "read_header",
]

VALUES_PER_PIXEL = 4
"""An image may hold at most this many values (channels x pixels, over all
parts) per pixel of the limit: an RGBA image of ``max_pixels`` pixels."""

FILE_BYTES_PER_PIXEL = 16
"""A file OpenCV decodes is read into memory whole; it may be at most this
many bytes per pixel of the limit (an uncompressed 16-bit RGBA TIFF needs 8)
plus :data:`FILE_BYTES_SLACK`."""

FILE_BYTES_SLACK = 16 * 2**20
"""Metadata allowance of the file-size limit (ICC profiles, EXIF, previews)."""

FORMATS = ("PNG", "JPEG", "TIFF", "BMP", "WebP", "Radiance HDR", "OpenEXR", "PNM/PFM")
"""The formats whose header is read (every other format is refused)."""

_MAX_HEADER_BYTES = 1 << 20
"""Text headers (Radiance, PNM) and EXR attribute lists are read up to this far."""

_MAX_EXR_PARTS = 4096
_MAX_EXR_ATTRIBUTES = 65536
_MAX_JPEG_SEGMENTS = 65536
_MAX_HEADER_SCAN = 64 * 2**20
"""A JPEG's frame header must come within this many marker segments and bytes."""


@dataclass(frozen=True)
class ImageHeader:
    """What a file's header says about its size.

    Attributes
    ----------
    format : str
        ``png``, ``jpeg``, ``tiff``, ``bmp``, ``webp``, ``hdr``, ``exr``, ``pnm`` or ``pfm``.
    width, height : int
        Of the image (the largest part of a multi-part EXR).
    channels : int
        Values per pixel (summed over the parts of an EXR, whose ``values`` is exact).
    values : int
        Values to decode: ``width * height * channels``, or for EXR the sum over
        parts and channels (a TIFF tile larger than the image counts as the tile).
    buffer_pixels : int
        The largest pixel block a decoder allocates (the image, a part, a TIFF tile or strip).
    parts : int
        Parts of an OpenEXR file (1 otherwise).
    bits : int
        Bits per sample the header gives (PNG's bit depth, JPEG's precision; 0: not read).
    """

    format: str
    width: int
    height: int
    channels: int = 3
    values: int = 0
    buffer_pixels: int = 0
    parts: int = 1
    bits: int = 0

    @property
    def pixels(self) -> int:
        """``width * height``."""
        return self.width * self.height


class _Corrupt(Exception):
    """A recognised signature with an unreadable header (turned into KasumiInputError)."""


class _Unsupported(Exception):
    """A readable header of a variant Kasumi does not decode (turned into KasumiInputError)."""


class _Reader:
    """Bounded reads from an open binary file; EOF is a corrupt header."""

    def __init__(self, fh: BinaryIO, size: int) -> None:
        self.fh, self.size = fh, size

    def at(self, offset: int, n: int) -> bytes:
        if offset < 0 or n < 0 or offset + n > self.size:
            raise _Corrupt("truncated header")
        self.fh.seek(offset)
        data = self.fh.read(n)
        if len(data) != n:
            raise _Corrupt("truncated header")
        return data

    def head(self, n: int) -> bytes:
        self.fh.seek(0)
        return self.fh.read(min(n, self.size))


def _header(
    fmt: str,
    w: int,
    h: int,
    channels: int,
    values: int | None = None,
    buffer_pixels: int | None = None,
    parts: int = 1,
    bits: int = 0,
) -> ImageHeader:
    if w <= 0 or h <= 0:
        raise _Corrupt(f"image size {w}x{h}")
    values = w * h * channels if values is None else values
    return ImageHeader(
        fmt, int(w), int(h), int(channels), int(values), int(buffer_pixels or w * h), int(parts), int(bits)
    )


# ------------------------------------------------------------------ formats
def _png(r: _Reader) -> ImageHeader:
    """IHDR is the first chunk: width, height, bit depth, colour type."""
    length, kind = struct.unpack(">I4s", r.at(8, 8))
    if kind != b"IHDR" or length != 13:
        raise _Corrupt("no IHDR chunk")
    w, h, bits, colour = struct.unpack(">IIBB", r.at(16, 10))
    return _header("png", w, h, {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}.get(colour, 4), bits=bits)


_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_STANDALONE = frozenset(range(0xD0, 0xD8)) | {0x01, 0xD8}


def _jpeg(r: _Reader) -> ImageHeader:
    """Walk the marker segments (skipping each by its length) to the first SOFn."""
    pos = 2
    for _ in range(_MAX_JPEG_SEGMENTS):
        if pos > _MAX_HEADER_SCAN:
            break
        b = r.at(pos, 2)
        if b[0] != 0xFF:
            raise _Corrupt("marker expected")
        marker = b[1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        pos += 2
        if marker in _STANDALONE:
            continue
        if marker in (0xD9, 0xDA):
            raise _Corrupt("no frame header (SOF) before the image data")
        (length,) = struct.unpack(">H", r.at(pos, 2))
        if marker in _SOF:
            precision, h, w, comps = struct.unpack(">BHHB", r.at(pos + 2, 6))
            if h == 0:
                raise _Unsupported("a JPEG whose height is deferred to a DNL marker is not supported; re-save it")
            return _header("jpeg", w, h, max(comps, 1), bits=precision)
        if length < 2:
            raise _Corrupt("segment length")
        pos += length
    raise _Corrupt(f"no frame header (SOF) in the first {_MAX_JPEG_SEGMENTS} segments or {_MAX_HEADER_SCAN >> 20} MiB")


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4), 16: ("Q", 8), 8: ("h", 2), 9: ("i", 4), 17: ("q", 8)}
_TIFF_TAGS = {256: "width", 257: "height", 277: "spp", 322: "tw", 323: "th"}


def _tiff(r: _Reader) -> ImageHeader:
    """ImageWidth/ImageLength (and tiles, strips, samples) of the first IFD."""
    bo = "<" if r.at(0, 2) == b"II" else ">"
    (version,) = struct.unpack(bo + "H", r.at(2, 2))
    big = version == 43
    if big:
        (ifd,) = struct.unpack(bo + "Q", r.at(8, 8))
        count_fmt, entry, value_size, voff = "Q", 20, 8, 12
    else:
        (ifd,) = struct.unpack(bo + "I", r.at(4, 4))
        count_fmt, entry, value_size, voff = "H", 12, 4, 8
    nsize = struct.calcsize(count_fmt)
    (n,) = struct.unpack(bo + count_fmt, r.at(ifd, nsize))
    if n > 4096:
        raise _Corrupt(f"{n} IFD entries")
    table = r.at(ifd + nsize, n * entry)
    tags = {}
    for i in range(n):
        e = table[i * entry : (i + 1) * entry]
        tag, typ = struct.unpack(bo + "HH", e[:4])
        if tag in _TIFF_TAGS and typ in _TIFF_TYPES:
            code, size = _TIFF_TYPES[typ]
            if size <= value_size:
                (tags[_TIFF_TAGS[tag]],) = struct.unpack(bo + code, e[voff : voff + size])
    if "width" not in tags or "height" not in tags:
        raise _Corrupt("no ImageWidth/ImageLength")
    w, h, spp = tags["width"], tags["height"], max(int(tags.get("spp", 1)), 1)
    if w <= 0 or h <= 0:
        raise _Corrupt(f"image size {w}x{h}")
    block = w * h
    if "tw" in tags and "th" in tags:
        block = max(block, abs(tags["tw"]) * abs(tags["th"]))
    return _header("tiff", w, h, spp, values=block * spp, buffer_pixels=block)


def _bmp(r: _Reader) -> ImageHeader:
    """BITMAPCOREHEADER (12 bytes: 16-bit sizes) or BITMAPINFOHEADER and later (signed 32-bit)."""
    (dib,) = struct.unpack("<I", r.at(14, 4))
    if dib == 12:
        w, h, _planes, bits = struct.unpack("<HHHH", r.at(18, 8))
    elif dib >= 40:
        w, h, _planes, bits = struct.unpack("<iiHH", r.at(18, 12))
    else:
        raise _Corrupt(f"DIB header size {dib}")
    return _header("bmp", abs(w), abs(h), 4 if bits == 32 else 3)


def _webp(r: _Reader) -> ImageHeader:
    """The first chunk: VP8 (key frame), VP8L (lossless) or VP8X (extended: the canvas)."""
    kind = r.at(12, 4)
    if kind == b"VP8 ":
        if r.at(23, 3) != b"\x9d\x01\x2a":
            raise _Corrupt("no VP8 key frame")
        w, h = struct.unpack("<HH", r.at(26, 4))
        return _header("webp", w & 0x3FFF, h & 0x3FFF, 3)
    if kind == b"VP8L":
        if r.at(20, 1) != b"\x2f":
            raise _Corrupt("no VP8L signature")
        (bits,) = struct.unpack("<I", r.at(21, 4))
        return _header("webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1, 4)
    if kind == b"VP8X":
        b = r.at(24, 6)
        w = int.from_bytes(b[:3], "little") + 1
        h = int.from_bytes(b[3:], "little") + 1
        return _header("webp", w, h, 4)
    raise _Corrupt(f"unknown first chunk {kind!r}")


_HDR_RES = re.compile(rb"^([-+])([XY])\s+(\d+)\s+([-+])([XY])\s+(\d+)\s*$")


def _text_lines(r: _Reader) -> list[bytes]:
    """Lines of the file's start (a text header), up to :data:`_MAX_HEADER_BYTES`."""
    data = r.head(_MAX_HEADER_BYTES)
    return data.split(b"\n")


def _radiance(r: _Reader) -> ImageHeader:
    """Header lines up to a blank line, then ``-Y H +X W`` (any of the eight orientations)."""
    lines = _text_lines(r)
    for i, line in enumerate(lines[1:-1], 1):
        if not line.strip():
            m = _HDR_RES.match(lines[i + 1].strip())
            if not m or m.group(2) == m.group(5):
                raise _Corrupt("no resolution line after the header")
            size = {m.group(2): int(m.group(3)), m.group(5): int(m.group(6))}
            return _header("hdr", size[b"X"], size[b"Y"], 3)
    raise _Corrupt("no end of the header")


_PNM_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


def _pnm(r: _Reader) -> ImageHeader:
    """P1-P6 (``P6 W H MAX``, comments allowed), P7 (``WIDTH``/``HEIGHT``/``DEPTH`` lines) and PF/Pf."""
    data = r.head(_MAX_HEADER_BYTES)
    magic = data[:2]
    if magic == b"P7":
        fields = dict(re.findall(rb"^(WIDTH|HEIGHT|DEPTH)\s+(\d+)", data.split(b"ENDHDR")[0], re.M))
        if b"WIDTH" not in fields or b"HEIGHT" not in fields:
            raise _Corrupt("no WIDTH/HEIGHT")
        return _header("pnm", int(fields[b"WIDTH"]), int(fields[b"HEIGHT"]), int(fields.get(b"DEPTH", 3)))
    tokens: list[int] = []
    pos = 2
    while len(tokens) < 2:
        m = _PNM_TOKEN.match(data, pos)
        if not m or not m.group(1).isdigit():
            raise _Corrupt("no width and height")
        tokens.append(int(m.group(1)))
        pos = m.end()
    channels = 3 if magic in (b"P3", b"P6", b"PF") else 1
    return _header("pfm" if magic in (b"PF", b"Pf") else "pnm", tokens[0], tokens[1], channels)


# -------------------------------------------------------------------- OpenEXR
_EXR_TILED, _EXR_LONG_NAMES, _EXR_DEEP, _EXR_MULTIPART = 0x200, 0x400, 0x800, 0x1000


def _cstring(r: _Reader, pos: int, limit: int = 256) -> tuple[bytes, int]:
    """A NUL-terminated string at ``pos`` (at most ``limit`` bytes) and the position after it."""
    chunk = r.at(pos, min(limit + 1, r.size - pos))
    end = chunk.find(b"\x00")
    if end < 0:
        raise _Corrupt("attribute name too long or unterminated")
    return chunk[:end], pos + end + 1


def _exr_channels(value: bytes) -> int:
    """Channel count of a ``chlist`` (name, type, pLinear, reserved, xSampling, ySampling; NUL-terminated list)."""
    n, pos = 0, 0
    while pos < len(value) and value[pos] != 0:
        end = value.find(b"\x00", pos)
        if end < 0:
            raise _Corrupt("channel list")
        pos = end + 1 + 16
        n += 1
    return n


def _exr_part(r: _Reader, pos: int, budget: list[int]) -> tuple[dict[str, Any], int]:
    """The attributes of one header (dataWindow, channels, type) and the position after its NUL.

    ``budget`` is a one-element list: the attributes still allowed in the whole file."""
    attrs: dict[str, Any] = {}
    while budget[0] > 0:
        budget[0] -= 1
        name, pos = _cstring(r, pos)
        if not name:
            return attrs, pos
        typ, pos = _cstring(r, pos)
        (size,) = struct.unpack("<i", r.at(pos, 4))
        pos += 4
        if size < 0 or pos + size > r.size:
            raise _Corrupt(f"attribute {name.decode('latin-1')!r} of {size} bytes")
        if name == b"dataWindow" and typ == b"box2i" and size == 16:
            attrs["window"] = struct.unpack("<iiii", r.at(pos, 16))
        elif name == b"channels" and typ == b"chlist":
            attrs["channels"] = _exr_channels(r.at(pos, min(size, _MAX_HEADER_BYTES)))
        elif name == b"type" and typ == b"string":
            attrs["type"] = r.at(pos, min(size, 64))
        elif name == b"tiles" and typ == b"tiledesc" and size >= 8:
            attrs["tile"] = struct.unpack("<II", r.at(pos, 8))
        pos += size
    raise _Corrupt("too many attributes")


def _exr(r: _Reader) -> ImageHeader:
    """The dataWindow and channel list of every part (multi-part: headers until an empty one)."""
    (version,) = struct.unpack("<I", r.at(4, 4))
    if version & _EXR_DEEP and not version & _EXR_MULTIPART:
        raise _Unsupported("deep (multi-sample) OpenEXR is not supported; save a flat image")
    parts: list[dict[str, Any]] = []
    pos, budget = 8, [_MAX_EXR_ATTRIBUTES]
    while len(parts) < _MAX_EXR_PARTS:
        attrs, pos = _exr_part(r, pos, budget)
        if not attrs and parts:
            break  # the empty header that ends a multi-part list
        if "window" not in attrs:
            raise _Corrupt("no dataWindow")
        if attrs.get("type", b"").startswith(b"deep"):
            raise _Unsupported("deep (multi-sample) OpenEXR is not supported; save a flat image")
        parts.append(attrs)
        if not version & _EXR_MULTIPART:
            break
    sizes = []
    for a in parts:
        x0, y0, x1, y1 = a["window"]
        sizes.append((x1 - x0 + 1, y1 - y0 + 1, max(a.get("channels", 1), 1)))
    if any(w <= 0 or h <= 0 for w, h, _ in sizes):
        raise _Corrupt("empty dataWindow")
    w, h, _ = max(sizes, key=lambda s: s[0] * s[1])
    values = sum(pw * ph * c for pw, ph, c in sizes)
    block = max([w * h] + [a["tile"][0] * a["tile"][1] for a in parts if "tile" in a])
    return _header("exr", w, h, sum(c for *_, c in sizes), values=values, buffer_pixels=block, parts=len(parts))


_SIGNATURES = (
    (b"\x89PNG\r\n\x1a\n", _png, "PNG"),
    (b"\xff\xd8\xff", _jpeg, "JPEG"),
    (b"II*\x00", _tiff, "TIFF"),
    (b"MM\x00*", _tiff, "TIFF"),
    (b"II+\x00", _tiff, "TIFF"),
    (b"MM\x00+", _tiff, "TIFF"),
    (b"BM", _bmp, "BMP"),
    (b"v/1\x01", _exr, "OpenEXR"),
    (b"#?", _radiance, "Radiance HDR"),
    (b"PF", _pnm, "PFM"),
    (b"Pf", _pnm, "PFM"),
) + tuple((b"P" + bytes([c]), _pnm, "PNM") for c in b"1234567")


def _parser(head: bytes) -> tuple[Callable[[_Reader], ImageHeader], str] | tuple[None, None]:
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return _webp, "WebP"
    for sig, fn, name in _SIGNATURES:
        if head.startswith(sig):
            return fn, name
    return None, None


def read_header(path: str | os.PathLike[str]) -> ImageHeader:
    """The size of the image in ``path`` from its header alone (no pixel is decoded).

    Raises
    ------
    KasumiInputError
        The file cannot be opened, its signature is none of :data:`FORMATS`,
        or its header is truncated or corrupt.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            r = _Reader(fh, size)
            fn, name = _parser(r.head(16))
            if fn is None:
                raise KasumiInputError(
                    f"{p}: cannot decode the image (not an image, truncated or an unsupported format); "
                    "use EXR, HDR, PNG, JPEG, TIFF, BMP or WebP"
                )
            try:
                return fn(r)
            except _Unsupported as exc:
                raise KasumiInputError(f"{p}: {exc}") from None
            except (_Corrupt, struct.error) as exc:
                raise KasumiInputError(
                    f"{p}: cannot decode the {name} image: its header is corrupt ({exc}); "
                    "the file may be truncated or damaged"
                ) from None
    except OSError as exc:
        raise KasumiInputError(f"{p}: cannot read the file ({exc.strerror or exc}); check its permissions") from None


def check_max_pixels(max_pixels: float | str | None) -> int:
    """The pixel limit: :data:`core.options.MAX_PIXELS_DEFAULT` for None, else checked against the schema.

    >>> check_max_pixels(None)
    100000000
    >>> check_max_pixels(10)
    Traceback (most recent call last):
    ...
    core.errors.KasumiInputError: --max-pixels 10: expected a whole number in [1024, 2e+09]
    """
    from ..options import MAX_PIXELS_DEFAULT, check_value, option

    if max_pixels is None:
        return MAX_PIXELS_DEFAULT
    return int(check_value(option("max_pixels"), max_pixels))


def _mpx(n: int) -> str:
    if n >= 10**7:
        return f"{n / 1e6:.0f} Mpx"
    return f"{n / 1e6:.3g} Mpx" if n >= 10**6 else f"{n} pixels"


def check_image_size(
    path: str | os.PathLike[str], max_pixels: int | None = None, *, decoded_in_memory: bool = False
) -> ImageHeader:
    """The header of ``path``, or KasumiInputError when the image is over the limit.

    Parameters
    ----------
    max_pixels : int, optional
        The limit (``--max-pixels``); None is :data:`core.options.MAX_PIXELS_DEFAULT`.
    decoded_in_memory : bool
        The whole file is read into memory before decoding (OpenCV): also
        limit the file size (see the module docstring).
    """
    limit = check_max_pixels(max_pixels)
    hdr = read_header(path)
    kind = {"exr": "EXR", "hdr": "HDR", "webp": "WebP", "tiff": "TIFF", "pfm": "PFM", "pnm": "PNM"}.get(
        hdr.format, hdr.format.upper()
    )
    raise_it = "raise --max-pixels to read it"
    over = f"over the limit of {_mpx(limit)} (--max-pixels {limit}); {raise_it}"
    if hdr.pixels > limit:
        what = f"{hdr.width}x{hdr.height} pixels ({_mpx(hdr.pixels)})"
        part = f" in one of its {hdr.parts} parts" if hdr.parts > 1 else ""
        raise KasumiInputError(f"{path}: the {kind} image is {what}{part}, {over}")
    if hdr.buffer_pixels > limit:
        raise KasumiInputError(f"{path}: the {kind} image's tiles or strips are {_mpx(hdr.buffer_pixels)} each, {over}")
    if hdr.values > VALUES_PER_PIXEL * limit:
        raise KasumiInputError(
            f"{path}: the {kind} image holds {hdr.values} values ({hdr.channels} channels in {hdr.parts} part(s) "
            f"of up to "
            f"{hdr.width}x{hdr.height}), more than {VALUES_PER_PIXEL} per pixel of the limit of {_mpx(limit)} "
            f"(--max-pixels {limit}); {raise_it}"
        )
    if decoded_in_memory:
        size = Path(path).stat().st_size
        cap = FILE_BYTES_PER_PIXEL * limit + FILE_BYTES_SLACK
        if size > cap:
            raise KasumiInputError(
                f"{path}: the file is {size / 2**20:.0f} MiB, more than a {hdr.width}x{hdr.height} image within the "
                f"limit of {_mpx(limit)} can need ({cap / 2**20:.0f} MiB, --max-pixels {limit}); {raise_it}"
            )
    return hdr
