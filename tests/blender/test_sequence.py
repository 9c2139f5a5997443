"""Sky sequences in Blender (4.2, 4.5, 5.0, 5.3): *Estimate Sky Sequence* and ``addon/batch.py --sky PATTERN``.

The sequence is tests/sequence_skies.py's: 10 all-sky JPEGs with EXIF times, T ramping 2 -> 4 with the sun
moving, photo 4 overcast (the estimator refuses it) and photo 7 rendered at T = 7 (an outlier). The operator
must key all 10 frames within the estimator's accuracy (the same values the core computes), bridge and mark
photos 4 and 7, replace its own keys on a second run and change nothing when every photo is refused; the
batch script renders frames through the keyed T and reports each frame's T, sigma and photo.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, ROOT, run_check

pytestmark = pytest.mark.bpy

ACCURACY = 0.05
"""The estimator's accuracy on 8-bit JPEG skies at T <= 4 (README); tests/test_estimate_sequence.py measures
0.005 on these photos."""

BPY45 = INTERPRETERS[0]
BPY53 = next(p for p in INTERPRETERS if p.id == "bpy53")


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    """The photos, their truth, an all-refused sequence, and the core's own result for the same options."""
    from sequence_skies import LAT, LON, UTC_OFFSET_H, make_sequence

    from core.estimation import EstimateOptions
    from core.sequence import SequenceOptions, estimate_sequence

    d = tmp_path_factory.mktemp("blender_sequence")
    truth = make_sequence(d / "sky", n=10, size=256, refused=(3,), wrong=(6,), wrong_T=7.0)
    make_sequence(d / "grey", n=3, size=96, refused=(0, 1, 2), wrong=())
    core = estimate_sequence(
        d / "sky" / "sky_####.jpg",
        EstimateOptions(latitude=LAT, longitude=LON),
        SequenceOptions(utc_offset_h=UTC_OFFSET_H),
    )
    # the operator passes what the sidebar stores: Blender float properties are float32 (35.68 is
    # 35.6800003...), and the T of these photos moves by up to 3e-5 with that place (the batch
    # script takes the command line's values, as the core above)
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    sidebar = estimate_sequence(
        d / "sky" / "sky_####.jpg",
        EstimateOptions(latitude=f32(LAT), longitude=f32(LON)),
        SequenceOptions(utc_offset_h=f32(UTC_OFFSET_H)),
    )
    return {
        "pattern": str(d / "sky" / "sky_####.jpg"),
        "grey": str(d / "grey"),
        "truth": truth,
        "one_photo": str(d / "sky" / "sky_0005.jpg"),
        "lat": LAT,
        "lon": LON,
        "utc_offset_h": UTC_OFFSET_H,
        "core": {f.frame: f for f in core.frames},
        "sidebar": {f.frame: f for f in sidebar.frames},
    }


def _args(seq, tmp_path):
    return {k: seq[k] for k in ("pattern", "grey", "one_photo", "lat", "lon", "utc_offset_h")} | {
        "cache": str(tmp_path)
    }


def _check_keys(keys, seq):
    by_frame = {int(round(k["frame"])): k for k in keys}
    for i, t in enumerate(seq["truth"]):
        k, core = by_frame[i + 1], seq["sidebar"][i + 1]
        assert abs(k["value"] - t["turbidity"]) <= ACCURACY, (i + 1, k["value"], t["turbidity"])
        assert k["value"] == pytest.approx(core.smoothed, abs=1e-5), "the key is the core's smoothed T"
        assert k["type"] == ("BREAKDOWN" if i in (3, 6) else "KEYFRAME"), (i + 1, k["type"])
        assert k["interpolation"] == "LINEAR"
    err = max(abs(by_frame[i + 1]["value"] - t["turbidity"]) for i, t in enumerate(seq["truth"]))
    return err


@pytest.mark.parametrize("python", INTERPRETERS)
def test_operator_keys_the_sequence_and_marks_the_bridged_photos(python, sequence, tmp_path):
    r = run_check(python, "sequence_operator", _args(sequence, tmp_path), timeout=240)
    assert r["ret"] == ["FINISHED"] and r["owner"] == "kasumi.turbidity"
    keys = r["keys"]
    assert [int(round(k["frame"])) for k in keys] == list(range(1, 11)) + [40], "old keys in range replaced"
    err = _check_keys([k for k in keys if k["frame"] <= 10], sequence)
    print(f"\nBlender {'.'.join(map(str, r['version']))}: 10 keys, max |key - true T| = {err:.4f}")
    assert r["evaluated"] == pytest.approx([k["value"] for k in keys[:10]], abs=1e-6), "T per frame is the key"
    names = dict((int(f), n) for f, n in r["markers"])
    assert names[2] == "My marker", "the artist's markers stay"
    assert names[4].startswith("Kasumi refused: the sky is nearly uniform") and names[7].startswith("Kasumi outlier")
    assert len(r["markers"]) == 3
    assert "1 refused and 1 outlier bridged" in r["status"] and os.path.isfile(r["diagnostics"])
    assert r["ret2"] == ["FINISHED"] and r["keys2"] == keys and r["markers2"] == r["markers"], "a rerun replaces"
    assert r["failed"] and "refused every photo" in r["failed"] and "Traceback" not in r["failed"]
    assert r["keys3"] == keys, "a refused sequence changes nothing"
    assert r["ret4"] == ["FINISHED"], "a picked photo of a numbered sequence stands for its pattern"


@pytest.mark.parametrize("python", INTERPRETERS)
def test_sequence_job_cancels_between_photos(python, sequence, tmp_path):
    """Through the job API (issue 18): a cancel after the first photo stops the sequence, the operator's modal
    half reports it and nothing is keyed; the execute path shows the progress bar photo by photo."""
    r = run_check(python, "sequence_cancel", _args(sequence, tmp_path), timeout=240)
    assert 0.0 < r["fraction"] < 1.0, r["fraction"]
    assert r["rets"][-1] == ["CANCELLED"] and r["reports"] == [
        [["WARNING"], "sequence estimate cancelled; nothing changed"]
    ]
    assert r["result"] is None and r["error"] is None and r["keyed"] == []
    assert r["wm_calls"][-2:] == ["timer removed", "end"], r["wm_calls"]
    assert r["op"] == ["FINISHED"] and r["stages"][0] == "begin" and r["stages"][-1] == "end"
    assert len(r["fractions"]) >= 5 and r["fractions"] == sorted(r["fractions"]), r["fractions"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_operator_keys_the_socket_the_artist_animates(python, sequence, tmp_path):
    r = run_check(python, "sequence_socket", _args(sequence, tmp_path), timeout=240)
    assert r["ret"] == ["FINISHED"]
    assert r["owner"].endswith("default_value") and "inputs[3]" in r["owner"], r["owner"]
    assert r["scene_keys"] == [], "T lives in one place: nothing keyed on scene.kasumi.turbidity"
    assert [int(round(k["frame"])) for k in r["keys"]] == list(range(1, 11)) + [50]
    _check_keys(r["keys"][:10], sequence)


@pytest.fixture(scope="module")
def blend(tmp_path_factory):
    from core.io import write_exr

    d = tmp_path_factory.mktemp("sequence_blend")
    args = {"blend": str(d / "scene.blend"), "blend_nocam": str(d / "nocam.blend")}
    run_check(sys.executable, "save_scene", args)
    write_exr(d / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    return {**args, "bg": str(d / "bg.exr"), "dir": d}


def _batch(python, *args, timeout=300):
    proc = subprocess.run(
        [python, str(ROOT / "addon" / "batch.py"), *map(str, args)],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc, [json.loads(ln) for ln in proc.stdout.splitlines() if ln.strip()]


@pytest.mark.parametrize("python", [BPY45, BPY53])
def test_batch_renders_each_frame_at_its_keyed_turbidity(python, sequence, blend, tmp_path):
    python = python.values[0] if hasattr(python, "values") else python
    if not python:
        pytest.skip("no interpreter")
    common = [
        "--blend",
        blend["blend"],
        "--sky",
        sequence["pattern"],
        "--background",
        blend["bg"],
        "--airlight-from",
        "color",
        "--airlight-color",
        "0.6",
        "0.65",
        "0.8",
        "--lat",
        sequence["lat"],
        "--lon",
        sequence["lon"],
        "--utc-offset",
        sequence["utc_offset_h"],
    ]
    out = tmp_path / "out" / "shot_####.exr"
    proc, lines = _batch(python, *common, "--output", out, "--frames", "3-5")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert [ln["frame"] for ln in lines] == [3, 4, 5]
    for ln in lines:
        core = sequence["core"][ln["frame"]]
        assert ln["turbidity"] == pytest.approx(core.smoothed, abs=1e-5)
        assert ln["turbidity_sigma"] == pytest.approx(core.smoothed_sigma, abs=1e-9)
        assert abs(ln["turbidity"] - sequence["truth"][ln["frame"] - 1]["turbidity"]) <= ACCURACY
        assert ln["sky_file"] == f"sky_{ln['frame']:04d}.jpg" and os.path.isfile(ln["output"])
    assert [ln["sky_status"] for ln in lines] == ["ok", "refused", "ok"] and lines[1]["bridged"]
    assert lines[1]["turbidity_raw"] is None and lines[0]["turbidity_raw"] == pytest.approx(
        sequence["core"][3].turbidity
    )
    print(
        f"\nbatch: frames 3-5 rendered at T {[round(ln['turbidity'], 4) for ln in lines]}, "
        f"estimate {lines[0]['estimate_seconds']:.1f} s"
    )
    refusals = [
        (["--frames", "9-12"], "frame(s) 11-12 lie outside the sky sequence's frames 1-10"),
        (["--frames", "1", "--turbidity", "3"], "--turbidity and a sky sequence exclude each other"),
        (["--frames", "1", "--time", "2024-05-03T09:00:00+09:00"], "--time is one photo's"),
    ]
    for extra, text in refusals:
        bad = tmp_path / "bad" / "shot_####.exr"
        proc, lines = _batch(python, *common, "--output", bad, *extra)
        errs = [ln for ln in proc.stderr.splitlines() if ln.startswith("kasumi")]
        assert proc.returncode == 2 and lines == [] and len(errs) == 1 and text in errs[0], (extra, proc.stderr[-2000:])
        assert not (tmp_path / "bad").exists() or not any(f.endswith(".exr") for f in os.listdir(tmp_path / "bad"))
    proc, _ = _batch(
        python,
        "--blend",
        blend["blend"],
        "--sky",
        sequence["one_photo"],
        "--background",
        blend["bg"],
        "--output",
        tmp_path / "x.exr",
        "--map-by",
        "time",
    )
    assert proc.returncode == 2 and "--map-by is for a sky sequence" in proc.stderr
