"""The main job end to end at a tiny resolution (sample_scenes/main_job.py).

One run (module-scoped fixture, a subprocess under a timeout: bpy work runs
in child processes of the job) and checks on what it wrote:

- the CG temple moves towards the airlight as T grows (mean distance to the
  per-pixel airlight of Eq. 4 strictly decreasing over T = 2.10, 2.94, 4.36);
- background pixels (render alpha 0) are the background photo, untouched;
- the estimated T of each generated sky is within issue 2's accuracy for
  skies with 15-35 % cloud cover (|dT| <= 0.3; the generated skies have ~20 %);
- the Figure 1 panel, diagnostics and summary exist and agree.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
JOB = REPO / "sample_scenes" / "main_job.py"
TIMEOUT_S = 240

CLOUDY_SKY_TOLERANCE = 0.3
"""Issue 2: procedural clouds over 15-35 % of the sky -> |dT| <= 0.3."""


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    cmd = [
        sys.executable,
        str(JOB),
        "--out",
        str(out),
        "--resolution",
        "192",
        "108",
        "--samples",
        "4",
        "--sky-size",
        "512",
        "--skip-real",
        "--json",
    ]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, cwd=str(REPO))
    except subprocess.TimeoutExpired:
        pytest.fail(f"main job did not finish in {TIMEOUT_S} s")
    assert p.returncode == 0, f"main job failed ({p.returncode}): {p.stderr[-2000:]}"
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    return out, summary, p


def _passes(summary):
    from core.io import exr_layer_rgba, read_exr_channels

    rgb, alpha, _ = exr_layer_rgba(read_exr_channels(summary["passes"]))
    assert alpha is not None, "the render has no alpha"
    return rgb, alpha


def test_outputs_exist(demo):
    out, s, p = demo
    assert (out / "figure1.png").is_file() and (out / "summary.json").is_file()
    assert len(s["composites"]) == 3
    for c in s["composites"]:
        assert Path(c["exr"]).is_file() and Path(c["png"]).is_file()
    for e in s["estimates"]:
        assert Path(e["diagnostics"]).is_file(), e["diagnostics"]
    assert "%" in p.stderr, "no progress bar on stderr"
    # rendered once and composited at every T by the extension's pipeline (addon/batch.py):
    # Blender's log shows the passes saved once (one Cycles render) and one composite saved per T
    # (the "Saved:" lines read the same on 4.2-5.3; 5.3 no longer logs Cycles' sample progress)
    assert all(c["by"].startswith("addon/batch.py") for c in s["composites"])
    import re

    log = (out / "cache" / "render.log").read_text(errors="replace")
    # (the batch script writes atomically: Blender saves "<name>.kasumi-partial-<pid>.exr", then it is renamed)
    assert len(re.findall(r"Saved: '[^']*passes(\.kasumi-partial-\d+)?\.exr'", log)) == 1, (
        "Cycles rendered more than once"
    )
    assert len(re.findall(r"Saved: '[^']*composite_T[^']*\.exr'", log)) == 3
    assert set(s["stage_seconds"]) >= {"scene", "skies", "background", "estimate", "render", "composite", "figure"}
    import cv2

    panel = cv2.imread(str(out / "figure1.png"))
    assert panel is not None and panel.shape[1] > 3 * panel.shape[0] / 2


def test_estimates_within_issue_accuracy(demo):
    _, s, _ = demo
    trues = sorted(e["true_turbidity"] for e in s["estimates"] if e["figure"])
    assert trues == [2.10, 2.94, 4.36]
    for e in s["estimates"]:
        assert abs(e["turbidity"] - e["true_turbidity"]) <= CLOUDY_SKY_TOLERANCE, e


def test_temple_moves_towards_airlight(demo):
    from core.compositing import CameraView, airlight_map
    from core.io.images import read_image

    out, s, _ = demo
    _, alpha = _passes(s)
    covered = alpha > 0.999
    assert covered.sum() >= 50, "the temple covers too few pixels to measure"
    view = CameraView.from_json(Path(s["passes"]).parent / "camera_view.json")
    bg = read_image(s["background"]).rgb

    def airlight(t):
        planes, _ = airlight_map(view, t, source="background", background=bg)
        return np.dstack(planes).astype(np.float64) if isinstance(planes, list) else np.broadcast_to(planes, bg.shape)

    comps = sorted(s["composites"], key=lambda c: c["turbidity"])
    dists = []
    for c in comps:
        img = read_image(c["exr"]).rgb
        dists.append(float(np.linalg.norm(img[covered] - airlight(c["turbidity"])[covered], axis=-1).mean()))
    plain = read_image(str(out / "no_aerial_perspective.exr")).rgb
    d0 = float(np.linalg.norm(plain[covered] - airlight(comps[0]["turbidity"])[covered], axis=-1).mean())
    assert d0 > dists[0] > dists[1] > dists[2], (d0, dists)


def test_background_untouched(demo):
    from core.io.images import read_image

    out, s, _ = demo
    rgb, alpha = _passes(s)
    # where the render adds nothing: no coverage and no light (the denoiser leaves a little light at alpha 0
    # beside the temple, which is added like any premultiplied light, as Blender's Alpha Over adds it)
    empty = (alpha <= 0.0) & (np.abs(rgb).max(axis=-1) <= 1e-6)
    assert empty.sum() > 0.5 * alpha.size
    bg = read_image(s["background"]).rgb
    for c in s["composites"] + [{"exr": str(out / "no_aerial_perspective.exr")}]:
        img = read_image(c["exr"]).rgb
        assert img.shape == bg.shape
        err = np.abs(img[empty] - bg[empty]).max()
        assert err <= 1e-3, (c["exr"], err)


def test_scene_matches_the_paper_view(demo):
    """h0 = 40 m, about 3500 m to the temple, a ~30 m pagoda, the sun from NREL SPA
    at Asuka, and a telephoto framing where the temple fills 1/3-1/2 of the width."""
    from core.sun.position import solar_position

    _, s, _ = demo
    sc = s["scene"]
    assert sc["observer_height_m"] == 40.0 and sc["camera_location_m"][2] == 40.0
    assert abs(sc["distance_m"] - 3500.0) < 1.0
    assert 28.0 <= sc["heights_m"]["pagoda_top"] <= 34.0
    sun = solar_position(sc["time"], 34.4714, 135.8200, elevation_m=110.0)
    assert abs(sc["sun_zenith_deg"] - sun.zenith_deg) < 1e-3 and abs(sc["sun_azimuth_deg"] - sun.azimuth_deg) < 1e-3
    _, alpha = _passes(s)
    xs = np.nonzero((alpha > 0.5).any(axis=0))[0]
    assert 0.30 <= (xs.max() - xs.min() + 1) / alpha.shape[1] <= 0.55
    ys = np.nonzero((alpha > 0.5).any(axis=1))[0]
    assert ys.min() > 0.2 * alpha.shape[0], "no room for hills and sky above the temple"


def test_lighting_pair(demo):
    """Stage 8: the same temple lit by the studio rig and by Match the Lighting (addon/batch.py
    --match-lighting): a lamp and a Preetham sky replace the rig, and the lit temple takes the warm color
    of the transmitted sun (the rig's lamp and grey world are white)."""
    from core.io.images import read_image

    out, s, _ = demo
    light = s["lighting"]
    assert Path(light["png"]).is_file()
    assert light["studio"]["lighting"] is None  # the rig as it is
    assert "Kasumi Sky" in light["matched"]["lighting"] and "Sun" in light["matched"]["lighting"]
    plate = read_image(str(out / "background.png")).rgb
    ratios = {}
    for k in ("studio", "matched"):
        img = read_image(light[k]["output"]).rgb
        import cv2

        bg = cv2.resize(plate, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_AREA)
        temple = np.abs(img - bg).sum(axis=2) > 0.02  # where the CG is (the rest is the plate)
        assert temple.sum() > 20, k
        ratios[k] = float(img[temple, 0].mean() / img[temple, 2].mean())
    assert ratios["matched"] > ratios["studio"] + 0.02, ratios
