"""
``./dev.sh bench composite``: attenuation accuracy and compositing speed
======================================================================

Two measurements, each with its baseline timed in the same run:

1. **Run time against error of Gamma_c(T, s)** for s in [0, 100 km] on a
   grid of (T, h0): the 1 nm reference integral (Eq. 3), coarser quadratures
   (5 and 10 nm), the fast table (:class:`core.scattering.AttenuationTable`)
   and the 3-term exponential mixture (the Blender node group's model).
   Errors are the maximum absolute difference from the 1 nm reference.
2. **Pixels per second for a 1920x1080 frame** (Eq. 2 + alpha-over, excluding
   file I/O): a plain numpy baseline (whole-frame arrays, ``np.interp`` on a
   Gamma table), the exact spectral integral per pixel (timed on a subset),
   and the fast fused kernel (:func:`core.compositing.composite_over`) on
   interleaved and planar inputs, 1 and 2 threads, in place, for a fully
   covered frame and a typical frame (an object covering about a third).

Writes ``accuracy.csv``, ``throughput.csv`` and ``composite_bench.png`` to
``--out`` (default ``out/bench/composite``) and prints the tables.
"""

from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path

import numpy as np

__all__ = ["add_parser", "run", "summary", "synthetic_frame"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "composite",
        help="Gamma accuracy vs run time, and Mpx/s of Eq. 2 for a 1080p frame",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--out", default="out/bench/composite", metavar="DIR", help="folder for CSV/PNG (created)")
    p.add_argument("--repeat", type=int, default=10, help="timed repetitions per kernel (default 10)")
    p.add_argument("--width", type=int, default=1920)
    p.add_argument("--height", type=int, default=1080)
    p.add_argument("--quick", action="store_true", help="fewer (T, h0) cases and repetitions")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def _best(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def synthetic_frame(width: int = 1920, height: int = 1080, coverage: str = "typical", seed: int = 0):
    """A render-like frame: premultiplied RGBA planes, distance (m), background.

    ``coverage``: ``"full"`` (every pixel covered at 500 m - 20 km),
    ``"typical"`` (a temple-like block covering about a third of the frame,
    soft edges, 3-4 km away), ``"empty"``.
    """
    rng = np.random.default_rng(seed)
    h, w = height, width
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if coverage == "full":
        alpha = np.ones((h, w), np.float32)
        dist = (500.0 + 19500.0 * (1.0 - yy / h)).astype(np.float32)
    elif coverage == "typical":
        # A stepped roof silhouette: soft 1-px edges.
        top = 0.35 * h + 0.08 * h * np.abs(np.sin(xx[0] / w * 3 * np.pi))
        alpha = (
            np.clip(yy - top[None, :], 0, 1) * np.clip((0.8 * w - xx) / 2, 0, 1) * np.clip((xx - 0.25 * w) / 2, 0, 1)
        )
        alpha = alpha * (yy < 0.9 * h)
        alpha = alpha.astype(np.float32)
        dist = np.where(alpha > 0, 3000 + 800 * (xx / w), np.inf).astype(np.float32)
    elif coverage == "empty":
        alpha = np.zeros((h, w), np.float32)
        dist = np.full((h, w), np.inf, np.float32)
    else:  # pragma: no cover - internal
        raise ValueError(coverage)
    colour = rng.random((3, h, w), dtype=np.float32) * 0.5 + 0.1
    fg = [np.ascontiguousarray(colour[c] * alpha) for c in range(3)] + [alpha]
    bg = [np.ascontiguousarray(rng.random((h, w), dtype=np.float32)) for _ in range(3)]
    return fg, dist, bg


def _accuracy(quick: bool):
    from core.scattering import attenuation_table, exponential_mixture, gamma_spectral
    from core.scattering.attenuation import AttenuationTable
    from core.scattering.mixture import gauss_mixture

    cases = [(1.0, 0.0), (2.0, 40.0), (7.0, 0.0), (20.0, 0.0), (20.0, 3000.0), (1.0, 3000.0)]
    if quick:
        cases = cases[:3]
    s = np.unique(
        np.concatenate(
            [np.linspace(0, 1e5, 20001), np.geomspace(1e-3, 1e5, 3000), np.random.default_rng(1).uniform(0, 1e5, 20000)]
        )
    )
    if quick:
        s = s[::8]  # the smoke run: every 8th distance still spans 0-100 km, near and far
    n = s.size
    rows = []
    for t, h in cases:
        gamma_spectral(t, s[:100], h)  # warm-up (camera load, caches)
        t0 = time.perf_counter()
        ref = gamma_spectral(t, s, h)
        t_ref = time.perf_counter() - t0
        rows.append(
            dict(method="reference 1 nm", T=t, h0=h, max_abs_error=0.0, ns_per_value=t_ref / n * 1e9, build_s=0.0)
        )
        for step in (5.0, 10.0):
            t0 = time.perf_counter()
            g = gamma_spectral(t, s, h, step_nm=step)
            dt = time.perf_counter() - t0
            rows.append(
                dict(
                    method=f"trapezoid {step:g} nm",
                    T=t,
                    h0=h,
                    max_abs_error=float(np.abs(g - ref).max()),
                    ns_per_value=dt / n * 1e9,
                    build_s=0.0,
                )
            )
        t0 = time.perf_counter()
        tab = AttenuationTable(t, h)
        build = time.perf_counter() - t0
        attenuation_table(t, h)
        s32 = s.astype(np.float32)
        dt = _best(lambda: tab(s32), 5)
        g = tab(s32)
        # The table's error against the reference at the float32 distances it saw.
        ref32 = gamma_spectral(t, s32.astype(np.float64), h)
        rows.append(
            dict(
                method=f"table sqrt-uniform ({tab.cells} cells)",
                T=t,
                h0=h,
                max_abs_error=float(np.abs(g - ref32).max()),
                ns_per_value=dt / n * 1e9,
                build_s=build,
            )
        )
        s32e = s.astype(np.float32)
        # the least-squares fit and the Gauss rule the Blender node group evaluates (4 terms there)
        for label, make in (
            ("exp mixture 3 terms, LSQ fit (float32)", lambda: exponential_mixture(t, h)[:2]),
            ("exp sum 3 terms, Gauss rule (float32)", lambda: gauss_mixture(t, h, n_terms=3)),
            ("exp sum 4 terms, Gauss rule = node group (float32)", lambda: gauss_mixture(t, h, n_terms=4)),
        ):
            t0 = time.perf_counter()
            wts, rates = make()
            build = time.perf_counter() - t0

            def mix(wts=wts, rates=rates):
                out = np.zeros((n, 3), np.float32)
                for c in range(3):
                    for k in range(wts.shape[1]):
                        out[:, c] += np.float32(wts[c, k]) * np.exp(np.float32(-rates[c, k]) * s32e)
                return out

            dt = _best(mix, 3)
            rows.append(
                dict(
                    method=label,
                    T=t,
                    h0=h,
                    max_abs_error=float(np.abs(mix() - ref32).max()),
                    ns_per_value=dt / n * 1e9,
                    build_s=build,
                )
            )
    return rows


def planar_numpy_eq2(fg, dist, table, airlight, bg) -> list:
    """The straightforward numpy Eq. 2 + alpha over a competent engineer writes: planar channels.

    ``fg`` the 4 premultiplied planes (R, G, B, A), ``bg`` 3 planes; Gamma from the same table rows
    the kernel uses (``table.index`` then a 1-D gather per channel), whole frame, no blocking or skipping.
    """
    idx = table.index(dist)
    a = fg[3]
    one_minus_a = 1.0 - a
    out = []
    for c in range(3):
        g = table.channels[c].take(idx)
        al = np.float32(airlight[c])
        out.append(a * al + g * (fg[c] - a * al) + one_minus_a * bg[c])
    return out


def _interleaved(cases: dict, rounds: int) -> dict:
    """{name: (min s, median s)}: one warm-up each, then ``rounds`` rounds running every case once in turn,
    so the baseline and the measured code see the same machine load."""
    for fn in cases.values():
        fn()
    times: dict = {name: [] for name in cases}
    for _ in range(max(5, rounds)):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: (min(t), float(np.median(t))) for name, t in times.items()}


def _frame_cases(fg, dist, bg, tab, airlight):
    """The timed variants of one frame: name -> (callable, short label, note)."""
    from core.compositing import composite_over

    height, width = dist.shape
    out_p = [np.empty((height, width), np.float32) for _ in range(3)]
    work = [p.copy() for p in bg]

    def kernel(th):
        return lambda: composite_over(fg, dist, tab, airlight, bg, out=out_p, threads=th)

    return {
        "numpy baseline, planar (same table rows)": (
            lambda: planar_numpy_eq2(fg, dist, tab, airlight, bg),
            "baseline planar",
            "",
        ),
        "fast kernel, planar, 1 thread(s)": (kernel(1), "fast planar 1t", ""),
        "fast kernel, planar, 2 thread(s)": (kernel(2), "fast planar 2t", ""),
        "fast kernel, planar, in place into the background, 2 threads": (
            lambda: composite_over(fg, dist, tab, airlight, work, out=work, threads=2),
            "fast in place 2t",
            "what composite_files does",
        ),
    }


def _throughput(width: int, height: int, repeat: int, quick: bool):
    from core.compositing import composite_over
    from core.scattering import attenuation_table

    tab = attenuation_table(3.0, 40.0)
    airlight = np.array([0.62, 0.70, 0.85], np.float32)
    npx = width * height
    rows = []
    for cov in ("full", "typical", "empty") if not quick else ("full", "typical"):
        fg, dist, bg = synthetic_frame(width, height, cov)
        covered = int(np.count_nonzero(fg[3] > 0))
        cases = _frame_cases(fg, dist, bg, tab, airlight)
        timed = _interleaved({k: v[0] for k, v in cases.items()}, repeat)
        base_min = timed["numpy baseline, planar (same table rows)"][0]
        for method, (fn_min, fn_median) in timed.items():
            _, short, note = cases[method]
            rows.append(
                dict(
                    frame=cov,
                    method=method,
                    short=short,
                    ms=fn_min * 1e3,
                    median_ms=fn_median * 1e3,
                    mpx_per_s=npx / fn_min / 1e6,
                    vs_baseline=base_min / fn_min,
                    covered_px=covered,
                    note=note,
                )
            )
        # Agreement of the fast kernel with the straightforward formula (same table).
        ref = planar_numpy_eq2(fg, dist, tab, airlight, bg)
        out_p = [np.empty_like(bg[0]) for _ in range(3)]
        composite_over(fg, dist, tab, airlight, bg, out=out_p, threads=2)
        err = max(float(np.abs(o - r).max()) for o, r in zip(out_p, ref, strict=True))
        rows[-1]["note"] += f"; max |fast - baseline formula| = {err:.2e}"
    return rows


def _plot(acc, thr, path: Path) -> None:
    import cv2

    img = np.full((620, 1360, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    # Left: error vs ns/value (log-log).
    x0, y0, x1, y1 = 70, 40, 600, 540
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    cv2.putText(
        img,
        "Gamma: max abs error vs ns per value (reference = 0, drawn at the bottom)",
        (x0, 25),
        font,
        0.45,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    colours = {"reference": (0, 0, 0), "trapezoid": (200, 120, 0), "table": (0, 0, 220), "exp": (0, 160, 0)}
    emin, emax = 1e-9, 1e-1
    tmin = max(min(r["ns_per_value"] for r in acc) / 2, 0.1)
    tmax = max(r["ns_per_value"] for r in acc) * 2

    def px(ns, err):
        e = min(max(err, emin), emax)
        u = (math.log10(ns) - math.log10(tmin)) / (math.log10(tmax) - math.log10(tmin))
        v = (math.log10(e) - math.log10(emin)) / (math.log10(emax) - math.log10(emin))
        return int(x0 + u * (x1 - x0)), int(y1 - v * (y1 - y0))

    for e in (1e-8, 1e-6, 1e-4, 1e-2):
        _, yy = px(tmin, e)
        cv2.line(img, (x0, yy), (x1, yy), (220, 220, 220), 1)
        cv2.putText(img, f"{e:.0e}", (8, yy + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    _, ytol = px(tmin, 1e-4)
    cv2.line(img, (x0, ytol), (x1, ytol), (0, 0, 255), 1)
    cv2.putText(img, "1e-4 requirement", (x1 - 140, ytol - 5), font, 0.4, (0, 0, 255), 1, cv2.LINE_AA)
    for r in acc:
        key = r["method"].split()[0]
        cx, cy = px(r["ns_per_value"], r["max_abs_error"] if r["max_abs_error"] > 0 else emin)
        cv2.circle(img, (cx, cy), 5, colours.get(key, (100, 100, 100)), -1, cv2.LINE_AA)
    for i, (k, c) in enumerate(colours.items()):
        cv2.circle(img, (x0 + 10, y1 + 25 + 0 * i), 1, c, -1)
        cv2.putText(img, k, (x0 + 10 + 110 * i, y1 + 30), font, 0.45, c, 1, cv2.LINE_AA)
    cv2.putText(
        img, f"ns/value (log, {tmin:.2g}..{tmax:.2g})", (x0 + 150, y1 + 60), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA
    )
    # Right: Mpx/s bars.
    bx0, by0 = 660, 40
    cv2.putText(img, "1920x1080 Eq. 2 + over: Mpx/s (log)", (bx0, 25), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    top = max(r["mpx_per_s"] for r in thr)
    lmin = math.log10(max(min(r["mpx_per_s"] for r in thr) / 2, 1e-4))
    lmax = math.log10(top * 1.2)
    bh = max(8, int(520 / max(len(thr), 1)) - 4)
    for i, r in enumerate(thr):
        y = by0 + i * (bh + 4)
        frac = (math.log10(max(r["mpx_per_s"], 1e-4)) - lmin) / (lmax - lmin)
        col = (
            (0, 0, 220)
            if r["short"].startswith("fast")
            else ((0, 0, 0) if r["short"].startswith("exact") else (200, 120, 0))
        )
        cv2.rectangle(img, (bx0 + 200, y), (bx0 + 200 + int(frac * 400), y + bh), col, -1)
        label = f"{r['frame']}: {r['short']}"
        cv2.putText(img, label, (bx0 - 10, y + bh - 2), font, 0.3, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(
            img,
            f"{r['mpx_per_s']:.3g}",
            (bx0 + 205 + int(frac * 400), y + bh - 2),
            font,
            0.35,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    frac100 = (2.0 - lmin) / (lmax - lmin)
    if 0 <= frac100 <= 1:
        xg = bx0 + 200 + int(frac100 * 400)
        cv2.line(img, (xg, by0), (xg, by0 + len(thr) * (bh + 4)), (0, 0, 255), 1)
        cv2.putText(
            img, "100 Mpx/s goal", (xg - 50, by0 + len(thr) * (bh + 4) + 15), font, 0.4, (0, 0, 255), 1, cv2.LINE_AA
        )
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    path.write_bytes(buf.tobytes())


def _write_csv(rows, path: Path) -> None:
    with path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)


def run(args) -> dict:
    from core.errors import KasumiInputError

    if args.width < 16 or args.height < 16 or args.repeat < 1:
        raise KasumiInputError("--width/--height must be >= 16 and --repeat >= 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise KasumiInputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    repeat = 3 if args.quick else args.repeat
    t0 = time.perf_counter()
    acc = _accuracy(args.quick)
    thr = _throughput(args.width, args.height, repeat, args.quick)
    _write_csv(acc, out / "accuracy.csv")
    _write_csv(thr, out / "throughput.csv")
    _plot(acc, thr, out / "composite_bench.png")
    fast = [r for r in acc if r["method"].startswith("table")]
    best = {}
    for r in thr:
        if r["method"].startswith("fast"):
            best[r["frame"]] = max(best.get(r["frame"], 0.0), r["mpx_per_s"])
    base = {r["frame"]: r["mpx_per_s"] for r in thr if r["method"].startswith("numpy baseline")}
    ratio = {r["frame"]: r["vs_baseline"] for r in thr if r["method"] == "fast kernel, planar, 2 thread(s)"}
    return {
        "accuracy": acc,
        "throughput": thr,
        "table_max_abs_error": max(r["max_abs_error"] for r in fast),
        "fast_mpx_per_s": best,
        "baseline_mpx_per_s": base,
        "fast_vs_baseline": ratio,
        "cpu_count": os.cpu_count(),
        "seconds": time.perf_counter() - t0,
        "outputs": [str(out / n) for n in ("accuracy.csv", "throughput.csv", "composite_bench.png")],
    }


def summary(result: dict) -> str:
    lines = ["Gamma_c(T, s), s in [0, 100 km]: max abs error vs the 1 nm reference, ns per value"]
    lines.append(f"  {'method':<36} {'T':>5} {'h0':>6} {'max err':>10} {'ns/value':>10} {'build s':>8}")
    for r in result["accuracy"]:
        lines.append(
            f"  {r['method']:<36} {r['T']:5.1f} {r['h0']:6.0f} {r['max_abs_error']:10.2e}"
            f" {r['ns_per_value']:10.1f} {r['build_s']:8.3f}"
        )
    lines.append("1920x1080 Eq. 2 + alpha over (no file I/O)")
    lines.append("  min and median of interleaved rounds; x baseline = the planar numpy Eq. 2's min / this min")
    lines.append(f"  {'frame':<8} {'method':<64} {'min ms':>8} {'med ms':>8} {'Mpx/s':>8} {'x base':>7}")
    for r in result["throughput"]:
        lines.append(
            f"  {r['frame']:<8} {r['method']:<64} {r['ms']:8.2f} {r['median_ms']:8.2f} {r['mpx_per_s']:8.1f}"
            f" {r['vs_baseline']:7.2f}  {r['note']}"
        )
    lines.append(
        f"table max error {result['table_max_abs_error']:.2e}; fast Mpx/s {result['fast_mpx_per_s']}; "
        f"baseline Mpx/s {result['baseline_mpx_per_s']}; wrote {', '.join(result['outputs'])}"
    )
    return "\n".join(lines)
