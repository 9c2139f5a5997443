"""
What every Blender-side check module shares (imported by bpy_checks.py and its *_checks.py)
==========================================================================================

- :func:`result`: print the check's one ``RESULT {json}`` line for the pytest side.
- :func:`load_kasumi`: factory settings, then Kasumi enabled: the built extension zip
  ``$KASUMI_TEST_ZIP`` installed into ``$BLENDER_USER_RESOURCES`` as an artist installs it (a bpy
  server's checks: bpy_harness.py), else the repository's Kasumi as a local extension
  (:mod:`addon.devload`); returns ``(module name, module)``.
"""

from __future__ import annotations

import json
import os
import sys

import bpy
import devload

__all__ = ["load_kasumi", "result"]


def result(**kw) -> None:
    sys.stdout.write("RESULT " + json.dumps(kw) + "\n")
    sys.stdout.flush()


INSTALLED = "bl_ext.user_default.kasumi"
"""The module of the zip installed from Get Extensions > Install from Disk into the user repository."""


def load_kasumi():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    zip_path = os.environ.get("KASUMI_TEST_ZIP")
    if not zip_path:
        return devload.load(devload.stage())
    import addon_utils

    if INSTALLED not in {m.__name__ for m in addon_utils.modules(refresh=True)}:  # once per user folder
        bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=False)
    return devload.enable(INSTALLED, zip_path)
