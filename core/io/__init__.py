"""Image input/output (see :mod:`.images`)."""

from .images import *  # noqa: F401,F403
from .images import __all__  # noqa: F401
