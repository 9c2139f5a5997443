"""The estimator's fast paths (issue 22) against their slow references: the coarse-to-fine first pass of
the consensus against the exhaustive one, its partial-sort medians and incremental sorts against full
sorts, and a grey sky refused from member 0 alone against the same sky refused after the whole ensemble.
No timings here (the speed is measured by ``python -m benchmarks estimate``)."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import KasumiEstimationError
from core.estimation import EstimateOptions, estimate_turbidity
from core.estimation import ensemble as ensemble_module
from core.estimation import fit as F
from core.estimation.checks import is_grey
from core.estimation.ensemble import ENSEMBLE_RIVAL
from core.estimation.fit import chroma_model, log_luminance_model, ransac
from core.estimation.sampling import dome_directions
from core.io import rgb_to_XYZ_matrix
from core.sky import angle_between

XYZ_TO_RGB = np.linalg.inv(rgb_to_XYZ_matrix("sRGB"))


def sorted_median(v, mask):
    """The medians by a full sort of each row (the implementation the partial sort replaced)."""
    G, n = v.shape
    k = mask.sum(axis=1)
    lo, hi = np.clip((k - 1) // 2, 0, n - 1), np.clip(k // 2, 0, n - 1)
    w = np.where(mask, v, np.inf)
    w.sort(axis=1)
    med = 0.5 * (w[np.arange(G), lo].astype(np.float64) + w[np.arange(G), hi])
    return np.where((k > 0) & np.isfinite(med), med, 0.0)


@settings(max_examples=200, deadline=None)
@given(
    G=st.integers(1, 6),
    n=st.integers(1, 50),
    nan=st.floats(0.0, 0.5),
    keep=st.floats(0.0, 1.0),
    coarse=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_partial_sort_medians_are_the_sorted_medians(G, n, nan, keep, coarse, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(G, n)).astype(np.float32)
    if coarse:
        v = np.round(v, 1)  # ties
    v[rng.random((G, n)) < nan] = np.nan  # the model has no colour there
    mask = rng.random((G, n)) < keep
    assert np.array_equal(F._row_medians(v, mask), sorted_median(v, mask))


@settings(max_examples=100, deadline=None)
@given(G=st.integers(0, 8), n=st.integers(1, 80), drift=st.floats(0.0, 2.0), seed=st.integers(0, 2**32 - 1))
def test_property_incremental_row_sort_is_the_sort(G, n, drift, seed):
    rng = np.random.default_rng(seed)
    base = rng.normal(size=n)
    u = (base[None, :] + drift * rng.normal(size=(G, n)).cumsum(axis=0)).astype(np.float32)
    assert np.array_equal(F._merged_rows(u), np.sort(u, axis=1))  # numpy 1.x's path
    assert np.array_equal(F._sorted_rows(u), np.sort(u, axis=1))


def sky_samples(T, sun_zenith, clouds, second, seed, n=1500):
    """ln Y and chromaticity of a Preetham sky of ``T`` at dome samples with 1 % noise, a fraction
    ``clouds`` of them bright grey clouds and a fraction ``second`` a sky of another T (a rival basin)."""
    rng = np.random.default_rng(seed)
    z, a = dome_directions(n, math.radians(80), seed % 7)
    g = angle_between(z, a, sun_zenith, 0.4)
    keep = g > math.radians(10)
    z, a, g = z[keep], a[keep], g[keep]
    l = log_luminance_model(T, z, g) + 0.01 * rng.standard_normal(len(z))
    c = chroma_model(T, z, g, sun_zenith, XYZ_TO_RGB) + np.array([0.05, -0.1])
    other = rng.random(len(z)) < second
    T2 = T * 2.2 if T < 8 else T / 2.2
    l[other] = log_luminance_model(T2, z[other], g[other]) + 0.01 * rng.standard_normal(other.sum())
    c[other] = chroma_model(T2, z[other], g[other], sun_zenith, XYZ_TO_RGB) + np.array([0.05, -0.1])
    cloud = rng.random(len(z)) < clouds
    l[cloud] += np.log(rng.uniform(1.3, 3.0, cloud.sum()))
    c[cloud] = 0.0
    return l, c, z, g


def first_passes(l, c, z, g, sz):
    lo, hi = 1.65, 20.0
    grid = F.turbidity_grid(lo, hi, 121)
    tab = F._ransac_tables(np.asarray(l, float), c, z, g, sz, grid, XYZ_TO_RGB, True)
    every = F._grid_hypotheses(tab, l, z, g, exhaustive=True)
    fast = F._grid_hypotheses(tab, l, z, g)
    return every, fast


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    T=st.floats(1.8, 15.0),
    sun_zen=st.floats(10.0, 80.0),
    clouds=st.floats(0.0, 0.6),
    second=st.sampled_from([0.0, 0.2, 0.45]),
    seed=st.integers(0, 10**6),
)
def test_property_coarse_to_fine_first_pass_finds_the_exhaustive_basins(T, sun_zen, clouds, second, seed):
    """The same basin peaks, with the same first-pass inliers, as the first pass at every T of the grid,
    and the same rival where it decides the ensemble (:func:`assert_same_rival`); fewer rows searched."""
    sz = math.radians(sun_zen)
    l, c, z, g = sky_samples(T, sz, clouds, second, seed)
    every, fast = first_passes(l, c, z, g, sz)
    assert [p for p, _ in fast[0]] == [p for p, _ in every[0]]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(fast[0], every[0], strict=True))
    assert_same_rival(fast[3], every[3])
    assert every[1] == 121 and fast[1] < 121


def assert_same_rival(fast, every):
    """The rival basin's count, as the exhaustive pass finds it where it can run the ensemble (>= 0.5);
    a weaker one is searched on the coarse rows only, and stays below 0.5 (the same decision)."""
    if every >= ENSEMBLE_RIVAL or fast >= ENSEMBLE_RIVAL:
        assert fast == pytest.approx(every, abs=1e-3)
    else:
        assert fast < ENSEMBLE_RIVAL


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coarse_to_fine_consensus_is_the_exhaustive_consensus(seed):
    """The whole consensus from either first pass: the same inliers and the same final fit."""
    sz = math.radians(45)
    l, c, z, g = sky_samples(3.0, sz, 0.35, 0.3, seed)
    a = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB, every_row=True)
    b = ransac(l, c, z, g, sz, 1.65, 20.0, xyz_to_rgb=XYZ_TO_RGB)
    assert np.array_equal(a.inliers, b.inliers) and a.candidates == b.candidates
    assert b.fit.turbidity == a.fit.turbidity and b.fit.sigma == a.fit.sigma
    assert b.iterations < a.iterations == 121  # rows searched


SKIPPD = Path(__file__).resolve().parents[1] / "sample_scenes" / "sky_photos" / "stanford_skippd_20170520080000.jpg"
UCEEB = SKIPPD.parent / "uceeb_20180321085500_11.jpg"


def test_coarse_to_fine_on_the_photo_every_member(monkeypatch):
    """On the SKIPP'D photo (five members, basins four to ten rows apart): every member's
    coarse-to-fine first pass, each searching the grid as member 0 does, finds the exhaustive pass's
    basins and rival."""
    from core.estimation import consensus

    photo = SKIPPD
    monkeypatch.setattr(consensus, "_start_rows", lambda run: None)  # members 1-4 search the grid too
    seen = []
    real = F._grid_hypotheses

    def both(tab, l, theta, gamma, exhaustive=False):
        every = real(tab, l, theta, gamma, exhaustive=True)
        fast = real(tab, l, theta, gamma)
        seen.append((every, fast))
        return fast

    monkeypatch.setattr(F, "_grid_hypotheses", both)
    estimate_turbidity(str(photo), EstimateOptions(sun_pixel=(354, 681)))
    assert len(seen) == 5
    for every, fast in seen:
        assert [p for p, _ in fast[0]] == [p for p, _ in every[0]]
        assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(fast[0], every[0], strict=True))
        assert_same_rival(fast[3], every[3])
        assert fast[1] < every[1]


def ransac_calls(monkeypatch):
    """Every consensus search of an estimate: (start_rows given, the grid, the result)."""
    calls = []
    real = F.ransac

    def spy(*a, **k):
        R = real(*a, **k)
        calls.append((k.get("start_rows"), R.tables["grid"], R))
        return R

    monkeypatch.setattr(F, "ransac", spy)
    return calls


@pytest.mark.parametrize("photo, kw", [(SKIPPD, {}), (UCEEB, {"sun_pixel": (415.0, 1235.0)})], ids=["skippd", "uceeb"])
def test_members_start_from_member_0s_basins(monkeypatch, photo, kw):
    """Members 1-4 refine their own samples from the rows where member 0's search started its refinements
    (ensemble._basins) instead of searching the T grid, and the answer stays within 0.1 sigma of the one
    each member's own search gives (issue 22's stability rule), with sigma within 10 %."""
    from core.estimation import consensus

    calls = ransac_calls(monkeypatch)
    shared = estimate_turbidity(str(photo), EstimateOptions(**kw))
    assert len(calls) == 5 and calls[0][0] is None and calls[0][2].iterations > 10
    rows = [int(c[0]) for c in calls[0][2].candidates]
    for start, grid, R in calls[1:]:
        assert start == rows and R.iterations == len(rows)  # the first pass at those rows only
        assert np.array_equal(grid, calls[0][1])  # a sun moved one pixel keeps the T range here
    calls.clear()
    monkeypatch.setattr(consensus, "_start_rows", lambda run: None)
    own = estimate_turbidity(str(photo), EstimateOptions(**kw))
    assert all(start is None for start, _, _ in calls)
    assert abs(shared["turbidity"] - own["turbidity"]) <= 0.1 * own["turbidity_sigma"]
    assert shared["turbidity_sigma"] == pytest.approx(own["turbidity_sigma"], rel=0.1)
    assert shared["ensemble_rival"] == own["ensemble_rival"] == calls[0][2].rival  # member 0's: it ran the ensemble
    assert shared["ensemble_turbidities"][0] == own["ensemble_turbidities"][0]  # member 0 unchanged


def test_a_member_start_row_is_the_nearest_of_its_own_grid():
    """A member whose T range differs from member 0's (a sun moved one pixel near the horizon changes the
    model's valid range) starts at the rows of its own grid nearest member 0's basins, each once."""
    from dataclasses import replace

    from core.estimation import consensus
    from core.estimation.state import Run

    grid = F.turbidity_grid(1.7, 20.0)
    run = replace(Run(EstimateOptions()), member=2, t_range=(1.7, 20.0), basins=(grid[10] * 1.004, grid[40], grid[40]))
    assert consensus._start_rows(run) == [10, 40]
    assert consensus._start_rows(replace(run, member=0)) is None
    assert consensus._start_rows(replace(run, basins=())) is None


@settings(max_examples=300, deadline=None)
@given(photo=st.floats(-1.0, 3.0), model=st.floats(-1.0, 3.0), margin=st.floats(0.05, 1.0))
def test_property_an_early_grey_sky_is_grey(photo, model, margin):
    """A sky grey with the thresholds tightened is grey with the thresholds themselves: a refusal from
    member 0 alone is one the acceptance stage makes of member 0."""
    if is_grey(photo, model, margin=margin):
        assert is_grey(photo, model)


def words(message):
    return re.sub(r"-?\d+(\.\d+)?", "#", message)


def refusal(path, **kw):
    with pytest.raises(KasumiEstimationError) as exc:
        estimate_turbidity(path, EstimateOptions(projection="equirectangular", **kw))
    return str(exc.value)


@pytest.mark.hdri
@pytest.mark.parametrize("name", ["city", "night"])
def test_grey_sky_refused_from_member_0_as_after_the_ensemble(name, monkeypatch):
    """bpy's overcast city and night skies: refused from member 0 alone (the perturbed members do not
    run) with the words, and exit code, of the refusal after all five members (the figures are then
    member 0's, not the median member's)."""
    from hdri import hdri_path

    path = str(hdri_path(name))
    members = []
    real = ensemble_module._run_member

    def counted(run, member):
        members.append(member)
        return real(run, member)

    monkeypatch.setattr(ensemble_module, "_run_member", counted)
    early = refusal(path)
    assert members == [0]
    monkeypatch.setattr(ensemble_module, "will_be_grey", lambda run: False)  # the full path
    members.clear()
    full = refusal(path)
    assert members == [0, 1, 2, 3, 4]
    assert "grey" in early and words(early) == words(full)


@pytest.mark.hdri
def test_clear_skies_are_not_grey_early(monkeypatch):
    """The margin (``checks.EARLY_GREY_MARGIN``): bpy's sunset (five members) keeps its ensemble."""
    from hdri import hdri_path

    members = []
    real = ensemble_module._run_member
    monkeypatch.setattr(ensemble_module, "_run_member", lambda run, m: members.append(m) or real(run, m))
    r = estimate_turbidity(str(hdri_path("sunset")), EstimateOptions(projection="equirectangular"))
    assert members == [0, 1, 2, 3, 4] and len(r["ensemble_turbidities"]) == 5


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    T=st.floats(1.8, 15.0),
    sun_zen=st.floats(10.0, 80.0),
    clouds=st.floats(0.0, 0.6),
    rows=st.lists(st.integers(0, 120), min_size=1, max_size=4),
    seed=st.integers(0, 10**6),
)
def test_property_start_rows_tabulate_only_their_colour_and_test_the_same(T, sun_zen, clouds, rows, seed):
    """A member that starts from member 0's rows (``ransac(start_rows=...)``) tabulates the chromaticity at those
    rows' nearest coarse rows only: its first pass there (inliers, costs) equals the one on the whole table."""
    sz = math.radians(sun_zen)
    l, c, z, g = sky_samples(T, sz, clouds, 0.2, seed)
    grid = F.turbidity_grid(1.65, 20.0, 121)
    r = np.asarray(rows, dtype=np.intp)
    whole = F._ransac_tables(np.asarray(l, float), c, z, g, sz, grid, XYZ_TO_RGB, True)
    some = F._ransac_tables(np.asarray(l, float), c, z, g, sz, grid, XYZ_TO_RGB, True, r)
    assert len(some["C0"]) == len(np.unique(whole["nearest"][r])) < len(whole["C0"])
    a, b = F._first_pass_rows(whole, l, z, g, r), F._first_pass_rows(some, l, z, g, r)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    other = np.setdiff1d(np.arange(121), np.flatnonzero(np.isin(whole["nearest"], whole["nearest"][r])))
    assert (some["nearest"][other] == -1).all()  # a row never tabulated cannot be read by mistake
    with pytest.raises(AssertionError):
        F._first_pass_rows(some, l, z, g, other[:1])
