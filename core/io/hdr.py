"""
Exposure brackets and camera response curves
============================================

Several photos of one sky at different exposures (a bracket) are merged into
one radiometrically linear HDR sky before the turbidity is estimated, and a
camera's response curve, recovered once from a bracket, linearizes its later
single 8-bit photos.

- :func:`read_bracket`: decode a bracket at the resolution the estimate
  needs (:data:`WORK_SIDE`; JPEGs are decoded reduced by libjpeg's DCT scaling,
  1/2, 1/4 or 1/8, so five 2048x2048 JPEGs cost less than one full decode).
- :func:`exposure_times`: ``--exposures``, else EXIF (``t * ISO / N**2``),
  else estimated from the overlap of unclipped pixels (:func:`estimate_times`).
- :func:`calibrate_response`: OpenCV's Debevec calibration
  (``cv2.createCalibrateDebevec``) on pixels chosen to span the bracket's
  radiance range; :func:`save_response` / :func:`load_response` (JSON,
  written atomically).
- :func:`merge_bracket`: the Debevec-Malik weighted average of
  ``f^-1(z) / t`` with a hat weight that is zero for clipped and near-black
  codes (OpenCV's MergeDebevec gives them weight 1, which biases a sky whose
  long exposures are clipped), pixels clipped even in the shortest exposure
  marked saturated (the sun).
- :func:`load_bracket`: all of it -> :class:`core.io.images.SkyImage`.

References
----------
- P. E. Debevec, J. Malik, "Recovering High Dynamic Range Radiance Maps from
  Photographs", SIGGRAPH 1997.
- OpenCV 4.x ``photo`` module: ``CalibrateDebevec``, ``MergeDebevec``.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import KasumiInputError
from .colour import INTEGER_BITS, max_channel
from .images import SATURATION_FRACTION, Decoded

if TYPE_CHECKING:
    from .exif import ExifTags
    from .images import SkyImage

PathArg = str | os.PathLike[str]
F32 = NDArray[np.float32]
Codes = NDArray[np.unsignedinteger[Any]]
"""A photo's integer codes (h, w, 3) uint8/uint16, RGB."""

__all__ = [
    "RESPONSE_FORMAT",
    "WORK_SIDE",
    "Bracket",
    "calibrate_response",
    "decode_curve",
    "estimate_times",
    "exposure_times",
    "load_bracket",
    "load_response",
    "merge_bracket",
    "read_bracket",
    "save_response",
]

WORK_SIDE = 512
"""A bracket is decoded reduced (by 2, 4 or 8) while its shorter side stays at least this many
pixels: the estimator box-averages a few thousand sample points, so a 512-pixel sky measures as a
2048-pixel one does (tests/test_hdr_brackets.py: T 4.0010 at 512, 3.9988 at 1024 against 4.0000;
five 2048x2048 JPEGs merge in about 85 ms at 512 against about 300 ms at 1024)."""

LOW_CODE = 3 / 255
"""Codes at or below this fraction of full scale carry no usable signal (weight 0 in the merge)."""

HIGH_CODE = SATURATION_FRACTION
"""Codes at or above this fraction are clipped: :data:`core.io.images.SATURATION_FRACTION`."""

OVERLAP_RANGE = (16 / 255, 0.92)
"""Codes trusted when two exposures' ratio is estimated from their overlap (clear of the noise floor
and of the shoulder where the response flattens)."""

MIN_OVERLAP = 50
"""Fewest pixels unclipped in both of two neighboring exposures to estimate their ratio."""

RESPONSE_FORMAT = "kasumi-camera-response"
"""The ``format`` field of a response JSON."""

CALIBRATION_MAX_PIXELS = 300_000
"""The polynomial response is fitted on at most about this many pixels per photo (a regular subsample)."""

CALIBRATION_PIXELS = 24 * 24
"""Pixels OpenCV's Debevec calibration (``method="debevec"``) is solved on, spread evenly over the
bracket's log radiance."""


@dataclass
class Bracket:
    """Integer codes of a bracket, decoded at one (reduced) resolution.

    Attributes
    ----------
    codes : list of ndarray (h, w, 3) uint8/uint16, RGB
    paths : list of str
    bits : int
    full_size : (W, H)
        Size of the photos as stored.
    scale : float
        ``full width / decoded width`` (1 when decoded at full size).
    exif : list of dict
    """

    codes: list[Codes]
    paths: list[str]
    bits: int
    full_size: tuple[int, int]
    scale: float = 1.0
    exif: list[ExifTags] = field(default_factory=list)

    @property
    def full(self) -> int:
        return int(2**self.bits) - 1


def _reduction(width: int, height: int, work_side: int | None) -> int:
    if not work_side:
        return 1
    f = 1
    while f < 8 and min(width, height) // (2 * f) >= work_side:
        f *= 2
    return f


def read_bracket(
    paths: Iterable[PathArg], *, work_side: int | None = WORK_SIDE, max_pixels: int | None = None
) -> Bracket:
    """Decode the photos of a bracket (same size, 8 or 16 bit) as RGB codes.

    ``work_side`` None decodes at full size (for ``--save-hdr``).

    Raises
    ------
    KasumiInputError
        Fewer than two photos, a float (EXR/HDR) or RAW photo, photos of different sizes or bit depths.
    """
    import cv2

    from .exif import read_exif
    from .files import check_readable
    from .headers import check_image_size
    from .images import HDR_EXTENSIONS
    from .orientation import orient, orientation_of, swaps_axes

    names = [str(p) for p in paths]
    if len(names) < 2:
        raise KasumiInputError("a bracket needs at least two photos of the same sky")
    codes: list[Codes] = []
    sizes: set[tuple[int, int]] = set()
    bits_seen: set[int] = set()
    exif: list[ExifTags] = []
    factor = None
    for path in names:
        p = check_readable(path)
        if p.suffix.lower() in HDR_EXTENSIONS:
            raise KasumiInputError(
                f"{p}: a bracket is made of 8/16-bit photos; an EXR/HDR is already linear, estimate it on its own"
            )
        head = check_image_size(p, max_pixels, decoded_in_memory=True)
        turn = orientation_of(p) if head.format in ("jpeg", "tiff") else 1  # EXIF: as viewers show it
        sizes.add((head.height, head.width) if swaps_axes(turn) else (head.width, head.height))
        if len(sizes) > 1:
            raise KasumiInputError(
                f"{p}: the photos of a bracket must all have the same size "
                f"(got {' and '.join(f'{w}x{h}' for w, h in sorted(sizes))})"
            )
        if factor is None:
            factor = _reduction(head.width, head.height, work_side)
        arr = _decode_frame(cv2, p, head.format, factor)
        b = INTEGER_BITS.get(arr.dtype)
        if b is None:
            raise KasumiInputError(f"{p}: a bracket is made of 8/16-bit photos, this one is {arr.dtype}")
        bits_seen.add(b)
        if len(bits_seen) > 1:
            raise KasumiInputError(f"{p}: the photos of a bracket must all have the same bit depth")
        if arr.ndim == 2:
            arr = np.repeat(arr[..., None], 3, axis=2)
        arr = arr[..., :3] if arr.shape[2] >= 3 else np.repeat(arr[..., :1], 3, axis=2)
        arr = cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_BGR2RGB)
        want = (-(-head.width // factor), -(-head.height // factor))
        if (arr.shape[1], arr.shape[0]) != want and factor > 1:
            arr = cv2.resize(arr, want, interpolation=cv2.INTER_AREA)
        codes.append(cast(Codes, orient(arr, turn)))  # uint8/uint16: INTEGER_BITS checked it
        exif.append(read_exif(p))
    ((W, H),) = sizes
    return Bracket(codes, names, bits_seen.pop(), (W, H), W / codes[0].shape[1], exif)


def _decode_frame(cv2: Any, p: Path, fmt: str, factor: int) -> Decoded:
    """One photo of a bracket decoded (a JPEG at 1/``factor`` size by libjpeg's own reduction), as stored."""
    from .images import check_jpeg_complete, imdecode

    data = np.fromfile(str(p), dtype=np.uint8)
    check_jpeg_complete(data, p)
    notes: list[str] = []
    if fmt == "jpeg" and factor > 1:
        flag = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}[factor]
        # the stored orientation (IMREAD_COLOR would rotate); turned by the caller as read_image turns it
        arr: Decoded | None = cv2.imdecode(data, flag | cv2.IMREAD_IGNORE_ORIENTATION)
    else:
        arr = imdecode(cv2, data, p, notes)
    if arr is None:
        raise KasumiInputError(
            f"{p}: cannot decode the image (not an image, truncated or an unsupported "
            "format); a bracket is made of 8/16-bit PNG, JPEG or TIFF photos"
        )
    return arr


# ------------------------------------------------------------------ curves
def decode_curve(bits: int, *, gamma: float | None = None, linear: bool = False) -> NDArray[np.float32]:
    """The code -> linear table (2**bits, 3) of a standard decoding: sRGB, ``code**gamma`` or linear."""
    from .colour import decode_lut

    transfer = "linear" if linear else ("gamma" if gamma is not None else "srgb")
    lut = decode_lut(bits, transfer, gamma)
    return np.repeat(lut[:, None], 3, axis=1).astype(np.float32)


def _linearize(codes: Codes, curve: NDArray[np.float32]) -> NDArray[np.float32]:
    import cv2

    if codes.dtype == np.uint8:
        return cast(F32, cv2.LUT(codes, np.ascontiguousarray(curve.reshape(1, 256, 3), dtype=np.float32)))
    out = np.empty(codes.shape, np.float32)
    for c in range(3):
        out[..., c] = curve[:, c][codes[..., c]]
    return out


def _weight_table(bits: int) -> NDArray[np.float32]:
    v = np.arange(2**bits, dtype=np.float64) / (2**bits - 1)
    w = np.minimum(v - LOW_CODE, HIGH_CODE - v)
    w[(v <= LOW_CODE) | (v >= HIGH_CODE)] = 0.0
    table: F32 = np.clip(w, 0.0, None).astype(np.float32)
    return table


def _weights(codes: Codes, table: NDArray[np.float32]) -> NDArray[np.float32]:
    import cv2

    if codes.dtype == np.uint8:
        return cast(F32, cv2.LUT(codes, table))  # a float32 table
    return table[codes]


# ----------------------------------------------------------------- exposures
def _order(br: Bracket) -> list[int]:
    """Photos from darkest to brightest (mean code)."""
    means = [float(c[::4, ::4].mean()) for c in br.codes]
    return sorted(range(len(br.codes)), key=lambda i: means[i])


def estimate_times(br: Bracket, curve: NDArray[np.float32], reasons: dict[int, str] | None = None) -> list[float]:
    """Relative exposures from the overlap of unclipped pixels (darkest usable photo = 1).

    A photo with fewer than :data:`MIN_OVERLAP` usable codes (all clipped or black) carries nothing
    and gets NaN (:func:`load_bracket` leaves it out).

    Each neighboring pair (by mean brightness) is compared on the pixel channels whose codes lie
    in :data:`OVERLAP_RANGE` in both: the ratio is the median of their linear-value ratios. Where two
    neighbours share fewer than :data:`MIN_OVERLAP` such values the bracket is placed through a chain of
    overlaps instead (:func:`.bracket_chain.place_by_overlap`): nearly black and clipped photos are left
    out by rule, the rest placed relative to the largest set of photos linked by overlaps, and photos
    outside it left out. ``reasons`` (a dict), when given, receives {photo index: why it was left out}.

    Raises
    ------
    KasumiInputError
        No two photos of the bracket can be merged.
    """
    lo, hi = (int(math.ceil(x * br.full)) for x in OVERLAP_RANGE)
    useful = [int(((c >= lo) & (c <= hi)).sum()) >= MIN_OVERLAP for c in br.codes]
    order = [i for i in _order(br) if useful[i]]
    if not order:
        raise KasumiInputError("every photo of the bracket is clipped or black; nothing to merge")
    times = {i: math.nan for i in range(len(br.codes))}
    times[order[0]] = 1.0
    for a, b in itertools.pairwise(order):
        ca, cb = br.codes[a], br.codes[b]
        ok = (ca >= lo) & (ca <= hi) & (cb >= lo) & (cb <= hi)  # per channel
        n = int(ok.sum())
        if n < MIN_OVERLAP:
            from .bracket_chain import place_by_overlap

            return place_by_overlap(br, curve, reasons)
        la = _linearize(ca, curve)[ok]
        lb = _linearize(cb, curve)[ok]
        times[b] = times[a] * float(np.median(lb / la))
    if reasons is not None:
        reasons.update({i: "every pixel clipped or black" for i in range(len(br.codes)) if not useful[i]})
    return [times[i] for i in range(len(br.codes))]


def _check_order(br: Bracket, times: Sequence[float], what: str) -> None:
    """Refuse times that contradict the photos' brightness (a longer exposure must not be darker)."""
    full = br.full
    means = [float(c[::4, ::4].mean()) / full for c in br.codes]
    for i in range(len(times)):
        for j in range(len(times)):
            if times[i] < times[j] and means[i] > means[j] + 0.02 and means[j] > 0.02 and means[i] < 0.98:
                raise KasumiInputError(
                    f"{what}: {Path(br.paths[i]).name} is brighter than {Path(br.paths[j]).name} but has the shorter "
                    "exposure; give the times in the order of the photos"
                )


def exposure_times(
    br: Bracket,
    given: Iterable[float | str] | None = None,
    curve: NDArray[np.float32] | None = None,
    reasons: dict[int, str] | None = None,
) -> tuple[list[float], str]:
    """The exposure of each photo and where it came from: ``"given"``, ``"exif"`` or ``"overlap"``
    (``reasons``: see :func:`estimate_times`)."""
    from .exif import relative_exposure

    if given:
        times = [float(t) for t in given]
        if len(times) != len(br.codes):
            raise KasumiInputError(
                f"--exposures gives {len(times)} times for {len(br.codes)} photos; give one per photo"
            )
        _check_order(br, times, "--exposures")
        return times, "given"
    t = relative_exposure(br.exif)
    if t is not None and len(set(t)) == len(t):
        _check_order(br, t, "the EXIF exposure times")
        return t, "exif"
    return estimate_times(br, curve if curve is not None else decode_curve(br.bits), reasons), "overlap"


# ---------------------------------------------------------------- response
def _calibration_pixels(br: Bracket, times: list[float], n: int) -> NDArray[np.intp]:
    """Flat indices of ``n`` pixels spread evenly over the bracket's log radiance (a first sRGB merge)."""
    rough = merge_bracket(br, times, decode_curve(br.bits), mark=False)[0]
    y = rough.sum(axis=2).ravel()
    usable = np.zeros(y.shape, bool)
    full = br.full
    for c in br.codes:
        v = c.reshape(-1, 3)
        usable |= (v.min(axis=1) > LOW_CODE * full) & (v.max(axis=1) < HIGH_CODE * full)
    idx = np.flatnonzero(usable & (y > 0))
    if idx.size < 16:
        raise KasumiInputError("the bracket has almost no pixels that are neither clipped nor black in any photo")
    logy = np.log(y[idx])
    order = np.argsort(logy, kind="stable")
    targets = np.linspace(logy[order[0]], logy[order[-1]], n)
    pick = np.clip(np.searchsorted(logy[order], targets), 0, idx.size - 1)
    picked: NDArray[np.intp] = idx[order[pick]]
    return picked


def _polynomial_response(br: Bracket, times: list[float], degree: int) -> NDArray[np.float64]:
    """Inverse response (256, 3) as a polynomial ``P(z) = sum c_n z^n`` (n = 1..degree, P(1) = 1).

    Mitsunaga and Nayar's model (CVPR 1999) with the exposure ratios known: every channel value
    usable in photos a and b (hat weight, zero when clipped or near black) says
    ``P(z_b) = (t_b / t_a) P(z_a)``; the 2-D histogram of code pairs gives the normal matrix M
    directly, so every pixel counts, and ``c = M^-1 1 / (1' M^-1 1)`` minimizes the relative
    residuals under P(1) = 1. A low-degree polynomial cannot hide the wobble of period
    ln(t_b / t_a) in log exposure that exposure ratios which are all powers of one step leave
    unconstrained (measured: Debevec-Malik's per-code curve, OpenCV's CalibrateDebevec, errs by
    up to 0.3 in ln on such a bracket, this by under 0.01).
    """
    t = np.asarray(times, np.float64)
    wt = _weight_table(8).astype(np.float64)
    z = np.arange(256, dtype=np.float64) / 255.0
    basis = z[:, None] ** np.arange(1, degree + 1)[None, :]  # (256, N)
    prior = np.maximum(decode_curve(8)[:, 0].astype(np.float64), 1e-4)
    out = np.zeros((256, 3), np.float64)
    h0, w0 = br.codes[0].shape[:2]
    step = max(1, int(math.sqrt(h0 * w0 / CALIBRATION_MAX_PIXELS)))  # a smooth curve needs no more
    order = np.argsort(t)
    pairs = [
        (int(order[i]), int(order[j]))
        for i in range(len(t))
        for j in range(i + 1, min(i + 3, len(t)))
        if t[order[j]] > t[order[i]]
    ]  # neighbors and next neighbors: farther ones rarely overlap
    for c in range(3):
        chan = [np.ascontiguousarray(x[::step, ::step, c]).ravel().astype(np.int32) for x in br.codes]
        M = np.zeros((degree, degree))
        for a, b in pairs:
            h = np.bincount(chan[a] * 256 + chan[b], minlength=65536).reshape(256, 256).astype(np.float64)
            h *= wt[:, None] * wt[None, :] / prior[None, :] ** 2
            ia, ib = np.nonzero(h)
            if ia.size == 0:
                continue
            v = basis[ib] - (t[b] / t[a]) * basis[ia]
            M += (v * h[ia, ib][:, None]).T @ v
        if not M.any():
            raise KasumiInputError(
                "no two photos of the bracket share unclipped pixels; the response cannot be recovered"
            )
        M += np.eye(degree) * 1e-12 * np.trace(M)
        x = np.linalg.solve(M, np.ones(degree))
        out[:, c] = basis @ (x / x.sum())
    out = np.maximum.accumulate(np.clip(out, 0.0, None), axis=0)
    return out


def calibrate_response(
    br: Bracket, times: list[float], *, method: str = "polynomial", degree: int = 5, smoothness: float = 10.0
) -> NDArray[np.float32]:
    """The inverse response (256, 3) of an 8-bit camera: code -> linear, code 255 -> 1 per channel.

    ``method`` ``"polynomial"`` (default, :func:`_polynomial_response`, every pixel) or
    ``"debevec"``: OpenCV's ``CalibrateDebevec`` on :data:`CALIBRATION_PIXELS` pixels chosen over
    the whole radiance range (its own grid would mostly sample the black corners), made
    non-decreasing; slower (seconds) and less accurate on sky brackets (see tests/test_hdr_brackets.py).

    Raises
    ------
    KasumiInputError
        A 16-bit bracket, fewer than two photos, equal exposures.
    """
    if br.bits != 8:
        raise KasumiInputError("the camera response is calibrated from 8-bit photos; this bracket is 16-bit")
    if len(set(round(t, 12) for t in times)) < 2:
        raise KasumiInputError("the photos of the bracket all have the same exposure; a response needs different ones")
    if method == "polynomial":
        return _polynomial_response(br, times, degree).astype(np.float32)
    import cv2

    k = math.isqrt(CALIBRATION_PIXELS)
    pix = _calibration_pixels(br, times, k * k)
    stack = [np.ascontiguousarray(c.reshape(-1, 3)[pix].reshape(k, k, 3)) for c in br.codes]
    cal = cv2.createCalibrateDebevec(samples=k * k, lambda_=float(smoothness), random=False)
    resp = cal.process(stack, np.asarray(times, dtype=np.float32)).reshape(256, 3).astype(np.float64)
    resp = np.maximum.accumulate(np.clip(np.nan_to_num(resp, nan=0.0), 0.0, None), axis=0)
    top = resp[-1].copy()
    top[top <= 0] = 1.0
    curve: F32 = (resp / top).astype(np.float32)
    return curve


def save_response(
    path: PathArg,
    curve: ArrayLike,
    *,
    photos: Iterable[PathArg] = (),
    times: Iterable[float] = (),
    times_source: str = "",
    method: str = "polynomial",
    inputs: Iterable[PathArg | None] = (),
) -> Path:
    """Write a response JSON atomically (``kasumi calibrate-response --out``)."""
    from .outputs import check_output_path, write_bytes_atomic

    p = check_output_path(path, inputs)
    doc = {
        "format": RESPONSE_FORMAT,
        "version": 1,
        "method": method,
        "bits": 8,
        "channels": ["R", "G", "B"],
        "note": "inverse camera response: linear value of each 8-bit code per channel (code 255 -> 1)",
        "photos": [Path(x).name for x in photos],
        "exposures": [float(t) for t in times],
        "exposures_from": times_source,
        "response": [[round(float(v), 8) for v in row] for row in np.asarray(curve)],
    }
    return write_bytes_atomic(p, (json.dumps(doc, indent=1) + "\n").encode("utf-8"))


def load_response(path: PathArg) -> NDArray[np.float32]:
    """Read a response JSON: (256, 3) float32, non-decreasing, finite, not all zero.

    Raises
    ------
    KasumiInputError
        Missing file, not JSON, not a Kasumi response, malformed table (one line, exit 2).
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise KasumiInputError(f"--response {p}: no such file; make one with kasumi calibrate-response") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise KasumiInputError(f"--response {p}: not a readable JSON file ({type(exc).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != RESPONSE_FORMAT:
        raise KasumiInputError(
            f"--response {p}: not a Kasumi camera response (make one with kasumi calibrate-response)"
        )
    try:
        curve = np.asarray(doc["response"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        curve = np.zeros(0)
    if (
        curve.shape != (256, 3)
        or not np.isfinite(curve).all()
        or (curve < 0).any()
        or (np.diff(curve, axis=0) < 0).any()
        or not (curve[-1] > 0).all()
    ):
        raise KasumiInputError(
            f"--response {p}: the response table must be 256 non-decreasing, finite, non-negative R, G, B rows"
        )
    return curve.astype(np.float32)


# -------------------------------------------------------------------- merge
def merge_bracket(
    br: Bracket, times: list[float], curve: NDArray[np.float32], *, mark: bool = True
) -> tuple[NDArray[np.float32], NDArray[np.bool_] | None]:
    """Linear radiance (h, w, 3) float32 of a bracket, scaled to its median exposure, and the saturated mask.

    Each channel is the weighted mean of ``curve[z] / t`` over the photos (hat weight in the code,
    zero at or below :data:`LOW_CODE` and at or above :data:`HIGH_CODE`). A channel with no usable
    code takes the shortest exposure's value where it is clipped there (a lower bound; the pixel is
    marked saturated) and the longest exposure's elsewhere (near black).
    """
    t = np.asarray(times, dtype=np.float64)
    t = t / float(np.median(t))
    table = _weight_table(br.bits)
    num = np.zeros(br.codes[0].shape, np.float32)
    den = np.zeros(br.codes[0].shape, np.float32)
    for codes, ti in zip(br.codes, t, strict=False):
        lin = _linearize(codes, curve)
        w = _weights(codes, table)
        den += w
        w *= lin
        w *= np.float32(1.0 / ti)
        num += w
    short, long_ = int(np.argmin(t)), int(np.argmax(t))
    with np.errstate(invalid="ignore", divide="ignore"):
        rgb = num / den
    empty = den <= 0
    if empty.any():
        cs = br.codes[short]
        clipped = cs >= HIGH_CODE * br.full
        fb_short = _linearize(cs, curve) / np.float32(t[short])
        fb_long = _linearize(br.codes[long_], curve) / np.float32(t[long_])
        rgb = np.where(empty, np.where(clipped, fb_short, fb_long), rgb)
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    saturated = None
    if mark:
        cs = br.codes[short]
        peak = max_channel(cs)
        saturated = peak >= HIGH_CODE * br.full
    return rgb, saturated


def _leave_out_untimed(
    br: Bracket, times: list[float], reasons: dict[int, str]
) -> tuple[Bracket, list[float], list[str], dict[str, str]]:
    """The bracket and times without the photos that got no exposure (NaN), those photos' paths, and
    {name: why each was left out} (``reasons`` by photo index, else all clipped or black)."""
    dropped = [i for i, t in enumerate(times) if not math.isfinite(t)]
    why = {Path(br.paths[i]).name: reasons.get(i, "every pixel clipped or black") for i in dropped}
    if not dropped:
        return br, times, [], why
    keep = [i for i, t in enumerate(times) if math.isfinite(t)]
    kept = Bracket(
        [br.codes[i] for i in keep],
        [br.paths[i] for i in keep],
        br.bits,
        br.full_size,
        br.scale,
        [br.exif[i] for i in keep],
    )
    return kept, [times[i] for i in keep], [br.paths[i] for i in dropped], why


def load_bracket(
    paths: Iterable[PathArg],
    *,
    exposures: Iterable[float | str] | None = None,
    response: ArrayLike | None = None,
    gamma: float | None = None,
    linear: bool = False,
    work_side: int | None = WORK_SIDE,
    max_pixels: int | None = None,
    calibrate: bool = True,
) -> tuple[SkyImage, dict[str, Any]]:
    """Decode, time, (calibrate) and merge a bracket into a SkyImage.

    The response: ``response`` (``--response``), else ``gamma``/``linear`` when given, else
    recovered from the bracket itself when its exposures are known (given or EXIF) and it has at least
    three photos, else the sRGB curve. Without exposure times they are estimated from the overlap of
    unclipped pixels with that curve (a bracket alone cannot tell a response from its power, so the
    response is never recovered from estimated times).

    Returns
    -------
    (SkyImage, dict)
        The merged sky (``path`` names the first photo) and what was done: ``exposures`` (one per
        photo; NaN for a photo left out), ``exposures_from``, ``left_out`` (names), ``left_out_reasons``
        ({name: why}), ``used`` (names merged), ``response_from``, ``scale`` (full / merged width), ``photos``.
    """
    from .images import SkyImage

    if response is not None and (gamma is not None or linear):
        raise KasumiInputError("give either --response or --gamma/--linear, not both")
    br = read_bracket(paths, work_side=work_side, max_pixels=max_pixels)
    if response is not None:
        if br.bits != 8:
            raise KasumiInputError("a camera response (--response) decodes 8-bit photos; this bracket is 16-bit")
        curve, source = np.asarray(response, np.float32), "given"
    else:
        curve = decode_curve(br.bits, gamma=gamma, linear=linear)
        source = "linear" if linear else ("gamma" if gamma is not None else "sRGB")
    reasons: dict[int, str] = {}
    times, t_source = exposure_times(br, exposures, curve, reasons)
    all_times = [float(t) for t in times]
    br, times, dropped, why = _leave_out_untimed(br, times, reasons)
    if (
        response is None
        and gamma is None
        and not linear
        and calibrate
        and t_source != "overlap"
        and br.bits == 8
        and len(br.codes) >= 3
    ):
        curve, source = calibrate_response(br, times), "calibrated"
    br, times, curve, odd = _consistent(br, times, curve, source)  # one sky from one place, or refused (exit 3)
    rgb, saturated = merge_bracket(br, times, curve)
    assert saturated is not None  # mark=True
    invalid = ~np.isfinite(rgb).all(axis=2)
    img = SkyImage(rgb, saturated, invalid, None, br.paths[0], True, 32, 3)
    img.notes.append(f"merged from {len(br.codes)} photos ({t_source} exposures, {source} response)")
    img.notes += [f"{Path(x).name}: {why[Path(x).name]}, left out of the merge" for x in dropped]
    img.notes += [note for _, note in odd]
    info: dict[str, Any] = {
        "photos": [str(x) for x in paths],
        "exposures": all_times,
        "exposures_from": t_source,
        "response_from": source,
        "scale": float(br.scale),
        "merged_size": [rgb.shape[1], rgb.shape[0]],
        "curve": curve,
        "left_out": [Path(x).name for x in dropped] + [Path(x).name for x, _ in odd],
        "left_out_reasons": {**why, **{Path(x).name: note for x, note in odd}},
        "used": [Path(x).name for x in br.paths],
        "warnings": [],
    }
    if t_source == "overlap" and source == "sRGB":
        info["warnings"].append(
            "bracket merged with the sRGB curve and exposures estimated from the photos: a camera "
            "tone curve biases T; give --exposures (or EXIF) to calibrate it, or --response"
        )
    return img, info


def _consistent(
    br: Bracket, times: list[float], curve: NDArray[np.float32], source: str
) -> tuple[Bracket, list[float], NDArray[np.float32], list[tuple[str, str]]]:
    """``(bracket, times, curve, [(path, note)])`` without a photo of another sky or place
    (:func:`core.io.bracket_check.consistent_photos`; the response recalibrated without it)."""
    from .bracket_check import consistent_photos

    keep, notes = consistent_photos(br.codes, br.paths, br.full, lambda c: _linearize(c, curve))
    if len(keep) == len(br.codes):
        return br, times, curve, []
    left = [i for i in range(len(br.codes)) if i not in keep]
    odd = [(br.paths[i], note) for i, note in zip(left, notes, strict=True)]
    exif = [br.exif[i] for i in keep] if br.exif else []
    br = Bracket([br.codes[i] for i in keep], [br.paths[i] for i in keep], br.bits, br.full_size, br.scale, exif)
    times = [times[i] for i in keep]
    if source == "calibrated" and len(keep) >= 3:
        curve = calibrate_response(br, times)
    return br, times, curve, odd


def check_output_path_for_hdr(path: PathArg, inputs: Iterable[PathArg | None] = ()) -> Path:
    """Check ``--save-hdr`` before any work: an .exr that is none of the inputs."""
    from .outputs import check_output_path

    p = check_output_path(path, inputs)
    if p.suffix.lower() != ".exr":
        raise KasumiInputError(f"--save-hdr {p}: the merged sky is written as OpenEXR; use a .exr path")
    return p


def save_hdr(path: PathArg, img: SkyImage, inputs: Iterable[PathArg | None] = ()) -> Path:
    """Write a merged sky as a float OpenEXR atomically (``--save-hdr``)."""
    from .outputs import check_output_path, write_exr

    p = check_output_path(path, inputs)
    if p.suffix.lower() != ".exr":
        raise KasumiInputError(f"--save-hdr {p}: the merged sky is written as OpenEXR; use a .exr path")
    return write_exr(p, img.rgb)
