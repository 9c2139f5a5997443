"""
A folder loaded as a private package
====================================

The batch runs before Blender has enabled any Kasumi: ``addon/batch.py`` loads ``pipeline/`` beside it, and
the pipeline loads the core beside the add-on, each as a package under a private module name
(:func:`private_package`). Standard library only, and no import of its own package: batch.py loads this
module by its path before any package exists.

Public: :func:`private_package`.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from types import ModuleType

__all__ = ["private_package"]


def private_package(alias: str, root: str, module: str = "") -> ModuleType:
    """The package in folder ``root`` as module ``alias`` (loaded once per process), or its ``module``."""
    if alias not in sys.modules:
        init = os.path.join(root, "__init__.py")
        spec = importlib.util.spec_from_file_location(alias, init, submodule_search_locations=[root])
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {init} as a package")
        pkg = importlib.util.module_from_spec(spec)
        sys.modules[alias] = pkg
        try:
            spec.loader.exec_module(pkg)
        except BaseException:
            del sys.modules[alias]
            raise
    return importlib.import_module(f"{alias}.{module}") if module else sys.modules[alias]
