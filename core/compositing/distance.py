"""
Distances from Blender depth passes
===================================

Turns Blender's Depth (Z) or Mist pass into the path length s (metres) of
Eq. 2-3, with silhouettes handled so that edges do not glow.

- :func:`ray_distance_from_depth`: planar depth -> radial ray distance.
- :func:`distance_from_mist`: Blender's normalised (linear) Mist -> distance.
- :func:`fix_edge_distances`: give partially covered pixels a distance.
- :func:`prepare_distance`: all of the above plus statistics (used by
  :func:`core.compositing.composite_files`).
- :data:`BACKGROUND_DEPTH`: depths at or above this are "no hit".

How each pass is handled
------------------------
*Depth* (``ViewLayer.Depth.Z``) is the **planar** depth along the camera axis,
in scene units, 1e10 where nothing was hit. The ray distance is
``s = Z * sqrt(1 + x^2 + y^2) * unit_scale`` where (x, y) is the pixel's
position on the z = -1 plane (:func:`~core.compositing.camera_view.ray_length_factor`).
Without a view, the factor is taken as 1 (exact at the image centre, about 4 %
short at the edge of a 50 mm full-frame landscape view); pass a view JSON.

*Mist* (``ViewLayer.Mist.Z``) is already **radial** but normalised and
saturating: with the LINEAR falloff (the only one that can be inverted
exactly; set it in Blender) ``mist = (s - start) / depth`` clipped to [0, 1].
Kasumi inverts it with the view's ``mist_start``/``mist_depth`` (scene units)
and treats mist >= 1 as "beyond the mist range" (infinitely far). Mist is
averaged over samples at silhouettes (it blends with the background's 1), so
the same edge fix applies. Prefer Depth.

Edges (no halos)
----------------
Depth is not anti-aliased: a partially covered silhouette pixel (0 < alpha < 1)
holds either the object's depth or the background's 1e10. With 1e10 it would
get Gamma = 0 and turn into pure airlight (a bright or dark rim). Kasumi gives
every partially covered pixel, and every covered pixel without a valid depth
(NaN, negative, background), the **smallest finite planar depth in its 3x3
neighbourhood** (a min filter, i.e. the nearest covered neighbour; 5x5 when
the 3x3 window has none, up to :data:`EDGE_RADIUS`), converted to a distance
along the edge pixel's own ray. Covered pixels that still have no
distance after that are counted and left infinitely far.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiInputError
from .camera_view import CameraView, ray_length_factor

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BACKGROUND_DEPTH",
    "EDGE_RADIUS",
    "distance_from_mist",
    "fix_edge_distances",
    "prepare_distance",
    "ray_distance_from_depth",
]

BACKGROUND_DEPTH = 1e9
"""Blender writes 1e10 (scene units) where no object was hit; anything at or
above 1e9 is treated as "no hit" (infinitely far)."""

EDGE_RADIUS = 2
"""Passes of the 3x3 min filter used to find a distance for edge pixels."""

_ALPHA_FULL = 1.0 - 1e-4
"""Alpha at or above this counts as full coverage (float noise in EXRs)."""


def _as_plane(a: ArrayLike, name: str) -> NDArray[np.float32]:
    arr = np.asarray(a)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise KasumiInputError(f"{name}: expected a single-channel (H, W) image, got shape {arr.shape}")
    return arr.astype(np.float32, copy=False)


def ray_distance_from_depth(
    depth: ArrayLike, view: CameraView | None = None, *, alpha: ArrayLike | None = None
) -> NDArray[np.float32]:
    """Ray distance (metres, float32) from Blender's planar Depth pass.

    Parameters
    ----------
    depth : ndarray (H, W)
        Planar depth in scene units; >= :data:`BACKGROUND_DEPTH`, inf, NaN or
        negative values mean "no valid depth".
    view : CameraView, optional
        Camera intrinsics and unit scale. Without it the ray-length factor is 1
        and the unit scale 1 (a warning is issued).
    alpha : ndarray (H, W), optional
        Coverage; when given, edge pixels are fixed (:func:`fix_edge_distances`).

    Returns
    -------
    ndarray (H, W) float32: metres, ``inf`` for no hit.

    Examples
    --------
    >>> v = CameraView(width=3, height=1, focal_mm=18.0, sensor_width_mm=36.0)
    >>> np.round(ray_distance_from_depth(np.array([[10.0, 10.0, 1e10]]), v).astype(float), 3).tolist()
    [[12.019, 10.0, inf]]
    """
    return prepare_distance(depth, view, alpha=alpha, kind="depth")[0]


def distance_from_mist(mist: ArrayLike, view: CameraView, *, alpha: ArrayLike | None = None) -> NDArray[np.float32]:
    """Ray distance (metres, float32) from a LINEAR Mist pass (see the module notes).

    Raises
    ------
    KasumiInputError
        When the view has no ``mist_depth``.
    """
    return prepare_distance(mist, view, alpha=alpha, kind="mist")[0]


def _invalid_to_inf(s: NDArray[np.float32]) -> NDArray[np.float32]:
    with np.errstate(invalid="ignore"):
        bad = ~(s >= 0)  # NaN and negatives
    s[bad] = np.inf
    return s


def fix_edge_distances(
    distance: NDArray[np.float32],
    alpha: ArrayLike,
    radius: int = EDGE_RADIUS,
    factor: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.float32], dict[str, int]]:
    """Give partially covered pixels the nearest covered neighbour's distance.

    Parameters
    ----------
    distance : ndarray (H, W) float32
        Metres, inf for no hit (a modified copy is returned).
    alpha : ndarray (H, W)
        Coverage in [0, 1].
    radius : int
        Largest window half-width tried (3x3 first, then 5x5, ...).
    factor : ndarray (H, W), optional
        The ray-length factor the distances were made with. The min filter
        then runs on planar depth (distance / factor) and the result is scaled
        by the edge pixel's own factor: a flat-fronted object keeps its exact
        radial distance at the silhouette.

    Returns
    -------
    distance : ndarray (H, W) float32
    stats : dict
        ``edge_pixels`` (pixels given a neighbour's distance),
        ``pixels_without_depth`` (covered pixels left infinitely far).
    """
    import cv2

    a = _as_plane(alpha, "alpha")
    s = np.array(distance, dtype=np.float32, copy=True)
    if a.shape != s.shape:
        raise KasumiInputError(f"alpha {a.shape} and distance {s.shape} differ in size")
    covered = a > 0
    need = covered & ((a < _ALPHA_FULL) | ~np.isfinite(s))
    stats = {"edge_pixels": int(np.count_nonzero(need)), "pixels_without_depth": 0}
    if not need.any():
        return s, stats
    kernel = np.ones((3, 3), np.uint8)
    # Only the rows that need it: a min filter over the whole frame is wasted work.
    rows = np.nonzero(need.any(axis=1))[0]
    r0, r1 = max(int(rows[0]) - radius - 1, 0), min(int(rows[-1]) + radius + 2, s.shape[0])
    sub = s[r0:r1]
    fac = None if factor is None else np.asarray(factor, dtype=np.float32)[r0:r1]
    src: NDArray[np.float32] = np.where(np.isfinite(sub), sub, np.float32(np.inf)).astype(np.float32)
    if fac is not None:
        src = src / fac
    fill = np.full_like(src, np.inf)
    m = src
    for _ in range(max(int(radius), 1)):
        m = cast("NDArray[np.float32]", cv2.erode(m, kernel, borderType=cv2.BORDER_REPLICATE))  # float32 kept
        # the smallest window that finds a distance wins
        np.copyto(fill, m, where=~np.isfinite(fill))
    if fac is not None:
        fill *= fac
    sub_need = need[r0:r1]
    sub[sub_need] = np.minimum(sub[sub_need], fill[sub_need])
    stats["pixels_without_depth"] = int(np.count_nonzero(covered & ~np.isfinite(s)))
    return s, stats


def prepare_distance(
    pass_values: ArrayLike, view: CameraView | None = None, *, alpha: ArrayLike | None = None, kind: str = "depth"
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Distance (metres) from a Depth or Mist pass, plus statistics.

    Returns
    -------
    distance : ndarray (H, W) float32
    stats : dict
        ``invalid_depth_pixels`` (NaN/negative values), ``edge_pixels``,
        ``pixels_without_depth``, ``notes`` (list of strings).
    """
    v = _as_plane(pass_values, kind)
    notes: list[str] = []
    factor = None
    h, w = v.shape
    if view is not None and (view.width, view.height) != (w, h):
        raise KasumiInputError(
            f"the view is {view.width}x{view.height} but the {kind} pass is {w}x{h}; "
            "export the view at the render resolution"
        )
    with np.errstate(invalid="ignore"):
        invalid = ~(v >= 0) & ~np.isinf(v)  # NaN or negative (not +inf)
        invalid |= v < 0
    n_invalid = int(np.count_nonzero(invalid))
    unit = 1.0 if view is None else float(view.unit_scale)
    if kind == "depth":
        if view is None:
            warnings.warn(
                "no camera view given: planar depth is used as the ray distance (exact only at the image centre)",
                stacklevel=2,
            )
            notes.append("no view: planar depth used as distance (pass --view for the exact ray length)")
            s = v.copy()
        else:
            factor = ray_length_factor(view)
            s = v * factor
        with np.errstate(invalid="ignore"):
            s[v >= BACKGROUND_DEPTH] = np.inf
        if unit != 1.0:
            s *= np.float32(unit)
    elif kind == "mist":
        if view is None or view.mist_depth is None:
            raise KasumiInputError(
                "a Mist pass needs mist_start and mist_depth in the view JSON (LINEAR falloff); or render a Depth pass"
            )
        s = (v * np.float32(view.mist_depth) + np.float32(view.mist_start)) * np.float32(unit)
        with np.errstate(invalid="ignore"):
            s[v >= 1.0 - 1e-6] = np.inf
        notes.append("distance from the Mist pass (LINEAR falloff assumed)")
    else:
        raise KasumiInputError(f"unknown pass kind {kind!r}; use 'depth' or 'mist'")
    s = _invalid_to_inf(s.astype(np.float32, copy=False))
    stats: dict[str, Any] = {
        "invalid_depth_pixels": n_invalid,
        "edge_pixels": 0,
        "pixels_without_depth": 0,
        "notes": notes,
    }
    if alpha is not None:
        s, st = fix_edge_distances(s, alpha, factor=factor)
        stats.update(st)
    if n_invalid:
        notes.append(f"{n_invalid} pixels had NaN or negative {kind}; treated as no hit (edge-filled where covered)")
    if stats["pixels_without_depth"]:
        notes.append(
            f"{stats['pixels_without_depth']} covered pixels have no {kind} even after the edge fill: "
            "they are treated as infinitely far (pure airlight); check the pass"
        )
    return s, stats
