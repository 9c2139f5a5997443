"""
``./dev.sh bench cold``: a cold ``kasumi estimate`` against the numpy + OpenCV floor
====================================================================================

What a user waits for when typing one command: a fresh interpreter that starts, imports, decodes, estimates,
prints the JSON and exits. Two commands, each in a fresh process every round:

- ``kasumi estimate SKIPP'D.jpg --sun-pixel 354 681 --json`` (the SKIPP'D photo that ships in
  ``sample_scenes/sky_photos``, with the sun pixel its metadata gives, as ``bench estimate`` runs it);
- ``kasumi estimate sunset.exr --projection equirectangular --json`` (bpy's studio-light HDRI, found in this
  interpreter's bpy, else ``.venv``'s or ``.venv-bpy53``'s, as ``tests/hdri.py`` finds it; skipped without one).

Each is compared with its **floor**: ``python -c 'import numpy, cv2; cv2.imread(f, IMREAD_UNCHANGED)'`` of the
same file, which no Kasumi can beat (the interpreter's start, numpy's and OpenCV's import, the decode). The
floors and the commands run interleaved, round by round (the order rotated each round), after one warm-up
round, so every figure sees the same load; the 1-minute load average is recorded around each round. The
processes may write and read Python's bytecode caches (``PYTHONDONTWRITEBYTECODE`` is dropped for them), as
an installed package has them (pip compiles at install; the extension's first run writes them), and the
warm-up round writes Kasumi's. The target of issue 22 is a cold command at <= 3x its floor in the same run.

Prints, and writes ``cold.csv`` (one row per process run) and ``cold_summary.csv`` (per command: min and
median wall seconds, the floor's, and the ratios) under ``--out`` (default ``out/bench/cold``).
``--entry script`` runs the ``kasumi`` console script next to this interpreter instead of ``python -m core``.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "commands", "run", "summary"]

ROOT = Path(__file__).resolve().parent.parent

FLOOR_CODE = "import sys, numpy, cv2; sys.exit(cv2.imread(sys.argv[1], cv2.IMREAD_UNCHANGED) is None)"
"""The floor: import numpy and OpenCV, decode the file (exit 1 if OpenCV could not)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "cold",
        help="cold kasumi estimate (SKIPP'D JPEG, bpy sunset.exr) against the numpy+cv2 import-and-decode floor",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--rounds", type=int, default=9, help="interleaved rounds counted (default 9)")
    p.add_argument("--entry", choices=("module", "script"), default="module", help="python -m core, or kasumi")
    p.add_argument("--out", default="out/bench/cold", metavar="DIR", help="folder for the CSV files (created)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def _skippd() -> tuple[Path, list[str]]:
    meta = ROOT / "sample_scenes" / "sky_photos" / "metadata.json"
    for m in json.loads(meta.read_text(encoding="utf-8"))["images"]:
        if "skippd" in m["file"]:
            x, y = m["sun_pixel"]
            return meta.parent / m["file"], ["--sun-pixel", str(x), str(y)]
    raise FileNotFoundError(f"no SKIPP'D photo in {meta}")


def _sunset() -> Path | None:
    """bpy's ``sunset.exr``: this interpreter's bpy (located, not imported), else .venv's or .venv-bpy53's."""
    spec = importlib.util.find_spec("bpy")
    dirs = [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    for venv in (".venv", ".venv-bpy53"):
        dirs += sorted((ROOT / venv / "lib").glob("python3*/site-packages/bpy"))
    for d in dirs:
        for p in sorted(d.glob("*/datafiles/studiolights/world/sunset.exr")):
            return p
    return None


def commands(entry: str = "module") -> list[tuple[str, list[str], list[str]]]:
    """(name, the cold command, its floor command) for each file at hand."""
    py = sys.executable
    kasumi = [str(Path(py).parent / "kasumi")] if entry == "script" else [py, "-m", "core"]
    jpg, sun = _skippd()
    out = [("skippd", [*kasumi, "estimate", str(jpg), *sun, "--json"], [py, "-c", FLOOR_CODE, str(jpg)])]
    exr = _sunset()
    if exr is not None:
        cmd = [*kasumi, "estimate", str(exr), "--projection", "equirectangular", "--json"]
        out.append(("sunset", cmd, [py, "-c", FLOOR_CODE, str(exr)]))
    return out


def _wall(cmd: list[str], env: dict[str, str], check_json: bool) -> float:
    from core.errors import KasumiEstimationError

    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0 or (check_json and "turbidity" not in json.loads(proc.stdout)):
        raise KasumiEstimationError(f"{' '.join(cmd)} failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    return seconds


def _rounds(cmds: list[tuple[str, list[str], list[str]]], rounds: int) -> list[dict[str, Any]]:
    """One warm-up round (not counted), then ``rounds`` rounds of every floor and command, order rotated."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # cached bytecode, as installed
    env.update(PYTHONPATH=str(ROOT), OPENCV_IO_ENABLE_OPENEXR="1")
    jobs = [(name, kind, cmd) for name, c, f in cmds for kind, cmd in (("floor", f), ("cold", c))]
    rows: list[dict[str, Any]] = []
    for r in range(rounds + 1):
        load_before = os.getloadavg()[0]
        k = r % len(jobs)
        for name, kind, cmd in jobs[k:] + jobs[:k]:
            seconds = _wall(cmd, env, check_json=kind == "cold")
            if r:
                rows.append({"round": r, "file": name, "kind": kind, "seconds": round(seconds, 4)})
        load_after = os.getloadavg()[0]
        for row in rows[-len(jobs) :] if r else []:
            row.update(load1_before=load_before, load1_after=load_after, cpus=os.cpu_count())
        if r:
            print(f"round {r}/{rounds}: load {load_before:.2f} -> {load_after:.2f}", file=sys.stderr, flush=True)
    return rows


def _summarise(rows: list[dict[str, Any]], cmds: list[tuple[str, list[str], list[str]]]) -> list[dict[str, Any]]:
    out = []
    for name, cmd, _floor in cmds:
        t = {k: [r["seconds"] for r in rows if r["file"] == name and r["kind"] == k] for k in ("cold", "floor")}
        by_round = {(r["round"], r["kind"]): r["seconds"] for r in rows if r["file"] == name}
        paired = [by_round[(i, "cold")] / by_round[(i, "floor")] for i in sorted({i for i, _ in by_round})]
        out.append({
            "file": name, "rounds": len(t["cold"]),
            "cold_min_s": min(t["cold"]), "cold_median_s": statistics.median(t["cold"]),
            "floor_min_s": min(t["floor"]), "floor_median_s": statistics.median(t["floor"]),
            "ratio_min": min(t["cold"]) / min(t["floor"]),
            "ratio_median": statistics.median(t["cold"]) / statistics.median(t["floor"]),
            "ratio_paired_median": statistics.median(paired),
            "load1_min": min(r["load1_before"] for r in rows), "load1_max": max(r["load1_after"] for r in rows),
            "command": " ".join(Path(cmd[0]).name if i == 0 else a for i, a in enumerate(cmd)),
        })  # fmt: skip
    return out


def _write(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def run(args) -> dict[str, Any]:
    from core.errors import KasumiInputError

    if args.rounds < 1:
        raise KasumiInputError("--rounds must be >= 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise KasumiInputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    cmds = commands(args.entry)
    rows = _rounds(cmds, args.rounds)
    table = _summarise(rows, cmds)
    _write(out / "cold.csv", rows)
    _write(out / "cold_summary.csv", table)
    outputs = [str(out / "cold.csv"), str(out / "cold_summary.csv")]
    return {"summary": table, "runs": rows, "python": sys.version.split()[0], "outputs": outputs}


def summary(result: dict[str, Any]) -> str:
    head = f"{'file':8} {'cold min':>9} {'median':>7} {'floor min':>10} {'median':>7} {'ratio min':>10} {'median':>7}"
    lines = [head + f" {'paired':>7} {'load1':>11}"]
    for s in result["summary"]:
        lines.append(
            f"{s['file']:8} {s['cold_min_s']:9.3f} {s['cold_median_s']:7.3f} {s['floor_min_s']:10.3f}"
            f" {s['floor_median_s']:7.3f} {s['ratio_min']:9.2f}x {s['ratio_median']:6.2f}x"
            f" {s['ratio_paired_median']:6.2f}x {s['load1_min']:5.2f}-{s['load1_max']:<5.2f}"
        )
    lines += [f"  {s['file']}: {s['command']}" for s in result["summary"]]
    lines.append(
        f"seconds of wall time per process, {result['summary'][0]['rounds']} interleaved rounds, Python "
        f"{result['python']}, {os.cpu_count()} CPUs; target (issue 22): ratio <= 3x; "
        f"wrote {', '.join(result['outputs'])}"
    )
    return "\n".join(lines)
