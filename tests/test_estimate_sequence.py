"""Sky sequences (time-lapse): T per photo, smoothed with each photo's sigma (core/sequence/).

- the smoother (property-based): the banded solve against dense numpy, a constant and a linear ramp returned
  unchanged, refused frames bridged, a single outlier of k sigma flagged and a small offset not, the weights
  following sigma, a majority always kept;
- photos, times and frames: '#' patterns as Blender writes them, folders in natural order, EXIF
  DateTimeOriginal, times in file names, frames in order or by time, duplicates and frames out of range;
- the proof: a 10-photo synthetic all-sky sequence, T ramping 2 -> 4 with the sun moving, one overcast photo
  (refused) and one rendered at T = 7 (an outlier): every key within the estimator's own accuracy, both bad
  photos bridged and marked, through the API and ``kasumi estimate-sequence`` (exit codes, JSON, plot);
- the workers (``--workers N``, core/sequence/pool.py): the CLI forks them from one thread and a caller that
  runs threads gets the fork server's; a worker that never starts, dies, or cannot be started leaves its photos
  to this process; 2 and 3 workers give the values of 1 bit for bit, in order; a terminal's Ctrl-C (the whole
  process group) exits 130 with one line, no worker left and whole records only.
"""

from __future__ import annotations

import datetime as dt
import itertools
import json
import math
import os
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from sequence_skies import LAT, LON, STEP_S, UTC_OFFSET_H, exif_datetime_app1, make_sequence

from core.cli.main import main
from core.estimation import EstimateOptions
from core.sequence import SequenceOptions, estimate_sequence, expand_sequence, map_frames, pattern_of, photo_time
from core.sequence.frames import SkyPhoto, time_from_name
from core.sequence.smooth import MIN_SUPPORT, SIGMA_MODEL, banded_solve, penalty_bands, smooth_sequence

ACCURACY = 0.05
"""README: 8-bit sRGB JPEG skies at T <= 4 are estimated within 0.05 (the clean frames here: measured and
printed below); every key must be within it."""


# ------------------------------------------------------------------ the smoother
def positions(n_min=1, n_max=30):
    return st.lists(st.floats(0.2, 5.0), min_size=n_min, max_size=n_max).map(np.cumsum)


def sigmas(n):
    return st.lists(st.floats(0.002, 0.5), min_size=n, max_size=n).map(np.array)


@settings(max_examples=60, deadline=None)
@given(t=positions(2, 25), data=st.data())
def test_banded_solve_is_the_dense_solve(t, data):
    n = t.size
    w = np.array(data.draw(st.lists(st.floats(0.0, 50.0), min_size=n, max_size=n)))
    w[:2] += 0.5  # two observations pin the line the penalty leaves free
    lam = data.draw(st.floats(1e-3, 1e3))
    b = np.array(data.draw(st.lists(st.floats(-5, 5), min_size=n, max_size=n)))
    d0, d1, d2 = penalty_bands(t)
    K = np.diag(d0) + np.diag(d1[:-1], 1) + np.diag(d1[:-1], -1)
    if n > 2:
        K += np.diag(d2[:-2], 2) + np.diag(d2[:-2], -2)
    A = np.diag(w) + lam * K
    x, var = banded_solve(w + lam * d0, lam * d1, lam * d2, b)
    scale = np.abs(np.linalg.inv(A)).max()
    assert np.allclose(x, np.linalg.solve(A, b), atol=1e-8 * scale * max(1, np.abs(b).max()))
    assert np.allclose(var, np.diag(np.linalg.inv(A)), atol=1e-8 * scale)


@settings(max_examples=60, deadline=None)
@given(t=positions(1, 30), c=st.floats(1.0, 20.0), data=st.data(), span=st.floats(0.3, 30.0))
def test_a_constant_sequence_is_returned_unchanged(t, c, data, span):
    s = data.draw(sigmas(t.size))
    r = smooth_sequence(t, np.full(t.size, c), s, span=span)
    assert np.allclose(r.value, c, rtol=0, atol=1e-9 * c)
    assert not r.outlier.any() and np.allclose(r.z, 0.0, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(t=positions(2, 30), a=st.floats(1.0, 10.0), b=st.floats(-0.5, 0.5), data=st.data(), span=st.floats(0.3, 30.0))
def test_a_linear_ramp_is_preserved_and_refused_frames_bridged_on_it(t, a, b, data, span):
    T = a + b * (t - t[0])
    assume(((T >= 1.0) & (T <= 20.0)).all())
    s = data.draw(sigmas(t.size))
    refused = np.array(data.draw(st.lists(st.booleans(), min_size=t.size, max_size=t.size)))
    refused[data.draw(st.sampled_from([0, t.size - 1]))] = False  # keep two estimates
    refused[data.draw(st.integers(0, t.size - 1))] = False
    assume((~refused).sum() >= 2)
    raw = np.where(refused, np.nan, T)
    r = smooth_sequence(t, raw, np.where(refused, np.nan, s), span=span)
    assert np.allclose(r.value, T, rtol=0, atol=1e-7 * max(1.0, np.abs(T).max()))
    assert not r.outlier.any()
    # a frame without data is less certain than with it (removing data never shrinks a posterior variance; one
    # sigma for all, so the stiffness, scaled by the median variance, is the same with and without the gaps)
    s1 = np.full(t.size, s[0])
    gaps, full = (smooth_sequence(t, x, s1, span=span) for x in (raw, T))
    assert (gaps.sigma >= full.sigma * (1 - 1e-9)).all()
    assert (gaps.sigma[refused] > full.sigma[refused]).all()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    n=st.integers(7, 40),
    a=st.floats(1.5, 8.0),
    b=st.floats(-0.2, 0.2),
    sigma=st.floats(0.003, 0.3),
    data=st.data(),
    span=st.floats(1.0, 20.0),
    k=st.floats(2.0, 6.0),
)
def test_a_single_outlier_of_k_sigma_is_flagged_and_bridged(n, a, b, sigma, data, span, k):
    """(With a half-width of at least one photo: a curve that nearly interpolates, span 0.3, predicts a photo
    from its neighbors only to several of its own sigmas, so no single photo can stand out there.)"""
    t = np.arange(n, dtype=float)
    T = a + b * t
    assume(((T >= 1.0) & (T <= 20.0)).all())
    j = data.draw(st.integers(1, n - 2))  # an interior frame: the other frames predict it on both sides
    v = sigma**2 + SIGMA_MODEL**2
    # the leave-one-out prediction's variance is below v for span >= 1 (measured: at most 0.69 v one photo in from
    # the ends), so z >= delta / sqrt(2 v)
    m = data.draw(st.floats(1.5 * k, 40.0 * k))
    delta = m * math.sqrt(v) * data.draw(st.sampled_from([-1, 1]))
    raw = T.copy()
    raw[j] += delta
    r = smooth_sequence(t, raw, np.full(n, sigma), span=span, k=k)
    assert np.flatnonzero(r.outlier).tolist() == [j]
    assert abs(r.z[j]) > k
    assert r.value[j] == pytest.approx(T[j], abs=1e-7 * max(1.0, abs(T[j])))  # bridged by the ramp


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(3, 40), sigma=st.floats(0.003, 0.3), data=st.data(), span=st.floats(0.5, 20.0), k=st.floats(2.0, 6.0)
)
def test_an_offset_below_k_sigma_is_not_an_outlier(n, sigma, data, span, k):
    t = np.arange(n, dtype=float)
    T = 3.0 + 0.05 * t
    j = data.draw(st.integers(0, n - 1))
    raw = T.copy()
    raw[j] += data.draw(st.floats(-0.95, 0.95)) * k * math.sqrt(sigma**2 + SIGMA_MODEL**2)
    r = smooth_sequence(t, raw, np.full(n, sigma), span=span, k=k)
    assert not r.outlier.any()


@settings(max_examples=60, deadline=None)
@given(t=positions(3, 25), data=st.data(), span=st.floats(0.3, 20.0))
def test_the_weights_follow_sigma(t, data, span):
    """Shrinking one frame's sigma moves the curve towards that frame's T, all the way as sigma -> 0."""
    n = t.size
    T = np.array(data.draw(st.lists(st.floats(2.0, 4.0), min_size=n, max_size=n)))
    s = data.draw(sigmas(n))
    j = data.draw(st.integers(0, n - 1))
    gaps = []
    for sj in (0.5, 0.1, 0.02, 0.004, 1e-6):
        s2 = s.copy()
        s2[j] = sj
        r = smooth_sequence(t, T, s2, span=span, k=1e12, sigma_model=0.0, variance_ref=0.01)  # one stiffness
        gaps.append(abs(r.value[j] - T[j]))
    assert all(g2 <= g1 + 1e-9 for g1, g2 in itertools.pairwise(gaps)), gaps
    assert gaps[-1] <= 1e-4


@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 30), data=st.data())
def test_a_majority_of_the_estimates_always_stays(n, data):
    t = np.arange(n, dtype=float)
    T = np.array(data.draw(st.lists(st.floats(1.7, 20.0), min_size=n, max_size=n)))
    r = smooth_sequence(t, T, np.full(n, 0.001), span=1.0, k=2.0)
    assert r.outlier.sum() <= (n - 1) // 2 and r.used.sum() >= n - (n - 1) // 2


def test_three_photos_never_overrule_a_confident_fit():
    """Issue 18's case: a well-fitted photo (T 2.116, sigma 0.05) among three is not replaced by the others'
    extrapolation; it is reported as unconfirmed and its key stays within its own sigma."""
    T, s = [1.3, 2.116, 1.554], [0.06, 0.05, 0.06]
    r = smooth_sequence([1.0, 2.0, 3.0], T, s)
    assert not r.outlier.any()
    assert r.unconfirmed[1]
    for i in range(3):
        assert abs(r.value[i] - T[i]) <= math.hypot(s[i], SIGMA_MODEL) + 1e-12, (i, r.value)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, MIN_SUPPORT), data=st.data())
def test_too_few_photos_have_no_outliers_and_keys_within_their_sigma(n, data):
    t = np.cumsum(np.array(data.draw(st.lists(st.floats(0.5, 5.0), min_size=n, max_size=n))))
    T = np.array(data.draw(st.lists(st.floats(1.0, 20.0), min_size=n, max_size=n)))
    s = np.array(data.draw(st.lists(st.floats(0.001, 0.5), min_size=n, max_size=n)))
    r = smooth_sequence(t, T, s)
    assert not r.outlier.any()
    bound = np.sqrt(s**2 + SIGMA_MODEL**2)
    assert (np.abs(r.value - T)[r.unconfirmed] <= bound[r.unconfirmed] * (1 + 1e-9)).all()


def test_a_photo_far_surer_than_its_neighbours_is_kept_not_replaced():
    """Rule 5: a photo whose own weight in the curve exceeds one half (sigma 0.004 against 0.3) is not an outlier
    however far the others would put it; the same jump with its neighbours' sigma is one."""
    t = np.arange(12.0)
    T = np.full(12, 3.0)
    T[6] = 4.5
    sure = np.full(12, 0.3)
    sure[6] = 0.004
    r = smooth_sequence(t, T, sure, k=3.5)
    assert not r.outlier[6] and r.value[6] == pytest.approx(4.5, abs=0.011)
    r = smooth_sequence(t, T, np.full(12, 0.05), k=3.5)
    assert r.outlier[6] and r.value[6] == pytest.approx(3.0, abs=1e-6)


def test_one_estimate_is_a_constant_and_none_is_refused():
    r = smooth_sequence([1.0, 2.0, 5.0], [np.nan, 3.2, np.nan], [np.nan, 0.05, np.nan])
    assert r.value.tolist() == [3.2, 3.2, 3.2]
    assert np.allclose(r.sigma, math.hypot(0.05, SIGMA_MODEL))
    with pytest.raises(ValueError, match="no frame"):
        smooth_sequence([1.0, 2.0], [np.nan, np.nan], [np.nan, np.nan])
    with pytest.raises(ValueError, match="increasing"):
        smooth_sequence([2.0, 1.0], [3.0, 3.0], [0.1, 0.1])


# --------------------------------------------------------- photos, times, frames
def _touch(folder, *names):
    for n in names:
        (folder / n).write_bytes(b"")


def test_patterns_as_blender_writes_them(tmp_path):
    _touch(
        tmp_path,
        "sky_0001.jpg",
        "sky_0002.jpg",
        "sky_0010.jpg",
        "sky_12345.jpg",
        "sky_01.jpg",
        "sky_00001.jpg",
        "sky_0003.png",
        "other_0004.jpg",
    )
    photos = expand_sequence(tmp_path / "sky_####.jpg")
    assert [p.number for p in photos] == [1, 2, 10, 12345]  # 4 digits zero-padded; longer numbers in full
    assert pattern_of(str(tmp_path / "sky_0010.jpg")) == str(tmp_path / "sky_####.jpg")
    for bad, why in (("sky_##_##.jpg", "one run"), ("none_####.jpg", "no file matches"), ("nope/sky_#.jpg", "no such")):
        with pytest.raises(Exception, match=why):
            expand_sequence(tmp_path / bad)


def test_folders_in_natural_order(tmp_path):
    _touch(tmp_path, "sky_10.jpg", "sky_9.jpg", "sky_100.exr", "notes.txt", ".hidden.jpg", "Sky_11.PNG")
    (tmp_path / "sub.jpg").mkdir()
    assert [os.path.basename(p.path) for p in expand_sequence(tmp_path)] == [
        "sky_9.jpg",
        "sky_10.jpg",
        "Sky_11.PNG",
        "sky_100.exr",
    ]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(Exception, match="no image files"):
        expand_sequence(empty)


def test_times_from_exif_and_from_names(tmp_path):
    import cv2

    _ok, buf = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = buf.tobytes()
    p = tmp_path / "sky_20990101_000000.jpg"
    p.write_bytes(data[:2] + exif_datetime_app1(dt.datetime(2024, 5, 3, 10, 30, 15)) + data[2:])
    assert photo_time(p) == (dt.datetime(2024, 5, 3, 10, 30, 15), "exif")  # EXIF first
    q = tmp_path / "allsky_20240503_103000.jpg"
    q.write_bytes(data)
    assert photo_time(q) == (dt.datetime(2024, 5, 3, 10, 30, 0), "name")
    assert photo_time(tmp_path / "sky_0001.exr") == (None, "none")
    assert time_from_name("cam2_2024-05-03_10-30-00_frame0001.exr") == dt.datetime(2024, 5, 3, 10, 30)
    assert time_from_name("sky_20241340_103000.jpg") is None  # month 13: not a date


def test_frames_in_order_and_by_time():
    t0 = dt.datetime(2024, 5, 3, 9, 0, tzinfo=dt.timezone(dt.timedelta(hours=9)))
    photos = [SkyPhoto(f"p{i}", None, t0 + dt.timedelta(seconds=s)) for i, s in enumerate([0, 10, 20, 20.01, 1e9])]
    assert [s.frame for s in map_frames(photos, start_frame=5)] == [5, 6, 7, 8, 9]
    slots = map_frames(photos, map_by="time", start_frame=1, fps=24.0)
    assert [s.frame for s in slots] == [1, 241, 481, None, None]
    assert "like p2" in slots[3].reason and "outside Blender's frames" in slots[4].reason
    start = t0 - dt.timedelta(seconds=1)
    assert map_frames(photos[:2], map_by="time", start_frame=100, fps=2.0, start_time=start)[1].frame == 122
    with pytest.raises(Exception, match="no time"):
        map_frames([SkyPhoto("a", None, None)], map_by="time")


# ------------------------------------------------------------ the 10-photo proof
@pytest.fixture(scope="module")
def sky_sequence(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sky_sequence")
    return folder, make_sequence(folder, n=10, size=256, refused=(3,), wrong=(6,), wrong_T=7.0)


def _check_proof(r, truth, label):
    by_frame = {f.frame: f for f in r.frames}
    clean = [i for i, t in enumerate(truth) if t["kind"] == "clean"]
    raw_err = [abs(by_frame[i + 1].turbidity - truth[i]["turbidity"]) for i in clean]
    key_err = [abs(by_frame[i + 1].smoothed - truth[i]["turbidity"]) for i in range(len(truth))]
    print(
        f"\n{label}: raw |dT| on the 8 clean photos: max {max(raw_err):.4f}, mean {np.mean(raw_err):.4f}; "
        f"keys |dT| max {max(key_err):.4f} (clean {max(key_err[i] for i in clean):.4f}); at the refused photo "
        f"{key_err[3]:.4f}, at the outlier {key_err[6]:.4f} (its raw T {by_frame[7].turbidity:.3f}, z "
        f"{by_frame[7].z:.1f}); {r.seconds:.2f} s"
    )
    assert [f.frame for f in r.frames] == list(range(1, 11))
    assert max(raw_err) <= ACCURACY, "the estimator's own accuracy on these photos"
    assert max(key_err) <= ACCURACY, "every key, bridged ones included, within the estimator's accuracy"
    assert by_frame[4].status == "refused" and by_frame[4].bridged  # a grey sky: no sun in it, and uniform
    assert ("uniform" if label == "geo" else "no sun") in by_frame[4].reason
    assert by_frame[7].status == "outlier" and by_frame[7].bridged and abs(by_frame[7].turbidity - 7.0) < 0.5
    assert [f.status for f in r.frames].count("ok") == 8
    assert all(f.sun_source == ("geo" if label == "geo" else "image") for f in r.frames if f.status == "ok")
    assert r.counts() == {"ok": 8, "outlier": 1, "refused": 1, "skipped": 0}
    assert any("refused" in w for w in r.warnings) and any("outlier" in w for w in r.warnings)


def test_ten_photo_ramp_with_the_sun_from_place_and_time(sky_sequence, tmp_path):
    folder, truth = sky_sequence
    plot = tmp_path / "plot.png"
    r = estimate_sequence(
        folder / "sky_####.jpg",
        EstimateOptions(latitude=LAT, longitude=LON),
        SequenceOptions(utc_offset_h=UTC_OFFSET_H),
        diagnostics=plot,
    )
    _check_proof(r, truth, "geo")
    assert r.frames[0].time == "2024-05-03T09:00:00+09:00" and r.frames[0].time_source == "exif"
    for f, t in zip(r.frames, truth, strict=True):
        if f.status == "ok":
            assert f.sun_zenith_deg == pytest.approx(t["sun_zenith_deg"], abs=1e-6)
    import cv2

    img = cv2.imread(str(plot))
    assert img is not None and img.shape[1] == 960 and r.diagnostics == str(plot)


def test_ten_photo_ramp_with_the_sun_found_in_each_image(sky_sequence):
    folder, truth = sky_sequence
    r = estimate_sequence(folder, EstimateOptions(), SequenceOptions())
    _check_proof(r, truth, "image")
    for f, t in zip(r.frames, truth, strict=True):
        if f.status == "ok":
            assert abs(f.sun_zenith_deg - t["sun_zenith_deg"]) < 1.0


def test_cli_maps_by_time_and_prints_one_json_object(sky_sequence, tmp_path, capsys):
    folder, truth = sky_sequence
    rc = main(
        [
            "estimate-sequence",
            str(folder / "sky_####.jpg"),
            "--json",
            "--lat",
            str(LAT),
            "--lon",
            str(LON),
            "--utc-offset",
            str(UTC_OFFSET_H),
            "--map-by",
            "time",
            "--fps",
            str(1 / STEP_S),
            "--start-frame",
            "101",
            "--diagnostics",
            str(tmp_path / "d.png"),
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 0, err
    r = json.loads(out)
    assert [f["frame"] for f in r["frames"]] == list(range(101, 111)) and r["frame_range"] == [101, 110]
    assert [f["status"] for f in r["frames"]][3] == "refused" and r["frames"][6]["status"] == "outlier"
    assert all(abs(f["smoothed"] - t["turbidity"]) <= ACCURACY for f, t in zip(r["frames"], truth, strict=True))
    assert r["filter"]["outlier_sigma"] == 3.5 and r["map_by"] == "time" and os.path.isfile(r["diagnostics"])
    lines = err.strip().splitlines()
    assert len(lines) == 2 and all(ln.startswith("kasumi estimate-sequence: warning:") for ln in lines)


def test_cli_exit_codes_and_one_line_errors(sky_sequence, tmp_path, capsys):
    folder, _ = sky_sequence
    grey = tmp_path / "grey"
    make_sequence(grey, n=3, size=96, refused=(0, 1, 2), wrong=())
    cases = [
        (
            ["estimate-sequence", str(grey), "--lat", str(LAT), "--lon", str(LON), "--utc-offset", "9"],
            3,
            "refused every photo",
        ),
        (["estimate-sequence", str(tmp_path / "none_####.jpg")], 2, "no file matches"),
        (["estimate-sequence", str(folder), "--lat", str(LAT), "--lon", str(LON)], 2, "has no UTC offset"),
        (["estimate-sequence", str(folder), "--lat", str(LAT)], 2, "both --lat and --lon"),
        (["estimate-sequence", str(folder), "--map-by", "random"], 2, "--map-by 'random': use one of order, time"),
        (["estimate-sequence", str(folder), "--fps", "0"], 2, "--fps 0: expected a value in"),
        (["estimate-sequence", str(folder), "--outlier-sigma", "1"], 2, "--outlier-sigma 1: expected"),
        (["estimate-sequence", str(folder), "--start-time", "2024-05-03T09:00:00"], 2, "no UTC offset"),
        (["estimate-sequence", str(folder), "--diagnostics", str(folder / "sky_0001.jpg")], 2, "refusing to overwrite"),
    ]
    before = {p: os.path.getmtime(folder / p) for p in os.listdir(folder)}
    for argv, code, text in cases:
        rc = main(argv)
        _out, err = capsys.readouterr()
        lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
        assert rc == code and len(lines) == 1 and text in lines[0] and "Traceback" not in err, (argv, rc, err)
    assert {p: os.path.getmtime(folder / p) for p in os.listdir(folder)} == before, "inputs are never touched"


def test_cli_options_are_the_schemas():
    import argparse

    from core import options as O
    from core.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    acts = {a.dest: a for a in sub.choices["estimate-sequence"]._actions}
    for opt in O.options_for("estimate-sequence"):
        assert tuple(acts[opt.key].option_strings) == opt.flags and acts[opt.key].help.startswith(opt.help)
    assert {"map_by", "start_frame", "fps", "start_time", "utc_offset_h", "smoothing", "outlier_sigma"} <= set(acts)
    assert "time" not in acts, "each photo's own time, never one --time"
    defaults = SequenceOptions()
    for key in ("map_by", "start_frame", "fps", "smoothing", "outlier_sigma"):
        assert getattr(defaults, key) == O.option(key).default


# ------------------------------------------------------------------ the workers
GEO_OPTIONS = EstimateOptions(latitude=LAT, longitude=LON)


def _values(r):
    """A result's frames without their timings (what --workers must give bit for bit)."""
    return [{k: v for k, v in f.to_dict().items() if k != "seconds"} for f in r.frames]


@pytest.fixture(scope="module")
def one_process(sky_sequence):
    folder, _ = sky_sequence
    return estimate_sequence(
        folder / "sky_####.jpg", GEO_OPTIONS, SequenceOptions(utc_offset_h=UTC_OFFSET_H), workers=1
    )


def _with_workers(sky_sequence, workers, **kw):
    folder, _ = sky_sequence
    seq = SequenceOptions(utc_offset_h=UTC_OFFSET_H)
    return estimate_sequence(folder / "sky_####.jpg", GEO_OPTIONS, seq, workers=workers, **kw)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and the fork server: Linux")
def test_the_cli_forks_its_workers_from_one_thread_and_a_threaded_caller_uses_the_fork_server(
    sky_sequence, one_process
):
    import subprocess
    import threading

    from core.sequence import pool

    probe = (
        "import core.cli.main, sys; from core.cli.main import build_parser; build_parser()\n"
        "from core.sequence.pool import start_workers, threads_running\n"
        "with start_workers(2) as w: print(w.start_method, threads_running())"
    )
    env = {**os.environ, "PYTHONPATH": os.path.dirname(os.path.dirname(os.path.abspath(__file__)))}
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(name, None)  # as a user's shell has them: the CLI pins them itself
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0 and p.stdout.split() == ["fork", "1"], (p.stdout, p.stderr)
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert pool.threads_running() >= 2
        with pool.start_workers(2) as w:
            assert w.start_method == "forkserver", "never a fork of a process that runs threads"
            r = _with_workers(sky_sequence, w)
    finally:
        stop.set()
        t.join()
    assert _values(r) == _values(one_process), "the fork server's workers give the same values bit for bit"


def test_a_worker_that_never_starts_leaves_every_photo_to_this_process(sky_sequence, one_process):
    """Dynamic hand-out: a worker that is late (here: stopped before it could take a photo) takes none."""
    import signal

    from core.sequence import pool

    seen = []
    with pool.start_workers(2) as w:
        os.kill(w._procs[0].pid, signal.SIGSTOP)
        r = _with_workers(sky_sequence, w, progress=lambda f, m: seen.append(m))
    assert _values(r) == _values(one_process)
    assert len(seen) == 10 and seen[-1].startswith("photo 10/10"), seen


def test_the_photos_of_a_worker_that_dies_are_estimated_here(sky_sequence, one_process):
    import signal

    from core.sequence import pool

    seen = []
    with pool.start_workers(2) as w:
        pid = w._procs[0].pid

        def progress(fraction, message):
            if not seen:
                os.kill(pid, signal.SIGKILL)  # after the first photo: it may have taken one and not answered
            seen.append(message)

        r = _with_workers(sky_sequence, w, progress=progress)
    assert _values(r) == _values(one_process)
    assert len(seen) == 10, "each photo once"


def test_workers_two_and_three_give_the_same_values_in_order(sky_sequence, one_process):
    for n in (2, 3):
        r = _with_workers(sky_sequence, n)
        assert _values(r) == _values(one_process), n
        assert [f.frame for f in r.frames] == list(range(1, 11))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and SIGSTOP")
def test_ctrl_c_at_the_terminal_stops_every_process_and_prints_one_line(tmp_path):
    """A terminal's Ctrl-C goes to the whole process group, the workers too: they ignore it (no traceback of
    theirs), the command exits 130 with one line, ends them (none left over) and keeps whole records only."""
    import signal
    import subprocess
    import time

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for n in (8, 16, 24):  # more photos where a loaded machine let the run finish before it was stopped
        folder, rec = tmp_path / f"sky{n}", tmp_path / f"rec{n}"
        make_sequence(folder, n=n, size=160, refused=(), wrong=())
        args = [sys.executable, "-m", "core", "estimate-sequence", str(folder / "sky_####.jpg"), "--lat", str(LAT)]
        args += ["--lon", str(LON), "--utc-offset", str(UTC_OFFSET_H), "--json", "--workers", "2"]
        args += ["--frame-dir", str(rec)]
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # not inherited as ignored
        try:
            proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env={**os.environ, "PYTHONPATH": root}, start_new_session=True)  # fmt: skip
        finally:
            signal.signal(signal.SIGINT, previous)
        t0 = time.monotonic()
        while not (rec.is_dir() and any(f.endswith(".json") for f in os.listdir(rec))) and time.monotonic() - t0 < 120:
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGSTOP)  # the whole group waits while Ctrl-C is queued for every process
        os.killpg(proc.pid, signal.SIGINT)
        os.killpg(proc.pid, signal.SIGCONT)
        out, err = proc.communicate(timeout=120)
        if proc.returncode != 0:
            break
    assert proc.returncode == 130 and out == "" and err.strip() == "kasumi: interrupted", (proc.returncode, err)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail("a worker outlived the interrupted command")
    kept = sorted(os.listdir(rec))
    assert kept and len(kept) < n and all(k.endswith(".json") and not k.startswith(".") for k in kept), kept
    for k in kept:
        json.loads((rec / k).read_text())


def test_when_no_worker_can_start_this_process_estimates_every_photo(sky_sequence, one_process, monkeypatch):
    import multiprocessing

    from core.sequence import pool

    real = multiprocessing.get_context("spawn")

    class NoProcesses:  # a process limit reached: fork fails with EAGAIN
        Value, Pipe = real.Value, real.Pipe

        def get_start_method(self):
            return "fork"

        def Process(self, *a, **k):  # (multiprocessing's name)
            raise BlockingIOError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(pool, "_context", NoProcesses)
    with pool.start_workers(2) as w:
        assert w._procs == []
        r = _with_workers(sky_sequence, w)
    assert _values(r) == _values(one_process)


@pytest.mark.parametrize("workers", [None, 1, 2])
def test_a_sequence_runs_each_photos_members_in_its_own_process(sky_sequence, workers, monkeypatch):
    """The photos are the sequence's parallelism: every photo this process estimates runs its ensemble members
    one after another (core.threads.one_core), for every --workers."""
    import core.estimation
    from core import threads
    from core.estimation import members

    seen = []
    real = core.estimation.estimate_turbidity

    def spy(*a, **kw):
        seen.append(members.member_processes())
        return real(*a, **kw)

    monkeypatch.setattr(core.estimation, "estimate_turbidity", spy)  # what each photo's estimate calls
    monkeypatch.setattr(threads, "threads_running", lambda: 1)  # as if this process could fork
    monkeypatch.setattr(threads, "others_running", lambda: 0)
    monkeypatch.setattr(threads, "available_cpus", lambda: 2)
    assert members.member_processes() == 2  # outside a sequence it would fork
    _with_workers(sky_sequence, workers)
    assert seen and set(seen) == {1}, seen
