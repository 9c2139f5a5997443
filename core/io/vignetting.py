"""
Vignetting correction
=====================

A lens darkens the image towards its edge; left in, the fall-off reads as a
sky darker away from the zenith, i.e. a wrong turbidity. Two corrections,
applied to the decoded linear image before the estimate:

- :func:`polynomial_gain` / :func:`correct_polynomial`: the radial polynomial
  ``gain(r) = 1 + k1 r^2 + k2 r^4 + k3 r^6`` (``--vignetting k1 [k2 [k3]]``)
  divided out, ``r`` the distance from the image-circle centre over the
  image radius (r = 1 at the field-of-view edge, given by ``--center`` and
  ``--radius`` or detected).
- :func:`correct_lens_profile`: a lens's vignetting profile from the lensfun
  database (``--lens "Maker Model"``, ``--focal-length``, ``--aperture``;
  lensfunpy, imported only when asked for). lensfun's model is the same
  polynomial with r normalized to the half-diagonal of the frame of the
  profile's crop factor.

References
----------
- lensfun 0.3 documentation, "pa" vignetting model:
  ``Cd = Cs * (1 + k1 r^2 + k2 r^4 + k3 r^6)``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import KasumiInputError

if TYPE_CHECKING:
    from .images import SkyImage

__all__ = ["MIN_GAIN", "correct_lens_profile", "correct_polynomial", "find_lens", "polynomial_gain"]

Coefficients = float | Sequence[float]
"""``k1`` or ``(k1[, k2[, k3]])`` of :func:`polynomial_gain`."""

MIN_GAIN = 0.05
"""A polynomial whose gain falls below this anywhere in r in [0, 1] is refused: dividing by it would
amplify noise twenty-fold, and a real lens never vignettes that much inside its image circle."""


def _coefficients(k: Coefficients) -> tuple[float, float, float]:
    ks = tuple(float(v) for v in cast("Iterable[float]", k if np.ndim(k) else [k]))  # a number or numbers
    if not 1 <= len(ks) <= 3:
        raise KasumiInputError(f"--vignetting takes 1 to 3 coefficients (k1 [k2 [k3]]), got {len(ks)}")
    k1, k2, k3 = ks + (0.0,) * (3 - len(ks))
    return k1, k2, k3


def polynomial_gain(r: ArrayLike, k: Coefficients) -> NDArray[np.float64]:
    """``1 + k1 r^2 + k2 r^4 + k3 r^6``."""
    k1, k2, k3 = _coefficients(k)
    r2 = np.asarray(r, np.float64) ** 2
    gain: NDArray[np.float64] = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return gain


def correct_polynomial(img: SkyImage, k: Coefficients, center: tuple[float, float], radius: float) -> SkyImage:
    """Divide the radial gain out of a SkyImage (in place; returns it).

    Raises
    ------
    KasumiInputError
        Coefficients whose gain leaves [:data:`MIN_GAIN`, 20] somewhere inside the circle.
    """
    k = _coefficients(k)
    g = polynomial_gain(np.linspace(0.0, 1.0, 1001), k)
    if g.min() < MIN_GAIN or g.max() > 1.0 / MIN_GAIN:
        raise KasumiInputError(
            f"--vignetting {' '.join(f'{v:g}' for v in k)}: the gain runs from {g.min():.3g} to {g.max():.3g} "
            f"inside the image circle; it must stay within [{MIN_GAIN:g}, {1 / MIN_GAIN:g}] (check the signs)"
        )
    H, W = img.rgb.shape[:2]
    cx, cy = (float(v) for v in center)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    r = np.hypot(xx - cx, yy - cy) / np.float32(radius)
    gain = polynomial_gain(np.minimum(r, 1.0), k).astype(np.float32)  # beyond the circle: the edge's gain
    img.rgb = (img.rgb / gain[..., None]).astype(np.float32)
    img.notes.append("vignetting divided out: 1 + " + " + ".join(f"{v:g} r^{2 * i + 2}" for i, v in enumerate(k)))
    return img


def find_lens(name: str) -> tuple[Any, Any]:  # (lensfunpy.Lens, lensfunpy.Database): untyped
    """The lensfun lens best matching ``"Maker Model"`` (lensfunpy's loose search), with its database.

    Raises
    ------
    KasumiInputError
        lensfunpy missing, no such lens, or a lens without a vignetting profile.
    """
    try:
        import lensfunpy
    except ImportError:
        raise KasumiInputError(
            "--lens needs the lensfunpy package (the lensfun database); pip install lensfunpy, "
            "or give the fall-off as --vignetting k1 k2 k3"
        ) from None
    db = lensfunpy.Database()
    text = " ".join(str(name).split())
    words = text.lower().split()
    best, score = None, 0
    for lens in db.lenses:
        full = f"{lens.maker} {lens.model}".lower()
        if full == text.lower() or lens.model.lower() == text.lower():
            best, score = lens, 10**6
            break
        tokens = set(full.split())
        s = sum(w in tokens for w in words)  # whole words: "8mm" must not match "18mm"
        if s > score or (s == score and best is not None and len(full) < len(f"{best.maker} {best.model}")):
            best, score = lens, s
    if best is None or score < len(words):
        raise KasumiInputError(
            f"--lens {text!r}: no such lens in the lensfun database; give its maker and model as "
            "lensfun spells them, or --vignetting k1 k2 k3"
        )
    if not best.calib_vignetting:
        raise KasumiInputError(
            f"--lens {text!r}: lensfun's profile of {best.maker} {best.model} has no vignetting "
            "data; give --vignetting k1 k2 k3"
        )
    return best, db


def correct_lens_profile(
    img: SkyImage,
    name: str,
    focal_length_mm: float | None = None,
    aperture: float | None = None,
    distance_m: float = 1000.0,
) -> SkyImage:
    """Divide a lensfun vignetting profile out of a SkyImage (in place; returns it).

    The focal length defaults to the profile's shortest (a fisheye zoom at its fisheye end), the
    aperture to the lens's widest (the most vignetting, the usual all-sky setting). lensfun places
    the profile on the camera's full frame (r normalized to the frame's half-diagonal), so the photo
    must be the uncropped frame as the camera wrote it; for a photo cropped to the image circle,
    give the fall-off as ``--vignetting`` instead.
    """
    import lensfunpy

    lens, _ = find_lens(name)
    f = float(focal_length_mm) if focal_length_mm else float(lens.min_focal)
    a = float(aperture) if aperture else float(lens.min_aperture or 2.8)
    H, W = img.rgb.shape[:2]
    mod = lensfunpy.Modifier(lens, lens.crop_factor, W, H)
    mod.initialize(f, a, distance_m, pixel_format=np.float32, flags=lensfunpy.ModifyFlags.VIGNETTING)
    rgb = np.ascontiguousarray(img.rgb, dtype=np.float32).copy()
    if not mod.apply_color_modification(rgb):
        raise KasumiInputError(
            f"--lens {name!r}: lensfun has no vignetting data for {lens.maker} {lens.model} at {f:g} mm f/{a:g}"
        )
    bad = ~np.isfinite(rgb).all(axis=2)
    if bad.any():  # where the profile's gain reaches 0 (beyond the frame it was measured on)
        rgb[bad] = 0.0
        img.invalid = img.invalid | bad
    img.rgb = rgb
    img.notes.append(f"vignetting divided out: lensfun {lens.maker} {lens.model} at {f:g} mm f/{a:g}")
    return img
