"""
Image input and output
======================

- :mod:`.images`: reading (:func:`~.images.read_image`, :func:`~.images.read_sky_pixels`,
  :class:`~.images.SkyImage`); this package gathers the public names of its modules below.
- :mod:`.colour`: transfer functions and colourimetry; :mod:`.exr`: OpenEXR input;
  :mod:`.outputs`: atomic writes; :mod:`.files`: file checks shared by readers and writers.
- :mod:`.headers`: image headers (the pixel limit before decoding); :mod:`.hdr`, :mod:`.raw`,
  :mod:`.exif`, :mod:`.vignetting`: brackets, camera RAW, EXIF, vignetting.
"""

from .colour import gamma_to_linear, rgb_luminance, rgb_to_XYZ_matrix, srgb_to_linear
from .exr import exr_find_channel, exr_layer_rgba, read_exr_channels
from .headers import ImageHeader, check_image_size, check_max_pixels, read_header
from .images import (
    HDR_EXTENSIONS,
    LDR_EXTENSIONS,
    WORK_SIDE,
    CodedPixels,
    SkyImage,
    check_jpeg_complete,
    imdecode,
    read_image,
    read_sky_pixels,
    reduce_image,
    reduction_factor,
)
from .outputs import check_output_path, make_output_folder, write_bytes_atomic, write_exr, write_image, write_png

__all__ = [
    "HDR_EXTENSIONS",
    "LDR_EXTENSIONS",
    "WORK_SIDE",
    "CodedPixels",
    "ImageHeader",
    "SkyImage",
    "check_image_size",
    "check_jpeg_complete",
    "check_max_pixels",
    "check_output_path",
    "exr_find_channel",
    "exr_layer_rgba",
    "gamma_to_linear",
    "imdecode",
    "make_output_folder",
    "read_exr_channels",
    "read_header",
    "read_image",
    "read_sky_pixels",
    "reduce_image",
    "reduction_factor",
    "rgb_luminance",
    "rgb_to_XYZ_matrix",
    "srgb_to_linear",
    "write_bytes_atomic",
    "write_exr",
    "write_image",
    "write_png",
]
