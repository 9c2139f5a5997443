"""
Kasumi add-on preferences
=========================

:class:`KasumiPreferences` (Edit > Preferences > Add-ons > Kasumi): what a
studio sets once rather than per scene.

- **Cache Folder**: where scenes whose own Cache field is empty keep their
  cached passes, maps and diagnostics (default ``//kasumi_cache/``, next to the
  .blend).
- **Default Camera Sensitivity**: the sensitivity a scene uses until its
  artist picks one in the Atmosphere panel (empty: the paper's Canon EOS 5D).
  Stored by name, so a longer camera list in a later version cannot shift it.
- **Sky Texture**: the world Match the Lighting builds (:data:`SKY_TEXTURE_ITEMS`): Automatic, this
  Blender's physical sky (Multiple Scattering on 5.x, Nishita on 4.x) with densities chosen to match the
  measured sky; or Preetham / Hošek–Wilkie at the measured T, where an artist picks them.

:mod:`addon.compat` reads both (:func:`addon.compat.preferences`); nothing
imports this module but the package's ``__init__``.

Public: :class:`KasumiPreferences`, :data:`CLASSES`, :data:`DEFAULT_CACHE_DIR`, :data:`SKY_TEXTURE_ITEMS`.
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, StringProperty

from .. import compat
from .properties import PATH_OPTIONS, camera_names

__all__ = ["CLASSES", "DEFAULT_CACHE_DIR", "SKY_TEXTURE_ITEMS", "KasumiPreferences"]

DEFAULT_CACHE_DIR = "//kasumi_cache/"
"""The cache folder when neither the scene nor the preferences name one: next to the .blend."""

SKY_TEXTURE_ITEMS = (
    (
        "AUTO",
        "Automatic",
        "This Blender's physical sky (Multiple Scattering on 5.x, Nishita on 4.x), its densities chosen to match "
        "the measured sky",
    ),
    ("PREETHAM", "Preetham", "Blender's Preetham Sky Texture at the measured T (Legacy in Blender 5)"),
    ("HOSEK_WILKIE", "Hošek–Wilkie", "Blender's Hosek / Wilkie Sky Texture at the measured T (Legacy in Blender 5)"),
)
"""The Sky Texture preference: identifier, label, tooltip (Match the Lighting reads the identifier)."""


def _search_cameras(self, context, edit_text):
    """Camera names containing the typed text (case-insensitive), for the preference's search field."""
    text = (edit_text or "").lower()
    return [n for n in camera_names() if text in n.lower()]


def _check_camera(self, context):
    """An unknown name is cleared (the scene default stays the paper's camera), never kept half-valid."""
    name = (self.default_camera or "").strip()
    if name and name not in camera_names() and not name.lower().endswith(".csv"):
        self.default_camera = ""


class KasumiPreferences(bpy.types.AddonPreferences):
    """Kasumi's studio-wide settings"""

    bl_idname = compat.ADDON_ID

    cache_dir: StringProperty(
        name="Cache Folder",
        subtype="DIR_PATH",
        default=DEFAULT_CACHE_DIR,
        options=PATH_OPTIONS,
        description="Folder for cached render passes, maps and diagnostics of scenes whose own Cache field is "
        "empty (// is relative to each .blend)",
    )
    default_camera: StringProperty(
        name="Default Camera Sensitivity",
        default="",
        search=_search_cameras,
        update=_check_camera,
        description="Spectral sensitivity new scenes use until one is chosen in the Atmosphere panel "
        "(empty: the paper's Canon EOS 5D)",
    )
    sky_texture: EnumProperty(
        name="Sky Texture",
        items=SKY_TEXTURE_ITEMS,
        default="AUTO",
        options=set(),
        description="The sky Match the Lighting builds in its world",
    )

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "cache_dir")
        layout.prop(self, "default_camera")
        layout.prop(self, "sky_texture")


CLASSES = (KasumiPreferences,)
