"""
The state passed from stage to stage
====================================

- :class:`Run`: what the stages of :func:`core.estimation.estimate_turbidity` have found so far, a
  frozen dataclass: each stage returns a new one (:func:`dataclasses.replace`), its warnings a tuple
  and its sun extras a read-only mapping.
- :func:`usable_arrays`, :func:`member_sun`: the usable samples' arrays; the sun of an ensemble member.
- :data:`ENSEMBLE_SIZE`: how many perturbed copies of the sampling and consensus run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..sky.preetham import TURBIDITY_RANGE
from .options import EstimateOptions

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from ..fisheye import EquirectCamera, FisheyeCamera, PerspectiveCamera
    from ..io.images import CodedPixels, SkyImage
    from .fit import FitResult, RansacResult
    from .sampling import Samples

    F64 = NDArray[np.float64]
    Mask = NDArray[np.bool_]
    Camera = FisheyeCamera | EquirectCamera | PerspectiveCamera
    Pixels = SkyImage | CodedPixels  # what the samples read: decoded, or codes linearised where read
    Used = tuple[F64, F64, F64, F64, F64]  # ln Y, zenith, gamma, azimuth, chroma of the usable samples
    UsedArrays = tuple[F64, F64, F64, F64, F64, Mask]  # and their mask

__all__ = ["ENSEMBLE_SIZE", "Run", "frozen_mapping", "member_sun", "usable_arrays"]


def frozen_mapping(values: Mapping[str, Any] | None = None) -> Mapping[str, Any]:
    """A read-only copy of ``values`` (for :attr:`Run.sun_extra`)."""
    return MappingProxyType(dict(values or {}))


ENSEMBLE_SIZE = 5
"""Sampling and consensus run this many times: as given, and with the sample
lattice turned by 1/5 turn steps and a sun found in pixels (``--sun-pixel``
or detected) moved one pixel (up, right, down, left). The reported T is the median member's, and
``turbidity_sigma`` includes their spread (``sigma_perturbation``): with
few clear samples the consensus set, and T with it, jumps between such
near-equal choices (measured on the SKIPP'D photo: 2.01-2.65 for the sun
one pixel away or another seed), so no single run's sigma covers it. Where the consensus has one
basin of T the other members are skipped (:data:`core.estimation.ensemble.ENSEMBLE_RIVAL`); where they
run, they refine their own samples from member 0's basins instead of searching the T grid again
(``core.estimation.ensemble._basins``)."""


@dataclass(frozen=True)
class Run:
    """What the stages of :func:`core.estimation.estimate_turbidity` have found so far (frozen: a stage
    returns a new state, :func:`dataclasses.replace`; :meth:`with_warnings` adds warnings)."""

    opts: EstimateOptions
    source_ref: object = None  # the path, SkyImage or array given
    progress: Callable[[float, str], object] | None = None
    t_start: float = 0.0
    warnings: tuple[str, ...] = ()  # the warnings so far, in the order they arose
    img: SkyImage | CodedPixels | None = None  # the pixels the samples read (stage_load on)
    work: SkyImage | None = None  # a reduced copy of it for the image circle, the sun and the diagnostics
    decode_s: float = 0.0
    t_decoded: float = 0.0
    camera: FisheyeCamera | EquirectCamera | PerspectiveCamera | None = None  # stage_camera on
    circle: dict[str, Any] | None = None
    sun_zenith: float = float("nan")
    sun_azimuth: float = float("nan")
    sun_source: str = ""
    sun_extra: Mapping[str, Any] = field(default_factory=frozen_mapping)  # read-only: the detection, sigma_sun, ...
    t_range: tuple[float, float] = TURBIDITY_RANGE  # the model's valid T range for the sun (stage_sun)
    sun_xy: tuple[float, float] = (float("nan"), float("nan"))
    exclusion: float = 0.0
    max_zenith: float = 0.0
    candidates: int = 0
    samples: Samples | None = None  # stage_samples on
    use_chroma: bool = True
    xyz_to_rgb: F64 | None = None
    consensus: RansacResult | None = None  # stage_consensus on
    fit: FitResult | None = None  # stage_accept on
    colour_mismatch: float | None = None
    member: int = 0  # which perturbed copy of the sampling and consensus (0: as given)
    ensemble: tuple[float, ...] = ()  # T of every member that gave an estimate
    basins: tuple[float, ...] = ()  # T where member 0's search started its refinements (the other members start there)
    used_arrays: UsedArrays | None = None  # usable_arrays(samples), once the samples are final
    stage_times: tuple[tuple[str, float], ...] = ()  # (stage name, seconds) of the stages run so far
    # the samples stage's result per ensemble member, shared by every state of one estimate (every sky
    # model of --sky-model auto reads the same samples): filled by stage_samples
    member_samples: dict[int, dict[str, Any]] = field(default_factory=dict, repr=False, compare=False)

    def with_warnings(self, *messages: str) -> Run:
        """This state with ``messages`` added to its warnings."""
        return replace(self, warnings=self.warnings + tuple(messages))

    def report(self, fraction: float, message: str) -> None:
        """Call the progress callback (member 0 only)."""
        if self.progress is not None and self.member == 0:
            self.progress(float(fraction), message)

    @property
    def inputs(self) -> list[str | Path]:
        return [self.source_ref] if isinstance(self.source_ref, (str, Path)) else []

    @property
    def use(self) -> Mask:
        assert self.samples is not None  # called from stage_samples on
        return self.used_arrays[5] if self.used_arrays is not None else self.samples.usable

    @property
    def n_use(self) -> int:
        return int(self.use.sum())

    @property
    def n_in(self) -> int:
        assert self.consensus is not None  # called from stage_consensus on
        return int(self.consensus.inliers.sum())

    @property
    def inlier_fraction(self) -> float:
        return self.n_in / max(self.n_use, 1)

    def used(self) -> Used:
        """(ln Y, zenith, gamma, azimuth, chroma) of the usable samples."""
        if self.used_arrays is not None:
            return self.used_arrays[:5]
        return usable_arrays(cast("Samples", self.samples))[:5]  # called from stage_samples on


def usable_arrays(S: Samples) -> UsedArrays:
    """(ln Y, zenith, gamma, azimuth, chroma, mask) of the usable samples of ``S``."""
    u = S.usable
    return np.log(S.luminance[u]), S.zenith[u], S.gamma[u], S.azimuth[u], S.chroma[u], u


def member_sun(run: Run) -> tuple[float, float]:
    """The sun of an ensemble member: as given for member 0, else one pixel away."""
    if run.member == 0 or run.sun_source not in ("pixel", "image"):
        return run.sun_zenith, run.sun_azimuth  # a sun given as angles or by place and time is exact
    k = (run.member - 1) % 4
    assert run.camera is not None  # the members run after stage_camera
    d = run.camera.pixel_scale()
    dz = (d, 0.0, -d, 0.0)[k]
    da = (0.0, d, 0.0, -d)[k] / max(math.sin(run.sun_zenith), 1e-3)
    return float(np.clip(run.sun_zenith + dz, 0.0, math.pi / 2)), float(run.sun_azimuth + da)
