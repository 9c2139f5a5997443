"""
Upgrading .blend files made by older Kasumi versions
====================================================

Kasumi 0.1.0 built a group of another layout (Image, Distance, Airlight,
Turbidity, then 24 raw weights and rates) fed by cached-pass images. Blender
stores keyframes and drivers on group-node inputs by index
(``nodes["Kasumi Aerial Perspective"].inputs[3].default_value``), so a rebuild
that moved sockets would silently move the animation onto other inputs.
:func:`upgrade_file` therefore

1. reads the old socket names of every old Kasumi group,
2. rewrites each F-curve and driver path on a node using it from the old
   index to the new index of the same name (curves on sockets that no longer
   exist, the raw weights and rates, are removed and reported),
3. copies those curves (keys with their interpolation and handles; drivers
   with their variables), because Blender 5.x deletes the animation of a
   group node's sockets when the group's interface is rebuilt, then rebuilds
   the group in place and writes the copies back,
4. removes 0.1.0's cached-pass nodes and runs Set Up (Render Layers, the new
   group in place of the old one, same node name).

Groups with today's sockets but an older layout version (0.2's first
builds: one Math node per channel and term) are rebuilt in place on load
(:func:`rebuild_layouts`): same sockets, so nothing else changes.

Public: :func:`upgrade_file`, :func:`old_groups`, :func:`remap_paths`, :func:`rebuild_layouts`.
"""

from __future__ import annotations

import contextlib
import re

import bpy

from ...core.errors import one_line
from .. import compat
from . import node_group, wiring

__all__ = ["old_groups", "rebuild_layouts", "remap_paths", "upgrade_file"]

OLD_NODES = ("Render Passes", "Distance", "Distance Channel", "Airlight", "Background", "Over", "Frame")
"""Nodes of 0.1.0's scene tree that the new wiring replaces (names without the prefix)."""

_PATH = re.compile(r'^nodes\["((?:[^"\\]|\\.)*)"\]\.inputs\[(\d+)\](.*)$')


def old_groups() -> list:
    """Kasumi groups of an older layout, with their input names in index order."""
    out = []
    for g in bpy.data.node_groups:
        if g.bl_idname != "CompositorNodeTree" or not g.name.startswith(compat.GROUP_NAME):
            continue
        if g.get("kasumi_version", 0) >= node_group.SOCKETS_VERSION:
            continue  # today's sockets: a layout of another version is rebuilt in place (rebuild_layouts)
        names = [i.name for i in g.interface.items_tree if i.item_type == "SOCKET" and i.in_out == "INPUT"]
        out.append((g, names))
    return out


def remap_paths(tree, node_names, old_names) -> tuple[list, list]:
    """Rewrite animation paths of ``node_names`` in ``tree`` from old to new input indices.

    Returns (the curves kept, names of the removed curves' sockets).
    """
    new = {s.name: i for i, s in enumerate(node_group.INPUTS)}
    ad = tree.animation_data
    curves = compat.fcurves_of(tree) + (list(ad.drivers) if ad is not None else [])
    kept, dropped, doomed = [], [], []
    for fc in curves:
        m = _PATH.match(fc.data_path)
        if m is None or m.group(1) not in node_names:
            continue
        old = int(m.group(2))
        name = old_names[old] if old < len(old_names) else None
        if name in new:
            fc.data_path = f'nodes["{m.group(1)}"].inputs[{new[name]}]{m.group(3)}'
            kept.append(fc)
        else:
            dropped.append(name or f"input {old}")
            doomed.append(fc)
    for fc in doomed:
        _remove_curve(tree, fc)
    return kept, sorted(set(dropped))


def _remove_curve(tree, fc) -> None:
    ad = tree.animation_data
    if fc in list(ad.drivers):
        ad.drivers.remove(fc)
        return
    action = ad.action
    legacy = getattr(action, "fcurves", None)
    if legacy is not None:
        legacy.remove(fc)
        return
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(ad.action_slot)
            if bag is not None and fc in list(bag.fcurves):
                bag.fcurves.remove(fc)


_VAR_TARGET = ("id_type", "id", "data_path", "transform_type", "transform_space", "rotation_mode", "bone_target")


def _copy_curve(tree, fc) -> dict:
    """A plain copy of an F-curve (keys) or a driver, to write back after the rebuild."""
    is_driver = fc in list(tree.animation_data.drivers)
    copy = {"path": fc.data_path, "index": fc.array_index, "driver": is_driver, "extrapolation": fc.extrapolation}
    if is_driver:
        d = fc.driver
        copy.update(
            type=d.type,
            expression=d.expression,
            use_self=d.use_self,
            variables=[
                {
                    "name": v.name,
                    "type": v.type,
                    "targets": [{k: getattr(t, k) for k in _VAR_TARGET if hasattr(t, k)} for t in v.targets],
                }
                for v in d.variables
            ],
        )
    else:
        copy["keys"] = [
            {
                "co": tuple(k.co),
                "interpolation": k.interpolation,
                "left": tuple(k.handle_left),
                "right": tuple(k.handle_right),
                "left_type": k.handle_left_type,
                "right_type": k.handle_right_type,
            }
            for k in fc.keyframe_points
        ]
    return copy


def _paste_curve(tree, copy) -> None:
    """Write a :func:`_copy_curve` copy back (onto the rebuilt sockets)."""
    m = _PATH.match(copy["path"])
    node = tree.nodes.get(m.group(1)) if m else None
    if m is None or node is None:
        return
    sock, prop = node.inputs[int(m.group(2))], m.group(3).lstrip(".")
    index = copy["index"] if sock.bl_rna.properties[prop].is_array else -1
    ad = tree.animation_data
    if copy["driver"]:
        if ad is not None and ad.drivers.find(copy["path"], index=copy["index"]) is not None:
            return  # survived the rebuild (Blender 4.x keeps it)
        fc = sock.driver_add(prop, index)
        d = fc.driver
        d.type, d.expression, d.use_self = copy["type"], copy["expression"], copy["use_self"]
        for var in copy["variables"]:
            v = d.variables.new()
            v.name, v.type = var["name"], var["type"]
            for t, spec in zip(v.targets, var["targets"], strict=False):
                for k in _VAR_TARGET:  # id_type first: it decides which IDs the target accepts
                    if k in spec and spec[k] is not None:
                        with contextlib.suppress(TypeError, AttributeError):
                            setattr(t, k, spec[k])
        return
    if any(f.data_path == copy["path"] and f.array_index == copy["index"] for f in compat.fcurves_of(tree)):
        return  # survived the rebuild (Blender 4.x keeps it)
    for key in copy["keys"]:
        sock.keyframe_insert(prop, index=index, frame=key["co"][0])
    fc = next(
        (f for f in compat.fcurves_of(tree) if f.data_path == copy["path"] and f.array_index == copy["index"]), None
    )
    if fc is None:
        return
    fc.extrapolation = copy["extrapolation"]
    for k, key in zip(fc.keyframe_points, copy["keys"], strict=False):
        k.co = key["co"]
        k.interpolation = key["interpolation"]
        k.handle_left_type, k.handle_right_type = key["left_type"], key["right_type"]
        k.handle_left, k.handle_right = key["left"], key["right"]
    fc.update()


def _upgrade_scene(scene, groups) -> str:
    nt = compat.compositor_tree(scene, create=False)
    if nt is None:
        return ""
    notes, copies = [], []
    for g, names in groups:
        users = [n.name for n in nt.nodes if n.bl_idname == "CompositorNodeGroup" and n.node_tree == g]
        if not users:
            continue
        kept, dropped = remap_paths(nt, users, names)
        copies += [_copy_curve(nt, fc) for fc in kept]
        notes.append(
            f"{len(kept)} animation curve(s) kept" + (f", removed those on {', '.join(dropped)}" if dropped else "")
        )
    if not notes:
        return ""
    for name in OLD_NODES:
        n = nt.nodes.get(compat.NODE_PREFIX + name)
        if n is not None:
            nt.nodes.remove(n)
    group = wiring.group_for(scene)  # rebuilt in place: the node keeps its name, so the paths stay valid
    for n in nt.nodes:
        if (
            n.bl_idname == "CompositorNodeGroup"
            and n.node_tree is not None
            and n.node_tree != group
            and any(n.node_tree == g for g, _ in groups)
        ):
            n.node_tree = group
    for copy in copies:
        _paste_curve(nt, copy)
    wiring.setup(scene)
    return "upgraded from Kasumi 0.1.0: " + "; ".join(notes)


def rebuild_layouts() -> list:
    """Rebuild in place the groups of set-up scenes that have today's sockets but another layout version
    (a file saved by an earlier 0.2 build); returns the scene names. The sockets stay, and with them the
    keys and drivers; the maps are not touched (the camera is not evaluated yet on load)."""
    done = []
    for scene in bpy.data.scenes:
        gn = wiring.group_node(scene) if compat.SETUP_KEY in scene else None
        tree = getattr(gn, "node_tree", None)
        if gn is None or tree is None or tree.get("kasumi_version", 0) in (0, node_group.GROUP_VERSION):
            continue
        if tree.get("kasumi_version", 0) < node_group.SOCKETS_VERSION:
            continue  # 0.1.0's layout: upgrade_file's remapping
        try:
            group = wiring.group_for(scene)
        except Exception as exc:
            scene.kasumi.status = f"could not rebuild the Kasumi node group: {one_line(exc)}"
            continue
        if gn.node_tree != group:
            gn.node_tree = group
        done.append(scene.name)
    return done


def upgrade_file() -> list:
    """Upgrade every scene of the open file that uses an old Kasumi group; returns one note per scene."""
    rebuild_layouts()
    groups = old_groups()
    if not groups:
        return []
    notes = []
    for scene in bpy.data.scenes:
        try:
            note = _upgrade_scene(scene, groups)
        except Exception as exc:
            note = f"could not upgrade the Kasumi 0.1.0 compositor: {one_line(exc)}"
        if note:
            scene.kasumi.status = note
            notes.append(f"{scene.name}: {note}")
    return notes
