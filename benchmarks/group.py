"""
``python -m benchmarks group``: what the node group costs per frame, and what Set Up costs
=======================================================================================

Issue 22 (a node group that costs almost nothing) and issue 18 (maps sized to
what they hold), measured in subprocesses of the given bpy interpreters
(``--python``, repeatable; default this one):

1. **Per frame** at 1920x1080 (``--width/--height``): F12 (Cycles, 1 sample,
   no file written) with the Kasumi group and with the group node muted,
   interleaved over ``--rounds`` rounds (order alternating), for each airlight
   source (color, background, sky). The group's cost is the difference.
2. **The compositor alone** (passes cached, no Render Layers): the group
   against a stock haze comp (Mist -> Map Range -> Mix), interleaved.
3. **Ablation** (``--ablate``, airlight color): the compositor alone with
   parts of the group muted (the nodes that depend only on T, the Dilate/Erode
   edge fill, the exponentials, every per-pixel node), each interleaved with
   the full group.
4. **Set Up** at ``--setup-sizes`` (default 7680x4320 and 3840x2160, one
   fresh process each, airlight from a grainy background photo of the render size):
   seconds, peak resident memory (``ru_maxrss``: C allocations included), and
   the saved .blend without and with Kasumi's maps.

Prints the tables, writes ``group_cost.csv``, ``group_ablation.csv`` and
``group_setup.csv`` (and ``group_cost.png``) to ``--out``.
"""

from __future__ import annotations

import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

from core.errors import KasumiEstimationError, KasumiInputError

__all__ = ["add_parser", "run", "summary"]

SOURCES = ("color", "background", "sky")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "group",
        help="Blender: the node group's per-frame cost (F12 with it minus muted) and Set Up at 8K/4K",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--out", default="out/bench/group", metavar="DIR", help="folder for CSV/PNG (created)")
    p.add_argument("--python", action="append", help="interpreter with the bpy module (repeatable; default this one)")
    p.add_argument("--rounds", type=int, default=9, help="interleaved rounds (default 9)")
    p.add_argument("--width", type=int, default=1920)
    p.add_argument("--height", type=int, default=1080)
    p.add_argument("--samples", type=int, default=1, help="Cycles samples of each F12")
    p.add_argument("--sources", default=",".join(SOURCES), help="airlight sources, comma-separated")
    p.add_argument("--ablate", action="store_true", help="also time the group with parts of it muted")
    p.add_argument(
        "--before",
        metavar="NODE_GROUP_PY",
        help="another checkout's addon/compositor/node_group.py: its group timed in the same rounds "
        "(e.g. from `git show REV:addon/compositor/node_group.py`)",
    )
    p.add_argument("--setup-sizes", default="7680x4320,3840x2160,1920x1080", help="'' for none")
    p.add_argument(
        "--setup-rounds", type=int, default=5, help="fresh processes per Set Up size, sizes interleaved (default 5)"
    )
    p.add_argument("--skip-cost", action="store_true", help="only the Set Up sizes")
    p.add_argument("--timeout", type=float, default=1800.0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def _blender(python: str, payload: dict, timeout: float) -> dict:
    script = Path(__file__).resolve().parent / "blender_group.py"
    try:
        proc = subprocess.run(
            [python, str(script), json.dumps(payload)], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        raise KasumiEstimationError(f"the Blender benchmark did not finish within {timeout:g} s") from None
    except OSError as exc:
        raise KasumiInputError(f"{python}: cannot run ({exc})") from None
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise KasumiEstimationError(f"the Blender benchmark failed (exit {proc.returncode}): {tail}")
    return json.loads(lines[-1][len("RESULT ") :])


def _sizes(text: str) -> list:
    out = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        try:
            w, h = (int(v) for v in part.lower().split("x"))
        except ValueError:
            raise KasumiInputError(f"--setup-sizes {part!r}: expected WIDTHxHEIGHT, e.g. 7680x4320") from None
        if w < 16 or h < 16:
            raise KasumiInputError(f"--setup-sizes {part!r}: at least 16x16")
        out.append((w, h))
    return out


def grainy_plate(out: Path, width: int, height: int) -> str:
    """A plate with a photo's grain (8-bit PNG, a gradient plus +-4 levels of noise): the saved .blend
    then grows as it would with a real photo (a smooth gradient compresses to nothing)."""
    import cv2
    import numpy as np

    path = out / f"grainy_{width}x{height}.png"
    if not path.is_file():
        out.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(22)
        rows = []
        for y0 in range(0, height, 512):  # in bands: an 8K float frame at once is 400 MB
            yy, xx = np.mgrid[y0 : min(height, y0 + 512), 0:width].astype(np.float32)
            base = np.stack([0.55 - 0.2 * yy / height, 0.35 + 0.3 * yy / height, 0.25 + 0.3 * xx / width], -1)
            noise = rng.integers(-4, 5, size=base.shape)
            rows.append(np.clip(np.rint(base * 255) + noise, 0, 255).astype(np.uint8))
        if not cv2.imwrite(str(path), np.concatenate(rows)):
            raise KasumiInputError(f"{path}: could not write the plate")
    return str(path)


def _cost_rows(res: dict) -> list:
    rows = []
    for s in res["sources"]:
        f, c = s["f12"], s["compositor"]
        rows.append(
            {
                "blender": res["blender"],
                "source": s["source"],
                "f12_group_min_s": f["group"]["min_s"],
                "f12_group_median_s": f["group"]["median_s"],
                "f12_muted_min_s": f["muted"]["min_s"],
                "f12_muted_median_s": f["muted"]["median_s"],
                "cost_min_s": f["group"]["min_s"] - f["muted"]["min_s"],
                "cost_median_s": f["group"]["median_s"] - f["muted"]["median_s"],
                "cost_cpu_min_s": f["group"]["cpu_min_s"] - f["muted"]["cpu_min_s"],
                "cost_cpu_median_s": f["group"]["cpu_median_s"] - f["muted"]["cpu_median_s"],
                "f12_muted_cpu_median_s": f["muted"]["cpu_median_s"],
                "comp_group_min_s": c["group"]["min_s"],
                "comp_group_median_s": c["group"]["median_s"],
                "comp_stock_min_s": c["stock"]["min_s"],
                "comp_stock_median_s": c["stock"]["median_s"],
                "comp_ratio_min": c["group"]["min_s"] / c["stock"]["min_s"],
                "comp_ratio_median": c["group"]["median_s"] / c["stock"]["median_s"],
                "comp_group_cpu_median_s": c["group"]["cpu_median_s"],
                "comp_stock_cpu_median_s": c["stock"]["cpu_median_s"],
                "comp_ratio_cpu_median": c["group"]["cpu_median_s"] / c["stock"]["cpu_median_s"],
                "rounds": f["group"]["n"],
                "group_nodes": s["group_nodes"],
            }
        )
        if "before" in f:
            rows[-1].update(
                before_cost_min_s=f["before"]["min_s"] - f["muted"]["min_s"],
                before_cost_median_s=f["before"]["median_s"] - f["muted"]["median_s"],
                before_cost_cpu_median_s=f["before"]["cpu_median_s"] - f["muted"]["cpu_median_s"],
                before_comp_ratio_cpu_median=c["before"]["cpu_median_s"] / c["stock"]["cpu_median_s"],
                before_comp_ratio_min=c["before"]["min_s"] / c["stock"]["min_s"],
                before_comp_ratio_median=c["before"]["median_s"] / c["stock"]["median_s"],
                before_nodes=s["before_nodes"],
            )
    return rows


def _write_csv(path: Path, rows: list) -> None:
    if not rows:
        return
    with open(path, "w", newline="", encoding="utf-8") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        for r in rows:
            wr.writerow({k: f"{v:.4f}" if isinstance(v, float) else v for k, v in r.items()})


def _plot(rows: list, path: Path) -> None:
    import cv2
    import numpy as np

    if not rows:
        return
    bar_h, w = 30, 900
    img = np.full((70 + bar_h * len(rows), w, 3), 255, np.uint8)
    vmax = max(0.2, max(r["cost_median_s"] for r in rows) * 1.15)
    x0, x1 = 260, w - 60
    cv2.putText(img, "group cost per 1080p F12 (median, s)", (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    for goal, colour in ((0.10, (0, 140, 0)), (0.15, (0, 0, 200))):
        gx = int(x0 + (x1 - x0) * goal / vmax)
        cv2.line(img, (gx, 40), (gx, img.shape[0] - 5), colour, 1)
    for i, r in enumerate(rows):
        y = 45 + i * bar_h
        cv2.putText(img, f"{r['blender']} {r['source']}", (10, y + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        bx = int(x0 + (x1 - x0) * max(r["cost_median_s"], 0.0) / vmax)
        cv2.rectangle(img, (x0, y + 4), (max(bx, x0 + 1), y + bar_h - 4), (200, 120, 40), -1)
        cv2.putText(img, f"{r['cost_median_s']:+.3f}", (bx + 5, y + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def run(args) -> dict:
    from .recomposite import make_inputs

    out = Path(args.out).resolve()
    if args.rounds < 1 or args.width < 16 or args.height < 16:
        raise KasumiInputError("--rounds must be >= 1 and --width/--height >= 16")
    sources = [s.strip() for s in args.sources.split(",") if s.strip()]
    bad = [s for s in sources if s not in SOURCES]
    if bad:
        raise KasumiInputError(f"--sources {','.join(bad)}: choose from {', '.join(SOURCES)}")
    sizes = _sizes(args.setup_sizes)
    pythons = args.python or [sys.executable]
    inputs = make_inputs(out, args.width, args.height, 1024)
    res: dict = {"cost": [], "ablation": [], "setup": []}
    for py in pythons:
        if not args.skip_cost:
            payload = {
                "job": "cost",
                "out": str(out),
                "width": args.width,
                "height": args.height,
                "samples": args.samples,
                "rounds": args.rounds,
                "ablate": args.ablate,
                "before": str(Path(args.before).resolve()) if args.before else None,
                "sources": sources,
                **inputs,
            }
            r = _blender(py, payload, args.timeout)
            res["cost"] += _cost_rows(r)
            for s in r["sources"]:
                for a in s.get("ablation", []):
                    res["ablation"].append(
                        {
                            "blender": r["blender"],
                            "part": a["part"],
                            "nodes": a["nodes"],
                            "group_min_s": a["group"]["min_s"],
                            "without_min_s": a["without"]["min_s"],
                            "saved_min_s": a["group"]["min_s"] - a["without"]["min_s"],
                            "group_median_s": a["group"]["median_s"],
                            "without_median_s": a["without"]["median_s"],
                            "saved_median_s": a["group"]["median_s"] - a["without"]["median_s"],
                            "saved_cpu_median_s": a["group"]["cpu_median_s"] - a["without"]["cpu_median_s"],
                        }
                    )
        res["setup"] += _setup_rows(py, out, sizes, inputs["sky"], args.setup_rounds)
    _write_csv(out / "group_cost.csv", res["cost"])
    _write_csv(out / "group_ablation.csv", res["ablation"])
    _write_csv(out / "group_setup.csv", res["setup"])
    _plot(res["cost"], out / "group_cost.png")
    res["out"] = str(out)
    return res


def _setup_rows(py: str, out: Path, sizes: list, sky: str, rounds: int) -> list[dict]:
    """Set Up per size in a fresh process, ``rounds`` times with the sizes interleaved round by round: one row
    per size with its seconds (min / median), the largest peak RSS and the .blend sizes (the same every round)."""
    runs: dict = {size: [] for size in sizes}
    for _ in range(max(1, rounds)):
        for w, h in sizes:
            plate = {"background": grainy_plate(out, w, h), "sky": sky}
            payload = {"job": "setup", "out": str(out), "width": w, "height": h, "samples": 1, **plate}
            runs[(w, h)].append(_blender(py, payload, 1800))
    rows = []
    for rs in runs.values():
        secs = sorted(r["setup_s"] for r in rs)
        row = {k: v for k, v in rs[0].items() if k != "maps"} | {"maps": json.dumps(rs[0]["maps"])}
        row |= {"setup_s": secs[0], "setup_median_s": statistics.median(secs), "rounds": len(rs)}
        for k in ("rss_peak_mb", "rss_peak_with_save_mb", "blend_setup_mb"):
            row[k] = max(r[k] for r in rs)
        rows.append(row)
    return rows


def summary(res: dict) -> str:
    lines = []
    if res["cost"]:
        lines.append(
            f"{'blender':<8} {'airlight':<10} {'F12 group':>16} {'F12 muted':>16} {'group cost':>16} "
            f"{'comp group':>16} {'stock Mist':>16} {'ratio':>11}   (min / median s)"
        )
        for r in res["cost"]:
            lines.append(
                f"{r['blender']:<8} {r['source']:<10} {r['f12_group_min_s']:>7.3f} / {r['f12_group_median_s']:<6.3f} "
                f"{r['f12_muted_min_s']:>7.3f} / {r['f12_muted_median_s']:<6.3f} "
                f"{r['cost_min_s']:>+7.3f} / {r['cost_median_s']:<+6.3f} "
                f"{r['comp_group_min_s']:>7.3f} / {r['comp_group_median_s']:<6.3f} "
                f"{r['comp_stock_min_s']:>7.3f} / {r['comp_stock_median_s']:<6.3f} "
                f"{r['comp_ratio_min']:>4.1f} / {r['comp_ratio_median']:<4.1f}x  ({r['rounds']} rounds)"
            )
            lines.append(
                f"{'':<8} {'  CPU s':<10} {'':>16} {'':>16} {'':>7}   {r['cost_cpu_median_s']:<+6.3f} "
                f"{'':>7}   {r['comp_group_cpu_median_s']:<6.3f} {'':>7}   {r['comp_stock_cpu_median_s']:<6.3f} "
                f"{'':>4}   {r['comp_ratio_cpu_median']:<4.1f}x  (median CPU seconds of the process)"
            )
            if "before_cost_min_s" in r:
                lines.append(
                    f"{'':<8} {'  before':<10} {'':>16} {'':>16} {r['before_cost_min_s']:>+7.3f} / "
                    f"{r['before_cost_median_s']:<+6.3f} {'':>16} {'':>16} {r['before_comp_ratio_min']:>4.1f} / "
                    f"{r['before_comp_ratio_median']:<4.1f}x  ({r['before_nodes']} nodes, now {r['group_nodes']})"
                )
                lines.append(
                    f"{'':<8} {'  before CPU':<10} {'':>16} {'':>16} {'':>7}   {r['before_cost_cpu_median_s']:<+6.3f} "
                    f"{'':>16} {'':>16} {'':>4}   {r['before_comp_ratio_cpu_median']:<4.1f}x"
                )
    if res["ablation"]:
        lines.append(
            f"\n{'blender':<8} {'muted part':<26} {'nodes':>5} {'group':>8} {'without':>8} {'saved':>8}  (min s)"
        )
        for a in res["ablation"]:
            lines.append(
                f"{a['blender']:<8} {a['part']:<26} {a['nodes']:>5} {a['group_min_s']:>8.3f} "
                f"{a['without_min_s']:>8.3f} {a['saved_min_s']:>+8.3f}"
            )
    if res["setup"]:
        lines.append(
            f"\n{'blender':<8} {'size':>10} {'Set Up s (min/med)':>19} {'RSS before':>11} {'RSS peak (with save)':>9} "
            f"{'.blend bare':>12} {'with maps':>10} {'growth':>8}  maps"
        )
        for s in res["setup"]:
            lines.append(
                f"{s['blender']:<8} {s['width']:>5}x{s['height']:<5} {s['setup_s']:>8.2f} / {s['setup_median_s']:<5.2f}"
                f" ({s['rounds']})"
                f"{s['rss_before_mb']:>9.0f}MB {s['rss_peak_mb']:>7.0f}MB ({s['rss_peak_with_save_mb']:.0f}) "
                f"{s['blend_bare_mb']:>10.1f}MB "
                f"{s['blend_setup_mb']:>8.1f}MB {s['blend_setup_mb'] - s['blend_bare_mb']:>6.1f}MB  {s['maps']}"
            )
    lines.append(f"wrote CSV and PNG to {res['out']}")
    return "\n".join(lines)
