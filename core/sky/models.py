"""
The sky models the turbidity is fitted to, by name
==================================================

- :data:`SKY_MODELS`: ``{"preetham": ..., "hosek-wilkie": ...}``, each a :class:`SkyModel`.
- :class:`SkyModel`: what the estimator needs of a model: its valid turbidity range for a sun, ln Y and
  ln(R/G), ln(B/G) at sample directions (up to the per-image exposure and white balance that the fit
  eliminates), and the turbidity of the paper's attenuation beta(T) that its T stands for.
- :class:`BoundSky`: a model for one sun zenith and ground albedo (what :mod:`core.estimation.fit`
  evaluates, see ``fit.sky_scope``).
- :func:`sky_model`: look a name up, with one clear line for an unknown one.

The turbidity of the attenuation
--------------------------------
The paper's attenuation beta(T) (Eq. 5-6) is calibrated on Preetham's T: it is the T of Preetham's own
aerosol model, and the paper's results are Preetham fits. The two sky models do not give the same T for
the same sky: Blender's Hosek-Wilkie T 2 / 4 / 8 sky (sun 45 deg) is a Preetham T 1.9 / 2.0 / 2.4 sky to the
estimator, and the real bpy sunset is Preetham T 2.4, Hosek-Wilkie T 8.9 (docs/sky_models.md). Putting a
Hosek-Wilkie T into beta(T) unchanged would make the haze of one photo depend on the sky model by a factor
of up to 5. So a Hosek-Wilkie T drives the attenuation through its **Preetham-equivalent turbidity**
(:func:`preetham_equivalent_turbidity`): the Preetham T whose luminance ratios are closest (least squares
in ln Y, the estimator's Eq. 1 with the exposure eliminated) to the Hosek-Wilkie sky of that T, sun and
albedo, over the dome the estimator samples. For Preetham the mapping is the identity. The estimate
reports it as ``attenuation_turbidity``; ``turbidity`` stays in the fitted model's own scale.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import KasumiInputError
from . import hosek_wilkie as _hw
from . import preetham as _pr
from .chroma import log_chroma_ratios

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_SKY_MODEL",
    "SKY_MODELS",
    "SKY_MODEL_CHOICES",
    "BoundSky",
    "SkyModel",
    "grid_vertex",
    "preetham_equivalent_turbidity",
    "sky_model",
]


@dataclass(frozen=True)
class SkyModel:
    """One sky model, as the turbidity fit uses it.

    Attributes
    ----------
    name, label : str
        The ``--sky-model`` value and the ``model`` line of the estimate's JSON.
    turbidity_range : callable(sun_zenith) -> (lo, hi) or None
        The turbidities the model is valid for with this sun (None: none).
    log_luminance : callable(T, theta, gamma, sun_zenith, albedo) -> ndarray
        ln Y up to a constant per T (T a scalar or a column against samples).
    chroma : callable(T, theta, gamma, sun_zenith, xyz_to_rgb, albedo) -> ndarray (..., 2)
        ln(R/G), ln(B/G); NaN where the model's RGB leaves the gamut.
    attenuation_turbidity : callable(T, sun_zenith, albedo) -> float
        The T of the paper's beta(T) that the model's T stands for (see the module notes).
    uses_albedo : bool
        Whether the ground albedo changes the sky.
    native_perez : bool
        :mod:`core.estimation.fit` evaluates this model with its own (faster, equal) Perez code.
    """

    name: str
    label: str
    turbidity_range: Callable[[float], tuple[float, float] | None]
    log_luminance: Callable[[ArrayLike, ArrayLike, ArrayLike, float, float], NDArray[np.float64]]
    chroma: Callable[[ArrayLike, ArrayLike, ArrayLike, float, ArrayLike, float], NDArray[np.float64]]
    attenuation_turbidity: Callable[[float, float, float], float]
    uses_albedo: bool = False
    native_perez: bool = False

    def bind(self, sun_zenith: float, albedo: float = _hw.DEFAULT_ALBEDO) -> BoundSky:
        """The model for this sun and ground albedo."""
        return BoundSky(self, float(sun_zenith), float(albedo))


@dataclass(frozen=True)
class BoundSky:
    """A :class:`SkyModel` for one sun zenith (radians) and ground albedo."""

    model: SkyModel
    sun_zenith: float
    albedo: float

    def log_luminance(self, T: ArrayLike, theta: ArrayLike, gamma: ArrayLike) -> NDArray[np.float64]:
        return self.model.log_luminance(T, theta, gamma, self.sun_zenith, self.albedo)

    def chroma(self, T: ArrayLike, theta: ArrayLike, gamma: ArrayLike, xyz_to_rgb: ArrayLike) -> NDArray[np.float64]:
        return self.model.chroma(T, theta, gamma, self.sun_zenith, xyz_to_rgb, self.albedo)


def _preetham_log_luminance(
    T: ArrayLike, theta: ArrayLike, gamma: ArrayLike, sun_zenith: float, albedo: float | None
) -> NDArray[np.float64]:
    c = _pr.perez_coefficients(np.asarray(T, dtype=np.float64))["Y"]
    logY: NDArray[np.float64] = np.log(np.maximum(_pr.perez_function(theta, gamma, c), 1e-12))
    return logY


def _preetham_chroma(
    T: ArrayLike, theta: ArrayLike, gamma: ArrayLike, sun_zenith: float, xyz_to_rgb: ArrayLike, albedo: float | None
) -> NDArray[np.float64]:
    """ln(R/G), ln(B/G) from the model's xy: x = x_z F_x(theta, gamma) / F_x(0, theta_s), likewise y."""
    T = np.asarray(T, dtype=np.float64)
    coeffs = _pr.perez_coefficients(T)
    xz, yz = _pr.zenith_chromaticity(T, sun_zenith)
    x = xz * _pr.perez_function(theta, gamma, coeffs["x"]) / _pr.perez_function(0.0, sun_zenith, coeffs["x"])
    y = yz * _pr.perez_function(theta, gamma, coeffs["y"]) / _pr.perez_function(0.0, sun_zenith, coeffs["y"])
    X, Y, Z = np.broadcast_arrays(x / y, 1.0, (1.0 - x - y) / y)
    return log_chroma_ratios(X, Y, Z, xyz_to_rgb)


def _preetham_range(sun_zenith: float) -> tuple[float, float] | None:
    return _pr.valid_turbidity_range(sun_zenith, *_pr.TURBIDITY_RANGE)


def _hosek_range(sun_zenith: float) -> tuple[float, float] | None:
    return _hw.TURBIDITY_RANGE if 0.0 <= float(sun_zenith) <= np.pi / 2 else None


def _same_turbidity(T: float, sun_zenith: float | None = None, albedo: float | None = None) -> float:
    return float(T)


MAPPING_ZENITH = np.radians(80.0)
MAPPING_SUN_EXCLUSION = np.radians(10.0)
"""The dome of :func:`preetham_equivalent_turbidity`: view zenith <= 80 deg, >= 10 deg from the sun
(the estimator's default ``max_zenith_deg`` and ``sun_exclusion_deg``)."""


def _mapping_dome(sun_zenith: float, n: int = 1500) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(theta, gamma) of an even lattice over the mapping dome (sun at azimuth 0)."""
    k = np.arange(n, dtype=np.float64) + 0.5
    cz = 1.0 - k / n * (1.0 - np.cos(MAPPING_ZENITH))
    theta = np.arccos(cz)
    az = np.mod(k * np.pi * (3.0 - np.sqrt(5.0)), 2 * np.pi)
    gamma = _pr.angle_between(theta, az, float(sun_zenith), 0.0)
    keep = gamma >= MAPPING_SUN_EXCLUSION
    return theta[keep], gamma[keep]


def preetham_equivalent_turbidity(T: float, sun_zenith: float, albedo: float = _hw.DEFAULT_ALBEDO) -> float:
    """The Preetham T whose sky has the luminance ratios of the Hosek-Wilkie sky (T, sun, albedo).

    Least squares of the ln-ratio residuals (reference: the geometric mean) over the dome of
    :func:`_mapping_dome`, on Preetham's valid T range for the sun: a 400-point geometric T grid, refined by
    a parabola through the minimum and its neighbours.

    Examples
    --------
    >>> round(preetham_equivalent_turbidity(2.0, np.radians(45.0)), 2)  # Hosek-Wilkie skies look clearer to Preetham
    1.92
    """
    theta, gamma, _, _ = _preetham_dome(float(sun_zenith))
    target = _hw.log_luminance(float(T), theta, gamma, float(sun_zenith), float(albedo))
    return _closest_preetham(target, float(sun_zenith))


@functools.lru_cache(maxsize=8)
def _preetham_dome(
    sun_zenith: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(theta, gamma) of :func:`_mapping_dome`, the 400-point T grid on Preetham's valid range for the sun and
    Preetham's ln Y there, each row less its mean: the same for every Hosek-Wilkie T mapped at this sun (an
    estimate maps several: its fit, and each ensemble member's), so made once per sun (read-only)."""
    theta, gamma = _mapping_dome(sun_zenith)
    # never None for a sun above the horizon, the only suns a Hosek-Wilkie sky (_hosek_range) is fitted for
    lo, hi = _preetham_range(sun_zenith)  # type: ignore[misc]
    grid = np.geomspace(lo, hi, 400)
    table = _preetham_log_luminance(grid[:, None], theta, gamma, sun_zenith, None)
    table -= table.mean(axis=1, keepdims=True)
    for a in (theta, gamma, grid, table):
        a.flags.writeable = False
    return theta, gamma, grid, table


def _closest_preetham(target: NDArray[np.float64], sun_zenith: float) -> float:
    """The Preetham T (in its valid range for the sun) whose ln Y over :func:`_preetham_dome` is closest to
    ``target`` up to a constant."""
    _, _, grid, table = _preetham_dome(sun_zenith)
    u = (target - target.mean())[None, :] - table
    cost = np.sum(u * u, axis=1)
    return grid_vertex(grid, cost, int(np.argmin(cost)))


def grid_vertex(
    grid: Sequence[float] | NDArray[np.float64], cost: Sequence[float] | NDArray[np.float64], i: int
) -> float:
    """T at the vertex of the parabola in ln T through ``cost`` at ``grid[i]`` and its two neighbours (a T grid, its
    cost), kept within them; ``grid[i]`` at an end of the grid or where the parabola does not open upwards.
    In closed form (numpy's polyfit gave the same vertex to 1e-15 in a 17th of the time: 5 against 83 us).

    >>> round(grid_vertex([1.0, 2.0, 4.0], [1.0, 0.0, 1.0], 1), 12), grid_vertex([1.0, 2.0], [1.0, 0.0], 1)
    (2.0, 2.0)
    """
    T = float(grid[i])
    if not 0 < i < len(grid) - 1:
        return T
    a, b = math.log(float(grid[i - 1])) - math.log(T), math.log(float(grid[i + 1])) - math.log(T)
    fa, f0, fb = (float(cost[j]) for j in (i - 1, i, i + 1))
    da, db = (fa - f0) / a, (fb - f0) / b
    c2 = (db - da) / (b - a)
    if not c2 > 0:
        return T
    c1 = da - c2 * a
    return float(np.exp(math.log(T) + min(max(-c1 / (2 * c2), a), b)))


PREETHAM = SkyModel(
    name="preetham",
    label="Preetham 1999 (paper Appendix A.2 coefficients)",
    turbidity_range=_preetham_range,
    log_luminance=_preetham_log_luminance,
    chroma=_preetham_chroma,
    attenuation_turbidity=_same_turbidity,
    native_perez=True,
)

HOSEK_WILKIE = SkyModel(
    name="hosek-wilkie",
    label="Hosek-Wilkie 2012 (authors' CIE XYZ data v1.4a, as Blender's HOSEK_WILKIE sky)",
    turbidity_range=_hosek_range,
    log_luminance=functools.partial(_hw.log_luminance, extrapolate=True),  # the fit's steps may leave [1, 10]
    chroma=functools.partial(_hw.chroma, extrapolate=True),
    attenuation_turbidity=preetham_equivalent_turbidity,
    uses_albedo=True,
)

SKY_MODELS: dict[str, SkyModel] = {m.name: m for m in (PREETHAM, HOSEK_WILKIE)}
"""The sky models by ``--sky-model`` name."""

DEFAULT_SKY_MODEL = "preetham"
"""The paper's model: the default, and the reference for the paper's results."""

SKY_MODEL_CHOICES = (*SKY_MODELS, "auto")
"""``--sky-model`` values: a model, or ``auto`` (fit every model, keep the one that explains the sky best)."""


def sky_model(name: str) -> SkyModel:
    """The model called ``name`` (KasumiInputError with the choices for an unknown one).

    Examples
    --------
    >>> sky_model("hosek-wilkie").uses_albedo, sky_model("preetham").native_perez
    (True, True)
    """
    try:
        return SKY_MODELS[name]
    except KeyError:
        raise KasumiInputError(f"unknown sky model {name!r}; use one of {', '.join(SKY_MODEL_CHOICES)}") from None
