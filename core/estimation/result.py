"""
Stage 8: report
===============

- :func:`stage_report`: the JSON-able result (:data:`RESULT_KEYS` first), the optional diagnostics
  PNG and the timings.
"""

from __future__ import annotations

import math
import time as _time
from typing import TYPE_CHECKING, Any, cast

from .load import relative_scale
from .state import Run
from .uncertainty import perturbation_sigma

if TYPE_CHECKING:
    from ..io.images import SkyImage
    from .state import Camera, Pixels

__all__ = ["RESULT_KEYS", "stage_report"]


RESULT_KEYS = (
    "turbidity",
    "turbidity_sigma",
    "sun_zenith_deg",
    "sun_azimuth_deg",
    "sun_pixel",
    "sun_source",
    "inlier_fraction",
    "samples_used",
    "residual_rms",
    "seconds",
)
"""Keys of the ``kasumi estimate --json`` contract (more keys may follow)."""


def stage_report(run: Run) -> dict[str, Any]:
    """The result dict, the optional diagnostics image and the timings."""
    t_report = _time.perf_counter()
    result = _result(run)
    S = run.samples
    assert S is not None and run.consensus is not None and run.fit is not None  # stage_accept ran
    if run.opts.details:
        from .profile import sky_profile

        result["sky_profile"] = sky_profile(run)
        result["sample_points"] = [
            [float(x), float(y), bool(i)]
            for x, y, i in zip(S.x[run.use], S.y[run.use], run.consensus.inliers, strict=True)
        ]
    for k in (
        "sun_disagreement_deg",
        "sun_detected",
        "sigma_sun",
        "sigma_view",
        "sigma_view_trend",
        "sigma_view_parts",
        "sigma_view_unexplained",
        "sigma_parts",
    ):
        if k in run.sun_extra:
            result[k] = run.sun_extra[k]
    if run.opts.diagnostics:
        run.report(0.92, "writing the diagnostics image")
        from .diagnostics import write_diagnostics

        result["diagnostics"] = str(
            write_diagnostics(
                run.opts.diagnostics,
                cast("SkyImage", run.work),  # stage_load made it
                cast("Camera", run.camera),
                S,
                run.use,
                run.consensus,
                result,
                run.xyz_to_rgb,
                inputs=run.inputs or [None],
                scale=relative_scale(cast("Pixels", run.img), cast("SkyImage", run.work)),
            )
        )
    t_end = _time.perf_counter()
    result["decode_seconds"] = run.decode_s
    result["estimate_seconds"] = t_end - run.t_decoded
    result["seconds"] = t_end - run.t_start
    result["stage_seconds"] = {**dict(run.stage_times), "report": t_end - t_report}
    run.report(1.0, f"T = {run.fit.turbidity:.2f} +- {run.fit.sigma:.2f}")
    return result


def _result(run: Run) -> dict[str, Any]:
    """The JSON-able result (keys of :data:`RESULT_KEYS` first)."""
    fit, R, S = run.fit, run.consensus, run.samples
    assert fit is not None and R is not None and S is not None  # stage_accept ran
    return {
        "turbidity": fit.turbidity,
        "turbidity_sigma": fit.sigma,
        "sun_zenith_deg": math.degrees(run.sun_zenith),
        "sun_azimuth_deg": math.degrees(run.sun_azimuth) % 360.0,
        "sun_pixel": [float(run.sun_xy[0]), float(run.sun_xy[1])],
        "sun_source": run.sun_source,
        "inlier_fraction": run.inlier_fraction,
        "samples_used": run.n_use,
        "residual_rms": fit.residual_rms,
        "seconds": 0.0,
        "turbidity_range": list(run.t_range),
        "sigma_gauss_newton": fit.sigma_gauss_newton,
        "sigma_jackknife": fit.sigma_jackknife,
        "sigma_split": fit.sigma_split,
        "samples_candidates": run.candidates,
        "samples_inliers": run.n_in,
        "samples_excluded": {k: v for k, v in S.counts.items() if k != "usable"},
        "reference": {
            "method": "geometric mean of the clear-sky (inlier) samples, recomputed after RANSAC; exposure cancels",
            "samples": run.n_in,
        },
        "thresholds": {"ln_luminance": R.tolerance, "ln_chroma": R.chroma_tolerance if run.use_chroma else None},
        "colour_mismatch_fraction": run.colour_mismatch,
        "ransac_iterations": R.iterations,
        "circle": run.circle,
        "projection": run.opts.projection,
        "sun_exclusion_deg": math.degrees(run.exclusion),
        "sigma_perturbation": perturbation_sigma(run.ensemble) if len(run.ensemble) >= 2 else None,
        "ensemble_turbidities": list(run.ensemble),
        "ensemble_rival": None if math.isnan(R.rival) else float(R.rival),
        "model": "Preetham 1999 (paper Appendix A.2 coefficients)",
        "warnings": list(run.warnings),
    }
