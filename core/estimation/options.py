"""
Options of the estimate
=======================

- :class:`EstimateOptions`: every option of ``kasumi estimate`` (their ranges, defaults and help
  texts are defined in :mod:`core.options`; :meth:`EstimateOptions.check` applies them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from ..errors import KasumiInputError
from ..options import MAX_PIXELS_DEFAULT

if TYPE_CHECKING:
    import argparse

__all__ = ["EstimateOptions"]


@dataclass
class EstimateOptions:
    """Options of :func:`estimate_turbidity` (they mirror ``kasumi estimate``'s flags).

    Attributes
    ----------
    projection, fov_deg : str, float
        Fisheye mapping (``--projection``) and full field of view (``--fov``).
    center, radius : (float, float) or None, float or None
        Image circle (``--center X Y``, ``--radius``); detected when None.
    north_offset_deg, mirror : float, bool
        Orientation (``--north-offset``, ``--mirror``).
    sun_pixel : (float, float) or None
        ``--sun-pixel X Y`` (OpenCV pixel convention).
    sun_zenith_deg, sun_azimuth_deg : float or None
        ``--sun-zenith``, ``--sun-azimuth``.
    latitude, longitude, time, elevation_m : float, float, str, float
        ``--lat``, ``--lon``, ``--time`` (ISO 8601 with a UTC offset), ``--elevation``.
    pressure_hpa, temperature_c : float
        For the refraction correction of the solar position.
    gamma, linear : float or None, bool
        Decoding of integer images (``--gamma``, ``--linear``; default sRGB).
    colourspace : str
        Primaries of the linear RGB (``--colourspace``), for luminance.
    samples, seed : int
        Candidate sample points on the dome and the random seed (``--samples``, ``--seed``).
    diagnostics : str or None
        PNG path for the diagnostics image (``--diagnostics``).
    max_zenith_deg : float
        Samples further from the zenith are not used (horizon, obstacles).
    sun_exclusion_deg : float
        Samples closer to the sun are not used (aureole, bloom, flare).
    ransac_confidence, ransac_max_iterations : float, int
        RANSAC effort (adaptive stop at this confidence, hard cap).
    use_chroma : bool
        Use chromaticity to tell clouds from sky (off for grey-scale photos).
    details : bool
        Add ``sample_points`` ([x, y, inlier] of every sample used) and ``sky_profile`` (the clear sky at the
        directions of Blender's sky table, :mod:`core.estimation.profile`) to the result.
    sky_model, ground_albedo : str, float
        ``--sky-model`` (``preetham``, ``hosek-wilkie`` or ``auto``) and ``--ground-albedo``
        (:mod:`core.estimation.sky_models`).
    max_pixels : int
        Refuse a larger image before decoding it (``--max-pixels``).

    The user-facing fields, their ranges, defaults and help texts are defined
    in :mod:`core.options`; a test checks that the defaults here agree.
    """

    projection: str = "equidistant"
    fov_deg: float = 180.0
    center: tuple[float, float] | None = None
    radius: float | None = None
    north_offset_deg: float = 0.0
    mirror: bool = False
    sun_pixel: tuple[float, float] | None = None
    sun_zenith_deg: float | None = None
    sun_azimuth_deg: float | None = None
    latitude: float | None = None
    longitude: float | None = None
    time: str | None = None
    elevation_m: float = 0.0
    pressure_hpa: float = 1013.25
    temperature_c: float = 12.0
    gamma: float | None = None
    linear: bool = False
    colourspace: str = "sRGB"
    samples: int = 2000
    seed: int = 0
    diagnostics: str | None = None
    max_zenith_deg: float = 80.0
    sun_exclusion_deg: float = 10.0
    ransac_confidence: float = 0.999
    ransac_max_iterations: int = 1000
    use_chroma: bool = True
    details: bool = False
    max_pixels: int = MAX_PIXELS_DEFAULT
    # photo input (decoded by core.io: brackets, camera response, vignetting, lens profile)
    exposures: tuple[float, ...] | None = None
    save_hdr: str | None = None
    response: str | None = None
    vignetting: tuple[float, ...] | None = None
    lens: str | None = None
    focal_length_mm: float | None = None
    aperture: float | None = None
    # perspective photos (--projection perspective)
    sensor_width_mm: float = 36.0
    tilt_deg: float | None = None
    roll_deg: float = 0.0
    # the sky model (core.sky.models.SKY_MODELS, or "auto") and the Hosek-Wilkie ground albedo
    sky_model: str = "preetham"
    ground_albedo: float = 0.3

    def check(self) -> None:
        """Raise KasumiInputError for a value the option schema (:mod:`core.options`) refuses.

        The same checks as the CLI's and the batch script's argparse, so every
        interface refuses the same values with the same message.
        """
        from .. import options as O

        for opt in O.options_for("estimate"):
            if hasattr(self, opt.key):
                O.check_value(opt, getattr(self, opt.key))
        for name, lo, hi in (
            ("max_zenith_deg", 10.0, 90.0),
            ("sun_exclusion_deg", 0.0, 60.0),
            ("ransac_confidence", 0.5, 0.999999),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise KasumiInputError(f"{name} {v!r}: expected a finite value in [{lo:g}, {hi:g}]")
        if int(self.ransac_max_iterations) < 1:
            raise KasumiInputError("the RANSAC iteration cap must be at least 1")
        if self.gamma is not None and self.linear:
            raise KasumiInputError("give either --gamma or --linear, not both")
        if (self.sun_zenith_deg is None) != (self.sun_azimuth_deg is None):
            raise KasumiInputError("give both --sun-zenith and --sun-azimuth")
        geo = [self.latitude is not None, self.longitude is not None, self.time is not None]
        if any(geo) and not all(geo):
            raise KasumiInputError("the sun position from place and time needs all of --lat, --lon and --time")

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> EstimateOptions:
        """From a namespace of :func:`core.options.add_arguments` (CLI or batch): only the options given."""
        names = {f.name for f in fields(cls)}
        given = {k: v for k, v in vars(args).items() if k in names and v is not None}
        for k in ("center", "sun_pixel"):
            if k in given:
                given[k] = tuple(given[k])
        return cls(**given)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> EstimateOptions:
        """Build from a dict, ignoring unknown keys (for the add-on/batch)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})
