"""
Consistent brackets: one sky, one camera position
=================================================

A bracket's photos must show the same sky from the same place: then, on the
pixels unclipped in two of them, their linear values differ by the exposure
ratio alone (and the response's error, a few per cent). Two different skies,
or a camera moved between shots, put the same pixel on different things: the
ratios scatter far from the exposure ratio. Before :func:`core.io.hdr.load_bracket`
merges, :func:`consistent_photos` compares every pair of photos that share
enough unclipped pixels and

- leaves out a photo that disagrees with the others while they agree among
  themselves (named in the notes and the JSON's ``left_out``);
- refuses the bracket (:class:`KasumiEstimationError`, exit 3) naming the two
  photos when no such majority exists (two photos of two skies, say).

A pair disagrees when more than :data:`MAX_DISAGREEING` of its shared pixel
values lie more than a factor :data:`RATIO_TOLERANCE` from the pair's exposure
ratio as the pixels themselves give it (their median ratio: a response or an
exposure time off shifts every ratio alike, and is not taken for another sky;
a wrong time is :func:`core.io.hdr.exposure_times`' to refuse).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiEstimationError

__all__ = ["MAX_DISAGREEING", "MIN_SHARED", "RATIO_TOLERANCE", "consistent_photos", "pair_disagreement"]

Codes = NDArray[np.unsignedinteger[Any]]
"""A photo's integer codes (h, w, 3), as :class:`core.io.hdr.Bracket` holds them."""
Linearize = Callable[[Codes], NDArray[np.float32]]

RATIO_TOLERANCE = 1.5
"""A shared pixel value agrees when its ratio is within this factor of the pair's exposure ratio."""

MAX_DISAGREEING = 0.1
"""A pair of photos disagrees when more than this share of its shared pixel values do not agree (one sky
gives at most 1 % in the tests, the tone curves of tests/test_hdr_brackets.py included; two skies 65 %)."""

MIN_SHARED = 200
"""Fewest shared unclipped pixel values for a pair to be compared at all."""

_TRUSTED = (16 / 255, 0.92)
"""Codes (fractions of full scale) compared: clear of the noise floor and of the clipping shoulder."""


def pair_disagreement(
    lin_a: NDArray[np.floating[Any]], lin_b: NDArray[np.floating[Any]], ok: NDArray[np.bool_]
) -> float | None:
    """Share of the values ``ok`` in both whose ratio ``b / a`` is beyond :data:`RATIO_TOLERANCE` of the pair's
    exposure ratio (their median ratio); None when they share fewer than :data:`MIN_SHARED`.

    >>> a = np.linspace(0.1, 0.5, 1000)
    >>> pair_disagreement(a, 4 * a, np.ones(1000, bool))
    0.0
    >>> pair_disagreement(a, 4 * a[::-1], np.ones(1000, bool)) > 0.5
    True
    """
    if int(np.count_nonzero(ok)) < MIN_SHARED:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(lin_b[ok] / lin_a[ok])
    r = r[np.isfinite(r)]
    if r.size < MIN_SHARED:
        return None
    # about the pair's own median ratio: a response or a time off shifts the ratios alike, another sky
    # or a moved camera scatters them
    r = r - float(np.median(r))
    bad = ~(np.abs(r) <= math.log(RATIO_TOLERANCE))
    return float(np.count_nonzero(bad)) / float(r.size)


def _disagreements(codes: Sequence[Codes], full: int, linearize: Linearize) -> dict[tuple[int, int], float]:
    """``{(i, j): share}`` for every pair of photos that shares enough trusted values."""
    lo, hi = (int(math.ceil(x * full)) for x in _TRUSTED)
    step = max(1, min(codes[0].shape[:2]) // 96)  # about 100 x 100 pixels: thousands of values, a few ms
    small = [c[::step, ::step] for c in codes]
    lin = [linearize(c) for c in small]
    trusted = [(c >= lo) & (c <= hi) for c in small]
    out: dict[tuple[int, int], float] = {}
    for i in range(len(codes)):
        for j in range(i + 1, len(codes)):
            share = pair_disagreement(lin[i], lin[j], trusted[i] & trusted[j])
            if share is not None:
                out[(i, j)] = share
    return out


def consistent_photos(
    codes: Sequence[Codes], paths: Sequence[str | os.PathLike[str]], full: int, linearize: Linearize
) -> tuple[list[int], list[str]]:
    """``(indices kept, notes)``: the photos that agree with each other; KasumiEstimationError when none agree.

    ``codes``: each photo's integer codes; ``linearize(codes)`` their linear values.
    """
    pairs = _disagreements(codes, full, linearize)
    bad = {p: s for p, s in pairs.items() if s > MAX_DISAGREEING}
    if not bad:
        return list(range(len(codes))), []
    name = [Path(p).name for p in paths]
    odd = [k for k in range(len(codes)) if _is_odd_one(k, pairs, bad)]
    if len(odd) == 1 and len(codes) >= 3:
        k = odd[0]
        worst = max(s for p, s in bad.items() if k in p)
        note = (
            f"{name[k]}: left out of the merge: {100 * worst:.0f} % of its unclipped pixels disagree with the other "
            f"photos beyond their exposure ratio (another sky, or the camera moved)"
        )
        return [i for i in range(len(codes)) if i != k], [note]
    (i, j), share = max(bad.items(), key=lambda kv: kv[1])
    raise KasumiEstimationError(
        f"{name[i]} and {name[j]} are not one bracket: {100 * share:.0f} % of the pixels unclipped in both differ by "
        f"more than a factor {RATIO_TOLERANCE:g} from their exposure ratio (another sky, or the camera moved); "
        "give photos of one sky taken from one place"
    )


def _is_odd_one(k: int, pairs: dict[tuple[int, int], float], bad: dict[tuple[int, int], float]) -> bool:
    """Photo ``k`` disagrees with every photo it is compared with, and the other photos agree among themselves."""
    mine = [p for p in pairs if k in p]
    others = [p for p in pairs if k not in p]
    return bool(mine) and all(p in bad for p in mine) and not any(p in bad for p in others)
