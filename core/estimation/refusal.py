"""
Refusals that keep their promises: an answer at a bound, and a diagnostics image for every refusal
==================================================================================================

- :func:`check_bounds`: the last stage of :func:`core.estimation.estimate_turbidity`. A T
  whose fit rests on the search range's bound (1 or 20, or the model's validity
  limit for this sun), or whose 1-sigma interval reaches past it, is not an
  answer: the fit would have gone further if it could, so the value says more
  about the range than about the sky. Refused (:class:`KasumiEstimationError`,
  exit 3) with the value, its sigma and the bound.
- :func:`refuse_with_diagnostics`: ``--diagnostics`` is "also written when the
  estimate is refused". For a refusal after the photo was read that did not
  draw its own image (too little clear sky does), this writes one: the photo,
  the image circle, the sun and the samples as far as the estimate got, with
  the refusal's reason written on the image, and the message gets
  ``(see PATH)``.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING, NoReturn, cast

import numpy as np

from ..errors import KasumiError, KasumiEstimationError
from ..options import TURBIDITY_MAX, TURBIDITY_MIN
from .fit import fitted_model_name
from .state import Run

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = ["BOUND_TOLERANCE", "check_bounds", "draw_refusal", "refuse_with_diagnostics"]

BOUND_TOLERANCE = 1e-6
"""A T within this of a bound is on it (the fit clips to the bound exactly)."""


def _bound_reason(T: float, sigma: float, lo: float, hi: float, at_bound: str | None) -> str | None:
    """Why T is not an answer, or None.

    ``lo``, ``hi``: the search range for this sun (the model's validity may
    narrow 1..20); the fit rests on either bound. The 1-sigma interval is held
    against the range of the model itself (1 and 20): a sigma reaching below a
    validity limit of this sun (say 1.65) still describes a clear sky honestly.
    """
    if at_bound == "lower" or T - lo <= BOUND_TOLERANCE:
        return f"T = {T:.2f} rests on the lower bound {lo:.2f} of the search range"
    if at_bound == "upper" or hi - T <= BOUND_TOLERANCE:
        return f"T = {T:.2f} rests on the upper bound {hi:.2f} of the search range"
    if math.isfinite(sigma) and T - sigma < TURBIDITY_MIN:
        return f"T = {T:.2f} +- {sigma:.2f} reaches past the lower bound {TURBIDITY_MIN:g} of the search range"
    if math.isfinite(sigma) and T + sigma > TURBIDITY_MAX:
        return f"T = {T:.2f} +- {sigma:.2f} reaches past the upper bound {TURBIDITY_MAX:g} of the search range"
    return None


def check_bounds(run: Run) -> Run:
    """The run unchanged, or KasumiEstimationError when its T rests on (or its sigma crosses) a bound.

    >>> from types import SimpleNamespace as NS
    >>> check_bounds(NS(fit=NS(turbidity=3.0, sigma=0.2, at_bound=None), t_range=(1.0, 20.0))).t_range
    (1.0, 20.0)
    >>> check_bounds(NS(fit=NS(turbidity=20.0, sigma=0.39, at_bound="upper"), t_range=(1.0, 20.0)))
    Traceback (most recent call last):
    ...
    core.errors.KasumiEstimationError: no honest estimate: T = 20.00 rests on the upper bound 20.00 of the search \
range (the sky is outside what the Preetham model can fit: a damaged or tone-mapped photo, fog or cloud, or wrong \
sun/camera settings)
    """
    fit = run.fit
    assert fit is not None  # stage_accept ran
    lo, hi = run.t_range
    reason = _bound_reason(float(fit.turbidity), float(fit.sigma), float(lo), float(hi), fit.at_bound)
    if reason is None:
        return run
    model = _MODEL_WORDS.get(fitted_model_name(), fitted_model_name())
    raise KasumiEstimationError(
        f"no honest estimate: {reason} (the sky is outside what the {model} model can fit: a damaged or "
        "tone-mapped photo, fog or cloud, or wrong sun/camera settings)"
    )


_MODEL_WORDS = {"preetham": "Preetham", "hosek-wilkie": "Hošek–Wilkie"}
"""The sky models' names in a refusal (the ``--sky-model`` value otherwise)."""


def _wrap(text: str, width: int) -> list[str]:
    return textwrap.wrap(text, width=max(20, width)) or [text]


def draw_refusal(run: Run, reason: str, width: int = 640) -> NDArray[np.uint8]:
    """The refusal image (uint8 RGB): the photo as far as the estimate got, and the reason written over it."""
    import cv2

    from ..io.images import SkyImage

    img = run.work if run.work is not None else run.img
    assert isinstance(img, SkyImage)  # stage_load makes the reduced copy, a SkyImage
    scale = _scale(run)
    H, W = img.rgb.shape[:2]
    s = width / max(H, W)
    w2, h2 = max(1, int(round(W * s))), max(1, int(round(H * s)))
    rgb = np.nan_to_num(np.asarray(img.rgb, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    small = cast("NDArray[np.float32]", cv2.resize(np.clip(rgb, 0.0, None), (w2, h2), interpolation=cv2.INTER_AREA))
    expo = 0.8 / max(float(np.percentile(small, 95)), 1e-12)
    x = np.clip(small * expo, 0.0, 1.0)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    panel = np.ascontiguousarray(np.rint(x * 255).astype(np.uint8)[..., ::-1])  # BGR for drawing
    s = s / scale  # panel pixels per pixel of the camera's image
    _draw_geometry(panel, run, s)
    lines = ["REFUSED: no estimate"] + _wrap(reason, int(panel.shape[1] / 7.2))
    head = np.full((14 + 18 * len(lines), panel.shape[1], 3), 255, np.uint8)
    for k, line in enumerate(lines):
        colour = (0, 0, 200) if k == 0 else (0, 0, 0)
        cv2.putText(head, line, (8, 18 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return cast("NDArray[np.uint8]", np.concatenate([head, panel], axis=0)[..., ::-1].copy())


def _scale(run: Run) -> int:
    if run.work is None or run.work is run.img or run.img is None:
        return 1
    return max(1, int(round(run.img.shape[0] / run.work.shape[0])))


def _draw_geometry(panel: NDArray[np.uint8], run: Run, s: float) -> None:
    """Image circle, samples and sun, where the estimate found them."""
    import cv2

    cam = run.camera
    if cam is not None and hasattr(cam, "radius") and not hasattr(cam, "sky_mask"):
        c = (int(round((cam.cx + 0.5) * s - 0.5)), int(round((cam.cy + 0.5) * s - 0.5)))
        cv2.circle(panel, c, int(round(cam.radius * s)), (160, 160, 160), 1, cv2.LINE_AA)
    S = run.samples
    if S is not None:
        for xx, yy, ok in zip(S.x * s, S.y * s, S.usable, strict=True):
            cv2.circle(panel, (int(xx), int(yy)), 2 if ok else 1, (60, 220, 60) if ok else (150, 150, 150), -1)
    sx, sy = run.sun_xy
    if math.isfinite(sx) and math.isfinite(sy):
        sp = (int(round((sx + 0.5) * s - 0.5)), int(round((sy + 0.5) * s - 0.5)))
        cv2.drawMarker(panel, sp, (0, 230, 255), cv2.MARKER_CROSS, 22, 2)


def refuse_with_diagnostics(run: Run, exc: KasumiError) -> NoReturn:
    """``exc`` re-raised with ``(see PATH)`` after writing the refusal image to ``--diagnostics``.

    Nothing to do without ``--diagnostics``, before the photo was read, or when the refusal wrote its own image.
    A diagnostics image that cannot be written leaves the refusal as it is (its own reason is the answer)."""
    path = run.opts.diagnostics
    msg = str(exc)
    if not path or run.img is None or f"(see {path})" in msg:
        raise exc
    from ..io.outputs import check_output_path, write_png

    try:
        p = check_output_path(path, run.inputs)
        write_png(p, draw_refusal(run, msg), encode_srgb=False)
    except (KasumiError, OSError, ValueError):
        raise exc from None
    raise type(exc)(f"{msg} (see {path})") from None
