"""
Airlight (Eq. 4)
================

I_inf, the colour of the horizon-path light a distant object fades to, per
pixel of the render. The paper's Eq. 4 transfers a clear-sky pixel b to the
object's pixel a at the same azimuth with the Preetham luminance gradation:

    I_inf^a = I_inf^b * F(theta_a) / F(theta_b),   F(theta) = 1 + A_Y(T) exp(B_Y(T) / cos theta)

(:func:`core.sky.preetham.perez_luminance_gradient`; view zenith angles are
clamped just above the horizon, so objects seen level or below get the
horizon value.)

- :func:`airlight_map`: the per-pixel I_inf from one of three sources.
- :func:`sky_reference_from_background`: the clear-sky pixel above the
  skyline in each column of a perspective background photo.
- :func:`sky_reference_from_fisheye`: clear-sky colours per azimuth from a
  fisheye sky photo.
- :func:`gradient_ratio`: F(theta_a) / F(theta_b) with its validity guard.
- :func:`cached_view_directions`: a view's per-pixel zenith and azimuth, cached.
- :func:`check_airlight_color`: a constant colour checked as ``--airlight-color``
  is (three finite numbers in [0, 1e6], :mod:`core.options`).

Which source to use
-------------------
- ``background`` (default): the background photo shows sky above the objects'
  skyline. Best match: same camera, same exposure, same white balance as
  the photo the object is composited into. Needs the view (``--view``) for
  the zenith angle of every pixel; without it a level camera is assumed.
- ``sky``: the background shows no usable sky (tele shot of a hillside,
  overcast band at the top) but a fisheye sky photo from the same time and
  place exists. The fisheye's exposure must match the background's (or set
  ``sky_options={"exposure": k}``), and its orientation (``north_offset_deg``,
  ``mirror``) must be right, since the colour is taken at the object's azimuth.
- ``color``: neither photo has clear sky at the object's azimuth (clouds,
  sun glare), or you want art direction: one constant RGB, no gradient.

References
----------
- Morales, Oishi, Ikeuchi, Eq. 4.
- Preetham, Shirley, Smits 1999, Perez luminance distribution.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiEstimationError, KasumiInputError
from .camera_view import CameraView, view_directions, view_zenith

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ..fisheye import FisheyeCamera

__all__ = [
    "AIRLIGHT_SOURCES",
    "HORIZON_MARGIN_RAD",
    "airlight_map",
    "airlight_reference",
    "cached_view_directions",
    "check_airlight_color",
    "gradient_ratio",
    "sky_reference_from_background",
    "sky_reference_from_fisheye",
]

AIRLIGHT_SOURCES = ("background", "sky", "color")
"""Values of ``--airlight-from``."""

HORIZON_MARGIN_RAD = math.radians(0.3)
"""Sky reference pixels must be at least this far above the horizon."""

_REC709_Y = np.array([0.2126, 0.7152, 0.0722], np.float32)


def _luminance(img: NDArray[np.float32]) -> NDArray[np.float32]:
    """Rec.709 Y of an (H, W, >=3) float32 image, summed plane by plane (numpy 1.26's matmul with an inner
    dimension of 3 took 31 s for a 4K frame here; this takes 0.8 s and gives the same float32 values)."""
    y = img[..., 0] * _REC709_Y[0]
    y += img[..., 1] * _REC709_Y[1]
    y += img[..., 2] * _REC709_Y[2]
    return cast("NDArray[np.float32]", y)


def check_airlight_color(color: object) -> tuple[float, ...] | None:
    """A constant airlight colour as ``--airlight-color`` takes it: three finite numbers in [0, 1e6].

    >>> check_airlight_color([1, 0.5, 0.25])
    (1.0, 0.5, 0.25)
    >>> check_airlight_color([1e300, 1, 1])
    Traceback (most recent call last):
    ...
    core.errors.KasumiInputError: --airlight-color 1e+300: expected a value in [0, 1e+06]
    """
    from ..options import check_value, option

    if isinstance(color, (str, bytes)):
        raise KasumiInputError(f"--airlight-color {color!r}: expected three numbers R G B")
    if color is None:
        return None
    checked: tuple[float, ...] = check_value(option("airlight_color"), list(np.asarray(color, dtype=object).ravel()))
    return checked


_DIRECTIONS_CACHE: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}
_ZENITH_CACHE: dict[str, NDArray[np.float32]] = {}


def cached_view_directions(view: CameraView) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(zenith, azimuth) float32 of every pixel of ``view`` (:func:`view_directions`), cached for
    the last few views (a frame's airlight and the add-on's view maps ask for the same camera)."""
    key = view.to_json()
    hit = _DIRECTIONS_CACHE.get(key)
    if hit is None:
        hit = view_directions(view, np.float32)
        if len(_DIRECTIONS_CACHE) > 4:
            _DIRECTIONS_CACHE.clear()
        _DIRECTIONS_CACHE[key] = hit
        _ZENITH_CACHE[key] = hit[0]
    return hit


def cached_view_zenith(view: CameraView) -> NDArray[np.float32]:
    """The zenith of :func:`cached_view_directions` alone (what a background photo's sky reference needs:
    no azimuth, half the time)."""
    key = view.to_json()
    hit = _ZENITH_CACHE.get(key)
    if hit is None:
        hit = _DIRECTIONS_CACHE[key][0] if key in _DIRECTIONS_CACHE else view_zenith(view, np.float32)
        if len(_ZENITH_CACHE) > 4:
            _ZENITH_CACHE.clear()
        _ZENITH_CACHE[key] = hit
    return hit


def _gradient(turbidity: float, theta: ArrayLike) -> NDArray[np.float64]:
    from ..sky.preetham import perez_luminance_gradient

    return np.asarray(perez_luminance_gradient(turbidity, theta), dtype=np.float64)


def gradient_ratio(turbidity: float, theta_a: ArrayLike, theta_b: ArrayLike) -> NDArray[np.float64] | None:
    """F(theta_a) / F(theta_b) of Eq. 4, or None where the model is invalid.

    The Perez Y gradation is negative near the zenith for T < 1.643 and
    unreliable below T = 1.7 (:data:`core.sky.preetham.SAFE_MIN_TURBIDITY`);
    there this returns None and the caller uses the sky pixel's colour without
    the gradient.

    Examples
    --------
    >>> r = gradient_ratio(3.0, np.radians(89.0), np.radians(80.0))
    >>> bool(r > 1.0)  # the sky brightens towards the horizon
    True
    """
    from ..sky.preetham import SAFE_MIN_TURBIDITY

    if turbidity < SAFE_MIN_TURBIDITY:
        return None
    fa = _gradient(turbidity, np.asarray(theta_a, dtype=np.float64))
    fb = _gradient(turbidity, np.asarray(theta_b, dtype=np.float64))
    if np.any(fb <= 0) or np.any(fa <= 0) or not (np.all(np.isfinite(fa)) and np.all(np.isfinite(fb))):
        return None
    return fa / fb


def _box_fill(values: NDArray[np.float64], found: NDArray[np.bool_], window: int) -> NDArray[np.float64]:
    """Smooth (W, C) values over columns with a normalised box filter that
    ignores missing columns, then fill gaps by linear interpolation."""
    w = values.shape[0]
    k = np.ones(max(1, window | 1))
    wsum = np.convolve(found.astype(np.float64), k, mode="same")
    out = np.empty_like(values, dtype=np.float64)
    idx = np.arange(w)
    good = wsum > 0
    for c in range(values.shape[1]):
        v = np.convolve(np.where(found, values[:, c], 0.0), k, mode="same")
        sm = np.where(good, v / np.maximum(wsum, 1e-12), np.nan)
        ok = np.isfinite(sm)
        out[:, c] = np.interp(idx, idx[ok], sm[ok])
    return out


def sky_reference_from_background(
    rgb: ArrayLike,
    view: CameraView,
    *,
    unusable: NDArray[np.bool_] | None = None,
    sky_mask: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Clear-sky colour and zenith angle per column of a perspective photo.

    In every column the sky is the run of pixels from the top of the image
    that are above the horizon, usable (not saturated or invalid) and
    sky-like: the column's top is at least 40 % as bright as the brightest
    tops (90th percentile; a tower reaching the frame edge is not sky), the
    luminance stays within a factor 2 of the column's top and no step
    exceeds 20-25 % between neighbouring rows (a skyline is a sharp edge). The
    reference is the mean of a few rows just above where that run ends (the
    sky closest to the horizon), smoothed over neighbouring columns; columns
    without sky borrow from their neighbours.

    Parameters
    ----------
    rgb : ndarray (H, W, 3)
        Linear background photo.
    view : CameraView
        The photo's camera (its size must match).
    unusable : ndarray (H, W) bool, optional
        Saturated or invalid pixels.
    sky_mask : ndarray (H, W) bool, optional
        User mask of clear sky (replaces the automatic sky-likeness test).

    Returns
    -------
    colour : ndarray (W, 3) float64
    theta : ndarray (W,) float64
        Zenith angle of the reference in each column (radians).
    columns_found : int

    Raises
    ------
    KasumiEstimationError
        When no column shows clear sky.
    """
    img = np.asarray(rgb, dtype=np.float32)
    h, w = img.shape[:2]
    if (view.width, view.height) != (w, h):
        raise KasumiInputError(f"the view is {view.width}x{view.height} but the background is {w}x{h}")
    zen = cached_view_zenith(view)
    y = _luminance(img)
    ok = (zen < (np.pi / 2 - HORIZON_MARGIN_RAD)) & np.isfinite(y) & (y > 0)
    if unusable is not None:
        ok &= ~np.asarray(unusable, dtype=bool)
    if sky_mask is not None:
        m = np.asarray(sky_mask, dtype=bool)
        if m.shape != (h, w):
            raise KasumiInputError("the sky mask and the background differ in size")
        skylike = ok & m
    else:
        top_rows = max(3, h // 100)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ytop = np.nanmedian(np.where(ok[:top_rows], y[:top_rows], np.nan), axis=0)
            # Sky is the bright part of the frame top: a column whose top is far darker
            # than the brightest tops (a tower, a tree reaching the frame edge) has no sky.
            bright = np.nanpercentile(ytop, 90) if np.isfinite(ytop).any() else np.nan
        with np.errstate(invalid="ignore", divide="ignore"):
            ytop = np.where(ytop >= 0.4 * bright, ytop, np.nan)
            tmp = y / ytop[None, :]  # relative to the column's top; one float plane at a time (8K: 133 MB each)
            skylike = ok & (tmp >= 0.5) & (tmp <= 2.0)
            np.maximum(y[:-1], 1e-30, out=tmp[1:])
            np.divide(y[1:], tmp[1:], out=tmp[1:])  # the step from the row above (the first row: 1)
            tmp[0] = 1.0
            skylike &= (tmp >= 0.8) & (tmp <= 1.25)
            del tmp
    count = _top_run(skylike)
    margin = max(2, h // 200)
    band = max(3, h // 100)
    found = count >= margin + band
    colour = np.zeros((w, 3))
    theta = np.zeros(w)
    cols = np.flatnonzero(found)
    if cols.size == 0:
        raise KasumiEstimationError(
            "no clear sky found above the skyline in the background photo; "
            "use --airlight-from sky (fisheye photo) or --airlight-from color R G B"
        )
    _refuse_flat_grey(img, np.isfinite(y) & (y > 0), y)
    ends = count[cols] - margin
    for k in range(band):
        rows = ends - band + k
        colour[cols] += img[rows, cols, :3]
        theta[cols] += zen[rows, cols]
    colour[cols] /= band
    theta[cols] /= band
    window = max(5, w // 50)
    smoothed = _box_fill(np.concatenate([colour, theta[:, None]], axis=1), found, window)
    return smoothed[:, :3], smoothed[:, 3], int(cols.size)


def _top_run(mask: NDArray[np.bool_]) -> NDArray[np.intp]:
    """Per column, how many rows from the top are all True (the first False's row; the height when none):
    ``logical_and.accumulate(mask, axis=0).sum(axis=0)`` by one argmin, 4-8x faster at 4K."""
    first = np.argmin(mask, axis=0)
    h, w = mask.shape
    return cast("NDArray[np.intp]", np.where(mask[first, np.arange(w)], h, first))


FLAT_GREY_BLUENESS = 0.15
"""|ln(B/R)| below this is a neutral grey (the estimator's GREY_SKY_BLUENESS)."""

FLAT_GREY_SPREAD = 0.02
"""A plate whose luminance varies by less than this (relative standard deviation) over the whole frame is flat."""


def _refuse_flat_grey(img: NDArray[np.float32], ok: NDArray[np.bool_], lum: NDArray[np.float32]) -> None:
    """A uniform neutral plate (one grey from top to bottom: a backdrop, a placeholder, fog) shows no sky.

    The whole frame, not its top: a hazy or overcast sky above a skyline is grey and flat too, and it is the
    airlight such a photo shows; a plate without a skyline has no sky to take it from. ``lum``: the
    plate's Rec.709 luminance. Sums in float64 over the usable pixels, without copying them (an 8K plate
    would need 1.2 GB of float64 copies)."""
    n = int(np.count_nonzero(ok))
    if n < 16:
        return

    def mean(a: NDArray[np.float32]) -> float:
        return float(np.sum(a, where=ok, dtype=np.float64)) / n

    m_lum = mean(lum)
    step = max(1, (1 << 22) // max(lum.shape[1], 1))  # squares of a few rows at a time (an 8K plane: 265 MB)
    sq = sum(
        float(np.sum(np.square(lum[r : r + step], dtype=np.float64), where=ok[r : r + step]))
        for r in range(0, lum.shape[0], step)
    )
    var = max(sq / n - m_lum * m_lum, 0.0)
    spread = float(np.sqrt(var) / max(m_lum, 1e-30))
    blueness = float(np.log(max(mean(img[..., 2]), 1e-30) / max(mean(img[..., 0]), 1e-30)))
    if abs(blueness) < FLAT_GREY_BLUENESS and spread < FLAT_GREY_SPREAD:
        raise KasumiEstimationError(
            f"no clear sky in the background photo: it is one flat grey from top to bottom (ln B/R = "
            f"{blueness:.2f}, luminance spread {100 * spread:.1f} %), no sky above a skyline; use --airlight-from "
            "sky (fisheye photo) or --airlight-from color R G B"
        )


def sky_reference_from_fisheye(
    sky_rgb: ArrayLike,
    camera: FisheyeCamera,
    *,
    unusable: NDArray[np.bool_] | None = None,
    reference_zenith: float | None = None,
    n_azimuths: int = 360,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Clear-sky colour per azimuth near the horizon of a fisheye sky photo.

    Samples a 5 x 5 patch (zenith +-2 deg, azimuth +-1.5 deg) around
    ``reference_zenith`` at every azimuth bin and takes the per-channel median
    of the usable samples (robust to a stray cloud edge or a flare).

    Parameters
    ----------
    sky_rgb : ndarray (H, W, 3)
        Linear fisheye photo.
    camera : core.fisheye.FisheyeCamera
    unusable : ndarray (H, W) bool, optional
    reference_zenith : float, optional
        Radians; default min(80 deg, field-of-view edge - 3 deg).

    Returns
    -------
    azimuths : ndarray (n,) radians
    colour : ndarray (n, 3)
    theta_b : float (radians)
    """
    img = np.asarray(sky_rgb, dtype=np.float32)
    h, w = img.shape[:2]
    if reference_zenith is None:
        reference_zenith = min(math.radians(80.0), camera.max_zenith - math.radians(3.0))
    theta_b = float(reference_zenith)
    if not (0 < theta_b < min(camera.max_zenith, np.pi / 2)):
        raise KasumiInputError(
            "the sky reference zenith must lie inside the fisheye's field of view, above the horizon"
        )
    az = np.arange(n_azimuths) * (2 * np.pi / n_azimuths)
    dz = np.radians(np.linspace(-2.0, 2.0, 5))
    da = np.radians(np.linspace(-1.5, 1.5, 5))
    zz = theta_b + dz[None, :, None] + 0 * da[None, None, :] + 0 * az[:, None, None]
    aa = az[:, None, None] + da[None, None, :] + 0 * dz[None, :, None]
    x, y = camera.direction_to_pixel(zz, aa)
    xi = np.rint(x).astype(np.int64)
    yi = np.rint(y).astype(np.int64)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    xi = np.clip(xi, 0, w - 1)
    yi = np.clip(yi, 0, h - 1)
    samples = img[yi, xi, :3].astype(np.float64)
    good = inside & np.all(np.isfinite(samples), axis=-1) & (samples.sum(axis=-1) > 0)
    if unusable is not None:
        good &= ~np.asarray(unusable, dtype=bool)[yi, xi]
    samples[~good] = np.nan
    flat = samples.reshape(n_azimuths, -1, 3)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            colour = np.nanmedian(flat, axis=1)
    found = np.all(np.isfinite(colour), axis=1)
    if not found.any():
        raise KasumiEstimationError(
            "no usable sky pixels near the horizon of the fisheye photo; "
            "check its image circle/orientation or use --airlight-from color R G B"
        )
    if not found.all():
        # circular interpolation over the missing azimuths
        idx = np.arange(n_azimuths)
        good_idx = idx[found]
        ext = np.concatenate([good_idx - n_azimuths, good_idx, good_idx + n_azimuths])
        for c in range(3):
            vals = np.tile(colour[found, c], 3)
            colour[:, c] = np.interp(idx, ext, vals)
    return az, colour, theta_b


def _camera_from_options(sky_arr: NDArray[np.float32], options: Mapping[str, Any], notes: list[str]) -> FisheyeCamera:
    """FisheyeCamera of a sky photo: the options given; the image circle is
    detected when none of cx, cy, radius is given (else the inscribed circle)."""
    from ..fisheye import FisheyeCamera, detect_image_circle

    h, w = sky_arr.shape[:2]
    opts = dict(options or {})
    keys = {"projection", "fov_deg", "north_offset_deg", "mirror"}
    kw = {k: opts[k] for k in keys if k in opts}
    cam = FisheyeCamera.centered(w, h, **kw)
    if any(k in opts for k in ("cx", "cy", "radius")):
        return cam.with_circle(opts.get("cx", cam.cx), opts.get("cy", cam.cy), opts.get("radius", cam.radius))
    try:
        cx, cy, r = detect_image_circle(sky_arr)
        notes.append(f"fisheye image circle detected at ({cx:.1f}, {cy:.1f}), radius {r:.1f} px")
        return cam.with_circle(cx, cy, r)
    except KasumiInputError:
        notes.append("fisheye image circle not detected: the inscribed circle is assumed")
        return cam


_SKY_OPTION_KEYS = {
    "projection",
    "fov_deg",
    "north_offset_deg",
    "mirror",
    "cx",
    "cy",
    "radius",
    "exposure",
    "reference_zenith_deg",
}


def _checked_sky_options(opts: Mapping[str, Any]) -> dict[str, Any]:
    """The sky options with null values dropped (= default) and types checked,
    so a typo in --sky-options JSON is a one-line error, not a traceback."""
    out = {k: v for k, v in opts.items() if v is not None}
    for k, v in out.items():
        if k == "projection":
            ok = isinstance(v, str)
            what = "a projection name"
        elif k == "mirror":
            ok = isinstance(v, bool)
            what = "true or false"
        else:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            what = "a finite number"
        if not ok:
            raise KasumiInputError(f"sky option {k} = {v!r} must be {what}")
    return out


def airlight_map(
    view: CameraView,
    turbidity: float,
    *,
    source: str = "background",
    background: ArrayLike | None = None,
    background_unusable: NDArray[np.bool_] | None = None,
    sky_mask: NDArray[np.bool_] | None = None,
    sky: ArrayLike | None = None,
    sky_unusable: NDArray[np.bool_] | None = None,
    sky_options: Mapping[str, Any] | None = None,
    color: ArrayLike | None = None,
    region: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.float32] | list[NDArray[np.float32]], dict[str, Any]]:
    """Per-pixel airlight I_inf (Eq. 4) for the render's pixels.

    Parameters
    ----------
    view : CameraView
        The render's (and background photo's) camera.
    turbidity : float
    source : {'background', 'sky', 'color'}
        See the module notes.
    background : ndarray (H, W, 3), for ``source='background'``
        Linear background photo.
    background_unusable, sky_mask : ndarray (H, W) bool, optional
    sky : ndarray (h, w, 3), for ``source='sky'``
        Linear fisheye sky photo.
    sky_unusable : ndarray (h, w) bool, optional
    sky_options : dict, optional
        For ``sky``: FisheyeCamera settings (``projection``, ``fov_deg``,
        ``north_offset_deg``, ``mirror``, ``cx``, ``cy``, ``radius``; without
        any of the last three the image circle is detected) plus
        ``exposure`` (scale applied to the fisheye colours) and
        ``reference_zenith_deg``.
    color : RGB triple, for ``source='color'``
    region : ndarray (H, W) bool, optional
        Pixels whose airlight is reported in ``info["mean"]`` (e.g. alpha > 0).

    Returns
    -------
    airlight : ndarray (3,) or list of 3 (H, W) float32 planes
    info : dict
        ``source``, ``mean`` (RGB over ``region``), ``gradient`` (bool), ``notes``.
    """
    from ..scattering import check_turbidity

    t = check_turbidity(turbidity)
    notes: list[str] = []
    if source not in AIRLIGHT_SOURCES:
        raise KasumiInputError(f"--airlight-from {source!r}: use one of {', '.join(AIRLIGHT_SOURCES)}")
    if source == "color":
        if color is None:
            raise KasumiInputError("--airlight-from color needs --airlight-color R G B (linear values)")
        rgb = np.asarray(check_airlight_color(color), dtype=np.float64)
        return rgb.astype(np.float32), {"source": "color", "mean": rgb.tolist(), "gradient": False, "notes": notes}
    zen = cached_view_zenith(view)
    ref, theta_b, ref_notes = airlight_reference(
        view,
        source,
        background=background,
        background_unusable=background_unusable,
        sky_mask=sky_mask,
        sky=sky,
        sky_unusable=sky_unusable,
        sky_options=sky_options,
    )
    notes += ref_notes
    ratio: NDArray[np.float64] | float | None = gradient_ratio(t, zen.astype(np.float64), theta_b)
    if ratio is None:
        notes.append("Eq. 4 gradient not applied: the Perez Y gradation is invalid for T < 1.7")
        ratio = 1.0
        grad = False
    else:
        grad = True
    ref32 = np.asarray(ref, dtype=np.float32)
    r32 = np.asarray(ratio, dtype=np.float32)
    planes = []
    for c in range(3):
        plane = np.empty(zen.shape, np.float32)
        np.multiply(ref32[..., c], r32, out=plane)  # broadcasts (1, W) or (H, W) against (H, W)
        planes.append(plane)
    if region is not None and np.any(region):
        mean = [float(p[region].mean()) for p in planes]
    else:
        mean = [float(p.mean()) for p in planes]
    return planes, {"source": source, "mean": mean, "gradient": grad, "notes": notes}


def airlight_reference(
    view: CameraView,
    source: str = "background",
    *,
    background: ArrayLike | None = None,
    background_unusable: NDArray[np.bool_] | None = None,
    sky_mask: NDArray[np.bool_] | None = None,
    sky: ArrayLike | None = None,
    sky_unusable: NDArray[np.bool_] | None = None,
    sky_options: Mapping[str, Any] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
    """The T-independent half of Eq. 4: the sky reference I_inf^b and its zenith angle theta_b.

    Returns
    -------
    ref : ndarray (1, W, 3) (background: one per column) or (H, W, 3) (sky: by azimuth)
    theta_b : ndarray broadcastable to (H, W), radians
    notes : list of str

    :func:`airlight_map` multiplies ``ref`` by F(theta_a) / F(theta_b); the
    Blender node group does the same from an image of ``ref`` and ``theta_b``.
    """
    notes: list[str] = []
    if source == "background":
        if background is None:
            raise KasumiInputError("--airlight-from background needs the background photo")
        col_rgb, col_theta, nfound = sky_reference_from_background(
            background, view, unusable=background_unusable, sky_mask=sky_mask
        )
        notes.append(f"sky reference found in {nfound} of {view.width} columns")
        ref = col_rgb[None, :, :]
        theta_b = col_theta[None, :]
    else:
        if sky is None:
            raise KasumiInputError("--airlight-from sky needs --sky SKY (a fisheye sky photo)")
        opts = dict(sky_options or {})
        unknown = set(opts) - _SKY_OPTION_KEYS
        if unknown:
            raise KasumiInputError(f"unknown sky option(s) {', '.join(sorted(unknown))}")
        opts = _checked_sky_options(opts)
        sky_arr = np.asarray(sky, dtype=np.float32)
        cam = _camera_from_options(sky_arr, opts, notes)
        rz = opts.get("reference_zenith_deg")
        azs, colours, tb = sky_reference_from_fisheye(
            sky_arr, cam, unusable=sky_unusable, reference_zenith=None if rz is None else math.radians(float(rz))
        )
        exposure = float(opts.get("exposure", 1.0))
        if not (math.isfinite(exposure) and exposure > 0):
            raise KasumiInputError("sky option exposure must be a positive number")
        zen, az = cached_view_directions(view)
        n = azs.size
        k = np.rint(az.astype(np.float64) / (2 * np.pi) * n).astype(np.int64) % n
        ref = colours[k] * exposure
        theta_b = np.full(zen.shape, tb)
        notes.append("airlight from the fisheye sky photo at the object's azimuth")
    return np.asarray(ref, dtype=np.float32), np.asarray(theta_b, dtype=np.float64), notes
