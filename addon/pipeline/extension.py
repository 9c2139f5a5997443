"""
The Kasumi the batch runs: the installed extension, else a checkout's own copy
==============================================================================

:func:`ensure_kasumi` returns the enabled Kasumi (``bl_ext.<repository>.kasumi``):
the user's installed extension (enabled when needed) or, in a repository
checkout only, the checkout's copy loaded as a local extension by the
developer loader (``tools/devload.py``, which the extension zip does not
carry).

Public: :func:`ensure_kasumi`, :data:`PACKAGE_ID`.
"""

from __future__ import annotations

import importlib.util
import os
import sys

__all__ = ["DEVLOAD", "PACKAGE_ID", "ensure_kasumi"]


PACKAGE_ID = "kasumi"
"""The manifest's ``id``: an installed package is ``bl_ext.<repository>.kasumi``."""


def _find_enabled():
    """``(module_name, module)`` of an enabled Kasumi extension, or ``(None, None)``."""
    import bpy

    names = list(bpy.context.preferences.addons.keys())  # a bpy collection iterates over its items, not its names
    for name in names:
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == PACKAGE_ID and name in sys.modules:
            return name, sys.modules[name]
    return None, None


def _enable_installed():
    """Enable an installed (not enabled) Kasumi extension; ``(name, module)`` or ``(None, None)``."""
    import addon_utils

    for mod in addon_utils.modules(refresh=False):
        name = mod.__name__
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == PACKAGE_ID and ".kasumi_dev." not in name:
            enabled = addon_utils.enable(name, default_set=True)
            if enabled is not None:
                return name, enabled
    return None, None


DEVLOAD = (os.path.join("tools", "devload.py"), os.path.join("addon", "devload.py"))
"""Where a checkout keeps the developer loader (relative to its root; the zip carries none)."""


def _load_repository_copy():
    """The repository's Kasumi as a local extension (a checkout only: tools/devload.py)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = next((p for p in (os.path.join(root, rel) for rel in DEVLOAD) if os.path.isfile(p)), "")
    if not path:
        raise ValueError(
            "the Kasumi extension is not installed in this Blender: install the zip "
            "(Edit > Preferences > Get Extensions > Install from Disk) and run again"
        )
    spec = importlib.util.spec_from_file_location("kasumi_devload", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    devload = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(devload)
    return devload.load(devload.stage())


def ensure_kasumi():
    """The enabled Kasumi: the user's installed extension, else a checkout's own copy."""
    name, mod = _find_enabled()
    if mod is None:
        name, mod = _enable_installed()
    if mod is None:
        name, mod = _load_repository_copy()
    return name, mod
