"""T of every part of the clear sky under each sky model: the zenith bands, the halves either side of the sun's
vertical and towards / away from the sun (``sigma_parts`` of the estimate, :func:`core.estimation.uncertainty.
sky_parts_sigma`), on every sky HDRI inside bpy and the real photos of /work/shared/data/sky_photos (else
sample_scenes/sky_photos), with the sun pixel of tests/test_estimate_photos.py.

    python tools/sky_parts_table.py > parts.md

Prints Markdown: per sky and model (each fitted alone, ``--sky-model NAME``) T, sigma and its terms
(statistical, split halves, sky parts), the bands' T and spread, the azimuth halves' T, and the residual that
``--sky-model auto`` compares; or the refusal.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

PHOTO_DIRS = (Path("/work/shared/data/sky_photos"), ROOT / "sample_scenes" / "sky_photos")


def _photos():
    from core.estimation import EstimateOptions

    data = next((d for d in PHOTO_DIRS if (d / "metadata.json").exists()), None)
    if data is None:
        return
    for m in json.loads((data / "metadata.json").read_text())["images"]:
        pix = m.get("sun_pixel") or ((415.0, 1235.0) if m["file"].startswith("uceeb") else None)
        yield f"photo {m['file']}", data / m["file"], EstimateOptions(sun_pixel=tuple(pix) if pix else None)


def _hdris():
    from core.estimation import EstimateOptions

    for site in sorted((ROOT / ".venv" / "lib").glob("python3*/site-packages/bpy")):
        for p in sorted(site.glob("*/datafiles/studiolights/world/*.exr")):
            yield f"bpy HDRI {p.stem}", p, EstimateOptions(projection="equirectangular")
        return


def _row(name: str, model: str, r: dict, residual: float | None) -> str:
    sp = r["sigma_parts"]
    bands = sp["parts"].get("zenith_bands", {})
    sides, sun = sp["parts"].get("azimuth_sides", {}), sp["parts"].get("azimuth_sun", {})
    spread = max(bands.values()) - min(bands.values()) if len(bands) >= 2 else float("nan")
    res = "–" if residual is None else f"{residual:.4f}"
    return (
        f"| {name} | {model} | {r['turbidity']:.3f} | {r['turbidity_sigma']:.3f} | {sp['statistical']:.3f} | "
        f"{sp['split_halves']:.3f} | {sp['sky_parts']:.3f} | {' / '.join(f'{v:.2f}' for v in bands.values())} | "
        f"{spread:.3f} | {' / '.join(f'{v:.2f}' for v in sides.values())} | "
        f"{' / '.join(f'{v:.2f}' for v in sun.values())} | {res} |"
    )


def main() -> int:
    from dataclasses import replace

    from core.errors import KasumiEstimationError
    from core.estimation import estimate_turbidity
    from core.estimation.uncertainty import ZENITH_BANDS_DEG

    bands = ", ".join(f"{a:g}–{b:g}" for a, b in ZENITH_BANDS_DEG)
    print(
        f"| sky | model | T | σ | statistical | split halves | sky parts | zenith bands {bands} ° | band spread | "
        "azimuth from the sun 0–180° / 180–360° | towards / away from the sun | residual |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, path, opts in (*_photos(), *_hdris()):
        try:
            auto = estimate_turbidity(path, replace(opts, sky_model="auto"))
        except KasumiEstimationError as exc:
            print(f"| {name} | refused: {str(exc)[:70]}… | | | | | | | | | | |")
            continue
        for model in ("preetham", "hosek-wilkie"):
            try:
                r = estimate_turbidity(path, replace(opts, sky_model=model))
            except KasumiEstimationError as exc:
                print(f"| {name} | {model}: refused: {str(exc)[:70]}… | | | | | | | | | | |")
                continue
            kept = " (kept by auto)" if auto["sky_model"] == model else ""
            print(_row(name, model + kept, r, auto["models"].get(model, {}).get("residual")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
