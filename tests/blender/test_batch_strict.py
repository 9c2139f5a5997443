"""addon/batch.py as strict as the ``kasumi`` CLI (issue 9, items 3, 4, 5, 6, 9 and 10).

- the option table: every bad value is exit 2 with the CLI's own one-line message (the schema's),
  ``--sun-zenith 95`` exit 3, values the CLI takes are taken as given (``--height 5000`` is 5000 m);
- ``--camera``: every name the CLI takes and CSV files; an unknown name is the core's message;
- a full disk: exit 2, "cannot write OUT: ... (disk full?)", nothing partial left;
- two runs writing into one folder: each gets its own image, no shared cache;
- Ctrl-C: exit 130, one line, nothing partial, temp folders removed (a second Ctrl-C at once);
- outputs: an input, or a symbolic or hard link to one, is never overwritten; missing folders are made.

The table runs on Blender 4.5 (and a subset on 5.3); each rendering batch run costs 2-5 s.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, LINES, ROOT, run_check

pytestmark = pytest.mark.bpy

BPY45 = INTERPRETERS[0]
BPY53 = next(p for p in INTERPRETERS if p.id == "bpy53")
COLOR = ["--airlight-from", "color", "--airlight-color", "0.6", "0.65", "0.8"]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The test scene, another one (same size, other image), slow ones (320x180) and a background photo."""
    from core.io import write_exr

    d = tmp_path_factory.mktemp("strict_blends")
    args = {
        "blend": str(d / "scene.blend"),
        "blend_nocam": str(d / "nocam.blend"),
        "blend_other": str(d / "other.blend"),
        "blend_slow": str(d / "slow.blend"),
        "slow_samples": 50,
        "blend_slower": str(d / "slower.blend"),
        "slower_samples": 4000,
        "blend_high": str(d / "high.blend"),
    }
    run_check(sys.executable, "save_scene", args)
    write_exr(d / "bg.exr", np.full((36, 64, 3), 0.3, np.float32))
    write_exr(d / "bg320.exr", np.full((180, 320, 3), 0.3, np.float32))
    return {**args, "bg": str(d / "bg.exr"), "bg320": str(d / "bg320.exr")}


def _python(python):
    """The interpreter of a parameter (pytest applies the INTERPRETERS marks: a missing one is skipped)."""
    python = python.values[0] if hasattr(python, "values") else python
    if not python:
        pytest.skip("no interpreter")
    return python


def _batch(python, *args, env=None, timeout=300):
    proc = subprocess.run(
        [python, str(ROOT / "addon" / "batch.py"), *map(str, args)],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    return proc, [json.loads(ln) for ln in proc.stdout.splitlines() if ln.strip()]


STOPPING = "kasumi batch: Ctrl-C: stopping after the render in progress (Ctrl-C again stops at once)"
"""What the batch says at the first Ctrl-C (docs/cli.md, exit codes)."""


def _kasumi_lines(stderr: str) -> list:
    """Kasumi's own stderr lines (Blender's render log is there too)."""
    return [ln for ln in stderr.splitlines() if ln.startswith("kasumi")]


def _message(line: str) -> str:
    """The reason of ``kasumi [cmd]: error: REASON [(see ...)]``."""
    m = re.fullmatch(r"kasumi(?: \w+)?: error: (.*?)(?: \(see .*\))?", line)
    assert m, line
    return m.group(1)


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def _read_rgb(path):
    from core.io.images import read_image

    return read_image(str(path), linear=True).rgb


# ------------------------------------------------------------------ item 3: the option table
OLD_SPELLINGS = [
    "--blend",
    "--sky",
    "--background",
    "--output",
    "--turbidity",
    "--airlight-from",
    "--airlight-color",
    "--frames",
    "--scene",
    "--height",
    "--camera",
    "--cache",
    "--projection",
    "--fov",
    "--center",
    "--radius",
    "--north-offset",
    "--mirror",
    "--sun-pixel",
    "--sun-zenith",
    "--sun-azimuth",
    "--lat",
    "--lon",
    "--time",
    "--elevation",
    "--gamma",
    "--linear",
    "--samples",
    "--seed",
]


def test_batch_options_are_the_schemas():
    """The batch parser is built from core/options.py: every schema option of "batch" with its spellings, kind and
    range (so the CLI's), and every spelling the batch script took before it."""
    sys.path.insert(0, str(ROOT / "addon"))
    try:
        import batch
    finally:
        sys.path.remove(str(ROOT / "addon"))
    from core import options as O

    parser = batch.build_parser()
    by_flag = {f: a for a in parser._actions for f in a.option_strings}
    assert set(OLD_SPELLINGS) <= set(by_flag), set(OLD_SPELLINGS) - set(by_flag)
    for opt in O.options_for("batch"):
        for flag in opt.flags:
            action = by_flag[flag]
            assert action.dest == opt.key and action.default is None
            if opt.kind not in ("bool",):
                assert action.type.opt.key == opt.key and (action.type.opt.lo, action.type.opt.hi) == (opt.lo, opt.hi)
    assert by_flag["--turbidity"].nargs == "+"
    assert set(O.option(k).flag for k in ("sun_zenith_deg", "latitude", "height_m", "camera")) <= set(by_flag)


CLI_ESTIMATE = ["estimate", "sky_not_read.exr"]
CLI_COMPOSITE = ["composite", "--render", "r.exr", "--background", "b.exr", "--turbidity", "3", "--out", "o.exr"]

BAD = [
    # id, batch arguments, the CLI's arguments for the same mistake (None: no CLI counterpart), flag named
    ("height-1e7", ["--height", "1e7"], CLI_COMPOSITE + ["--height", "1e7"], "--height"),
    ("height-inf", ["--height", "inf"], CLI_COMPOSITE + ["--height", "inf"], "--height"),
    ("height--1000", ["--height=-1000"], CLI_COMPOSITE + ["--height=-1000"], "--height"),
    ("lon-500", ["--lon", "500"], CLI_ESTIMATE + ["--lon", "500"], "--lon"),
    ("lat-91", ["--lat", "91"], CLI_ESTIMATE + ["--lat", "91"], "--lat"),
    (
        "time-offset",
        ["--lat", "35", "--lon", "139", "--time", "2026-05-01T10:00:00+99:99"],
        CLI_ESTIMATE + ["--lat", "35", "--lon", "139", "--time", "2026-05-01T10:00:00+99:99"],
        "--time",
    ),
    (
        "time-no-offset",
        ["--lat", "35", "--lon", "139", "--time", "2026-05-01T10:00:00"],
        CLI_ESTIMATE + ["--lat", "35", "--lon", "139", "--time", "2026-05-01T10:00:00"],
        "--time",
    ),
    ("fov-0", ["--fov", "0"], CLI_ESTIMATE + ["--fov", "0"], "--fov"),
    ("north-offset-1e308", ["--north-offset", "1e308"], CLI_ESTIMATE + ["--north-offset", "1e308"], "--north-offset"),
    ("seed--1", ["--seed", "-1"], CLI_ESTIMATE + ["--seed", "-1"], "--seed"),
    ("samples-10", ["--samples", "10"], CLI_ESTIMATE + ["--samples", "10"], "--samples"),
    ("radius-0", ["--center", "10", "10", "--radius", "0"], CLI_ESTIMATE + ["--radius", "0"], "--radius"),
    (
        "sun-azimuth-1e9",
        ["--sun-zenith", "30", "--sun-azimuth", "1e9"],
        CLI_ESTIMATE + ["--sun-zenith", "30", "--sun-azimuth", "1e9"],
        "--sun-azimuth",
    ),
    ("elevation-1e6", ["--elevation", "1e6"], CLI_ESTIMATE + ["--elevation", "1e6"], "--elevation"),
    ("gamma-0", ["--gamma", "0"], CLI_ESTIMATE + ["--gamma", "0"], "--gamma"),
    ("max-pixels-5", ["--max-pixels", "5"], CLI_ESTIMATE + ["--max-pixels", "5"], "--max-pixels"),
    ("gamma-and-linear", ["--gamma", "2.2", "--linear"], CLI_ESTIMATE + ["--gamma", "2.2", "--linear"], "--linear"),
    ("sun-zenith-alone", ["--sun-zenith", "30"], CLI_ESTIMATE + ["--sun-zenith", "30"], "--sun-azimuth"),
    (
        "airlight-nan",
        ["--airlight-from", "color", "--airlight-color", "nan", "0", "0"],
        CLI_COMPOSITE + ["--airlight-color", "nan", "0", "0"],
        "--airlight-color",
    ),
    (
        "airlight-inf",
        ["--airlight-from", "color", "--airlight-color", "inf", "1", "1"],
        CLI_COMPOSITE + ["--airlight-color", "inf", "1", "1"],
        "--airlight-color",
    ),
    (
        "airlight-1e300",
        ["--airlight-from", "color", "--airlight-color", "1e300", "1", "1"],
        CLI_COMPOSITE + ["--airlight-color", "1e300", "1", "1"],
        "--airlight-color",
    ),
    (
        "airlight-color-unused",
        ["--airlight-from", "background", "--airlight-color", "1", "1", "1"],
        CLI_COMPOSITE + ["--airlight-from", "background", "--airlight-color", "1", "1", "1"],
        "--airlight-color",
    ),
    ("turbidity-30", ["--turbidity", "2", "30"], CLI_COMPOSITE + ["--turbidity", "30"], "--turbidity"),
    ("turbidity-nan", ["--turbidity", "nan"], CLI_COMPOSITE + ["--turbidity", "nan"], "--turbidity"),
    ("camera-unknown", ["--camera", "No Such Camera"], None, "unknown camera 'No Such Camera'"),
]
SUBSET_53 = {"height-1e7", "time-offset", "north-offset-1e308", "airlight-nan", "camera-unknown"}


def _table():
    for case in BAD:
        yield pytest.param(BPY45.values[0], *case, id=f"bpy45-{case[0]}", marks=BPY45.marks)
        if case[0] in SUBSET_53:
            yield pytest.param(BPY53.values[0], *case, id=f"bpy53-{case[0]}", marks=BPY53.marks)


@pytest.mark.parametrize("param, case, args, cli, flag", _table())
def test_bad_option_is_exit_2_with_the_clis_message(param, case, args, cli, flag, scenes, tmp_path):
    """Was: --height 5000/inf/1e7 -> 3000 m, -1000 -> 0, --north-offset 1e308 -> 360, --seed -1 -> 0, --lon 500
    rendered, --lat 91 / --time +99:99 / --fov 0 exit 3, NaN airlight rendered, a raw bpy_struct camera error."""
    python = _python(param)
    out = tmp_path / "never" / "o.png"
    proc, recs = _batch(
        python, "--blend", scenes["blend"], "--background", scenes["bg"], "--turbidity", "3", *args, "--output", out
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert recs == [] and "Traceback" not in proc.stderr and "bpy_struct" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines  # refused before Blender opened the scene
    assert flag in lines[0]
    assert not out.parent.exists(), "nothing is created for a refused run"
    if cli is not None:
        ref = subprocess.run(
            [sys.executable, "-m", "core", *cli], cwd=str(tmp_path), capture_output=True, text=True, timeout=60
        )
        assert ref.returncode == 2, ref.stderr
        assert _message(lines[0]) == _message(ref.stderr.strip().splitlines()[-1]), "the CLI's message, word for word"


@pytest.mark.parametrize("param", [BPY45, BPY53])
def test_sun_below_the_horizon_is_exit_3_as_in_the_cli(param, scenes, synthetic_sky, tmp_path):
    python = _python(param)
    sun = ["--sun-zenith", "95", "--sun-azimuth", "120", "--linear"]
    proc, recs = _batch(
        python,
        "--blend",
        scenes["blend"],
        "--background",
        scenes["bg"],
        "--sky",
        synthetic_sky["path"],
        *sun,
        *COLOR,
        "--output",
        tmp_path / "o.png",
    )
    assert proc.returncode == 3 and recs == [], proc.stderr[-2000:]
    (line,) = _kasumi_lines(proc.stderr)
    assert "below the horizon" in line and "Traceback" not in proc.stderr
    ref = subprocess.run(
        [sys.executable, "-m", "core", "estimate", synthetic_sky["path"], *sun],
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ref.returncode == 3 and _message(line) == _message(ref.stderr.strip().splitlines()[-1])
    assert not (tmp_path / "o.png").exists()
    assert [p.name for p in tmp_path.iterdir()] == [], "the private cache is removed"


@pytest.mark.parametrize("height", [5000.0, -400.0])
def test_heights_the_cli_takes_are_used_as_given(height, scenes, tmp_path):
    """Was: clamped to [0, 3000] m by the sidebar property and observer_height, without a word."""
    proc, recs = _batch(
        _python(BPY45),
        "--blend",
        scenes["blend"],
        "--background",
        scenes["bg"],
        "--turbidity",
        "3",
        f"--height={height:g}",
        *COLOR,
        "--output",
        tmp_path / "o.exr",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [r["height_m"] for r in recs] == [height]


def test_a_camera_above_the_model_is_exit_2_in_the_sidebars_words(scenes, tmp_path):
    """The batch refuses an observer height from a camera 12 km up with the sidebar's reason (one check of h0:
    ``wiring.observer_height_problem``) and says what to give; nothing is written."""
    proc, recs = _batch(
        _python(BPY45), "--blend", scenes["blend_high"], "--background", scenes["bg"], "--turbidity", "3", *COLOR,
        "--output", tmp_path / "o.exr",
    )  # fmt: skip
    assert proc.returncode == 2 and recs == [], proc.stderr[-2000:]
    why = _message(_kasumi_lines(proc.stderr)[-1])
    assert why.startswith("the camera's height 12000 m (the observer height h0) is outside [-500, 9000] m"), why
    assert why.endswith("; give --height"), why
    assert [p.name for p in tmp_path.iterdir()] == []


# ------------------------------------------------------------------ item 9: --camera
def test_camera_names_and_csv_files(scenes, tmp_path):
    """Every name load_camera takes (any case, colour-science's too) and a CSV; was: the sidebar enum only."""
    from core.scattering.cameras import DATA_DIR, SHIPPED_CAMERAS, list_cameras

    csv = tmp_path / "my camera.csv"
    shutil.copy(DATA_DIR / SHIPPED_CAMERAS["Nikon D850"], csv)
    csv_sha = _sha(csv)
    extra = [n for n in list_cameras() if n not in SHIPPED_CAMERAS]
    runs = {"default": [], "name": ["--camera", "nikon d850"], "csv": ["--camera", csv]}
    if extra:
        runs["colour-science"] = ["--camera", extra[-1]]
    imgs = {}
    for key, cam in runs.items():
        out = tmp_path / f"{key}.exr"
        proc, recs = _batch(
            _python(BPY45),
            "--blend",
            scenes["blend"],
            "--background",
            scenes["bg"],
            "--turbidity",
            "8",
            *COLOR,
            *cam,
            "--output",
            out,
        )
        assert proc.returncode == 0 and len(recs) == 1, proc.stderr[-2000:]
        assert _kasumi_lines(proc.stderr) == [], "colour-science's warning must not reach stderr"
        imgs[key] = _read_rgb(out)
    assert np.abs(imgs["name"] - imgs["csv"]).max() < 1e-6, "the CSV of the D850 gives the D850's image"
    for key in set(imgs) - {"default"}:
        assert np.abs(imgs[key] - imgs["default"]).max() > 1e-5, f"{key}: the camera did not reach the node group"
    assert _sha(csv) == csv_sha


# ------------------------------------------------------------------ item 4: a full disk
@contextlib.contextmanager
def _tiny_filesystem(path, free_bytes: int):
    """A 300 KiB tmpfs at ``path`` filled up to ``free_bytes``; None when mounting is not permitted."""
    path.mkdir()
    if (
        not shutil.which("mount")
        or not hasattr(os, "geteuid")
        or os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(path)], capture_output=True
        ).returncode
        != 0
    ):
        yield None
        return
    try:
        filler = path / "filler"
        with open(filler, "wb", buffering=0) as fh, contextlib.suppress(OSError):
            while True:
                fh.write(b"\0" * 4096)
        os.truncate(filler, max(0, os.path.getsize(filler) - free_bytes))
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _fsize_limit(limit: int):
    """preexec_fn: files larger than ``limit`` bytes cannot be written (EFBIG; SIGXFSZ ignored)."""

    def apply():
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


FULL_DISK = [
    # id, output name, extra arguments, cache elsewhere, bytes left free
    ("exr-one-page-free", "o.exr", [], True, 4096),  # Blender left a 4096-byte unreadable EXR, exit 0
    ("png-two-T", "o.png", ["--turbidity", "2", "3"], True, 0),  # 0-byte PNGs, one per T, exit 0
    ("jpeg", "o.jpg", [], True, 0),  # Blender notices this one: a RuntimeError (exit 3 "Render error")
    ("cache-on-the-full-disk", "o.png", [], False, 0),  # the pass render's EXR
]


@pytest.mark.parametrize("case, name, extra, cache_elsewhere, free", FULL_DISK, ids=[c[0] for c in FULL_DISK])
def test_full_disk_is_exit_2_and_leaves_nothing(case, name, extra, cache_elsewhere, free, scenes, tmp_path):
    cache = tmp_path / "cache"
    with _tiny_filesystem(tmp_path / "full", free) as mounted:
        full, preexec = mounted, None
        if mounted is None:  # no tmpfs here: a per-process file size limit instead (passes and outputs alike)
            full, preexec, cache_elsewhere = tmp_path / "full", _fsize_limit(4096), False
        before = sorted(os.listdir(full))
        args = [
            "--blend",
            scenes["blend"],
            "--background",
            scenes["bg"],
            "--turbidity",
            "3",
            *extra,
            *COLOR,
            "--output",
            full / name,
        ] + (["--cache", cache] if cache_elsewhere else [])
        proc = subprocess.run(
            [_python(BPY45), str(ROOT / "addon" / "batch.py"), *map(str, args)],
            cwd=str(ROOT),
            capture_output=True,
            text=True,
            timeout=300,
            preexec_fn=preexec,
        )
        left = sorted(os.listdir(full))
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    (line,) = _kasumi_lines(proc.stderr)
    assert "cannot write" in line and ("disk full?" in line or "free space" in line), line
    if cache_elsewhere:  # the output itself failed: Blender's silent write is caught
        assert re.search(r"cannot write \S*/o\S*\.(exr|png|jpg): .* \(disk full\?\)$", line), line
        assert os.listdir(cache) == [], "the private cache is removed, nothing is published after a failure"
    assert left == before, f"partial files left on the full disk: {sorted(set(left) - set(before))}"


# ------------------------------------------------------------------ item 5: one folder, two runs
def test_two_runs_into_one_folder_each_get_their_own_image(scenes, tmp_path):
    """Was: both used <folder>/kasumi_cache/: 4 of 16 runs got the other scene's image, with exit 0."""
    python = _python(BPY45)
    common = ["--background", scenes["bg"], "--turbidity", "3", "5", *COLOR, "--frames", "1-2"]
    refs = {}
    for key in ("blend", "blend_other"):
        cache = tmp_path / f"cache_{key}"
        proc, recs = _batch(
            python, "--blend", scenes[key], *common, "--output", tmp_path / key / "o_#.exr", "--cache", cache
        )
        assert proc.returncode == 0 and len(recs) == 4, proc.stderr[-2000:]
        refs[key] = {os.path.basename(r["output"]): _read_rgb(r["output"]) for r in recs}
        assert sorted(os.listdir(cache)) == ["camera_view.json", "passes.exr"], (
            "--cache keeps the last frame's passes (and no private folder)"
        )
        _read_rgb(cache / "passes.exr")
    a, b = refs["blend"]["o_1_T3.00.exr"], refs["blend_other"]["o_1_T3.00.exr"]
    assert np.abs(a - b).max() > 1e-2, "the two scenes must look different"
    shared = tmp_path / "shared"
    procs = {
        key: subprocess.Popen(
            [
                python,
                str(ROOT / "addon" / "batch.py"),
                "--blend",
                scenes[key],
                *map(str, common),
                "--output",
                str(shared / f"{key}_#.exr"),
            ],
            cwd=str(ROOT),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for key in ("blend", "blend_other")
    }
    for key, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0 and len(out.splitlines()) == 4, err[-2000:]
        for name, ref in refs[key].items():
            got = _read_rgb(shared / name.replace("o_", f"{key}_"))
            assert np.abs(got - ref).max() < 1e-4, f"{key}: {name} is not this scene's image"
    assert sorted(os.listdir(shared)) == sorted(
        f"{k}_{f}_T{t}.exr" for k in procs for f in (1, 2) for t in ("3.00", "5.00")
    ), "no shared cache, no temp files"


# ------------------------------------------------------------------ item 6: Ctrl-C
_MARK_RENDERS = """
import re, runpy, sys
import bpy

SAMPLING = re.compile(r"Sample [1-9][0-9]*/")

def say(text):
    sys.stderr.write("TEST: " + text + "\\n")
    sys.stderr.flush()

@bpy.app.handlers.persistent
def starts(*_args):
    say("render starts")

@bpy.app.handlers.persistent
def stats(message, *_args):
    if SAMPLING.search(str(message)):
        say("sampling")

@bpy.app.handlers.persistent
def ends(*_args):
    say("render ends")

bpy.app.handlers.render_pre.append(starts)
bpy.app.handlers.render_stats.append(stats)
bpy.app.handlers.render_post.append(ends)
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""
"""Runs batch.py with render handlers that say when a render starts, when Cycles has taken a sample (its
stats line "Sample N/M", N >= 1) and when a render ends (Blender 5.x prints no render log)."""


def _interrupt(python, scenes, blend, out, tmpdir, signals: int):
    """Start a slow batch render, send SIGINT once Cycles samples (a further one once the batch said it heard the
    first, so the two cannot merge into one); returns (proc, stdout, stderr, whether a render ended after the
    first signal)."""
    proc = subprocess.Popen(
        [
            python,
            "-c",
            _MARK_RENDERS,
            str(ROOT / "addon" / "batch.py"),
            "--blend",
            scenes[blend],
            "--background",
            scenes["bg320"],
            "--turbidity",
            "3",
            *COLOR,
            "--output",
            str(out),
        ],
        cwd=str(ROOT),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(tmpdir)},
    )
    err, sampling, signalled, closed = [], threading.Event(), threading.Event(), threading.Event()
    ended_after_signal, heard = threading.Event(), threading.Event()

    def drain():
        try:
            for ln in proc.stderr:
                err.append(ln)
                if ln.startswith("TEST: sampling"):
                    sampling.set()
                elif ln.rstrip("\n") == STOPPING:
                    heard.set()
                elif ln.startswith("TEST: render ends") and signalled.is_set():
                    ended_after_signal.set()
        finally:  # the process ended: nothing more to wait for
            closed.set()
            sampling.set()
            heard.set()

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        for i in range(signals):
            # the first: Cycles is sampling; a further one: the batch said it heard the first
            event = heard if i else sampling
            event.wait(120)
            what = "answer" if i else "sample"
            assert event.is_set() and not closed.is_set(), f"no {what} before signal {i + 1}: " + "".join(err[-20:])
            proc.send_signal(signal.SIGINT)
            signalled.set()
        out_text = proc.stdout.read()
        proc.wait(timeout=300)  # a hang guard, not a speed check
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    return proc, out_text, "".join(ln for ln in err if not ln.startswith("TEST:")), ended_after_signal.is_set()


def _assert_interrupted_cleanly(proc, stdout, stderr, out, tmpdir):
    assert proc.returncode == 130, stderr[-3000:]
    assert stdout == ""
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert _kasumi_lines(stderr) == [STOPPING, "kasumi batch: interrupted"], "said at the first Ctrl-C, then at the end"
    assert os.listdir(out.parent) == [], "no output, no partial file, no private cache"
    assert [p for p in os.listdir(tmpdir) if not p.startswith("kasumi_ext_")] == [], "temp folders left"


def test_ctrl_c_stops_at_the_end_of_the_render(scenes, tmp_path):
    """Was: a traceback from Cycles and the render went on (only SIGTERM stopped it)."""
    (tmp_path / "tmp").mkdir()
    out = tmp_path / "out" / "o.png"
    proc, stdout, stderr, ended = _interrupt(_python(BPY45), scenes, "blend_slow", out, tmp_path / "tmp", 1)
    _assert_interrupted_cleanly(proc, stdout, stderr, out, tmp_path / "tmp")
    assert ended, "the render in progress ran to its end"


@pytest.mark.parametrize("param", LINES)
def test_second_ctrl_c_exits_at_once(param, scenes, tmp_path):
    """Every Blender: Cycles releases the GIL while it samples, so the watcher thread acts at once."""
    (tmp_path / "tmp").mkdir()
    out = tmp_path / "out" / "o.png"
    proc, stdout, stderr, ended = _interrupt(_python(param), scenes, "blend_slower", out, tmp_path / "tmp", 2)
    _assert_interrupted_cleanly(proc, stdout, stderr, out, tmp_path / "tmp")
    assert not ended, "the second Ctrl-C exits in the middle of the render (which needs minutes), not after it"


# ------------------------------------------------------------------ item 10: outputs and inputs
def _links(tmp_path, bg):
    sym = tmp_path / "link.exr"
    sym.symlink_to(bg)
    hard = tmp_path / "hard.exr"
    try:
        os.link(bg, hard)
    except OSError as exc:  # pragma: no cover (no hard links here)
        assert exc.errno in (errno.EPERM, errno.EXDEV, errno.EMLINK)
        hard = None
    folder = tmp_path / "folder_link"
    folder.symlink_to(tmp_path, target_is_directory=True)
    return {
        "symlink": (sym, []),
        "hardlink": (hard, []),
        "folder-symlink": (folder / "plate_0001.exr", []),
        "frame-template": (tmp_path / "plate_####.exr", ["--frames", "1"]),
    }


@pytest.mark.parametrize("case", ["symlink", "hardlink", "folder-symlink", "frame-template"])
def test_output_never_overwrites_an_input(case, scenes, tmp_path):
    """Was: batch replaced a symlink or hardlink of the background (and plate_####.exr -> plate_0001.exr)."""
    bg = tmp_path / "plate_0001.exr"
    shutil.copy(scenes["bg"], bg)
    out, extra = _links(tmp_path, bg)[case]
    if out is None:
        pytest.skip("no hard links on this file system")
    before = {p: _sha(p) for p in (bg, scenes["blend"])}
    listing = sorted(os.listdir(tmp_path))
    proc, recs = _batch(
        _python(BPY45),
        "--blend",
        scenes["blend"],
        "--background",
        bg,
        "--turbidity",
        "3",
        *COLOR,
        *extra,
        "--output",
        out,
    )
    assert proc.returncode == 2 and recs == [], proc.stderr[-2000:]
    (line,) = _kasumi_lines(proc.stderr)
    assert "refusing to overwrite an input file" in line and "Traceback" not in proc.stderr
    assert "Sample" not in proc.stderr, "refused before rendering"
    assert {p: _sha(p) for p in before} == before, "inputs byte-identical"
    assert sorted(os.listdir(tmp_path)) == listing, "nothing created or removed"
    if case == "symlink":
        assert os.path.islink(out) and os.readlink(out) == str(bg)


def test_missing_output_folders_are_created(scenes, tmp_path):
    out = tmp_path / "new" / "deeper" / "o.png"
    proc, recs = _batch(
        _python(BPY45),
        "--blend",
        scenes["blend"],
        "--background",
        scenes["bg"],
        "--turbidity",
        "3",
        *COLOR,
        "--output",
        out,
    )
    assert proc.returncode == 0 and [r["output"] for r in recs] == [str(out)], proc.stderr[-2000:]
    assert sorted(os.listdir(out.parent)) == ["o.png"], "only the output: the private cache is removed"


def test_max_pixels_applies_to_the_background_photo(scenes, tmp_path):
    """--max-pixels limits every photo the batch reads (the estimator's sky and the background), as in the CLI."""
    proc, recs = _batch(
        _python(BPY45),
        "--blend",
        scenes["blend"],
        "--background",
        scenes["bg"],
        "--turbidity",
        "3",
        *COLOR,
        "--max-pixels",
        "2000",
        "--output",
        tmp_path / "o.png",
    )
    assert proc.returncode == 2 and recs == [], proc.stderr[-2000:]
    (line,) = _kasumi_lines(proc.stderr)
    assert "over the limit of 2000 pixels" in line and "Sample" not in proc.stderr
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------ fuzz: the invariants of every run
def _fuzz_args():
    """Hypothesis: up to two schema options of the batch script with values in, at and far beyond range."""
    from hypothesis import strategies as st

    from core import options as O

    numeric = [
        o
        for o in O.options_for("batch")
        if o.kind in ("float", "int", "rgb", "pair") and o.key not in ("max_pixels", "turbidity")
    ]

    def word(o):
        edges = [o.lo, o.hi, o.lo - 1, o.hi + 1, 1e308, -1e308]
        return st.one_of(
            st.sampled_from(edges).map(repr),
            st.sampled_from(["nan", "inf", "-0", "x", ""]),
            st.floats(o.lo - 10, o.hi + 10).map(repr),
        )

    def one(o):
        n = {"pair": 2, "rgb": 3}.get(o.kind, 1)
        return st.lists(word(o), min_size=n, max_size=n).map(lambda ws, f=o.flag: [f, *ws])

    return st.lists(st.one_of(*[one(o) for o in numeric]), min_size=1, max_size=2).map(
        lambda xs: [w for x in xs for w in x]
    )


def test_fuzzed_options_keep_every_invariant(scenes, tmp_path_factory):
    """Whatever the options: exit 0/2/3, one line and no traceback on failure, no partial or non-finite output,
    inputs byte-identical (Blender 4.5; each run is a Blender process, so few examples)."""
    from hypothesis import HealthCheck, given, settings

    python = _python(BPY45)
    inputs = [scenes["blend"], scenes["bg"]]
    before = [_sha(p) for p in inputs]

    @settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    @given(extra=_fuzz_args())
    def run(extra):
        out_dir = tmp_path_factory.mktemp("fuzz_batch")
        proc, _records = _batch(
            python,
            "--blend",
            scenes["blend"],
            "--background",
            scenes["bg"],
            "--turbidity",
            "3",
            *COLOR,
            *extra,
            "--output",
            out_dir / "o.exr",
            timeout=180,
        )
        assert proc.returncode in (0, 2, 3), (extra, proc.stderr[-1500:])
        assert "Traceback" not in proc.stderr, extra
        left = sorted(p.name for p in out_dir.iterdir())
        if proc.returncode:
            assert len(_kasumi_lines(proc.stderr)) == 1 and left == [], (extra, left, proc.stderr[-800:])
        else:
            assert left == ["o.exr"], left
            assert np.isfinite(_read_rgb(out_dir / "o.exr")).all(), extra
        assert [_sha(p) for p in inputs] == before

    run()
