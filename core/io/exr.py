"""
OpenEXR input
=============

- :func:`read_exr_channels`: all channels of a (multi-layer, multi-part) OpenEXR file as float32;
  :func:`read_exr_stored`: as stored (half, float, uint).
- :func:`exr_layer_rgba`, :func:`exr_find_channel`: pick a layer/pass out of the channels
  Blender writes (``ViewLayer.Combined.R``, ``Depth.Z``, ...).

(Writing: :func:`core.io.outputs.write_exr`.)

References
----------
- OpenEXR Python bindings 3.3, ``OpenEXR.File``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError, one_line
from .files import c_stderr_silenced, check_readable
from .headers import check_image_size

__all__ = ["exr_find_channel", "exr_layer_rgba", "read_exr_channels", "read_exr_stored"]


def read_exr_channels(path: str | os.PathLike[str], *, max_pixels: int | None = None) -> dict[str, NDArray[np.float32]]:
    """Every channel of an OpenEXR file as float32 2-D arrays (:func:`read_exr_stored`, each converted).

    Raises as :func:`read_exr_stored`.
    """
    return {name: _as_float32(px) for name, px in read_exr_stored(path, max_pixels=max_pixels).items()}


def read_exr_stored(path: str | os.PathLike[str], *, max_pixels: int | None = None) -> dict[str, NDArray[np.generic]]:
    """Read every channel of an OpenEXR file as 2-D arrays of the type stored (half, float or uint): what
    :func:`exr_layer_rgba` assembles (half RGB interleaved before it becomes float32, the cheaper order).

    Handles half and float channels, single- and multi-layer files and the
    first part of multi-part files (what Blender writes).

    Parameters
    ----------
    max_pixels : int, optional
        Refuse a file whose header is over this limit before decoding it
        (default :data:`core.options.MAX_PIXELS_DEFAULT`; see
        :func:`core.io.headers.check_image_size`).

    Raises
    ------
    KasumiInputError
        When the file is missing, empty, truncated, not an EXR or too large.
    """
    p = check_readable(path)
    check_image_size(p, max_pixels)
    try:
        import OpenEXR

        with c_stderr_silenced():
            f = OpenEXR.File(str(p), separate_channels=True)
        channels: dict[str, NDArray[np.generic]] = {}  # half, float or uint, as stored
        # Blender 5.0 writes multilayer EXRs as multi-part files (one part
        # per pass); parts of another size (e.g. a preview) are skipped
        size = None
        for part in getattr(f, "parts", None) or [None]:
            chans = part.channels if part is not None else f.channels()
            for name, ch in chans.items():
                px = np.asarray(ch.pixels)
                if size is None and px.ndim == 2:
                    size = px.shape
                if px.ndim == 2 and px.shape == size:
                    channels.setdefault(name, px)
    except KasumiInputError:
        raise
    except Exception as exc:  # OpenEXR raises plain RuntimeError/ValueError
        raise KasumiInputError(
            f"{p}: cannot read as OpenEXR ({one_line(exc)}); the file may be truncated or not an EXR"
        ) from None
    out = {name: px for name, px in channels.items() if px.ndim == 2}  # UINT channels (object index etc.) too
    if not out:
        raise KasumiInputError(f"{p}: the EXR has no image channels")
    return out


def _as_float32(px: NDArray[np.generic]) -> NDArray[np.float32]:
    """``px`` as float32; half by OpenCV's F16C conversion (exact, as numpy's: 3.5 against 13 ms for a 2048 px
    channel with numpy 1.26, measured)."""
    import cv2

    if px.dtype == np.float16 and hasattr(cv2, "convertFp16"):
        return cast("NDArray[np.float32]", cv2.convertFp16(np.ascontiguousarray(px)))
    return px.astype(np.float32, copy=False)


def exr_find_channel(channels: Mapping[str, NDArray[np.float32]], *names: str) -> str | None:
    """Name of the first channel whose full name or dotted suffix matches.

    ``exr_find_channel(ch, "Depth.Z", "Z")`` finds ``ViewLayer.Depth.Z`` in a
    Blender multi-layer file and ``Z`` in a plain one.
    """
    for want in names:
        if want in channels:
            return want
        for key in channels:
            if key.endswith("." + want):
                return key
    return None


def exr_layer_rgba(
    channels: Mapping[str, NDArray[Any]], layer: str | None = None
) -> tuple[NDArray[np.float32], NDArray[np.float32] | None, str]:
    """Assemble an (H, W, 3) float32 RGB image and optional float32 alpha from EXR channels (float32, or as stored:
    :func:`read_exr_stored`).

    Looks for, in order: the named ``layer`` (e.g. ``"Combined"``), Blender's
    ``*.Combined.*`` / ``*.Image.*``, plain ``R,G,B``, any ``*.R,*.G,*.B``
    triple, and finally a single luminance channel (``Y`` or the only one).

    Returns
    -------
    rgb, alpha, prefix
        ``prefix`` is the channel-name prefix that was used ("" for plain).
    """
    candidates = []
    if layer:
        candidates.append(layer)
    candidates += ["Combined", "Image", ""]
    keys = list(channels)
    prefixes = []
    for cand in candidates:
        for key in keys:
            if key.endswith(".R") or key == "R":
                pre = key[:-1]
                named = cand and (pre == cand + "." or pre.endswith("." + cand + "."))
                if ((cand == "" and pre == "") or named) and pre not in prefixes:
                    prefixes.append(pre)
    for key in keys:  # any remaining RGB triple
        if key.endswith("R") and (key == "R" or key.endswith(".R")):
            pre = key[:-1]
            if pre not in prefixes:
                prefixes.append(pre)
    for pre in prefixes:
        if all(pre + c in channels for c in "RGB"):
            rgb = _interleaved([channels[pre + c] for c in "RGB"])
            alpha = channels.get(pre + "A")
            return rgb, None if alpha is None else _as_float32(alpha), pre
    mono = exr_find_channel(channels, "Y", "V")
    if mono is None and len(channels) == 1:
        mono = next(iter(channels))
    if mono is not None:
        y = _as_float32(channels[mono])
        return np.repeat(y[..., None], 3, axis=-1), None, mono[:-1] if mono.endswith(("Y", "V")) else ""
    raise KasumiInputError(
        "the EXR has no RGB layer (channels: " + ", ".join(sorted(channels)[:8]) + "); "
        "save the Combined pass or an RGB(A) image"
    )


def _interleaved(planes: list[NDArray[Any]]) -> NDArray[np.float32]:
    """``np.stack(planes, axis=-1)`` as float32, by OpenCV's merge where the planes are float32, or all half, of
    one shape (5 against 12 ms for 2048 px float32 RGB; half planes are merged as 16-bit codes and then converted,
    10 against 16 ms for converting each first, measured); numpy's stack otherwise."""
    import cv2

    same = all(p.shape == planes[0].shape and p.ndim == 2 for p in planes)
    if same and all(p.dtype == np.float16 for p in planes) and hasattr(cv2, "convertFp16"):
        codes = cv2.merge([np.ascontiguousarray(p).view(np.uint16) for p in planes])
        h, w = planes[0].shape
        half = codes.reshape(h, w * len(planes)).view(np.float16)
        return cast("NDArray[np.float32]", cv2.convertFp16(half).reshape(h, w, len(planes)))
    floats = [_as_float32(p) for p in planes]
    if same:
        merged = cv2.merge([np.ascontiguousarray(p) for p in floats])
        return cast("NDArray[np.float32]", merged.reshape(*floats[0].shape, len(floats)))
    return np.stack(floats, axis=-1).astype(np.float32, copy=False)
