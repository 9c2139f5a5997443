"""Fisheye projections, pixel <-> direction and image-circle detection (see :mod:`.projection`);
equirectangular panoramas (:mod:`.equirect`); perspective photos (:mod:`.perspective`)."""

from .equirect import MIN_ASPECT, EquirectCamera  # noqa: F401
from .perspective import PerspectiveCamera  # noqa: F401
from .projection import *  # noqa: F401,F403
from .projection import __all__ as _fisheye_all

__all__ = list(_fisheye_all) + ["EquirectCamera", "MIN_ASPECT", "PerspectiveCamera"]
