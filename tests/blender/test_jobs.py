"""Long work in the sidebar shows progress and can be cancelled (issue 18), on every supported Blender:

- Set Up above 2K (a 2560x1440 render, airlight from a PNG plate) and Match the Lighting run as stepped jobs on
  Blender's main thread: through the job API, a cancel after the first step ends the job with no result and
  leaves every data-block and setting as it was; the operator's modal half (a timer tick, then Esc) reports
  the cancel and ends the progress bar; stepped to the end, the same job does its work;
- every progress bar goes through one function (``addon.sky.jobs.progress_bar``): the operators' execute
  path begins it, updates it with growing fractions and ends it.

(Estimate Turbidity's cancel is in test_sidebar.py, the sky sequence's in test_sequence.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, run_check


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    import cv2

    w, h = 2560, 1440
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    sky = np.stack([0.35 + 0.2 * yy / h, 0.5 + 0.15 * yy / h, 0.85 - 0.1 * xx / w], axis=-1)
    ground = np.stack([0.3 + 0.05 * xx / w, 0.28 + 0.0 * xx, 0.2 + 0.0 * xx], axis=-1)
    img = np.where((yy > 0.55 * h)[..., None], ground, sky)
    path = tmp_path_factory.mktemp("jobs") / "plate.png"
    cv2.imwrite(str(path), np.round(np.clip(img[..., ::-1], 0, 1) * 255).astype(np.uint8))
    return path


def _check_cancelled(r, report):
    assert r["first"]["fraction"] > 0.0 and not r["first"]["done"], r["first"]
    assert r["done"] and r["cancelled"] and r["result"] is None and r["error"] is None, r
    assert r["unchanged"], "a cancel after the first step changes nothing"
    assert r["modal"] == [["RUNNING_MODAL"], ["CANCELLED"]], r["modal"]
    assert r["reports"] == [[["WARNING"], report]]
    assert r["wm_calls"][-2:] == ["timer removed", "end"], r["wm_calls"]
    assert r["unchanged_after_esc"]


def _check_progress(recorded):
    ret, stages, fractions = recorded
    assert ret == ["FINISHED"]
    assert stages[0] == "begin" and stages[-1] == "end" and stages.count("update") >= 2, stages
    assert fractions == sorted(fractions) and fractions[0] > 0.0 and fractions[-1] < 1.0, fractions


@pytest.mark.parametrize("python", INTERPRETERS)
def test_set_up_and_match_lighting_show_progress_and_cancel(python, plate):
    r = run_check(python, "long_work_jobs", {"width": 2560, "height": 1440, "background": str(plate)}, timeout=300)
    _check_cancelled(r["setup"], "set-up cancelled; nothing changed")
    _check_cancelled(r["lighting"], "match the lighting cancelled; nothing changed")
    for run in (r["setup_run"], r["lighting_run"]):
        assert run["done"] and run["error"] is None and run["changed"], run
        assert len(run["fractions"]) >= 2 and run["fractions"] == sorted(run["fractions"]), run
    assert {"changes", "warnings", "left", "mode"} <= set(r["setup_run"]["result_keys"])
    assert {"changes", "notes", "summary"} <= set(r["lighting_run"]["result_keys"])
    _check_progress(r["setup_op"])
    _check_progress(r["lighting_op"])
