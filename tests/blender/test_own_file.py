"""The artist's own file: saved, reopened, undone, rendered where Kasumi is absent, refused when stale.

Every render is F12 of the 64x36 test scene into a 32-bit EXR; the Blender
halves are in ``own_file_checks.py``. "Without Kasumi" is a fresh process
that never loads the add-on (factory settings, then ``open_mainfile``).
"""

from __future__ import annotations

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, LINES, run_check

SOURCES = ("background", "sky", "color")

MEAN_TOLERANCE = 1e-4
"""Mean absolute difference (RGBA) allowed between two renders of one file (the issue's bound)."""


def _rgba(path):
    from core.io import exr_layer_rgba, read_exr_channels

    rgb, alpha, _ = exr_layer_rgba(read_exr_channels(str(path)))
    return np.dstack([rgb, alpha])


def _mean_diff(a, b) -> float:
    return float(np.abs(_rgba(a) - _rgba(b)).mean())


@pytest.fixture
def plate(tmp_path):
    from core.io import write_exr

    h, w = 36, 64
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    bg = np.stack([0.2 + 0.3 * xx / w, 0.4 + 0.2 * yy / h, 0.6 - 0.2 * xx / w], axis=-1).astype(np.float32)
    write_exr(tmp_path / "plate.exr", bg)
    return tmp_path / "plate.exr"


def _args(tmp_path, plate, sky, source, **kw):
    return {"dir": str(tmp_path), "background": str(plate), "sky": sky["path"], "airlight_from": source, **kw}


def _saved_file_cases():
    """Every source on both lines (:data:`LINES`); "background" (the maps of all three kinds: View, Plate and Sky
    Reference) on every Blender too, for the drivers and packed maps that differ between versions."""
    lines = {p.id for p in LINES}
    for p in INTERPRETERS:
        for source in SOURCES if p.id in lines else ("background",):
            yield pytest.param(p.values[0], source, id=f"{p.id}-{source}", marks=p.marks)


@pytest.mark.parametrize("python, source", _saved_file_cases())
def test_saved_file_renders_the_same_reopened_and_without_kasumi(python, source, plate, synthetic_sky, tmp_path):
    r = run_check(python, "own_file_save", _args(tmp_path, plate, synthetic_sky, source))
    assert r["errors"] == [None, None], r["errors"]
    first = _rgba(r["before"])
    assert first[..., 3].mean() > 0.5 and np.isfinite(first).all()
    assert _mean_diff(r["before"], r["reopened"]) <= MEAN_TOLERANCE
    row = source == "background" and r["blender"][:2] >= [5, 1]  # per-column maps as one row (5.1+ scales them)
    expected = (
        {"View", "Plate"}
        | ({"Sky Reference"} if source != "color" else set())
        | ({"Reference Zenith"} if row else set())
    )
    sizes = {n.split(" · ")[0].removeprefix("Kasumi "): size for n, (_s, _p, size) in r["maps"].items()}
    assert set(sizes) == expected, r["maps"]
    if row:
        assert sizes["Sky Reference"] == sizes["Reference Zenith"] == [sizes["Plate"][0], 1], r["maps"]
    assert all(packed for _source, packed, _size in r["maps"].values()), r["maps"]
    assert r["text"] and "camera 'Cam'" in r["text"] and f"airlight from {source}" in r["text"], r["text"]
    assert r["reopened_paths"] == r["live_paths"]  # with Kasumi the drivers read the live settings again
    assert "kasumi.turbidity" in r["live_paths"]
    plain = run_check(python, "own_file_plain", {"dir": str(tmp_path), "blend": r["blend"]})
    assert plain["error"] is None
    assert not plain["kasumi_registered"] and not any("kasumi" in a for a in plain["addons"]), plain["addons"]
    assert all(valid for _path, _index, valid in plain["drivers"]), plain["drivers"]
    assert _mean_diff(r["before"], plain["plain"]) <= MEAN_TOLERANCE
    fresh = run_check(python, "own_file_plain", {"dir": str(tmp_path), "blend": r["blend"], "with_kasumi": True})
    assert fresh["error"] is None and fresh["kasumi_registered"]
    assert _mean_diff(r["before"], fresh["plain"]) <= MEAN_TOLERANCE


@pytest.mark.parametrize("python", INTERPRETERS)
def test_keyed_turbidity_travels_without_kasumi(python, plate, synthetic_sky, tmp_path):
    """T keyed in the sidebar (3 at frame 1, 9 at frame 20): a Blender without Kasumi follows the keys."""
    r = run_check(python, "own_file_save", _args(tmp_path, plate, synthetic_sky, "background", keyed=True))
    plain = run_check(python, "own_file_plain", {"dir": str(tmp_path), "blend": r["blend"], "frame": 20})
    assert plain["error"] is None
    f20 = str(tmp_path / "before_f20.exr")
    assert _mean_diff(r["before"], f20) > 10 * MEAN_TOLERANCE  # frames 10 and 20 differ: the test can fail
    assert _mean_diff(r["before"], plain["plain"]) <= MEAN_TOLERANCE
    assert _mean_diff(f20, str(tmp_path / "plain_f20.exr")) <= MEAN_TOLERANCE


@pytest.mark.parametrize("python", INTERPRETERS)
def test_undo_and_redo_of_setup_render_the_same(python, plate, synthetic_sky, tmp_path):
    r = run_check(python, "own_file_undo", _args(tmp_path, plate, synthetic_sky, "background"))
    assert r["errors"] == [None, None, None], r["errors"]
    assert not r["undone_setup_left"] and r["redone_setup"]
    first, again, reopened = r["renders"]
    assert _rgba(first)[..., :3].mean() > 0.2  # not the near-black render of maps built from no camera
    assert _mean_diff(first, again) <= MEAN_TOLERANCE
    assert _mean_diff(first, reopened) <= MEAN_TOLERANCE


@pytest.mark.parametrize("python", INTERPRETERS)
def test_stale_maps_are_refused_and_a_missing_photo_warns(python, plate, synthetic_sky, tmp_path):
    r = run_check(python, "own_file_refusals", _args(tmp_path, plate, synthetic_sky, "background"))
    assert r["first"] is None and r["persp_again"] is None
    for case, why in (("ortho", "is ortho"), ("no_plate", "none is set"), ("missing_moved", "not found")):
        c = r[case]
        assert c["error"] and not c["written"], (case, c)  # Blender stopped: nothing rendered with stale maps
        assert c["camera"], case  # the camera taken away for the refused render is back
        assert c["status"].startswith("Kasumi refuses to render") and why in c["status"], (case, c["status"])
        assert "made for camera 'Cam' (persp, 64x36)" in c["status"] and "\n" not in c["status"]
    kind, line = r["ortho_batch"]
    assert kind == "KasumiInputError" and "is ortho" in line
    assert r["missing"]["error"] is None and "not found" in r["missing"]["status"]
    assert _mean_diff(tmp_path / "ok.exr", tmp_path / "missing.exr") <= MEAN_TOLERANCE
    assert _mean_diff(tmp_path / "ok.exr", tmp_path / "persp_again.exr") <= MEAN_TOLERANCE
    assert r["turned"] is None and r["turned_setup"] is None
    assert _mean_diff(tmp_path / "turned.exr", tmp_path / "turned_setup.exr") <= MEAN_TOLERANCE
    assert _mean_diff(tmp_path / "ok.exr", tmp_path / "turned.exr") > 10 * MEAN_TOLERANCE  # another view
