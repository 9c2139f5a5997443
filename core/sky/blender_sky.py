"""
Blender's physical sky matched to a measured sky: densities from Blender's own renders
====================================================================================

Blender 5.x's ``MULTIPLE_SCATTERING`` Sky Texture and 4.x's ``NISHITA`` are set by densities (aerosol, or
dust on 4.x, and air), not by a turbidity. Which densities make Blender's sky the sky Kasumi measured is read
off a table of Blender's own renders, ``core/data/sky_density_table.json`` (``tools/sky_density_table.py``
renders it with bpy; see there how the texture is evaluated at exact directions).

The table, per sky type and per grid point (sun elevation x aerosol density x air density): over the fixed
directions :data:`DIRECTIONS` (zenith angle x azimuth from the sun), the ln luminance ratio to the zenith, and
over :data:`CHROMA_DIRECTIONS` (a subset) the CIE 1931 xy chromaticity; and ln of the zenith luminance and of
the sky's illuminance on a horizontal plane (sun disc off), in Blender's render units, for the world's strength;
per aerosol density, the aerosol's optical depth at the zenith (from the sun disc's luminance).
The directions are fixed so that a fit never depends on a photo's pixel layout: a photo is read at them
(:func:`resample`), and the table is never interpolated between directions.

- :func:`predict`: the sky of any sun elevation and densities in the table's range at :data:`DIRECTIONS`:
  4-point Lagrange (cubic) interpolation over elevation and both densities.
- :func:`fit_densities`: the densities whose sky best fits a sky measured at :data:`DIRECTIONS`: least squares
  of the ln luminance ratios (the exposure eliminated, as the estimator's Eq. 1) over
  :data:`LUMINANCE_TOLERANCE` plus the xy differences over :data:`CHROMATICITY_TOLERANCE`, on a grid over the
  densities then finer ones around the best; directions within :data:`MIN_SUN_DISTANCE_DEG` of the sun, or
  not measured (NaN), are not used. Returns :class:`SkyDensities` with the residual (RMS and worst).
- :func:`resample`: a photo's sky samples (any directions) read at :data:`DIRECTIONS` (the mean within a cone).
- :func:`densities_for_turbidity`: where only T is known, the T mapping: the aerosol density whose optical
  depth at the zenith (measured on Blender's sun disc, in the table) is that of Kasumi's sun model at T
  (:func:`aerosol_optical_depth`, Angstrom beta(T)), air density 1; with the residual against the Preetham
  sky of T.
- :func:`sky_irradiance`: the horizontal illuminance (render units) of Blender's sky at given densities.
- :func:`hosek_wilkie_turbidity`, :func:`hosek_wilkie_irradiance`: Blender's HOSEK_WILKIE texture at the
  look of a Preetham T, and its illuminance.
- :func:`load_table`, :func:`write_table`: the table file (int16 arrays, differenced along the aerosol axis,
  zlib, base64: see :func:`encode`).

Public: the above, :data:`SKY_TYPES`, :data:`DENSITY_PROPERTY`, :data:`SKY_ALTITUDE_M`, :data:`TABLE_PATH`,
:data:`DIRECTIONS`, :data:`CHROMA_DIRECTIONS`.
"""

from __future__ import annotations

import base64
import functools
import json
import math
import os
import re
import tempfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import KasumiEstimationError, KasumiInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    F64 = NDArray[np.float64]

__all__ = [
    "CHROMATICITY_TOLERANCE",
    "CHROMA_DIRECTIONS",
    "DENSITY_PROPERTY",
    "DIRECTIONS",
    "LUMINANCE_TOLERANCE",
    "MAX_ZENITH_DEG",
    "MIN_SUN_DISTANCE_DEG",
    "RELATIVE_AZIMUTHS_DEG",
    "SKY_ALTITUDE_M",
    "SKY_TYPES",
    "TABLE_PATH",
    "ZENITHS_DEG",
    "SkyDensities",
    "aerosol_optical_depth",
    "densities_for_turbidity",
    "direction_vectors",
    "encode",
    "fit_densities",
    "hosek_wilkie_irradiance",
    "hosek_wilkie_turbidity",
    "load_table",
    "predict",
    "resample",
    "sky_irradiance",
    "write_table",
]

SKY_TYPES = ("MULTIPLE_SCATTERING", "NISHITA")
"""The physical skies the table covers: Blender 5.x's default and 4.x's."""

DENSITY_PROPERTY = {"MULTIPLE_SCATTERING": "aerosol_density", "NISHITA": "dust_density"}
"""The Sky Texture property that holds the aerosol density, per sky type."""

SKY_ALTITUDE_M = {"MULTIPLE_SCATTERING": 100.0, "NISHITA": 0.0}
"""The Sky Texture's ``altitude`` the table is rendered at (each Blender's default); ozone density 1."""

ZENITHS_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 85.0)
RELATIVE_AZIMUTHS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)
DIRECTIONS = ((0.0, 0.0),) + tuple((z, a) for z in ZENITHS_DEG[1:] for a in RELATIVE_AZIMUTHS_DEG)
"""The table's directions: (zenith angle, azimuth from the sun's), degrees; the zenith first, once."""

CHROMA_DIRECTIONS = tuple(
    i for i, (z, a) in enumerate(DIRECTIONS) if z in (0.0, 20.0, 40.0, 60.0, 80.0) and a in (0.0, 90.0, 180.0)
)
"""Indices into :data:`DIRECTIONS` where the table keeps the chromaticity (13; it varies slowly over the sky)."""

MIN_SUN_DISTANCE_DEG = 25.0
"""Directions nearer the sun are not fitted: the aureole moves with the sun faster than the table's elevation
grid interpolates (cubic over 10 deg steps: within 1.5 % beyond 20 deg, 8 % nearer; measured on 5.3)."""

MAX_ZENITH_DEG = 85.0
"""The table's lowest directions (and :func:`resample`'s)."""

LUMINANCE_TOLERANCE = 0.03
"""The ln luminance-ratio difference that weighs as much as :data:`CHROMATICITY_TOLERANCE` in xy."""

CHROMATICITY_TOLERANCE = 0.005
"""The xy difference that weighs as much as :data:`LUMINANCE_TOLERANCE` in ln luminance."""

TABLE_PATH = Path(__file__).resolve().parent.parent / "data" / "sky_density_table.json"

_ARRAYS = {"ln_luminance_ratio": (1e-3, 0.0), "x": (1e-4, 0.0), "y": (1e-4, 0.0)}
"""Per stored direction array: (step, offset) of its int16 quantisation (0.1 % in luminance, 1e-4 in xy)."""
_SCALARS = ("ln_zenith_luminance", "ln_horizontal_illuminance")


def direction_vectors(directions: ArrayLike, sun_azimuth_deg: float) -> F64:
    """(N, 3) unit vectors (+X east, +Y north, +Z up) of (zenith, azimuth from the sun) pairs in degrees."""
    d = np.radians(np.asarray(directions, dtype=np.float64).reshape(-1, 2))
    z, a = d[:, 0], d[:, 1] + math.radians(sun_azimuth_deg)
    return np.stack([np.sin(z) * np.sin(a), np.sin(z) * np.cos(a), np.cos(z)], axis=1)


# ------------------------------------------------------------------ the file
def encode(values: F64, step: float, offset: float) -> str:
    """``q = round((values - offset) / step)``, differenced along axis 1 (the aerosol axis: neighbours are
    close), as little-endian int16, zlib-compressed, base64 text; :func:`_decode` sums the differences back."""
    q = np.rint((np.asarray(values, dtype=np.float64) - offset) / step)
    if not np.all(np.isfinite(q)) or np.abs(q).max() > 32767:
        raise KasumiInputError(f"a sky table value is outside {offset:g} ± {32767 * step:g}: cannot store it")
    d = np.diff(q, axis=1, prepend=0) if q.ndim > 1 else q
    if np.abs(d).max() > 32767:
        raise KasumiInputError("a sky table's neighbouring values differ too much to store")
    return base64.b64encode(zlib.compress(d.astype("<i2").tobytes(), 9)).decode("ascii")


def _decode(text: str, step: float, offset: float, shape: Sequence[int]) -> F64:
    d = np.frombuffer(zlib.decompress(base64.b64decode(text)), dtype="<i2").astype(np.float64).reshape(shape)
    q = np.cumsum(d, axis=1) if d.ndim > 1 else d
    return q * step + offset


def write_table(path: str | os.PathLike[str], section: dict[str, Any]) -> None:
    """Replace ``section['sky_type']``'s section of the table at ``path`` (others kept); atomic."""
    path = Path(path)
    doc = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    doc.setdefault(
        "about",
        "Blender's physical sky rendered by tools/sky_density_table.py; read by core/sky/blender_sky.py. "
        "Arrays: int16 little-endian, differenced along axis 1, zlib, base64; value = cumsum(q, axis 1) * step "
        "+ offset; axes [sun elevation, aerosol density, air density, direction]; x and y over chroma_directions.",
    )
    out = {k: v for k, v in section.items() if k not in _ARRAYS and k not in _SCALARS}
    out["directions_deg"] = [list(d) for d in DIRECTIONS]
    out["chroma_directions"] = list(CHROMA_DIRECTIONS)
    out["arrays"] = {}
    for name, (step, offset) in {**_ARRAYS, **{s: (2e-4, 0.0) for s in _SCALARS}}.items():
        values = np.asarray(section[name], dtype=np.float64)
        out["arrays"][name] = {"shape": list(values.shape), "step": step, "offset": offset}
        out["arrays"][name]["data"] = encode(values, step, offset)
    doc.setdefault("skies", {})[section["sky_type"]] = out
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    text = json.dumps(doc, indent=1)
    text = re.sub(r"\[[-\d\s,.eE+\[\]]*\]", lambda m: re.sub(r"\s+", "", m.group(0)), text)  # lists on a line
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text + "\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


@dataclass(frozen=True)
class _Table:
    sky_type: str
    bpy_version: str
    elevations: F64
    aerosols: F64
    airs: F64
    ln_ratio: F64  # (E, A, R, D): ln luminance ratio to the zenith over DIRECTIONS
    xy: F64  # (E, A, R, C, 2): x, y over CHROMA_DIRECTIONS
    scalars: F64  # (E, A, R, 2): ln zenith luminance, ln horizontal illuminance
    depths: F64  # (A,): the aerosol's optical depth at the zenith (luminance, air 1), per density


@functools.cache
def load_table(sky_type: str, path: str | None = None) -> _Table:
    """The table's section of ``sky_type``.

    Raises
    ------
    KasumiInputError
        For a sky type the table lacks, or a missing or unreadable table file.
    """
    p = Path(path) if path else TABLE_PATH
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        sec = doc["skies"][sky_type]
        arr = sec["arrays"]
        get = {k: _decode(v["data"], v["step"], v["offset"], v["shape"]) for k, v in arr.items()}
        if [list(d) for d in DIRECTIONS] != sec["directions_deg"] or sec["chroma_directions"] != list(
            CHROMA_DIRECTIONS
        ):
            raise KasumiInputError(f"{p}: its directions are not this Kasumi's; regenerate it")
        return _Table(
            sky_type,
            str(sec["bpy_version"]),
            np.asarray(sec["sun_elevation_deg"], dtype=np.float64),
            np.asarray(sec["aerosol_density"], dtype=np.float64),
            np.asarray(sec["air_density"], dtype=np.float64),
            get["ln_luminance_ratio"],
            np.stack([get["x"], get["y"]], axis=-1),
            np.stack([get[k] for k in _SCALARS], axis=-1),
            np.asarray(sec["aerosol_optical_depth"], dtype=np.float64),
        )
    except (OSError, KeyError, ValueError, zlib.error) as exc:
        raise KasumiInputError(
            f"no {sky_type} section in the sky density table {p} ({type(exc).__name__}: {exc}): "
            "run tools/sky_density_table.py with that Blender's bpy"
        ) from None


# ------------------------------------------------------------------ interpolation
def _lagrange(nodes: F64, x: F64) -> F64:
    """(len(x), len(nodes)) weights of 4-point Lagrange interpolation (fewer nodes: all of them), x clamped."""
    nodes = np.asarray(nodes, dtype=np.float64)
    x = np.clip(np.atleast_1d(np.asarray(x, dtype=np.float64)), nodes[0], nodes[-1])
    k = min(4, len(nodes))
    start = np.clip(np.searchsorted(nodes, x) - k // 2, 0, len(nodes) - k)
    w = np.zeros((len(x), len(nodes)))
    for m in range(k):
        idx = start + m
        v = np.ones(len(x))
        for n in range(k):
            if n != m:
                v *= (x - nodes[start + n]) / (nodes[idx] - nodes[start + n])
        w[np.arange(len(x)), idx] = v
    return w


def _weights(t: _Table, elevation_deg: float, aerosol: ArrayLike, air: ArrayLike) -> tuple[F64, F64, F64]:
    """Lagrange weights over the table's elevations (one), aerosol densities and air densities (arrays)."""
    lo, hi = t.elevations[0], t.elevations[-1]
    if not (lo - 1e-9 <= elevation_deg <= hi + 1e-9):
        raise KasumiInputError(
            f"sun elevation {elevation_deg:.2f}° is outside the {t.sky_type} table's {lo:g}°–{hi:g}°"
        )
    we = _lagrange(t.elevations, np.asarray([elevation_deg], dtype=np.float64))[0]
    return we, _lagrange(t.aerosols, np.asarray(aerosol)), _lagrange(t.airs, np.asarray(air))


def _interpolate(t: _Table, elevation_deg: float, aerosol: ArrayLike, air: ArrayLike) -> tuple[F64, F64]:
    """(ln ratios (Na, Nr, D), xy (Na, Nr, C, 2)) on the outer grid of ``aerosol`` x ``air`` (1-D arrays)."""
    we, wa, wr = _weights(t, elevation_deg, aerosol, air)
    ln_ratio = np.einsum("ia,jr,ard->ijd", wa, wr, np.tensordot(we, t.ln_ratio, axes=1), optimize=True)
    xy = np.einsum("ia,jr,ardc->ijdc", wa, wr, np.tensordot(we, t.xy, axes=1), optimize=True)
    return ln_ratio, xy


def predict(sky_type: str, sun_elevation_deg: float, aerosol: float, air: float) -> tuple[F64, F64, F64]:
    """(ln luminance ratio to the zenith over :data:`DIRECTIONS`, x and y over :data:`CHROMA_DIRECTIONS`) of
    Blender's ``sky_type`` sky."""
    ln_ratio, xy = _interpolate(load_table(sky_type), sun_elevation_deg, [aerosol], [air])
    return ln_ratio[0, 0], xy[0, 0, :, 0], xy[0, 0, :, 1]


def sky_irradiance(sky_type: str, sun_elevation_deg: float, aerosol: float, air: float) -> float:
    """The horizontal illuminance of Blender's sky (sun disc off, Background strength 1), render units."""
    t = load_table(sky_type)
    we, wa, wr = _weights(t, sun_elevation_deg, [aerosol], [air])
    return float(np.exp(np.einsum("e,a,r,ear->", we, wa[0], wr[0], t.scalars[..., 1])))


def resample(
    zenith_deg: ArrayLike,
    rel_azimuth_deg: ArrayLike,
    luminance: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    radius_deg: float = 4.0,
) -> tuple[F64, F64, F64]:
    """A photo's sky samples read at :data:`DIRECTIONS`: (luminance, x, y) arrays over them, each the mean of
    the samples within ``radius_deg`` of the direction (luminance: the geometric mean), NaN where none is."""
    z, a = np.radians(np.asarray(zenith_deg, dtype=np.float64)), np.radians(np.asarray(rel_azimuth_deg, float))
    v = np.stack([np.sin(z) * np.sin(a), np.sin(z) * np.cos(a), np.cos(z)], axis=1)
    near = direction_vectors(DIRECTIONS, 0.0) @ v.T >= math.cos(math.radians(radius_deg))  # (D, N)
    count = near.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ln = np.where(near, np.log(np.asarray(luminance, dtype=np.float64))[None, :], 0.0).sum(axis=1) / count
        xs = (near * np.asarray(x, dtype=np.float64)[None, :]).sum(axis=1) / count
        ys = (near * np.asarray(y, dtype=np.float64)[None, :]).sum(axis=1) / count
    return np.where(count > 0, np.exp(ln), np.nan), np.where(count > 0, xs, np.nan), np.where(count > 0, ys, np.nan)


# ------------------------------------------------------------------ the fit
@dataclass(frozen=True)
class SkyDensities:
    """Densities of Blender's physical sky fitted to a measured sky, and how well that sky fits.

    Attributes
    ----------
    sky_type, density_property : str
        ``MULTIPLE_SCATTERING`` / ``aerosol_density`` or ``NISHITA`` / ``dust_density``.
    aerosol_density, air_density : float
        The densities to set (ozone 1, altitude :data:`SKY_ALTITUDE_M`).
    sun_elevation_deg : float
    luminance_rms, luminance_max : float
        RMS and largest |ln luminance ratio| difference, exposure eliminated (0.03 is 3 %).
    xy_rms, xy_max : float
        RMS and largest xy chromaticity distance.
    samples : int
        How many of :data:`DIRECTIONS` were fitted.
    at_bound : bool
        Whether a density stopped at the table's range.
    """

    sky_type: str
    density_property: str
    aerosol_density: float
    air_density: float
    sun_elevation_deg: float
    luminance_rms: float
    luminance_max: float
    xy_rms: float
    xy_max: float
    samples: int
    at_bound: bool


def _cost(
    t: _Table, elevation_deg: float, aerosol: ArrayLike, air: ArrayLike, obs: dict[str, F64], w_xy: float
) -> tuple[F64, F64, F64]:
    """(cost (Na, Nr), ln residuals (Na, Nr, n), xy distances (Na, Nr, m)) of the grid's skies, exposure
    eliminated (the mean ln residual removed)."""
    ln_model, xy_model = _interpolate(t, elevation_deg, aerosol, air)
    r = obs["ln"] - ln_model[..., obs["lum"]]
    r = r - r.mean(axis=-1, keepdims=True)
    dxy = np.hypot(*(obs["xy"] - xy_model[..., obs["chroma"], :]).transpose(3, 0, 1, 2))
    cost = (r**2).mean(axis=-1) / LUMINANCE_TOLERANCE**2
    if dxy.shape[-1]:
        cost = cost + w_xy * (dxy**2).mean(axis=-1) / CHROMATICITY_TOLERANCE**2
    return cost, r, dxy


def _search(t: _Table, elevation_deg: float, obs: dict[str, F64], w_xy: float) -> tuple[float, float]:
    """The (aerosol, air) of least cost: a 49 x 25 grid over the table's box, then three 21 x 21 grids, each
    around the best of the one before (+- two of its steps)."""
    lo_a, hi_a, lo_r, hi_r = t.aerosols[0], t.aerosols[-1], t.airs[0], t.airs[-1]
    best = (lo_a, lo_r)
    for n_a, n_r in ((49, 25), (21, 21), (21, 21), (21, 21)):
        ga, gr = np.linspace(lo_a, hi_a, n_a), np.linspace(lo_r, hi_r, n_r)
        cost = _cost(t, elevation_deg, ga, gr, obs, w_xy)[0]
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        best = (float(ga[i]), float(gr[j]))
        da, dr = 2 * (hi_a - lo_a) / (n_a - 1), 2 * (hi_r - lo_r) / (n_r - 1)
        lo_a, hi_a = max(t.aerosols[0], best[0] - da), min(t.aerosols[-1], best[0] + da)
        lo_r, hi_r = max(t.airs[0], best[1] - dr), min(t.airs[-1], best[1] + dr)
    return best


def _observed(sun_elevation_deg: float, luminance: ArrayLike, x: ArrayLike, y: ArrayLike) -> dict[str, F64]:
    """The usable measurements: ln luminance and xy at the directions measured (finite, positive) and at least
    :data:`MIN_SUN_DISTANCE_DEG` from the sun."""
    n = len(DIRECTIONS)
    lum, xs, ys = (np.asarray(v, dtype=np.float64).ravel() for v in (luminance, x, y))
    if not (len(lum) == len(xs) == len(ys) == n):
        raise KasumiInputError(f"sky samples: give luminance, x and y at the table's {n} directions (NaN: unseen)")
    if np.any(np.isinf(lum)) or np.any(lum[np.isfinite(lum)] <= 0):
        raise KasumiInputError("sky samples: every measured luminance must be a positive number (NaN: unseen)")
    d = np.radians(np.asarray(DIRECTIONS))
    sz = math.radians(90.0 - sun_elevation_deg)
    cos_g = np.cos(d[:, 0]) * math.cos(sz) + np.sin(d[:, 0]) * math.sin(sz) * np.cos(d[:, 1])
    far = np.degrees(np.arccos(np.clip(cos_g, -1.0, 1.0))) >= MIN_SUN_DISTANCE_DEG
    use = far & np.isfinite(lum)
    chroma = np.asarray(CHROMA_DIRECTIONS)
    use_c = far[chroma] & np.isfinite(xs[chroma]) & np.isfinite(ys[chroma])
    if use.sum() < 8:
        raise KasumiEstimationError(
            f"only {int(use.sum())} of the sky's {n} table directions are measured {MIN_SUN_DISTANCE_DEG:g}° or "
            "more from the sun: too few to choose Blender's sky densities"
        )
    xy = np.stack([xs[chroma][use_c], ys[chroma][use_c]], axis=-1)
    return {"lum": np.flatnonzero(use), "chroma": np.flatnonzero(use_c), "ln": np.log(lum[use]), "xy": xy}


def fit_densities(
    sky_type: str,
    sun_elevation_deg: float,
    luminance: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    *,
    use_chromaticity: bool = True,
) -> SkyDensities:
    """The densities whose Blender sky best fits a sky measured at :data:`DIRECTIONS`.

    ``luminance``, ``x``, ``y``: the sky at each of :data:`DIRECTIONS` (zenith, azimuth from the sun), NaN where
    it was not seen (:func:`resample` reads a photo's samples so); luminance in any exposure (only ratios
    count), x and y its CIE 1931 chromaticity (used at :data:`CHROMA_DIRECTIONS`).

    Raises
    ------
    KasumiInputError
        Arrays of the wrong length, a non-positive or infinite luminance, a sun outside the table.
    KasumiEstimationError
        Fewer than 8 usable directions.
    """
    obs = _observed(sun_elevation_deg, luminance, x, y)
    t = load_table(sky_type)
    w_xy = 1.0 if use_chromaticity else 0.0
    best = _search(t, sun_elevation_deg, obs, w_xy)
    bound = any(np.isclose(v, g[[0, -1]]).any() for v, g in zip(best, (t.aerosols, t.airs), strict=True))
    return _densities(t, sun_elevation_deg, best, obs, w_xy, at_bound=bool(bound))


def _densities(
    t: _Table, elevation_deg: float, densities: Sequence[float], obs: dict[str, F64], w_xy: float, at_bound: bool
) -> SkyDensities:
    """:class:`SkyDensities` of ``densities`` (aerosol, air) with their residual against ``obs``."""
    _, r, dxy = _cost(t, elevation_deg, [densities[0]], [densities[1]], obs, w_xy)
    r, dxy = r[0, 0], dxy[0, 0]
    return SkyDensities(
        t.sky_type,
        DENSITY_PROPERTY[t.sky_type],
        float(densities[0]),
        float(densities[1]),
        float(elevation_deg),
        float(np.sqrt((r**2).mean())),
        float(np.abs(r).max()),
        float(np.sqrt((dxy**2).mean())) if dxy.size else 0.0,
        float(dxy.max()) if dxy.size else 0.0,
        len(obs["lum"]),
        at_bound,
    )


def aerosol_optical_depth(turbidity: float) -> float:
    """The aerosol's optical depth for luminance at air mass 1 in Kasumi's sun model
    (:mod:`core.sky.sunlight`: Angstrom beta(T) = 0.04608 T - 0.04586, alpha 1.3): -ln of the aerosol's
    luminous transmittance of the sun at the zenith, ln(Y without the aerosol / Y with it).

    >>> round(aerosol_optical_depth(3.0), 3)
    0.198
    """
    from .sunlight import (
        WAVELENGTHS_NM,
        aerosol_transmittance,
        relative_air_mass,
        spectrum_to_XYZ,
        sun_spectral_radiance,
    )

    T = float(turbidity)
    sun = sun_spectral_radiance(T, 0.0)
    clear = sun / aerosol_transmittance(WAVELENGTHS_NM, T, relative_air_mass(0.0))
    return float(math.log(spectrum_to_XYZ(clear)[1] / spectrum_to_XYZ(sun)[1]))


def densities_for_turbidity(sky_type: str, turbidity: float, sun_zenith: float) -> SkyDensities:
    """The densities of the T mapping, where no photo samples are at hand: the aerosol (dust) density whose
    optical depth at the zenith (the table's ``aerosol_optical_depth``, measured on Blender's sun disc) is Kasumi's
    sun model's for T (:func:`aerosol_optical_depth`), air density 1; the residual says how far that sky is from
    the Preetham sky of T (:func:`core.sky.preetham.sky_xyY`) over the table's directions.

    Raises
    ------
    KasumiEstimationError
        Where the Preetham sky of T is invalid for this sun (negative luminance).
    KasumiInputError
        A sun outside the table's elevations.
    """
    from .preetham import sky_xyY

    t = load_table(sky_type)
    tau = aerosol_optical_depth(turbidity)
    density = float(np.interp(tau, t.depths, t.aerosols))
    d = np.radians(np.asarray(DIRECTIONS, dtype=np.float64))
    xyY = np.asarray(sky_xyY(float(turbidity), d[:, 0], d[:, 1], float(sun_zenith), 0.0))
    if not np.all(np.isfinite(xyY)) or not np.all(xyY[:, 2] > 0):
        raise KasumiEstimationError(
            f"the Preetham sky of T = {turbidity:.3f} has non-positive luminance for this sun: no Blender sky to match"
        )
    elevation = 90.0 - math.degrees(sun_zenith)
    obs = _observed(elevation, xyY[:, 2], xyY[:, 0], xyY[:, 1])
    return _densities(t, elevation, (density, 1.0), obs, 1.0, at_bound=bool(tau >= t.depths[-1]))


# ------------------------------------------------------------------ Blender's Hosek / Wilkie texture
def hosek_wilkie_turbidity(turbidity: float, sun_zenith: float) -> tuple[float, bool]:
    """(the Hošek–Wilkie T whose Preetham-equivalent T is ``turbidity``, whether it was clamped to 1–10):
    :func:`core.sky.models.preetham_equivalent_turbidity` inverted by bisection (it rises with T)."""
    from .models import preetham_equivalent_turbidity as equivalent

    lo, hi = 1.0, 10.0
    if turbidity <= equivalent(lo, sun_zenith):
        return lo, True
    if turbidity >= equivalent(hi, sun_zenith):
        return hi, True
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if equivalent(mid, sun_zenith) < turbidity else (lo, mid)
    return 0.5 * (lo + hi), False


def hosek_wilkie_irradiance(turbidity: float, sun_zenith: float) -> float:
    """The horizontal illuminance of Blender's ``HOSEK_WILKIE`` texture (albedo 0.3), render units:
    its luminance is the model's Y times :data:`core.sky.hosek_wilkie.BLENDER_RGB_SCALE`."""
    from . import hosek_wilkie as hw
    from .sunlight import hemisphere_illuminance

    def radiance(theta: F64, phi: F64) -> F64:
        th, ph = np.broadcast_arrays(theta, phi)
        y = hw.sky_XYZ(float(turbidity), th.ravel(), ph.ravel(), float(sun_zenith), 0.0)[:, 1]
        return y.reshape(th.shape) * hw.BLENDER_RGB_SCALE

    return hemisphere_illuminance(radiance)
