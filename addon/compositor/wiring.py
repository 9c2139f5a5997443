"""
Set Up and Remove: wire the node group into the scene's compositor
==================================================================

:func:`setup` adds "Kasumi Aerial Perspective" where :func:`plan` says,
decided before anything changes:

- the artist's plate comp (the render reaches the Foreground of an Alpha
  Over): the group goes on the link into that Foreground and gives its Layer
  output (the hazed render and its alpha); the artist's Over lays it over
  the plate. Never after an Alpha Over;
- no plate comp: the group goes before the Composite (4.x) or Group Output
  (5.x) and the Viewers fed like it, taking what fed them, and gives its
  Image (over Kasumi's plate, if any);
- a node that mixes the render with another image before any Over (a Mix, a
  Z Combine), or an output fed by something other than the render: refused
  with one line naming the node and saying how to wire the group by hand; a
  Kasumi group node already wired (by Set Up or by the artist) keeps its
  wiring.

Every node Kasumi adds carries the ID property :data:`MARK` (its role), so the
group node is found by its mark whatever its name, and Update
(:func:`refresh`) and :func:`remove` touch only marked nodes and the links
Kasumi made. The artist's links Set Up replaced are recorded (node names and
socket identifiers) and Remove puts them back, so the tree is the one Set Up
found; nodes the artist added since stay (linked to what fed the group).
Remove on a scene Kasumi never changed does nothing.

Set Up also

- enables what the group needs: the Z pass of the view layer, film
  transparency, compositing (and, with an animated camera, Lock Interface so
  the per-frame maps are written safely during Ctrl+F12);
- drives the group's Turbidity from the sidebar's T, Observer Height from
  the camera's world height (or the sidebar's h0) and Metres per Unit from the
  unit scale (single-property or simple-expression drivers, which work with
  auto-run scripts off);
- prepares the per-camera maps (:mod:`addon.compositor.view_maps`);
- records every setting, link and driver it changed in the scene
  (:data:`compat.SETUP_KEY`), so :func:`remove` restores them.

It refuses scenes (or compositor trees) linked from a library, never renders
and never touches colour management: the group works in scene-linear, so an
EXR is the same under AgX, Filmic and Standard; :func:`colour_warning` says
when a view transform would tone-map a display-referred plate again.

Keys live in one place: when the artist has keyed or driven the group's
Turbidity (or any other) socket, Set Up leaves it alone and the sidebar shows
that socket (:func:`turbidity_owner`).

Public: :func:`setup`, :func:`plan`, :func:`remove`, :func:`touched`,
:func:`refresh`, :func:`is_set_up`, :func:`is_kasumi`, :func:`group_node`,
:func:`render_layer`, :func:`check_scene`, :func:`turbidity_owner`,
:func:`colour_warning`, :data:`GROUP_NODE`, :data:`MARK`.
"""

from __future__ import annotations

import contextlib
import json

import bpy

from ...core import options
from ...core.errors import KasumiInputError
from .. import compat
from . import node_group, view_maps

__all__ = [
    "ADOPTED",
    "GROUP_NODE",
    "MARK",
    "check_scene",
    "colour_warning",
    "gamma_preview",
    "group_for",
    "group_node",
    "is_kasumi",
    "is_set_up",
    "plan",
    "refresh",
    "remove",
    "render_layer",
    "setup",
    "setup_steps",
    "touched",
    "turbidity_owner",
]

GROUP_NODE = "Aerial Perspective"
"""The group node's name in the scene tree (with :data:`compat.NODE_PREFIX`)."""

_T, _H, _AIR, _UNIT = (
    node_group.input_index(n) for n in ("Turbidity", "Observer Height", "Airlight", "Metres per Unit")
)


# ------------------------------------------------------------------ state
MARK = "kasumi"
"""Node ID property: the role of a scene-tree node Kasumi made (``"group"``, ``"view"`` ...)."""

ADOPTED = "kasumi_adopted"
"""Node ID property: a Kasumi group node the artist placed by hand (Remove keeps it)."""

SCHEME = 2
"""Record layout: 2 = nodes marked with :data:`MARK`; older records knew Kasumi's nodes by name only."""

_LEGACY_ROLES = {
    "Aerial Perspective": "group",
    "View": "view",
    "View Channels": "view_channels",
    "Plate": "plate",
    "Sky Reference": "sky_reference",
    "Render Layers": "render_layers",
    "Composite": "output",
    "Output": "output",
    "Viewer": "viewer",
}
"""Roles of the nodes an unmarked (older) set-up made, by name without the prefix."""


def _record(scene) -> dict:
    rec = json.loads(scene.get(compat.SETUP_KEY, "{}") or "{}")
    for k, empty in (("settings", {}), ("links", []), ("drivers", []), ("created", []), ("made", [])):
        rec.setdefault(k, empty)
    return rec


def _save(scene, rec) -> None:
    rec["scheme"] = SCHEME
    scene[compat.SETUP_KEY] = json.dumps(rec)


def _mark_legacy(scene, nt) -> None:
    """Files set up before nodes were marked: Kasumi's nodes are those with its name prefix."""
    if nt is None or compat.SETUP_KEY not in scene or _record(scene).get("scheme") == SCHEME:
        return
    for n in nt.nodes:
        if n.name.startswith(compat.NODE_PREFIX) and MARK not in n:
            n[MARK] = _LEGACY_ROLES.get(n.name[len(compat.NODE_PREFIX) :], "legacy")


def is_kasumi(node) -> bool:
    """True for a node Kasumi made in a scene tree (not one the artist placed)."""
    return MARK in node and not node.get(ADOPTED)


def _group_nodes(nt) -> list:
    return [n for n in nt.nodes if n.bl_idname == "CompositorNodeGroup" and n.get(MARK) == "group"]


def is_set_up(scene) -> bool:
    """True when Set Up ran on this scene and its group node is still there."""
    return compat.SETUP_KEY in scene and group_node(scene) is not None


def group_node(scene):
    """The Kasumi group node of the scene's compositor (found by its mark, whatever its name), or None."""
    nt = compat.compositor_tree(scene, create=False)
    if nt is None:
        return None
    marked = _group_nodes(nt)
    if not marked:  # a file set up before nodes were marked (0.1.0 included): Kasumi's node by its name
        n = nt.nodes.get(compat.NODE_PREFIX + GROUP_NODE)
        marked = [n] if n is not None and n.bl_idname == "CompositorNodeGroup" and _is_kasumi_tree(n) else []
    if not marked:
        return None
    return next((n for n in marked if n.name == compat.NODE_PREFIX + GROUP_NODE), marked[0])


def _kasumi_node(nt, kind: str, role: str, name: str, location):
    """Kasumi's node of ``role`` in ``nt`` (found by its mark), created and marked if missing."""
    n = next((x for x in nt.nodes if x.get(MARK) == role), None)
    if n is not None and n.bl_idname != kind:
        nt.nodes.remove(n)
        n = None
    if n is None:
        n = nt.nodes.new(kind)
        n.name = n.label = compat.NODE_PREFIX + name
        n.location = location
        n[MARK] = role
    return n


def _change(scene, rec, changes, owner_path: str, attr: str, value, label: str) -> None:
    owner = scene.path_resolve(owner_path) if owner_path else scene
    old = getattr(owner, attr)
    if old == value:
        return
    rec["settings"].setdefault(f"{owner_path}|{attr}", old)
    setattr(owner, attr, value)
    changes.append(f"{label}: {old} → {value}")


# ------------------------------------------------------------------ checks
def render_layer(scene):
    """The view layer Kasumi hazes: the active one if it renders, else the first that does."""
    active = getattr(bpy.context, "view_layer", None)
    if active is not None and scene.view_layers.get(active.name) == active and active.use:
        return active
    layer = next((vl for vl in scene.view_layers if vl.use), None)
    if layer is None:
        raise KasumiInputError(f"scene {scene.name!r} has no view layer enabled for rendering")
    return layer


def _linked(scene):
    """What of the scene's compositing data comes from a library (changes to it would be lost), or None."""
    if scene.library is not None:
        return f"scene {scene.name!r} is linked from {scene.library.filepath!r}"
    nt = compat.compositor_tree(scene, create=False)
    if nt is not None and nt.library is not None:
        return f"the compositor node tree {nt.name!r} is linked from {nt.library.filepath!r}"
    return None


def check_scene(scene) -> None:
    """One-line errors for what the group cannot serve (before anything changes)."""
    linked = _linked(scene)
    if linked:
        raise KasumiInputError(
            f"{linked}: Kasumi's changes would be lost on reload; make it local first "
            "(Make Local in the Outliner's right-click menu)"
        )
    view_maps.camera_view_dict(scene)  # a perspective scene camera
    check_observer_height(scene)
    r = scene.render
    if r.use_border and r.use_crop_to_border:
        raise KasumiInputError(
            "Output > Format: Crop to Render Region is on, but Kasumi's maps cover the whole "
            "frame; turn Crop off (a render region alone is fine)"
        )
    render_layer(scene)


def observer_height_problem(scene) -> str:
    """Why h0 (the camera's height, or Observer Height) is outside the core's range, or "" when it is inside."""
    from ...core import options as O

    h = compat.observer_height(scene)
    try:
        O.check_value(O.option("height_m"), h)
    except Exception:
        whose = (
            "the camera's height" if scene.kasumi.height_from_camera and scene.camera is not None else "Observer Height"
        )
        return f"{whose} {h:g} m (the observer height h0) is outside [{O.HEIGHT_MIN_M:g}, {O.HEIGHT_MAX_M:g}] m"
    return ""


def check_observer_height(scene) -> None:
    """The batch's refusal of an h0 outside the core's range, in the sidebar's words."""
    problem = observer_height_problem(scene)
    if problem:
        raise KasumiInputError(f"{problem}; turn off Height from Camera and type an Observer Height")


def colour_warning(scene) -> str:
    """A warning when the view transform would tone-map a display-referred background photo again."""
    import os

    bg = compat.background_photo(scene)
    vt = scene.view_settings.view_transform
    if not bg or vt == "Standard" or os.path.splitext(bg)[1].lower() in (".exr", ".hdr"):
        return ""
    return (
        f"the view transform is {vt}: PNG/JPEG output tone-maps the photo again (EXR output is "
        "unaffected); use Standard View to keep the plate as shot"
    )


_rules: dict = {}


def gamma_preview(scene, distance_m: float = 1000.0):
    """The group's attenuation Γ (R, G, B) at ``distance_m`` for the scene's T, h0 and camera, or None when
    T or h0 is outside the model (the sidebar shows it beside T; one rule per camera, cached)."""
    from ...core.errors import KasumiError
    from ...core.scattering.node_rule import node_rule, rule_gamma

    camera = compat.camera_source(scene.kasumi)
    owner, prop = turbidity_owner(scene)
    try:
        if camera not in _rules:
            _rules.clear()  # one camera at a time is what a sidebar shows
            _rules[camera] = node_rule(camera)
        g = rule_gamma(_rules[camera], float(getattr(owner, prop)), compat.observer_height(scene), distance_m)
    except (KasumiError, OSError, ValueError):
        return None
    return tuple(float(v) for v in g)


# ------------------------------------------------------------------ the group
def group_for(scene):
    """The node group for the scene's camera sensitivity and working space."""
    from ...core.scattering.node_rule import node_rule

    st = scene.kasumi
    camera = compat.camera_source(st)
    matrix = compat.working_space_matrix()
    identity = matrix == [[float(i == j) for j in range(3)] for i in range(3)]
    rule = node_rule(camera, matrix=None if identity else matrix)
    default = camera == options.option("camera").default
    parts = ([] if default else [bpy.path.basename(camera) or camera]) + (
        [] if identity else [compat.working_space_name()]
    )
    return node_group.ensure_group(rule, matrix, ", ".join(parts))


def _path(gn, index: int) -> str:
    return f'nodes["{bpy.utils.escape_identifier(gn.name)}"].inputs[{index}].default_value'


def animated_by_artist(scene, gn, index: int, array_index: int = -1, rec=None) -> bool:
    """True when an F-curve or driver not made by Kasumi animates group input ``index``."""
    nt = gn.id_data
    mine = [tuple(d) for d in (rec or _record(scene))["drivers"]]
    ad = nt.animation_data
    curves = compat.fcurves_of(nt) + (list(ad.drivers) if ad is not None else [])
    for fc in curves:
        ours = fc.data_path == _path(gn, index) and (array_index < 0 or fc.array_index == array_index)
        if ours and ((index, fc.array_index) not in mine or fc in compat.fcurves_of(nt)):
            return True
    return False


def turbidity_owner(scene):
    """(data, property name) the sidebar shows as T: the group socket when the artist animates it there."""
    gn = group_node(scene)
    if gn is not None and animated_by_artist(scene, gn, _T):
        return gn.inputs[_T], "default_value"
    return scene.kasumi, "turbidity"


# ------------------------------------------------------------------ drivers
def _variable(d, name: str, scene, data_path: str):
    v = d.variables.new()
    v.name = name
    v.type = "SINGLE_PROP"
    v.targets[0].id_type = "SCENE"
    v.targets[0].id = scene
    v.targets[0].data_path = data_path
    return v


def _driver(scene, gn, rec, index: int, array_index: int = -1):
    """A fresh driver of Kasumi's on input ``index`` (None when the artist animates that input)."""
    if animated_by_artist(scene, gn, index, array_index, rec):
        return None
    sock = gn.inputs[index]
    fc = sock.driver_add("default_value") if array_index < 0 else sock.driver_add("default_value", array_index)
    d = fc.driver
    for v in list(d.variables):
        d.variables.remove(v)
    entry = [index, fc.array_index]
    if entry not in rec["drivers"]:
        rec["drivers"].append(entry)
    return d


def _height_target(scene):
    cam = scene.camera
    return cam if scene.kasumi.height_from_camera and cam is not None else None


def height_driver_current(scene, gn) -> bool:
    """True when the Observer Height driver follows what the sidebar asks (camera or h0)."""
    ad = gn.id_data.animation_data
    fc = ad.drivers.find(_path(gn, _H)) if ad is not None else None
    if fc is None:
        return False
    cam, names = _height_target(scene), [v.name for v in fc.driver.variables]
    if cam is None:
        return names == ["h"]
    return names == ["z", "u"] and fc.driver.variables[0].targets[0].id == cam


def _height_driver(scene, gn, rec) -> None:
    """Observer Height = camera world Z x unit scale (or the sidebar's h0)."""
    if height_driver_current(scene, gn) or animated_by_artist(scene, gn, _H, -1, rec):
        return
    d = _driver(scene, gn, rec, _H)
    cam = _height_target(scene)
    if cam is not None:
        d.type = "SCRIPTED"
        v = d.variables.new()
        v.name, v.type = "z", "TRANSFORMS"
        v.targets[0].id = cam
        v.targets[0].transform_type = "LOC_Z"
        v.targets[0].transform_space = "WORLD_SPACE"
        _variable(d, "u", scene, "unit_settings.scale_length")
        d.expression = "z * u"
    else:
        d.type = "AVERAGE"
        _variable(d, "h", scene, "kasumi.height_m")


def add_drivers(scene, gn, rec) -> list:
    """Kasumi's drivers on the group node; returns the sockets left to the artist's animation."""
    left = []
    for index, path, name in ((_T, "kasumi.turbidity", "T"), (_UNIT, "unit_settings.scale_length", "u")):
        d = _driver(scene, gn, rec, index)
        if d is None:
            left.append(gn.inputs[index].name)
            continue
        d.type = "AVERAGE"
        _variable(d, name, scene, path)
    for c in range(3):
        d = _driver(scene, gn, rec, _AIR, c)
        if d is None:
            left.append(f"Airlight[{c}]")
            continue
        d.type = "AVERAGE"
        _variable(d, "c", scene, f"kasumi.airlight_color[{c}]")
    _height_driver(scene, gn, rec)
    return left


def _remove_drivers(gn, rec) -> None:
    for index, array_index in rec["drivers"]:
        with contextlib.suppress(TypeError, IndexError, RuntimeError):
            gn.inputs[index].driver_remove("default_value", array_index)
    rec["drivers"] = []


# ------------------------------------------------------------------ where the group goes
def _final_output(nt, rec, create: bool = True):
    """The tree's active final output (Composite on 4.x, Group Output on 5.x), created if missing."""
    if compat.IS50:
        outs = [n for n in nt.nodes if n.bl_idname == "NodeGroupOutput"]
        out = next((n for n in outs if n.is_active_output), outs[0] if outs else None)
        if not create:
            return out
        if not any(i.item_type == "SOCKET" and i.in_out == "OUTPUT" for i in nt.interface.items_tree):
            nt.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
            rec["created"].append("interface:Image")
        return out or _kasumi_node(nt, "NodeGroupOutput", "output", "Output", (900.0, 0.0))
    outs = [n for n in nt.nodes if n.bl_idname == "CompositorNodeComposite"]
    out = next((n for n in outs if not n.mute), None)
    if out is None and create:
        out = _kasumi_node(nt, "CompositorNodeComposite", "output", "Composite", (900.0, 0.0))
    return out


def _layer_nodes(nt, scene, layer) -> list:
    """The Render Layers nodes of ``layer`` in ``nt`` (the artist's and Kasumi's)."""
    if nt is None:
        return []
    return [
        n
        for n in nt.nodes
        if n.bl_idname == "CompositorNodeRLayers" and n.layer == layer.name and n.scene in (None, scene)
    ]


def _render_layers(nt, scene, layer):
    """A Render Layers node of ``layer`` (the artist's, else Kasumi's)."""
    found = _layer_nodes(nt, scene, layer)
    if found:
        return next((n for n in found if not is_kasumi(n)), found[0])
    rl = _kasumi_node(nt, "CompositorNodeRLayers", "render_layers", "Render Layers", (-600.0, 0.0))
    rl.scene = scene
    rl.layer = layer.name
    return rl


def _is_foreground(node, sock) -> bool:
    """True when ``sock`` is the Foreground of an Alpha Over (4.x: the second Image input)."""
    if node.bl_idname != "CompositorNodeAlphaOver":
        return False
    fg = node.inputs.get("Foreground") if compat.IS50 else node.inputs[2]
    return fg is not None and sock.identifier == fg.identifier


def _downstream(starts) -> set:
    """Names of every node reached from the sockets ``starts`` (input sockets) along links."""
    seen, todo = set(), [s.node for s in starts]
    while todo:
        n = todo.pop()
        if n.name in seen:
            continue
        seen.add(n.name)
        todo += [lk.to_node for o in n.outputs for lk in o.links if not lk.is_muted]
    return seen


def _merge_input(node, beauty: set, rl_names: set):
    """An RGBA input of ``node`` fed by an image that is not the render (a plate, an overlay), or None."""
    for s in node.inputs:
        if s.type != "RGBA" or not s.enabled:
            continue
        for lk in s.links:
            if not lk.is_muted and lk.from_node.name not in beauty and lk.from_node.name not in rl_names:
                return s
    return None


def _refusal(node, what: str) -> KasumiInputError:
    return KasumiInputError(
        f"Set Up cannot tell where your compositor lays the render over the plate: node {node.name!r} "
        f"({node.bl_label}) {what}. Lay the render over the plate with an Alpha Over (render into Foreground, "
        "plate into Background) and run Set Up again, or wire the group yourself (Add > Group > "
        f"{compat.GROUP_NAME}): Render Layers Image and Depth into its Image and Depth, its Layer output "
        "where the render went; Set Up then keeps your wiring"
    )


def _walk(starts, beauty: set, rl_names: set) -> list:
    """Follow the render from the input sockets ``starts``; returns the Alpha Over Foregrounds it reaches.

    Raises (a refusal) at the first node that mixes the render with another image before an Over.
    """
    found, seen, todo = [], set(), list(starts)
    while todo:
        sock = todo.pop()
        n = sock.node
        if _is_foreground(n, sock):
            found.append(sock)
            continue
        if n.name in seen or is_kasumi(n):
            continue
        seen.add(n.name)
        if _merge_input(n, beauty, rl_names) is not None:
            raise _refusal(n, "mixes it with another image")
        todo += [lk.to_socket for o in n.outputs for lk in o.links if not lk.is_muted]
    return found


def _ident(sock) -> list:
    return [sock.node.name, sock.identifier]


def _over_plan(fgs) -> dict:
    """The group on the link into the Over's Foreground: it takes what fed it and gives its Layer."""
    src = fgs[0].links[0].from_socket
    for fg in fgs[1:]:
        if fg.links[0].from_socket != src:
            raise _refusal(fg.node, "gets the render through other nodes than another Alpha Over does")
    return {"mode": "layer", "source": _ident(src), "targets": [_ident(fg) for fg in fgs]}


def _output_plan(nt, layer, beauty: set, rl_names: set) -> dict:
    """No plate comp: the group goes before the final output (and the Viewers fed like it), as its Image."""
    out = _final_output(nt, None, create=False) if nt is not None else None
    if out is None or not out.inputs[0].is_linked:
        return {"mode": "image", "source": None, "targets": []}
    src = out.inputs[0].links[0].from_socket
    if is_kasumi(src.node):
        return {"mode": "image", "source": None, "targets": []}
    if src.node.name not in beauty | rl_names:
        raise _refusal(src.node, f"feeds the compositor's output but not from the render of view layer {layer.name!r}")
    fed = [
        n.inputs[0]
        for n in nt.nodes
        if n.bl_idname == "CompositorNodeViewer" and n.inputs[0].is_linked and n.inputs[0].links[0].from_socket == src
    ]
    return {"mode": "image", "source": _ident(src), "targets": [_ident(s) for s in [out.inputs[0], *fed]]}


def plan(scene, layer) -> dict:
    """Where Set Up puts the group, decided before anything changes; raises a one-line refusal.

    Returns ``{"mode", "source", "targets"}`` (nodes by name and socket
    identifier): ``keep`` when the group is already wired (Set Up keeps that
    wiring); ``layer`` when the render reaches an Alpha Over's Foreground (the
    artist's plate comp): the group takes what fed the Foreground and gives it
    the group's Layer, so the artist's Over lays the hazed render over the
    plate; ``image`` otherwise: the group takes what fed the final output (the
    artist's chain, else Render Layers) and gives it its Image (over Kasumi's
    plate, if any).
    """
    nt = compat.compositor_tree(scene, create=False)
    gn = group_node(scene) if nt is not None else None
    if nt is not None and gn is None:
        gn = next((n for n in nt.nodes if n.bl_idname == "CompositorNodeGroup" and _is_kasumi_tree(n)), None)
    if gn is not None and (gn.inputs["Image"].is_linked or any(o.is_linked for o in gn.outputs)):
        return {"mode": "keep", "source": None, "targets": []}
    rls = _layer_nodes(nt, scene, layer)
    starts = [lk.to_socket for rl in rls for lk in rl.outputs["Image"].links if not is_kasumi(lk.to_node)]
    rl_names = {rl.name for rl in rls}
    beauty = _downstream(starts)
    fgs = _walk(starts, beauty, rl_names)
    return _over_plan(fgs) if fgs else _output_plan(nt, layer, beauty, rl_names)


def _is_kasumi_tree(node) -> bool:
    tree = getattr(node, "node_tree", None)
    return tree is not None and tree.get("kasumi_key") is not None


def _adopt_group(nt, scene):
    """The group node: Kasumi's (by its mark), else one the artist placed (adopted), else a new one."""
    gn = group_node(scene)
    if gn is None:
        gn = next((n for n in nt.nodes if n.bl_idname == "CompositorNodeGroup" and _is_kasumi_tree(n)), None)
        if gn is not None:
            gn[ADOPTED] = True
    if gn is None:
        gn = _kasumi_node(nt, "CompositorNodeGroup", "group", GROUP_NODE, (0.0, 0.0))
        gn.width = 240.0
    gn[MARK] = "group"
    return gn


# ------------------------------------------------------------------ the tree
def _link(nt, src, dst, rec) -> None:
    """Link ``src`` -> ``dst``; a link it replaces into an artist's node is remembered for Remove."""
    for lk in list(dst.links):
        if lk.from_socket == src:
            return
        if not is_kasumi(lk.to_node) and not is_kasumi(lk.from_node):
            rec["links"].append([lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, dst.identifier])
    if not dst.links and not is_kasumi(dst.node):
        rec["made"].append([dst.node.name, dst.identifier])
    compat.link(nt, src, dst)


def _image_node(nt, role: str, name: str, image, target, location):
    """Kasumi's Image node of a prepared image linked to ``target`` (removed when there is no image)."""
    n = next((x for x in nt.nodes if x.get(MARK) == role), None)
    if image is None:
        if n is not None:
            nt.nodes.remove(n)
        for lk in list(target.links) if target is not None else ():
            if is_kasumi(lk.from_node):
                nt.links.remove(lk)
        return None
    n = _kasumi_node(nt, "CompositorNodeImage", role, name, location)
    n.image = image
    if target is not None:
        compat.link(nt, n.outputs["Image"], target)
    return n


def _scaled(nt, role: str, image_node, location):
    """The map scaled to the render, through a Kasumi Scale node of ``role``: Blender 5.x (Render Size,
    Stretch, bilinear, Extend); a padded 4.x map (Relative, by its ``kasumi_scale``); a 4.x map at the
    render's size: the map itself. See view_maps.map_layout."""
    factor = view_maps.map_scale(image_node.image)
    if not compat.IS50 and factor is None:
        _drop(nt, role)
        return image_node.outputs["Image"]
    n = _kasumi_node(nt, "CompositorNodeScale", role, role.replace("_", " ").title(), location)
    if not compat.IS50:
        if n.space != "RELATIVE":
            n.space = "RELATIVE"
        for sock, value in zip((n.inputs[1], n.inputs[2]), factor, strict=True):
            if sock.default_value != value:
                sock.default_value = value
        compat.link(nt, image_node.outputs["Image"], n.inputs[0])
        return n.outputs[0]
    for name, value in (
        ("Type", "Render Size"),
        ("Frame Type", "Stretch"),
        ("Interpolation", "Bilinear"),
        ("Extension X", "Extend"),
        ("Extension Y", "Extend"),
    ):
        if n.inputs[name].default_value != value:
            n.inputs[name].default_value = value
    compat.link(nt, image_node.outputs["Image"], n.inputs[0])
    return n.outputs[0]


def scales_current(scene) -> bool:
    """Whether every Kasumi Scale node of a Blender 4.x tree scales its map by the map's own factor (a map
    rebuilt at another size by a frame handler asks for :func:`refresh`); always True on 5.x."""
    if compat.IS50:
        return True
    nt = compat.compositor_tree(scene, create=False)
    if nt is None:
        return True
    for n in nt.nodes:
        role = n.get(MARK, "")
        if role.endswith("_scale"):  # scales its map by the map's factor
            src = next((lk.from_node for lk in n.inputs[0].links), None)
            factor = view_maps.map_scale(getattr(src, "image", None))
            if factor is None or tuple(float(s.default_value) for s in (n.inputs[1], n.inputs[2])) != factor:
                return False
        elif (
            n.bl_idname == "CompositorNodeImage"
            and view_maps.map_scale(n.image) is not None
            and not any(lk.to_node.get(MARK) == role + "_scale" for lk in n.outputs["Image"].links)
        ):
            return False  # a padded map fed straight in (no Scale node yet)
    return True


def _unlink_kasumi(nt, sock) -> None:
    for lk in list(sock.links):
        if is_kasumi(lk.from_node):
            nt.links.remove(lk)


def _drop(nt, role: str) -> None:
    n = next((x for x in nt.nodes if x.get(MARK) == role), None)
    if n is not None:
        nt.nodes.remove(n)


def _map_channels(nt, role: str, name: str, image, location):
    """Kasumi's Image node of ``image`` (scaled to the render on 5.x) and its Separate Color, or None."""
    x, y = location
    node = _image_node(nt, role, name, image, None, (x - 500.0, y))
    if node is None:
        _drop(nt, role + "_scale")
        _drop(nt, role + "_channels")
        return None
    sep = _kasumi_node(nt, "CompositorNodeSeparateColor", role + "_channels", name + " Channels", (x, y))
    compat.link(nt, _scaled(nt, role + "_scale", node, (x - 250.0, y)), sep.inputs[0])
    return sep


def _wire_maps(scene, nt, gn, maps) -> None:
    """Kasumi's map nodes (View, Reference Zenith, Plate, Sky Reference, with their Scale and channel
    nodes) into the group's inputs."""
    x, y = gn.location.x - 500.0, gn.location.y - 300.0
    colour = scene.kasumi.airlight_from == "color"
    view = _map_channels(nt, "view", "View", maps["View"], (x, y))
    row = _map_channels(nt, "reference_zenith", "Reference Zenith", maps.get("Reference Zenith"), (x, y - 750.0))
    compat.link(nt, view.outputs["Red"], gn.inputs["Ray Factor"])
    zeniths = (("View Zenith", view.outputs["Green"]), ("Reference Zenith", (row or view).outputs[_ZEN[row is None]]))
    for name, src in zeniths:
        if colour:  # no Eq. 4 gradient: the zeniths stay constants, so the ratio is one value, not a map
            _unlink_kasumi(nt, gn.inputs[name])
        else:
            compat.link(nt, src, gn.inputs[name])
    _image_node(nt, "plate", "Plate", maps["Plate"], gn.inputs["Background"], (x, y - 250.0))
    sky = _image_node(
        nt, "sky_reference", "Sky Reference", None if colour else maps["Sky Reference"], None, (x - 250.0, y - 500.0)
    )
    if sky is None:
        _unlink_kasumi(nt, gn.inputs["Airlight"])
        _drop(nt, "sky_reference_scale")
    else:
        compat.link(nt, _scaled(nt, "sky_reference_scale", sky, (x, y - 500.0)), gn.inputs["Airlight"])
    gn.inputs["Airlight Gradient"].default_value = 0.0 if colour else 1.0


_ZEN = {True: "Blue", False: "Red"}
"""The channel holding the reference zenith: the View map's Blue (True), or the Reference Zenith row's Red."""


def _place(nt, gn, rl, where, rec) -> None:
    """Put the group where :func:`plan` said: on the artist's link(s), or before the final output."""
    if where["mode"] == "keep":
        return
    src = _socket(nt, where["source"][0], where["source"][1], True) if where["source"] else None
    if src is not None:
        gn.location = (src.node.location.x + 300.0, src.node.location.y)
        compat.link(nt, src, gn.inputs["Image"])
    out_name = "Layer" if where["mode"] == "layer" else "Image"
    for node_name, ident in where["targets"]:
        dst = _socket(nt, node_name, ident, False)
        if dst is not None:
            _link(nt, gn.outputs[out_name], dst, rec)
    if src is not None:
        return
    out = _final_output(nt, rec)
    gn.location = (out.location.x - 300.0, out.location.y)
    viewers = [n for n in nt.nodes if n.bl_idname == "CompositorNodeViewer"]
    if not viewers:
        viewers = [_kasumi_node(nt, "CompositorNodeViewer", "viewer", "Viewer", (out.location.x, out.location.y - 200))]
    for n in [out, *viewers]:  # unfed, or fed by what Blender or Kasumi put there: the group's Image
        feed = n.inputs[0].links[0].from_node if n.inputs[0].is_linked else None
        if feed is None or is_kasumi(feed) or feed.bl_idname == "CompositorNodeRLayers":
            _link(nt, gn.outputs["Image"], n.inputs[0], rec)
    if compat.IS50:
        for n in nt.nodes:
            if n.bl_idname == "NodeGroupOutput":
                n.is_active_output = n == out


def _wire(scene, nt, layer, group, maps, rec, where):
    _mark_legacy(scene, nt)
    rl = _render_layers(nt, scene, layer)
    gn = _adopt_group(nt, scene)
    if gn.node_tree != group:
        gn.node_tree = group
    _place(nt, gn, rl, where, rec)
    if not gn.inputs["Image"].is_linked:
        _link(nt, rl.outputs["Image"], gn.inputs["Image"], rec)
    if not gn.inputs["Depth"].is_linked:
        _link(nt, rl.outputs["Depth"], gn.inputs["Depth"], rec)
    _wire_maps(scene, nt, gn, maps)
    return gn


# ------------------------------------------------------------------ set up / remove
def _enable(scene, rec, layer) -> list:
    changes: list[str] = []
    vl = f'view_layers["{bpy.utils.escape_identifier(layer.name)}"]'
    _change(scene, rec, changes, vl, "use_pass_z", True, f"View layer {layer.name}: Z pass")
    _change(scene, rec, changes, "render", "film_transparent", True, "Film > Transparent")
    _change(scene, rec, changes, "render", "use_compositing", True, "Post Processing > Compositing")
    if not compat.IS50:
        _change(scene, rec, changes, "", "use_nodes", True, "Compositor > Use Nodes")
    cam = scene.camera
    moving = cam is not None and any(
        getattr(x, "animation_data", None) is not None
        and (x.animation_data.action is not None or len(x.animation_data.drivers))
        for x in (cam, cam.data, cam.parent)
        if x is not None
    )
    if moving:
        _change(
            scene,
            rec,
            changes,
            "render",
            "use_lock_interface",
            True,
            "Render > Lock Interface (the moving camera's maps are rewritten every frame)",
        )
    return changes


def setup(scene) -> dict:
    """Wire the group, enable its passes, add its drivers; returns ``changes``, ``warnings``, ``left``.

    Idempotent; raises KasumiInputError before changing anything when the
    scene, the photos or the artist's compositor cannot be used (:func:`plan`).
    Never renders. :func:`setup_steps` is the same in steps.
    """
    return compat.run_steps(setup_steps(scene))


def setup_steps(scene):
    """:func:`setup` as a generator of ``(fraction, message)`` (``addon.sky.jobs.SteppedJob``): the checks and
    the maps' computation come before its last yield, every change to the scene after it."""
    check_scene(scene)
    layer = render_layer(scene)
    where = plan(scene, layer)
    maps = yield from view_maps.prepare_steps(scene, force=True)  # photo errors come first
    rec = _record(scene)
    if "Viewer Node" not in bpy.data.images and "viewer image" not in rec["created"]:
        rec["created"].append("viewer image")  # Blender makes it for the Viewer node Set Up adds
    new_tree = compat.compositor_tree(scene, create=False) is None
    if new_tree and "tree" not in rec["created"]:
        rec["created"].append("tree")
    changes = _enable(scene, rec, layer)
    nt = compat.compositor_tree(scene)
    for n in nt.nodes if new_tree else ():  # the nodes Blender puts in a new tree are Kasumi's doing too
        if MARK not in n:
            n[MARK] = "default"
    gn = _wire(scene, nt, layer, group_for(scene), maps, rec, where)
    left = add_drivers(scene, gn, rec)
    _save(scene, rec)
    warnings = [w for w in (colour_warning(scene),) if w]
    enabled = [vl.name for vl in scene.view_layers if vl.use]
    if len(enabled) > 1:
        warnings.append(
            f"only view layer {layer.name!r} is hazed; {len(enabled) - 1} other enabled layer(s) "
            "are not composited by Kasumi"
        )
    return {"changes": changes, "warnings": warnings, "left": left, "mode": where["mode"]}


def _restore_settings(scene, rec) -> None:
    for key, old in reversed(list(rec["settings"].items())):
        owner_path, attr = key.rsplit("|", 1)
        try:
            owner = scene.path_resolve(owner_path) if owner_path else scene
            setattr(owner, attr, old)
        except (ValueError, TypeError, AttributeError):
            pass


def _socket(nt, node_name: str, ident: str, outputs: bool):
    node = nt.nodes.get(node_name)
    socks = (node.outputs if outputs else node.inputs) if node is not None else ()
    return next((s for s in socks if s.identifier == ident), None)


def _bridges(nt, gn, rec) -> list:
    """Artist inputs the group feeds that Set Up did not wire (added after it): fed by the group's source.

    Returns ``[(from node, from identifier, to node, to identifier)]`` for after the group is gone.
    """
    if gn is None or not gn.inputs["Image"].is_linked:
        return []
    src = gn.inputs["Image"].links[0].from_socket
    wired = {(a, b) for a, b in rec["made"]} | {(c, d) for _a, _b, c, d in rec["links"]}
    out = []
    for name in ("Image", "Layer"):
        for lk in gn.outputs[name].links:
            if not is_kasumi(lk.to_node) and (lk.to_node.name, lk.to_socket.identifier) not in wired:
                out.append([src.node.name, src.identifier, lk.to_node.name, lk.to_socket.identifier])
    return out


def _still_used(n, mine: set) -> bool:
    """True for a Kasumi-made Render Layers / output / viewer / default node an artist's node now links to."""
    if n.get(MARK) not in ("render_layers", "output", "viewer", "default"):
        return False
    socks = list(n.inputs) + list(n.outputs)
    return any((lk.to_node.name if s.is_output else lk.from_node.name) not in mine for s in socks for lk in s.links)


def _remove_nodes(scene, nt, rec) -> None:
    """Kasumi's nodes go, the artist's links come back (and the artist's later links bridge the group)."""
    _mark_legacy(scene, nt)
    gn = group_node(scene)
    if gn is not None:
        _remove_drivers(gn, rec)
    bridges = _bridges(nt, gn, rec)
    if gn is not None and gn.get(ADOPTED):
        for node_name, ident in rec["made"]:  # only the links Set Up made into the artist's group node
            sock = _socket(nt, node_name, ident, False) if node_name == gn.name else None
            for lk in list(sock.links) if sock is not None else ():
                nt.links.remove(lk)
    mine = {n.name for n in nt.nodes if is_kasumi(n)}
    bridge_sources = {b[0] for b in bridges} | {lk[0] for lk in rec["links"]}
    for n in [n for n in nt.nodes if MARK in n]:
        if n.get(ADOPTED) or _still_used(n, mine) or (n.name in bridge_sources and n.name in mine):
            del n[MARK]
            if ADOPTED in n:
                del n[ADOPTED]
            continue
        nt.nodes.remove(n)
    for a, b, c, d in rec["links"] + bridges:
        src, dst = _socket(nt, a, b, True), _socket(nt, c, d, False)
        if src is not None and dst is not None and not dst.is_linked:
            nt.links.new(src, dst)
    if (
        "interface:Image" in rec["created"]
        and compat.IS50
        and not any(n.bl_idname == "NodeGroupOutput" for n in nt.nodes)
    ):
        for item in [i for i in nt.interface.items_tree if i.item_type == "SOCKET" and i.in_out == "OUTPUT"]:
            nt.interface.remove(item)


def touched(scene) -> bool:
    """True when Kasumi changed this scene (a record of Set Up, or a node of Kasumi's in its compositor)."""
    nt = compat.compositor_tree(scene, create=False)
    return compat.SETUP_KEY in scene or (nt is not None and any(MARK in n for n in nt.nodes))


def remove(scene) -> list:
    """Undo Set Up: Kasumi's nodes, links, drivers, maps and every setting it changed; the artist's nodes stay.

    The tree comes back as Set Up found it (node names, every link by socket
    identifier); nodes the artist added since stay, linked where the group was.
    A scene Kasumi never changed is left as it is (returns ``[]``).
    """
    if not touched(scene):
        return []
    linked = _linked(scene)
    if linked:
        raise KasumiInputError(f"{linked}: make it local first (Make Local in the Outliner's right-click menu)")
    rec = _record(scene)
    nt = compat.compositor_tree(scene, create=False)
    if nt is not None:
        _remove_nodes(scene, nt, rec)
    _restore_settings(scene, rec)
    if compat.IS50 and "tree" in rec["created"] and nt is not None and not len(nt.nodes):
        scene.compositing_node_group = None  # the tree Set Up made, empty again (4.x: use_nodes goes back)
        if nt.users == 0:
            bpy.data.node_groups.remove(nt)
    for name in view_maps.image_names(scene).values():
        img = bpy.data.images.get(name)
        if img is not None:
            bpy.data.images.remove(img)
    viewer = bpy.data.images.get("Viewer Node")
    if "viewer image" in rec["created"] and viewer is not None:
        bpy.data.images.remove(viewer)
    restored = list(rec["settings"])
    if compat.SETUP_KEY in scene:
        del scene[compat.SETUP_KEY]
    return restored


def refresh(scene, camera=None) -> bool:
    """Bring a set-up scene up to date (group constants, maps, airlight link, drivers); False if not set up.

    For property updates and handlers: cheap when nothing changed, never
    renders, and never moves the group or touches a node or link of the artist's.
    """
    if not is_set_up(scene):
        return False
    maps = view_maps.prepare(scene, camera)
    rec = _record(scene)
    nt = compat.compositor_tree(scene)
    gn = _wire(scene, nt, render_layer(scene), group_for(scene), maps, rec, {"mode": "keep", "targets": []})
    _height_driver(scene, gn, rec)
    _save(scene, rec)
    return True
