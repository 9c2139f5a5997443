"""
Stage 5: colour and consensus
=============================

- :func:`stage_colour`: refuse a sky without a luminance gradient; whether chromaticity can tell
  clouds from sky; the RGB <- XYZ matrix.
- :func:`stage_consensus`: RANSAC on luminance and chromaticity ratios (a deterministic search over the
  T grid, coarse to fine, the best consensus of each basin refined and the one holding the most samples kept) and the
  Levenberg-Marquardt fit on its inliers (Eq. 1).
- :func:`sample_blocks`: the spatial blocks of the uncertainty's split estimate.
- :func:`xyz_to_rgb_matrix`: the XYZ -> RGB matrix of a colourspace, inverted once.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import TYPE_CHECKING, cast

import numpy as np

from ..errors import KasumiEstimationError
from .state import ENSEMBLE_SIZE, Run, member_sun

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .state import F64

__all__ = ["sample_blocks", "stage_colour", "stage_consensus", "xyz_to_rgb_matrix"]


def sample_blocks(zenith: F64, azimuth: F64, sun_azimuth: float) -> NDArray[np.int_]:
    """Spatial block label (8 azimuth sectors from the sun x 2 zenith rings)."""
    sector = np.floor(np.mod(azimuth - sun_azimuth, 2 * np.pi) / (2 * np.pi / 8)).astype(int)
    ring = (zenith > np.radians(45.0)).astype(int)
    return cast("NDArray[np.int_]", sector * 2 + ring)


def _check_gradient(run: Run) -> None:
    """A clear sky always has a luminance gradient (aureole, horizon): compare the spreads."""
    from .fit import log_luminance_model

    l, th, ga, _, _ = run.used()
    lo, hi = run.t_range
    spread = float(np.subtract(*np.percentile(l, [95, 5])))
    models = log_luminance_model(np.geomspace(lo, hi, 5)[:, None], th, ga)  # five T at once
    model_spreads = [float(v) for v in np.subtract(*np.percentile(models, [95, 5], axis=1))]
    if spread < 0.25 * min(model_spreads):
        raise KasumiEstimationError(
            f"the sky is nearly uniform (luminance spread {spread:.3f} vs >= {min(model_spreads):.3f} "
            "for any clear sky): overcast, fog, a flat or clipped image; no turbidity can be estimated"
        )


def stage_colour(run: Run) -> Run:
    """Whether chromaticity can tell clouds from sky, and the RGB <- XYZ matrix."""
    _check_gradient(run)
    ch = run.used()[4]
    assert run.img is not None  # stage_load ran
    use_chroma = bool(run.opts.use_chroma) and run.img.channels_in_file >= 3
    if use_chroma and np.isfinite(ch).all(axis=1).mean() < 0.5:
        use_chroma = False
    if use_chroma and float(np.nanmax(np.abs(ch))) < 1e-6:
        use_chroma = False  # R = G = B everywhere: a grey-scale image stored as RGB
    if not use_chroma:
        run = run.with_warnings("no colour information: clouds are told from the sky by luminance only")
    M = run.xyz_to_rgb if run.xyz_to_rgb is not None else xyz_to_rgb_matrix(run.opts.colourspace)
    return replace(run, use_chroma=use_chroma, xyz_to_rgb=M)


@functools.lru_cache(maxsize=16)
def xyz_to_rgb_matrix(colourspace: str) -> F64:
    """The XYZ -> RGB matrix of ``colourspace`` (read-only), inverted once per colourspace, not once per
    ensemble member: on a busy machine LAPACK's 3 x 3 inverse took 17 ms a call (measured)."""
    from ..io.colour import rgb_to_XYZ_matrix

    M = np.linalg.inv(rgb_to_XYZ_matrix(colourspace))
    M.setflags(write=False)
    return M


def stage_consensus(run: Run) -> Run:
    """RANSAC: the clear-sky samples (inliers) and the LM fit on them."""
    from .fit import ransac

    run.report(0.55, "RANSAC: separating clear sky from clouds")
    l, th, ga, az, ch = run.used()
    R = ransac(
        l,
        ch,
        th,
        ga,
        member_sun(run)[0],
        *run.t_range,
        xyz_to_rgb=run.xyz_to_rgb,
        use_chroma=run.use_chroma,
        confidence=float(run.opts.ransac_confidence),
        max_iterations=int(run.opts.ransac_max_iterations),
        seed=int(run.opts.seed) * ENSEMBLE_SIZE + run.member,
        blocks=sample_blocks(th, az, run.sun_azimuth),
        uncertainty=False,  # completed for the member that reports, once it is known to (stage_ensemble)
        start_rows=_start_rows(run),
    )
    return replace(run, consensus=R)


def _start_rows(run: Run) -> list[int] | None:
    """The grid rows nearest the T where member 0 started its refinements (``Run.basins``), for the other
    members; None (search the grid) for member 0."""
    if run.member == 0 or not run.basins:
        return None
    from .fit import turbidity_grid

    grid = turbidity_grid(*run.t_range)
    rows = [int(np.argmin(np.abs(np.log(grid / t)))) for t in run.basins]
    return list(dict.fromkeys(rows))
