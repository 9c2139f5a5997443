"""
The estimate over either sky model (``--sky-model``)
====================================================

:func:`fit_sky_models` runs the estimator's fit (sampling, consensus, final fit and its sigma) once per
sky model asked for, each inside :func:`core.estimation.fit.sky_scope` of that model bound to the photo's
sun and the ground albedo, and reports the one kept:

- ``preetham`` (the default, the paper's model) or ``hosek-wilkie``: that model alone;
- ``auto``: every model of :data:`core.sky.models.SKY_MODELS`; the one that explains the sky better
  (:func:`explained_residual`, the smaller, on the same samples) is kept, Preetham on a tie (:data:`TIE`).
  Preetham is fitted first; another model is fitted only where it could be kept: where even its best T
  explains Preetham's samples worse than the tie allows (:func:`best_residual`, :data:`SCREEN_MARGIN`), its
  whole fit is skipped and ``models`` says so (``screened``, with that best residual and its T). The answer is
  the same as with both fitted; the cost is Preetham's alone. Where Preetham refuses the sky, ``auto`` refuses
  it with Preetham's reason: the refusal checks (too little clear sky, a grey "clear sky", a uniform sky) were
  calibrated on the paper's model, and Hosek-Wilkie's T 10 sky is grey enough to "explain" the overcast bpy
  ``city`` HDRI (T 9.85, residual 0.113, measured). Another model that refuses drops out.

The JSON gets ``sky_model`` (the kept model: ``turbidity`` is its T, in its own scale, for Hosek-Wilkie
the T of Blender's Hosek/Wilkie Sky Texture), ``models`` (``{name: {turbidity, turbidity_sigma, residual,
inlier_fraction, attenuation_turbidity}}`` of every model fitted, ``{refused: message}`` for one that refused,
``{screened: message, residual, turbidity_at_best_residual}`` for one ``auto`` did not need to fit),
``attenuation_turbidity`` and ``attenuation_turbidity_sigma`` (the T of the paper's beta(T) that drives the
haze: the kept model's T mapped by :attr:`core.sky.models.SkyModel.attenuation_turbidity`, for Hosek-Wilkie
its Preetham-equivalent T; :func:`attenuation`; the add-on and the sequence key this one)
and, for a Hosek-Wilkie fit, ``ground_albedo``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import KasumiEstimationError
from ..sky.models import DEFAULT_SKY_MODEL, SKY_MODELS, SkyModel, sky_model
from .fit import LUMINANCE_TOLERANCE, log_luminance_model, sky_scope, turbidity_grid

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ..sky.models import BoundSky
    from .fit import FitResult
    from .state import Run

__all__ = [
    "SCREEN_MARGIN",
    "TIE",
    "attenuation",
    "best_residual",
    "explained_residual",
    "explained_residuals",
    "fit_sky_models",
    "models_asked",
]

TIE = 0.02
"""``auto`` keeps another model than Preetham only when its :func:`explained_residual` is smaller by more
than this fraction (on the paper's Preetham renders the two differ by far more, tests/test_estimate_sky_models.py)."""

PREETHAM_LIMIT_WARNING = "T limited to <="
"""The start of the sun stage's warning about Preetham's T range (not a Hosek-Wilkie limit)."""


def models_asked(name: str) -> list[SkyModel]:
    """The models ``--sky-model name`` fits (``auto``: all, the default first)."""
    if name == "auto":
        return [SKY_MODELS[DEFAULT_SKY_MODEL]] + [m for k, m in SKY_MODELS.items() if k != DEFAULT_SKY_MODEL]
    return [sky_model(name)]


def _for_model(run: Run, model: SkyModel) -> Run:
    """The run after the sun stage, with the model's T range and warnings of its own."""
    rng = model.turbidity_range(run.sun_zenith)
    if rng is None:
        raise KasumiEstimationError(f"the {model.name} sky model has no valid turbidity for this sun position")
    warnings = tuple(run.warnings)
    if not model.native_perez:
        warnings = tuple(w for w in warnings if not w.startswith(PREETHAM_LIMIT_WARNING))
    return replace(run, t_range=cast("tuple[float, float]", tuple(float(v) for v in rng)), warnings=warnings)


def explained_residual(l: ArrayLike, theta: ArrayLike, gamma: ArrayLike, turbidity: float) -> float:
    """How well the model of the current :func:`~core.estimation.fit.sky_scope` at ``turbidity`` explains
    the samples' ln Y: the RMS of the ln-ratio residuals, each truncated at the ceiling of the inlier
    tolerance (:data:`~core.estimation.fit.LUMINANCE_TOLERANCE`, so clouds count the same for every
    model), the reference (exposure) the mean of the samples within it.

    Examples
    --------
    >>> th, ga = np.linspace(0.1, 1.2, 50), np.linspace(0.4, 2.4, 50)
    >>> l = log_luminance_model(3.0, th, ga) + 0.7
    >>> explained_residual(l, th, ga, 3.0) < 1e-12 < explained_residual(l, th, ga, 6.0)
    True
    """
    return float(explained_residuals(l, theta, gamma, np.array([float(turbidity)]))[0])


def explained_residuals(
    l: ArrayLike, theta: ArrayLike, gamma: ArrayLike, turbidities: ArrayLike
) -> NDArray[np.float64]:
    """:func:`explained_residual` at every T of ``turbidities`` (k,) at once: (k,)."""
    tol = LUMINANCE_TOLERANCE[2]
    T = np.asarray(turbidities, dtype=np.float64)[:, None]
    u = np.asarray(l, dtype=np.float64)[None, :] - log_luminance_model(T, theta, gamma)
    u -= np.median(u, axis=1, keepdims=True)
    near = np.abs(u) < tol
    count = near.sum(axis=1)
    shift = np.where(near, u, 0.0).sum(axis=1) / np.maximum(count, 1)
    u -= np.where(count > 0, shift, 0.0)[:, None]
    out: NDArray[np.float64] = np.sqrt(np.mean(np.minimum(u * u, tol * tol), axis=1))
    return out


SCREEN_MARGIN = 0.01
"""``auto`` skips the fit of another model whose :func:`explained_residual` at its best T (:func:`best_residual`)
is still at least (1 - :data:`TIE` + this) times Preetham's: whatever T its fit would report, it could not be
kept (its residual there is no smaller than its best), so Preetham's answer is the same, bit for bit. The
margin covers the search's resolution (a refined grid) with room to spare."""


def best_residual(
    l: ArrayLike, theta: ArrayLike, gamma: ArrayLike, t_range: tuple[float, float]
) -> tuple[float, float]:
    """(the smallest :func:`explained_residual` of the current model over T in ``t_range``, that T): the
    estimator's geometric T grid, then 41 T across the two grid cells around its best."""
    grid = turbidity_grid(*t_range)
    r = explained_residuals(l, theta, gamma, grid)
    i = int(np.argmin(r))
    fine = np.linspace(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)], 41)
    rf = explained_residuals(l, theta, gamma, fine)
    j = int(np.argmin(rf))
    return (float(rf[j]), float(fine[j])) if rf[j] < r[i] else (float(r[i]), float(grid[i]))


def attenuation(bound: BoundSky, T: float, sigma: float, t_range: tuple[float, float]) -> tuple[float, float]:
    """The attenuation turbidity of the model's T and its sigma: half the change of the mapping over
    T +- sigma (within the model's T range; for the identity mapping exactly sigma)."""

    def f(t: float) -> float:
        return float(bound.model.attenuation_turbidity(float(t), bound.sun_zenith, bound.albedo))

    lo, hi = max(T - sigma, t_range[0]), min(T + sigma, t_range[1])
    width = hi - lo
    s = abs(f(hi) - f(lo)) / width * sigma if width > 0 and math.isfinite(sigma) else float("nan")
    return f(T), s


def _summary(bound: BoundSky, run: Run, residual: float) -> dict[str, Any]:
    fit = cast("FitResult", run.fit)  # a fitted run
    att, att_sigma = attenuation(bound, fit.turbidity, fit.sigma, run.t_range)
    return {
        "turbidity": float(fit.turbidity),
        "turbidity_sigma": float(fit.sigma),
        "residual": residual,
        "inlier_fraction": float(run.inlier_fraction),
        "attenuation_turbidity": att,
        "attenuation_turbidity_sigma": att_sigma,
    }


def fit_sky_models(run: Run, fit_one: Callable[[Run], Run], report: Callable[[Run], dict[str, Any]]) -> dict[str, Any]:
    """Fit the models ``run.opts.sky_model`` asks for and report the one kept (see the module notes).

    ``fit_one(run)``: the run fitted (the estimator's consensus and acceptance stages); ``report(run)``:
    its JSON-able result."""
    albedo = float(run.opts.ground_albedo)
    asked = models_asked(run.opts.sky_model)
    fitted: dict[str, tuple[BoundSky, Run]] = {}
    refused: dict[str, KasumiEstimationError] = {}
    screened: dict[str, dict[str, Any]] = {}
    residuals: dict[str, float] = {}
    samples: tuple[Any, Any, Any] | None = None  # the first fit's samples: every model's residual on them
    for model in asked:
        bound = model.bind(run.sun_zenith, albedo)
        try:
            with sky_scope(bound):
                mine = _for_model(run, model)
                if samples is not None and (s := _screen(samples, mine.t_range, residuals)) is not None:
                    screened[model.name] = s
                    continue
                r = fit_one(mine)
                if samples is None:
                    l, th, ga, _, _ = r.used()
                    samples = (l, th, ga)
                sl, sth, sga = samples
                residuals[model.name] = explained_residual(sl, sth, sga, cast("FitResult", r.fit).turbidity)
            fitted[model.name] = (bound, r)
        except KasumiEstimationError as exc:
            if len(asked) == 1 or model.name == DEFAULT_SKY_MODEL:
                raise
            refused[model.name] = exc
    kept = _choose(residuals)
    bound, chosen = fitted[kept]
    with sky_scope(bound):
        result = report(chosen)
    result["model"] = bound.model.label
    result["sky_model"] = kept
    result["models"] = {n: _summary(b, r, residuals[n]) for n, (b, r) in fitted.items()}
    result["models"].update({n: {"refused": str(e)} for n, e in refused.items()})
    result["models"].update(screened)
    result["attenuation_turbidity"] = result["models"][kept]["attenuation_turbidity"]
    result["attenuation_turbidity_sigma"] = result["models"][kept]["attenuation_turbidity_sigma"]
    if bound.model.uses_albedo:
        result["ground_albedo"] = albedo
    return result


def _screen(
    samples: tuple[Any, Any, Any], t_range: tuple[float, float], residuals: dict[str, float]
) -> dict[str, Any] | None:
    """The ``models`` entry of the current scope's model when ``auto`` need not fit it (:data:`SCREEN_MARGIN`), or
    None to fit it: its :func:`best_residual` over ``t_range`` on ``samples`` against the default model's residual."""
    base = residuals.get(DEFAULT_SKY_MODEL)
    if base is None or not math.isfinite(base):
        return None
    best, at = best_residual(*samples, t_range)
    if best < (1.0 - TIE + SCREEN_MARGIN) * base:
        return None
    return {
        "screened": f"not fitted: explains the sky worse than {DEFAULT_SKY_MODEL} at every T (its best residual "
        f"{best:.4f} at T {at:.2f} against {base:.4f}), so auto could not keep it",
        "residual": best,
        "turbidity_at_best_residual": at,
    }


def _choose(residuals: dict[str, float]) -> str:
    """The model with the smallest residual; the default unless another is smaller by more than :data:`TIE`."""
    best = min(residuals, key=lambda name: residuals[name])
    base = residuals.get(DEFAULT_SKY_MODEL, math.inf)
    if best != DEFAULT_SKY_MODEL and residuals[best] >= (1.0 - TIE) * base:
        return DEFAULT_SKY_MODEL
    return best
