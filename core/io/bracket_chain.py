"""
Brackets whose neighbours do not all overlap
============================================

:func:`place_by_overlap`: relative exposures of a bracket (no EXIF, no ``--exposures``) where two photos next
to each other in brightness share too few usable pixel values for their ratio
(:func:`core.io.hdr.estimate_times` falls back to it; the brackets it handles itself keep their result). An
all-sky camera's 13-frame bracket with its first six frames almost black is the case: the frames that do
overlap still give a sky.

1. **By rule**, a photo is left out as *nearly black* or *clipped* when fewer than :data:`USEFUL_FRACTION`
   of its pixel values lie in :data:`core.io.hdr.OVERLAP_RANGE` (then whichever side holds more of the
   rest names it).
2. The other photos are linked where two share at least :data:`core.io.hdr.MIN_OVERLAP` such values; the
   largest linked set (ties: the one with more usable values) is placed through a maximum spanning tree
   of those overlaps (each ratio the median of the linear-value ratios, as in ``estimate_times``), its
   darkest photo at 1; photos outside it are left out with the overlap they lack.
3. Exit 2 (``KasumiInputError``) only when no two photos can be merged.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from .hdr import Bracket

__all__ = ["USEFUL_FRACTION", "place_by_overlap"]

USEFUL_FRACTION = 0.005
"""A photo with fewer of its pixel values (0.5 %) clear of the noise floor and of clipping carries too
little to place: left out as nearly black or clipped."""


def _classify(br: Bracket, lo: int, hi: int, reasons: dict[int, str]) -> list[int]:
    """Indices of the photos kept by rule 1 (the others get their reason)."""
    keep = []
    for i, c in enumerate(br.codes):
        sub = c[::2, ::2]
        inside = float(np.mean((sub >= lo) & (sub <= hi)))
        if inside >= USEFUL_FRACTION:
            keep.append(i)
            continue
        dark = float(np.mean(sub < lo))
        what = "nearly black" if dark >= 1.0 - inside - dark else "clipped"
        reasons[i] = f"{what}: only {100 * inside:.2f} % of its pixel values are neither clipped nor near black"
    return keep


def _overlap_counts(br: Bracket, idx: list[int], lo: int, hi: int) -> NDArray[np.int64]:
    ok = [(br.codes[i] >= lo) & (br.codes[i] <= hi) for i in idx]
    n = np.zeros((len(idx), len(idx)), dtype=np.int64)
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            n[a, b] = n[b, a] = int(np.count_nonzero(ok[a] & ok[b]))
    return n


def _components(n: NDArray[np.int64], need: int) -> list[list[int]]:
    """Connected sets of photos (positions in ``n``) linked by overlaps of at least ``need``."""
    left = set(range(len(n)))
    comps: list[list[int]] = []
    while left:
        stack = [left.pop()]
        comp: set[int] = set()
        while stack:
            a = stack.pop()
            comp.add(a)
            for b in np.flatnonzero(n[a] >= need):
                if int(b) in left:
                    left.discard(int(b))
                    stack.append(int(b))
        comps.append(sorted(comp))
    return comps


def _spanning_times(
    br: Bracket,
    idx: list[int],
    comp: list[int],
    n: NDArray[np.int64],
    curve: NDArray[np.float32],
    lo: int,
    hi: int,
    means: list[float],
) -> dict[int, float]:
    """Times of the photos ``comp`` along the maximum spanning tree of their overlaps, darkest = 1."""
    from .hdr import _linearize

    root = min(comp, key=lambda k: means[idx[k]])
    t = {root: 1.0}
    while len(t) < len(comp):
        a, b = max(((a, b) for a in t for b in comp if b not in t), key=lambda e: n[e[0], e[1]])
        ca, cb = br.codes[idx[a]], br.codes[idx[b]]
        ok = (ca >= lo) & (ca <= hi) & (cb >= lo) & (cb <= hi)
        t[b] = t[a] * float(np.median(_linearize(cb, curve)[ok] / _linearize(ca, curve)[ok]))
    return t


def place_by_overlap(br: Bracket, curve: NDArray[np.float32], reasons: dict[int, str] | None = None) -> list[float]:
    """Relative exposure of each photo (NaN: left out, with its reason in ``reasons``); see the module notes."""
    from .hdr import MIN_OVERLAP, OVERLAP_RANGE

    reasons = {} if reasons is None else reasons
    lo, hi = (int(math.ceil(x * br.full)) for x in OVERLAP_RANGE)
    idx = _classify(br, lo, hi, reasons)
    n = _overlap_counts(br, idx, lo, hi)
    comps = _components(n, MIN_OVERLAP) if idx else []
    usable = [int(((br.codes[i] >= lo) & (br.codes[i] <= hi)).sum()) for i in idx]
    best: list[int] = max(comps, key=lambda c: (len(c), sum(usable[k] for k in c)), default=[])
    if len(best) < 2:
        raise KasumiInputError(
            f"no two photos of the bracket share {MIN_OVERLAP} pixel values that are neither clipped nor near black, "
            "so none can be merged; give --exposures"
        )
    means = [float(c[::4, ::4].mean()) for c in br.codes]
    t = _spanning_times(br, idx, best, n, curve, lo, hi, means)
    placed = {idx[k] for k in best}
    for k, i in enumerate(idx):
        if i not in placed:
            most = int(max((n[k, j] for j in best), default=0))
            reasons[i] = (
                f"shares at most {most} usable pixel values with the photos placed (needs {MIN_OVERLAP}); "
                f"its exposure cannot be estimated, e.g. against {Path(br.paths[idx[best[0]]]).name}"
            )
    times = [math.nan] * len(br.codes)
    for k, v in t.items():
        times[idx[k]] = v
    return times
