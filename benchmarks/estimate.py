"""
``./dev.sh bench estimate``: run time against turbidity error
===========================================================

Sweeps the sample count and the RANSAC effort (iteration cap) of
:func:`core.estimation.estimate_turbidity` on 2048 x 2048 fisheye skies
(model skies with 2 % per-pixel noise, clear and with procedural clouds),
and reports the median
time per estimate (decoding excluded, reported separately for EXR and JPEG)
against the turbidity error. Writes ``bench_estimate.csv`` and
``bench_estimate.png`` (drawn with OpenCV).

- :func:`add_parser`: registers the benchmark.
- :func:`run_benchmark`: the sweep (returns a dict).
- :func:`synthetic_clouds`: the cloud layer used (thresholded fractal noise).

The baseline is the default configuration (2000 samples, 1000 iterations),
measured in the same run.

:func:`single_estimates`: warm estimates of each file, decode included, against
OpenCV's plain full decode (``cv2.imread``) of the same file, interleaved round by
round in the same run (min and median of ``--rounds``, default 5; ``bench_single.csv``),
on the real captures (sample_scenes/sky_photos, with the sun pixel their metadata gives,
and every bpy HDRI) and the bench skies saved as EXR and JPEG, for each ``--sky-models``.
``--against CHECKOUT`` times another checkout's estimator in the same process, interleaved
the same way (a before/after table); ``--record``/``--compare`` keep and compare every
file's T and sigma (or refusal): |dT| in sigma units, a refusal's words without its figures.
"""

from __future__ import annotations

import functools
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = [
    "DEFAULT_EFFORTS",
    "DEFAULT_SAMPLES",
    "add_parser",
    "run_benchmark",
    "shipped_photos",
    "single_estimates",
    "synthetic_clouds",
]

DEFAULT_SAMPLES = (150, 300, 600, 1200, 2000)
"""Sample counts swept."""

DEFAULT_EFFORTS = (8, 32, 1000)
"""RANSAC iteration caps swept (the adaptive stop, at 99.9 % confidence,
usually ends after the first batch of 64 for these skies)."""

NOISE = 0.02
"""Per-pixel multiplicative Gaussian noise added to the bench skies (a
camera's photometric noise), so that the sample count matters."""


def synthetic_clouds(rgb: np.ndarray, cover: float, seed: int = 0) -> np.ndarray:
    """Composite a neutral white/grey cloud layer over ``cover`` of the frame.

    Multi-octave value noise, thresholded at the (1 - cover) quantile with a
    soft edge; cloud brightness 1-3x the median sky.
    """
    import cv2

    H, W = rgb.shape[:2]
    rng = np.random.default_rng(seed)
    n = np.zeros((H, W), np.float32)
    amp = 1.0
    for o in range(5):
        g = 4 * 2**o
        n += amp * cv2.resize(rng.random((g, g)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
        amp *= 0.5
    lit = rgb.sum(axis=2) > 0
    thr = np.quantile(n[lit], 1.0 - cover)
    alpha = np.clip((n - thr) / (0.05 * (n.max() - n.min())) + 0.5, 0, 1)[..., None] * lit[..., None]
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    level = float(np.median(lum[lit])) * (1.0 + 2.0 * (n - n.min()) / (n.max() - n.min()))
    return (rgb * (1 - alpha) + level[..., None] * alpha).astype(np.float32)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("estimate", help="sample count and RANSAC effort against run time and T error")
    p.add_argument("--size", type=int, default=2048, help="sky image size in pixels (default 2048)")
    p.add_argument("--samples", type=int, nargs="+", default=list(DEFAULT_SAMPLES))
    p.add_argument("--efforts", type=int, nargs="+", default=list(DEFAULT_EFFORTS), help="RANSAC iteration caps")
    p.add_argument("--turbidities", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    p.add_argument("--cover", type=float, default=0.3, help="cloud cover of the cloudy skies (default 0.3)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--given-circle", action="store_true", help="pass --center/--radius instead of detecting the circle")
    p.add_argument("--out", default="out/bench", help="folder for the CSV and PNG (default out/bench)")
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--photos",
        nargs="*",
        default=None,
        metavar="PHOTO",
        help="also time warm estimates (decode included) of each photo against cv2.imread of it, --rounds "
        "rounds, and of the bench skies saved as files (default: the shipped real photos and bpy's HDRIs)",
    )
    p.add_argument("--photos-only", action="store_true", help="time the single estimates only (no sweep)")
    p.add_argument(
        "--rounds", type=int, default=5, help="interleaved rounds of the single estimates, min and median (default 5)"
    )
    p.add_argument(
        "--sky-models",
        nargs="+",
        default=["preetham", "auto"],
        choices=["preetham", "hosek-wilkie", "auto"],
        help="--sky-model values the single estimates are timed with (default: preetham auto)",
    )
    p.add_argument(
        "--against",
        metavar="CHECKOUT",
        help="also time the estimator of another checkout (its core/), interleaved in the same run",
    )
    p.add_argument("--record", metavar="JSON", help="write every single estimate's T and sigma (or refusal) here")
    p.add_argument(
        "--compare",
        metavar="JSON",
        help="a --record file of another tree: print T and sigma before and after and |dT| in sigma",
    )
    p.set_defaults(func=_run, summary=_summary)


def _run(args):
    if args.rounds < 1:
        from core.errors import KasumiInputError

        raise KasumiInputError("--rounds must be at least 1")
    r = (
        {}
        if args.photos_only
        else run_benchmark(
            size=args.size,
            samples=args.samples,
            efforts=args.efforts,
            turbidities=args.turbidities,
            cover=args.cover,
            repeats=args.repeats,
            given_circle=args.given_circle,
            out=args.out,
        )
    )
    if args.photos is None:
        photos = [(p, kw, "real") for p, kw in shipped_photos()]
    else:
        photos = [(p, {}, "given") for p in args.photos]
    with tempfile.TemporaryDirectory() as d:
        rendered = rendered_photos_all(d, args)
        r["single_estimates"] = single_estimates(
            photos + rendered, rounds=args.rounds, sky_models=args.sky_models, against=args.against
        )
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    r["single_csv"] = str(_write_single_csv(r["single_estimates"], outdir / "bench_single.csv"))
    if args.record:
        r["record"] = str(record_answers(r["single_estimates"], Path(args.record)))
    if args.compare or args.against:
        before = load_answers(Path(args.compare)) if args.compare else _answers(r["single_estimates"], "against")
        r["compare"] = compare_answers(r["single_estimates"], before)
    return r


def rendered_photos_all(folder, args) -> list:
    """:func:`rendered_photos` of every ``--turbidities`` value, tagged "rendered"."""
    out = []
    for T in args.turbidities:
        out += [(p, kw, "rendered") for p, kw in rendered_photos(folder, size=args.size, turbidity=T, cover=args.cover)]
    return out


STAGES = ("load", "camera", "sun", "ensemble", "accept", "report")
"""The estimator's stages, as its ``stage_seconds`` names them."""


def _write_single_csv(rows, path: Path) -> Path:
    """``bench_single.csv``: per file and sky model, the estimate's and imread's min and median (ms), the
    ratio of the minima, the answer and the time of each stage in the fastest round (ms)."""
    head = ["file", "kind", "sky_model", "tree", "rounds", "estimate_min_ms", "estimate_median_ms", "imread_min_ms"]
    head += ["imread_median_ms", "ratio", "turbidity", "sigma", "members", "forked_rounds", "refused"]
    head += [f"{s}_ms" for s in STAGES]
    table = []
    for row in rows:
        st = row.get("stages", {})
        table.append(
            [Path(row["path"]).name, row["kind"], row["sky_model_asked"], row["tree"], row["rounds"]]
            + [1000 * row[k] for k in ("estimate_s", "estimate_median_s", "imread_s", "imread_median_s")]
            + [row["ratio"], row.get("turbidity", float("nan")), row.get("sigma", float("nan"))]
            + [row.get("members", 0), row.get("forked_rounds", 0), "yes" if "refused" in row else ""]
            + [1000 * st.get(s, float("nan")) for s in STAGES]
        )
    return _write_csv(path, head, table)


def _write_csv(path: Path, head: list, table: list) -> Path:
    """A CSV of ``table``'s rows under ``head``, floats to 6 significant digits, written atomically."""
    from core.io import write_bytes_atomic

    lines = [",".join(head)] + [
        ",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in vals) for vals in table
    ]
    return write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())


def rendered_photos(folder, *, size: int = 2048, turbidity: float = 2.0, cover: float = 0.3) -> list:
    """(path, EstimateOptions keywords) of the benchmark's skies as files, for a decode-included timing:
    the clear and the cloudy sky of ``turbidity`` as half-float EXR and as JPEG q90 (the sun given)."""
    import cv2

    from core.fisheye import FisheyeCamera
    from core.io import write_exr
    from core.sky import render_fisheye_sky

    cam = FisheyeCamera.centered(size, size)
    rgb = render_fisheye_sky(cam, float(turbidity), math.radians(50.0), math.radians(135.0), luminance_scale=0.06)
    rgb *= (1.0 + NOISE * np.random.default_rng(0).standard_normal(rgb.shape[:2]).astype(np.float32))[..., None]
    rgb = np.clip(rgb, 0.0, None)
    out = []
    for tag, img in (("clear", rgb), ("cloudy", synthetic_clouds(rgb, cover, seed=0))):
        exr = Path(folder) / f"bench_{tag}_T{turbidity:g}.exr"
        write_exr(exr, img, half=True)
        x = np.clip(img / float(np.percentile(img, 99.5)), 0, 1)
        enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
        jpg = Path(folder) / f"bench_{tag}_T{turbidity:g}.jpg"
        jpg.write_bytes(
            cv2.imencode(".jpg", np.rint(enc[..., ::-1] * 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])[
                1
            ].tobytes()
        )
        kw = {"sun_zenith_deg": 50.0, "sun_azimuth_deg": 135.0}
        out += [(exr, kw), (jpg, kw)]
    return out


HIDDEN_SUN_PIXELS = {"uceeb_20180321085500_11.jpg": (415.0, 1235.0)}
"""Photos whose sun is not visible as a disc: the pixel their metadata describes in words (UCEEB:
"a large saturated cloud region ... at about (415, 1235) ... probably around the sun"), as the tests
give it; without it that photo is refused (no sun), which times nothing."""


BPY_HDRIS = ("sunrise", "sunset", "city", "courtyard", "forest", "interior", "night", "studio")
"""bpy's studio-light HDRIs (1024 x 512 equirectangular EXR): two clear skies, the rest refused."""


def shipped_photos() -> list:
    """(path, EstimateOptions keywords) of the real captures: the sky photos that ship (with the
    sun pixel their metadata gives, else :data:`HIDDEN_SUN_PIXELS`, else detected) and bpy's
    HDRIs (:data:`BPY_HDRIS`) when installed."""
    import json

    root = Path(__file__).resolve().parents[1]
    out = []
    meta = root / "sample_scenes" / "sky_photos" / "metadata.json"
    if meta.exists():
        for m in json.loads(meta.read_text()).get("images", []):
            px = m.get("sun_pixel") or HIDDEN_SUN_PIXELS.get(m["file"])
            kw = {"sun_pixel": tuple(px)} if px else {}
            out.append((meta.parent / m["file"], kw))
    import importlib.util

    spec = importlib.util.find_spec("bpy")  # located, not imported (an import would start Blender in here)
    bases = [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    for name in BPY_HDRIS:
        found = [p for b in bases for p in sorted(b.glob(f"*/datafiles/studiolights/world/{name}.exr"))]
        out += [(found[0], {"projection": "equirectangular"})] if found else []
    return out


def _time(fn, repeats):
    ts = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        v = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), v


def _answer(r: dict) -> dict:
    """What a row keeps of an estimate's result."""
    return {
        "turbidity": r["turbidity"],
        "sigma": r["turbidity_sigma"],
        "inlier_fraction": r["inlier_fraction"],
        "ransac_iterations": r["ransac_iterations"],
        "decode_s": r["decode_seconds"],
        "members": len(r["ensemble_turbidities"]),
        "sky_model": r.get("sky_model", ""),
    }


def _estimator(tree: str | None = None):
    """(estimate_turbidity, EstimateOptions, KasumiEstimationError) of this checkout's ``core``, or of the
    ``core`` package of the checkout at ``tree`` (imported under another name, so both run in one
    process: ``--against``)."""
    import importlib

    if tree is None:
        from core.errors import KasumiEstimationError
        from core.estimation import EstimateOptions, estimate_turbidity

        return estimate_turbidity, EstimateOptions, KasumiEstimationError
    import importlib.util
    import sys

    from core.errors import KasumiInputError

    name = "kasumi_against_core"
    if name not in sys.modules:
        init = Path(tree) / "core" / "__init__.py"
        if not init.is_file():
            raise KasumiInputError(f"--against {tree}: no core/__init__.py there (give a Kasumi checkout)")
        spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
        assert spec is not None and spec.loader is not None
        sys.modules[name] = module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    est = importlib.import_module(f"{name}.estimation")
    return est.estimate_turbidity, est.EstimateOptions, importlib.import_module(f"{name}.errors").KasumiEstimationError


def _one_round(path: str, kw: dict, model: str, estimator=None):
    """(seconds, answer or refusal, stage_seconds) of one estimate of ``path``, decode included, by
    ``estimator`` (:func:`_estimator`, this checkout's by default)."""
    estimate_turbidity, EstimateOptions, refusal = estimator or _estimator()
    t0 = time.perf_counter()
    try:
        r = estimate_turbidity(path, EstimateOptions(sky_model=model, **kw))
    except refusal as exc:
        return time.perf_counter() - t0, {"refused": str(exc)}, {}
    return time.perf_counter() - t0, _answer(r), dict(r["stage_seconds"])


def single_estimates(photos, rounds: int = 5, sky_models=("preetham",), against: str | None = None) -> list:
    """Warm per-capture timings: for each (path, options keywords[, kind]) and each ``--sky-model`` of
    ``sky_models``, ``rounds`` full estimates (decode included, a refusal timed too) and as many
    ``cv2.imread(path, IMREAD_UNCHANGED)``, interleaved round by round in the same run so both see the
    same load; min and median of each. One untimed estimate of each first (imports, caches: warm).
    With ``against`` (another checkout), its estimator is timed too, interleaved the same way, which of the
    two goes first alternating round by round (:func:`_round_order`; rows with ``tree`` "against", this
    checkout's "this").

    The process runs one thread, as ``kasumi estimate`` does (:func:`core.threads.pin_threads`), so the
    ensemble's members may run in a second process (:mod:`core.estimation.members`) on an idle machine."""
    import os

    os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    import cv2

    from core.threads import pin_threads

    pin_threads()
    forks = _fork_counter()
    trees = [("this", _estimator())] + ([("against", _estimator(against))] if against else [])
    jobs = [(str(p[0]), p[1], p[2] if len(p) > 2 else "given", m, t) for p in photos for m in sky_models for t in trees]
    times: list[list[float]] = [[] for _ in jobs]
    forked: list[int] = [0 for _ in jobs]  # rounds in which the estimate forked (its members' child)
    reads: dict[str, list[float]] = {job[0]: [] for job in jobs}
    ok = {path: cv2.imread(path, cv2.IMREAD_UNCHANGED) is not None for path in reads}
    answers = [_one_round(path, kw, m, t[1])[1:] for path, kw, _, m, t in jobs]  # the untimed warm-up round
    best = [(math.inf, {}) for _ in jobs]
    for r in range(max(1, int(rounds))):
        for k in _round_order(len(jobs), len(trees), r):
            path, kw, _, m, t = jobs[k]
            if m == sky_models[0] and k % len(trees) == (0 if r % 2 == 0 else len(trees) - 1):  # before the first
                t0 = time.perf_counter()
                cv2.imread(path, cv2.IMREAD_UNCHANGED)
                reads[path].append(time.perf_counter() - t0)
            before = forks[0]
            sec, ans, st = _one_round(path, kw, m, t[1])
            forked[k] += forks[0] > before
            times[k].append(sec)
            best[k] = min(best[k], (sec, st), key=lambda v: v[0])
            if ans != answers[k][0]:  # an estimate is deterministic: flag it, do not hide it
                answers[k] = ({**answers[k][0], "changed_between_rounds": True}, answers[k][1])
    rows = [_single_row(job, times[k], reads, ok, answers[k][0], best[k][1]) for k, job in enumerate(jobs)]
    return [{**row, "forked_rounds": forked[k]} for k, row in enumerate(rows)]


def _round_order(n_jobs: int, n_trees: int, r: int) -> list[int]:
    """The jobs of round ``r`` (each file's trees side by side): this checkout first in even rounds, the
    ``--against`` one first in odd rounds, so neither always runs just after the file's imread or the other.

    >>> _round_order(4, 2, 0), _round_order(4, 2, 1), _round_order(3, 1, 1)
    ([0, 1, 2, 3], [1, 0, 3, 2], [0, 1, 2])
    """
    groups = [list(range(g, g + n_trees)) for g in range(0, n_jobs, n_trees)]
    return [k for grp in groups for k in (grp if r % 2 == 0 else grp[::-1])]


@functools.cache
def _fork_counter() -> list[int]:
    """A one-element list counting this process's forks from the first call on (``os.register_at_fork``,
    registered once): a round whose count grew ran ensemble members in a second process."""
    import os

    count = [0]
    if hasattr(os, "register_at_fork"):
        os.register_at_fork(after_in_parent=lambda: count.__setitem__(0, count[0] + 1))
    return count


def _single_row(job, times, reads, ok, answer, stages) -> dict:
    path, _kw, kind, model, tree = job
    cv = reads[path] if ok[path] else [float("nan")]
    row = {"path": path, "kind": kind, "sky_model_asked": model, "tree": tree[0], "rounds": len(times)}
    row.update(estimate_s=min(times), estimate_median_s=statistics.median(times))
    row.update(imread_s=min(cv), imread_median_s=statistics.median(cv))
    row["ratio"] = row["estimate_s"] / row["imread_s"] if ok[path] and row["imread_s"] > 0 else float("nan")
    return {**row, **answer, "stages": stages}


def record_answers(rows, path: Path) -> Path:
    """``--record``: this checkout's T and sigma (or refusal) per file and sky model, as JSON."""
    import json

    from core.io import write_bytes_atomic

    return write_bytes_atomic(path, (json.dumps(_answers(rows, "this"), indent=1, sort_keys=True) + "\n").encode())


def _key(row) -> str:
    return f"{Path(row['path']).name} [{row['sky_model_asked']}]"


def _answers(rows, tree: str) -> dict:
    """The T and sigma (or refusal) of ``tree``'s rows, by :func:`_key`."""
    return {_key(r): {k: r[k] for k in ("turbidity", "sigma", "refused") if k in r} for r in rows if r["tree"] == tree}


def load_answers(path: Path) -> dict:
    """A ``--record`` file."""
    import json

    from core.errors import KasumiInputError

    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise KasumiInputError(f"--compare {path}: not a --record file ({exc})") from None


def _words(message):
    """A refusal without its figures (numbers), to compare the reason itself."""
    import re

    return None if message is None else re.sub(r"-?\d+(\.\d+)?", "#", message)


def compare_answers(rows, before: dict) -> list:
    """Per row of this checkout, T and sigma of ``before`` (:func:`load_answers`, or the ``--against``
    rows) and of this run, |dT| and |dT| / sigma(before)."""
    out = []
    for r in rows:
        b = before.get(_key(r))
        if b is None or r["tree"] != "this":
            continue
        d = {"file": _key(r), "kind": r["kind"], "before": b, "after": {k: r[k] for k in b if k in r}}
        if "turbidity" in b and "turbidity" in r:
            d["dT"] = abs(r["turbidity"] - b["turbidity"])
            d["dT_sigma"] = d["dT"] / b["sigma"] if b["sigma"] > 0 else float("inf")
        d["same_refusal"] = b.get("refused") == r.get("refused")
        d["same_words"] = _words(b.get("refused")) == _words(r.get("refused"))
        out.append(d)
    return out


def _time_decode(rgb, repeats):
    import cv2

    from core.io import read_image, write_exr

    out = {}
    with tempfile.TemporaryDirectory() as d:
        exr = Path(d) / "sky.exr"
        write_exr(exr, rgb, half=True)
        x = np.clip(rgb / float(np.percentile(rgb, 99.5)), 0, 1)
        enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
        jpg = Path(d) / "sky.jpg"
        jpg.write_bytes(
            cv2.imencode(".jpg", np.rint(enc[..., ::-1] * 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])[
                1
            ].tobytes()
        )
        for name, path in (("exr_half", exr), ("jpeg_q90", jpg)):
            ts = []
            for _ in range(max(1, repeats)):
                t = time.perf_counter()
                read_image(path)
                ts.append(time.perf_counter() - t)
            out[name] = statistics.median(ts)
    return out


def run_benchmark(
    *,
    size: int = 2048,
    samples=DEFAULT_SAMPLES,
    efforts=DEFAULT_EFFORTS,
    turbidities=(2.0, 4.0, 8.0),
    cover: float = 0.3,
    repeats: int = 3,
    given_circle: bool = False,
    out: str = "out/bench",
) -> dict:
    """Run the sweep; returns ``{"rows": [...], "decode_seconds": {...}, "csv": path, "png": path}``."""
    from core.errors import KasumiError, KasumiInputError
    from core.estimation import EstimateOptions, estimate_turbidity
    from core.fisheye import FisheyeCamera
    from core.io.images import SkyImage
    from core.sky import render_fisheye_sky

    if not (64 <= size <= 8192):
        raise KasumiInputError("--size must be between 64 and 8192")
    # bad sweep values are the user's error, not "failures" of the estimator
    for n in samples:
        for eff in efforts:
            EstimateOptions(
                sun_zenith_deg=50.0, sun_azimuth_deg=135.0, samples=int(n), ransac_max_iterations=int(eff)
            ).check()
    if int(repeats) < 1:
        raise KasumiInputError("--repeats must be at least 1")
    if not (0.0 <= float(cover) <= 1.0):
        raise KasumiInputError("--cover is a fraction of the sky in [0, 1]")
    from core.scattering import check_turbidity

    turbidities = [check_turbidity(t) for t in turbidities]
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    cam = FisheyeCamera.centered(size, size)
    sun = (50.0, 135.0)
    skies = []
    rng = np.random.default_rng(0)
    for k, T in enumerate(turbidities):
        rgb = render_fisheye_sky(cam, T, math.radians(sun[0]), math.radians(sun[1]), luminance_scale=0.06)
        rgb *= (1.0 + NOISE * rng.standard_normal(rgb.shape[:2]).astype(np.float32))[..., None]
        rgb = np.clip(rgb, 0.0, None)
        for cloudy in (False, True):
            img = synthetic_clouds(rgb, cover, seed=k) if cloudy else rgb
            z = np.zeros(img.shape[:2], bool)
            skies.append((T, cloudy, SkyImage(img, z, z.copy(), None, "<bench>", True, 32, 3)))
    decode = _time_decode(skies[0][2].rgb, repeats)
    rows = []
    for n in samples:
        for eff in efforts:
            times, errs, fails = [], [], 0
            for T, _cloudy, img in skies:
                opts = EstimateOptions(
                    sun_zenith_deg=sun[0], sun_azimuth_deg=sun[1], samples=int(n), ransac_max_iterations=int(eff)
                )
                if given_circle:
                    opts.center, opts.radius = (cam.cx, cam.cy), cam.radius
                for r in range(repeats):
                    opts.seed = r
                    try:
                        res = estimate_turbidity(img, opts)
                    except KasumiError:
                        fails += 1
                        continue
                    times.append(res["estimate_seconds"])
                    errs.append(abs(res["turbidity"] - T))
            rows.append(
                {
                    "samples": int(n),
                    "ransac_max_iterations": int(eff),
                    "median_ms": 1000 * statistics.median(times) if times else float("nan"),
                    "p90_ms": 1000 * float(np.percentile(times, 90)) if times else float("nan"),
                    "median_abs_dT": statistics.median(errs) if errs else float("nan"),
                    "max_abs_dT": max(errs) if errs else float("nan"),
                    "failures": fails,
                    "baseline": int(n) == 2000 and int(eff) == 1000,
                }
            )
    csv = _write_csv(outdir / "bench_estimate.csv", list(rows[0].keys()), [list(r.values()) for r in rows])
    png = _plot(rows, outdir / "bench_estimate.png", size, decode)
    return {
        "size": size,
        "skies": [{"turbidity": T, "cloudy": c} for T, c, _ in skies],
        "cloud_cover": cover,
        "circle": "given" if given_circle else "detected",
        "decode_seconds": decode,
        "rows": rows,
        "csv": str(csv),
        "png": str(png),
    }


def _plot(rows, path, size, decode):
    import cv2

    from core.io import write_png

    W, H, m = 760, 520, 70
    img = np.full((H, W, 3), 255, np.uint8)
    t = np.array([r["median_ms"] for r in rows])
    e = np.array([max(r["median_abs_dT"], 1e-5) for r in rows])
    ok = np.isfinite(t) & np.isfinite(e)
    if not ok.any():
        return write_png(path, img, encode_srgb=False)
    tmax = float(np.nanmax(t[ok])) * 1.1
    le = np.log10(e[ok])
    lo, hi = math.floor(le.min()), math.ceil(le.max() + 1e-9)
    hi = max(hi, lo + 1)

    def xy(tt, ee):
        x = m + (W - 2 * m) * tt / tmax
        y = H - m - (H - 2 * m) * (math.log10(max(ee, 1e-5)) - lo) / (hi - lo)
        return int(round(x)), int(round(y))

    cv2.rectangle(img, (m, m), (W - m, H - m), (0, 0, 0), 1)
    for k in range(lo, hi + 1):
        _, y = xy(0, 10.0**k)
        cv2.line(img, (m - 4, y), (m, y), (0, 0, 0), 1)
        cv2.putText(img, f"1e{k}", (8, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for k in range(6):
        tt = tmax * k / 5
        x, _ = xy(tt, 10.0**lo)
        cv2.line(img, (x, H - m), (x, H - m + 4), (0, 0, 0), 1)
        cv2.putText(img, f"{tt:.0f}", (x - 10, H - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    x30, _ = xy(30.0, 10.0**lo)
    if x30 < W - m:
        cv2.line(img, (x30, m), (x30, H - m), (0, 160, 0), 1)
        cv2.putText(img, "30 ms goal", (x30 + 4, m + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 130, 0), 1, cv2.LINE_AA)
    palette = [(200, 60, 40), (40, 120, 200), (40, 170, 60), (150, 60, 170), (30, 30, 30)]
    efforts = sorted({r["ransac_max_iterations"] for r in rows})
    for r in rows:
        if not (np.isfinite(r["median_ms"]) and np.isfinite(r["median_abs_dT"])):
            continue
        c = palette[efforts.index(r["ransac_max_iterations"]) % len(palette)]
        p = xy(r["median_ms"], r["median_abs_dT"])
        cv2.circle(img, p, 6 if r["baseline"] else 4, c, -1 if not r["baseline"] else 2, cv2.LINE_AA)
        cv2.putText(img, str(r["samples"]), (p[0] + 6, p[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, c, 1, cv2.LINE_AA)
    for i, eff in enumerate(efforts):
        c = palette[i % len(palette)]
        cv2.circle(img, (W - m - 150, m + 16 + 16 * i), 4, c, -1)
        cv2.putText(
            img, f"RANSAC cap {eff}", (W - m - 140, m + 20 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.4, c, 1, cv2.LINE_AA
        )
    cv2.putText(
        img,
        f"bench estimate: {size}x{size} skies, median time per estimate (ms) vs median |dT|",
        (m, 30),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    dec = ", ".join(f"{k} {1000 * v:.0f} ms" for k, v in decode.items())
    cv2.putText(
        img,
        f"labels: sample count; ring: baseline (600, 1000). decode (not included): {dec}",
        (m, 50),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.38,
        (60, 60, 60),
        1,
        cv2.LINE_AA,
    )
    cv2.putText(
        img, "time per estimate (ms)", (W // 2 - 70, H - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA
    )
    return write_png(path, img[..., ::-1].copy(), encode_srgb=False)


def _summary(r: dict) -> str:
    if "rows" not in r:  # --photos-only
        return "\n".join(_single_summary(r))
    lines = [
        f"bench estimate: {r['size']}x{r['size']} skies ({len(r['skies'])}: clear and "
        f"{100 * r['cloud_cover']:.0f} % cloud), circle {r['circle']}",
        "decode (not in the times below): "
        + ", ".join(f"{k} {1000 * v:.1f} ms" for k, v in r["decode_seconds"].items()),
        f"{'samples':>8} {'ransac cap':>10} {'median ms':>10} {'p90 ms':>8} {'median |dT|':>12}"
        f" {'max |dT|':>9} {'fail':>5}",
    ]
    for row in r["rows"]:
        mark = "  <- baseline" if row["baseline"] else ""
        lines.append(
            f"{row['samples']:>8} {row['ransac_max_iterations']:>10} {row['median_ms']:>10.1f} {row['p90_ms']:>8.1f} "
            f"{row['median_abs_dT']:>12.5f} {row['max_abs_dT']:>9.5f} {row['failures']:>5}{mark}"
        )
    lines.append(f"csv: {r['csv']}  plot: {r['png']}")
    if r.get("single_estimates"):
        lines += _single_summary(r)
    return "\n".join(lines)


def _single_summary(r: dict) -> list:
    rows = r["single_estimates"]
    lines = [
        f"one estimate, decode included, against cv2.imread of the same file (warm, interleaved in the same run, "
        f"min / median of {rows[0]['rounds']} rounds):",
        f"  {'file':<38} {'sky model':<9} {'tree':<7} {'estimate min/med ms':>19} {'imread min/med ms':>17}"
        f" {'ratio':>6}  answer",
    ]
    for row in rows:
        if "turbidity" in row:
            s = "s" if row["members"] > 1 else ""
            what = f"T {row['turbidity']:.4f} +- {row['sigma']:.4f} ({row['sky_model']}), {row['members']} member{s}"
            if row.get("forked_rounds"):
                what += f", in 2 processes in {row['forked_rounds']}/{row['rounds']} rounds"
        else:
            what = "refused: " + row["refused"][:60]
        lines.append(
            f"  {Path(row['path']).name:<38} {row['sky_model_asked']:<9} {row['tree']:<7} "
            f"{1000 * row['estimate_s']:9.1f}/"
            f"{1000 * row['estimate_median_s']:<9.1f} {1000 * row['imread_s']:8.1f}/"
            f"{1000 * row['imread_median_s']:<8.1f}"
            f" {row['ratio']:6.1f}  {what}"
        )
        if row.get("stages"):
            lines.append("      ms: " + "  ".join(f"{k} {1000 * v:.1f}" for k, v in row["stages"].items()))
    if r.get("single_csv"):
        lines.append(f"csv: {r['single_csv']}")
    if r.get("record"):
        lines.append(f"answers recorded: {r['record']}")
    if r.get("compare") is not None:
        lines.append("T and sigma before (the --compare file, else the --against checkout) and after (this one):")
        lines += _compare_summary(r["compare"])
    return lines


def _compare_summary(rows: list) -> list:
    """The ``--compare`` table: T +- sigma before and after, |dT| and |dT| / sigma(before)."""
    lines = [f"  {'file':<50} {'before':>22} {'after':>22} {'|dT|':>9} {'|dT|/sigma':>10}"]

    def show(a):
        return f"T {a['turbidity']:.4f} +- {a['sigma']:.4f}" if "turbidity" in a else "refused"

    for d in rows:
        if "dT" in d:
            tail = f"{d['dT']:9.5f} {d['dT_sigma']:10.4f}"
        elif d["same_refusal"]:
            tail = "same refusal"
        else:
            tail = "same words, other figures" if d.get("same_words") else "CHANGED"
        lines.append(f"  {d['file']:<50} {show(d['before']):>22} {show(d['after']):>22} {tail}")
    return lines
