"""
Camera view
===========

The perspective camera a render (and its background photo) was taken with,
in Blender's conventions, and the per-pixel ray geometry it implies.

- :class:`CameraView`: Blender-style camera intrinsics + camera-to-world
  matrix + scene unit scale, with :meth:`CameraView.from_json` /
  :meth:`CameraView.to_json`.
- :func:`camera_rays`: per-pixel ray directions in camera space (x right,
  y up, looking down -z) on the plane z = -1.
- :func:`ray_length_factor`: |ray| on that plane, i.e. radial distance per unit
  of planar depth, sqrt(1 + x^2 + y^2).
- :func:`view_directions`: per-pixel zenith and azimuth (radians) in the world.
- :func:`perspective_pose`: the same camera as ``--projection perspective``
  options (focal length, sensor width, tilt, roll, heading), for estimating T
  from the sky in the background photo.

JSON format (``--view CAMERA.json``)
------------------------------------
One object whose keys are exactly the :class:`CameraView` field names::

    {
      "width": 1920, "height": 1080,          # render resolution (pixels, after the % scale)
      "focal_mm": 50.0,                       # camera.data.lens
      "sensor_width_mm": 36.0,                # camera.data.sensor_width
      "sensor_height_mm": 24.0,               # camera.data.sensor_height
      "sensor_fit": "AUTO",                   # camera.data.sensor_fit: AUTO | HORIZONTAL | VERTICAL
      "shift_x": 0.0, "shift_y": 0.0,         # camera.data.shift_x / shift_y
      "matrix_world": [[...4...], ...4 rows], # camera_object.matrix_world, row-major, camera -> world
      "unit_scale": 1.0,                      # scene.unit_settings.scale_length
      "mist_start": 0.0, "mist_depth": null   # optional: world.mist_settings start / depth (scene units)
    }

``matrix_world`` follows Blender: the camera looks down its local -Z with +Y
up; world +X is east, +Y north, +Z up. Only its rotation is used for the
directions (scale is normalised away; translation is irrelevant for
directions). Pixel aspect is assumed to be 1. Blender's ``shift`` is in units
of the larger image side for ``AUTO`` (of the width for ``HORIZONTAL``, of the
height for ``VERTICAL``), positive x shifts the view right, positive y up.

Pixel coordinates follow ``docs/architecture.md``: the centre of the top-left
pixel is (0, 0), x right, y down.

References
----------
- Blender manual, Camera properties (Lens, Sensor Fit, Shift);
  ``BKE_camera_params_compute_viewplane``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, DTypeLike, NDArray

from ..errors import KasumiInputError

__all__ = [
    "SENSOR_FITS",
    "CameraView",
    "camera_rays",
    "perspective_pose",
    "ray_length_factor",
    "view_directions",
    "view_zenith",
    "world_directions",
]

MAX_POSE_TILT_DEG = 89.0
"""Steeper than this the view's heading (the azimuth of its optical axis) is undefined."""

SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")
"""Blender's ``Camera.sensor_fit`` values."""


def _identity_level_north() -> list[list[float]]:
    # A level camera looking north (world +Y): local -Z -> +Y, local +Y -> +Z.
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]


@dataclass(frozen=True)
class CameraView:
    """A Blender perspective camera (see the module docstring for the JSON).

    The default is a level 50 mm full-frame camera looking north.
    """

    width: int = 1920
    height: int = 1080
    focal_mm: float = 50.0
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0
    matrix_world: list[list[float]] = field(default_factory=_identity_level_north)
    unit_scale: float = 1.0
    mist_start: float = 0.0
    mist_depth: float | None = None

    def __post_init__(self) -> None:
        try:
            w, h = int(self.width), int(self.height)
        except (TypeError, ValueError):
            raise KasumiInputError("view: width and height must be integers (pixels)") from None
        if w < 1 or h < 1 or w != self.width or h != self.height:
            raise KasumiInputError(f"view: image size {self.width}x{self.height} must be positive integers")
        for name in ("focal_mm", "sensor_width_mm", "sensor_height_mm", "unit_scale"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise KasumiInputError(f"view: {name} = {v!r} must be a positive number")
        for name in ("shift_x", "shift_y", "mist_start"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise KasumiInputError(f"view: {name} = {v!r} must be a finite number")
        if self.mist_depth is not None and not (
            isinstance(self.mist_depth, (int, float)) and math.isfinite(self.mist_depth) and self.mist_depth > 0
        ):
            raise KasumiInputError(f"view: mist_depth = {self.mist_depth!r} must be a positive number or null")
        if self.sensor_fit not in SENSOR_FITS:
            raise KasumiInputError(f"view: sensor_fit {self.sensor_fit!r} must be one of {', '.join(SENSOR_FITS)}")
        m = np.asarray(self.matrix_world, dtype=np.float64) if _is_matrix(self.matrix_world) else None
        if m is None or m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise KasumiInputError("view: matrix_world must be a 4x4 list of finite numbers (camera to world)")
        r = m[:3, :3]
        if np.any(np.linalg.norm(r, axis=0) < 1e-12) or abs(np.linalg.det(r)) < 1e-12:
            raise KasumiInputError("view: matrix_world has a singular rotation part")
        object.__setattr__(self, "matrix_world", m.tolist())

    # ------------------------------------------------------------------ JSON
    @classmethod
    def from_json(cls, path_or_dict: str | os.PathLike[str] | dict[str, Any] | CameraView) -> CameraView:
        """Build from a JSON file path, a JSON string or a dict (keys = field names).

        Raises
        ------
        KasumiInputError
            Unreadable file, invalid JSON, unknown or invalid keys.
        """
        if isinstance(path_or_dict, CameraView):
            return path_or_dict
        if isinstance(path_or_dict, dict):
            data = path_or_dict
            origin = "view"
        else:
            s = str(path_or_dict)
            if s.lstrip().startswith("{"):
                text, origin = s, "view JSON"
            else:
                p = Path(s)
                if not p.is_file():
                    raise KasumiInputError(
                        f"{p}: no such view file (a JSON with the camera, see 'kasumi composite --help')"
                    )
                try:
                    text = p.read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as exc:
                    raise KasumiInputError(f"{p}: cannot read the view file ({type(exc).__name__})") from None
                origin = str(p)
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise KasumiInputError(f"{origin}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
            if not isinstance(data, dict):
                raise KasumiInputError(f"{origin}: expected a JSON object with the camera fields")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise KasumiInputError(
                f"{origin}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(names))}"
            )
        try:
            return cls(**data)
        except KasumiInputError as exc:
            raise KasumiInputError(f"{origin}: {str(exc).removeprefix('view: ')}") from None
        except TypeError as exc:
            raise KasumiInputError(f"{origin}: {exc}") from None

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """The JSON text (written to ``path`` when given)."""
        text = json.dumps(asdict(self), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n", encoding="utf-8")
        return text

    # -------------------------------------------------------------- geometry
    def focal_px(self) -> float:
        """Focal length in pixels (pixel aspect 1)."""
        if self.sensor_fit == "AUTO":
            return self.focal_mm / self.sensor_width_mm * max(self.width, self.height)
        if self.sensor_fit == "HORIZONTAL":
            return self.focal_mm / self.sensor_width_mm * self.width
        return self.focal_mm / self.sensor_height_mm * self.height

    def principal_point(self) -> tuple[float, float]:
        """Image position (x, y) of the optical axis, OpenCV pixel coordinates."""
        if self.sensor_fit == "AUTO":
            size = max(self.width, self.height)
        else:
            size = self.width if self.sensor_fit == "HORIZONTAL" else self.height
        cx = (self.width - 1) / 2.0 - self.shift_x * size
        cy = (self.height - 1) / 2.0 + self.shift_y * size
        return cx, cy

    def rotation(self) -> NDArray[np.float64]:
        """Camera-to-world rotation (3x3, columns normalised)."""
        r = np.asarray(self.matrix_world, dtype=np.float64)[:3, :3]
        rot: NDArray[np.float64] = r / np.linalg.norm(r, axis=0)
        return rot


def _is_matrix(m: object) -> bool:
    try:
        a = np.asarray(m, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return bool(a.ndim == 2)


def camera_rays(
    view: CameraView, rows: slice | None = None, *, at: tuple[ArrayLike, ArrayLike] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Camera-space ray coordinates (x, y) on the plane z = -1 (float64).

    ``at``: (columns, rows) as fractional pixel indices (0 = the centre of the
    first pixel) instead of every pixel's centre, e.g. the sample positions of
    a reduced map.

    Returns
    -------
    x : ndarray (W,)
        Right-positive coordinate of each column.
    y : ndarray (H,) or the ``rows`` slice of it
        Up-positive coordinate of each row.
    """
    f = view.focal_px()
    cx, cy = view.principal_point()
    if at is not None:
        cols, rws = (np.asarray(a, dtype=np.float64) for a in at)
    else:
        cols, rws = np.arange(view.width, dtype=np.float64), np.arange(view.height, dtype=np.float64)
    x = (cols - cx) / f
    y = (cy - rws) / f
    if rows is not None:
        y = y[rows]
    return x, y


def ray_length_factor(
    view: CameraView, dtype: DTypeLike = np.float32, *, at: tuple[ArrayLike, ArrayLike] | None = None
) -> NDArray[np.floating[Any]]:
    """sqrt(1 + x^2 + y^2) per pixel (or at the ``at`` positions of :func:`camera_rays`): radial
    distance per unit planar depth, computed in ``dtype``.

    Examples
    --------
    >>> v = CameraView(width=3, height=1, focal_mm=18.0, sensor_width_mm=36.0)
    >>> np.round(ray_length_factor(v).astype(float), 4).tolist()  # 90 degree horizontal FOV
    [[1.2019, 1.0, 1.2019]]
    """
    x, y = camera_rays(view, at=at)
    out = np.add.outer((y * y).astype(dtype), (x * x + 1.0).astype(dtype))
    return cast("NDArray[np.floating[Any]]", np.sqrt(out, out=out))


def world_directions(view: CameraView) -> NDArray[np.float64]:
    """Unit world direction of every pixel's ray, (H, W, 3) float64 (east, north, up)."""
    x, y = camera_rays(view)
    r = view.rotation()
    d = r[:, 0][None, None, :] * x[None, :, None] + r[:, 1][None, None, :] * y[:, None, None] - r[:, 2][None, None, :]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d


def view_directions(
    view: CameraView, dtype: DTypeLike = np.float64, *, at: tuple[ArrayLike, ArrayLike] | None = None
) -> tuple[NDArray[np.floating[Any]], NDArray[np.floating[Any]]]:
    """Per-pixel zenith angle and azimuth (radians) of the camera rays, in ``dtype``.

    The ray through (x, y) is R (x, y, -1), so each world component is a sum
    of a column term and a row term: three (H, W) planes, no (H, W, 3) array
    of unit vectors (float32 at 8K: several times faster than the float64
    vectors). ``at``: the sample positions of :func:`camera_rays`.

    Returns
    -------
    zenith : ndarray (H, W)
        0 at the zenith, pi/2 at the horizon, > pi/2 below it.
    azimuth : ndarray (H, W)
        In [0, 2 pi), from north (+Y) towards east (+X).

    Examples
    --------
    >>> z, a = view_directions(CameraView(width=3, height=3))
    >>> round(float(np.degrees(z[1, 1])), 6), round(float(np.degrees(a[1, 1])), 6)
    (90.0, 0.0)
    """
    zen, xy = _zenith(view, dtype, at, keep_xy=True)
    assert xy is not None
    az = np.arctan2(xy[0], xy[1], out=xy[0])
    az[az < 0] += az.dtype.type(2 * np.pi)
    return zen, az


def view_zenith(
    view: CameraView, dtype: DTypeLike = np.float64, *, at: tuple[ArrayLike, ArrayLike] | None = None
) -> NDArray[np.floating[Any]]:
    """The zenith angle of :func:`view_directions` alone (no arctan2: half the time at 8K).

    >>> round(float(np.degrees(view_zenith(CameraView(width=3, height=3))[1, 1])), 6)
    90.0
    """
    return _zenith(view, dtype, at, keep_xy=False)[0]


def _zenith(
    view: CameraView, dtype: DTypeLike, at: tuple[ArrayLike, ArrayLike] | None, keep_xy: bool
) -> tuple[NDArray[np.floating[Any]], tuple[NDArray[np.floating[Any]], NDArray[np.floating[Any]]] | None]:
    x, y = camera_rays(view, at=at)
    r = view.rotation()

    def comp(i: int) -> NDArray[np.floating[Any]]:
        return cast(
            "NDArray[np.floating[Any]]",
            np.add.outer((r[i, 1] * y - r[i, 2]).astype(dtype), (r[i, 0] * x).astype(dtype)),
        )

    zen = comp(2)
    norm = np.square(zen)
    for i in (0, 1):
        d = comp(i)
        norm += np.square(d, out=d)
    np.sqrt(norm, out=norm)
    zen /= norm
    del norm
    np.clip(zen, -1.0, 1.0, out=zen)
    np.arccos(zen, out=zen)
    return zen, ((comp(0), comp(1)) if keep_xy else None)


def perspective_pose(view: CameraView) -> dict[str, float]:
    """``EstimateOptions`` fields that make :class:`core.fisheye.PerspectiveCamera` the camera of ``view``.

    The heading (azimuth of the optical axis from north towards east) becomes
    ``north_offset_deg``, the axis' elevation ``tilt_deg``, the turn of
    image-right below the horizon ``roll_deg``, and the sensor width is the
    one that gives the view's focal length in pixels across its width (any
    ``sensor_fit``). A photo of another resolution but the same aspect keeps
    the pose. Lens shift moves the optical axis off the frame's centre, which
    the pinhole model of the estimate does not take: refused.

    >>> v = CameraView(width=400, height=300, focal_mm=50.0, sensor_width_mm=36.0,
    ...                matrix_world=[[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 1.6], [0, 0, 0, 1]])
    >>> {k: round(v, 6) for k, v in perspective_pose(v).items()}  # level, looking north
    {'focal_length_mm': 50.0, 'sensor_width_mm': 36.0, 'tilt_deg': 0.0, 'roll_deg': 0.0, 'north_offset_deg': 0.0}
    """
    if abs(view.shift_x) > 1e-4 or abs(view.shift_y) > 1e-4:
        raise KasumiInputError(
            f"camera lens shift ({view.shift_x:g}, {view.shift_y:g}): estimating from the "
            "background photo needs Shift X and Y at 0 (or use a sky photo)"
        )
    r = view.rotation()
    right, up, fwd = r[:, 0], r[:, 1], -r[:, 2]
    tilt = math.degrees(math.asin(float(np.clip(fwd[2], -1.0, 1.0))))
    if abs(tilt) > MAX_POSE_TILT_DEG:
        raise KasumiInputError(
            f"the camera looks {tilt:.1f} degrees from the horizon: its heading is undefined; "
            "estimate from a fisheye sky photo instead"
        )
    return {
        "focal_length_mm": float(view.focal_mm),
        "sensor_width_mm": float(view.focal_mm) * view.width / view.focal_px(),
        "tilt_deg": tilt + 0.0,  # + 0.0: no "-0.0" in the JSON
        "roll_deg": math.degrees(math.atan2(-float(right[2]), float(up[2]))) + 0.0,
        "north_offset_deg": math.degrees(math.atan2(float(fwd[0]), float(fwd[1]))) % 360.0,
    }
