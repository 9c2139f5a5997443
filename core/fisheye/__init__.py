"""Fisheye projections, pixel <-> direction and image-circle detection (see :mod:`.projection`)."""

from .projection import *  # noqa: F401,F403
from .projection import __all__  # noqa: F401
