"""Fuzzing the ``kasumi`` CLI with bad and extreme input: the invariants every run must keep.

Every run, whatever its arguments:

- exits 0, 2 or 3 (1 is a bug), with exactly one line on stderr when it fails and no traceback;
- leaves no output file when it fails, and no temporary or partial file anywhere;
- writes no NaN or inf into an output when it succeeds;
- leaves its input files byte-identical.

The table covers each cause of the README's error table that the CLI can meet; hypothesis then
draws arguments from the option schema (values in, at and far beyond every range, and junk
words). The batch script's counterpart is tests/blender/test_batch_strict.py.
"""

from __future__ import annotations

import hashlib
import shlex

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core import options as O
from core.cli.main import main
from core.io import read_exr_channels, read_image, write_exr, write_png

H, W = 40, 56


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A fisheye sky, a Blender-like multilayer render and a background photo."""
    from core.fisheye import FisheyeCamera
    from core.sky.preetham import render_fisheye_sky

    d = tmp_path_factory.mktemp("fuzz_inputs")
    cam = FisheyeCamera.centered(96, 96)
    write_exr(d / "sky.exr", np.asarray(render_fisheye_sky(cam, 3.0, np.radians(40.0), np.radians(120.0)), np.float32))
    a = np.zeros((H, W), np.float32)
    a[20:34, 8:48] = 1.0
    z = np.where(a > 0, 3000.0, 1e10).astype(np.float32)
    ch = {
        f"ViewLayer.Combined.{c}": np.full((H, W), v, np.float32) * a
        for c, v in zip("RGB", (0.3, 0.2, 0.1), strict=True)
    }
    ch.update({"ViewLayer.Combined.A": a, "ViewLayer.Depth.Z": z})
    write_exr(d / "render.exr", ch)
    bg = np.zeros((H, W, 3), np.float32)
    bg[:18] = (0.35, 0.5, 0.85)
    bg[18:] = (0.1, 0.12, 0.05)
    write_png(d / "photo.png", np.clip(bg, 0, 1))
    (d / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    (d / "empty.exr").write_bytes(b"")
    return d


def _digest(folder) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def _check_output(path) -> None:
    """A written output holds finite pixels only."""
    if path.suffix == ".exr":
        ch = read_exr_channels(path)
        for name, v in ch.items():
            assert np.isfinite(v).all(), f"{path.name}: non-finite values in {name}"
    else:
        img = read_image(path)
        assert np.isfinite(img.rgb).all()


def run_and_check(capsys, inputs, out_dir, argv, expect=None):
    """Run the CLI once and assert the invariants; returns (exit code, stderr)."""
    before = _digest(inputs)
    argv = [a.replace("{in}", str(inputs)).replace("{out}", str(out_dir)) for a in argv]
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc in (0, 2, 3), f"exit {rc} (a bug) for {shlex.join(argv)}: {err}"
    assert "Traceback" not in err and "Traceback" not in out
    assert _digest(inputs) == before, f"an input changed: {shlex.join(argv)}"
    left = sorted(p.name for p in out_dir.iterdir())
    assert not [n for n in left if ".part" in n or "partial" in n or n.startswith(".")], left
    if rc != 0:
        assert len(err.strip().splitlines()) == 1, f"not one line for {shlex.join(argv)}:\n{err}"
        assert left == [], f"a failed run left {left}"
    else:
        for p in out_dir.iterdir():
            _check_output(p)
    if expect is not None:
        assert rc == expect, f"exit {rc}, expected {expect}, for {shlex.join(argv)}: {err}"
    return rc, err


SKY = ["estimate", "{in}/sky.exr", "--sun-zenith", "40", "--sun-azimuth", "120", "--json"]
COMP = [
    "composite",
    "--render",
    "{in}/render.exr",
    "--background",
    "{in}/photo.png",
    "--turbidity",
    "3",
    "--out",
    "{out}/o.exr",
]

TABLE = [
    # (argv, exit code, words the one line must hold)
    (["estimate", "{in}/missing.exr"], 2, "no such file"),
    (["estimate", "{in}/junk.png"], 2, "junk.png"),
    (["estimate", "{in}/empty.exr"], 2, "empty.exr"),
    (SKY + ["--fov", "0"], 2, "--fov"),
    (SKY + ["--fov", "nan"], 2, "--fov"),
    (SKY + ["--north-offset", "1e308"], 2, "--north-offset"),
    (SKY + ["--lat", "91", "--lon", "0", "--time", "2020-06-01T12:00:00Z"], 2, "--lat"),
    (SKY + ["--lat", "10", "--lon", "500", "--time", "2020-06-01T12:00:00Z"], 2, "--lon"),
    (SKY[:2] + ["--lat", "10", "--lon", "10", "--time", "2020-06-01T12:00:00+99:99"], 2, "--time"),
    (SKY[:2] + ["--lat", "10", "--lon", "10", "--time", "2020-06-01T12:00:00"], 2, "UTC offset"),
    (SKY[:2] + ["--lat", "10", "--lon", "10"], 2, "--time"),
    (SKY + ["--seed", "-1"], 2, "--seed"),
    (SKY + ["--samples", "3"], 2, "--samples"),
    (SKY + ["--gamma", "2.2", "--linear"], 2, "--linear"),
    (SKY + ["--colourspace", "NoSuchSpace"], 2, "NoSuchSpace"),
    (SKY + ["--elevation", "1e7"], 2, "--elevation"),
    (SKY[:2] + ["--sun-zenith", "95", "--sun-azimuth", "10"], 3, "horizon"),
    (SKY[:2] + ["--sun-zenith", "40"], 2, "--sun-azimuth"),
    (SKY + ["--max-pixels", "1"], 2, "--max-pixels"),
    (COMP[:-2] + ["--turbidity", "30", "--out", "{out}/o.exr"], 2, "--turbidity"),
    (COMP + ["--airlight-from", "color", "--airlight-color", "1e300", "1", "1"], 2, "--airlight-color"),
    (COMP + ["--airlight-from", "color", "--airlight-color", "nan", "0", "0"], 2, "--airlight-color"),
    (COMP + ["--airlight-from", "color", "--airlight-color", "-1", "0", "0"], 2, "--airlight-color"),
    (COMP + ["--height", "inf"], 2, "--height"),
    (COMP + ["--height", "1e7"], 2, "--height"),
    (COMP + ["--camera", "No Such Camera"], 2, "No Such Camera"),
    (COMP + ["--camera", "{in}/missing.csv"], 2, "missing.csv"),
    (COMP[:3] + ["--background", "{in}/missing.png", "--turbidity", "3", "--out", "{out}/o.exr"], 2, "missing.png"),
    (COMP[:-2] + ["--out", "{in}/photo.png"], 2, "input"),
    (COMP[:-2] + ["--out", "{out}/o.tif"], 2, "o.tif"),
    (["attenuation", "--turbidity", "3", "--distance", "-5"], 2, "--distance"),
    (["attenuation", "--turbidity", "0.5", "--distance", "5"], 2, "--turbidity"),
    (["estimate"], 2, "SKY"),
    (["nonsense"], 2, "nonsense"),
]


@pytest.mark.parametrize("argv, code, words", TABLE, ids=[" ".join(t[0][:1] + t[0][-2:]) for t in TABLE])
def test_table(argv, code, words, capsys, inputs, tmp_path):
    _rc, err = run_and_check(capsys, inputs, tmp_path, argv, expect=code)
    assert words.replace("{in}/", "") in err, err


def _word(opt):
    """A strategy of one command-line word for a numeric option: in, at and beyond its range, and junk."""
    lo, hi = opt.lo, opt.hi
    edges = [lo, hi, lo - 1, hi + 1, -1e308, 1e308, 0, -0.0]
    nums = st.one_of(
        st.sampled_from(edges),
        st.floats(lo - abs(lo) - 1, hi + abs(hi) + 1),
        st.floats(allow_nan=True, allow_infinity=True),
    )
    if opt.kind == "int":
        nums = st.one_of(st.sampled_from([int(lo), int(hi), int(lo) - 1, int(hi) + 1]), st.integers(-(2**40), 2**40))
    return st.one_of(nums.map(repr), st.sampled_from(["", "x", "1,5", "--", "1e", "0x10", "\u00bd"]))


def _args_for(command):
    numeric = [o for o in O.options_for(command) if o.kind in ("float", "int", "pair", "rgb") and o.key != "max_pixels"]

    def one(opt):
        n = {"pair": 2, "rgb": 3}.get(opt.kind, 1)
        return st.lists(_word(opt), min_size=n, max_size=n).map(lambda ws, f=opt.flag: [f, *ws])

    return st.lists(st.one_of(*[one(o) for o in numeric]), min_size=1, max_size=3).map(
        lambda xs: [v for x in xs for v in x]
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(extra=_args_for("estimate"))
def test_estimate_invariants(extra, capsys, inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("fuzz_est")
    run_and_check(capsys, inputs, out, ["estimate", "{in}/sky.exr", "--json", *extra])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(extra=_args_for("composite"))
def test_composite_invariants(extra, capsys, inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("fuzz_comp")
    run_and_check(capsys, inputs, out, COMP + extra)
