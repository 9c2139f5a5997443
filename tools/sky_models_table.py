"""The table of docs/sky_models.md: both sky models fitted (``--sky-model auto``) to every shipped sky photo,
every sky HDRI inside bpy and Blender's own PREETHAM / HOSEK_WILKIE renders of the tests.

    KASUMI_SKY_CACHE=/work/skycache python tools/sky_models_table.py > table.md

Renders come from the test cache (tests/skyrender.py; missing ones are skipped, not rendered); the bpy HDRIs
from the bpy wheel of ``.venv`` (tests/hdri.py). Prints Markdown: per sky the model kept and, per model, T,
sigma, the attenuation ("haze") T, the residual that ``auto`` compares
(:func:`core.estimation.sky_models.explained_residual`) and the inlier fraction, or the refusal. A model that
``auto`` screened (not fitted: it could not be kept) is fitted alone for its cells, and the cell says so.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]


def _photos():
    from core.estimation import EstimateOptions

    data = ROOT / "sample_scenes" / "sky_photos"
    meta = json.loads((data / "metadata.json").read_text()) if (data / "metadata.json").exists() else {"images": []}
    for m in meta["images"]:
        pix = m.get("sun_pixel") or ((415.0, 1235.0) if m["file"].startswith("uceeb") else None)
        yield f"photo {m['file']}", data / m["file"], EstimateOptions(sun_pixel=tuple(pix) if pix else None)


def _hdris():
    from core.estimation import EstimateOptions

    for site in sorted((ROOT / ".venv" / "lib").glob("python3*/site-packages/bpy")):
        for p in sorted(site.glob("*/datafiles/studiolights/world/*.exr")):
            yield f"bpy HDRI {p.stem}", p, EstimateOptions(projection="equirectangular")
        return


def _renders():
    from conftest import HOSEK_CASES, PREETHAM_CASES, SKY_SIZE, _bpy_version
    from skyrender import SkySpec, _key, blender_camera

    from core.estimation import EstimateOptions

    cache = Path(os.environ.get("KASUMI_SKY_CACHE", "/nonexistent"))
    bpy_version = _bpy_version(os.environ.get("KASUMI_SKY_PYTHON") or sys.executable)  # the renders' key
    if bpy_version is None:
        return
    cam = blender_camera(SKY_SIZE)
    for kind, cases in (("PREETHAM", PREETHAM_CASES), ("HOSEK_WILKIE", HOSEK_CASES)):
        for T, z, a in cases:
            spec = SkySpec(kind, T, z, a, size=SKY_SIZE, samples=4)
            p = cache / f"sky_{kind.lower()}_{_key(spec, bpy_version)}.exr"
            if p.exists():
                o = EstimateOptions(
                    sun_zenith_deg=z,
                    sun_azimuth_deg=a,
                    north_offset_deg=180.0,
                    center=(cam.cx, cam.cy),
                    radius=cam.radius,
                )
                yield f"Blender {kind} T {T:g}, sun zenith {z:g}", p, o


def _cell(m: dict | None) -> str:
    if m is None:
        return "–"
    alone = " (fitted alone: `auto` screened it)" if m.get("screened_by_auto") else ""
    if "refused" in m:
        return "refused" + alone
    return (
        f"{m['turbidity']:.3f} ± {m['turbidity_sigma']:.3f} (haze T {m['attenuation_turbidity']:.3f}), "
        f"res {m['residual']:.4f}, inl {m['inlier_fraction']:.2f}{alone}"
    )


def main() -> int:
    from dataclasses import replace

    from core.errors import KasumiEstimationError
    from core.estimation import estimate_turbidity

    print(
        "| sky | kept | Preetham: T ± σ (haze T), residual, inliers | Hošek–Wilkie: T ± σ (haze T), residual, inliers |"
    )
    print("|---|---|---|---|")
    for name, path, opts in (*_photos(), *_hdris(), *_renders()):
        try:
            r = estimate_turbidity(path, replace(opts, sky_model="auto"))
        except KasumiEstimationError as exc:
            print(f"| {name} | refused: {str(exc)[:80]}… | | |")
            continue
        m = dict(r["models"])
        for model, entry in r["models"].items():  # auto did not need this fit: the model fitted alone, for the table
            if "screened" in entry:
                try:
                    alone = estimate_turbidity(path, replace(opts, sky_model=model))["models"][model]
                except KasumiEstimationError as exc:
                    alone = {"refused": str(exc)}
                m[model] = {**alone, "screened_by_auto": True}
        print(f"| {name} | {r['sky_model']} | {_cell(m.get('preetham'))} | {_cell(m.get('hosek-wilkie'))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
