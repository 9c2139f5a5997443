"""
Kasumi's user-facing options: one schema for every interface
============================================================

Every option a user can set (name, type, unit, range, default, help text and
the commands that take it) is defined once here, in :data:`OPTIONS`. The
``kasumi`` CLI and ``addon/batch.py`` build their argparse options from it
(:func:`add_arguments`), :class:`core.estimation.EstimateOptions` validates
with it (:func:`check_value`), and the Blender sidebar's properties take their
limits, defaults and tooltips from it (:func:`blender_property_kwargs`), so a
limit cannot differ between them; ``tests/test_options.py`` and the Blender
tests check that every generated interface agrees.

Values are parsed in one place as well: numbers (finite, within range),
integers, ISO 8601 times with a UTC offset (:func:`parse_iso_time`,
:func:`compose_iso_time`), pixel pairs and linear RGB colours.

Public: :class:`Option`, :data:`OPTIONS`, :data:`COMMANDS`, :func:`option`,
:func:`options_for`, :func:`parse_value`, :func:`check_value`,
:func:`parse_frames`, :func:`check_frame`,
:func:`add_arguments`, :func:`blender_property_kwargs`,
:func:`parse_iso_time`, :func:`read_iso_time`, :data:`TIME_HELP`, :func:`compose_iso_time`,
:data:`MAX_PIXELS_DEFAULT`.

Examples
--------
>>> option("fov_deg").flags
('--fov',)
>>> check_value(option("fov_deg"), 185.0)
185.0
>>> check_value(option("fov_deg"), 0)
Traceback (most recent call last):
...
core.errors.KasumiInputError: --fov 0: expected a value in [10, 360] degrees
>>> parse_iso_time("2017-05-20T08:00:00-07:00").utcoffset().total_seconds()
-25200.0
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import math
import re
from collections.abc import Callable, Collection, Mapping
from typing import Any

from .errors import KasumiInputError

__all__ = [
    "COMMANDS",
    "HEIGHT_MAX_M",
    "HEIGHT_MIN_M",
    "MAX_PIXELS_DEFAULT",
    "MAX_PIXELS_MAX",
    "MAX_PIXELS_MIN",
    "OPTIONS",
    "TIME_HELP",
    "TOOLTIP_MAX",
    "TURBIDITY_MAX",
    "TURBIDITY_MIN",
    "Option",
    "add_arguments",
    "argparse_message",
    "blender_property_kwargs",
    "check_frame",
    "check_parsed",
    "check_projection",
    "check_value",
    "compose_iso_time",
    "option",
    "options_for",
    "parse_frames",
    "parse_iso_time",
    "parse_value",
    "read_iso_time",
    "sidebar_tooltip",
]

COMMANDS = frozenset(
    {"estimate", "composite", "attenuation", "batch", "sidebar", "calibrate-response", "estimate-sequence"}
)
"""Where an option can appear: the three CLI sub-commands, addon/batch.py and the sidebar."""

MAX_PIXELS_DEFAULT = 100_000_000
"""Largest image (width x height) Kasumi decodes unless ``--max-pixels`` raises it:
100 Mpx (a 10000 x 10000 sky, an 8K x 4K panorama is 33.5 Mpx), about 1.2 GB of
float32 RGB. The header is read first, so a larger image is refused before any
pixel is allocated."""

MAX_PIXELS_MIN, MAX_PIXELS_MAX = 1024, 2_000_000_000
"""The range ``--max-pixels`` accepts (the largest: what a render may be, 2 Gpx)."""

TURBIDITY_MIN, TURBIDITY_MAX = 1.0, 20.0
"""Turbidities accepted: c(1) = 0 is Rayleigh only; 20 is haze, fog is beyond the model
(re-exported by :mod:`core.scattering.constants`; the estimate's search range,
:data:`core.sky.preetham.TURBIDITY_RANGE`)."""

HEIGHT_MIN_M, HEIGHT_MAX_M = -500.0, 9000.0
"""Observer heights accepted (m): the Dead Sea shore (-430 m) to Everest (8849 m). The fast
attenuation table is tested against the reference integral over the whole range."""

UNIT_WORDS = {"deg": "degrees", "m": "m", "px": "pixels", "km": "km", None: ""}
"""How a unit is written in messages and help texts."""

ESTIMATE = frozenset({"estimate", "estimate-sequence", "batch", "sidebar"})
COMPOSITE = frozenset({"composite", "batch", "sidebar"})
IMAGES = frozenset({"estimate", "estimate-sequence", "composite", "batch"})
SEQUENCE = frozenset({"estimate-sequence", "batch", "sidebar"})
SEQUENCE_MIN_ESTIMATES = 1
"""The fewest photos of a sky sequence that must give a turbidity (the curve needs one): photos that cannot
be read are skipped and reported, refused ones bridged; with fewer estimates left the run is refused (exit 3)."""
FISHEYE = ("equidistant", "equisolid", "orthographic", "stereographic")
"""The ``--projection`` words of a fisheye (an image circle, a field of view)."""
MAX_FRAME = 1048574
"""Blender's largest frame number (MAXFRAME); frames run from -MAX_FRAME to MAX_FRAME."""


@dataclasses.dataclass(frozen=True)
class Option:
    """One user-facing option.

    Attributes
    ----------
    key : str
        Field of EstimateOptions / property of ``scene.kasumi`` (see ``prop``).
    flags : tuple of str
        Command-line spellings, the canonical one first.
    kind : str
        ``float``, ``int``, ``bool``, ``choice``, ``str``, ``path``, ``pair``
        (two finite numbers), ``rgb`` (three), ``time`` (ISO 8601), ``floats``
        (one or more numbers) or ``frames`` (a frame or a range ``A-B`` of
        Blender's frames, parsed to a lazy ``range``: :func:`parse_frames`).
    help : str
        One sentence, US English: the CLI help and the sidebar tooltip.
    default : object
        The value when the option is not given (None: not set / automatic).
    lo, hi : float, optional
        Inclusive hard range of every number in the value.
    soft : (float, float), optional
        The range a sidebar slider spans by default.
    unit : str, optional
        ``deg``, ``m``, ``px`` or None.
    choices : tuple of str
        The allowed words of a ``choice``.
    commands : frozenset
        Which of :data:`COMMANDS` take it.
    why : str
        Why the range is what it is.
    prop : str, optional
        The sidebar property's name when it differs from ``key``.
    label : str, optional
        The sidebar label (default: from ``key``).
    metavar : str or tuple, optional
        The placeholder(s) in the command-line help.
    group : str
        The heading it is listed under (filled in from :data:`GROUPS`).
    projections : tuple of str
        The ``--projection`` words it applies to (empty: every one); given with
        another projection it is refused (:func:`check_projection`), never ignored.
    tooltip : str
        The sidebar's tooltip where ``help`` names command-line flags or runs over
        :data:`TOOLTIP_MAX` characters (empty: ``help`` serves both); one sentence
        in the sidebar's words (:func:`sidebar_tooltip`).
    """

    key: str
    flags: tuple[str, ...]
    kind: str
    help: str
    default: object = None
    lo: float | None = None
    hi: float | None = None
    soft: tuple[float, float] | None = None
    unit: str | None = None
    choices: tuple[str, ...] = ()
    commands: frozenset[str] = ESTIMATE
    why: str = ""
    prop: str | None = None
    label: str | None = None
    metavar: object = None
    group: str = ""
    projections: tuple[str, ...] = ()
    tooltip: str = ""

    @property
    def flag(self) -> str:
        """The canonical command-line spelling."""
        return self.flags[0]


def _o(key: str, flags: str, kind: str, help: str, **kw: Any) -> Option:
    return Option(key, tuple(flags.split()), kind, help, **kw)


OPTIONS: tuple[Option, ...] = (
    # --- sky photo geometry -------------------------------------------------
    _o(
        "sky_from",
        "--sky-from",
        "choice",
        "Where T is estimated from: the sky photo (--sky), the Environment "
        "Texture of the scene's world (its Mapping node's Z rotation is north), or the background photo seen through "
        "the scene camera (its lens, sensor, tilt, roll and heading)",
        default="photo",
        choices=("photo", "world", "background"),
        commands=frozenset({"batch", "sidebar"}),
        prop="sky_source",
        label="Sky From",
        tooltip="Where T is estimated from: the sky photo, the world's Environment Texture (north from its Mapping "
        "rotation) or the background photo through the scene camera",
    ),
    _o(
        "projection",
        "--projection",
        "choice",
        "Mapping of the sky photo: a fisheye's radial mapping, or "
        "equirectangular for a latitude-longitude panorama (Blender's Environment Texture convention: top row the "
        "zenith, column u = 0.25 north, 0.5 east; 2:1 the full sphere, 4:1 the upper hemisphere), or perspective for "
        "an ordinary photo (with --focal-length, --sensor-width, --tilt and --roll; --north-offset is the azimuth "
        "it looks towards)",
        default="equidistant",
        choices=("equidistant", "equisolid", "orthographic", "stereographic", "equirectangular", "perspective"),
        tooltip="How the sky photo maps directions to pixels: a fisheye's radial mapping, a 2:1 or 4:1 "
        "equirectangular panorama, or an ordinary perspective photo",
    ),
    _o(
        "fov_deg",
        "--fov",
        "float",
        "Full field of view of the fisheye lens",
        default=180.0,
        lo=10.0,
        hi=360.0,
        soft=(90.0, 220.0),
        unit="deg",
        label="Field of View",
        why="below 10 degrees a fisheye holds too little sky to constrain T; 360 is a full sphere",
        projections=FISHEYE,
    ),
    _o(
        "center",
        "--center",
        "pair",
        "Image-circle center in pixels (OpenCV: the top-left pixel's center is 0, 0); detected when not given",
        unit="px",
        lo=-1e6,
        hi=1e6,
        metavar=("X", "Y"),
        label="Center",
        why="any finite pixel position; the estimator refuses a center far outside the image",
        projections=FISHEYE,
    ),
    _o(
        "radius",
        "--radius",
        "float",
        "Image radius of the field-of-view edge in pixels; detected when not given",
        lo=1.0,
        hi=1e6,
        unit="px",
        soft=(16.0, 8192.0),
        why="at least one pixel",
        projections=FISHEYE,
    ),
    _o(
        "north_offset_deg",
        "--north-offset",
        "float",
        "North is rotated this many degrees clockwise on screen from image-up",
        default=0.0,
        lo=-360.0,
        hi=360.0,
        soft=(-180.0, 180.0),
        unit="deg",
        label="North Offset",
        why="one full turn either way covers every orientation",
    ),
    _o(
        "mirror",
        "--mirror",
        "bool",
        "East is image-right (default: east image-left, the sky seen from below)",
        default=False,
    ),
    _o(
        "sensor_width_mm",
        "--sensor-width",
        "float",
        "Sensor width in millimeters of a perspective photo (--projection perspective; 36 is full frame)",
        default=36.0,
        lo=1.0,
        hi=200.0,
        soft=(4.0, 60.0),
        unit="mm",
        label="Sensor Width",
        why="phone sensors to large-format backs",
        projections=("perspective",),
        tooltip="Sensor width of a perspective photo in millimeters (36 mm is full frame)",
    ),
    _o(
        "tilt_deg",
        "--tilt",
        "float",
        "Angle of a perspective photo's optical axis above the horizon (--projection perspective)",
        lo=-90.0,
        hi=90.0,
        unit="deg",
        label="Tilt",
        why="straight down to straight up",
        projections=("perspective",),
        tooltip="Angle of a perspective photo's optical axis above the horizon, in degrees",
    ),
    _o(
        "roll_deg",
        "--roll",
        "float",
        "Roll of a perspective photo: the camera turned clockwise about its "
        "optical axis as the photographer sees it (--projection perspective)",
        default=0.0,
        lo=-180.0,
        hi=180.0,
        unit="deg",
        label="Roll",
        why="half a turn either way covers every roll",
        projections=("perspective",),
        tooltip="Roll of a perspective photo in degrees: the camera turned clockwise about its optical axis as "
        "the photographer sees it",
    ),
    # --- sun ---------------------------------------------------------------
    _o(
        "sun_pixel",
        "--sun-pixel",
        "pair",
        "Sun position in the sky photo in pixels (OpenCV convention)",
        unit="px",
        lo=-1e6,
        hi=1e6,
        metavar=("X", "Y"),
        label="Sun Pixel",
    ),
    _o(
        "sun_zenith_deg",
        "--sun-zenith",
        "float",
        "Sun zenith angle (0 overhead, 90 on the horizon)",
        lo=0.0,
        hi=180.0,
        soft=(0.0, 90.0),
        unit="deg",
        label="Sun Zenith",
        why="any direction; a sun below the horizon (over 90) is refused by the estimator (exit 3)",
    ),
    _o(
        "sun_azimuth_deg",
        "--sun-azimuth",
        "float",
        "Sun azimuth from north towards east",
        lo=-360.0,
        hi=360.0,
        soft=(0.0, 360.0),
        unit="deg",
        label="Sun Azimuth",
        why="one full turn either way",
    ),
    _o(
        "latitude",
        "--lat",
        "float",
        "Latitude of the sky camera, north positive",
        lo=-90.0,
        hi=90.0,
        unit="deg",
        label="Latitude",
    ),
    _o(
        "longitude",
        "--lon",
        "float",
        "Longitude of the sky camera, east positive",
        lo=-180.0,
        hi=180.0,
        unit="deg",
        label="Longitude",
    ),
    _o(
        "time",
        "--time",
        "time",
        "Date and time of the sky photo, ISO 8601 with its UTC offset, e.g. 2017-05-20T08:00:00-07:00",
        metavar="ISO8601",
        why="offsets within -14:00..+14:00, the world's time zones",
        commands=frozenset({"estimate", "batch"}),
    ),  # the sidebar composes it from Date, Time and UTC Offset
    _o(
        "elevation_m",
        "--elevation",
        "float",
        "Elevation of the sky camera above sea level (for the solar position's refraction)",
        default=0.0,
        lo=HEIGHT_MIN_M,
        hi=HEIGHT_MAX_M,
        soft=(0.0, 4000.0),
        unit="m",
        prop="site_elevation_m",
        label="Site Elevation",
        why="the Dead Sea shore (-430 m) to Everest (8849 m)",
    ),
    # --- decoding ----------------------------------------------------------
    _o(
        "gamma",
        "--gamma",
        "float",
        "Decode 8/16-bit images as code**gamma instead of with the sRGB curve",
        lo=0.1,
        hi=5.0,
        soft=(1.0, 3.0),
        label="Gamma",
        why="every display gamma in use lies well inside",
    ),
    _o(
        "linear",
        "--linear",
        "bool",
        "8/16-bit images are already linear (no decoding curve)",
        default=False,
        commands=frozenset({"estimate", "estimate-sequence", "batch"}),
    ),  # the sidebar's Decode menu (sRGB / Gamma / Linear)
    _o(
        "colourspace",
        "--colourspace --colorspace",
        "str",
        "RGB primaries of the photo, for luminance (a colour-science colorspace name such as sRGB or ACEScg)",
        default="sRGB",
        label="Color Space",
    ),
    _o(
        "max_pixels",
        "--max-pixels",
        "int",
        "Refuse images larger than this many pixels (the header is read first, before any memory is allocated)",
        default=MAX_PIXELS_DEFAULT,
        lo=MAX_PIXELS_MIN,
        hi=MAX_PIXELS_MAX,
        commands=IMAGES,
        why="about 12 bytes of float32 RGB per pixel: the default 100 Mpx needs about 1.2 GB",
        tooltip="Largest photo, in pixels (width times height), an estimate decodes",
    ),
    # --- photo input: brackets, camera response, RAW, vignetting -------------
    _o(
        "exposures",
        "--exposures",
        "floats",
        "Exposure times in seconds of the bracketed photos, one per photo in "
        "the order given; read from EXIF, or estimated from the overlap of unclipped pixels, when not given",
        lo=1e-6,
        hi=3600.0,
        metavar="SECONDS",
        commands=frozenset({"estimate", "calibrate-response"}),
        label="Exposure Times",
        why="1/1000000 s to an hour covers every camera shutter",
    ),
    _o(
        "save_hdr",
        "--save-hdr",
        "path",
        "Write the linear HDR merged from the bracketed photos to this OpenEXR file",
        metavar="EXR",
        commands=frozenset({"estimate"}),
        label="Save HDR",
    ),
    _o(
        "response",
        "--response",
        "path",
        "Camera response JSON from kasumi calibrate-response: linearizes 8-bit "
        "photos of that camera instead of the sRGB curve",
        metavar="JSON",
        commands=frozenset({"estimate"}),
        label="Camera Response",
    ),
    _o(
        "vignetting",
        "--vignetting",
        "floats",
        "Radial vignetting polynomial k1 [k2 [k3]]: the gain "
        "1 + k1 r^2 + k2 r^4 + k3 r^6 (r = 1 at a fisheye's image radius, at the half-diagonal of other photos) "
        "is divided out",
        lo=-10.0,
        hi=10.0,
        metavar="K",
        commands=frozenset({"estimate"}),
        label="Vignetting",
        why="the gain must stay positive inside the image circle; the decoder refuses coefficients where it does not",
    ),
    _o(
        "lens",
        "--lens",
        "str",
        'Lens name in the lensfun database (maker and model, e.g. "Canon EF 8-15mm f/4L '
        'Fisheye USM"): its vignetting profile is divided out (the photo as the camera framed it, uncropped)',
        metavar="NAME",
        commands=frozenset({"estimate"}),
        label="Lens Profile",
    ),
    _o(
        "focal_length_mm",
        "--focal-length",
        "float",
        "Focal length of the lens in millimeters, for --projection "
        "perspective and the --lens profile (default: from EXIF)",
        lo=0.5,
        hi=5000.0,
        soft=(4.0, 50.0),
        metavar="MM",
        commands=frozenset({"estimate"}),
        label="Focal Length",
        why="every lens from phone fisheyes to long telephotos",
        projections=("perspective",),
        tooltip="Focal length of the lens that took the perspective photo, in millimeters",
    ),
    _o(
        "aperture",
        "--aperture",
        "float",
        "F-number for the lens profile (default: from EXIF, else wide open)",
        lo=0.5,
        hi=64.0,
        soft=(1.0, 22.0),
        metavar="F",
        commands=frozenset({"estimate"}),
        label="Aperture",
        why="every f-number lensfun profiles",
    ),
    # --- estimation --------------------------------------------------------
    _o(
        "samples",
        "--samples",
        "int",
        "Sample points on the sky dome",
        default=2000,
        lo=80,
        hi=20000,
        soft=(150, 2400),
        label="Samples",
        why="acceptance needs 60 clear samples: from 80 a perfect sky passes even with the widest aureole "
        "(30 degrees around a clipped sun) left out; 20000 is past any gain",
    ),
    _o("seed", "--seed", "int", "Random seed of the sampling and RANSAC", default=0, lo=0, hi=2**31 - 1, label="Seed"),
    _o(
        "sky_model",
        "--sky-model",
        "choice",
        "Sky model T is fitted to: preetham (the paper's, Preetham 1999), hosek-wilkie (Hosek-Wilkie 2012, "
        "as Blender's Hosek/Wilkie sky; T 1-10), or auto (fit both, keep the one whose residuals explain the "
        "sky better)",
        default="preetham",
        choices=("preetham", "hosek-wilkie", "auto"),
        label="Sky Model",
        tooltip="Sky model T is fitted to: Preetham 1999 (the paper's), Hosek-Wilkie 2012 (Blender's Hosek/Wilkie "
        "sky, T 1-10), or both, keeping the better fit",
    ),
    _o(
        "ground_albedo",
        "--ground-albedo",
        "float",
        "Ground albedo of the Hosek-Wilkie sky (Blender's default 0.3)",
        default=0.3,
        lo=0.0,
        hi=1.0,
        label="Ground Albedo",
        why="the authors' data spans albedo 0 to 1",
    ),
    # --- atmosphere and compositing ----------------------------------------
    _o(
        "turbidity",
        "--turbidity",
        "float",
        "Atmospheric turbidity T (2 clear, 7 light haze, 20 haze)",
        default=3.0,
        lo=TURBIDITY_MIN,
        hi=TURBIDITY_MAX,
        commands=frozenset({"composite", "attenuation", "batch", "sidebar"}),
        label="Turbidity",
        why="the range of the Preetham model and of the paper's Eqs. 5-6",
    ),
    _o(
        "height_m",
        "--height",
        "float",
        "Observer height h0 above sea level in meters",
        default=0.0,
        lo=HEIGHT_MIN_M,
        hi=HEIGHT_MAX_M,
        soft=(0.0, 3000.0),
        unit="m",
        label="Observer Height",
        commands=frozenset({"composite", "attenuation", "batch", "sidebar"}),
        why="the Dead Sea shore to Everest; the attenuation is tested against the reference integral over it",
    ),
    _o(
        "camera",
        "--camera",
        "str",
        "Camera spectral sensitivities: a shipped or colour-science camera name, or a CSV file wavelength_nm,r,g,b",
        default="Canon EOS 5D",
        metavar="NAME|CSV",
        commands=frozenset({"composite", "attenuation", "batch", "sidebar"}),
        label="Camera Sensitivity",
    ),
    _o(
        "airlight_from",
        "--airlight-from",
        "choice",
        "Where the airlight color comes from (Eq. 4): clear-sky pixels "
        "of the background photo, the fisheye sky photo, or a constant color",
        default="background",
        choices=("background", "sky", "color"),
        commands=COMPOSITE,
        label="Airlight",
    ),
    _o(
        "airlight_color",
        "--airlight-color",
        "rgb",
        "Constant linear RGB airlight for --airlight-from color",
        lo=0.0,
        hi=1e6,
        metavar=("R", "G", "B"),
        commands=COMPOSITE,
        label="Airlight Color",
        why="non-negative linear radiance, far below float32's limit so Eq. 2 cannot overflow",
        tooltip="Constant linear RGB airlight, used when Airlight is Color",
    ),
    _o(
        "match_lighting",
        "--match-lighting",
        "bool",
        "Light the scene with the estimated sun and sky before "
        "rendering (the sidebar's Match the Lighting: a Sun lamp along the sun with the strength and color the "
        "atmosphere at T transmits, a Preetham sky at T or the HDRI world kept)",
        default=False,
        commands=frozenset({"batch"}),
    ),
    # --- frames (addon/batch.py; the farm bundle takes the same option) -------------------------------
    _o(
        "frames",
        "--frames",
        "frames",
        "Frame or range A-B to render (default: the scene's current frame)",
        lo=-MAX_FRAME,
        hi=MAX_FRAME,
        metavar="A-B",
        commands=frozenset({"batch"}),
        label="Frames",
        why="Blender's frames (its MAXFRAME is 1048574): a frame past it would be rendered as another",
    ),
    # --- sky sequences (kasumi estimate-sequence, batch --sky PATTERN, Estimate Sky Sequence) ---------
    _o(
        "map_by",
        "--map-by",
        "choice",
        "How the photos of a sky sequence map to render frames: in order from "
        "--start-frame (a sky_####.jpg pattern keeps its numbers' spacing), or by each photo's time (EXIF "
        "DateTimeOriginal, else a time in its name) from --start-time at the frame rate",
        default="order",
        choices=("order", "time"),
        commands=SEQUENCE,
        prop="sequence_map_by",
        label="Map Photos By",
        tooltip="How the photos map to frames: in order from the start frame, or by each photo's time (EXIF, else "
        "its file name) at the scene's frame rate",
    ),
    _o(
        "start_frame",
        "--start-frame",
        "int",
        "Render frame of the sequence's first photo (with --map-by time: of --start-time)",
        default=1,
        lo=-MAX_FRAME,
        hi=MAX_FRAME,
        soft=(0, 10000),
        commands=SEQUENCE,
        prop="sequence_start_frame",
        label="Start Frame",
        why="Blender's frames (its MAXFRAME is 1048574)",
        tooltip="Render frame of the sequence's first photo (By Time: the frame of the start time)",
    ),
    _o(
        "fps",
        "--fps",
        "float",
        "Render frames per second for --map-by time (the batch script and the sidebar use the scene's frame rate)",
        default=24.0,
        lo=1e-6,
        hi=1000.0,
        commands=frozenset({"estimate-sequence"}),
        metavar="FPS",
        label="Frame Rate",
        why="from a frame every 11.6 days (1e6 s: real time compressed) to 1000 frames a second",
    ),
    _o(
        "start_time",
        "--start-time",
        "time",
        "Time at --start-frame for --map-by time, ISO 8601 with its UTC offset (default: the first photo's time)",
        metavar="ISO8601",
        commands=frozenset({"estimate-sequence", "batch"}),
        why="offsets within -14:00..+14:00, the world's time zones",
    ),
    _o(
        "utc_offset_h",
        "--utc-offset",
        "float",
        "UTC offset in hours of the clock that stamped the photos of a "
        "sequence (EXIF and file-name times carry none); needed for the sun from --lat/--lon",
        lo=-14.0,
        hi=14.0,
        metavar="HOURS",
        commands=frozenset({"estimate-sequence", "batch"}),
        label="Photos' UTC Offset",
        why="the world's time zones",
    ),
    _o(
        "smoothing",
        "--smoothing",
        "float",
        "Half-width in photos of the smoothing of T over a sequence (a "
        "cubic smoothing spline weighted by each photo's 1-sigma)",
        default=3.0,
        lo=0.1,
        hi=1000.0,
        soft=(0.5, 20.0),
        commands=SEQUENCE,
        prop="sequence_smoothing",
        label="Smoothing",
        why="from almost none to almost a straight line through the whole sequence",
    ),
    _o(
        "outlier_sigma",
        "--outlier-sigma",
        "float",
        "A photo whose T lies more than this many predictive sigmas "
        "from what the other photos of the sequence predict is an outlier, bridged by the curve",
        default=3.5,
        lo=1.5,
        hi=100.0,
        soft=(2.5, 10.0),
        commands=SEQUENCE,
        prop="sequence_outlier_sigma",
        label="Outlier Threshold",
        why="below 1.5 clean photos become outliers; at 100 none does",
    ),
)
"""Every user-facing option, in the order the interfaces list them."""

GROUPS = {
    "sky photo geometry": (
        "sky_from",
        "projection",
        "fov_deg",
        "center",
        "radius",
        "north_offset_deg",
        "mirror",
        "sensor_width_mm",
        "tilt_deg",
        "roll_deg",
    ),
    "sun": ("sun_pixel", "sun_zenith_deg", "sun_azimuth_deg", "latitude", "longitude", "time", "elevation_m"),
    "decoding": ("gamma", "linear", "colourspace", "max_pixels"),
    "photo input": ("exposures", "save_hdr", "response", "vignetting", "lens", "focal_length_mm", "aperture"),
    "estimation": ("samples", "seed", "sky_model", "ground_albedo"),
    "atmosphere and compositing": ("turbidity", "height_m", "camera", "airlight_from", "airlight_color"),
    "lighting": ("match_lighting",),
    "frames": ("frames",),
    "sky sequence": ("map_by", "start_frame", "fps", "start_time", "utc_offset_h", "smoothing", "outlier_sigma"),
}
"""Headings of the command-line help, in order."""

OPTIONS = tuple(dataclasses.replace(o, group=next(g for g, keys in GROUPS.items() if o.key in keys)) for o in OPTIONS)

_BY_KEY = {o.key: o for o in OPTIONS}


def option(key: str) -> Option:
    """The option with this key."""
    return _BY_KEY[key]


def options_for(command: str) -> tuple[Option, ...]:
    """The options one command takes, in schema order."""
    if command not in COMMANDS:
        raise ValueError(f"unknown command {command!r}")
    return tuple(o for o in OPTIONS if command in o.commands)


# ------------------------------------------------------------------ parsing
def _fmt(x: float) -> str:
    return f"{x:g}"


def _range_text(opt: Option) -> str:
    assert opt.lo is not None and opt.hi is not None  # every numeric option has both ends (test_options)
    unit = UNIT_WORDS.get(opt.unit, opt.unit or "")
    return f"[{_fmt(opt.lo)}, {_fmt(opt.hi)}]" + (f" {unit}" if unit else "")


def _number(opt: Option, value: Any) -> float:
    """One finite number within the option's range (bools refused)."""
    if isinstance(value, bool):
        raise KasumiInputError(f"{opt.flag} {value!r} is not a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise KasumiInputError(f"{opt.flag} {value!r} is not a number") from None
    if not math.isfinite(x) or (opt.lo is not None and x < opt.lo) or (opt.hi is not None and x > opt.hi):
        raise KasumiInputError(f"{opt.flag} {value}: expected a value in {_range_text(opt)}")
    return x


def _integer(opt: Option, value: Any) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    try:
        n = int(str(value).strip()) if not isinstance(value, int) or isinstance(value, bool) else value
    except ValueError:
        raise KasumiInputError(f"{opt.flag} {value!r} is not a whole number") from None
    if isinstance(value, bool) or (opt.lo is not None and n < opt.lo) or (opt.hi is not None and n > opt.hi):
        raise KasumiInputError(f"{opt.flag} {value}: expected a whole number in {_range_text(opt)}")
    return n


def _numbers(opt: Option, value: Any, count: int | None) -> tuple[float, ...]:
    try:
        items = list(value)
    except TypeError:
        items = [value]
    if count is not None and len(items) != count:
        raise KasumiInputError(f"{opt.flag} needs {count} numbers, got {len(items)}")
    if not items:
        raise KasumiInputError(f"{opt.flag} needs at least one number")
    return tuple(_number(opt, v) for v in items)


def _choice(opt: Option, value: object) -> str:
    text = str(value)
    if text not in opt.choices:
        raise KasumiInputError(f"{opt.flag} {text!r}: use one of {', '.join(opt.choices)}")
    return text


def _string(opt: Option, value: object) -> str:
    text = str(value)
    if not text.strip() or "\x00" in text:
        raise KasumiInputError(f"{opt.flag}: expected a non-empty name")
    return text


def _time(opt: Option, value: object) -> str:
    parse_iso_time(str(value), flag=opt.flag)
    return str(value).strip()


_FRAMES_RE = re.compile(r"\s*([-+]?\d+)\s*(?:-\s*([-+]?\d+)\s*)?")


def check_frame(opt: Option, frame: object) -> int:
    """One frame number within Blender's frames (``opt.lo`` .. ``opt.hi``), or KasumiInputError naming the flag."""
    if isinstance(frame, bool) or not isinstance(frame, int):
        raise KasumiInputError(f"{opt.flag} {frame!r}: expected a whole frame number")
    assert opt.lo is not None and opt.hi is not None  # a frame option has both ends (test_edges_frames)
    if not opt.lo <= frame <= opt.hi:
        raise KasumiInputError(
            f"{opt.flag}: frame {frame} is outside Blender's frames ({int(opt.lo)} .. {int(opt.hi)}); "
            "Blender would render another frame under its name"
        )
    return frame


def _frames(opt: Option, value: object) -> range:
    """A frame (``12``) or an inclusive range (``1-4``, ``-5--1``) as a lazy ``range``: never a list of frames."""
    if isinstance(value, range):
        if value.step != 1 or not len(value):
            raise KasumiInputError(f"{opt.flag}: expected a non-empty range of consecutive frames")
        check_frame(opt, value.start), check_frame(opt, value[-1])
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return range(check_frame(opt, value), value + 1)
    text = str(value)
    m = _FRAMES_RE.fullmatch(text) if len(text) <= 64 else None
    if not m:
        raise KasumiInputError(f"{opt.flag} {text[:40]!r}: use a frame number or a range A-B, e.g. 1-250")
    a = check_frame(opt, int(m.group(1)))
    b = check_frame(opt, int(m.group(2))) if m.group(2) is not None else a
    if b < a:
        raise KasumiInputError(f"{opt.flag} {text.strip()}: the range ends before it starts")
    return range(a, b + 1)


def parse_frames(text: object, current: int | None = None, key: str = "frames") -> range:
    """``"12"`` -> range(12, 13); ``"1-4"`` -> range(1, 5); None -> the current frame, all checked.

    >>> parse_frames("1-1048574")[-1]
    1048574
    >>> parse_frames("2000000")
    Traceback (most recent call last):
    ...
    core.errors.KasumiInputError: --frames: frame 2000000 is outside Blender's frames (-1048574 .. 1048574); \
Blender would render another frame under its name
    """
    opt = option(key)
    if text is None or (isinstance(text, str) and not text.strip()):
        if current is None:
            raise KasumiInputError(f"{opt.flag}: give a frame or a range A-B")
        text = int(current)
    return _frames(opt, text)


def _boolean(opt: Option, value: object) -> bool:
    if not isinstance(value, bool):
        raise KasumiInputError(f"{opt.flag} takes no value")
    return value


_CHECKS: dict[str, Callable[[Option, Any], Any]] = {
    "float": _number,
    "int": _integer,
    "bool": _boolean,
    "choice": _choice,
    "str": _string,
    "path": _string,
    "time": _time,
    "pair": lambda o, v: _numbers(o, v, 2),
    "rgb": lambda o, v: _numbers(o, v, 3),
    "floats": lambda o, v: _numbers(o, v, None),
    "frames": _frames,
}
"""kind -> checker(option, value) returning the normalised value."""


def check_value(opt: Option, value: Any) -> Any:
    """The value, normalised, or KasumiInputError naming ``opt.flag``; None passes (not given)."""
    if value is None:
        return None
    return _CHECKS[opt.kind](opt, value)


def parse_value(opt: Option, text: str) -> Any:
    """Parse one command-line word of ``opt`` (for numbers, one of several)."""
    if opt.kind in ("float", "pair", "rgb", "floats"):
        return _number(opt, text)
    return check_value(opt, text)


def check_projection(given: Mapping[str, Any]) -> None:
    """Refuse an option given for a projection it does not apply to, naming the projection it needs.

    ``given`` maps schema keys to the values given (None: not given), e.g. an
    argparse namespace's ``vars``. ``--focal-length`` also serves the ``--lens``
    profile, so it is refused only without ``--lens``.

    >>> check_projection({"projection": "equidistant", "tilt_deg": 20.0})
    Traceback (most recent call last):
    ...
    core.errors.KasumiInputError: --tilt is for --projection perspective; the sky photo's projection is equidistant
    """
    projection = given.get("projection") or option("projection").default
    for opt in OPTIONS:
        value = given.get(opt.key)
        if not opt.projections or value is None or value is False or projection in opt.projections:
            continue
        if opt.key == "focal_length_mm" and given.get("lens"):
            continue
        need = "a fisheye --projection (" + ", ".join(FISHEYE) + ")" if opt.projections == FISHEYE else None
        need = need or " or ".join(f"--projection {p}" for p in opt.projections)
        raise KasumiInputError(f"{opt.flag} is for {need}; the sky photo's projection is {projection}")


# --------------------------------------------------------------------- time
TIME_HELP = (
    "write it as ISO 8601 with a UTC offset, e.g. '2017-05-20T08:00:00-07:00' "
    "(local time at UTC-7) or '2017-05-20T15:00:00Z' (UTC)"
)
"""How to write a time, the end of every message that refuses one."""


def read_iso_time(text: str) -> _dt.datetime:
    """Parse ISO 8601 date-time text that carries a UTC offset or ``Z``.

    Accepts ``T`` or a space between date and time, fractional seconds and
    offsets ``+HH:MM``, ``+HHMM``, ``+HH`` or ``Z``.

    Raises
    ------
    KasumiInputError
        When the text is not a date-time or has no UTC offset: a photo's
        local clock time is ambiguous (time zone, daylight saving), so it is
        never guessed.

    Examples
    --------
    >>> read_iso_time("2003-10-17T12:30:30-07:00").isoformat()
    '2003-10-17T12:30:30-07:00'
    >>> read_iso_time("2017-05-20 15:00Z").utcoffset()
    datetime.timedelta(0)
    """
    if not isinstance(text, str):
        raise KasumiInputError(f"time {text!r} is not text; {TIME_HELP}")
    s = text.strip()
    if s[-1:] in ("z", "Z"):
        s = s[:-1] + "+00:00"
    # Python 3.11 accepts "+HH" and "+HHMM" only in some positions; normalise.
    m = re.fullmatch(r"(.*[T ]\d{2}(?::?\d{2}(?::?\d{2}(?:[.,]\d+)?)?)?)\s*([+-])(\d{2}):?(\d{2})?", s)
    if m:
        s = f"{m.group(1).replace(',', '.')}{m.group(2)}{m.group(3)}:{m.group(4) or '00'}"
    try:
        when = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise KasumiInputError(f"cannot read time {text!r}; {TIME_HELP}") from None
    offset = when.utcoffset()
    if when.tzinfo is None or offset is None:
        raise KasumiInputError(
            f"time {text!r} has no UTC offset, so the sun position would depend on a guessed time zone; "
            f"add the offset of the clock that took the photo: {TIME_HELP}"
        )
    if abs(offset) > _dt.timedelta(hours=14):
        raise KasumiInputError(f"time {text!r}: a UTC offset beyond -14:00..+14:00 is no time zone; {TIME_HELP}")
    return when


def parse_iso_time(text: str, flag: str = "--time") -> _dt.datetime:
    """An aware datetime from ISO 8601 with a UTC offset, the one parser of every interface.

    :func:`read_iso_time` with the option's flag in the message.

    >>> parse_iso_time("2026-05-01 10:30+09:00").isoformat()
    '2026-05-01T10:30:00+09:00'
    """
    try:
        return read_iso_time(text)
    except KasumiInputError as exc:
        raise KasumiInputError(f"{flag}: {exc}") from None


def compose_iso_time(date: str, time: str, utc_offset_h: float) -> str:
    """``YYYY-MM-DDTHH:MM:SS+HH:MM`` from a date, a local time and an offset in hours, validated.

    >>> compose_iso_time("2026-05-01", "10:30", 9.0)
    '2026-05-01T10:30:00+09:00'
    """
    t = str(time).strip()
    if t.count(":") == 1:
        t += ":00"
    minutes = int(round(abs(float(utc_offset_h)) * 60))
    sign = "+" if utc_offset_h >= 0 else "-"
    text = f"{str(date).strip()}T{t}{sign}{minutes // 60:02d}:{minutes % 60:02d}"
    parse_iso_time(text)
    return text


# ----------------------------------------------------------------- argparse
class _SchemaType:
    """argparse ``type=`` that checks one word against the schema.

    Its message names the flag already; :func:`argparse_message` drops
    argparse's own "argument --flag:" prefix before it."""

    def __init__(self, opt: Option):
        self.opt = opt
        self.__name__ = opt.kind  # argparse's "invalid <name> value" fallback

    def __call__(self, text: str) -> Any:
        try:
            return parse_value(self.opt, text)
        except KasumiInputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None


_NARGS = {"pair": 2, "rgb": 3, "floats": "+"}


def _help(opt: Option, command: str, default_text: str | None = None) -> str:
    text = opt.help
    if opt.lo is not None and opt.kind in ("float", "int"):
        text += f"; {_range_text(opt)}"
    if opt.kind == "frames" and opt.lo is not None and opt.hi is not None:
        text += f"; frames {int(opt.lo)} .. {int(opt.hi)}"
    if default_text:
        text += f" (default: {default_text})"
    elif opt.default not in (None, False) and command != "batch":
        text += f" (default {opt.default})"
    return text


def _argument_kwargs(opt: Option, command: str) -> dict[str, Any]:
    kw: dict[str, Any] = {"dest": opt.key, "help": _help(opt, command), "default": None}
    if opt.kind == "bool":
        kw.update(action="store_true", default=False if command != "batch" else None)
        return kw
    kw["type"] = _SchemaType(opt)
    if opt.kind == "choice":
        kw["choices"] = opt.choices
    if opt.kind in _NARGS:
        kw["nargs"] = _NARGS[opt.kind]
    if opt.metavar is not None:
        kw["metavar"] = opt.metavar
    elif opt.kind in ("float", "int"):
        kw["metavar"] = {"deg": "DEG", "m": "M", "px": "PX"}.get(opt.unit or "", "N" if opt.kind == "int" else "X")
    elif opt.kind != "choice":  # a choice shows its words
        kw["metavar"] = opt.flag.lstrip("-").upper()
    return kw


def check_parsed(namespace: argparse.Namespace) -> None:
    """Refuse what argparse lets through without calling the schema's type: ``--fov=--`` gives ``[]``.

    (argparse drops a ``--`` word from an option's values, so a one-value option gets an empty list.)
    """
    for opt in OPTIONS:
        value = getattr(namespace, opt.key, None)
        if isinstance(value, list) and not value and opt.kind != "bool":
            raise KasumiInputError(f"{opt.flag}: give a value (a '--' is not one)")


def argparse_message(message: str) -> str:
    """argparse's error text without its "argument --flag: " prefix when the rest names the flag.

    >>> argparse_message("argument --fov: --fov 0: expected a value in [10, 360] degrees")
    '--fov 0: expected a value in [10, 360] degrees'
    """
    m = re.match(r"argument (\S+): (.*)$", message, re.S)
    if m and any(m.group(2).startswith(f) for f in m.group(1).split("/")):
        return m.group(2)
    return message


NEGATIVE_WORD = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$|^-\d+\s*-\s*[-+]?\d+$", re.I)
"""Words starting with '-' that are values, not flags: argparse's own test knows only ``-5`` and ``-.5``, so
``--center -1e-05 3`` and ``--frames -5--1`` were "expected 2 arguments" and ``--fov -inf`` was not the
schema's range message."""


def add_arguments(
    parser: argparse.ArgumentParser,
    command: str,
    *,
    skip: Collection[str] = (),
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> None:
    """Add every option of ``command`` to an argparse parser, under the :data:`GROUPS` headings.

    Defaults are None (False for flags; None for batch flags too), so a
    caller can tell a given option from a default; :func:`option` gives the
    default. ``overrides`` maps a key to extra ``add_argument`` keywords
    (``required``, ``nargs``, ``help``).
    """
    parser._negative_number_matcher = NEGATIVE_WORD  # (argparse's attribute; 3.11 to 3.13)
    groups: dict[str, argparse._ArgumentGroup] = {}
    for opt in options_for(command):
        if opt.key in skip:
            continue
        if opt.group not in groups:
            groups[opt.group] = parser.add_argument_group(opt.group)
        extra = dict((overrides or {}).get(opt.key, {}))
        kw = _argument_kwargs(opt, command)
        if "default_text" in extra:
            kw["help"] = _help(opt, command, extra.pop("default_text"))
        kw.update(extra)
        groups[opt.group].add_argument(*opt.flags, **kw)


# ------------------------------------------------------------------ Blender
_SUBTYPES = {"rgb": "COLOR"}


TOOLTIP_MAX = 160
"""The longest sidebar tooltip (characters): one sentence that fits a tooltip without wrapping twice."""


def sidebar_tooltip(opt: Option) -> str:
    """The sidebar's tooltip of ``opt``: its ``tooltip``, else its ``help``.

    >>> "--" in sidebar_tooltip(option("projection")), "--" in option("projection").help
    (False, True)
    """
    return opt.tooltip or opt.help


def blender_property_kwargs(key: str) -> dict[str, Any]:
    """Keyword arguments for a ``bpy.props`` property of ``key``: name, tooltip, default, limits.

    Pure data (no bpy); the add-on adds ``update=`` and the property type.

    >>> blender_property_kwargs("fov_deg")["max"]
    360.0
    """
    opt = option(key)
    kw: dict[str, Any] = {"name": opt.label or opt.key.replace("_", " ").title(), "description": sidebar_tooltip(opt)}
    if opt.default is not None and opt.kind not in ("pair", "rgb", "str", "choice", "time"):
        kw["default"] = opt.default
    if opt.kind in ("float", "int", "pair", "rgb", "frames") and opt.lo is not None and opt.hi is not None:
        cast = int if opt.kind in ("int", "frames") else float
        kw["min"], kw["max"] = cast(opt.lo), cast(opt.hi)
        if opt.soft:
            kw["soft_min"], kw["soft_max"] = cast(opt.soft[0]), cast(opt.soft[1])
    if opt.kind in _SUBTYPES:
        kw["subtype"] = _SUBTYPES[opt.kind]
    return kw
