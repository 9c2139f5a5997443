"""Image I/O: decoding, channel layouts, masks, atomic writes, bad input."""

import os

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import core.io as io
from core.errors import KasumiInputError
from core.io import files, outputs


def _srgb_decode_reference(v):
    # IEC 61966-2-1 closed form, written independently of colour-science.
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def test_srgb_decoding_matches_iec_formula():
    v = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(io.srgb_to_linear(v), _srgb_decode_reference(v), atol=1e-12)


def test_8bit_png_decodes_srgb_to_linear_and_rgb_order(tmp_path):
    img = np.zeros((20, 30, 3), np.uint8)
    img[..., 0] = 200  # R
    img[..., 1] = 100  # G
    img[..., 2] = 10  # B
    p = tmp_path / "a.png"
    cv2.imwrite(str(p), img[..., ::-1])  # OpenCV writes BGR
    si = io.read_image(p)
    assert si.rgb.dtype == np.float32 and si.rgb.shape == (20, 30, 3)
    np.testing.assert_allclose(si.rgb[0, 0], _srgb_decode_reference(np.array([200, 100, 10]) / 255), rtol=1e-6)
    assert not si.saturated.any() and not si.is_hdr and si.bit_depth == 8


def test_gamma_and_linear_overrides(tmp_path):
    img = np.full((16, 16, 3), 128, np.uint8)
    p = tmp_path / "g.png"
    cv2.imwrite(str(p), img)
    assert io.read_image(p, linear=True).rgb[0, 0, 0] == pytest.approx(128 / 255, rel=1e-6)
    assert io.read_image(p, gamma=2.2).rgb[0, 0, 0] == pytest.approx((128 / 255) ** 2.2, rel=1e-5)
    with pytest.raises(KasumiInputError):
        io.read_image(p, gamma=2.2, linear=True)


def test_16bit_and_greyscale(tmp_path):
    grey = (np.arange(16 * 16).reshape(16, 16) * 250).astype(np.uint16)
    p = tmp_path / "g16.png"
    cv2.imwrite(str(p), grey)
    si = io.read_image(p, linear=True)
    assert si.bit_depth == 16 and si.channels_in_file == 1
    np.testing.assert_allclose(si.rgb[..., 0], si.rgb[..., 2])
    assert si.rgb[3, 5, 1] == pytest.approx(grey[3, 5] / 65535, rel=1e-6)
    assert si.saturated.sum() == 0


def test_saturated_mask_on_clipped_pixels(tmp_path):
    img = np.full((32, 32, 3), 90, np.uint8)
    img[10:14, 10:14] = 255
    img[20, 20] = (255, 120, 120)  # one clipped channel is enough
    p = tmp_path / "s.jpg"
    cv2.imwrite(str(p), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    si = io.read_image(p)
    assert si.saturated[11, 11] and si.saturated[12, 12]
    assert not si.saturated[0, 0]


def test_exr_multilayer_blender_names_and_bad_pixels(tmp_path):
    h, w = 18, 24
    rng = np.random.default_rng(0)
    rgb = rng.random((h, w, 3)).astype(np.float32)
    rgb[2, 3, 1] = np.nan
    rgb[4, 5, 0] = np.inf
    rgb[6, 7, 2] = -0.5
    chans = {f"ViewLayer.Combined.{c}": rgb[..., i] for i, c in enumerate("RGB")}
    chans["ViewLayer.Combined.A"] = np.ones((h, w), np.float32)
    chans["ViewLayer.Depth.Z"] = np.full((h, w), 1e10, np.float32)
    p = tmp_path / "ml.exr"
    io.write_exr(p, chans)
    ch = io.read_exr_channels(p)
    assert io.exr_find_channel(ch, "Depth.Z", "Z") == "ViewLayer.Depth.Z"
    si = io.read_image(p)
    assert si.is_hdr and si.alpha is not None
    assert si.invalid[2, 3] and si.invalid[4, 5] and si.invalid[6, 7]
    assert si.invalid.sum() == 3
    assert np.isfinite(si.rgb).all() and (si.rgb >= 0).all()
    np.testing.assert_allclose(si.rgb[0, 0], rgb[0, 0])


def test_exr_half_plain_rgb_and_single_channel(tmp_path):
    rgb = np.linspace(0, 4, 16 * 20 * 3, dtype=np.float32).reshape(16, 20, 3)
    p = tmp_path / "half.exr"
    io.write_exr(p, rgb, half=True)
    si = io.read_image(p)
    np.testing.assert_allclose(si.rgb, rgb, rtol=1e-3, atol=1e-3)
    q = tmp_path / "y.exr"
    io.write_exr(q, {"Y": rgb[..., 0]})
    np.testing.assert_allclose(io.read_image(q).rgb[..., 2], rgb[..., 0])


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "empty"),
        (b"this is not an image at all" * 10, "cannot decode"),
    ],
)
def test_unreadable_files_raise_input_error(tmp_path, content, match):
    p = tmp_path / "bad.jpg"
    p.write_bytes(content)
    with pytest.raises(KasumiInputError, match=match):
        io.read_image(p)


def test_truncated_exr_and_missing_file(tmp_path):
    p = tmp_path / "t.exr"
    io.write_exr(p, np.ones((32, 32, 3), np.float32))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    with pytest.raises(KasumiInputError):
        io.read_image(p)
    with pytest.raises(KasumiInputError, match="no such file"):
        io.read_image(tmp_path / "missing.png")


def test_tiny_image_rejected(tmp_path):
    p = tmp_path / "tiny.png"
    cv2.imwrite(str(p), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(KasumiInputError, match="8x8"):
        io.read_image(p)


def test_write_refuses_to_overwrite_input_and_is_atomic(tmp_path):
    src = tmp_path / "in.png"
    cv2.imwrite(str(src), np.zeros((16, 16, 3), np.uint8))
    before = src.read_bytes()
    with pytest.raises(KasumiInputError, match="overwrite"):
        io.write_image(src, np.ones((16, 16, 3), np.float32), inputs=[src])
    assert src.read_bytes() == before
    # missing folders are created (the output policy of the CLI and the batch script)
    made = io.write_image(tmp_path / "nope" / "deeper" / "x.png", np.ones((16, 16, 3), np.float32))
    assert made.is_file() and io.read_image(made).shape == (16, 16)
    out = io.write_image(tmp_path / "o.exr", np.ones((16, 16, 4), np.float32), inputs=[src])
    assert out.exists()
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".part") or ".part." in f]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255))
def test_png_write_read_round_trip_within_one_code(r, g, b):
    import tempfile

    lin = _srgb_decode_reference(np.array([r, g, b]) / 255).astype(np.float32)
    img = np.broadcast_to(lin, (16, 16, 3)).copy()
    with tempfile.TemporaryDirectory() as d:
        p = io.write_png(os.path.join(d, "rt.png"), img)
        back = io.read_image(p).rgb[0, 0]
    enc = lambda x: 255 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)  # noqa: E731
    assert np.abs(enc(back.astype(np.float64)) - np.array([r, g, b])).max() <= 1.0


def test_luminance_uses_colourspace_primaries():
    rgb = np.eye(3, dtype=np.float32)
    y709 = io.rgb_luminance(rgb, "sRGB")
    np.testing.assert_allclose(y709, [0.2126, 0.7152, 0.0722], atol=1e-4)
    yacescg = io.rgb_luminance(rgb, "ACEScg")
    assert abs(float(yacescg[0]) - 0.2722) < 1e-3
    with pytest.raises(KasumiInputError, match="colourspace"):
        io.rgb_luminance(rgb, "NoSuchSpace")


def test_truncated_jpeg_is_reported(tmp_path):
    img = (np.random.default_rng(1).random((64, 64, 3)) * 255).astype(np.uint8)
    _ok, buf = cv2.imencode(".jpg", img)
    p = tmp_path / "cut.jpg"
    p.write_bytes(buf.tobytes()[: len(buf) // 2])
    with pytest.raises(KasumiInputError, match="truncated"):
        io.read_image(p)
    q = tmp_path / "whole.dat"  # a JPEG under any name is checked by its magic bytes
    q.write_bytes(buf.tobytes())
    assert io.read_image(q).shape == (64, 64)


def test_truncated_exr_error_is_one_line_on_stderr(tmp_path, capfd):
    # the OpenEXR C library prints its own line to fd 2 before raising; the
    # CLI's error must stay the single line Kasumi writes
    p = tmp_path / "t.exr"
    io.write_exr(p, np.random.default_rng(0).random((64, 64, 3)).astype(np.float32))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(KasumiInputError, match="cannot read as OpenEXR"):
        io.read_image(p)
    assert capfd.readouterr().err == ""


def test_written_files_get_the_umask_permissions_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        a = io.write_exr(tmp_path / "a.exr", np.ones((16, 16, 3), np.float32))
        b = io.write_png(tmp_path / "b.png", np.ones((16, 16, 3), np.float32))
    finally:
        os.umask(old)
    for f in (a, b):
        assert (os.stat(f).st_mode & 0o777) == 0o644, oct(os.stat(f).st_mode)


def test_output_path_that_is_a_folder_is_bad_input(tmp_path):
    d = tmp_path / "out.exr"
    d.mkdir()
    with pytest.raises(KasumiInputError, match="is a folder"):
        io.check_output_path(d)
    with pytest.raises(KasumiInputError, match="is a folder"):
        io.write_image(d, np.ones((16, 16, 3), np.float32))


def test_corrupt_jpeg_error_is_one_line_on_stderr(tmp_path, capfd):
    # libjpeg warns on stderr ("Corrupt JPEG data ...") before giving up
    p = tmp_path / "fake.jpg"
    p.write_bytes(b"\xff\xd8\xff\xe0" + b"\0" * 100 + b"\xff\xd9")
    with pytest.raises(KasumiInputError, match="cannot decode"):
        io.read_image(p)
    assert capfd.readouterr().err == ""


def test_decoding_works_without_a_writable_temp_folder(tmp_path, monkeypatch):
    p = tmp_path / "ok.png"
    cv2.imwrite(str(p), np.full((32, 32, 3), 90, np.uint8))

    def no_temp(*a, **k):
        raise OSError("read-only file system")

    monkeypatch.setattr(files.tempfile, "TemporaryFile", no_temp)
    assert io.read_image(p).rgb.shape == (32, 32, 3)


@pytest.mark.parametrize("writer", ["exr", "png"])
def test_refused_writes_are_one_line_input_errors_and_leave_nothing(tmp_path, monkeypatch, writer):
    import errno

    img = np.ones((16, 16, 3), np.float32)
    write = (lambda p: io.write_exr(p, img)) if writer == "exr" else (lambda p: io.write_png(p, img))

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    with monkeypatch.context() as m:  # folder not writable
        m.setattr(outputs.tempfile, "mkstemp", denied)
        with pytest.raises(KasumiInputError, match=r"cannot write the file .Permission denied"):
            write(tmp_path / f"a.{writer}")

    def disk_full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as m:  # the final rename fails
        m.setattr(outputs.os, "replace", disk_full)
        with pytest.raises(KasumiInputError, match="No space left"):
            write(tmp_path / f"b.{writer}")
    assert os.listdir(tmp_path) == []


def test_unreadable_permissions_are_one_line_input_errors(tmp_path, monkeypatch):
    import errno

    p = tmp_path / "locked.png"
    cv2.imwrite(str(p), np.full((32, 32, 3), 90, np.uint8))

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(np, "fromfile", denied)
    with pytest.raises(KasumiInputError, match=r"cannot read the file .Permission denied"):
        io.read_image(p)


@pytest.mark.parametrize("kind", ["8-bit colour", "8-bit grey", "16-bit colour"])
def test_estimator_reduced_copy_is_the_reduced_photo(tmp_path, kind):
    """The estimator's reduced copy of a photo (read_sky_pixels, made strip by strip from the codes)
    is reduce_image of read_image: the same saturated blocks, and linear block means within 1/65535
    of full scale for 8 bits (averaged as 16-bit fractions), to float rounding for 16 bits. The size
    leaves a partial last strip and rows and columns that fill no block."""
    rng = np.random.default_rng(4)
    H, W = 1103, 1501  # reduced by 2: 551 rows, 17 strips of 32 and 7 rows
    deep = kind.startswith("16")
    full = 65535 if deep else 255
    img = rng.integers(0, int(0.9 * full), (H, W, 3)).astype(np.uint16 if deep else np.uint8)
    img[200:260, 300:420] = full  # clipped blocks, some partly
    img[501, 777, 2] = full  # one clipped channel in one pixel
    if kind.endswith("grey"):
        img = img[..., 1]
    p = tmp_path / "photo.png"
    cv2.imwrite(str(p), img)
    _, work = io.read_sky_pixels(p)
    ref = io.reduce_image(io.read_image(p), work.scale)
    assert work.scale == 2 and work.shape == ref.shape == (H // 2, W // 2)
    np.testing.assert_array_equal(work.saturated, ref.saturated)
    assert work.saturated[115, 180] and work.saturated[501 // 2, 777 // 2] != kind.endswith("grey")
    assert work.saturated.sum() == 30 * 60 + (not kind.endswith("grey"))
    np.testing.assert_allclose(work.rgb, ref.rgb, rtol=1e-6 if deep else 0, atol=1e-7 if deep else 1.0 / 65535)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 50),
    p=st.integers(1, 30),
    channels=st.sampled_from([1, 3]),
    deep=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_coded_pixels_read_is_the_table_lookup(n, p, channels, deep, seed):
    """CodedPixels.read (8-bit colour swapped and looked up by OpenCV) gives the table's values of each code, RGB
    order, and saturation where any channel reaches the clip level."""
    from core.io import images
    from core.io.colour import decode_lut

    rng = np.random.default_rng(seed)
    bits = 16 if deep else 8
    codes = rng.integers(0, 2**bits, (40, 50, channels)).astype(np.uint16 if deep else np.uint8)
    px = images.CodedPixels(codes, decode_lut(bits, "srgb", None), 0.9 * (2**bits - 1), "p", bits, channels)
    ys, xs = rng.integers(0, 40, (n, p)), rng.integers(0, 50, (n, p))
    rgb, sat, inv = px.read(ys, xs)
    c = codes[ys, xs]
    want = px.lut[c[..., ::-1]] if channels == 3 else np.repeat(px.lut[c], 3, axis=-1)
    assert rgb.dtype == np.float32 and rgb.shape == (n, p, 3)
    np.testing.assert_array_equal(rgb, want)
    np.testing.assert_array_equal(sat, (c >= px.clip).any(axis=-1))
    assert not inv.any()


CODED_BLOCKS = {
    "f": st.sampled_from([2, 4, 8]),
    "h": st.integers(1, 90),  # past two strips of io.images.REDUCE_STRIP_ROWS: halved where a core is free
    "w": st.integers(1, 40),
    "channels": st.sampled_from([1, 3]),
    "deep": st.booleans(),
    "seed": st.integers(0, 2**32 - 1),
}
"""A reduced copy's inputs: factor, blocks down and across, grey or colour, 8 or 16 bits (tests/test_threads.py too)."""


@settings(max_examples=60, deadline=None)
@given(**CODED_BLOCKS)
def test_property_reduced_clipped_blocks_are_any_code_at_the_clip(f, h, w, channels, deep, seed):
    """The reduced copy's saturated blocks (all channels averaged as one, io.images._reduce_codes) are the
    blocks holding a code at the clip level in any channel: a numpy block-any, even for one clipped code among
    f x f x C (the mean that must round above 0) and over more rows than one strip."""
    import cv2

    from core.io import images

    rng = np.random.default_rng(seed)
    full = 65535 if deep else 255
    codes = rng.integers(0, full - 5, (h * f, w * f, channels)).astype(np.uint16 if deep else np.uint8)
    hits = rng.integers(0, codes.size, rng.integers(0, 6))
    codes.reshape(-1)[hits] = full  # isolated clipped codes, one channel of one pixel each
    from core.io.colour import decode_lut

    bits = 16 if deep else 8
    px = images.CodedPixels(codes, decode_lut(bits, "srgb", None), 0.98 * full, "p", bits, channels)
    lin, sat = images._reduce_codes(cv2, px, codes, f)
    ref = (codes >= px.clip).reshape(h, f, w, f, channels).any(axis=(1, 3, 4))
    assert sat.shape == (h, w) and lin.shape == (h, w, channels)
    np.testing.assert_array_equal(sat, ref)


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), seed=st.integers(0, 2**32 - 1), strided=st.booleans())
def test_property_exr_conversions_are_numpy_s(h, w, seed, strided):
    """Half channels become float32 by OpenCV and RGB planes are interleaved by OpenCV's merge: the values of
    numpy's astype and stack, bit for bit (NaN, infinities and subnormals included), contiguous."""
    from core.io import exr

    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**16, size=(h, 2 * w if strided else w), dtype=np.uint16)
    half = bits.view(np.float16)[:, ::2] if strided else bits.view(np.float16)
    out = exr._as_float32(half)
    assert out.dtype == np.float32 and out.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(out, half.astype(np.float32))
    assert np.array_equal(np.isnan(out), np.isnan(half))
    planes = [exr._as_float32(half), rng.normal(size=half.shape).astype(np.float32), out * 2]
    rgb = exr._interleaved(planes)
    assert rgb.dtype == np.float32 and rgb.shape == (h, w, 3) and rgb.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(rgb, np.stack(planes, axis=-1))
    halves = [half, bits[:, ::-1][:, : half.shape[1]].view(np.float16), half[::-1]]  # as stored: merged, then float32
    rgb = exr._interleaved(halves)
    assert rgb.dtype == np.float32 and rgb.shape == (h, w, 3) and rgb.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(rgb, np.stack(halves, axis=-1).astype(np.float32))
    assert np.array_equal(np.isnan(rgb), np.isnan(np.stack(halves, axis=-1)))


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 300),
    seed=st.integers(0, 2**32 - 1),
    special=st.sampled_from(["none", "nan", "inf", "-inf", "neg", "-0", "max"]),
)
def test_property_the_fast_clean_test_is_the_float_test(n, seed, special):
    """A float image is clean (nothing to flag) when it has no NaN, infinity or negative value (-0.0 is clean): the
    integer maximum of its bits says so where every sign bit is clear, and _finish_float flags the same pixels
    as the float sum and minimum did."""
    from core.io import images

    rng = np.random.default_rng(seed)
    rgb = (rng.random((n, 3)) * 10.0 ** rng.integers(-40, 38)).astype(np.float32).reshape(n, 1, 3)
    value = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf, "neg": -1e-30, "-0": -0.0, "max": 3.4028235e38}
    if special in value:
        rgb.reshape(-1)[rng.integers(0, rgb.size)] = np.float32(value[special])
    with np.errstate(over="ignore", invalid="ignore"):
        exact = bool(np.isfinite(rgb).all() and (rgb >= 0).all())
    fast = images._all_positive_finite(rgb)
    assert fast == (exact and not np.signbit(rgb).any())
    assert not fast or exact  # (the float sum may overflow where every value is finite: then it is the slow test)
    img = images._finish_float(rgb.copy(), None, "p", 32, 3)
    with np.errstate(invalid="ignore"):
        bad = (~(rgb >= 0.0) | np.isinf(rgb)).any(axis=-1)
    np.testing.assert_array_equal(img.invalid, bad)
    assert np.isfinite(img.rgb).all() and (img.rgb >= 0).all()
