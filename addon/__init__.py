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


WARM_UP_DELAY_S = 3.0
"""Seconds after register() before the estimator's heavy modules are imported
in a background thread (interactive sessions only), so register() stays fast
and the first Estimate Turbidity click does not pay about 0.4 s of imports."""


def _warm_up():
    import importlib  # noqa: PLC0415
    import threading  # noqa: PLC0415

    def work():
        for name in (".core.estimation", ".core.estimation.fit", ".core.estimation.sampling",
                     ".core.io.images", ".core.scattering"):
            try:
                importlib.import_module(name, __package__.rpartition(".")[0])
            except Exception:  # noqa: BLE001  (a warm-up must never disturb the session)
                return
        for name in ("cv2", "scipy.optimize", "colour"):
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001
                pass

    threading.Thread(target=work, name="kasumi-warm-up", daemon=True).start()
    return None  # one-shot timer


@bpy.app.handlers.persistent
def _save_pre(*args):
    from . import pipeline  # noqa: PLC0415

    pipeline.write_stale_airlight()


def register() -> None:
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    bpy.app.handlers.save_pre.append(_save_pre)
    if not bpy.app.background:
        bpy.app.timers.register(_warm_up, first_interval=WARM_UP_DELAY_S)


def unregister() -> None:
    if bpy.app.timers.is_registered(_warm_up):
        bpy.app.timers.unregister(_warm_up)
    if _save_pre in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_save_pre)
    properties.unregister_properties()
    for cls in reversed(_CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
