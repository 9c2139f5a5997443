"""No image input makes Kasumi allocate more than the documented pixel limit.

Tiny files whose headers claim a huge size, written by hand here (independent
of :mod:`core.io.headers`), in every format Kasumi reads: each is refused with
exit 2 and one line naming the size, the limit and ``--max-pixels``, before
OpenCV or OpenEXR see the file (their entry points fail the test if reached, and
an address-space limit of 1.5 GB holds). A real image just over a lowered ``--max-pixels`` is refused
and one at the limit works; the header reader agrees with the decoders on
real files.
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.cli.main import main
from core.compositing import CameraView
from core.errors import KasumiInputError
from core.fisheye import FisheyeCamera
from core.io import read_exr_channels, read_image, write_exr
from core.io.headers import read_header
from core.sky import render_fisheye_sky

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ crafting
def _smooth(size=64):
    yy, xx = np.mgrid[:size, :size]
    return np.stack([xx * 3, yy * 3, (xx + yy) * 2], -1).astype(np.uint8)


def _encoded(ext, params=()):
    ok, buf = cv2.imencode(ext, _smooth(), list(params))
    assert ok
    return bytearray(buf.tobytes())


def png(w, h):
    """A real 64x64 PNG with its IHDR rewritten (and its CRC fixed, libpng checks it)."""
    b = _encoded(".png")
    b[16:24] = struct.pack(">II", w, h)
    b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
    return bytes(b)


def jpeg(w, h):
    """A real 64x64 JPEG with the size in its SOF0 segment rewritten, padded with a comment to ~3.4 KB."""
    b = _encoded(".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95])
    i = 2
    while not (0xC0 <= b[i + 1] <= 0xCF and b[i + 1] not in (0xC4, 0xC8, 0xCC)):
        i += 2 + struct.unpack(">H", b[i + 2 : i + 4])[0]
    b[i + 5 : i + 9] = struct.pack(">HH", h, w)
    pad = max(0, 3400 - len(b))
    return bytes(b[:2] + b"\xff\xfe" + struct.pack(">H", pad + 2) + b"k" * pad + b[2:])


def tiff(w, h, order="<", big=False):
    """Baseline uncompressed RGB TIFF (or BigTIFF) with one 64-byte strip."""
    entries = [
        (256, 4, w),
        (257, 4, h),
        (258, 3, 8),
        (259, 3, 1),
        (262, 3, 2),
        (273, 4, 0),
        (277, 3, 3),
        (278, 4, 1),
        (279, 4, 64),
    ]
    if big:
        head = (b"II" if order == "<" else b"MM") + struct.pack(order + "HHHQ", 43, 8, 0, 16)
        ifd = struct.pack(order + "Q", len(entries))
        for tag, typ, val in entries:
            ifd += struct.pack(order + "HHQ", tag, typ, 1) + struct.pack(order + ("H" if typ == 3 else "I"), val).ljust(
                8, b"\0"
            )
        return head + ifd + struct.pack(order + "Q", 0) + b"\x80" * 64
    head = (b"II" if order == "<" else b"MM") + struct.pack(order + "HI", 42, 8)
    ifd = struct.pack(order + "H", len(entries))
    for tag, typ, val in entries:
        ifd += struct.pack(order + "HHI", tag, typ, 1) + struct.pack(order + ("H" if typ == 3 else "I"), val).ljust(
            4, b"\0"
        )
    return head + ifd + struct.pack(order + "I", 0) + b"\x80" * 64


def bmp(w, h):
    """BITMAPINFOHEADER, 24 bit, uncompressed, 64 bytes of pixels."""
    info = struct.pack("<IiiHHIIiiII", 40, w, h, 1, 24, 0, 0, 2835, 2835, 0, 0)
    return b"BM" + struct.pack("<IHHI", 54 + 64, 0, 0, 54) + info + b"\x80" * 64


def _riff(chunks: bytes) -> bytes:
    return b"RIFF" + struct.pack("<I", 4 + len(chunks)) + b"WEBP" + chunks


def webp_vp8l(w, h):
    b = _encoded(".webp", [cv2.IMWRITE_WEBP_QUALITY, 101])  # lossless: a VP8L chunk
    assert b[12:16] == b"VP8L"
    b[21:25] = struct.pack("<I", (w - 1) | (h - 1) << 14 | (struct.unpack("<I", b[21:25])[0] & 0xF0000000))
    return bytes(b)


def webp_vp8(w, h):
    b = _encoded(".webp", [cv2.IMWRITE_WEBP_QUALITY, 80])  # lossy: a VP8 key frame
    assert b[12:16] == b"VP8 "
    b[26:30] = struct.pack("<HH", w, h)
    return bytes(b)


def webp_vp8x(w, h):
    b = _encoded(".webp", [cv2.IMWRITE_WEBP_QUALITY, 101])
    vp8x = b"VP8X" + struct.pack("<I", 10) + b"\0\0\0\0" + (w - 1).to_bytes(3, "little") + (h - 1).to_bytes(3, "little")
    return _riff(vp8x + bytes(b[12:]))


def hdr(w, h, orientation="-Y {h} +X {w}"):
    return (
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1\n\n"
        + orientation.format(w=w, h=h).encode()
        + b"\n"
        + b"\x80" * 256
    )


def _attr(name, typ, value: bytes) -> bytes:
    return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _exr_header(w, h, channels="RGB", extra=b""):
    chlist = b"".join(c.encode() + b"\0" + struct.pack("<iB3xii", 1, 0, 1, 1) for c in channels) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    return (
        _attr("channels", "chlist", chlist)
        + _attr("compression", "compression", b"\0")
        + _attr("dataWindow", "box2i", box)
        + _attr("displayWindow", "box2i", box)
        + _attr("lineOrder", "lineOrder", b"\0")
        + _attr("pixelAspectRatio", "float", struct.pack("<f", 1))
        + _attr("screenWindowCenter", "v2f", struct.pack("<ff", 0, 0))
        + _attr("screenWindowWidth", "float", struct.pack("<f", 1))
        + extra
        + b"\0"
    )


def exr(w, h):
    """A single-part scan-line OpenEXR header (no offset table: the reader must not get that far)."""
    return b"v/1\x01" + struct.pack("<I", 2) + _exr_header(w, h) + b"\0" * 64


def exr_multipart(w, h):
    """Two parts, the second one huge (Blender 5 writes multi-part files)."""

    def part(name, pw, ph):
        extra = (
            _attr("name", "string", name.encode())
            + _attr("type", "string", b"scanlineimage")
            + _attr("chunkCount", "int", struct.pack("<i", ph))
        )
        return _exr_header(pw, ph, extra=extra)

    return b"v/1\x01" + struct.pack("<I", 2 | 0x1000) + part("small", 64, 48) + part("huge", w, h) + b"\0" + b"\0" * 64


def pnm(w, h):
    return f"P6\n# crafted\n{w} {h}\n255\n".encode() + b"\x80" * 64


CRAFTED = {
    "png_100000": (png, 100000, 100000, ".png"),
    "png_65000": (png, 65000, 65000, ".png"),
    "jpeg_30000": (jpeg, 30000, 30000, ".jpg"),
    "jpeg_65000": (jpeg, 65000, 65000, ".jpg"),
    "tiff_le_30000": (tiff, 30000, 30000, ".tif"),
    "tiff_be_30000": (lambda w, h: tiff(w, h, ">"), 30000, 30000, ".tif"),
    "bigtiff_100000": (lambda w, h: tiff(w, h, "<", big=True), 100000, 100000, ".tif"),
    "bmp_30000": (bmp, 30000, 30000, ".bmp"),
    "bmp_top_down": (lambda w, h: bmp(w, -h), 30000, 30000, ".bmp"),
    "webp_vp8l_16384": (webp_vp8l, 16384, 16384, ".webp"),
    "webp_vp8_16383": (webp_vp8, 16383, 16383, ".webp"),
    "webp_vp8x_30000": (webp_vp8x, 30000, 30000, ".webp"),
    "hdr_30000": (hdr, 30000, 30000, ".hdr"),
    "hdr_rotated": (lambda w, h: hdr(w, h, "+X {w} -Y {h}"), 30000, 30000, ".hdr"),
    "exr_65000": (exr, 65000, 65000, ".exr"),
    "exr_multipart_30000": (exr_multipart, 30000, 30000, ".exr"),
    "pnm_30000": (pnm, 30000, 30000, ".ppm"),
    "jpeg_named_png": (jpeg, 30000, 30000, ".png"),  # the signature decides, not the name
}


@pytest.fixture(scope="module")
def crafted(tmp_path_factory):
    d = tmp_path_factory.mktemp("crafted")
    paths = {}
    for name, (fn, w, h, ext) in CRAFTED.items():
        paths[name] = d / f"{name}{ext}"
        paths[name].write_bytes(fn(w, h))
    return paths


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def decoders_unreached(monkeypatch, crafted):
    """OpenCV's decoders, and OpenEXR on a crafted file, fail the test when called: the header check refuses first."""
    import OpenEXR

    def reached(*args, **kwargs):
        raise AssertionError("a decoder was reached: the header check did not refuse first")

    monkeypatch.setattr(cv2, "imdecode", reached)
    monkeypatch.setattr(cv2, "imread", reached)
    crafted_paths = {str(p) for p in crafted.values()}
    real_file = OpenEXR.File

    def exr_file(first, *args, **kwargs):
        if str(first) in crafted_paths:
            reached()
        return real_file(first, *args, **kwargs)

    monkeypatch.setattr(OpenEXR, "File", exr_file)


# ----------------------------------------------------------------- the tests
@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_crafted_header_is_refused_before_decoding_with_exit_2(crafted, capsys, name, decoders_unreached):
    p = crafted[name]
    _, w, h, _ = CRAFTED[name]
    assert p.stat().st_size < 16000
    rc, out, err = _cli(capsys, "estimate", p, "--sun-zenith", "40", "--sun-azimuth", "120")
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and out == "", err
    assert f"{w}x{abs(h)} pixels" in err and "over the limit of 100 Mpx (--max-pixels 100000000)" in err, err
    assert "raise --max-pixels" in err and "internal error" not in err


def test_header_reader_reads_the_crafted_sizes(crafted):
    for name, (_, w, h, _) in CRAFTED.items():
        hdr_ = read_header(crafted[name])
        assert (hdr_.width, hdr_.height) == (w, abs(h)), name
    assert read_header(crafted["exr_multipart_30000"]).parts == 2


def test_composite_background_render_and_depth_are_limited(crafted, capsys, tmp_path, decoders_unreached):
    H, W = 48, 64
    a = np.ones((H, W), np.float32)
    render = tmp_path / "render.exr"
    write_exr(render, {"R": a * 0.2, "G": a * 0.2, "B": a * 0.2, "A": a, "Z": a * 1000})
    bg = tmp_path / "bg.exr"
    write_exr(bg, np.full((H, W, 3), 0.4, np.float32))
    base = [
        "composite",
        "--turbidity",
        "3",
        "--airlight-from",
        "color",
        "--airlight-color",
        "1",
        "1",
        "1",
        "--out",
        tmp_path / "o.exr",
    ]
    for args, bad in (
        (["--render", render, "--background", crafted["png_65000"]], "png_65000"),
        (["--render", render, "--background", crafted["jpeg_30000"]], "jpeg_30000"),
        (["--render", crafted["exr_65000"], "--background", bg], "exr_65000"),
        (["--render", crafted["exr_multipart_30000"], "--background", bg], "exr_multipart_30000"),
        (["--render", render, "--depth", crafted["exr_65000"], "--background", bg], "exr_65000"),
    ):
        rc, out, err = _cli(capsys, *base, *args)
        assert out == ""
        assert rc == 2 and str(crafted[bad]) in err and "--max-pixels" in err, err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.exr").exists()


CHILD = r"""
import io, json, resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from core.cli.main import main
results = []
for path in sys.argv[2:]:
    err, sys.stderr = sys.stderr, io.StringIO()
    try:
        rc = main(["estimate", path, "--sun-zenith", "40", "--sun-azimuth", "120"])
    except BaseException as exc:  # MemoryError or anything else escaping main
        rc = repr(exc)
    text, sys.stderr = sys.stderr.getvalue(), err
    results.append([path, rc, text])
print(json.dumps(results))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="resource limits need a POSIX system")
def test_crafted_headers_under_a_1_5_gb_address_space_limit(crafted):
    """Before the header check the 30000^2 JPEG took 36 s and a 14.6 GB peak here; now
    nothing can reach the decoder, so 1.5 GB of address space is plenty."""
    import resource  # noqa: F401  (POSIX only)

    names = [
        "jpeg_30000",
        "png_65000",
        "png_100000",
        "bmp_30000",
        "tiff_le_30000",
        "webp_vp8x_30000",
        "hdr_30000",
        "exr_65000",
        "pnm_30000",
    ]
    env = {k: v for k, v in os.environ.items() if k != "KASUMI_DEBUG"}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(1536 * 2**20), *(str(crafted[n]) for n in names)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    for path, rc, text in json.loads(proc.stdout.strip().splitlines()[-1]):
        assert rc == 2, (path, rc, text)
        assert "--max-pixels" in text and "memory" not in text and "MemoryError" not in text, text


def _sky_png(path, size=256):
    cam = FisheyeCamera.centered(size, size)
    rgb = render_fisheye_sky(cam, 3.0, math.radians(40), math.radians(120), luminance_scale=0.06)
    x = np.clip(rgb / rgb.max(), 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    cv2.imwrite(str(path), np.rint(x * 255).astype(np.uint8)[..., ::-1])
    return path


def test_lowered_max_pixels_refuses_just_over_and_reads_at_the_limit(tmp_path, capsys):
    sky = _sky_png(tmp_path / "sky.png")  # 256 x 256 = 65536 pixels
    sun = ["--sun-zenith", "40", "--sun-azimuth", "120"]
    rc, out, err = _cli(capsys, "estimate", sky, *sun, "--max-pixels", "65535")
    assert rc == 2 and "256x256 pixels" in err and "(--max-pixels 65535)" in err, err
    rc, out, err = _cli(capsys, "estimate", sky, *sun, "--max-pixels", "65536", "--json")
    assert rc == 0, err
    assert json.loads(out)["turbidity"] == pytest.approx(3.0, abs=0.1)
    rc, out, err = _cli(capsys, "estimate", sky, *sun, "--max-pixels", "10")
    assert rc == 2 and "--max-pixels 10: expected a whole number in [1024, 2e+09]" in err, err


def test_lowered_max_pixels_in_composite(tmp_path, capsys):
    H, W = 48, 64  # 3072 pixels
    a = np.zeros((H, W), np.float32)
    a[20:40, 10:50] = 1
    # RGBA plus a separate depth: 4 values per pixel, the most an image at the limit may hold
    write_exr(tmp_path / "r.exr", {"R": a * 0.3, "G": a * 0.2, "B": a * 0.1, "A": a})
    write_exr(tmp_path / "z.exr", {"Z": np.where(a > 0, 3000, 1e10)})
    write_exr(tmp_path / "bg.exr", np.full((H, W, 3), 0.4, np.float32))
    CameraView(width=W, height=H).to_json(tmp_path / "v.json")
    args = [
        "composite",
        "--render",
        tmp_path / "r.exr",
        "--depth",
        tmp_path / "z.exr",
        "--background",
        tmp_path / "bg.exr",
        "--view",
        tmp_path / "v.json",
        "--turbidity",
        "3",
        "--airlight-from",
        "color",
        "--airlight-color",
        "0.5",
        "0.6",
        "0.8",
        "--out",
    ]
    rc, _, err = _cli(capsys, *args, tmp_path / "o1.exr", "--max-pixels", "3071")
    assert rc == 2 and "64x48 pixels" in err and "--max-pixels 3071" in err, err
    assert not (tmp_path / "o1.exr").exists()
    rc, _, err = _cli(capsys, *args, tmp_path / "o2.exr", "--max-pixels", "3072")
    assert rc == 0, err
    assert (tmp_path / "o2.exr").is_file()


def test_api_limits_read_image_and_read_exr_channels(tmp_path):
    sky = _sky_png(tmp_path / "sky.png", 64)
    with pytest.raises(KasumiInputError, match="over the limit of 4095 pixels"):
        read_image(sky, max_pixels=4095)
    assert read_image(sky, max_pixels=4096).shape == (64, 64)
    # values: at most 4 per pixel of the limit (an RGBA image); 5 channels of 64x48 are over 4 x 3072
    write_exr(tmp_path / "five.exr", {c: np.zeros((48, 64), np.float32) for c in "RGBAZ"})
    with pytest.raises(KasumiInputError, match="holds 15360 values"):
        read_exr_channels(tmp_path / "five.exr", max_pixels=3072)
    assert len(read_exr_channels(tmp_path / "five.exr", max_pixels=3840)) == 5


def test_file_larger_than_any_image_within_the_limit_is_refused(tmp_path):
    p = tmp_path / "padded.png"
    p.write_bytes(png(64, 64)[:-12] + b"\0" * (17 * 2**20) + png(64, 64)[-12:])
    with pytest.raises(KasumiInputError, match=r"the file is 17 MiB, more than a 64x64 image"):
        read_image(p, max_pixels=1024 * 4)


def test_opencv_own_limit_is_a_clean_input_error(tmp_path, capsys):
    """--max-pixels raised past OpenCV's own 2^30 limit: OpenCV refuses, still exit 2 in one line."""
    p = tmp_path / "big.png"
    p.write_bytes(png(40000, 40000))
    rc, _, err = _cli(capsys, "estimate", p, "--sun-zenith", "40", "--sun-azimuth", "120", "--max-pixels", "2000000000")
    assert rc == 2 and "OpenCV cannot decode the image" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("ext", [".jp2", ".ras"])
def test_formats_without_a_header_reader_are_refused(tmp_path, ext):
    ok, buf = cv2.imencode(ext, _smooth())
    assert ok
    p = tmp_path / f"img{ext}"
    p.write_bytes(buf.tobytes())
    with pytest.raises(KasumiInputError, match="unsupported format"):
        read_image(p)


@pytest.mark.parametrize(
    "name",
    [
        "png_65000",
        "jpeg_30000",
        "tiff_le_30000",
        "bmp_30000",
        "webp_vp8x_30000",
        "hdr_30000",
        "exr_65000",
        "exr_multipart_30000",
        "pnm_30000",
    ],
)
def test_truncated_headers_are_one_line_input_errors(crafted, tmp_path, name):
    data = crafted[name].read_bytes()
    cut = {
        "png_65000": 20,
        "jpeg_30000": 30,
        "tiff_le_30000": 40,
        "bmp_30000": 20,
        "webp_vp8x_30000": 26,
        "hdr_30000": 40,
        "exr_65000": 60,
        "exr_multipart_30000": 200,
        "pnm_30000": 6,
    }[name]
    p = tmp_path / crafted[name].name
    p.write_bytes(data[:cut])
    with pytest.raises(KasumiInputError, match="cannot decode") as info:
        read_image(p)
    assert "\n" not in str(info.value)


_REAL = [
    (".png", np.uint8, 3, ()),
    (".png", np.uint16, 1, ()),
    (".png", np.uint8, 4, ()),
    (".jpg", np.uint8, 3, ()),
    (".jpg", np.uint8, 1, ()),
    (".tif", np.uint8, 3, ()),
    (".tif", np.float32, 3, ()),
    (".tif", np.uint16, 4, ()),
    (".bmp", np.uint8, 3, ()),
    (".webp", np.uint8, 3, (cv2.IMWRITE_WEBP_QUALITY, 101)),
    (".webp", np.uint8, 3, (cv2.IMWRITE_WEBP_QUALITY, 80)),
    (".webp", np.uint8, 4, (cv2.IMWRITE_WEBP_QUALITY, 80)),
    (".hdr", np.float32, 3, ()),
    (".ppm", np.uint8, 3, ()),
    (".pgm", np.uint16, 1, ()),
    (".pfm", np.float32, 3, ()),
]


@pytest.mark.parametrize("ext, dtype, channels, params", _REAL)
def test_header_reader_agrees_with_opencv_on_real_files(tmp_path, ext, dtype, channels, params):
    rng = np.random.default_rng(1)
    shape = (37, 53) if channels == 1 else (37, 53, channels)
    scale = 1.0 if dtype == np.float32 else np.iinfo(dtype).max
    ok, buf = cv2.imencode(ext, (rng.random(shape) * scale).astype(dtype), list(params))
    assert ok
    p = tmp_path / f"real{ext}"
    p.write_bytes(buf.tobytes())
    decoded = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    h = read_header(p)
    assert (h.width, h.height) == (decoded.shape[1], decoded.shape[0])
    assert h.values >= decoded.size


def test_header_reader_agrees_with_openexr_on_real_files(tmp_path):
    import OpenEXR

    ch = {"R": np.zeros((37, 53), np.float32), "G": np.zeros((37, 53), np.float16), "B": np.zeros((37, 53), np.float32)}
    write_exr(tmp_path / "s.exr", ch)
    assert read_header(tmp_path / "s.exr").width == 53 and read_header(tmp_path / "s.exr").values == 3 * 37 * 53
    OpenEXR.File(
        {"type": OpenEXR.tiledimage, "tiles": OpenEXR.TileDescription(), "compression": OpenEXR.ZIP_COMPRESSION}, ch
    ).write(str(tmp_path / "t.exr"))
    assert (read_header(tmp_path / "t.exr").width, read_header(tmp_path / "t.exr").height) == (53, 37)
    parts = [
        OpenEXR.Part({"type": OpenEXR.scanlineimage, "compression": OpenEXR.ZIP_COMPRESSION}, ch, name="a"),
        OpenEXR.Part(
            {"type": OpenEXR.scanlineimage, "compression": OpenEXR.ZIP_COMPRESSION},
            {"Z": np.zeros((37, 53), np.float32)},
            name="b",
        ),
    ]
    OpenEXR.File(parts).write(str(tmp_path / "m.exr"))
    m = read_header(tmp_path / "m.exr")
    assert (m.parts, m.width, m.height, m.values) == (2, 53, 37, 4 * 37 * 53)
    assert set(read_exr_channels(tmp_path / "m.exr")) >= {"R", "G", "B"}


def test_deep_exr_and_deferred_height_jpeg_are_unsupported(tmp_path):
    """Their memory is not in the header: refused in one line, never decoded."""
    deep = tmp_path / "deep.exr"
    deep.write_bytes(b"v/1\x01" + struct.pack("<I", 2 | 0x800) + _exr_header(64, 48) + b"\0" * 64)
    with pytest.raises(KasumiInputError, match=r"deep \(multi-sample\) OpenEXR is not supported"):
        read_image(deep)
    dnl = tmp_path / "dnl.jpg"
    dnl.write_bytes(jpeg(64, 0))
    with pytest.raises(KasumiInputError, match="deferred to a DNL marker is not supported"):
        read_image(dnl)


def test_headers_give_png_bit_depth_and_jpeg_precision(tmp_path):
    """ImageHeader.bits: PNG's IHDR bit depth and JPEG's SOF precision, as the files were written (the
    add-on uses them to take an 8-bit photo as the plate without decoding it)."""
    import cv2

    from core.io.headers import read_header

    img = np.zeros((6, 10, 3), np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "b.png"), img.astype(np.uint16) * 257)
    cv2.imwrite(str(tmp_path / "c.jpg"), img)
    got = {
        n: (h.format, h.width, h.height, h.bits)
        for n in ("a.png", "b.png", "c.jpg")
        for h in [read_header(tmp_path / n)]
    }
    assert got == {"a.png": ("png", 10, 6, 8), "b.png": ("png", 10, 6, 16), "c.jpg": ("jpeg", 10, 6, 8)}
