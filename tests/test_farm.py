"""Kasumi on the farm (issue 19): ``estimate-sequence --workers/--frame-dir`` and the OpenJD job bundle, run for real.

The sky sequences are tests/sequence_skies.py's (all-sky JPEGs with EXIF times; photo 2 overcast, which the
estimator refuses and the curve bridges); the scene is tests/blender's test scene. The whole job runs with
``openjd run BUNDLE/template.yaml --step Render --run-dependencies`` (openjd-cli from the ``kasumi[farm]``
extra) with this interpreter's pip bpy as the workers' Blender and the extension zip built from this tree;
its frames must equal ``addon/batch.py``'s with the same options (the batch estimates and smooths the
sequence itself).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.core_cli import run_core

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
OPENJD = Path(PY).with_name("openjd")
LAT, LON, OFFSET = "35.68", "139.77", "9"
GEO = ["--lat", LAT, "--lon", LON, "--utc-offset", OFFSET]
LINE = "blender5" if sys.version_info >= (3, 13) else "blender4"
"""The extension zip's line for this interpreter's bpy (Python 3.13: Blender 5.1+)."""
AIR = ["--airlight-from", "color", "--airlight-color", "0.6", "0.65", "0.8"]


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _kasumi(*args, timeout=300, env=None):
    return subprocess.run(
        [PY, "-m", "core", *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env or _env()
    )


def _sequence(folder, n, size=96, refused=(1,)):
    sys.path.insert(0, str(ROOT / "tests"))
    from sequence_skies import make_sequence

    make_sequence(folder, n=n, size=size, refused=refused, wrong=())
    return str(Path(folder) / "sky_####.jpg")


def _frames_of(result: dict) -> list:
    return [{k: v for k, v in f.items() if k != "seconds"} for f in result["frames"]]


# ----------------------------------------------------------- estimate-sequence
def test_workers_give_the_same_values_bit_for_bit(tmp_path):
    pattern = _sequence(tmp_path / "sky", 4)
    runs = {}
    for w in (1, 2):
        p = _kasumi("estimate-sequence", pattern, *GEO, "--json", "--workers", w)
        assert p.returncode == 0, p.stderr
        runs[w] = json.loads(p.stdout)
    assert _frames_of(runs[1]) == _frames_of(runs[2]), "--workers 2 differs from --workers 1"
    assert [f["file"] for f in runs[2]["frames"]] == [f"sky_{i:04d}.jpg" for i in range(1, 5)], "order kept"
    assert runs[1]["counts"] == {"ok": 3, "outlier": 0, "refused": 1, "skipped": 0}
    from core.estimation import EstimateOptions
    from core.sequence import SequenceOptions, estimate_sequence

    inproc = estimate_sequence(
        pattern, EstimateOptions(latitude=35.68, longitude=139.77), SequenceOptions(utc_offset_h=9)
    )
    assert [f.smoothed for f in inproc.frames] == [f["smoothed"] for f in runs[2]["frames"]], "the API's own values"
    bad = _kasumi("estimate-sequence", pattern, "--workers", "0")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--workers 0" in bad.stderr


def test_cancel_keeps_finished_photos_and_a_rerun_resumes(tmp_path):
    from core.estimation import EstimateOptions
    from core.sequence import SequenceCancelled, SequenceOptions, estimate_sequence

    pattern = _sequence(tmp_path / "sky", 4)
    opts, seq = EstimateOptions(latitude=35.68, longitude=139.77), SequenceOptions(utc_offset_h=9)
    rec = tmp_path / "records"
    seen = []
    with pytest.raises(SequenceCancelled):
        estimate_sequence(pattern, opts, seq, workers=1, frame_dir=rec, progress=lambda f, m: seen.append(m),
                          cancel=lambda: len(seen) >= 2)  # fmt: skip
    assert sorted(os.listdir(rec)) == ["sky_0001.jpg.json", "sky_0002.jpg.json"], "finished photos kept, whole"
    (rec / ".sky_0003.jpg.json.kasumi-tmp-99999").write_text('{"half')  # what a killed writer leaves
    (rec / "sky_0002.jpg.json").write_text('{"status": "ok", "turb')  # a damaged record is estimated again
    before = (rec / "sky_0001.jpg.json").stat().st_mtime_ns
    seen.clear()
    resumed = estimate_sequence(pattern, opts, seq, workers=1, frame_dir=rec, progress=lambda f, m: seen.append(m))
    assert (rec / "sky_0001.jpg.json").stat().st_mtime_ns == before, "a valid record is not estimated again"
    assert len(seen) == 3 and seen[0].startswith("photo 2/4"), seen
    assert sorted(os.listdir(rec)) == [f"sky_{i:04d}.jpg.json" for i in range(1, 5)], "no temporary file left"
    fresh = estimate_sequence(pattern, opts, seq, workers=1)
    assert [f.smoothed for f in resumed.frames] == [f.smoothed for f in fresh.frames]
    fp = json.loads((rec / "sky_0001.jpg.json").read_text())["fingerprint"]
    other = estimate_sequence(pattern, EstimateOptions(latitude=35.68, longitude=139.77, seed=7), seq, frame_dir=rec)
    assert json.loads((rec / "sky_0001.jpg.json").read_text())["fingerprint"] != fp, "another option estimates again"
    assert other.frames[0].turbidity != resumed.frames[0].turbidity


@contextlib.contextmanager
def _ctrl_c_caught():
    """Ctrl-C caught in this process while the CLI starts, so the CLI gets the default disposition (exec
    resets a caught signal), as in a terminal: a pytest started in the background (``cmd &``) has Ctrl-C
    ignored, and an ignored signal stays ignored across exec (Python keeps an inherited SIG_IGN)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupted_run(folder, n):
    """``(args, returncode, stdout, stderr)`` of ``estimate-sequence --workers 2`` on ``n`` photos, stopped
    (SIGSTOP) as soon as its first record is there, sent Ctrl-C and continued; returncode 0 when it had
    finished all ``n`` before it was stopped."""
    pattern = _sequence(folder / "sky", n, size=160)
    rec = folder / "records"
    args = [PY, "-m", "core", "estimate-sequence", pattern, *GEO, "--json", "--workers", "2", "--frame-dir", str(rec)]
    with _ctrl_c_caught():
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    t0 = time.monotonic()
    while not (rec.is_dir() and any(f.endswith(".json") for f in os.listdir(rec))) and time.monotonic() - t0 < 120:
        time.sleep(0.01)
    proc.send_signal(signal.SIGSTOP)  # the CLI waits here while Ctrl-C is queued: no race with its last photos
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGCONT)
    out, err = proc.communicate(timeout=120)
    return args, proc.returncode, out, err


def test_ctrl_c_exits_130_and_the_rerun_resumes(tmp_path):
    for photos in (8, 12, 16):  # more photos where a loaded machine let the run finish before it was stopped
        rec = tmp_path / str(photos) / "records"
        args, rc, out, err = _interrupted_run(tmp_path / str(photos), photos)
        if rc != 0:
            break
    assert rc == 130 and out == "" and err.strip() == "kasumi: interrupted", (rc, err)
    kept = sorted(os.listdir(rec))
    assert kept and all(n.endswith(".json") and not n.startswith(".") for n in kept), kept
    for n in kept:
        json.loads((rec / n).read_text())  # complete JSON
    again = subprocess.run(args, capture_output=True, text=True, env=_env(), timeout=300)
    assert again.returncode == 0, again.stderr
    whole = _kasumi("estimate-sequence", args[4], *GEO, "--json", "--workers", "1")
    assert _frames_of(json.loads(again.stdout)) == _frames_of(json.loads(whole.stdout))


# ------------------------------------------------------------------ the bundle
@pytest.mark.single_line
def test_yaml_text_reads_back_with_pyyaml():
    yaml = pytest.importorskip("yaml")
    from core.farm.bundle import job_template
    from core.farm.yamltext import dump

    data = {"a": [[1, [2.5]], {"b": [{"c": None}]}], "s": "x: #y\n  z\n", "t": 'é\t"q"', "e": [], "f": {}, "n": -3}
    assert yaml.safe_load(dump(data)) == data
    from core.farm.bundle import JobSpec

    spec = JobSpec("j", "/b.blend", "/bg.png", "/out", "f_####.png", "1-3", "blender", "blender", "/k.zip")
    assert yaml.safe_load(dump(job_template(spec))) == job_template(spec)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    from core.io.outputs import write_exr

    d = tmp_path_factory.mktemp("farm_scene")
    proc = subprocess.run(
        [PY, str(ROOT / "tests" / "blender" / "bpy_checks.py"), "save_scene",
         json.dumps({"blend": str(d / "scene.blend"), "blend_nocam": str(d / "nocam.blend")})],
        capture_output=True, text=True, timeout=300, env=_env(), cwd=str(ROOT),
    )  # fmt: skip
    if proc.returncode != 0:
        pytest.skip(f"no pip bpy here to save the test scene: {proc.stderr[-300:]}")
    write_exr(d / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    return {"blend": str(d / "scene.blend"), "bg": str(d / "bg.exr"), "dir": d}


@pytest.fixture(scope="module")
def extension_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("farm_zip")
    proc = subprocess.run(
        [PY, str(ROOT / "tools" / "build_extension.py"), "--platform", "linux-x64", "--line", LINE,
         "--output-dir", str(out), "--json"],
        capture_output=True, text=True, timeout=1200, cwd=str(ROOT),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])["zip"]


def _bundle(out_dir, scene, sky, output, *extra, zip_path):
    """``kasumi farm bundle``, in this process (it only writes the bundle's files)."""
    return run_core(["farm", "bundle", out_dir, "--blend", scene["blend"], *(["--sky", sky] if sky else []),
                     "--background", scene["bg"], "--output", output, "--blender", PY, "--extension-zip", zip_path,
                     *extra])  # fmt: skip


def _openjd(*args, timeout=900):
    return subprocess.run([str(OPENJD), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=_env())


def _run_job(bundle, *extra, timeout=900):
    b = Path(bundle)
    return _openjd("run", b / "template.yaml", "--step", "Render", "--run-dependencies", "--job-param",
                   f"file://{b / 'openjd_params.yaml'}", *extra, timeout=timeout)  # fmt: skip


@pytest.mark.single_line
def test_bad_options_are_refused_before_anything_is_written(tmp_path, scene):
    pattern = _sequence(tmp_path / "sky", 3)
    out = str(tmp_path / "out" / "shot_####.png")
    zip_path = str(tmp_path / "k.zip")
    Path(zip_path).write_bytes(b"PK")
    cases = [
        ([pattern, out, "--frames", "2-5", *GEO], "frame(s) 4-5 lie outside the sky sequence's frames 1-3"),
        ([pattern, out, "--frames", "1", "--turbidity", "3"], "--turbidity and a sky sequence exclude each other"),
        ([pattern, str(tmp_path / "x.gif"), "--frames", "1"], "unsupported type '.gif'"),
        ([None, out, "--frames", "1", "--map-by", "time", "--turbidity", "3"], "--map-by is for a sky sequence"),
        ([pattern, out, "--frames", "3-1"], "the range ends before it starts"),
        ([pattern, out, "--frames", "1", "--fov", "5"], "--fov 5: expected a value in [10, 360] degrees"),
        ([pattern, out, "--frames", "1", *GEO, "--time", "2024-05-03T09:00:00+09:00"], "--time is one photo's"),
        ([None, out, "--frames", "1", "--turbidity", "3", "--blender-version", "four"], "--blender-version 'four'"),
    ]
    for (sky, output, *extra), text in cases:
        p = _bundle(tmp_path / "b", scene, sky, output, *extra, zip_path=zip_path)
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and text in p.stderr, (extra, p.stderr)
        assert "Traceback" not in p.stderr and not (tmp_path / "b").exists() and not (tmp_path / "out").exists()


@pytest.mark.single_line
def test_every_template_passes_openjd_check(tmp_path, scene):
    if not OPENJD.exists():
        pytest.skip("openjd-cli is not installed (pip install 'kasumi[farm]'; ./dev.sh setup installs it)")
    pattern = _sequence(tmp_path / "sky", 3)
    zip_path = str(tmp_path / "k.zip")
    Path(zip_path).write_bytes(b"PK")
    jobs = {
        "sequence": (pattern, ["--frames", "1-3", *GEO, "--chunk", "2", "--sky-chunk", "2", *AIR]),
        "folder": (str(tmp_path / "sky"), ["--frames", "1-3"]),
        "photo": (
            str(tmp_path / "sky" / "sky_0001.jpg"),
            ["--frames", "1-2", "--sun-zenith", "40", "--sun-azimuth", "90"],
        ),
        "geo": (
            str(tmp_path / "sky" / "sky_0001.jpg"),
            ["--frames", "1", *GEO[:4], "--time", "2024-05-03T09:00+09:00"],
        ),
        "turbidity": (None, ["--frames", "1", "--turbidity", "3.5", *AIR]),
        "world": (None, ["--frames", "1-4", "--sky-from", "world", "--chunk", "3"]),
        "elsewhere": (
            None,
            ["--frames", "1", "--turbidity", "3", "--blender", "/opt/blender-4.5/blender", "--blender-version", "4.5"],
        ),
    }
    for name, (sky, extra) in jobs.items():
        b = tmp_path / name
        p = _bundle(b, scene, sky, str(tmp_path / name / "o_####.png"), *extra, zip_path=zip_path)
        assert p.returncode == 0, (name, p.stderr)
        assert sorted(os.listdir(b)) == ["asset_references.yaml", "openjd_params.yaml", "parameter_values.yaml",
                                         "template.yaml"]  # fmt: skip
        c = _openjd("check", b / "template.yaml")
        assert c.returncode == 0 and "passes validation" in c.stdout, (name, c.stdout, c.stderr)
        k = _kasumi("farm", "check", b, "--json")
        assert k.returncode == 0, (name, k.stderr)
        steps = json.loads(k.stdout)["steps"]
        assert steps == (["Estimate sky", "Smooth", "Render"] if name in ("sequence", "folder") else ["Render"])
    import yaml

    elsewhere = yaml.safe_load((tmp_path / "elsewhere" / "openjd_params.yaml").read_text())
    assert elsewhere["BlenderExecutable"] == "/opt/blender-4.5/blender" and elsewhere["BlenderKind"] == "blender"

    refs = yaml.safe_load((tmp_path / "sequence" / "asset_references.yaml").read_text())["assetReferences"]
    assert refs["inputs"]["directories"] == [str(tmp_path / "sky")] and zip_path in refs["inputs"]["filenames"]
    values = yaml.safe_load((tmp_path / "sequence" / "parameter_values.yaml").read_text())["parameterValues"]
    plain = yaml.safe_load((tmp_path / "sequence" / "openjd_params.yaml").read_text())
    assert {v["name"]: v["value"] for v in values} == plain and plain["SkyPhotos"] == "1-3"
    template = yaml.safe_load((tmp_path / "sequence" / "template.yaml").read_text())
    kinds = {p["name"]: (p.get("objectType"), p.get("dataFlow")) for p in template["parameterDefinitions"]}
    assert kinds["BlenderFile"] == ("FILE", "IN") and kinds["OutputDir"] == ("DIRECTORY", "OUT")
    assert kinds["SkyFolder"] == ("DIRECTORY", "IN") and kinds["SkyWorkDir"] == ("DIRECTORY", "OUT")
    assert template["steps"][-1]["name"] == "Render" and template["specificationVersion"] == "jobtemplate-2023-09"


@pytest.mark.single_line
def test_farm_needs_no_openjd_but_check_says_what_to_install(tmp_path):
    block = "import sys; sys.modules['openjd'] = None; sys.modules['yaml'] = None; from core.cli.main import main; "
    h = subprocess.run([PY, "-c", block + "sys.exit(main(['farm', '--help']))"], capture_output=True, text=True,
                       env=_env(), timeout=120)  # fmt: skip
    assert h.returncode == 0 and "bundle" in h.stdout
    (tmp_path / "b").mkdir()
    c = subprocess.run([PY, "-c", block + f"sys.exit(main(['farm', 'check', {str(tmp_path / 'b')!r}]))"],
                       capture_output=True, text=True, env=_env(), timeout=120)  # fmt: skip
    assert c.returncode == 2 and "pip install 'kasumi[farm]'" in c.stderr and c.stderr.count("\n") == 1


def _descendants(pid: int) -> list:
    """Every process below ``pid`` (Linux /proc)."""
    parents = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            parents.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(d))
    out, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _read(path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, path
    return img.astype(np.float64) / (65535.0 if img.dtype == np.uint16 else 255.0)


@pytest.mark.bpy
@pytest.mark.slow
@pytest.mark.single_line  # the job's steps are Kasumi's own; the batch it equals runs on 5.3 in tests/blender
def test_the_whole_job_runs_and_equals_the_batch(tmp_path, scene, extension_zip):
    if not OPENJD.exists():
        pytest.skip("openjd-cli is not installed (pip install 'kasumi[farm]'; ./dev.sh setup installs it)")
    pattern = _sequence(tmp_path / "sky", 3, size=128)
    out = tmp_path / "out"
    p = _bundle(tmp_path / "bundle", scene, pattern, str(out / "shot_####.png"), "--frames", "1-3", *GEO, *AIR,
                "--chunk", "2", "--sky-chunk", "2", zip_path=extension_zip)  # fmt: skip
    assert p.returncode == 0, p.stderr
    r = _run_job(tmp_path / "bundle")
    assert r.returncode == 0, r.stdout[-4000:]
    ref = tmp_path / "ref"
    b = subprocess.run(
        [PY, str(ROOT / "addon" / "batch.py"), "--blend", scene["blend"], "--sky", pattern, "--background", scene["bg"],
         "--output", str(ref / "shot_####.png"), "--frames", "1-3", *GEO, *AIR],
        capture_output=True, text=True, timeout=600, env=_env(), cwd=str(ROOT),
    )  # fmt: skip
    assert b.returncode == 0, b.stderr[-3000:]
    lines = [json.loads(ln) for ln in b.stdout.splitlines()]
    curve = json.loads((out / "kasumi_sky" / "sequence.json").read_text())
    for f in (1, 2, 3):
        diff = np.abs(_read(out / f"shot_{f:04d}.png") - _read(ref / f"shot_{f:04d}.png")).mean()
        assert diff <= 1e-5, (f, diff)
        assert curve["frames"][f - 1]["smoothed"] == pytest.approx(lines[f - 1]["turbidity"], abs=1e-5)
    assert [fr["status"] for fr in curve["frames"]] == ["ok", "refused", "ok"]
    print(f"\nfarm job == batch on frames 1-3 at T {[round(ln['turbidity'], 4) for ln in lines]}")

    # a task killed midway, then the job again: no partial file, every frame complete and unchanged
    for f in (2, 3):
        (out / f"shot_{f:04d}.png").unlink()
    killed = subprocess.Popen(
        [str(OPENJD), "run", str(tmp_path / "bundle" / "template.yaml"), "--step", "Render", "--job-param",
         f"file://{tmp_path / 'bundle' / 'openjd_params.yaml'}", "--task-param", "Frame=2-3"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(), start_new_session=True,
    )  # fmt: skip
    log = ""
    t0 = time.monotonic()
    while "frame 2" not in log and killed.poll() is None and time.monotonic() - t0 < 300:
        log += killed.stdout.readline()
    time.sleep(1.0)  # into frame 3's render
    for pid in [killed.pid, *_descendants(killed.pid)]:  # openjd starts each action in a session of its own
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    killed.wait(timeout=60)
    (out / "shot_0003.kasumi-partial-99999.png").write_bytes(b"\x89PNG half")  # what a kill during a write leaves
    again = _run_job(tmp_path / "bundle")
    assert again.returncode == 0, again.stdout[-4000:]
    assert "estimated already" in again.stdout and "smoothed already" in again.stdout, "the sky steps resume"
    assert sorted(os.listdir(out)) == ["kasumi_sky", "shot_0001.png", "shot_0002.png", "shot_0003.png"]
    for f in (1, 2, 3):
        assert np.abs(_read(out / f"shot_{f:04d}.png") - _read(ref / f"shot_{f:04d}.png")).mean() <= 1e-5


@pytest.mark.bpy
@pytest.mark.single_line
def test_a_corrupt_sky_photo_fails_only_its_task(tmp_path, scene, extension_zip):
    if not OPENJD.exists():
        pytest.skip("openjd-cli is not installed (pip install 'kasumi[farm]'; ./dev.sh setup installs it)")
    sys.path.insert(0, str(ROOT / "tests"))
    import datetime as dt

    from sequence_skies import START, exif_datetime_app1

    pattern = _sequence(tmp_path / "sky", 3, size=96)
    b = tmp_path / "bundle"
    p = _bundle(b, scene, pattern, str(tmp_path / "out" / "s_####.png"), "--frames", "1-3", *GEO, "--sky-chunk", "1",
                zip_path=extension_zip)  # fmt: skip
    assert p.returncode == 0, p.stderr
    bad = tmp_path / "sky" / "sky_0002.jpg"  # damaged after the job was made (a bad upload): its time still reads
    bad.write_bytes(b"\xff\xd8" + exif_datetime_app1(START + dt.timedelta(seconds=1800)) + b"garbage" * 50)
    runs = {}
    for n in (1, 2, 3):
        runs[n] = _openjd("run", b / "template.yaml", "--step", "Estimate sky", "--job-param",
                          f"file://{b / 'openjd_params.yaml'}", "--task-param", f"Photo={n}-{n}")  # fmt: skip
    assert runs[1].returncode == 0 and runs[3].returncode == 0, (runs[1].stdout[-2000:], runs[3].stdout[-2000:])
    assert runs[2].returncode != 0
    assert (
        "kasumi farm estimate: error: " in runs[2].stdout and "sky_0002.jpg: cannot decode the JPEG" in runs[2].stdout
    )
    assert "Traceback" not in runs[2].stdout
    records = sorted(os.listdir(tmp_path / "out" / "kasumi_sky" / "frames"))
    assert records == ["sky_0001.jpg.json", "sky_0003.jpg.json"], records


OPERATOR_SCRIPT = r"""
import importlib.util, json, os, sys
import bpy
a = json.loads(sys.argv[-1])
spec = importlib.util.spec_from_file_location("kasumi_devload", os.path.join(a["root"], "addon", "devload.py"))
devload = importlib.util.module_from_spec(spec)
spec.loader.exec_module(devload)
bpy.ops.wm.open_mainfile(filepath=a["blend"], load_ui=False)
devload.load(devload.stage(a["stage"]))
sc = bpy.context.scene
st = sc.kasumi
st.sequence_path = a["pattern"]
st.background_path = a["bg"]
st.airlight_from = "color"
st.airlight_color = (0.6, 0.65, 0.8)
st.sun_mode = "GEO"
st.latitude, st.longitude, st.utc_offset_h = 35.68, 139.77, 9.0
sc.frame_start, sc.frame_end = 1, 3
sc.render.filepath = a["output"]
bpy.ops.wm.save_as_mainfile(filepath=a["copy"])
sc.frame_end = 2  # an unsaved change: the operator saves the file first
m0 = os.stat(a["copy"]).st_mtime_ns
ret = bpy.ops.kasumi.export_farm_job(directory=a["bundle"], extension_zip=a["zip"], chunk=2)
try:
    bad = bpy.ops.kasumi.export_farm_job(directory=a["bundle2"], extension_zip=a["zip"] + ".missing")
except RuntimeError as exc:  # the operator's ERROR report, in the background
    bad = str(exc).strip()
saved = os.stat(a["copy"]).st_mtime_ns > m0
print("RESULT " + json.dumps({"ret": sorted(ret), "bad": bad, "saved": saved}), flush=True)
os._exit(0)
"""


@pytest.mark.bpy
@pytest.mark.single_line
def test_export_farm_job_writes_the_same_bundle_from_blender(tmp_path, scene):
    yaml = pytest.importorskip("yaml")
    pattern = _sequence(tmp_path / "sky", 3)
    zip_path = tmp_path / "k.zip"
    zip_path.write_bytes(b"PK")
    args = {"root": str(ROOT), "blend": scene["blend"], "stage": str(tmp_path / "stage"), "pattern": pattern,
            "bg": scene["bg"], "output": str(tmp_path / "out" / "shot_####.png"), "copy": str(tmp_path / "shot.blend"),
            "bundle": str(tmp_path / "bundle"), "bundle2": str(tmp_path / "bundle2"), "zip": str(zip_path)}  # fmt: skip
    proc = subprocess.run([PY, "-c", OPERATOR_SCRIPT, json.dumps(args)], capture_output=True, text=True,
                          timeout=300, env=_env())  # fmt: skip
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stderr[-3000:]
    r = json.loads(lines[-1][7:])
    assert r["ret"] == ["FINISHED"] and r["saved"], "written, the file saved first"
    assert r["bad"].startswith("Error: --extension-zip") and r["bad"].endswith("k.zip.missing: no such file")
    assert not (tmp_path / "bundle2").exists(), "a bad option writes nothing"
    values = yaml.safe_load((tmp_path / "bundle" / "openjd_params.yaml").read_text())
    assert values["Frames"] == "1-2" and values["BlenderFile"] == str(tmp_path / "shot.blend")
    assert values["SkyFolder"] == str(tmp_path / "sky") and values["SkyPattern"] == "sky_####.jpg"
    assert values["OutputDir"] == str(tmp_path / "out") and values["OutputName"] == "shot_####.png"
    words = json.loads(values["EstimateArgs"])
    assert words[words.index("--lat") + 1] == repr(float(np.float32(35.68))), "the sidebar's own (float32) value"
    assert json.loads(values["RenderArgs"])[:2] == ["--airlight-from", "color"]
    cli = _bundle(tmp_path / "cli", scene, pattern, str(tmp_path / "out" / "shot_####.png"), "--frames", "1-2",
                  *json.loads(values["EstimateArgs"]), *json.loads(values["RenderArgs"]), "--chunk", "2",
                  zip_path=str(zip_path))  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    t_blender = yaml.safe_load((tmp_path / "bundle" / "template.yaml").read_text())
    t_cli = yaml.safe_load((tmp_path / "cli" / "template.yaml").read_text())
    assert [s["name"] for s in t_blender["steps"]] == [s["name"] for s in t_cli["steps"]]
    assert t_blender["parameterDefinitions"] == t_cli["parameterDefinitions"], "the same job, from Blender"


@pytest.mark.bpy
@pytest.mark.single_line
def test_path_mapping_rules_map_the_path_parameters(tmp_path, scene, extension_zip):
    """The bundle made on the artist's machine (/studio/...) runs where the files lie elsewhere."""
    if not OPENJD.exists():
        pytest.skip("openjd-cli is not installed (pip install 'kasumi[farm]'; ./dev.sh setup installs it)")
    yaml = pytest.importorskip("yaml")
    pattern = _sequence(tmp_path / "sky", 2, size=96)
    b = tmp_path / "bundle"
    p = _bundle(b, scene, pattern, str(tmp_path / "out" / "s_####.png"), "--frames", "1-2", *GEO, "--sky-chunk", "2",
                zip_path=extension_zip)  # fmt: skip
    assert p.returncode == 0, p.stderr
    values = yaml.safe_load((b / "openjd_params.yaml").read_text())
    studio = "/studio/shot42"
    values = {k: v.replace(str(tmp_path), studio) if isinstance(v, str) else v for k, v in values.items()}
    (b / "studio_params.json").write_text(json.dumps(values))
    rules = {"version": "pathmapping-1.0", "path_mapping_rules": [
        {"source_path_format": "POSIX", "source_path": studio, "destination_path": str(tmp_path)}]}  # fmt: skip
    (b / "rules.json").write_text(json.dumps(rules))
    params, mapping = f"file://{b / 'studio_params.json'}", f"file://{b / 'rules.json'}"
    r = _openjd("run", b / "template.yaml", "--step", "Estimate sky", "--job-param", params,
                "--path-mapping-rules", mapping)  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:]
    assert sorted(os.listdir(tmp_path / "out" / "kasumi_sky" / "frames")) == ["sky_0001.jpg.json", "sky_0002.jpg.json"]


def test_the_render_step_reads_t_between_keys_and_knows_a_whole_image(tmp_path):
    import cv2

    from core.errors import KasumiInputError
    from core.farm.steps import output_complete, parse_chunk, turbidity_at

    base = {"time": None, "time_source": "none", "status": "ok", "sigma": 0.1, "smoothed_sigma": 0.1}
    keys = [
        {**base, "path": f"/s/sky_{n}.jpg", "index": n, "frame": f, "turbidity": t, "smoothed": t}
        for n, (f, t) in enumerate([(1, 2.0), (5, 4.0)])
    ]
    curve = tmp_path / "sequence.json"
    curve.write_text(json.dumps({"source": "/s/sky_#.jpg", "frames": keys}))
    assert (
        turbidity_at(str(curve), 1) == 2.0 and turbidity_at(str(curve), 3) == 3.0 and turbidity_at(str(curve), 5) == 4.0
    )
    with pytest.raises(KasumiInputError, match="frame 6 lies outside"):
        turbidity_at(str(curve), 6)
    assert parse_chunk("-2-1") == [-2, -1, 0, 1] and parse_chunk("7") == [7]
    from core.io.outputs import write_exr

    img = np.full((8, 8, 3), 128, np.uint8)
    for ext in (".png", ".jpg", ".exr"):
        path = tmp_path / f"f{ext}"
        if ext == ".exr":
            write_exr(path, img.astype(np.float32) / 255)
        else:
            cv2.imwrite(str(path), img)
        assert output_complete(str(path)), ext
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        assert output_complete(str(path)) == (ext == ".exr"), ext  # an EXR is checked by its magic number only
    assert not output_complete(str(tmp_path / "missing.png"))
