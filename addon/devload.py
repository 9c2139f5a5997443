"""
Load the repository's Kasumi as a Blender extension without building a zip
==========================================================================

The extension package is ``kasumi/`` holding ``blender_manifest.toml``,
``__init__.py`` (``addon/extension_init.py``), ``addon/`` and ``core/``.
:func:`stage` lays that out with symlinks (copies where links fail) in a
folder; :func:`load` registers the folder as a local extension repository and
enables ``bl_ext.<module>.kasumi`` exactly as an installed extension would be
(relative imports, ``__package__``). Developer-only: it never ships in the extension zip (the
batch script finds an installed Kasumi itself and uses this module only in a
repository checkout).

This module must not import anything from the package: batch.py and the tests
import it by file path before the package exists.

Public: :data:`PACKAGE_ID`, :data:`DEV_REPO_MODULE`, :func:`repo_root`,
:func:`stage`, :func:`load`, :func:`enable`.
"""

from __future__ import annotations

import os
import shutil
import tempfile

__all__ = ["DEV_REPO_MODULE", "PACKAGE_ID", "enable", "load", "repo_root", "stage"]

PACKAGE_ID = "kasumi"
"""The manifest's ``id``: the package is ``bl_ext.<repository module>.kasumi``."""

DEV_REPO_MODULE = "kasumi_dev"
"""Module name of the local extension repository used for the repo copy."""


def repo_root() -> str:
    """The repository root (the folder holding blender_manifest.toml)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _place(src: str, dst: str) -> None:
    if os.path.islink(dst) and os.readlink(dst) == src:
        return  # staged already (another process may be using it right now)
    if os.path.lexists(dst):
        if os.path.islink(dst) or os.path.isfile(dst):
            os.unlink(dst)
        else:
            shutil.rmtree(dst)
    try:
        os.symlink(src, dst, target_is_directory=os.path.isdir(src))
    except FileExistsError:  # a concurrent stage() of the same repository won the race
        if not (os.path.islink(dst) and os.readlink(dst) == src):
            raise
    except OSError:  # no symlinks (Windows without developer mode): copy
        if os.path.isdir(src):
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dst)


def stage(directory: str | None = None, root: str | None = None) -> str:
    """Lay out ``<directory>/kasumi/`` from the repository; returns ``directory``.

    ``directory`` defaults to one temporary folder per repository and user,
    reused by every later call (a fresh folder per batch run or test process
    would pile up in the temp folder: the processes end with ``os._exit``).
    """
    root = root or repo_root()
    if directory is None:
        import hashlib

        user = str(os.getuid()) if hasattr(os, "getuid") else os.environ.get("USERNAME", "")
        key = hashlib.sha1(f"{os.path.abspath(root)}|{user}".encode()).hexdigest()[:12]
        directory = os.path.join(tempfile.gettempdir(), f"kasumi_ext_{key}")
        os.makedirs(directory, mode=0o700, exist_ok=True)
        if hasattr(os, "getuid") and (os.stat(directory).st_uid != os.getuid() or os.path.islink(directory)):
            directory = tempfile.mkdtemp(prefix="kasumi_ext_")  # not ours: never import code from it
    pkg = os.path.join(directory, PACKAGE_ID)
    os.makedirs(pkg, exist_ok=True)
    _place(os.path.join(root, "blender_manifest.toml"), os.path.join(pkg, "blender_manifest.toml"))
    _place(os.path.join(root, "addon", "extension_init.py"), os.path.join(pkg, "__init__.py"))
    _place(os.path.join(root, "addon"), os.path.join(pkg, "addon"))
    _place(os.path.join(root, "core"), os.path.join(pkg, "core"))
    return directory


def load(directory: str, module: str = DEV_REPO_MODULE):
    """Enable the staged package in ``directory`` as ``bl_ext.<module>.kasumi``.

    Returns ``(module_name, module)``.
    """
    import bpy

    repos = bpy.context.preferences.extensions.repos
    repo = next((r for r in repos if r.module == module), None)
    if repo is None:
        repo = repos.new(name=module, module=module, custom_directory=directory, source="USER")
    elif os.path.abspath(repo.custom_directory) != os.path.abspath(directory):
        repo.use_custom_directory = True
        repo.custom_directory = directory
    return enable(f"bl_ext.{module}.{PACKAGE_ID}", directory)


def enable(name: str, where: str):
    """Enable the add-on module ``name`` (found in ``where``, for the error); returns ``(name, module)``.

    Raises what its registration raised, or RuntimeError when Blender enabled nothing."""
    import addon_utils

    mod = addon_utils.enable(name, default_set=True, handle_error=_raise)
    if mod is None:
        raise RuntimeError(f"could not enable {name} from {where}")
    return name, mod


def _raise(exc):
    raise exc
