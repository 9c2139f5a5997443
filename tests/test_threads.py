"""core.threads: the second core's rule and the halves (one thread more, joined; the whole's values)."""

import threading

import numpy as np
import pytest
from hypothesis import given, settings

from core import threads
from tests.test_io_images import CODED_BLOCKS


@pytest.fixture
def free(monkeypatch):
    """As if a second core were free (the machine running the tests may be busy)."""
    monkeypatch.setattr(threads, "available_cpus", lambda: 2)
    monkeypatch.setattr(threads, "others_running", lambda: 0)


def _spy_threads(monkeypatch) -> list:
    names = []
    real = threading.Thread.start

    def start(self):
        names.append(self.name)
        real(self)

    monkeypatch.setattr(threading.Thread, "start", start)
    return names


def test_halves_cover_the_range_once_on_two_threads_and_end_joined(free, monkeypatch):
    started = _spy_threads(monkeypatch)
    seen = []
    before = threading.active_count()
    threads.in_halves(lambda a, b: seen.append((a, b, threading.current_thread().name)), 10, 4)
    assert sorted(seen)[0][:2] == (0, 4) and sorted(seen)[1][:2] == (4, 10)  # the second half from a multiple of 4
    assert {s[2] for s in seen} == {threading.current_thread().name, "kasumi-half"}
    assert started == ["kasumi-half"] and threading.active_count() == before


@pytest.mark.parametrize(
    "rule",
    ["one_core", "one_cpu", "busy"],
)
def test_no_second_thread_where_no_core_is_free(free, monkeypatch, rule):
    started = _spy_threads(monkeypatch)
    seen = []
    if rule == "one_cpu":
        monkeypatch.setattr(threads, "available_cpus", lambda: 1)
    if rule == "busy":
        monkeypatch.setattr(threads, "others_running", lambda: 1)
    if rule == "one_core":
        with threads.one_core():
            assert not threads.spare_core()
            threads.in_halves(lambda a, b: seen.append((a, b)), 10)
        assert threads.spare_core()  # the rule ends with the block
    else:
        assert not threads.spare_core()
        threads.in_halves(lambda a, b: seen.append((a, b)), 10)
    assert seen == [(0, 10)] and started == []


def test_a_range_too_short_to_halve_runs_here(free, monkeypatch):
    started = _spy_threads(monkeypatch)
    seen = []
    threads.in_halves(lambda a, b: seen.append((a, b)), 3, 4)  # no multiple of 4 inside (0, 3)
    threads.in_halves(lambda a, b: seen.append((a, b)), 1)
    assert seen == [(0, 3), (0, 1)] and started == []


@pytest.mark.parametrize("which", ["first", "second"])
def test_an_error_in_either_half_is_raised_here_after_the_join(free, which):
    done = []

    def job(a, b):
        if (a == 0) == (which == "first"):
            raise ValueError(which)
        done.append((a, b))

    before = threading.active_count()
    with pytest.raises(ValueError, match=which):
        threads.in_halves(job, 8)
    assert done and threading.active_count() == before


@settings(max_examples=40, deadline=None)
@given(**CODED_BLOCKS)
def test_property_reduced_copies_in_halves_are_the_whole_bit_for_bit(f, h, w, channels, deep, seed):
    """The reduced copy of coded pixels (io.images._reduce_codes, strip by strip) made in two halves on two
    threads equals the copy made in one thread."""
    import cv2

    from core.io import images
    from core.io.colour import decode_lut

    rng = np.random.default_rng(seed)
    full = 65535 if deep else 255
    codes = rng.integers(0, full + 1, (h * f, w * f, channels)).astype(np.uint16 if deep else np.uint8)
    bits = 16 if deep else 8
    px = images.CodedPixels(codes, decode_lut(bits, "srgb", None), 0.98 * full, "p", bits, channels)
    with threads.one_core():
        lin1, sat1 = images._reduce_codes(cv2, px, codes, f)
    old = threads.available_cpus, threads.others_running, threading.Thread.start
    started = []

    def start(self):
        started.append(self.name)
        old[2](self)

    # a free core, and the threads counted (hypothesis runs many examples under one test: no monkeypatch fixture)
    threads.available_cpus, threads.others_running, threading.Thread.start = (lambda: 2), (lambda: 0), start
    try:
        lin2, sat2 = images._reduce_codes(cv2, px, codes, f)
    finally:
        threads.available_cpus, threads.others_running, threading.Thread.start = old
    assert len(started) == (h >= 2 * images.REDUCE_STRIP_ROWS)  # halved wherever each half has a strip
    np.testing.assert_array_equal(lin2, lin1)
    np.testing.assert_array_equal(sat2, sat1)
