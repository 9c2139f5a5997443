"""
The sidebar's words, read from Blender's own registry (test_words.py)
=====================================================================

:func:`check_words` walks every registered Kasumi property (the scene settings, the preferences, every
operator's properties) and every Kasumi operator, as Blender shows them in tooltips, and reports what it
found; the pytest side holds the rules (one sentence, <= 160 characters, no line break, no command-line
flag, a unit where the value has one, no keyframe dot on a setting that must not vary over time).
"""

from __future__ import annotations

import bpy
from check_io import load_kasumi, result

__all__ = ["check_words"]


def _props(struct, base=None) -> list:
    """The properties ``struct`` (an RNA struct or an instance) declares, those of ``base`` left out."""
    rna = getattr(struct, "bl_rna", struct)
    inherited = {p.identifier for p in base.bl_rna.properties} if base is not None else set()
    out = []
    for p in rna.properties:
        if p.identifier == "rna_type" or p.identifier in inherited:
            continue
        out.append(
            {
                "id": p.identifier,
                "name": p.name,
                "description": p.description,
                "type": p.type,
                "subtype": p.subtype,
                "unit": getattr(p, "unit", "NONE"),
                "animatable": bool(p.is_animatable),
                "hidden": bool(p.is_hidden),
                "readonly": bool(p.is_readonly),
            }
        )
    return out


def check_words(args):
    name, _mod = load_kasumi()
    scene = bpy.context.scene
    groups = {"scene.kasumi": _props(scene.kasumi)}
    prefs = bpy.context.preferences.addons[name].preferences
    groups["preferences"] = _props(prefs, bpy.types.AddonPreferences)
    operators = {}
    for ident in dir(bpy.ops.kasumi):
        rna = getattr(bpy.ops.kasumi, ident).get_rna_type()  # what the tooltip and the redo panel show
        operators[f"kasumi.{ident}"] = {"label": rna.name, "description": rna.description}
        groups[f"operator kasumi.{ident}"] = _props(rna, bpy.types.OperatorProperties)
    panels = {
        ident: getattr(bpy.types, ident).bl_rna.description
        for ident in dir(bpy.types)
        if ident.startswith("KASUMI_PT_")
    }
    result(groups=groups, operators=operators, panels=panels)
