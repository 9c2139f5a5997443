"""Refusals that keep their promises (issue 23): no answer at a bound, diagnostics on every refusal after the
photo was read (the reason drawn on it), options that cannot work refused, sequences that lose a photo only.

In-process through ``core.cli.main.main`` (argv) for speed; each case names its exit code and its one line.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from core import options as O
from core.cli.main import main
from core.io import read_image, write_exr, write_png

SIZE = 160
SUN = ["--sun-zenith", "40", "--sun-azimuth", "120"]


def _sky(T: float, zen: float = 40.0, size: int = SIZE) -> np.ndarray:
    from core.fisheye import FisheyeCamera
    from core.sky.preetham import render_fisheye_sky

    cam = FisheyeCamera.centered(size, size)
    return np.asarray(render_fisheye_sky(cam, T, math.radians(zen), math.radians(120.0)), np.float32)


@pytest.fixture(scope="module")
def skies(tmp_path_factory):
    d = tmp_path_factory.mktemp("edges_skies")
    write_exr(d / "t20.exr", _sky(20.0))
    write_exr(d / "t19.exr", _sky(19.0))
    write_exr(d / "t3.exr", _sky(3.0))
    disc = _sky(3.0)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    disc[(xx - SIZE / 2 + 0.5) ** 2 + (yy - SIZE / 2 + 0.5) ** 2 > (SIZE / 2) ** 2] = 0.0
    write_exr(d / "black.exr", np.zeros((SIZE, SIZE, 3), np.float32))
    grey = np.zeros((SIZE, SIZE, 3), np.float32)
    grey[(xx - SIZE / 2 + 0.5) ** 2 + (yy - SIZE / 2 + 0.5) ** 2 <= (SIZE / 2) ** 2] = 0.5
    write_exr(d / "overcast.exr", grey)
    return d


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


# ------------------------------------------------------------------ an answer at a bound
def test_t_on_the_upper_bound_is_exit_3_with_diagnostics(capsys, skies, tmp_path):
    """Was: exit 0 with T = 20.0 exactly (the search bound) and only a warning."""
    diag = tmp_path / "d.png"
    code, out, err = _run(capsys, ["estimate", skies / "t20.exr", *SUN, "--diagnostics", diag, "--json"])
    assert code == 3 and out == "" and len(err) == 1, err
    assert "rests on the upper bound 20.00 of the search range" in err[0]
    assert err[0].endswith(f"(see {diag})")
    img = read_image(diag)
    assert img.shape[0] > 50 and img.shape[1] > 50


def test_t_near_the_bound_with_a_small_sigma_is_an_answer(capsys, skies):
    code, out, err = _run(capsys, ["estimate", skies / "t19.exr", *SUN, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert r["turbidity"] == pytest.approx(19.0, abs=0.05) and r["turbidity"] + r["turbidity_sigma"] < 20.0


@pytest.mark.parametrize(
    "T, sigma, at, words",
    [
        (20.0, 0.39, "upper", "rests on the upper bound 20.00"),
        (1.65, 0.1, "lower", "rests on the lower bound 1.65"),
        (19.8, 0.39, None, "reaches past the upper bound 20"),
        (1.8, 0.9, None, "reaches past the lower bound 1 "),
    ],
)
def test_bound_rule(T, sigma, at, words):
    from types import SimpleNamespace as NS

    from core.errors import KasumiEstimationError
    from core.estimation.refusal import check_bounds

    run = NS(fit=NS(turbidity=T, sigma=sigma, at_bound=at), t_range=(1.65, 20.0))
    with pytest.raises(KasumiEstimationError, match=words):
        check_bounds(run)
    ok = NS(fit=NS(turbidity=2.0, sigma=0.6, at_bound=None), t_range=(1.65, 20.0))  # below 1.65 but not 1
    assert check_bounds(ok) is ok


def test_a_bound_refusal_names_the_model_that_was_fitted():
    """Inside a Hošek–Wilkie fit the refusal names that model, not Preetham (the default outside a scope)."""
    import math
    from types import SimpleNamespace as NS

    from core.errors import KasumiEstimationError
    from core.estimation.fit import sky_scope
    from core.estimation.refusal import check_bounds
    from core.sky.models import SKY_MODELS, BoundSky

    run = NS(fit=NS(turbidity=10.0, sigma=0.2, at_bound="upper"), t_range=(1.0, 10.0))
    with pytest.raises(KasumiEstimationError, match="what the Preetham model can fit"):
        check_bounds(run)
    hosek = BoundSky(SKY_MODELS["hosek-wilkie"], math.radians(40.0), 0.3)
    with sky_scope(hosek), pytest.raises(KasumiEstimationError, match="what the Hošek–Wilkie model can fit"):
        check_bounds(run)


# ------------------------------------------------------------------ diagnostics on every refusal
@pytest.mark.parametrize(
    "sky, extra, code, words",
    [
        ("black.exr", SUN, 2, None),  # every pixel black: refused while reading (no diagnostics promised)
        ("overcast.exr", SUN, 3, "nearly uniform"),
        ("t3.exr", ["--sun-zenith", "95", "--sun-azimuth", "120"], 3, "below the horizon"),
    ],
)
def test_every_refusal_after_reading_writes_the_diagnostics(capsys, skies, tmp_path, sky, extra, code, words):
    diag = tmp_path / "why.png"
    got, out, err = _run(capsys, ["estimate", skies / sky, *extra, "--diagnostics", diag])
    assert got == code and out == "" and len(err) == 1, err
    if words is None:
        return
    assert words in err[0] and err[0].endswith(f"(see {diag})"), err
    assert diag.is_file() and read_image(diag).shape[0] > SIZE // 2


def test_zero_usable_samples_is_exit_3_with_diagnostics(capsys, skies, tmp_path):
    """A sky whose image circle is given where the photo is black: no usable sample."""
    sky = _sky(3.0)
    sky[:] = 0.0
    sky[:4, :4] = 1.0  # not every pixel black (that is refused while reading)
    write_exr(tmp_path / "dark.exr", sky)
    diag = tmp_path / "why.png"
    code, _, err = _run(
        capsys,
        ["estimate", tmp_path / "dark.exr", *SUN, "--center", "80", "80", "--radius", "80", "--diagnostics", diag],
    )
    assert code == 3 and len(err) == 1 and "usable" in err[0] and err[0].endswith(f"(see {diag})"), err
    assert diag.is_file()


def test_the_reason_is_drawn_on_the_image(skies, tmp_path):
    """The refusal image holds the reason's text: its header differs from a blank one where the words are."""
    from types import SimpleNamespace as NS

    from core.estimation.refusal import draw_refusal
    from core.io.images import read_image as read

    img = read(skies / "t3.exr")
    run = NS(work=None, img=img, camera=None, samples=None, sun_xy=(float("nan"), float("nan")))
    short, long = draw_refusal(run, "x"), draw_refusal(run, "the sky is nearly uniform " * 8)
    assert long.shape[0] > short.shape[0]  # the long reason wraps onto more lines
    head = long[: long.shape[0] - short.shape[0] + 30]
    assert (head < 128).any() and (head[:, :, 0] > head[:, :, 2] + 100).any()  # black text and the red title


# ------------------------------------------------------------------ options that work or are refused
def test_samples_minimum_is_what_acceptance_needs(capsys, skies):
    """Was: --samples 50..61 refused even a perfect sky (acceptance needs 60 clear samples)."""
    lo = O.option("samples").lo
    from core.estimation.checks import MIN_INLIERS

    assert lo >= MIN_INLIERS
    code, out, err = _run(capsys, ["estimate", skies / "t3.exr", *SUN, "--samples", lo, "--json"])
    assert code == 0, err
    assert json.loads(out)["turbidity"] == pytest.approx(3.0, abs=0.1)
    code, _, err = _run(capsys, ["estimate", skies / "t3.exr", *SUN, "--samples", lo - 1])
    assert code == 2 and len(err) == 1 and f"--samples {lo - 1}: expected a whole number in [{lo}, " in err[0]


@pytest.mark.parametrize(
    "extra, flag, need",
    [
        (["--tilt", "20"], "--tilt", "--projection perspective"),
        (["--roll", "5"], "--roll", "--projection perspective"),
        (["--focal-length", "8"], "--focal-length", "--projection perspective"),
        (["--sensor-width", "24"], "--sensor-width", "--projection perspective"),
        (["--projection", "equirectangular", "--fov", "120"], "--fov", "a fisheye --projection"),
        (["--projection", "perspective", "--focal-length", "20", "--tilt", "10", "--radius", "9"], "--radius", "fish"),
    ],
)
def test_options_of_another_projection_are_refused(capsys, skies, extra, flag, need):
    """Was: --tilt, --roll and --focal-length with a fisheye were ignored without a word."""
    code, out, err = _run(capsys, ["estimate", skies / "t3.exr", *SUN, *extra])
    assert code == 2 and out == "" and len(err) == 1, err
    assert err[0].startswith(f"kasumi estimate: error: {flag} is for ") and need in err[0]


def test_focal_length_serves_a_lens_profile_on_a_fisheye():
    O.check_projection({"projection": "equisolid", "focal_length_mm": 8.0, "lens": "Canon EF 8-15mm"})


def test_a_fifo_is_not_a_regular_file(capsys, tmp_path):
    import os

    fifo = tmp_path / "sky.exr"
    os.mkfifo(fifo)
    code, _, err = _run(capsys, ["estimate", fifo, *SUN])
    assert code == 2 and len(err) == 1 and "not a regular file" in err[0], err
    code, _, err = _run(capsys, ["estimate", "/dev/null", *SUN])
    assert code == 2 and len(err) == 1 and "not a regular file" in err[0], err


# ------------------------------------------------------------------ sequences lose a photo, not the run
def _png_sky(T: float) -> np.ndarray:
    sky = _sky(T)
    return np.clip(sky * (0.9 / sky.max()), 0.0, 1.0)


def _sequence(folder, n=4):
    folder.mkdir()
    for i in range(n):
        write_png(folder / f"sky_{i + 1:04d}.png", _png_sky(2.5 + 0.2 * i))
    return folder


@pytest.mark.parametrize("extra", [[], ["--workers", "2", "--frame-dir", "FRAMES"]])
def test_an_unreadable_photo_is_skipped_and_reported(capsys, tmp_path, extra):
    """In this process and in a pool of workers keeping JSON records (the skipped photo's record is JSON too)."""
    seq = _sequence(tmp_path / "seq")
    data = (seq / "sky_0002.png").read_bytes()
    (seq / "sky_0002.png").write_bytes(data[: len(data) // 3])  # truncated
    extra = [str(tmp_path / w) if w == "FRAMES" else w for w in extra]
    code, out, err = _run(capsys, ["estimate-sequence", seq, *SUN, "--json", *extra])
    assert code == 0, err
    r = json.loads(out)
    assert r["counts"]["skipped"] == 1 and r["counts"]["ok"] + r["counts"]["outlier"] == 3
    (sk,) = r["skipped"]
    assert sk["file"] == "sky_0002.png" and "frame 2 left out" in sk["reason"]
    assert [w for w in err if "sky_0002.png" in w and "warning" in w], err
    assert all(f["frame"] != 2 for f in r["frames"] if f["status"] != "skipped")


def test_too_few_photos_left_is_exit_3(capsys, tmp_path):
    seq = _sequence(tmp_path / "seq", n=2)
    (seq / "sky_0001.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    grey = np.zeros((SIZE, SIZE, 3), np.float32)
    grey[20:140, 20:140] = 0.5
    write_png(seq / "sky_0002.png", grey)  # overcast: refused
    code, out, err = _run(capsys, ["estimate-sequence", seq, *SUN, "--json"])
    assert code == 3 and out == "" and len(err) == 1, err
    assert "only 0 of 2 photos of the sequence gave a turbidity" in err[0] and "could not be read" in err[0]


def test_no_readable_photo_is_exit_2(capsys, tmp_path):
    seq = _sequence(tmp_path / "seq", n=2)
    for p in seq.iterdir():
        p.write_bytes(b"")
    code, _, err = _run(capsys, ["estimate-sequence", seq, *SUN])
    assert code == 2 and len(err) == 1 and "empty" in err[0], err
