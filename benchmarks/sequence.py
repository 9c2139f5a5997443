"""
``./dev.sh bench sequence``: ``estimate-sequence --workers 2`` against ``--workers 1``
=====================================================================================

Runs ``kasumi estimate-sequence`` on a 24-photo all-sky sequence (tests/sequence_skies.py: JPEGs with EXIF
times, every 15 minutes from 09:00, 1536 px by default, the size of the shipped UCEEB photo; the shipped
SKIPP'D photo is 2048 px) with ``--workers 1`` and ``--workers 2``, each as the user runs it: a fresh
``python -m core`` process timed from its start to its exit (interpreter, imports, reading the inputs, the
pool, smoothing and the JSON all counted), with bytecode as an installed package has it (:data:`PYCACHE`).
One untimed run of each first (disk cache, ``.pyc``), then
``--repeat`` rounds, each running both, the order alternating from round to round. It checks that the two
give the same JSON values and prints and writes ``sequence_workers.csv`` under ``--out`` (default
``out/bench/sequence``): one row per run with the whole command's seconds and frames per second, the
sequence's own ``seconds`` (from the JSON: from the estimate's start, after the interpreter and the
imports), the load average before and after, and ``others_cores``: the CPU the rest of the machine used
during the run (``/proc/stat`` busy time less this run's own), in cores. The summary gives min and median.

The issue's target: ``--workers 2`` at >= 1.7x the frames per second of ``--workers 1`` on a 2-core machine
that is otherwise idle; ``others_cores`` near 0 says it was. The sequence is written once per frame count
and size under ``OUT/skies-N-SIZE`` and reused (a 2048 px sequence takes minutes to render). Both run with
the committed colour tables (``core/data/colour_tables.json``), as the extension and the farm's workers do.
"""

from __future__ import annotations

import csv
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "run", "summary"]

ROOT = Path(__file__).resolve().parent.parent

PYCACHE = ROOT / "out" / "bench" / "pycache"
"""Where the measured commands keep the checkout's bytecode (``PYTHONPYCACHEPREFIX``), so that they start as an
installed Kasumi does (pip compiles it) even where ``PYTHONDONTWRITEBYTECODE`` is set (this machine sets it:
each command then compiled every module of the checkout again, 0.1-0.2 s of its start-up), without
``__pycache__`` folders in the tree; the untimed first runs write it."""
GEO = ["--lat", "35.68", "--lon", "139.77", "--utc-offset", "9"]
SKIES_VERSION = 1
"""Bumped when the sequence written changes (a cached one of another version is written again)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sequence",
        help="frames per second of estimate-sequence --workers 2 against --workers 1 (24 photos)",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--out", default="out/bench/sequence", metavar="DIR", help="folder for the CSV (created)")
    p.add_argument("--frames", type=int, default=24, help="photos in the sequence (default 24)")
    p.add_argument("--size", type=int, default=1536, help="photo size in pixels (default 1536)")
    p.add_argument("--repeat", type=int, default=5, help="timed rounds, each running both (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def _busy_s() -> float:
    """Seconds of CPU the whole machine has been busy (all cores; /proc/stat), NaN where there is none."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return float("nan")
    return (sum(v[:8]) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")  # less idle and iowait


def _children_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(pattern: str, workers: int) -> dict[str, Any]:
    """One whole ``estimate-sequence`` command: its seconds, the JSON's, the machine's other load, the values."""
    from core.errors import KasumiEstimationError

    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONPYCACHEPREFIX": str(PYCACHE)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # the bytecode an installed package has (pip compiles it)
    cmd = [sys.executable, "-m", "core", "estimate-sequence", pattern, "--json", "--workers", str(workers), *GEO]
    load, busy, own = os.getloadavg()[0], _busy_s(), _children_s()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    seconds = time.perf_counter() - t0
    busy, own = _busy_s() - busy, _children_s() - own
    if proc.returncode != 0:
        raise KasumiEstimationError(f"estimate-sequence failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    result = json.loads(proc.stdout)
    return {
        "seconds": seconds,
        "inproc_seconds": float(result["seconds"]),
        "load1_before": load,
        "load1_after": os.getloadavg()[0],
        "own_cpu_s": own,
        "others_cores": max(0.0, busy - own) / seconds,
        "values": [{k: v for k, v in f.items() if k != "seconds"} for f in result["frames"]],
    }


def _sequence(out: Path, frames: int, size: int) -> str:
    """The test suite's synthetic all-sky sequence, every 15 minutes from 09:00 (all in daylight), written once."""
    folder = out / f"skies-{frames}-{size}"
    stamp = folder / "made.json"
    want = {"frames": frames, "size": size, "version": SKIES_VERSION}
    try:
        made = json.loads(stamp.read_text())
    except (OSError, ValueError):
        made = None
    if made != want:
        sys.path.insert(0, str(ROOT / "tests"))
        import sequence_skies

        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("sky_*.jpg"):
            old.unlink()
        print(f"writing {frames} photos of {size} px to {folder} (once) ...", file=sys.stderr, flush=True)
        sequence_skies.STEP_S = 900
        sequence_skies.make_sequence(folder, n=frames, size=size, refused=(), wrong=())
        stamp.write_text(json.dumps(want))
    return str(folder / "sky_####.jpg")


def run(args) -> dict[str, Any]:
    from core.errors import KasumiEstimationError, KasumiInputError

    if args.frames < 2 or args.size < 64 or args.repeat < 1:
        raise KasumiInputError("--frames must be >= 2, --size >= 64 and --repeat >= 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise KasumiInputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    pattern = _sequence(out, args.frames, args.size)
    values = {w: _run(pattern, w)["values"] for w in (1, 2)}  # untimed: disk cache and .pyc warm for both
    rows: list[dict[str, Any]] = []
    for rep in range(args.repeat):
        for workers in (1, 2) if rep % 2 == 0 else (2, 1):
            r = _run(pattern, workers)
            if r.pop("values") != values[workers]:
                raise KasumiEstimationError(f"--workers {workers} gave other values from one run to the next")
            rows.append({
                "workers": workers, "round": rep, "frames": args.frames, "size_px": args.size,
                "seconds": round(r["seconds"], 3), "frames_per_s": round(args.frames / r["seconds"], 3),
                "inproc_seconds": round(r["inproc_seconds"], 3),
                "inproc_frames_per_s": round(args.frames / r["inproc_seconds"], 3),
                "load1_before": round(r["load1_before"], 2), "load1_after": round(r["load1_after"], 2),
                "own_cpu_s": round(r["own_cpu_s"], 3), "others_cores": round(r["others_cores"], 3),
                "cpus": os.cpu_count(),
            })  # fmt: skip
            print(", ".join(f"{k} {v}" for k, v in rows[-1].items()), file=sys.stderr, flush=True)
    path = out / "sequence_workers.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if values[1] != values[2]:
        raise KasumiEstimationError(f"--workers 2 gave other values than --workers 1 (the runs: {path})")
    return {"runs": rows, **_stats(rows), "identical": True, "outputs": [str(path)]}


QUIET_CORES = 0.1
"""A run is *quiet* when the rest of the machine used at most this many cores during it (``others_cores``)."""


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Min and median seconds of each arm (whole command and in-process) and the speed-ups they give, over every
    run and over the quiet runs (``quiet_*``, when each arm has one)."""
    st: dict[str, Any] = {}
    quiet = [r for r in rows if r["others_cores"] <= QUIET_CORES]
    for prefix, runs in (("", rows), ("quiet_", quiet)):
        if {r["workers"] for r in runs} != {1, 2}:
            continue
        for key in ("seconds", "inproc_seconds"):
            for w in (1, 2):
                xs = [r[key] for r in runs if r["workers"] == w]
                st[f"{prefix}{key}_min_{w}"], st[f"{prefix}{key}_median_{w}"] = min(xs), statistics.median(xs)
                st[f"{prefix}runs_{w}"] = len(xs)
            for how in ("min", "median"):
                st[f"{prefix}speedup_{key}_{how}"] = st[f"{prefix}{key}_{how}_1"] / st[f"{prefix}{key}_{how}_2"]
    st["others_cores_max"] = max(r["others_cores"] for r in rows)
    st["load1_max"] = max(max(r["load1_before"], r["load1_after"]) for r in rows)
    return st


def summary(result: dict[str, Any]) -> str:
    lines = [f"{'workers':>7} {'round':>5} {'seconds':>8} {'frames/s':>9} {'in-proc s':>9} {'load1':>11} {'others':>7}"]
    for r in result["runs"]:
        lines.append(
            f"{r['workers']:7d} {r['round']:5d} {r['seconds']:8.2f} {r['frames_per_s']:9.2f}"
            f" {r['inproc_seconds']:9.2f} {r['load1_before']:5.2f}-{r['load1_after']:<5.2f} {r['others_cores']:7.2f}"
        )
    n = result["runs"][0]["frames"]
    for prefix, which in (("", "all runs"), ("quiet_", f"quiet runs, others <= {QUIET_CORES:g} cores")):
        if f"{prefix}runs_1" not in result:
            lines.append(f"{which}: none of each --workers")
            continue
        lines.append(f"{which} ({result[f'{prefix}runs_1']} + {result[f'{prefix}runs_2']}):")
        for key, what in (("seconds", "whole command"), ("inproc_seconds", "in-process (JSON seconds)")):
            k = prefix + key
            lines.append(
                f"  {what}: --workers 1 min {result[f'{k}_min_1']:.2f} s ({n / result[f'{k}_min_1']:.2f} frames/s), "
                f"median {result[f'{k}_median_1']:.2f} s; --workers 2 min {result[f'{k}_min_2']:.2f} s "
                f"({n / result[f'{k}_min_2']:.2f} frames/s), median {result[f'{k}_median_2']:.2f} s; speed-up "
                f"{result[f'{prefix}speedup_{key}_min']:.2f}x (min) {result[f'{prefix}speedup_{key}_median']:.2f}x "
                "(median)"
            )
    lines.append(
        f"the rest of the machine used up to {result['others_cores_max']:.2f} cores during a run (load average up "
        f"to {result['load1_max']:.2f}); values identical: {result['identical']}; wrote {', '.join(result['outputs'])}"
    )
    return "\n".join(lines)
