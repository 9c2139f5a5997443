"""
``./dev.sh bench recomposite``: Blender re-compositing and Estimate-turbidity speed
================================================================================

User-facing latencies of the Blender extension, each beside a baseline timed
in the same Blender process:

1. **The compositor alone** at 1920x1080 (render result cached: the passes
   rendered once by Cycles, no file written): the Kasumi group after each
   change of T against a stock haze comp (Mist -> Map Range -> Mix). Goal:
   the group within 1.5x the stock comp. Writing the composite (PNG, 32-bit
   EXR) is timed separately.
2. **Animation** (Ctrl+F12, 3 frames): the group's per-frame overhead
   against the same render with the group bypassed.
3. **Estimate Turbidity click to result** for a 2048x2048 JPEG sky
   (``bpy.ops.kasumi.estimate_turbidity``), cold (first call, lazy imports)
   and warm, beside the core's ``estimate_turbidity`` called directly.
   Goal: <= 0.5 s.

The core never imports bpy: the Blender half (``benchmarks/blender_recomposite.py``)
runs in a subprocess of this interpreter (``--python`` picks another one,
e.g. the bpy 5.0 venv). Writes ``recomposite.csv`` and ``recomposite.png``
to ``--out`` (default ``out/bench/recomposite``) and prints the table.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from core.errors import KasumiEstimationError, KasumiInputError

__all__ = ["add_parser", "make_inputs", "run", "summary"]

SKY_SUN_ZENITH_DEG = 40.0
SKY_SUN_AZIMUTH_DEG = 135.0
SKY_TURBIDITY = 3.0
"""The synthetic sky of the estimate timing (Preetham, sun given)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "recomposite",
        help="Blender: re-composite 1080p after a change of T; Estimate Turbidity click-to-result",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--out", default="out/bench/recomposite", metavar="DIR", help="folder for CSV/PNG (created)")
    p.add_argument("--repeat", type=int, default=6, help="timed T changes per output type (default 6)")
    p.add_argument("--width", type=int, default=1920)
    p.add_argument("--height", type=int, default=1080)
    p.add_argument("--sky-size", type=int, default=2048, help="side of the JPEG sky (default 2048)")
    p.add_argument("--samples", type=int, default=1, help="Cycles samples of the one pass render")
    p.add_argument("--python", default=sys.executable, help="interpreter with the bpy module (default: this one)")
    p.add_argument("--timeout", type=float, default=900.0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def _repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


def make_inputs(out: Path, width: int, height: int, sky_size: int) -> dict:
    """A background photo (PNG) and a Preetham sky JPEG (quality 90)."""
    import cv2

    from core.fisheye import FisheyeCamera
    from core.io import write_png
    from core.sky.preetham import render_fisheye_sky

    out.mkdir(parents=True, exist_ok=True)
    bg = out / f"background_{width}x{height}.png"
    if not bg.is_file():
        yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
        img = np.stack([0.25 + 0.3 * xx / width, 0.35 + 0.3 * yy / height, 0.55 - 0.2 * yy / height], axis=-1)
        write_png(bg, img)
    sky = out / f"sky_{sky_size}.jpg"
    if not sky.is_file():
        cam = FisheyeCamera.centered(sky_size, sky_size)
        rgb = render_fisheye_sky(
            cam, SKY_TURBIDITY, math.radians(SKY_SUN_ZENITH_DEG), math.radians(SKY_SUN_AZIMUTH_DEG)
        )
        rgb = np.asarray(rgb, np.float64)
        rgb = np.clip(rgb / np.percentile(rgb[rgb > 0], 99.5) * 0.9, 0.0, 1.0)
        enc = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)
        bgr = np.round(enc[..., ::-1] * 255).astype(np.uint8)
        if not cv2.imwrite(str(sky), bgr, [cv2.IMWRITE_JPEG_QUALITY, 90]):
            raise KasumiInputError(f"{sky}: could not write the sky JPEG")
    return {"background": str(bg), "sky": str(sky)}


def _plot(rows, est, path: Path) -> None:
    import cv2

    items = [(r["case"], r["median_s"]) for r in rows]
    if est:
        items += [
            ("estimate_cold", est["cold_s"]),
            ("estimate_warm", est["warm_median_s"]),
            ("estimate_core", est["core_direct_median_s"]),
        ]
    w, bar_h = 900, 36
    h = 60 + bar_h * len(items) + 40
    img = np.full((h, w, 3), 255, np.uint8)
    vmax = max(1.2, max(v for _, v in items) * 1.1)
    x0, x1 = 230, w - 30
    cv2.putText(img, "bench recomposite: median seconds", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    for goal, colour in ((1.0, (0, 0, 200)), (0.5, (0, 140, 0))):
        gx = int(x0 + (x1 - x0) * goal / vmax)
        cv2.line(img, (gx, 45), (gx, h - 30), colour, 1)
        cv2.putText(img, f"{goal:g} s", (gx + 3, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    for i, (name, v) in enumerate(items):
        y = 55 + i * bar_h
        cv2.putText(img, name, (10, y + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        bx = int(x0 + (x1 - x0) * v / vmax)
        colour = (200, 120, 40) if "kasumi" in name or "estimate" in name else (150, 150, 150)
        cv2.rectangle(img, (x0, y + 6), (max(bx, x0 + 1), y + bar_h - 6), colour, -1)
        cv2.putText(img, f"{v:.3f}", (bx + 5, y + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def run(args) -> dict:
    out = Path(args.out).resolve()
    if args.width < 16 or args.height < 16 or args.sky_size < 64:
        raise KasumiInputError("--width/--height must be >= 16 and --sky-size >= 64")
    inputs = make_inputs(out, args.width, args.height, args.sky_size)
    script = _repo_root() / "benchmarks" / "blender_recomposite.py"
    if not script.is_file():
        raise KasumiInputError(f"{script} not found: run the benchmark from the Kasumi repository")
    payload = {
        "out": str(out),
        "width": args.width,
        "height": args.height,
        "samples": args.samples,
        "repeat": max(2, args.repeat),
        "background": inputs["background"],
        "sky": inputs["sky"],
        "sun_zenith_deg": SKY_SUN_ZENITH_DEG,
        "sun_azimuth_deg": SKY_SUN_AZIMUTH_DEG,
    }
    try:
        proc = subprocess.run(
            [args.python, str(script), json.dumps(payload)], capture_output=True, text=True, timeout=args.timeout
        )
    except subprocess.TimeoutExpired:
        raise KasumiEstimationError(f"the Blender benchmark did not finish within {args.timeout:g} s") from None
    except OSError as exc:
        raise KasumiInputError(f"{args.python}: cannot run ({exc})") from None
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise KasumiEstimationError(f"the Blender benchmark failed (exit {proc.returncode}): {tail}")
    res = json.loads(lines[-1][len("RESULT ") :])
    rows = res["recomposite"]
    with open(out / "recomposite.csv", "w", newline="", encoding="utf-8") as f:
        wr = csv.writer(f)
        wr.writerow(["blender", "width", "height", "case", "median_s", "min_s", "max_s", "first_s", "n"])
        for r in rows:
            wr.writerow(
                [
                    res["blender"],
                    res["width"],
                    res["height"],
                    r["case"],
                    f"{r['median_s']:.4f}",
                    f"{r['min_s']:.4f}",
                    f"{r['max_s']:.4f}",
                    f"{r['first_s']:.4f}",
                    r["n"],
                ]
            )
        est = res.get("estimate")
        if est:
            for k in ("cold_s", "warm_median_s", "core_direct_median_s"):
                wr.writerow(
                    [
                        res["blender"],
                        args.sky_size,
                        args.sky_size,
                        f"estimate_{k}",
                        f"{est[k]:.4f}",
                        "",
                        "",
                        "",
                        est["n"],
                    ]
                )
    _plot(rows, res.get("estimate"), out / "recomposite.png")
    res["csv"] = str(out / "recomposite.csv")
    res["png"] = str(out / "recomposite.png")
    res["sky_size"] = args.sky_size
    return res


def summary(res: dict) -> str:
    lines = [
        f"Blender {res['blender']}, {res['width']}x{res['height']}; Set Up {res['setup_seconds']:.3f} s "
        f"(no render); passes rendered once in {res['pass_render_seconds']:.2f} s",
        f"{'case':<30} {'median s':>9} {'min s':>8} {'max s':>8} {'first s':>8}",
    ]
    for r in res["recomposite"]:
        lines.append(
            f"{r['case']:<30} {r['median_s']:>9.3f} {r['min_s']:>8.3f} {r['max_s']:>8.3f} {r['first_s']:>8.3f}"
        )
    lines.append(
        f"compositor alone: Kasumi group / stock Mist comp = {res['group_over_stock']:.2f}x (goal <= 1.5x); "
        f"group overhead per animation frame {res['group_overhead_per_frame_s']:+.3f} s"
    )
    est = res.get("estimate")
    if est:
        lines.append(
            f"Estimate Turbidity, {res['sky_size']}^2 JPEG: click-to-result cold {est['cold_s']:.3f} s, "
            f"warm {est['warm_median_s']:.3f} s (core alone {est['core_direct_median_s']:.3f} s), "
            f"T = {est['turbidity']:.3f}"
        )
    lines.append(f"wrote {res['csv']} and {res['png']}")
    return "\n".join(lines)
