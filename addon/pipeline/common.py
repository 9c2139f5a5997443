"""
What every batch step shares: the exit codes and the core beside the add-on
===========================================================================

The batch script parses and checks its options before Blender opens the
.blend or the extension is enabled, with the core that sits next to the
add-on folder (a checkout or the installed extension), loaded as a private
package (:data:`CORE_ALIAS`): the core never imports bpy, and
``core/options.py`` needs only the standard library.

Exit codes and the one-line reason of an error are the core's
(``core/errors.py``), as in the ``kasumi`` CLI: 0 success, 2 bad input,
3 impossible, 1 an internal error, 130 interrupted.

Public: :func:`core_module`, :func:`one_line`, :data:`CORE_ALIAS`,
:data:`EXIT_BAD_INPUT`, :data:`EXIT_IMPOSSIBLE`, :data:`EXIT_INTERNAL_ERROR`,
:data:`EXIT_INTERRUPTED`.
"""

from __future__ import annotations

import importlib
import os
import sys

from .loader import private_package

__all__ = [
    "CORE_ALIAS",
    "EXIT_BAD_INPUT",
    "EXIT_IMPOSSIBLE",
    "EXIT_INTERNAL_ERROR",
    "EXIT_INTERRUPTED",
    "core_module",
    "one_line",
]

CORE_ALIAS = "_kasumi_batch_core"
"""Module name of the core next to the add-on, loaded before Blender's scene (and the extension) are touched."""


def core_module(module: str = "options"):
    """A module of the core that sits next to the add-on folder (checkout or extension), as a private package.

    The core never imports bpy; ``core/options.py`` needs only the standard
    library (numpy for ``--time``), so the options are parsed and checked
    before the .blend is opened or the extension enabled.
    """
    if CORE_ALIAS not in sys.modules:
        addon = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        root = os.path.join(os.path.dirname(addon), "core")
        if not os.path.isfile(os.path.join(root, "__init__.py")):
            raise ValueError(
                f"cannot find Kasumi's core next to {addon}; run the batch.py of the installed "
                "extension or of a Kasumi checkout"
            )
        private_package(CORE_ALIAS, root)
    return importlib.import_module(f"{CORE_ALIAS}.{module}")


_ERRORS = core_module("errors")
EXIT_BAD_INPUT: int = _ERRORS.EXIT_BAD_INPUT
EXIT_IMPOSSIBLE: int = _ERRORS.EXIT_IMPOSSIBLE
EXIT_INTERNAL_ERROR: int = _ERRORS.EXIT_INTERNAL_ERROR
EXIT_INTERRUPTED: int = _ERRORS.EXIT_INTERRUPTED
"""The exit codes are the core's (``core/errors.py``), so the batch exits as the ``kasumi`` CLI does."""
one_line = _ERRORS.one_line
"""The one-line reason of an exception, the core's formatter (the CLI's and the sidebar's)."""
