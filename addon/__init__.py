"""
Kasumi for Blender
==================

The Blender side of Kasumi: the ``scene.kasumi`` settings, the operators
(Estimate Turbidity, Set Up Aerial Perspective, Re-composite, Show
Diagnostics), the sidebar panels and the "Kasumi Aerial Perspective"
compositor node group. The headless core is imported relatively
(``from ..core import ...``) and only inside operators, so :func:`register`
imports no scipy, colour-science or OpenCV.

Public: :func:`register`, :func:`unregister`.
"""

from __future__ import annotations

import bpy

from . import operators, panels, properties

__all__ = ["register", "unregister"]

_CLASSES = properties.CLASSES + operators.CLASSES + panels.CLASSES


def register() -> None:
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()


def unregister() -> None:
    properties.unregister_properties()
    for cls in reversed(_CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
