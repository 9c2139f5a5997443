"""
File-level compositing
======================

:func:`composite_files` reads a Blender render (multilayer EXR with Combined
RGBA and Depth and/or Mist, or a plain RGBA EXR plus a separate depth EXR),
the background photo and optionally a fisheye sky photo, applies the spectral
aerial perspective (Eqs. 2-4) and writes the composite. It is what
``kasumi composite`` and the Blender batch script call.

The render's colour is taken as premultiplied linear RGBA (Cycles' Combined
pass). The background photo is decoded to linear light
(:func:`core.io.images.read_image`: sRGB for 8/16-bit files, as is for EXR).

Every image is read header first against the pixel limit (``max_pixels``,
``--max-pixels``). What the render cannot hold is repaired and said, in the
summary's ``warnings`` (:func:`repair_render`): NaN/inf colour or alpha
(the pixel is made empty), negative RGB (clamped to 0), alpha above 1 or
below 0 (clipped to [0, 1]). The constant airlight colour is checked like
``--airlight-color`` (finite, in [0, 1e6]) and the composite itself before
it is written: a NaN or infinite output pixel is refused (exit 2), never
written.

Public: :func:`composite_files`, :func:`load_render`, :func:`repair_render`,
:func:`fit_background`, :func:`check_airlight_color`, :data:`PNG_TOLERANCE`.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiInputError
from ..io.exr import exr_find_channel, exr_layer_rgba, read_exr_channels
from ..io.headers import check_max_pixels
from ..io.images import read_image
from ..io.outputs import check_output_path, write_exr, write_png
from .aerial import composite_over
from .airlight import AIRLIGHT_SOURCES, airlight_map, check_airlight_color
from .camera_view import CameraView
from .distance import prepare_distance

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ..scattering import AttenuationTable
    from ..scattering.cameras import CameraSpec

__all__ = ["PNG_TOLERANCE", "check_airlight_color", "composite_files", "fit_background", "load_render", "repair_render"]

PNG_TOLERANCE = 0.5 / 255.0 / 12.92
"""Half an 8-bit sRGB code value at black, in linear light (1.5e-4): for PNG
output a block whose attenuation changes no pixel by more than this is copied
unchanged (it could not change a code value)."""


def _is_distance_channel(name: str) -> bool:
    """Z of a Depth/Mist pass, or File Output's Depth.V / Mist.V: never colour."""
    return name == "Z" or name.endswith(".Z") or name.endswith(("Depth.V", "Mist.V"))


def _share(n: int, total: int) -> str:
    """``n`` pixels with their share of ``total``, e.g. ``12 pixels (0.3 %)``.

    >>> _share(12, 4000)
    '12 pixels (0.3 %)'
    """
    return f"{n} pixel{'s' if n != 1 else ''} ({100.0 * n / max(total, 1):.2g} %)"


def repair_render(planes: list[NDArray[np.float32]]) -> list[str]:
    """Repair the render's R, G, B, A planes in place; one warning per kind of repair.

    NaN/inf colour or alpha: the pixel is made empty (all planes 0). Negative
    RGB: clamped to 0. Alpha above 1 / below 0: clipped to [0, 1] (a pixel with
    negative alpha is empty).

    >>> import numpy as np
    >>> p = [np.array([[0.5, -0.25]], np.float32), np.zeros((1, 2), np.float32),
    ...      np.zeros((1, 2), np.float32), np.array([[1.5, -1.0]], np.float32)]
    >>> for w in repair_render(p): print(w)
    negative RGB in 1 pixel (50 %) of the render (min -0.25): clamped to 0
    alpha above 1 in 1 pixel (50 %) of the render (max 1.5): clipped to 1
    negative alpha in 1 pixel (50 %) of the render (min -1): clipped to 0, those pixels are empty
    >>> float(p[0][0, 1]), float(p[3][0, 0]), float(p[3][0, 1])
    (0.0, 1.0, 0.0)
    """
    rgb, a = planes[:3], planes[3]
    total = a.size
    warns: list[str] = []
    bad = ~np.isfinite(a)
    for p in rgb:
        bad |= ~np.isfinite(p)
    if bad.any():
        for p in planes:
            p[bad] = 0.0
        warns.append(
            f"NaN/inf colour or alpha in {_share(int(bad.sum()), total)} of the render: set to empty (alpha 0)"
        )
    neg = (rgb[0] < 0) | (rgb[1] < 0) | (rgb[2] < 0)
    if neg.any():
        low = min(float(p.min()) for p in rgb)
        for p in rgb:
            np.maximum(p, 0.0, out=p)
        warns.append(f"negative RGB in {_share(int(neg.sum()), total)} of the render (min {low:.4g}): clamped to 0")
    over, under = a > 1.0, a < 0.0
    if over.any():
        warns.append(
            f"alpha above 1 in {_share(int(over.sum()), total)} of the render (max {float(a.max()):.4g}): clipped to 1"
        )
    if under.any():
        warns.append(
            f"negative alpha in {_share(int(under.sum()), total)} of the render (min {float(a.min()):.4g}): "
            "clipped to 0, those pixels are empty"
        )
    np.clip(a, 0.0, 1.0, out=a)
    return warns


def _check_finite_output(result: Sequence[NDArray[np.float32]], out_p: Path) -> None:
    """Refuse a composite with NaN/inf pixels (never written, never exit 0)."""
    bad = 0
    for p in result:
        bad += int(p.size - np.count_nonzero(np.isfinite(p)))
    if bad:
        raise KasumiInputError(
            f"{out_p}: the composite would hold {bad} NaN/infinite values (inputs near the float32 limit, "
            "about 3.4e38); nothing written: check the render's and the background's pixel values"
        )


def _render_planes(
    path: str | os.PathLike[str], depth_path: str | os.PathLike[str] | None = None, max_pixels: int | None = None
) -> tuple[list[NDArray[np.float32]], NDArray[np.float32], str, list[str], list[str]]:
    channels = read_exr_channels(path, max_pixels=max_pixels)
    if all(_is_distance_channel(k) for k in channels):
        # exr_layer_rgba would take a lone channel as grey colour: depth values as pixels
        raise KasumiInputError(
            f"{path}: has only a depth/mist channel ({', '.join(sorted(channels))}), no colour; "
            "pass the RGBA render as --render (and this file as --depth)"
        )
    rgb, alpha, _ = exr_layer_rgba(channels)
    notes: list[str] = []
    h, w = rgb.shape[:2]
    if alpha is None:
        alpha = np.ones((h, w), np.float32)
        notes.append("the render has no alpha channel: treated as fully opaque (enable Film > Transparent)")
    kind = "depth"
    if depth_path is not None:
        dch = read_exr_channels(depth_path, max_pixels=max_pixels)
        name = exr_find_channel(dch, "Depth.Z", "Z", "Depth.V", "V", "Y", "R")
        if name is None:
            if len(dch) == 1:
                name = next(iter(dch))
            else:
                raise KasumiInputError(f"{depth_path}: no depth channel (expected Z, Depth.Z, V or a single channel)")
        dpass = dch[name]
    else:
        # "Z" only as a plain channel name: a bare suffix match would also find "Mist.Z".
        name = exr_find_channel(channels, "Depth.Z", "Depth.V") or ("Z" if "Z" in channels else None)
        if name is None:
            name = exr_find_channel(channels, "Mist.Z", "Mist.V")
            kind = "mist"
        if name is None:
            raise KasumiInputError(
                f"{path}: no Depth (Z) or Mist pass in the render; enable the Z pass or pass --depth DEPTH.exr"
            )
        dpass = channels[name]
    if dpass.shape != (h, w):
        raise KasumiInputError(f"the depth ({dpass.shape[1]}x{dpass.shape[0]}) and the render ({w}x{h}) differ in size")
    planes = [np.array(rgb[..., c], dtype=np.float32, order="C") for c in range(3)]
    planes.append(np.array(alpha, dtype=np.float32, order="C"))
    return planes, dpass, kind, notes, repair_render(planes)


def load_render(
    path: str | os.PathLike[str], depth: str | os.PathLike[str] | None = None, *, max_pixels: int | None = None
) -> tuple[list[NDArray[np.float32]], NDArray[np.float32], str, list[str]]:
    """Read a render: (4 float32 planes R, G, B, A premultiplied, depth pass, kind, notes).

    The planes are repaired by :func:`repair_render`; its warnings come first in ``notes``.
    """
    planes, dpass, kind, notes, warns = _render_planes(path, depth, max_pixels)
    return planes, dpass, kind, warns + notes


def fit_background(
    rgb: NDArray[np.float32], unusable: NDArray[np.bool_], w: int, h: int, notes: list[str]
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """The photo (and its unusable-pixel mask) at the render size ``w`` x ``h``.

    Same size: returned as is. Same aspect ratio (within 1 %): resized (area
    filter when shrinking) and a note appended. Otherwise a KasumiInputError.
    """
    bh, bw = rgb.shape[:2]
    if (bw, bh) == (w, h):
        return rgb, unusable
    if abs(bw / bh - w / h) > 0.01 * (w / h):
        raise KasumiInputError(
            f"the background is {bw}x{bh} but the render is {w}x{h} (another aspect ratio); "
            "crop the photo or set the render resolution to match"
        )
    import cv2

    interp = cv2.INTER_AREA if bw > w else cv2.INTER_LINEAR
    out = cast("NDArray[np.float32]", cv2.resize(rgb, (w, h), interpolation=interp))  # float32 kept
    un = cv2.resize(unusable.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
    notes.append(f"background resized from {bw}x{bh} to {w}x{h}")
    return out, un


_fit_background = fit_background  # the add-on imported the private name first


def _check_airlight_source(
    airlight_from: str, sky: str | os.PathLike[str] | None, airlight_color: object
) -> tuple[float, ...] | None:
    """The airlight source and what it needs; returns the checked constant color (or None)."""
    if airlight_from not in AIRLIGHT_SOURCES:
        raise KasumiInputError(f"--airlight-from {airlight_from!r}: use one of {', '.join(AIRLIGHT_SOURCES)}")
    if airlight_from == "sky" and sky is None:
        raise KasumiInputError("--airlight-from sky needs --sky SKY (a fisheye sky photo)")
    if airlight_from == "color" and airlight_color is None:
        raise KasumiInputError("--airlight-from color needs --airlight-color R G B")
    return check_airlight_color(airlight_color)


def _depth_warnings(dstats: dict[str, Any], n_pixels: int, kind: str) -> list[str]:
    """The invalid-depth warning (:func:`core.compositing.depth_check.invalid_depth_warning`) as a list."""
    from .depth_check import invalid_depth_warning

    w = invalid_depth_warning(dstats["invalid_depth_pixels"], n_pixels, dstats["pixels_without_depth"], kind)
    return [w] if w else []


def _coverage_ranges(
    dist: NDArray[np.float32], covered: NDArray[np.bool_], table: AttenuationTable, warns: list[str], notes: list[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(gamma_range, distance_m) of the summary over covered pixels; an empty render adds a note."""
    if not covered.any():
        negative = any("negative alpha" in w for w in warns)
        why = "alpha <= 0 everywhere, negative alpha clipped to 0" if negative else "alpha = 0 everywhere"
        notes.append(f"the render is empty ({why}): the output is the background")
        return {"min": None, "max": None}, {"min": None, "max": None}
    dcov = dist[covered]
    finite = dcov[np.isfinite(dcov)]
    dmin = float(finite.min()) if finite.size else math.inf
    dmax = float(dcov.max())
    g_hi = table(np.array([dmin], np.float32))[0]
    g_lo = table(np.array([dmax if math.isfinite(dmax) else np.inf], np.float32))[0]
    return {"min": [float(x) for x in g_lo], "max": [float(x) for x in g_hi]}, {"min": dmin, "max": dmax}


def _plate_and_airlight(
    background: str | os.PathLike[str],
    sky: str | os.PathLike[str] | None,
    airlight_from: str,
    sky_options: Mapping[str, Any] | None,
    airlight_color: ArrayLike | None,
    view: CameraView,
    turbidity: float,
    covered: NDArray[np.bool_],
    limit: int,
    notes: list[str],
) -> tuple[NDArray[np.float32], NDArray[np.float32] | list[NDArray[np.float32]], dict[str, Any]]:
    """(the plate fitted to the render, the airlight I_inf, its info): Eq. 4 from the chosen source."""
    bg = read_image(background, max_pixels=limit)
    bg_rgb, bg_un = fit_background(bg.rgb, bg.saturated | bg.invalid, view.width, view.height, notes)
    sky_rgb = sky_un = None
    if airlight_from == "sky":
        assert sky is not None  # _check_airlight_source refused --airlight-from sky without a sky photo
        si = read_image(sky, max_pixels=limit)
        sky_rgb, sky_un = si.rgb, si.saturated | si.invalid
    al, ainfo = airlight_map(
        view,
        turbidity,
        source=airlight_from,
        background=bg_rgb,
        background_unusable=bg_un,
        sky=sky_rgb,
        sky_unusable=sky_un,
        sky_options=sky_options,
        color=airlight_color,
        region=covered,
    )
    notes += ainfo["notes"]
    return bg_rgb, al, ainfo


def _output_path(out: str | os.PathLike[str], inputs: list[str | os.PathLike[str] | None]) -> Path:
    """The checked ``.exr`` or ``.png`` output path (never an input)."""
    out_p = check_output_path(out, inputs)
    ext = out_p.suffix.lower()
    if ext not in (".exr", ".png"):
        raise KasumiInputError(f"{out_p}: unsupported output type {ext!r}; use .exr or .png")
    return out_p


def _render_distances(
    render: str | os.PathLike[str],
    depth: str | os.PathLike[str] | None,
    limit: int,
    vw: CameraView | None,
    notes: list[str],
) -> tuple[list[NDArray[np.float32]], NDArray[np.float32], dict[str, Any], str, list[str], CameraView]:
    """(the render's RGBA planes, the distance of every pixel, the distance statistics, the pass used,
    the render's warnings, the view of the airlight geometry) of a render (notes added to ``notes``)."""
    planes, dpass, kind, rnotes, warns = _render_planes(render, depth, limit)
    notes += rnotes
    hgt, wid = planes[3].shape
    if vw is not None and (vw.width, vw.height) != (wid, hgt):
        raise KasumiInputError(
            f"the view is {vw.width}x{vw.height} but the render is {wid}x{hgt}; "
            "export the view at the render resolution"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dist, dstats = prepare_distance(dpass, vw, alpha=planes[3], kind=kind)
    notes += dstats.pop("notes")
    eff_view = vw if vw is not None else CameraView(width=wid, height=hgt)
    if vw is None:
        notes.append("no --view: assumed a level 50 mm full-frame camera looking north for the airlight geometry")
    return planes, dist, dstats, kind, warns, eff_view


def _composite_and_write(
    planes: list[NDArray[np.float32]],
    dist: NDArray[np.float32],
    table: AttenuationTable,
    al: NDArray[np.float32] | list[NDArray[np.float32]],
    bg_rgb: NDArray[np.float32],
    out_p: Path,
    threads: int | None,
) -> tuple[dict[str, int], float]:
    """Eq. 2 and alpha-over of the render over the plate, checked finite and written atomically;
    (the composite's pixel counts, its seconds)."""
    ext = out_p.suffix.lower()
    bg_planes = [np.ascontiguousarray(bg_rgb[..., c], dtype=np.float32) for c in range(3)]
    # The change of a pixel is (1 - Gamma) |a I_inf - I0|: scale the tolerance by the
    # brightest airlight so HDR airlight cannot hide a visible change.
    amax = max(float(np.max(p)) if np.ndim(p) else float(p) for p in (al if isinstance(al, list) else list(al)))
    tol = PNG_TOLERANCE / max(1.0, amax) if ext == ".png" else 0.0
    t_comp = time.perf_counter()
    result, kstats = composite_over(planes, dist, table, al, bg_planes, out=bg_planes, threads=threads, tolerance=tol)
    seconds_composite = time.perf_counter() - t_comp
    _check_finite_output(result, out_p)
    if ext == ".exr":
        write_exr(out_p, {"R": result[0], "G": result[1], "B": result[2]})
    else:
        write_png(out_p, np.stack(result, axis=-1))
    return kstats, seconds_composite


def composite_files(
    render: str | os.PathLike[str],
    background: str | os.PathLike[str],
    turbidity: float,
    out: str | os.PathLike[str],
    *,
    depth: str | os.PathLike[str] | None = None,
    height_m: float = 0.0,
    camera: CameraSpec = None,
    view: str | os.PathLike[str] | dict[str, Any] | CameraView | None = None,
    airlight_from: str = "background",
    sky: str | os.PathLike[str] | None = None,
    sky_options: Mapping[str, Any] | None = None,
    airlight_color: ArrayLike | None = None,
    threads: int | None = None,
    max_pixels: int | None = None,
) -> dict[str, Any]:
    """Composite a render over a photo with spectral aerial perspective.

    Parameters
    ----------
    render : path
        Blender multilayer EXR (``ViewLayer.Combined.*`` + ``ViewLayer.Depth.Z``
        and/or ``ViewLayer.Mist.Z``) or a plain RGBA EXR (with ``depth``).
    background : path
        The photo (PNG/JPEG/TIFF/EXR/HDR) at the render's resolution (or the
        same aspect ratio: it is resized).
    turbidity : float
        T in [1, 20].
    out : path
        ``.exr`` (float RGB) or ``.png`` (8-bit sRGB); never an input file.
    depth : path, optional
        Depth EXR for a plain RGBA render (planar Z, or a single channel).
    height_m : float
        Observer height h0 (m).
    camera : str or path, optional
        Camera sensitivities (default Canon EOS 5D).
    view : path or dict or CameraView, optional
        The camera JSON (strongly recommended; see
        :mod:`core.compositing.camera_view`).
    airlight_from : {'background', 'sky', 'color'}
    sky : path, optional
        Fisheye sky photo for ``airlight_from='sky'``.
    sky_options : dict, optional
        Fisheye settings for ``sky`` (see :func:`~core.compositing.airlight.airlight_map`).
    airlight_color : RGB triple, optional
        For ``airlight_from='color'`` (linear; three finite numbers in [0, 1e6]).
    threads : int, optional
    max_pixels : int, optional
        Pixel limit of every image read (render, depth, background, sky;
        ``--max-pixels``, default :data:`core.options.MAX_PIXELS_DEFAULT`),
        checked on the header before decoding.

    Returns
    -------
    dict
        The JSON summary: ``output``, ``width``, ``height``, ``turbidity``,
        ``height_m``, ``camera``, ``visibility_km``, ``gamma_range``
        (``{"min": [r, g, b], "max": [r, g, b]}`` over covered pixels),
        ``distance_m`` (min/max over covered pixels), ``airlight`` (mean
        RGB over covered pixels), ``airlight_from``, ``pixels_processed``,
        ``pixels_skipped``, ``edge_pixels``, ``pixels_without_depth``,
        ``invalid_depth_pixels``, ``seconds``, ``seconds_composite``, ``notes``,
        ``warnings`` (what was wrong with the render and what was done about it).

    Raises
    ------
    KasumiInputError
        Bad files or options (exit 2), an image over the pixel limit, or a
        composite that would hold NaN/inf (nothing is written).
    KasumiEstimationError
        No usable sky for the airlight (exit 3).
    """
    from ..scattering import attenuation_table, check_height, check_turbidity, load_camera, visibility_km

    t_start = time.perf_counter()
    t = check_turbidity(turbidity)
    h0 = check_height(height_m)
    cam = load_camera(camera)
    airlight_color = _check_airlight_source(airlight_from, sky, airlight_color)
    limit = check_max_pixels(max_pixels)
    out_p = _output_path(out, [render, background, depth, sky, view if isinstance(view, (str, Path)) else None])
    notes: list[str] = []
    vw = CameraView.from_json(view) if view is not None else None
    planes, dist, dstats, kind, warns, eff_view = _render_distances(render, depth, limit, vw, notes)
    hgt, wid = planes[3].shape
    covered = planes[3] > 0
    bg_rgb, al, ainfo = _plate_and_airlight(
        background, sky, airlight_from, sky_options, airlight_color, eff_view, t, covered, limit, notes
    )
    table = attenuation_table(t, h0, cam)
    kstats, seconds_composite = _composite_and_write(planes, dist, table, al, bg_rgb, out_p, threads)
    gamma_range, distance = _coverage_ranges(dist, covered, table, warns, notes)
    warns += _depth_warnings(dstats, wid * hgt, kind)  # NaN/negative depth: on stderr too, not only in the JSON
    return {
        "output": str(out_p),
        "width": wid,
        "height": hgt,
        "turbidity": t,
        "height_m": h0,
        "camera": cam.name,
        "visibility_km": visibility_km(t, h0),
        "gamma_range": gamma_range,
        "distance_m": distance,
        "airlight": ainfo["mean"],
        "airlight_from": airlight_from,
        "pass": kind,
        "pixels_processed": kstats["pixels_processed"],
        "pixels_skipped": kstats["pixels_skipped"],
        "edge_pixels": dstats["edge_pixels"],
        "pixels_without_depth": dstats["pixels_without_depth"],
        "invalid_depth_pixels": dstats["invalid_depth_pixels"],
        "seconds_composite": seconds_composite,
        "seconds": time.perf_counter() - t_start,
        "notes": notes,
        "warnings": warns,
    }
