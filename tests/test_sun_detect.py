"""Tests of core.sun.detect on independent data.

- Skies rendered by Blender's own Nishita sky texture (a real sun disc,
  enlarged to 1.5-2.5 deg) through an upward 180 deg equidistant fisheye
  camera (bpy module, one subprocess, cached per session); the truth is the
  sun direction given to Blender (blender_notes.md section 6: the disc
  centroid matches it within 0.002 deg). Saved as EXR (HDR path) and as
  8-bit JPEG with the disc clipped, then spoiled with bloom, burned-in text
  and lens-flare ghosts and streaks.
- The real SKIPP'D photo (sun pixel from metadata.json) and the cloudy UCEEB
  photo.
- Synthetic anti-aliased discs on gradient skies (hypothesis).
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.fisheye import FisheyeCamera
from core.io.images import SkyImage, read_image
from core.sun.detect import SunDetection, detect_sun

ROOT = Path(__file__).resolve().parents[1]
PHOTOS = ROOT / "sample_scenes" / "sky_photos"  # the shipped copies with attribution

SIZE = 512
# (sun elevation deg, sun azimuth deg from north to east, disc diameter deg)
CASES = [(30.0, 60.0, 2.0), (55.0, 200.0, 1.5), (12.0, 300.0, 2.5), (75.0, 135.0, 2.0)]
NO_DISC_CASE = (40.0, 100.0)

RENDER_SCRIPT = r"""
import json, math, sys
import bpy
out, size, samples = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
cases = json.loads(sys.argv[4])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = 'CYCLES'
scene.cycles.device = 'CPU'
scene.cycles.samples = samples
scene.cycles.use_denoising = False
scene.render.resolution_x = size
scene.render.resolution_y = size
scene.render.resolution_percentage = 100
scene.view_settings.view_transform = 'Standard'
scene.render.image_settings.file_format = 'OPEN_EXR'
scene.render.image_settings.color_depth = '32'
scene.render.threads_mode = 'FIXED'
scene.render.threads = 2
cam_data = bpy.data.cameras.new('fisheye')
cam_data.type = 'PANO'
cam_data.panorama_type = 'FISHEYE_EQUIDISTANT'
cam_data.fisheye_fov = math.pi
cam = bpy.data.objects.new('cam', cam_data)
scene.collection.objects.link(cam)
cam.rotation_euler = (math.pi, 0.0, 0.0)  # looks up: north at the bottom, east right
scene.camera = cam
world = bpy.data.worlds.new('w')
scene.world = world
world.use_nodes = True
world.cycles.sampling_method = 'NONE'  # only camera rays see the sky: the importance map changes no pixel
nt = world.node_tree
sky = nt.nodes.new('ShaderNodeTexSky')
# Blender 5.x renamed the Nishita model 'SINGLE_SCATTERING' (and added 'MULTIPLE_SCATTERING')
types = {e.identifier for e in sky.bl_rna.properties['sky_type'].enum_items}
sky.sky_type = 'NISHITA' if 'NISHITA' in types else 'SINGLE_SCATTERING'
nt.links.new(sky.outputs['Color'], nt.nodes['Background'].inputs['Color'])
for i, c in enumerate(cases):
    sky.sun_disc = bool(c['disc'])
    sky.sun_elevation = math.radians(c['elevation'])
    sky.sun_rotation = math.radians(c['azimuth'])  # azimuth from +Y (north) towards +X (east)
    sky.sun_size = math.radians(c['size'])  # angular diameter
    sky.sun_intensity = 1.0
    scene.render.filepath = f"{out}/sky_{i}.exr"
    bpy.ops.render.render(write_still=True)
print('KASUMI_RENDER_OK', flush=True)
"""


def _blender_camera() -> FisheyeCamera:
    return FisheyeCamera.centered(SIZE, SIZE, projection="equidistant", fov_deg=180.0, north_offset_deg=180.0)


def _separation_deg(z1, a1, z2, a2) -> float:  # independent of core.sun (spherical law of cosines)
    z1, a1, z2, a2 = map(math.radians, (z1, a1, z2, a2))
    c = math.cos(z1) * math.cos(z2) + math.sin(z1) * math.sin(z2) * math.cos(a1 - a2)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _srgb8(linear: np.ndarray) -> np.ndarray:
    v = np.clip(linear, 0.0, 1.0)
    v = np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)
    return np.round(v * 255.0).astype(np.uint8)


@pytest.fixture(scope="session")
def nishita_renders(sky_cache, sky_renderer):
    """EXR paths and truths of the Nishita skies: rendered once by the sky renderer's bpy into the sky cache,
    under a hash of the script, the cases and the bpy version (both Python lines and later runs share them)."""
    import hashlib
    import os

    from skyrender import _locked

    cases = [dict(elevation=e, azimuth=a, size=s, disc=True) for e, a, s in CASES]
    cases.append(dict(elevation=NO_DISC_CASE[0], azimuth=NO_DISC_CASE[1], size=0.545, disc=False))
    argv = [str(SIZE), "16", json.dumps(cases)]
    blob = json.dumps({"script": RENDER_SCRIPT, "argv": argv, "bpy": sky_renderer["bpy_version"]}).encode()
    out = sky_cache / f"sun_nishita_{hashlib.sha256(blob).hexdigest()[:20]}"
    with _locked(sky_cache):
        if not out.is_dir():
            tmp = sky_cache / f".{out.name}.{os.getpid()}"
            tmp.mkdir()
            (tmp / "render.py").write_text(RENDER_SCRIPT)
            try:
                proc = subprocess.run(
                    [sky_renderer["python"], str(tmp / "render.py"), str(tmp), *argv],
                    capture_output=True, text=True, timeout=240,
                )  # fmt: skip
            except subprocess.TimeoutExpired:
                pytest.fail("the bpy render subprocess timed out (240 s)")
            assert "KASUMI_RENDER_OK" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
            tmp.rename(out)  # whole or not at all: a killed render leaves only the dot folder
    return out, cases


def _truth_pixel(camera, elevation, azimuth):
    x, y = camera.direction_to_pixel(np.radians(90.0 - elevation), np.radians(azimuth))
    return float(x), float(y)


def _jpeg_from_exr(exr_path: Path, case: dict, camera, spoil: bool, out: Path) -> Path:
    """8-bit sRGB JPEG (quality 90), exposed so the disc clips and the sky
    does not; with ``spoil``: bloom, burned-in text, a flare ghost and a
    streak."""
    import cv2

    rgb = read_image(exr_path).rgb.astype(np.float64)
    tx, ty = _truth_pixel(camera, case["elevation"], case["azimuth"])
    yy, xx = np.mgrid[:SIZE, :SIZE]
    ppd = (SIZE / 2) / 90.0
    sky = ((xx - tx) ** 2 + (yy - ty) ** 2 > (case["size"] / 2 * ppd + 2) ** 2) & (
        (xx - (SIZE - 1) / 2) ** 2 + (yy - (SIZE - 1) / 2) ** 2 < (SIZE / 2) ** 2
    )
    lin = rgb * (0.9 / rgb.max(axis=2)[sky].max())
    if spoil:
        # bloom: a wide, faint point-spread function of the lens applied to the whole image
        lin = lin + 0.02 * cv2.GaussianBlur(lin, (0, 0), 6.0)
    bgr = np.ascontiguousarray(_srgb8(lin)[..., ::-1])
    if spoil:
        white = (255, 255, 255)
        for px, py in [(5, 20), (380, 20), (5, 500), (380, 500)]:  # corner overlays (outside the circle)
            cv2.putText(bgr, "2017-05-20 08:00", (px, py), cv2.FONT_HERSHEY_SIMPLEX, 0.45, white, 2)
        cv2.putText(bgr, "CAM 01", (230, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.5, white, 2)  # on the rim
        cv2.putText(bgr, "O", (250, 300), cv2.FONT_HERSHEY_SIMPLEX, 0.8, white, 2)  # a glyph with a hole, inside
        c = (SIZE - 1) / 2
        gx, gy = 2 * c - tx, 2 * c - ty  # ghosts sit on the line through the centre
        cv2.circle(bgr, (int(round(gx)), int(round(gy))), 3, white, -1, lineType=cv2.LINE_AA)
        cv2.circle(bgr, (int(round(0.6 * gx + 0.4 * c)), int(round(0.6 * gy + 0.4 * c))), 2, white, -1)
        cv2.line(bgr, (int(tx) + 8, int(ty) + 3), (int(tx + 60), int(ty + 25)), white, 1)  # flare streak
    path = out / (exr_path.stem + ("_spoiled" if spoil else "_clean") + ".jpg")
    cv2.imwrite(str(path), bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return path


@pytest.mark.bpy
@pytest.mark.parametrize("i", range(len(CASES)))
def test_nishita_exr_disc_found(nishita_renders, i):
    out, cases = nishita_renders
    case = cases[i]
    cam = _blender_camera()
    img = read_image(out / f"sky_{i}.exr")
    assert img.is_hdr and not img.saturated.any()
    d = detect_sun(img, cam)
    assert isinstance(d, SunDetection) and d.method == "peak"
    err = _separation_deg(d.zenith_deg, d.azimuth_deg, 90.0 - case["elevation"], case["azimuth"])
    tx, ty = _truth_pixel(cam, case["elevation"], case["azimuth"])
    print(f"EXR case {i}: angular error {err:.4f} deg, pixel error {math.hypot(d.x - tx, d.y - ty):.3f} px")
    assert err <= 0.1  # measured <= 0.02 deg
    assert 0.5 < d.confidence <= 1.0


@pytest.mark.bpy
@pytest.mark.parametrize("spoil", [False, True], ids=["clean", "bloom_text_flare"])
@pytest.mark.parametrize("i", range(len(CASES)))
def test_nishita_jpeg_disc_found(nishita_renders, tmp_path, i, spoil):
    out, cases = nishita_renders
    case = cases[i]
    cam = _blender_camera()
    path = _jpeg_from_exr(out / f"sky_{i}.exr", case, cam, spoil, tmp_path)
    img = read_image(path)
    tx, ty = _truth_pixel(cam, case["elevation"], case["azimuth"])
    # the test's premise: the disc clips, the sky does not (before spoiling)
    assert img.saturated[int(round(ty)), int(round(tx))]
    if not spoil:
        assert img.saturated.sum() < 4 * math.pi * (case["size"] / 2 * SIZE / 180) ** 2 + 20
    d = detect_sun(img, cam)
    assert d is not None and d.method == "saturated"
    err = _separation_deg(d.zenith_deg, d.azimuth_deg, 90.0 - case["elevation"], case["azimuth"])
    print(
        f"JPEG case {i} spoil={spoil}: angular error {err:.4f} deg, pixel error {math.hypot(d.x - tx, d.y - ty):.3f} px"
    )
    assert err <= 0.5


@pytest.mark.bpy
def test_nishita_without_disc_is_not_a_sun(nishita_renders, tmp_path):
    """No disc (sun_disc off): the JPEG has nothing to find, even with text
    and a diffuse clipped cloud; the EXR may at most point at the aureole."""
    import cv2

    out, cases = nishita_renders
    i = len(CASES)
    case = cases[i]
    cam = _blender_camera()
    rgb = read_image(out / f"sky_{i}.exr").rgb.astype(np.float64)
    lin = rgb * (0.9 / rgb.max())
    bgr = np.ascontiguousarray(_srgb8(lin)[..., ::-1])
    assert detect_sun(read_image(_write(tmp_path / "plain.jpg", bgr)), cam) is None
    cv2.putText(bgr, "2017-05-20 08:00", (5, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 2)
    cv2.putText(bgr, "CAM 01", (230, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2)
    assert detect_sun(read_image(_write(tmp_path / "text.jpg", bgr)), cam) is None
    # a large diffuse clipped cloud (smoothed noise, thresholded) around the sun's place
    rng = np.random.default_rng(3)
    noise = cv2.GaussianBlur(rng.standard_normal((SIZE, SIZE)), (0, 0), 12.0)
    tx, ty = _truth_pixel(cam, case["elevation"], case["azimuth"])
    yy, xx = np.mgrid[:SIZE, :SIZE]
    near = np.hypot(xx - tx, yy - ty) < 90
    cloud = near & (noise > np.percentile(noise[near], 35))
    bgr[cloud] = 255
    assert detect_sun(read_image(_write(tmp_path / "cloud.jpg", bgr)), cam) is None
    d = detect_sun(read_image(out / f"sky_{i}.exr"), cam)
    if d is not None:
        assert _separation_deg(d.zenith_deg, d.azimuth_deg, 90.0 - case["elevation"], case["azimuth"]) < 2.0


def _write(path: Path, bgr: np.ndarray) -> Path:
    import cv2

    cv2.imwrite(str(path), bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return path


# --------------------------------------------------------------------------
# Real photos
# --------------------------------------------------------------------------


def _photo_meta(name: str) -> dict:
    meta = json.loads((PHOTOS / "metadata.json").read_text())
    return next(m for m in meta["images"] if m["file"] == name)


def _photo_camera(img) -> FisheyeCamera:
    from core.fisheye import detect_image_circle

    cx, cy, r = detect_image_circle(img)
    h, w = img.shape
    return FisheyeCamera(w, h, cx, cy, r)


def test_real_photo_skippd_sun_found():
    name = "stanford_skippd_20170520080000.jpg"
    img = read_image(PHOTOS / name)
    cam = _photo_camera(img)
    d = detect_sun(img, cam)
    assert d is not None and d.method == "saturated"
    sx, sy = _photo_meta(name)["sun_pixel"]
    dist = math.hypot(d.x - sx, d.y - sy)
    # angular error if the lens were exactly equidistant (it is only approximately)
    z_ref, a_ref, _ = cam.pixel_to_direction(float(sx), float(sy))
    err = _separation_deg(d.zenith_deg, d.azimuth_deg, math.degrees(float(z_ref)), math.degrees(float(a_ref)))
    print(f"SKIPP'D: detected ({d.x:.2f}, {d.y:.2f}) vs metadata ({sx}, {sy}): {dist:.2f} px, ~{err:.3f} deg")
    assert dist <= 4.0
    # the bloom is large (about 22,000 clipped pixels) but the flare ghosts and the
    # burned-in "Camera 01" / date text are not taken for the sun
    assert d.area_px > 10000 and d.confidence > 0.5


def test_real_photo_uceeb_sun_behind_cloud_is_plausible_or_none():
    name = "uceeb_20180321085500_11.jpg"
    img = read_image(PHOTOS / name)
    cam = _photo_camera(img)
    d = detect_sun(img, cam)
    if d is not None:  # computed sun: elevation 32.4 deg; camera north unknown, so zenith only
        assert abs(d.zenith_deg - (90.0 - 32.4)) < 10.0


# --------------------------------------------------------------------------
# Synthetic discs (hypothesis) and hostile inputs
# --------------------------------------------------------------------------

SYN = 256


def _gradient_sky(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:SYN, :SYN].astype(np.float64)
    base = 0.15 + 0.25 * rng.random() * (xx / SYN) + 0.2 * rng.random() * (yy / SYN)
    rgb = np.stack([base * 0.7, base * 0.85, base * 1.1], axis=-1)
    return rgb


def _add_disc(rgb: np.ndarray, x: float, y: float, r: float, level: float) -> np.ndarray:
    """Anti-aliased disc (4x4 supersampled coverage) of radiance ``level``."""
    ss = 4
    off = (np.arange(ss) + 0.5) / ss - 0.5
    yy, xx = np.mgrid[:SYN, :SYN].astype(np.float64)
    cov = np.zeros((SYN, SYN))
    for oy in off:
        for ox in off:
            cov += (xx + ox - x) ** 2 + (yy + oy - y) ** 2 <= r * r
    cov /= ss * ss
    return rgb * (1 - cov[..., None]) + level * cov[..., None]


def _sky_image(rgb: np.ndarray, hdr: bool) -> SkyImage:
    if hdr:
        lin = rgb.astype(np.float32)
        return SkyImage(
            rgb=lin,
            saturated=np.zeros(lin.shape[:2], bool),
            invalid=np.zeros(lin.shape[:2], bool),
            is_hdr=True,
            bit_depth=32,
        )
    code = np.round(_srgb8(rgb)).astype(np.uint8)
    sat = code.max(axis=2) >= 250
    v = code / 255.0
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)
    return SkyImage(rgb=lin, saturated=sat, invalid=np.zeros(sat.shape, bool))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rho=st.floats(0.0, 0.85),
    psi=st.floats(0.0, 2 * math.pi),
    r=st.floats(1.5, 7.0),
    hdr=st.booleans(),
    seed=st.integers(0, 1000),
)
def test_property_synthetic_disc_found(rho, psi, r, hdr, seed):
    cam = FisheyeCamera.centered(SYN, SYN)
    c = (SYN - 1) / 2
    x = c + rho * (SYN / 2) * math.sin(psi)
    y = c - rho * (SYN / 2) * math.cos(psi)
    rgb = _add_disc(_gradient_sky(seed), x, y, r, 2000.0 if hdr else 20.0)
    d = detect_sun(_sky_image(rgb, hdr), cam)
    assert d is not None
    err_px = math.hypot(d.x - x, d.y - y)
    assert err_px <= (0.15 if hdr else 0.4), (err_px, d)
    z, a, _ = cam.pixel_to_direction(x, y)
    assert _separation_deg(d.zenith_deg, d.azimuth_deg, math.degrees(float(z)), math.degrees(float(a))) <= 0.5
    assert 0.0 <= d.confidence <= 1.0


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    size=st.integers(4, 96),
    scale=st.sampled_from([1e-6, 1.0, 1e3, 1e6]),
    sat_frac=st.floats(0.0, 1.0),
    hdr=st.booleans(),
)
def test_property_noise_never_raises(seed, size, scale, sat_frac, hdr):
    rng = np.random.default_rng(seed)
    rgb = (rng.random((size, size + 3, 3)) * scale).astype(np.float32)
    sat = rng.random((size, size + 3)) < sat_frac
    inv = rng.random((size, size + 3)) < 0.05
    img = SkyImage(rgb=rgb, saturated=sat if not hdr else np.zeros_like(sat), invalid=inv, is_hdr=hdr)
    d = detect_sun(img, FisheyeCamera.centered(size + 3, size))
    assert d is None or (
        isinstance(d, SunDetection) and all(math.isfinite(v) for v in (d.x, d.y, d.zenith_deg, d.azimuth_deg))
    )


@pytest.mark.parametrize("kind", ["black", "uniform", "all_saturated", "all_invalid", "tiny", "nan"])
def test_hostile_images_give_none(kind):
    n = 8 if kind == "tiny" else 128
    rgb = np.full((n, n, 3), 0.3, np.float32)
    sat = np.zeros((n, n), bool)
    inv = np.zeros((n, n), bool)
    if kind == "black":
        rgb[:] = 0.0
    elif kind == "all_saturated":
        rgb[:] = 1.0
        sat[:] = True
    elif kind == "all_invalid":
        inv[:] = True
    elif kind == "nan":
        rgb[:] = np.nan
        inv[:] = True
    assert detect_sun(SkyImage(rgb=rgb, saturated=sat, invalid=inv), FisheyeCamera.centered(n, n)) is None


def test_valid_mask_and_horizon_exclude_candidates():
    cam = FisheyeCamera.centered(SYN, SYN, fov_deg=200.0)
    c = (SYN - 1) / 2
    rgb = _add_disc(_gradient_sky(1), c + 40, c - 30, 4.0, 20.0)
    img = _sky_image(rgb, hdr=False)
    d = detect_sun(img, cam)
    assert d is not None and abs(d.x - (c + 40)) < 0.5
    mask = np.ones((SYN, SYN), bool)
    mask[int(c - 50) : int(c - 10), int(c + 20) : int(c + 60)] = False  # an obstacle over the sun
    assert detect_sun(img, cam, valid_mask=mask) is None
    # a disc below the horizon of a 200 deg lens (zenith 95 deg) is not the sun
    rho = 95.0 / 100.0
    rgb2 = _add_disc(_gradient_sky(2), c + rho * SYN / 2, c, 3.0, 20.0)
    assert detect_sun(_sky_image(rgb2, hdr=False), cam) is None


def test_ghost_smaller_than_sun_and_text_glyph_are_ignored():
    import cv2

    cam = FisheyeCamera.centered(SYN, SYN)
    c = (SYN - 1) / 2
    sx, sy = c - 50.3, c + 20.6
    rgb = _gradient_sky(5)
    # aureole around the true sun (the ghost has none)
    yy, xx = np.mgrid[:SYN, :SYN]
    rgb = rgb + 0.5 * np.exp(-np.hypot(xx - sx, yy - sy) / 10.0)[..., None]
    rgb = _add_disc(rgb, sx, sy, 4.0, 20.0)
    rgb = _add_disc(rgb, 2 * c - sx, 2 * c - sy, 2.5, 20.0)  # ghost opposite the centre
    code = _srgb8(rgb)
    cv2.putText(code, "O8", (int(c) + 10, int(c) + 60), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
    v = code / 255.0
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)
    img = SkyImage(rgb=lin, saturated=code.max(axis=2) >= 250, invalid=np.zeros((SYN, SYN), bool))
    d = detect_sun(img, cam)
    assert d is not None and math.hypot(d.x - sx, d.y - sy) < 0.5
    assert d.candidates >= 2


def test_mismatched_camera_or_mask_is_a_clear_input_error():
    from core.errors import KasumiInputError

    img = _sky_image(_gradient_sky(0), hdr=False)
    with pytest.raises(KasumiInputError, match="camera"):
        detect_sun(img, FisheyeCamera.centered(SYN * 2, SYN * 2))
    with pytest.raises(KasumiInputError, match="mask"):
        detect_sun(img, FisheyeCamera.centered(SYN, SYN), valid_mask=np.ones((3, 3), bool))


@pytest.mark.bpy
@pytest.mark.parametrize("i", [0, 1])
def test_nishita_jpeg_with_clipped_clouds_elsewhere(nishita_renders, tmp_path, i):
    """Clipped bright cloud fragments (ragged, some larger than the sun's
    blob) elsewhere in the sky do not pull the detection away."""
    import cv2

    out, cases = nishita_renders
    case = cases[i]
    cam = _blender_camera()
    path = _jpeg_from_exr(out / f"sky_{i}.exr", case, cam, True, tmp_path)
    bgr = cv2.imread(str(path))
    tx, ty = _truth_pixel(cam, case["elevation"], case["azimuth"])
    c = (SIZE - 1) / 2
    rng = np.random.default_rng(11 + i)
    noise = cv2.GaussianBlur(rng.standard_normal((SIZE, SIZE)), (0, 0), 5.0)
    yy, xx = np.mgrid[:SIZE, :SIZE]
    for dx, dy, rad in [(-0.45, 0.35, 35), (0.4, -0.4, 22), (0.0, 0.55, 15)]:
        px, py = c + dx * SIZE * 0.8 * np.sign(c - tx + 1e-9), c + dy * SIZE * 0.8 * np.sign(c - ty + 1e-9)
        patch = (np.hypot(xx - px, yy - py) < rad) & (noise > np.percentile(noise, 45))
        bgr[patch] = 255
    path2 = _write(tmp_path / "clouds.jpg", bgr)
    img = read_image(path2)
    d = detect_sun(img, cam)
    assert d is not None
    err = _separation_deg(d.zenith_deg, d.azimuth_deg, 90.0 - case["elevation"], case["azimuth"])
    print(f"JPEG case {i} + clipped clouds: angular error {err:.4f} deg")
    assert err <= 0.5


def test_real_photo_skippd_with_extra_ghost_and_text_inside():
    import cv2

    name = "stanford_skippd_20170520080000.jpg"
    img = read_image(PHOTOS / name)
    cam = _photo_camera(img)
    base = detect_sun(img, cam)
    code = np.zeros(img.rgb.shape, np.uint8)
    cv2.putText(code, "2017-05-20 08:00:00 Camera 01", (700, 1200), cv2.FONT_HERSHEY_SIMPLEX, 2.0, (255, 255, 255), 5)
    cv2.circle(code, (1500, 1150), 40, (255, 255, 255), -1)  # a clipped ghost, no glow around it
    cv2.line(code, (400, 700), (900, 900), (255, 255, 255), 4)  # a flare streak out of the sun
    mark = code[..., 0] > 0
    rgb = img.rgb.copy()
    rgb[mark] = 1.0
    spoiled = SkyImage(rgb=rgb, saturated=img.saturated | mark, invalid=img.invalid)
    d = detect_sun(spoiled, cam)
    assert d is not None and base is not None
    assert math.hypot(d.x - base.x, d.y - base.y) <= 2.0
