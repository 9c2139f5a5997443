"""
Kasumi main job: the paper's Figure 1 from the bundled sample scene
===================================================================

``./dev.sh demo [options]`` runs this file. End to end, through the
extension's own code path:

1. **scene**: builds the Asukadera .blend (``build_asukadera.py``, cached);
2. **skies**: generates fisheye sky photos at T = 2.10, 2.94, 4.36 (Preetham,
   sun disc, ~20 % cumulus; ``make_skies.py``, cached);
3. **background**: renders the background plate (``make_background.py``,
   cached);
4. **estimate**: estimates T from each sky photo with
   ``core.estimation.estimate_turbidity`` (sun from Asuka's latitude,
   longitude, date and time) and writes the diagnostics PNGs; the two real
   all-sky photos shipped in ``sample_scenes/sky_photos/`` are estimated too
   (reported, not used in the figure);
5. **render**: ``addon/batch.py --turbidity T1 T2 T3`` under the bpy module
   (the extension's own pipeline) renders the temple once with Depth (Cycles,
   CPU, denoised) and re-composites it over the background at every estimated
   T with the "Kasumi Aerial Perspective" node group, without re-rendering;
6. **composite**: collects those composites (PNG copies) and makes the
   no-aerial-perspective tile from the same passes;
7. **figure**: writes the Figure 1 panel (no aerial perspective, then the
   three T) and ``summary.json``;
8. **lighting**: the temple lit by a generic studio rig (``relight.py``) and
   by ``addon/batch.py --match-lighting`` (sun and sky from T and the sun),
   both hazed at the middle sky's T: ``lighting.png``.

Output (``--out``, default ``out/demo/``): ``figure1.png``, ``figure1_full.png``,
``composite_T<T>.exr`` / ``.png`` per T, ``no_aerial_perspective.exr`` / ``.png``,
``diagnostics_<sky>.png``, ``lighting.png`` (+ ``lighting_studio.exr``, ``lighting_matched.exr``),
``skies/``, ``background.png``, ``summary.json``,
and ``cache/`` (the .blend, the plate and the render passes).

Public functions: :func:`run`, :func:`make_panel`, :func:`main`.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

__all__ = ["QUALITY", "main", "make_panel", "run"]

QUALITY = {
    "draft": {"resolution": (960, 540), "samples": 32, "sky_size": 1024},
    "final": {"resolution": (1920, 1080), "samples": 64, "sky_size": 1024},
}
"""Render presets. ``draft`` is the default (fits the 3-minute budget on a
2-core CPU); ``final`` is the paper-sized 1920x1080 frame."""

REAL_SKIES = [
    # file, EstimateOptions overrides (sun from metadata.json), attribution
    (
        "stanford_skippd_20170520080000.jpg",
        {},
        "SKIPP'D dataset frame via yuhao-nie/Cloud-dection-in-sky-images, CC BY 4.0",
    ),
    (
        "uceeb_20180321085500_11.jpg",
        {"latitude": 50.1567, "longitude": 14.1695, "time": "2018-03-21T08:55:00Z", "elevation_m": 356.0},
        "UCEEB/Sky-Imager-Aggregator, MIT",
    ),
]
"""The real all-sky photos shipped in ``sample_scenes/sky_photos/`` (see its README)."""

RENDER_TIMEOUT_S = 1800

PLATE_SAMPLES = 16
"""Cycles samples of the background plate at most: ground, hills and sky are
smooth, denoised and then hazed, so more samples change nothing visible (the
temple's render uses the preset's samples)."""


# --------------------------------------------------------------------------- progress
class Progress:
    """A text progress bar on stderr: weighted stages, each with a fraction."""

    def __init__(self, weights: dict, stream=None, width: int = 30):
        self.weights = weights
        self.total = float(sum(weights.values()))
        self.done = 0.0
        self.stage = None
        self.stream = stream or sys.stderr
        self.width = width
        self.times = {}
        self._t0 = None
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = ""

    def start(self, stage: str):
        self.stage = stage
        self._t0 = time.perf_counter()
        self.update(0.0)

    def update(self, fraction: float, note: str = ""):
        f = min(max(fraction, 0.0), 1.0)
        p = (self.done + f * self.weights.get(self.stage, 0.0)) / self.total
        n = int(round(p * self.width))
        line = f"[{'#' * n}{'-' * (self.width - n)}] {100 * p:5.1f}% {self.stage}{': ' + note if note else ''}"
        if line == self._last:
            return
        self._last = line
        if self._tty:
            self.stream.write("\r" + line[:110].ljust(110))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def finish(self, note: str = ""):
        self.update(1.0, note)
        self.times[self.stage] = self.times.get(self.stage, 0.0) + time.perf_counter() - self._t0
        self.done += self.weights.get(self.stage, 0.0)
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------- helpers
def _fail(msg: str, code: int = 2):
    from core.errors import KasumiEstimationError, KasumiInputError

    raise (KasumiInputError if code == 2 else KasumiEstimationError)(msg)


def _file_hash(*paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:10]


def _run_logged(cmd, progress: Progress, *, timeout: int, log: Path, env=None) -> list[str]:
    """Run a subprocess, follow Cycles' "Sample i/N" lines on the bar, keep
    the log, return stdout lines; raise with the last log line on failure."""
    import tempfile

    env = dict(os.environ if env is None else env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    # pip-bpy processes leave their session temp folders (and batch.py its staged
    # extension) behind when they skip interpreter teardown: give each child a
    # private TMPDIR under the log's folder and remove it afterwards
    tmp = tempfile.mkdtemp(prefix=".tmp_", dir=str(log.parent))
    env["TMPDIR"] = env["TMP"] = env["TEMP"] = tmp
    try:
        return _run_child(cmd, progress, timeout=timeout, log=log, env=env)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_child(cmd, progress: Progress, *, timeout: int, log: Path, env: dict) -> list[str]:
    lines = []
    t_end = time.monotonic() + timeout
    with open(log, "w", encoding="utf-8") as fh:
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(REPO), env=env, bufsize=1
        )
        try:
            for line in proc.stdout:
                fh.write(line)
                lines.append(line.rstrip("\n"))
                if "Sample " in line:
                    try:
                        part = line.split("Sample ")[1].split()[0]
                        i, n = part.split("/")
                        progress.update(int(i) / max(int(n), 1), f"sample {i}/{n}")
                    except (IndexError, ValueError):
                        pass
                elif "Denoising" in line:
                    progress.update(0.97, "denoising")
                if time.monotonic() > t_end:
                    proc.kill()
                    _fail(f"{cmd[1]} timed out after {timeout} s (log: {log})", 3)
            proc.wait(timeout=max(1, t_end - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            _fail(f"{cmd[1]} timed out after {timeout} s (log: {log})", 3)
    if proc.returncode != 0:
        tail = next((ln for ln in reversed(lines) if ln.strip()), "")
        _fail(
            f"{Path(cmd[1]).name} failed (exit {proc.returncode}): {tail} (log: {log})",
            3 if proc.returncode == 3 else 2,
        )
    return lines


def _json_lines(lines):
    out = []
    for raw in lines:
        ln = raw.strip()
        if ln.startswith("{") and ln.endswith("}"):
            with contextlib.suppress(json.JSONDecodeError):
                out.append(json.loads(ln))
    return out


# --------------------------------------------------------------------------- stages
def stage_scene(args, cache: Path, progress: Progress) -> tuple[Path, dict]:
    progress.start("scene")
    key = hashlib.sha256(
        json.dumps([args.resolution, args.samples, args.time, _file_hash(HERE / "build_asukadera.py")]).encode()
    ).hexdigest()[:10]
    blend = cache / f"asukadera_{key}.blend"
    info_path = blend.with_suffix(".json")
    if not (blend.is_file() and info_path.is_file()):
        cmd = [
            sys.executable,
            str(HERE / "build_asukadera.py"),
            "--out",
            str(blend),
            "--json",
            "--time",
            args.time,
            "--resolution",
            *map(str, args.resolution),
            "--samples",
            str(args.samples),
        ]
        lines = _run_logged(cmd, progress, timeout=300, log=cache / "build.log")
        info = _json_lines(lines)[-1]
        info_path.write_text(json.dumps(info, indent=1))
        note = "built"
    else:
        note = "cached"
    progress.finish(f"{blend.name} ({note})")
    return blend, json.loads(info_path.read_text())


def stage_skies(args, out: Path, scene_info: dict, progress: Progress) -> list[dict]:
    progress.start("skies")
    from make_skies import PAPER_TURBIDITIES, write_skies

    sky_dir = out / "skies"
    meta = sky_dir / "skies.json"
    want = {
        "sun_zenith_deg": scene_info["sun_zenith_deg"],
        "sun_azimuth_deg": scene_info["sun_azimuth_deg"],
        "size": args.sky_size,
        "code": _file_hash(HERE / "make_skies.py"),
    }
    if (
        meta.is_file()
        and json.loads(meta.read_text()).get("key") == want
        and all((sky_dir / r["file"]).is_file() for r in json.loads(meta.read_text())["skies"])
    ):
        recs = json.loads(meta.read_text())["skies"]
        progress.finish("cached")
        return recs
    recs = write_skies(
        sky_dir,
        scene_info["sun_zenith_deg"],
        scene_info["sun_azimuth_deg"],
        size=args.sky_size,
        turbidities=PAPER_TURBIDITIES,
    )
    meta.write_text(json.dumps({"key": want, "skies": recs}, indent=1))
    progress.finish(f"{len(recs)} skies")
    return recs


def stage_background(args, blend: Path, cache: Path, out: Path, progress: Progress) -> Path:
    progress.start("background")
    key = _file_hash(blend, HERE / "make_background.py")
    plate = cache / f"background_{key}.png"
    if not plate.is_file():
        cmd = [
            sys.executable,
            str(HERE / "make_background.py"),
            "--blend",
            str(blend),
            "--out",
            str(plate),
            "--samples",
            str(min(args.samples, PLATE_SAMPLES)),
        ]
        _run_logged(cmd, progress, timeout=RENDER_TIMEOUT_S, log=cache / "background.log")
        note = "rendered"
    else:
        note = "cached"
    dst = out / "background.png"
    shutil.copyfile(plate, dst)
    progress.finish(note)
    return dst


def stage_estimate(args, out: Path, skies: list[dict], progress: Progress) -> list[dict]:
    progress.start("estimate")
    from build_asukadera import SCENE_DEFAULTS

    from core.errors import KasumiError
    from core.estimation import EstimateOptions, estimate_turbidity

    jobs = []
    for r in skies:
        jobs.append(
            {
                "name": Path(r["file"]).stem,
                "path": out / "skies" / r["file"],
                "true": r["turbidity"],
                "figure": True,
                "options": dict(
                    latitude=SCENE_DEFAULTS["latitude"],
                    longitude=SCENE_DEFAULTS["longitude"],
                    time=args.time,
                    elevation_m=SCENE_DEFAULTS["elevation_m"],
                ),
                "source": "generated (Preetham, ~20 % clouds)",
            }
        )
    if not args.skip_real:
        for fname, opts, credit in REAL_SKIES:
            p = HERE / "sky_photos" / fname
            if p.is_file():
                jobs.append(
                    {
                        "name": Path(fname).stem,
                        "path": p,
                        "true": None,
                        "figure": False,
                        "options": opts,
                        "source": f"real photo: {credit}",
                    }
                )
    results = []
    for i, job in enumerate(jobs):
        progress.update(i / len(jobs), job["name"])
        diag = out / f"diagnostics_{job['name']}.png"
        rec = {
            "sky": str(job["path"]),
            "name": job["name"],
            "true_turbidity": job["true"],
            "figure": job["figure"],
            "source": job["source"],
            "diagnostics": str(diag),
        }
        t0 = time.perf_counter()
        try:
            res = estimate_turbidity(str(job["path"]), EstimateOptions(diagnostics=str(diag), **job["options"]))
            rec.update(
                {
                    k: res.get(k)
                    for k in (
                        "turbidity",
                        "turbidity_sigma",
                        "inlier_fraction",
                        "samples_used",
                        "residual_rms",
                        "sun_zenith_deg",
                        "sun_azimuth_deg",
                        "sun_source",
                    )
                }
            )
        except KasumiError as exc:
            if job["figure"]:
                raise
            rec.update({"turbidity": None, "error": str(exc)})
        rec["seconds"] = round(time.perf_counter() - t0, 3)
        if not diag.is_file():
            rec["diagnostics"] = None
        results.append(rec)
    progress.finish(f"{len(results)} skies")
    return results


def stage_render(
    args,
    blend: Path,
    sky: Path,
    background: Path,
    turbidities: list[float],
    height_m: float,
    out: Path,
    cache: Path,
    progress: Progress,
) -> list[dict]:
    """Render once and composite at every T through addon/batch.py (the
    extension's pipeline: Cycles once, then the Blender compositor per T)."""
    progress.start("render")
    stem = out / "composite.exr"  # batch.py names each T's file composite_T<T>.exr
    cmd = [
        sys.executable,
        str(REPO / "addon" / "batch.py"),
        "--blend",
        str(blend),
        "--sky",
        str(sky),
        "--background",
        str(background),
        "--output",
        str(stem),
        "--turbidity",
        *[f"{t:.6f}" for t in turbidities],
        "--airlight-from",
        "background",
        "--height",
        f"{height_m:g}",
        "--cache",
        str(cache / "kasumi"),
    ]
    lines = _run_logged(cmd, progress, timeout=RENDER_TIMEOUT_S, log=cache / "render.log")
    recs = _json_lines(lines)
    if len(recs) != len(turbidities):
        _fail(
            f"addon/batch.py printed {len(recs)} JSON lines for {len(turbidities)} T values "
            f"(log: {cache / 'render.log'})",
            3,
        )
    progress.finish(f"{sum(r.get('seconds', 0) for r in recs):.1f} s in Blender")
    return recs


LIGHTING_PERCENTAGE = 50
"""Render size (percent) of the two lighting renders: they show shading, not detail."""


def stage_lighting(
    args,
    blend: Path,
    background: Path,
    estimate: dict,
    scene_info: dict,
    height_m: float,
    out: Path,
    cache: Path,
    progress: Progress,
) -> dict:
    """The temple lit by a generic studio rig (``relight.py``) and by Match the Lighting, both at the middle
    sky's estimated T through ``addon/batch.py`` (``--match-lighting`` with the scene's sun)."""
    progress.start("lighting")
    studio = cache / f"studio_{_file_hash(blend, HERE / 'relight.py')}.blend"
    if not studio.is_file():
        _run_logged(
            [
                sys.executable,
                str(HERE / "relight.py"),
                "--blend",
                str(blend),
                "--out",
                str(studio),
                "--percentage",
                str(LIGHTING_PERCENTAGE),
            ],
            progress,
            timeout=300,
            log=cache / "relight.log",
        )
    runs = {}
    for i, (name, extra) in enumerate((("studio", []), ("matched", ["--match-lighting"]))):
        progress.update(i / 2, name)
        cmd = [
            sys.executable,
            str(REPO / "addon" / "batch.py"),
            "--blend",
            str(studio),
            "--background",
            str(background),
            "--output",
            str(out / f"lighting_{name}.exr"),
            "--turbidity",
            f"{float(estimate['turbidity']):.6f}",
            "--airlight-from",
            "background",
            "--height",
            f"{height_m:g}",
            "--sun-zenith",
            f"{scene_info['sun_zenith_deg']:g}",
            "--sun-azimuth",
            f"{scene_info['sun_azimuth_deg']:g}",
            "--cache",
            str(cache / f"kasumi_{name}"),
            *extra,
        ]
        recs = _json_lines(_run_logged(cmd, progress, timeout=RENDER_TIMEOUT_S, log=cache / f"lighting_{name}.log"))
        if len(recs) != 1:
            _fail(f"addon/batch.py printed {len(recs)} JSON lines for the {name} lighting render", 3)
        runs[name] = recs[0]
    progress.finish(runs["matched"].get("lighting", ""))
    return runs


def _passes_path(cache: Path, rec: dict) -> Path:
    for key in ("render", "passes", "render_exr"):
        if rec.get(key) and Path(rec[key]).is_file():
            return Path(rec[key])
    p = cache / "kasumi" / "passes.exr"  # addon.compat.cache_paths under batch.py --cache
    if p.is_file():
        return p
    _fail("cannot find the render passes that addon/batch.py wrote", 3)


def stage_composite(
    args, passes: Path, background: Path, estimates: list[dict], renders: list[dict], out: Path, progress: Progress
) -> list[dict]:
    """Collect the per-T composites that addon/batch.py wrote (PNG copies for
    viewing) and make the no-aerial-perspective tile from the same passes."""
    progress.start("composite")
    from core.io import read_image, write_png

    outs = []
    figure = [e for e in estimates if e["figure"]]
    for i, (e, rec) in enumerate(zip(figure, renders, strict=True)):
        t = float(e["turbidity"])
        exr = Path(rec["output"])
        if abs(float(rec["turbidity"]) - t) > 1e-4 or not exr.is_file():
            _fail(f"addon/batch.py did not write the composite for T = {t:.2f}", 3)
        progress.update(i / len(figure), f"T = {t:.2f}")
        t0 = time.perf_counter()
        img = read_image(str(exr))
        write_png(exr.with_suffix(".png"), img.rgb)
        outs.append(
            {
                "turbidity": t,
                "true_turbidity": e["true_turbidity"],
                "exr": str(exr),
                "png": str(exr.with_suffix(".png")),
                "by": "addon/batch.py (Blender compositor)",
                "seconds_composite": rec.get("seconds_composite"),
                "seconds": round(time.perf_counter() - t0, 3),
            }
        )
    # panel 1: the CG object over the photo without aerial perspective (plain premultiplied over)
    from core.compositing import alpha_over
    from core.io import exr_layer_rgba, read_exr_channels, write_exr

    rgb, alpha, _ = exr_layer_rgba(read_exr_channels(passes))
    import numpy as np

    a = np.ones(rgb.shape[:2], np.float32) if alpha is None else alpha
    bg = read_image(str(background)).rgb
    plain = np.asarray(alpha_over(np.dstack([rgb, a]).astype(np.float32), bg), np.float32)[..., :3]
    # the denoiser leaves faint colour where alpha is 0; like the core's
    # composite (and the node group), empty pixels are the photo, untouched
    plain = np.where((a > 0)[..., None], plain, bg).astype(np.float32)
    write_exr(out / "no_aerial_perspective.exr", plain)
    write_png(out / "no_aerial_perspective.png", plain)
    progress.finish(f"{len(outs)} frames")
    return outs


def make_panel(tiles, labels, out_png: Path, alpha=None, tile_width: int | None = None) -> Path:
    """Figure 1: the tiles side by side, each labelled, cropped to the temple.

    Parameters
    ----------
    tiles : list of (H, W, 3) linear float arrays
    labels : list of str
    alpha : (H, W) array or None
        Coverage of the CG object; the crop frames its bounding box with margin.
    """
    import cv2
    import numpy as np

    from core.io import write_png

    h, w = tiles[0].shape[:2]
    y0, y1, x0, x1 = 0, h, 0, w
    if alpha is not None and (alpha > 0.01).any():
        ys, xs = np.nonzero(alpha > 0.01)
        cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
        bw = min((xs.max() - xs.min() + 1) * 1.3, w)
        bh = min(max((ys.max() - ys.min() + 1) * 1.6, bw * 0.6), h)
        x0 = int(np.clip(cx - bw / 2, 0, w - bw))
        y0 = int(np.clip(cy - bh * 0.55, 0, h - bh))
        x1, y1 = x0 + int(bw), y0 + int(bh)
    if tile_width is None:
        tile_width = int(min(640, max(320, x1 - x0)))
    th = int(round(tile_width * (y1 - y0) / (x1 - x0)))
    font = 0.55 * tile_width / 480
    bar = int(round(34 * tile_width / 480))
    cols = []
    for img, lab in zip(tiles, labels, strict=True):
        x = np.clip(np.asarray(img, np.float32)[y0:y1, x0:x1, :3], 0, 1)
        x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
        x = cv2.resize((x * 255 + 0.5).astype(np.uint8), (tile_width, th), interpolation=cv2.INTER_AREA)
        lab_img = np.full((bar, tile_width, 3), 255, np.uint8)
        cv2.putText(
            lab_img,
            lab,
            (int(8 * font / 0.55), int(bar * 0.68)),
            cv2.FONT_HERSHEY_SIMPLEX,
            font,
            (20, 20, 20),
            max(1, int(round(font * 1.6))),
            cv2.LINE_AA,
        )
        cols.append(np.vstack([x, lab_img]))
        cols.append(np.full((th + bar, 4, 3), 255, np.uint8))
    panel = np.hstack(cols[:-1])
    write_png(out_png, panel)
    return out_png


# --------------------------------------------------------------------------- main
def run(args) -> dict:
    """Run the main job with parsed ``args``; returns the summary dict."""
    import numpy as np

    from core.io import exr_layer_rgba, read_exr_channels, read_image

    out = Path(args.out).resolve()
    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    progress = Progress(
        {
            "scene": 3,
            "skies": 2,
            "background": 12,
            "estimate": 3,
            "render": 25,
            "composite": 3,
            "figure": 1,
            "lighting": 12,
        }
    )
    t_all = time.perf_counter()
    blend, scene_info = stage_scene(args, cache, progress)
    skies = stage_skies(args, out, scene_info, progress)
    background = stage_background(args, blend, cache, out, progress)
    estimates = stage_estimate(args, out, skies, progress)
    figure = [e for e in estimates if e["figure"]]
    renders = stage_render(
        args,
        blend,
        Path(figure[0]["sky"]),
        background,
        [float(e["turbidity"]) for e in figure],
        scene_info["observer_height_m"],
        out,
        cache,
        progress,
    )
    done = renders[0]
    passes = _passes_path(cache, done)
    comps = stage_composite(args, passes, background, estimates, renders, out, progress)

    progress.start("figure")
    _rgb, alpha, _ = exr_layer_rgba(read_exr_channels(passes))
    tiles = [read_image(str(out / "no_aerial_perspective.exr")).rgb] + [read_image(c["exr"]).rgb for c in comps]
    labels = ["no aerial perspective"] + [f"T = {c['turbidity']:.2f} (true {c['true_turbidity']:.2f})" for c in comps]
    make_panel(tiles, labels, out / "figure1.png", alpha=alpha)
    make_panel(tiles, labels, out / "figure1_full.png", alpha=None, tile_width=min(960, tiles[0].shape[1]))
    progress.finish("figure1.png")
    middle = figure[len(figure) // 2]
    lighting = stage_lighting(
        args, blend, background, middle, scene_info, scene_info["observer_height_m"], out, cache, progress
    )
    lit = [read_image(lighting[k]["output"]).rgb for k in ("studio", "matched")]
    import cv2

    small_alpha = (
        None if alpha is None else cv2.resize(alpha, (lit[0].shape[1], lit[0].shape[0]), interpolation=cv2.INTER_AREA)
    )
    make_panel(
        lit,
        ["lit by a studio rig", f"Match the Lighting (T = {float(middle['turbidity']):.2f})"],
        out / "lighting.png",
        alpha=small_alpha,
    )

    summary = {
        "out": str(out),
        "figure": str(out / "figure1.png"),
        "blend": str(blend),
        "background": str(background),
        "render": {k: done.get(k) for k in ("turbidity", "seconds", "output")},
        "passes": str(passes),
        "resolution": list(args.resolution),
        "samples": args.samples,
        "quality": args.quality,
        "scene": scene_info,
        "estimates": estimates,
        "composites": comps,
        "stage_seconds": {k: round(v, 2) for k, v in progress.times.items()},
        "total_seconds": round(time.perf_counter() - t_all, 2),
        "coverage_pixels": int(np.count_nonzero(alpha > 0)) if alpha is not None else None,
        "lighting": {
            "png": str(out / "lighting.png"),
            **{k: {f: v.get(f) for f in ("output", "lighting", "seconds")} for k, v in lighting.items()},
        },
    }
    if getattr(args, "readme_images", None):
        summary["readme_images"] = write_readme_images(summary, Path(args.readme_images))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def write_readme_images(summary: dict, folder: Path, max_width: int = 1600) -> list[str]:
    """Small PNG copies for the README: the Figure 1 panel, the lighting pair, the middle sky's diagnostics and
    the first real capture's."""
    import cv2

    from core.io import write_bytes_atomic

    folder.mkdir(parents=True, exist_ok=True)
    figure_skies = [e for e in summary["estimates"] if e["figure"] and e.get("diagnostics")]
    pairs = [(summary["figure"], folder / "figure1.png"), (summary["lighting"]["png"], folder / "lighting.png")]
    if figure_skies:
        pairs.append((figure_skies[len(figure_skies) // 2]["diagnostics"], folder / "diagnostics.png"))
    real = [e for e in summary["estimates"] if not e["figure"] and e.get("diagnostics") and e.get("turbidity")]
    if real:  # a real capture's diagnostics (SKIPP'D) for the README's table of real captures
        pairs.append((real[0]["diagnostics"], folder / "diagnostics_real.png"))
    written = []
    for src, dst in pairs:
        img = cv2.imread(str(src), cv2.IMREAD_COLOR)
        if img is None:
            continue
        width = max_width
        while True:
            scale = min(1.0, width / img.shape[1])
            small = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else img
            ok, buf = cv2.imencode(".png", small, [cv2.IMWRITE_PNG_COMPRESSION, 9])
            if ok and (buf.nbytes < 1_000_000 or width < 400):
                break
            width = int(width * 0.8)
        write_bytes_atomic(dst, buf.tobytes())
        written.append(str(dst))
    return written


def print_summary(s: dict, stream=sys.stdout) -> None:
    w = stream.write
    w(f"\nKasumi main job: {s['figure']}\n")
    w(
        f"  {s['quality']} {s['resolution'][0]}x{s['resolution'][1]}, {s['samples']} samples, "
        f"observer {s['scene']['observer_height_m']:.0f} m, distance {s['scene']['distance_m']:.0f} m\n\n"
    )
    w(f"  {'sky':36s} {'T true':>7s} {'T est.':>7s} {'sigma':>6s} {'|dT|':>6s} {'inliers':>7s} {'s':>6s}\n")
    for e in s["estimates"]:
        t, tt = e.get("turbidity"), e.get("true_turbidity")
        est = f"{t:7.3f}" if t is not None else "  -    "
        tru = f"{tt:7.2f}" if tt is not None else "   real"
        sig = f"{e['turbidity_sigma']:6.3f}" if e.get("turbidity_sigma") is not None else "     -"
        dt = f"{abs(t - tt):6.3f}" if t is not None and tt is not None else "     -"
        inl = f"{100 * e['inlier_fraction']:6.0f}%" if e.get("inlier_fraction") is not None else "      -"
        w(f"  {e['name'][:36]:36s} {tru} {est} {sig} {dt} {inl} {e['seconds']:6.2f}\n")
        if e.get("error"):
            w(f"      refused: {e['error']}\n")
    w(
        "\n  time per stage (s): "
        + ", ".join(f"{k} {v:.1f}" for k, v in s["stage_seconds"].items())
        + f"; total {s['total_seconds']:.1f}\n"
    )


def parse_args(argv=None):
    from build_asukadera import SCENE_DEFAULTS

    p = argparse.ArgumentParser(
        prog="./dev.sh demo",
        description="Kasumi main job: estimate T from the sample skies, render Asukadera once, composite at "
        "each T and write the paper's Figure 1 panel.",
    )
    p.add_argument("--out", default=str(REPO / "out" / "demo"), help="output folder (default out/demo/)")
    p.add_argument(
        "--quality",
        choices=sorted(QUALITY),
        default="draft",
        help="draft: 960x540, 32 samples (default); final: 1920x1080, 64 samples",
    )
    p.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), help="override the preset resolution")
    p.add_argument("--samples", type=int, help="override the preset Cycles samples")
    p.add_argument("--sky-size", type=int, help="size of the generated sky photos (px)")
    p.add_argument("--time", default=SCENE_DEFAULTS["time"], help="date-time of the view (ISO 8601 with offset)")
    p.add_argument("--skip-real", action="store_true", help="do not estimate the two real sky photos")
    p.add_argument(
        "--readme-images",
        metavar="DIR",
        help="also write small copies of the panel and one diagnostics image (figure1.png, "
        "diagnostics.png, each < 1 MB) into DIR, e.g. docs/img",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = p.parse_args(argv)
    q = QUALITY[a.quality]
    a.resolution = tuple(a.resolution or q["resolution"])
    a.samples = a.samples or q["samples"]
    a.sky_size = a.sky_size or q["sky_size"]
    if min(a.resolution) < 16:
        p.error("--resolution must be at least 16 x 16")
    if a.samples < 1:
        p.error("--samples must be >= 1")
    if a.sky_size < 128:
        p.error("--sky-size must be >= 128")
    return a


def main(argv=None) -> int:
    from core.errors import KasumiError, KasumiInputError

    args = parse_args(argv)
    try:
        s = run(args)
    except KasumiError as exc:
        sys.stderr.write(f"\nerror: {exc}\n")
        return 2 if isinstance(exc, KasumiInputError) else 3
    except OSError as exc:
        sys.stderr.write(f"\nerror: {exc.filename or ''}: {exc.strerror or exc}; check --out\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted\n")
        return 130
    if args.json:
        print(json.dumps(s))
    else:
        print_summary(s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
