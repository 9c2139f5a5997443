"""
Kasumi for Blender
==================

The Blender side of Kasumi: the ``scene.kasumi`` settings, the operators
(Estimate Turbidity, Set Up Aerial Perspective, Re-composite, Show
Diagnostics), the sidebar panels and the "Kasumi Aerial Perspective"
compositor node group. The headless core is imported relatively
(``from ..core import ...``) and only inside operators, so neither
:func:`register` nor opening Blender imports OpenCV, OpenEXR, scipy or
colour-science: they load on the first action that needs them (about 0.4 s
once, on the first Estimate Turbidity), never in the background.

Public: :func:`register`, :func:`unregister`.
"""

from __future__ import annotations

import bpy

from . import operators, panels, properties

__all__ = ["register", "unregister"]

_CLASSES = properties.CLASSES + operators.CLASSES + panels.CLASSES


@bpy.app.handlers.persistent
def _save_pre(*args):
    from . import pipeline  # noqa: PLC0415

    pipeline.write_stale_airlight()


def register() -> None:
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    bpy.app.handlers.save_pre.append(_save_pre)


def unregister() -> None:
    if _save_pre in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_save_pre)
    properties.unregister_properties()
    for cls in reversed(_CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
