"""
Turbidity from a fisheye sky photo
==================================

The one implementation behind ``kasumi estimate``, the Blender operator and
the batch script.

- :class:`EstimateOptions`: every option of ``kasumi estimate``.
- :func:`estimate_turbidity`: photo (path, :class:`~core.io.images.SkyImage`
  or linear RGB array) -> the JSON-able result of the CLI contract.

Pipeline: one module per stage, each a function of the frozen :class:`~.state.Run` returning a
new one (:func:`dataclasses.replace`), composed by :func:`estimate_turbidity`:

- load (:mod:`.load`): decode; an 8/16-bit photo's codes are linearised only where sampled
  (:func:`core.io.images.read_sky_pixels`), and a copy reduced to the resolution the estimate needs
  (:data:`core.io.images.WORK_SIDE`) serves the whole-image searches;
- camera (:mod:`.camera`): a fisheye's image circle, given or detected in the reduced copy; an
  equirectangular panorama; a perspective photo;
- sun (:mod:`.sun`): ``sun_pixel``, then ``sun_zenith_deg``/``sun_azimuth_deg``, then
  ``latitude``/``longitude``/``time``, then detected in the image (found in the reduced copy,
  measured again at full resolution around it; a given sun is cross-checked against a saturated
  disc in the photo), and the model's valid T range for this sun;
- ensemble (:mod:`.ensemble`): samples spread over the dome (:mod:`.samples`: excluding the
  horizon, the aureole, saturated, invalid, dark and out-of-circle pixels) -> consensus on
  luminance and chromaticity ratios (:mod:`.consensus`: a deterministic search over the T grid, coarse to fine, the
  best consensus of each basin refined and the one holding the most samples kept) ->
  Levenberg-Marquardt on the inliers (Eq. 1), all repeated for
  :data:`~.state.ENSEMBLE_SIZE` perturbed sample sets (the median is reported) unless the consensus
  has one basin or the sky is grey (refused from the photo as given: :func:`.checks.will_be_grey`);
- accept (:mod:`.accept`, :mod:`.checks`): acceptance checks and the 1-sigma uncertainty
  (:mod:`.uncertainty`: fit, perturbation spread, and for a perspective view the parts of the
  frame, its zenith trend and the clear sky its consensus left out); then no answer at a bound
  (:func:`.refusal.check_bounds`), and every refusal after the photo was read writes the
  ``--diagnostics`` image with its reason (:func:`.refusal.refuse_with_diagnostics`);
- report (:mod:`.result`): the result and the optional diagnostics PNG.

The ensemble and accept stages run once per sky model ``--sky-model`` asks for, each in that model's
:func:`~.fit.sky_scope` (:func:`.sky_models.fit_sky_models`; ``auto``: both, the better-explaining kept).

References
----------
- C. Morales, T. Oishi and K. Ikeuchi, Turbidity-based aerial perspective
  rendering for mixed reality, Section 2.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..errors import KasumiError
from .accept import stage_accept
from .camera import stage_camera
from .ensemble import stage_ensemble
from .load import check_diagnostics_path, stage_load
from .options import EstimateOptions
from .refusal import check_bounds, refuse_with_diagnostics
from .result import stage_report
from .sky_models import fit_sky_models
from .state import Run
from .sun import stage_sun

__all__ = ["estimate_turbidity"]


def estimate_turbidity(
    image_or_path: object,
    options: EstimateOptions | None = None,
    progress: Callable[[float, str], object] | None = None,
) -> dict[str, Any]:
    """Estimate the turbidity of the sky in a fisheye photo or panorama.

    Parameters
    ----------
    image_or_path : str, Path, SkyImage or ndarray (H, W, 3)
        The photo (a path is decoded with ``options.gamma``/``linear``; an
        array is taken as linear RGB).
    options : EstimateOptions, optional
    progress : callable(fraction, message), optional
        Called at each stage with a fraction in [0, 1].

    Returns
    -------
    dict
        The keys of :data:`RESULT_KEYS` plus ``turbidity_range``,
        ``sigma_gauss_newton``, ``sigma_jackknife``, ``reference``,
        ``circle``, ``decode_seconds``, ``estimate_seconds``, ``stage_seconds`` (load, camera, sun,
        ensemble, accept, report: where the time went), ``ensemble_turbidities``, ``ensemble_rival``,
        ``ransac_iterations``, ``samples_candidates``, ``samples_inliers``,
        ``samples_excluded``, ``thresholds``, ``warnings``, ``model``,
        ``projection``, ``sun_exclusion_deg``,
        ``sun_disagreement_deg``, ``sun_detected``, ``sigma_sun`` (a given sun against the disc
        in the photo, see :data:`SUN_WARN_DEG`), ``diagnostics`` (the PNG path, when asked) and
        ``sky_model``, ``models``, ``attenuation_turbidity``, ``attenuation_turbidity_sigma``
        (:mod:`.sky_models`).

    Raises
    ------
    KasumiInputError
        Unreadable image or bad option (CLI exit 2).
    KasumiEstimationError
        No honest estimate possible: sun below the horizon, too little clear sky, a uniform sky, the
        model invalid for this sun, a given sun far from the photo's sun disc (CLI exit 3).
    """
    opts = options or EstimateOptions()
    opts.check()
    run = Run(opts=opts, source_ref=image_or_path, progress=progress, t_start=_time.perf_counter())
    check_diagnostics_path(run)
    run = _timed(stage_load, run)
    reached = [run]  # the furthest state, drawn by a refusal's --diagnostics
    try:
        for stage in (stage_camera, stage_sun):
            run = reached[0] = _timed(stage, run)
        # once per --sky-model asked (auto: both); no answer at a bound (check_bounds)
        return fit_sky_models(run, lambda r: _fit_stages(r, reached), stage_report)
    except KasumiError as exc:  # every refusal after the photo was read: --diagnostics says why
        refuse_with_diagnostics(reached[0], exc)


def _fit_stages(run: Run, reached: list[Run]) -> Run:
    """The fit of one sky model (:func:`.sky_models.fit_sky_models` runs it in that model's scope), refused at a
    bound of its T range; ``reached[0]``: the state each stage left (for the refusal's diagnostics)."""
    for stage in (stage_ensemble, stage_accept):  # samples -> colour -> consensus, perturbed; then acceptance
        run = reached[0] = _timed(stage, run)
    return check_bounds(run)


def _timed(stage: Callable[[Run], Run], run: Run) -> Run:
    """``stage(run)`` with its wall time added to ``stage_times`` (``stage_seconds`` in the result)."""
    t0 = _time.perf_counter()
    out = stage(run)
    return replace(
        out, stage_times=run.stage_times + ((stage.__name__.removeprefix("stage_"), _time.perf_counter() - t0),)
    )
