"""
Diagnostics plot of a sky sequence: T and sigma over the frames
===============================================================

- :func:`write_sequence_diagnostics`: a PNG with two panels over the render
  frames. Top: every photo's raw T with its 1-sigma error bar (black: ok,
  red cross: outlier), the smoothed curve (blue) with its 1-sigma band, and
  the refused frames as grey dashed lines with a triangle on the axis;
  outliers beyond the plotted range are red arrows at the edge with their
  value. Bottom: the raw sigma of each photo (dots) and the smoothed sigma
  (line). A title gives the counts and the filter's settings.
- :func:`nice_ticks`: round tick values for an axis.

Drawn with OpenCV (no matplotlib); written atomically (:func:`core.io.images.write_png`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable, Sequence
    from pathlib import Path

    from numpy.typing import ArrayLike, NDArray

    from .estimate import SequenceResult

    U8 = NDArray[np.uint8]
    BGR = tuple[int, int, int]

    class KeyedFrame(Protocol):
        """A :class:`~core.sequence.estimate.SequenceFrame` of :meth:`SequenceResult.keyed`: its frame and
        smoothed values are set (``turbidity`` and ``sigma`` only where it was estimated)."""

        @property
        def frame(self) -> int: ...
        @property
        def status(self) -> str: ...
        @property
        def turbidity(self) -> float | None: ...
        @property
        def sigma(self) -> float | None: ...
        @property
        def smoothed(self) -> float: ...
        @property
        def smoothed_sigma(self) -> float: ...

    Keys = Sequence[KeyedFrame]

__all__ = ["nice_ticks", "write_sequence_diagnostics"]

WIDTH = 960
TOP_H, BOTTOM_H, HEAD_H, GAP = 330, 150, 58, 34
MARGIN_L, MARGIN_R = 64, 20

_BLACK, _GREY, _RED, _BLUE, _BAND = (20, 20, 20), (150, 150, 150), (40, 40, 215), (190, 90, 20), (245, 215, 190)
# (BGR for OpenCV)


def nice_ticks(lo: float, hi: float, n: int = 6) -> NDArray[np.floating[Any]]:
    """About ``n`` round values covering [lo, hi].

    >>> nice_ticks(2.0, 4.0).tolist()
    [2.0, 2.5, 3.0, 3.5, 4.0]
    """
    span = max(hi - lo, 1e-9)
    raw = span / max(n - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw * 0.999)
    first = math.ceil(lo / step - 1e-9) * step
    return np.round(np.arange(first, hi + step * 1e-6, step), 10)


class _Axes:
    """A panel's mapping from (frame, value) to pixels."""

    def __init__(self, img: U8, top: int, height: int, xlo: float, xhi: float, ylo: float, yhi: float) -> None:
        self.img, self.top, self.height = img, top, height
        self.x0, self.x1 = MARGIN_L, WIDTH - MARGIN_R
        self.xlo, self.xhi = xlo, xhi if xhi > xlo else xlo + 1.0
        self.ylo, self.yhi = ylo, yhi if yhi > ylo else ylo + 1e-3

    def px(self, x: ArrayLike) -> NDArray[np.float64]:
        return self.x0 + (np.asarray(x, float) - self.xlo) / (self.xhi - self.xlo) * (self.x1 - self.x0)

    def py(self, y: ArrayLike) -> NDArray[np.float64]:
        return self.top + self.height - (np.asarray(y, float) - self.ylo) / (self.yhi - self.ylo) * self.height

    def pt(self, x: float, y: float) -> tuple[int, int]:
        return int(round(float(self.px(x)))), int(round(float(self.py(y))))

    def frame(self, label: str, yfmt: str = "{:g}") -> None:
        import cv2

        for v in nice_ticks(self.ylo, self.yhi, 5):
            y = int(round(float(self.py(v))))
            cv2.line(self.img, (self.x0, y), (self.x1, y), (232, 232, 232), 1)
            cv2.putText(self.img, yfmt.format(v), (4, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.38, _BLACK, 1, cv2.LINE_AA)
        cv2.rectangle(self.img, (self.x0, self.top), (self.x1, self.top + self.height), (120, 120, 120), 1)
        cv2.putText(
            self.img, label, (self.x0 + 6, self.top + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, _BLACK, 1, cv2.LINE_AA
        )

    def xticks(self) -> None:
        import cv2

        for v in nice_ticks(self.xlo, self.xhi, 8):
            if abs(v - round(v)) > 1e-9:
                continue
            x = int(round(float(self.px(v))))
            y = self.top + self.height
            cv2.line(self.img, (x, y), (x, y + 4), (120, 120, 120), 1)
            cv2.putText(
                self.img, f"{int(round(v))}", (x - 10, y + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.38, _BLACK, 1, cv2.LINE_AA
            )


def _cross(img: U8, p: tuple[int, int], colour: BGR, r: int = 5) -> None:
    import cv2

    cv2.line(img, (p[0] - r, p[1] - r), (p[0] + r, p[1] + r), colour, 2, cv2.LINE_AA)
    cv2.line(img, (p[0] - r, p[1] + r), (p[0] + r, p[1] - r), colour, 2, cv2.LINE_AA)


def _dashed_vline(img: U8, x: int, y0: int, y1: int, colour: BGR) -> None:
    import cv2

    for y in range(y0, y1, 8):
        cv2.line(img, (x, y), (x, min(y + 4, y1)), colour, 1)


def _t_range(keys: Keys) -> tuple[float, float]:
    vals = [f.smoothed - f.smoothed_sigma for f in keys] + [f.smoothed + f.smoothed_sigma for f in keys]
    vals += [f.turbidity + s * f.sigma for f in keys if f.status == "ok" for s in (-1, 1)]  # type: ignore[operator]  # status ok: T and sigma set
    lo, hi = min(vals), max(vals)
    pad = max(0.08 * (hi - lo), 0.02)
    return lo - pad, hi + pad


def _draw_t_panel(ax: _Axes, keys: Keys) -> None:
    import cv2

    fr = np.array([f.frame for f in keys], float)
    x, s = np.array([f.smoothed for f in keys]), np.array([f.smoothed_sigma for f in keys])
    band = np.concatenate([np.stack([ax.px(fr), ax.py(x + s)], 1), np.stack([ax.px(fr), ax.py(x - s)], 1)[::-1]])
    cv2.fillPoly(ax.img, [np.round(band).astype(np.int32)], _BAND)
    ax.frame("T (raw +- 1 sigma; smoothed curve and its 1-sigma band)", "{:.2f}")
    for f in keys:
        if f.status == "refused":
            px = int(round(float(ax.px(f.frame))))
            _dashed_vline(ax.img, px, ax.top, ax.top + ax.height, _GREY)
            tri = np.array([[px, ax.top + ax.height - 12], [px - 6, ax.top + ax.height], [px + 6, ax.top + ax.height]])
            cv2.fillPoly(ax.img, [tri.astype(np.int32)], _GREY)
    curve = np.round(np.stack([ax.px(fr), ax.py(x)], 1)).astype(np.int32)
    cv2.polylines(ax.img, [curve], False, _BLUE, 2, cv2.LINE_AA)
    for f in keys:
        if f.turbidity is None:
            continue
        colour = _RED if f.status == "outlier" else _BLACK
        if f.turbidity > ax.yhi or f.turbidity < ax.ylo:  # off the plot: an arrow at the edge with the value
            up = f.turbidity > ax.yhi
            px, edge = int(round(float(ax.px(f.frame)))), ax.top + (4 if up else ax.height - 4)
            cv2.arrowedLine(ax.img, (px, edge + (18 if up else -18)), (px, edge), colour, 2, cv2.LINE_AA, tipLength=0.4)
            cv2.putText(
                ax.img,
                f"{f.turbidity:.2f}",
                (px + 5, edge + (16 if up else -8)),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.38,
                colour,
                1,
                cv2.LINE_AA,
            )
            continue
        lo, hi = ax.pt(f.frame, f.turbidity - f.sigma), ax.pt(f.frame, f.turbidity + f.sigma)  # type: ignore[operator]  # T set: so is its sigma
        cv2.line(ax.img, lo, hi, colour, 1, cv2.LINE_AA)
        c = ax.pt(f.frame, f.turbidity)
        if f.status == "outlier":
            _cross(ax.img, c, colour)
        else:
            cv2.circle(ax.img, c, 3, colour, -1, cv2.LINE_AA)


def _draw_sigma_panel(ax: _Axes, keys: Keys) -> None:
    import cv2

    ax.frame("sigma (dots: each photo's; line: smoothed)", "{:.3f}")
    fr = np.array([f.frame for f in keys], float)
    s = np.array([f.smoothed_sigma for f in keys])
    cv2.polylines(ax.img, [np.round(np.stack([ax.px(fr), ax.py(s)], 1)).astype(np.int32)], False, _BLUE, 2, cv2.LINE_AA)
    for f in keys:
        if f.sigma is None:
            continue
        colour = _RED if f.status == "outlier" else _BLACK
        if f.sigma > ax.yhi:  # off the panel: a marker at the top edge with the value
            px, top = int(round(float(ax.px(f.frame)))), ax.top + 2
            tri = np.array([[px, top], [px - 5, top + 9], [px + 5, top + 9]], np.int32)
            cv2.fillPoly(ax.img, [tri], colour)
            cv2.putText(
                ax.img, f"{f.sigma:.3g}", (px + 7, top + 10), cv2.FONT_HERSHEY_SIMPLEX, 0.36, colour, 1, cv2.LINE_AA
            )
            continue
        cv2.circle(ax.img, ax.pt(f.frame, f.sigma), 3, colour, -1, cv2.LINE_AA)
    ax.xticks()


def _header(img: U8, result: SequenceResult) -> None:
    import cv2

    c = result.counts()
    f = result.filter
    o = result.options
    title = (
        f"Sky sequence: {len(result.frames)} photos, {c['ok']} ok, {c['outlier']} outlier, {c['refused']} "
        f"refused, {c['skipped']} skipped   (frames {'in order' if o.map_by == 'order' else 'by time'} from "
        f"{o.start_frame})"
    )
    cv2.putText(img, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _BLACK, 1, cv2.LINE_AA)
    sub = (
        f"robust cubic smoothing spline, half-width {f['smoothing']:g} photos, outlier |z| > {f['outlier_sigma']:g}"
        f", sigma (+) {f['sigma_model']:g} model"
    )
    cv2.putText(img, sub, (8, 38), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (70, 70, 70), 1, cv2.LINE_AA)
    legend = "black: ok   red x: outlier (bridged)   grey dashed: refused (bridged)   blue: smoothed"
    cv2.putText(img, legend, (8, 54), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (70, 70, 70), 1, cv2.LINE_AA)


def write_sequence_diagnostics(
    path: str | os.PathLike[str],
    result: SequenceResult,
    *,
    inputs: Iterable[str | os.PathLike[str] | None] | None = None,
) -> Path:
    """Draw the plot of a :class:`core.sequence.estimate.SequenceResult` and write it (PNG, atomic).

    Refuses a path that is one of the sequence's photos (or ``inputs``), or not a ``.png``.
    """
    from ..errors import KasumiInputError
    from ..io.outputs import check_output_path, write_png

    p = check_output_path(path, inputs if inputs is not None else [f.path for f in result.frames])
    if p.suffix.lower() != ".png":
        raise KasumiInputError(f"{p}: the diagnostics image is a PNG; use a .png path")
    keys = cast("Keys", result.keyed())  # keyed: frame and smoothed values set
    height = HEAD_H + TOP_H + GAP + BOTTOM_H + 28
    img = np.full((height, WIDTH, 3), 255, np.uint8)
    _header(img, result)
    xlo, xhi = keys[0].frame - 0.5, keys[-1].frame + 0.5
    ylo, yhi = _t_range(keys)
    _draw_t_panel(_Axes(img, HEAD_H, TOP_H, xlo, xhi, ylo, yhi), keys)
    sig = [f.sigma for f in keys if f.sigma is not None] + [f.smoothed_sigma for f in keys]
    cap = 1.2 * max(*(f.smoothed_sigma for f in keys), float(np.percentile(sig, 90)) if sig else 0.0, 1e-4)
    _draw_sigma_panel(_Axes(img, HEAD_H + TOP_H + GAP, BOTTOM_H, xlo, xhi, 0.0, cap), keys)
    import cv2

    cv2.putText(
        img, "render frame", (WIDTH // 2 - 40, height - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _BLACK, 1, cv2.LINE_AA
    )
    return write_png(p, img[..., ::-1].copy(), encode_srgb=False)
