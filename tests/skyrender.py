"""
Skies rendered by Blender's own sky texture, for the estimator's acceptance tests
================================================================================

An independent implementation of the Preetham (and Hosek-Wilkie) sky: Cycles'
``ShaderNodeTexSky``, seen by an upward 180 deg equidistant fisheye panorama
camera (rotation (pi, 0, 0): north at the image bottom, east right, i.e.
``north_offset_deg = 180``), written as linear 32-bit EXR.

- :func:`render_skies`: render a batch of skies in ONE bpy subprocess (with a
  timeout, because a pip-bpy process once hung at exit), cached by content: a
  render's name is the hash of the render script (:func:`_render_job`), its
  spec and the renderer's bpy version, so an edit of the render or another bpy
  renders again and nothing else does.
  A lock file makes concurrent runs (pytest-xdist workers, two Python lines)
  render once and wait for each other.
- :func:`blender_camera`: the matching :class:`core.fisheye.FisheyeCamera`.

Run as a script (``python tests/skyrender.py JOB.json``) it is the subprocess:
it imports bpy and renders every entry of the job file.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import inspect
import json
import math
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["SkySpec", "add_clouds", "blender_camera", "fractal_noise", "render_skies", "to_jpeg"]


def SkySpec(
    sky_type: str,
    turbidity: float,
    sun_zenith_deg: float,
    sun_azimuth_deg: float,
    size: int = 384,
    samples: int = 4,
    ground_albedo: float | None = None,
) -> dict:
    """One sky to render (a plain dict, JSON-able). ``ground_albedo`` (HOSEK_WILKIE only; default 0.3)
    enters the dict, and so the cache key, only when given."""
    spec = {
        "sky_type": sky_type,
        "turbidity": float(turbidity),
        "sun_zenith_deg": float(sun_zenith_deg),
        "sun_azimuth_deg": float(sun_azimuth_deg),
        "size": int(size),
        "samples": int(samples),
    }
    if ground_albedo is not None:
        spec["ground_albedo"] = float(ground_albedo)
    return spec


_ALBEDO_LINE = 'sky.ground_albedo = item.get("ground_albedo", 0.3)'
_ALBEDO_LINE_BEFORE = "sky.ground_albedo = 0.3"
"""The one line of :func:`_render_job` that reads a spec's ``ground_albedo``, and the line it replaced: a spec
without ``ground_albedo`` renders exactly as before, so the script is hashed with the line as it stood then and
the renders already cached keep their names (a spec with ``ground_albedo`` is another key anyway)."""


@functools.cache
def _script_hash() -> str:
    """The hash of the render script: the source of :func:`_render_job`, all the subprocess runs (with
    :data:`_ALBEDO_LINE` hashed as :data:`_ALBEDO_LINE_BEFORE`)."""
    src = inspect.getsource(_render_job)
    if src.count(_ALBEDO_LINE) != 1:
        raise RuntimeError("tests/skyrender.py: _render_job no longer holds _ALBEDO_LINE; update _script_hash")
    return hashlib.sha256(src.replace(_ALBEDO_LINE, _ALBEDO_LINE_BEFORE).encode()).hexdigest()


def _key(spec: dict, bpy_version: str) -> str:
    """The content hash naming a render: the render script, the spec and the renderer's bpy version."""
    blob = json.dumps({**spec, "script": _script_hash(), "bpy": bpy_version}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


@contextlib.contextmanager
def _locked(cache: Path):
    """An exclusive lock on ``cache`` (released when the holder exits, even killed)."""
    with open(cache / ".render.lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def blender_camera(size: int):
    """The FisheyeCamera of a ``size`` x ``size`` render made here."""
    from core.fisheye import FisheyeCamera

    return FisheyeCamera.centered(size, size, projection="equidistant", fov_deg=180.0, north_offset_deg=180.0)


def render_skies(
    specs: list[dict],
    cache_dir: str | os.PathLike,
    *,
    python: str | None = None,
    bpy_version: str,
    timeout: float = 600.0,
) -> list[Path]:
    """Render the skies not yet in ``cache_dir`` in one bpy subprocess of ``python`` (bpy ``bpy_version``).

    Returns the EXR paths in the order of ``specs``. Raises RuntimeError when
    the subprocess fails or times out.
    """
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    paths = [cache / f"sky_{s['sky_type'].lower()}_{_key(s, bpy_version)}.exr" for s in specs]
    if all(p.exists() for p in paths):
        return paths
    with _locked(cache):
        _render_missing(specs, paths, cache, python or sys.executable, timeout)
    return paths


def _render_missing(specs: list[dict], paths: list[Path], cache: Path, python: str, timeout: float) -> None:
    todo = [{**s, "path": str(p)} for s, p in zip(specs, paths, strict=True) if not p.exists()]
    if todo:
        job = cache / f"job_{os.getpid()}.json"
        job.write_text(json.dumps(todo))
        cmd = [python, str(Path(__file__).resolve()), str(job)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"bpy sky render timed out after {timeout} s") from None
        finally:
            job.unlink(missing_ok=True)
        missing = [p for p in paths if not p.exists()]
        if proc.returncode != 0 or missing:
            raise RuntimeError(
                f"bpy sky render failed (rc {proc.returncode}): {proc.stderr[-2000:]} {proc.stdout[-2000:]}"
            )


def fractal_noise(h: int, w: int, seed: int, octaves: int = 5, base: int = 4):
    """Multi-octave value noise in [0, 1] (bicubic-upsampled random grids,
    amplitude halving per octave)."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(seed)
    out = np.zeros((h, w), np.float64)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        g = base * 2**o
        grid = rng.random((g + 3, g + 3)).astype(np.float32)
        up = cv2.resize(grid, (w + w * 3 // g, h + h * 3 // g), interpolation=cv2.INTER_CUBIC)[:h, :w]
        out += amp * up
        total += amp
        amp *= 0.5
    out /= total
    return (out - out.min()) / (out.max() - out.min() + 1e-12)


def add_clouds(rgb, camera, cover: float, seed: int = 0, *, max_zenith_deg: float = 80.0, edge: float = 0.03):
    """Composite procedural clouds over a fraction ``cover`` of the dome.

    Thresholded multi-octave noise sets the cloud alpha (a narrow smoothstep
    edge); the cloud colour is a neutral, slightly warm white-to-grey
    (sunlit tops 1.3-3x the mean sky luminance, shaded undersides darker),
    unlike the blue of the clear sky. ``cover`` is measured over the dome
    up to ``max_zenith_deg`` with alpha >= 0.5.

    Returns
    -------
    (rgb, alpha) : float32 (H, W, 3), float32 (H, W)
    """
    import numpy as np

    H, W = rgb.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W]
    zen, _, inside = camera.pixel_to_direction(xx, yy)
    dome = inside & (zen <= np.radians(max_zenith_deg))
    n = fractal_noise(H, W, seed)
    thr = np.quantile(n[dome], 1.0 - cover)
    t = np.clip((n - thr) / edge + 0.5, 0.0, 1.0)
    alpha = (t * t * (3 - 2 * t)) * inside
    lum = rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722
    mean_sky = float(np.median(lum[dome]))
    shade = fractal_noise(H, W, seed + 1000, octaves=4, base=8)
    level = mean_sky * (0.9 + 2.1 * shade)  # grey undersides .. bright sunlit tops
    cloud = level[..., None] * np.array([1.02, 1.0, 0.97])  # near-neutral white, slightly warm
    out = rgb * (1 - alpha[..., None]) + cloud * alpha[..., None]
    return out.astype(np.float32), alpha.astype(np.float32)


def to_jpeg(rgb, path, quality: int = 90, white: float | None = None):
    """Encode linear RGB as an 8-bit sRGB JPEG; ``white`` (default: the 99th
    percentile of the luminance) maps to code 255*0.92."""
    import cv2
    import numpy as np

    lum = rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722
    if white is None:
        white = float(np.percentile(lum[lum > 0], 99))
    x = np.clip(rgb / white * 0.92, 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    code = np.rint(x * 255).astype(np.uint8)[..., ::-1]
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(code), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    assert ok
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")  # atomic: xdist workers share the cache
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)
    return path


def _render_job(job_path: str) -> None:  # pragma: no cover - runs inside bpy
    import bpy

    todo = json.loads(Path(job_path).read_text())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 1.0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    cam_data = bpy.data.cameras.new("fisheye")
    cam_data.type = "PANO"
    if hasattr(cam_data, "panorama_type"):
        cam_data.panorama_type = "FISHEYE_EQUIDISTANT"
        cam_data.fisheye_fov = math.pi
    else:  # Blender < 4.0 kept these on the Cycles settings
        cam_data.cycles.panorama_type = "FISHEYE_EQUIDISTANT"
        cam_data.cycles.fisheye_fov = math.pi
    cam = bpy.data.objects.new("fisheye", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = (0.0, 0.0, 0.0)
    cam.rotation_euler = (math.pi, 0.0, 0.0)
    world = bpy.data.worlds.new("sky")
    scene.world = world
    world.use_nodes = True
    # No importance map of the world: nothing but the camera sees the sky (no objects, no bounces), so the map
    # changes no pixel (measured: bit-identical EXRs) and building it was 80 % of every render's time.
    world.cycles.sampling_method = "NONE"
    nt = world.node_tree
    bg = nt.nodes.get("Background") or nt.nodes.new("ShaderNodeBackground")
    sky = nt.nodes.new("ShaderNodeTexSky")
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 1.0
    for item in todo:
        scene.render.resolution_x = item["size"]
        scene.render.resolution_y = item["size"]
        scene.cycles.samples = item["samples"]
        sky.sky_type = item["sky_type"]
        sky.turbidity = item["turbidity"]
        if item["sky_type"] == "HOSEK_WILKIE":
            sky.ground_albedo = item.get("ground_albedo", 0.3)
        sz = math.radians(item["sun_zenith_deg"])
        sa = math.radians(item["sun_azimuth_deg"])
        # world +X east, +Y north, +Z up
        sky.sun_direction = (math.sin(sz) * math.sin(sa), math.sin(sz) * math.cos(sa), math.cos(sz))
        tmp = item["path"] + ".tmp.exr"
        scene.render.filepath = tmp
        bpy.ops.render.render(write_still=True)
        os.replace(tmp, item["path"])
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # a pip-bpy process once hung at interpreter exit


if __name__ == "__main__":  # pragma: no cover
    _render_job(sys.argv[1])
