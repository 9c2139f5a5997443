"""
Aerial perspective compositing (Eq. 2)
======================================

The paper's Eq. 2, I = I0 Gamma + I_inf (1 - Gamma), for a render with
premultiplied alpha a, and the alpha-over onto the background photo.

- :func:`composite_aerial`: out = a I_inf + Gamma (I0 - a I_inf), alpha kept
  (premultiplied in, premultiplied out). With a = 1 this is Eq. 2; with a = 0
  the pixel stays empty, so the photo is never fogged where there is no object.
- :func:`alpha_over`: fg + (1 - a) bg for premultiplied fg.
- :func:`composite_over`: both in one fused, blocked, multi-threaded pass with
  the fast attenuation table (what the CLI, the batch script and the benchmark
  use). Skips empty rows/columns (alpha = 0) and, optionally, blocks whose
  largest distance changes no pixel by more than ``tolerance``.
- :func:`composite_numpy_baseline`: a plain, straightforward numpy version of
  Eq. 2 + over (the benchmark's baseline).

Why premultiplied: Cycles' Combined pass is premultiplied; applying Eq. 2 to
the colour of an empty pixel (I0 = 0, a = 0) with the naive formula would
paste I_inf over the photo (blender_notes.md, pitfall 1).

References
----------
- Morales, Oishi, Ikeuchi, Eq. 2.
- T. Porter, T. Duff, "Compositing digital images", SIGGRAPH 1984 (over).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ..scattering import AttenuationTable

    F32 = NDArray[np.float32]

__all__ = [
    "BLOCK_PIXELS",
    "alpha_over",
    "composite_aerial",
    "composite_numpy_baseline",
    "composite_over",
    "to_planes",
]

BLOCK_PIXELS = 131072
"""Pixels per work block of :func:`composite_over`: large enough that the
Python overhead per ufunc call (held under the GIL) does not serialise two
threads, small enough that the scratch buffers stay in a 2 MB L2 (measured
best at 64k-130k on the 2-core dev machine)."""

_LOCAL = threading.local()


def _gamma_of(
    gamma_table: Callable[[NDArray[np.float32]], ArrayLike], distance: NDArray[np.float32]
) -> NDArray[np.float32]:
    g = gamma_table(distance)
    g = np.asarray(g, dtype=np.float32)
    if g.shape != distance.shape + (3,):
        raise KasumiInputError("gamma_table must map (H, W) distances to (H, W, 3)")
    return g


def _airlight_array(airlight: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float32]:
    al = np.asarray(airlight, dtype=np.float32)
    h, w = shape
    if al.shape == (3,):
        return al
    if al.shape == (h, w, 3):
        return al
    if al.shape == (w, 3):
        return al[None, :, :]
    raise KasumiInputError(f"airlight must be an RGB triple, (W, 3) or (H, W, 3); got shape {al.shape}")


def _check_rgba(rgba: ArrayLike) -> NDArray[np.generic]:
    arr = np.asarray(rgba)
    if arr.ndim != 3 or arr.shape[2] != 4:
        raise KasumiInputError(f"the render must be RGBA (H, W, 4), got shape {arr.shape}")
    return arr


def composite_aerial(
    rgba_premultiplied: ArrayLike,
    distance_m: ArrayLike,
    gamma_table: Callable[[NDArray[np.float32]], ArrayLike],
    airlight: ArrayLike,
) -> NDArray[np.float32]:
    """Apply Eq. 2 to a premultiplied RGBA render.

    Parameters
    ----------
    rgba_premultiplied : ndarray (H, W, 4)
        Linear premultiplied render (Cycles' Combined).
    distance_m : ndarray (H, W)
        Ray distance per pixel (metres; inf = no hit).
    gamma_table : callable
        Distances -> (H, W, 3) attenuation, e.g. an
        :class:`~core.scattering.AttenuationTable`.
    airlight : array_like
        I_inf: an RGB triple, a per-column (W, 3) or per-pixel (H, W, 3) map.

    Returns
    -------
    ndarray (H, W, 4) float32
        Premultiplied; alpha unchanged.

    Examples
    --------
    >>> px = np.array([[[0.5, 0.5, 0.5, 1.0]]], np.float32)
    >>> out = composite_aerial(px, np.array([[100.0]]), lambda s: np.full(s.shape + (3,), 0.25), (1.0, 1.0, 1.0))
    >>> out.tolist()  # 0.25 * 0.5 + 0.75 * 1
    [[[0.875, 0.875, 0.875, 1.0]]]
    """
    fg = _check_rgba(rgba_premultiplied).astype(np.float32, copy=False)
    s = np.asarray(distance_m, dtype=np.float32)
    if s.shape != fg.shape[:2]:
        raise KasumiInputError(f"distance {s.shape} and render {fg.shape[:2]} differ in size")
    g = _gamma_of(gamma_table, s)
    a = fg[..., 3:4]
    aa = a * _airlight_array(airlight, s.shape)
    out = np.empty_like(fg)
    out[..., :3] = aa + g * (fg[..., :3] - aa)
    out[..., 3] = fg[..., 3]
    return out


def alpha_over(fg_rgba_premult: ArrayLike, background_rgb: ArrayLike) -> NDArray[np.float32]:
    """Porter-Duff over for a premultiplied foreground: fg + (1 - a) bg.

    Returns
    -------
    ndarray (H, W, 3) float32

    Examples
    --------
    >>> over = alpha_over(np.array([[[0.2, 0.2, 0.2, 0.5]]]), np.array([[[1.0, 0.0, 0.0]]]))
    >>> np.round(over.astype(float), 6).tolist()
    [[[0.7, 0.2, 0.2]]]
    """
    fg = _check_rgba(fg_rgba_premult).astype(np.float32, copy=False)
    bg = np.asarray(background_rgb, dtype=np.float32)
    if bg.shape[:2] != fg.shape[:2] or bg.shape[-1] < 3:
        raise KasumiInputError(
            f"background {bg.shape[1]}x{bg.shape[0]} and render {fg.shape[1]}x{fg.shape[0]} differ; "
            "resize the photo to the render resolution"
        )
    return fg[..., :3] + (1.0 - fg[..., 3:4]) * bg[..., :3]


def composite_numpy_baseline(
    rgba: ArrayLike,
    distance_m: ArrayLike,
    gamma_table: Callable[[NDArray[np.float32]], NDArray[np.float32]],
    airlight: ArrayLike,
    background: NDArray[np.float32],
) -> NDArray[np.float32]:
    """A plain numpy Eq. 2 + over, the straightforward way (benchmark baseline).

    ``gamma_table`` is called on the whole frame; no blocking, no skipping.
    """
    fg = np.asarray(rgba, dtype=np.float32)
    g = gamma_table(np.asarray(distance_m, dtype=np.float32))
    a: NDArray[np.float32] = fg[..., 3:4]
    al = np.asarray(airlight, dtype=np.float32)
    out: NDArray[np.float32] = a * al + g * (fg[..., :3] - a * al)
    return out + (1.0 - a) * background[..., :3]


# --------------------------------------------------------------------------
# Fast fused path
# --------------------------------------------------------------------------


def _buffers(nr: int, nc: int) -> tuple[F32, F32, F32, F32, F32, F32, NDArray[np.int32]]:
    """Per-thread scratch planes (nr, nc): 6 float32 and one int32."""
    n = nr * nc
    buf = getattr(_LOCAL, "buf", None)
    if buf is None or buf[0] < n:
        buf = (n, [np.empty(n, np.float32) for _ in range(6)], np.empty(n, np.int32))
        _LOCAL.buf = buf
    f32 = [f[:n].reshape(nr, nc) for f in buf[1]]
    return f32[0], f32[1], f32[2], f32[3], f32[4], f32[5], buf[2][:n].reshape(nr, nc)


def _planes(img: ArrayLike, k: int, name: str) -> list[NDArray[np.float32]]:
    if isinstance(img, (list, tuple)):
        if len(img) < k:
            raise KasumiInputError(f"{name}: expected {k} planes")
        return [np.asarray(p, dtype=np.float32) for p in img[:k]]
    arr = np.asarray(img)
    if arr.ndim != 3 or arr.shape[2] < k:
        raise KasumiInputError(f"{name}: expected (H, W, {k}) or {k} planes, got shape {arr.shape}")
    if arr.dtype != np.float32:
        arr = arr.astype(np.float32)
    return [arr[..., c] for c in range(k)]


def to_planes(img: ArrayLike) -> list[NDArray[np.float32]]:
    """Contiguous float32 planes of an (H, W, C) image (the fast kernel's layout)."""
    arr = np.asarray(img, dtype=np.float32)
    return [np.ascontiguousarray(arr[..., c]) for c in range(arr.shape[2])]


def _row_col_spans(alpha: NDArray[np.float32], block_rows: int) -> list[tuple[int, int, int, int]]:
    """Per block of rows: (r0, r1, c0, c1) of the columns holding alpha > 0."""
    h = alpha.shape[0]
    spans = []
    for r0 in range(0, h, block_rows):
        r1 = min(r0 + block_rows, h)
        cols = np.flatnonzero(np.maximum.reduce(alpha[r0:r1], axis=0) > 0)
        if cols.size == 0:
            spans.append((r0, r1, 0, 0))
        else:
            spans.append((r0, r1, int(cols[0]), int(cols[-1]) + 1))
    return spans


def _input_planes(
    rgba: ArrayLike, distance_m: ArrayLike, background: ArrayLike
) -> tuple[list[NDArray[np.float32]], NDArray[np.float32], list[NDArray[np.float32]]]:
    """(4 render planes, the float32 distance, 3 background planes), checked to share one size."""
    render = _planes(rgba, 4, "render")
    h, w = render[3].shape
    s_all = np.asarray(distance_m, dtype=np.float32)
    if s_all.shape != (h, w):
        raise KasumiInputError(f"distance {s_all.shape} and render {(h, w)} differ in size")
    bgp = _planes(background, 3, "background")
    if bgp[0].shape != (h, w):
        raise KasumiInputError(
            f"background {bgp[0].shape[1]}x{bgp[0].shape[0]} and render {w}x{h} differ; "
            "resize the photo to the render resolution"
        )
    return render, s_all, bgp


def _airlight_planes(
    airlight: ArrayLike, h: int, w: int
) -> tuple[list[NDArray[np.float32]], None] | tuple[None, list[np.float32]]:
    """(3 float32 planes, None) of an airlight map, or (None, 3 float32 constants) of an RGB triple."""
    if isinstance(airlight, (list, tuple)) and len(airlight) == 3 and np.ndim(airlight[0]) == 2:
        alp = [np.asarray(p, dtype=np.float32) for p in airlight]
    else:
        arr = np.asarray(airlight, dtype=np.float32)
        if arr.shape == (3,):
            return None, [np.float32(x) for x in arr]
        if arr.shape != (h, w, 3):
            raise KasumiInputError(f"airlight must be an RGB triple or an (H, W, 3) map; got {arr.shape}")
        alp = [arr[..., c] for c in range(3)]
    if alp[0].shape != (h, w):
        raise KasumiInputError("the airlight map and the render differ in size")
    return alp, None


def _output_planes(out: ArrayLike | None, h: int, w: int) -> tuple[list[NDArray[np.float32]], Any]:
    """(3 writeable float32 planes, what to return) of ``composite_over``'s ``out`` (None: a new array)."""
    if out is None:
        out_arr = np.empty((h, w, 3), np.float32)
        return [out_arr[..., c] for c in range(3)], out_arr
    raw = list(out[:3]) if isinstance(out, (list, tuple)) else [np.asarray(out)[..., c] for c in range(3)]
    if any(not isinstance(p, np.ndarray) or p.dtype != np.float32 or not p.flags.writeable for p in raw):
        raise KasumiInputError("out must be writeable float32 planes or an (H, W, 3) float32 array")
    if raw[0].shape != (h, w):
        raise KasumiInputError("out and the render differ in size")
    return raw, out


def composite_over(
    rgba: ArrayLike,
    distance_m: ArrayLike,
    table: AttenuationTable,
    airlight: ArrayLike,
    background: ArrayLike,
    *,
    out: ArrayLike | None = None,
    threads: int | None = None,
    tolerance: float = 0.0,
    block_pixels: int = BLOCK_PIXELS,
) -> tuple[Any, dict[str, int]]:
    """Eq. 2 (premultiplied) and alpha-over in one fast pass.

    Computes ``out = Gamma (I0 - a I_inf) + a I_inf + (1 - a) bg`` per channel
    with the table lookup, in row blocks over the columns that hold any
    coverage, on ``threads`` threads (numpy releases the GIL in its loops).

    Parameters
    ----------
    rgba : 4 planes (H, W) or ndarray (H, W, 4)
        Premultiplied linear render. Contiguous planes (:func:`to_planes`) are
        about 2x faster than an interleaved array.
    distance_m : ndarray (H, W) float32
        Non-negative metres; inf and NaN mean no hit (Gamma = 0), as from
        :func:`~core.compositing.distance.prepare_distance`.
    table : AttenuationTable
        The fast Gamma table (:func:`core.scattering.attenuation_table`).
    airlight : array_like
        RGB triple, 3 planes or an (H, W, 3) map of I_inf.
    background : 3 planes or ndarray (H, W, 3)
        Linear background photo at the render resolution.
    out : 3 planes or ndarray (H, W, 3), optional
        Output; may be the ``background`` planes themselves (in place, the
        fastest), must not alias the render.
    threads : int, optional
        Worker threads (default: the CPU count, at most 8).
    tolerance : float
        Skip the attenuation in a block when 1 - Gamma stays below this at
        the block's largest distance (for values <= 1 that bounds the change
        of every pixel); 0 computes every covered pixel.
    block_pixels : int
        Work block size (pixels).

    Returns
    -------
    out
        An (H, W, 3) float32 array, or the ``out`` given.
    stats : dict
        ``pixels_processed``; ``pixels_skipped`` (empty or below tolerance).
    """
    (fr, fgc, fb, fa), s_all, bgp = _input_planes(rgba, distance_m, background)
    h, w = fa.shape
    alp, al_const = _airlight_planes(airlight, h, w)
    outp, ret = _output_planes(out, h, w)
    inplace = [
        outp[c] is bgp[c] or (outp[c].__array_interface__["data"] == bgp[c].__array_interface__["data"])
        for c in range(3)
    ]
    block_rows = max(1, int(block_pixels) // max(w, 1))
    spans = _row_col_spans(fa, block_rows)
    job = _Job(
        planes=(fr, fgc, fb),
        alpha=fa,
        distance=s_all,
        background=bgp,
        out=outp,
        inplace=tuple(inplace),
        airlight=alp,
        airlight_const=al_const,
        tables=table.channels,
        scale=np.float32(table.scale),
        kmax=np.float32(table.cells),
        skip_distance=table.skip_distance(tolerance) if tolerance > 0 else -1.0,
        width=w,
    )
    counts = np.zeros((len(spans), 2), np.int64)

    def work(i: int) -> None:
        counts[i] = _composite_block(job, *spans[i])

    nthreads = threads if threads is not None else min(os.cpu_count() or 1, 8)
    with np.errstate(invalid="ignore", over="ignore"):
        if nthreads <= 1 or len(spans) == 1:
            for i in range(len(spans)):
                work(i)
        else:
            list(_pool(nthreads).map(work, range(len(spans))))
    stats = {"pixels_processed": int(counts[:, 0].sum()), "pixels_skipped": int(counts[:, 1].sum())}
    return ret, stats


@dataclass(frozen=True)
class _Job:
    """What every row block of one :func:`composite_over` reads and writes (planes of (H, W))."""

    planes: Sequence[NDArray[np.float32]]  # premultiplied render R, G, B
    alpha: NDArray[np.float32]
    distance: NDArray[np.float32]
    background: Sequence[NDArray[np.float32]]
    out: Sequence[NDArray[np.float32]]
    inplace: tuple[bool, ...]  # per channel: the output is the background plane itself
    airlight: Sequence[NDArray[np.float32]] | None  # I_inf planes, or None with airlight_const
    airlight_const: Sequence[np.float32] | None
    tables: Sequence[NDArray[np.float32]]  # the Gamma table's channels
    scale: np.float32
    kmax: np.float32
    skip_distance: float  # below it (at a block's farthest covered pixel) Gamma is 1; -1: never
    width: int


def _copy_uncovered(job: _Job, r0: int, r1: int, c0: int, c1: int) -> None:
    """The background photo into the output's columns of rows r0:r1 outside the covered span c0:c1."""
    w = job.width
    for c in range(3):
        if job.inplace[c]:
            continue
        outc, bgc = job.out[c], job.background[c]
        if c1 <= c0:
            outc[r0:r1] = bgc[r0:r1]
            continue
        if c0 > 0:
            outc[r0:r1, :c0] = bgc[r0:r1, :c0]
        if c1 < w:
            outc[r0:r1, c1:] = bgc[r0:r1, c1:]


def _composite_block(job: _Job, r0: int, r1: int, c0: int, c1: int) -> tuple[int, int]:
    """Eq. 2 and alpha-over in the block r0:r1, c0:c1 (the columns outside it are the photo);
    (pixels processed, pixels skipped)."""
    w = job.width
    _copy_uncovered(job, r0, r1, c0, c1)
    if c1 <= c0:
        return 0, (r1 - r0) * w
    nr, nc = r1 - r0, c1 - c0
    n = nr * nc
    u, g0, g1, g2, t1, t2, idx = _buffers(nr, nc)
    a = job.alpha[r0:r1, c0:c1]
    s = job.distance[r0:r1, c0:c1]
    if job.skip_distance > 0:
        np.copyto(u, s)
        u[a <= 0] = 0
        if float(np.fmax.reduce(u, axis=None)) < job.skip_distance:
            for c in range(3):  # Gamma = 1: the render over the photo
                bg = job.background[c][r0:r1, c0:c1]
                np.multiply(a, bg, out=t1)
                np.subtract(bg, t1, out=t1)
                np.add(job.planes[c][r0:r1, c0:c1], t1, out=job.out[c][r0:r1, c0:c1])
            return 0, n + (r1 - r0) * (w - nc)
    np.sqrt(s, out=u)
    np.multiply(u, job.scale, out=u)
    np.fmin(u, job.kmax, out=u)  # inf and NaN -> the "beyond" cell (Gamma = 0)
    np.copyto(idx, u, casting="unsafe")
    gs = (g0, g1, g2)
    for c in range(3):
        job.tables[c].take(idx, mode="clip", out=gs[c])
    np.subtract(np.float32(1.0), a, out=u)  # 1 - a (u is free again)
    for c in range(3):
        # out = Gamma (I0 - a I_inf) + [a I_inf + (1 - a) bg]
        if job.airlight_const is not None:
            ac: NDArray[np.float32] | np.float32 = job.airlight_const[c]
        else:
            assert job.airlight is not None  # _airlight_planes gives the planes or the constants
            ac = job.airlight[c][r0:r1, c0:c1]
        np.multiply(a, ac, out=t1)  # a I_inf
        np.subtract(job.planes[c][r0:r1, c0:c1], t1, out=t2)
        np.multiply(t2, gs[c], out=t2)
        np.multiply(u, job.background[c][r0:r1, c0:c1], out=gs[c])  # Gamma_c is used up: reuse its plane
        np.add(gs[c], t1, out=gs[c])
        np.add(t2, gs[c], out=job.out[c][r0:r1, c0:c1])
    return n, (r1 - r0) * (w - nc)


_POOLS: dict[int, ThreadPoolExecutor] = {}


def _pool(n: int) -> ThreadPoolExecutor:
    p = _POOLS.get(n)
    if p is None:
        p = ThreadPoolExecutor(max_workers=n, thread_name_prefix="kasumi-composite")
        _POOLS[n] = p
    return p
