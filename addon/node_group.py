"""
The "Kasumi Aerial Perspective" compositor node group
=====================================================

Eq. 2 of the paper with premultiplied alpha, per channel c::

    out_c = a * Iinf_c + Gamma_c(s) * (I0_c - a * Iinf_c),   alpha_out = a
    Gamma_c(s) ~= sum_k w_ck * exp(-r_ck * s)

``Gamma_c`` is the core's Gauss-rule exponential sum
(:func:`core.scattering.mixture.gauss_mixture`) of the spectral attenuation,
Eq. 3, evaluated with plain Math nodes, so the group works on Blender 4.2, 4.5
and 5.0 (5.0 dropped the compositor-only Math/MixRGB/Composite nodes; 4.2
refuses ShaderNodeMath; :data:`IS50` switches). The weights and rates are group
inputs; :func:`update_node_group` rewrites them whenever T, h0 or the camera
change, which re-runs only the compositor.

The scene tree built by :func:`setup_scene_tree` reads the cached passes
(multilayer EXR of the last Kasumi pass render), the ray-distance map and,
for per-pixel airlight, the airlight map (both computed by the core), and
alpha-overs the result onto the background photo. It has no Render Layers
node, so ``bpy.ops.render.render`` composites without re-rendering.

Public: :data:`GROUP_NAME`, :data:`N_TERMS`, :func:`compositor_tree`,
:func:`ensure_group`, :func:`setup_scene_tree`, :func:`update_node_group`,
:func:`find_group_node`, :func:`mixture_for`.
"""

from __future__ import annotations

import os

import bpy

__all__ = [
    "GROUP_NAME",
    "N_TERMS",
    "IS50",
    "NODE_PREFIX",
    "compositor_tree",
    "ensure_group",
    "setup_scene_tree",
    "update_node_group",
    "find_group_node",
    "mixture_for",
    "observer_height",
    "camera_source",
    "has_render_layers",
]

GROUP_NAME = "Kasumi Aerial Perspective"
"""Name of the reusable node group (one per .blend)."""

GROUP_VERSION = 2
"""Bumped when the group's layout changes; an older group is rebuilt in place."""

N_TERMS = 4
"""Exponential terms per channel: a 4-point Gauss rule stays within 1e-5 of
the spectral integral (Eq. 3) for T in [1, 20], h0 over the whole accepted
range (-500 to 9000 m, measured worst 5.3e-6), s <= 100 km (3 points: 8e-5),
so even HDR pixel values of 10 stay well inside 1e-3."""

NODE_PREFIX = "Kasumi "
"""Every node Kasumi adds to the scene's compositor starts with this name,
so a second setup finds and reuses them and leaves the user's nodes alone."""

IS50 = bpy.app.version >= (5, 0, 0)
"""Blender 5.0 compositor API (compositing_node_group, no Composite node)."""

CHANNELS = ("Red", "Green", "Blue")
_CH = "RGB"

_mixture_cache: dict = {}

_relinking = False
"""True while :func:`update_node_group` re-runs the set-up for a new airlight source."""


def _math_type() -> str:
    # 4.2 refuses ShaderNodeMath in compositor trees, 5.0 has only that one
    return "ShaderNodeMath" if IS50 else "CompositorNodeMath"


def compositor_tree(scene, create: bool = True):
    """The scene's compositor node tree (created on demand)."""
    if IS50:
        if scene.compositing_node_group is None and create:
            scene.compositing_node_group = bpy.data.node_groups.new(f"{scene.name} Compositing", "CompositorNodeTree")
        return scene.compositing_node_group
    if create and not scene.use_nodes:
        scene.use_nodes = True
    return scene.node_tree


def _weight_name(c: int, k: int) -> str:
    return f"{_CH[c]} Weight {k + 1}"


def _rate_name(c: int, k: int) -> str:
    return f"{_CH[c]} Rate {k + 1}"


def _build_group(g) -> None:
    """(Re)build the group's sockets and nodes in place."""
    itf = g.interface
    itf.clear()
    g.nodes.clear()
    itf.new_socket("Image", in_out="INPUT", socket_type="NodeSocketColor")
    s = itf.new_socket("Distance", in_out="INPUT", socket_type="NodeSocketFloat")
    s.description = "Ray distance from the camera, metres"
    s = itf.new_socket("Airlight", in_out="INPUT", socket_type="NodeSocketColor")
    s.default_value = (0.7, 0.75, 0.85, 1.0)
    s = itf.new_socket("Turbidity", in_out="INPUT", socket_type="NodeSocketFloat")
    s.default_value = 3.0
    s.description = "Informational; the attenuation comes from the weights and rates"
    for c in range(3):
        for k in range(N_TERMS):
            w = itf.new_socket(_weight_name(c, k), in_out="INPUT", socket_type="NodeSocketFloat")
            w.default_value = 1.0 if k == 0 else 0.0
            r = itf.new_socket(_rate_name(c, k), in_out="INPUT", socket_type="NodeSocketFloat")
            r.default_value = 0.0
            r.description = "Extinction rate, 1/m"
    itf.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")

    nodes, links = g.nodes, g.links
    gi = nodes.new("NodeGroupInput")
    gi.location = (-900, 0)
    go = nodes.new("NodeGroupOutput")
    go.location = (900, 0)
    math = _math_type()
    y = [0]

    def M(op, a, b=None, c=None):
        n = nodes.new(math)
        n.operation = op
        n.location = (len(nodes) % 12 * 60 - 400, y[0])
        for i, v in enumerate((a, b, c)):
            if v is None:
                continue
            if isinstance(v, (int, float)):
                n.inputs[i].default_value = float(v)
            else:
                links.new(v, n.inputs[i])
        return n.outputs[0]

    si = nodes.new("CompositorNodeSeparateColor")
    si.location = (-650, 200)
    links.new(gi.outputs["Image"], si.inputs[0])
    sa = nodes.new("CompositorNodeSeparateColor")
    sa.location = (-650, -200)
    links.new(gi.outputs["Airlight"], sa.inputs[0])
    co = nodes.new("CompositorNodeCombineColor")
    co.location = (700, 0)
    alpha = si.outputs["Alpha"]
    dist = gi.outputs["Distance"]
    for c, ch in enumerate(CHANNELS):
        y[0] = 400 - 300 * c
        gamma = None
        for k in range(N_TERMS):
            e = M("EXPONENT", M("MULTIPLY", M("MULTIPLY", dist, gi.outputs[_rate_name(c, k)]), -1.0))
            w = gi.outputs[_weight_name(c, k)]
            gamma = M("MULTIPLY", e, w) if gamma is None else M("MULTIPLY_ADD", e, w, gamma)
        a_inf = M("MULTIPLY", sa.outputs[ch], alpha)
        links.new(M("MULTIPLY_ADD", gamma, M("SUBTRACT", si.outputs[ch], a_inf), a_inf), co.inputs[ch])
    links.new(alpha, co.inputs["Alpha"])
    links.new(co.outputs[0], go.inputs["Image"])
    g["kasumi_version"] = GROUP_VERSION


def ensure_group():
    """The "Kasumi Aerial Perspective" group, built if missing or outdated."""
    g = bpy.data.node_groups.get(GROUP_NAME)
    if g is not None and g.bl_idname != "CompositorNodeTree":
        g.name = GROUP_NAME + " (not Kasumi)"
        g = None
    if g is None:
        g = bpy.data.node_groups.new(GROUP_NAME, "CompositorNodeTree")
    if g.get("kasumi_version") != GROUP_VERSION:
        _build_group(g)
    return g


def find_group_node(scene):
    """The Kasumi group node in the scene's compositor, or None."""
    nt = compositor_tree(scene, create=False)
    if nt is None:
        return None
    n = nt.nodes.get(NODE_PREFIX + "Aerial Perspective")
    return n if n is not None and n.bl_idname == "CompositorNodeGroup" else None


def _node(nt, kind: str, name: str, location, frame=None):
    full = NODE_PREFIX + name
    n = nt.nodes.get(full)
    if n is not None and n.bl_idname != kind:
        nt.nodes.remove(n)
        n = None
    if n is None:
        n = nt.nodes.new(kind)
        n.name = full
        n.label = full
        n.location = location
    if frame is not None and n.parent is None:
        n.parent = frame
    return n


def _link(nt, out_sock, in_sock) -> None:
    for lk in list(in_sock.links):
        if lk.from_socket != out_sock:
            nt.links.remove(lk)
    if not in_sock.is_linked:
        nt.links.new(out_sock, in_sock)


def _load_image(path: str, name: str, colorspace: str | None = None):
    """Load (or reuse and reload) an image datablock for ``path``."""
    import os  # noqa: PLC0415

    ap = os.path.abspath(bpy.path.abspath(path))
    img = None
    for im in bpy.data.images:
        if im.source == "FILE" and os.path.abspath(bpy.path.abspath(im.filepath)) == ap:
            img = im
            break
    if img is None:
        img = bpy.data.images.load(ap, check_existing=False)
        img.name = name
    else:
        img.reload()
    if colorspace:
        try:
            img.colorspace_settings.name = colorspace
        except TypeError:  # the OCIO config lacks the name; keep Blender's choice
            pass
    return img


def _output_socket(node, *names):
    for n in names:
        if n in node.outputs:
            return node.outputs[n]
    return node.outputs[0]


_DEFAULT_KINDS = {"CompositorNodeComposite", "CompositorNodeRLayers", "CompositorNodeViewer", "NodeReroute",
                  "NodeGroupOutput"}


def _drop_untouched_default(nt) -> None:
    """Remove Blender's default compositor nodes when nobody customised them.

    A new tree comes with Render Layers -> (Reroute) -> Composite/Viewer. A
    Render Layers node makes every compositor run re-render the scene, which
    is what the cached-pass design avoids; a tree with anything else in it is
    the user's and stays as it is.
    """
    if not nt.nodes or any(n.name.startswith(NODE_PREFIX) for n in nt.nodes):
        return
    if all(n.bl_idname in _DEFAULT_KINDS for n in nt.nodes) and len(nt.nodes) <= 5:
        nt.nodes.clear()


def has_render_layers(scene) -> bool:
    """True when the compositor has a Render Layers node (re-compositing then re-renders)."""
    nt = compositor_tree(scene, create=False)
    return nt is not None and any(n.bl_idname == "CompositorNodeRLayers" for n in nt.nodes)


def setup_scene_tree(scene, *, render_exr: str, distance_exr: str, background: str | None,
                     airlight_exr: str | None):
    """Build or update Kasumi's nodes in the scene compositor (idempotent).

    Parameters
    ----------
    render_exr : str
        Cached multilayer EXR of the pass render (Combined, Depth).
    distance_exr : str
        Ray distance in metres in R=G=B (from the core).
    background : str or None
        Background photo; None composites onto transparency.
    airlight_exr : str or None
        Per-pixel airlight image, or None for the constant colour.

    Returns
    -------
    bpy.types.Node
        The group node.
    """
    nt = compositor_tree(scene)
    _drop_untouched_default(nt)
    frame = nt.nodes.get(NODE_PREFIX + "Frame")
    if frame is None:
        frame = nt.nodes.new("NodeFrame")
        frame.name = NODE_PREFIX + "Frame"
        frame.label = "Kasumi"
        others = [n for n in nt.nodes if not n.name.startswith(NODE_PREFIX)]
        x0 = max((n.location.x for n in others), default=0.0) + 400.0
        frame.location = (x0, 0.0)
    x0 = frame.location.x

    g = ensure_group()
    n_render = _node(nt, "CompositorNodeImage", "Render Passes", (x0, 300), frame)
    n_render.image = _load_image(render_exr, "Kasumi Render Passes")
    n_dist = _node(nt, "CompositorNodeImage", "Distance", (x0, 0), frame)
    n_dist.image = _load_image(distance_exr, "Kasumi Distance", "Non-Color")
    n_sep = _node(nt, "CompositorNodeSeparateColor", "Distance Channel", (x0 + 250, 0), frame)
    _link(nt, n_dist.outputs[0], n_sep.inputs[0])
    gn = _node(nt, "CompositorNodeGroup", "Aerial Perspective", (x0 + 500, 200), frame)
    gn.node_tree = g
    _link(nt, _output_socket(n_render, "Combined", "Image"), gn.inputs["Image"])
    _link(nt, n_sep.outputs["Red"], gn.inputs["Distance"])

    n_air = nt.nodes.get(NODE_PREFIX + "Airlight")
    if airlight_exr:
        n_air = _node(nt, "CompositorNodeImage", "Airlight", (x0, -300), frame)
        n_air.image = _load_image(airlight_exr, "Kasumi Airlight", "Linear Rec.709" if IS50 else None)
        _link(nt, n_air.outputs[0], gn.inputs["Airlight"])
    else:
        for lk in list(gn.inputs["Airlight"].links):
            nt.links.remove(lk)
        if n_air is not None:
            nt.nodes.remove(n_air)

    top = gn.outputs["Image"]
    n_bg = nt.nodes.get(NODE_PREFIX + "Background")
    n_over = nt.nodes.get(NODE_PREFIX + "Over")
    if background:
        n_bg = _node(nt, "CompositorNodeImage", "Background", (x0 + 500, -250), frame)
        n_bg.image = _load_image(background, "Kasumi Background")
        n_over = _node(nt, "CompositorNodeAlphaOver", "Over", (x0 + 800, 0), frame)
        if IS50:
            _link(nt, n_bg.outputs[0], n_over.inputs["Background"])
            _link(nt, top, n_over.inputs["Foreground"])
        else:
            n_over.use_premultiply = False  # the render is premultiplied already
            _link(nt, n_bg.outputs[0], n_over.inputs[1])
            _link(nt, top, n_over.inputs[2])
        top = n_over.outputs[0]
    else:
        for n in (n_bg, n_over):
            if n is not None:
                nt.nodes.remove(n)

    if IS50:
        if not any(s.in_out == "OUTPUT" and s.socket_type == "NodeSocketColor" for s in nt.interface.items_tree
                   if getattr(s, "item_type", "SOCKET") == "SOCKET"):
            nt.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        out = _node(nt, "NodeGroupOutput", "Output", (x0 + 1100, 0), frame)
        for n in nt.nodes:
            if n.bl_idname == "NodeGroupOutput":
                n.is_active_output = n == out
        _link(nt, top, out.inputs[0])
    else:
        out = _node(nt, "CompositorNodeComposite", "Composite", (x0 + 1100, 0), frame)
        out.use_alpha = True
        _link(nt, top, out.inputs["Image"])
        nt.nodes.active = out
    update_node_group(scene)
    return gn


def observer_height(scene) -> float:
    """h0 in metres: the camera's world height (if asked) or the set value.

    Never clamped: a height outside the core's range (core/options.py,
    -500 to 9000 m) is refused by the core with a one-line error.
    """
    st = scene.kasumi
    h = float(st.height_m)
    if st.height_from_camera and scene.camera is not None:
        h = float(scene.camera.matrix_world.translation.z) * float(scene.unit_settings.scale_length or 1.0)
    return h


def camera_source(settings) -> str:
    """The camera sensitivity to load: the ``camera_file`` CSV (absolute) when set, else the ``camera`` name."""
    path = (settings.camera_file or "").strip()
    if path:
        return os.path.abspath(bpy.path.abspath(path))
    return settings.camera


def mixture_for(turbidity: float, height_m: float, camera: str):
    """``(weights (3, K), rates (3, K))`` of Gamma_c, cached per (T, h0, camera).

    ``camera``: a name or a CSV path (:func:`camera_source`; a CSV is keyed by
    its modification time and size too, so an edited file is read again). A
    K-point Gauss rule of each channel's spectral measure
    (:mod:`core.scattering.mixture`): microseconds per T, within 1e-5 of Eq. 3.
    """
    stamp = None
    if os.path.isfile(camera):
        info = os.stat(camera)
        stamp = (info.st_mtime_ns, info.st_size)
    key = (round(float(turbidity), 9), round(float(height_m), 6), camera, stamp)
    hit = _mixture_cache.get(key)
    if hit is None:
        from ..core.scattering.mixture import gauss_mixture  # noqa: PLC0415

        w, r = gauss_mixture(float(turbidity), float(height_m), camera, N_TERMS)
        hit = (w.tolist(), r.tolist())
        if len(_mixture_cache) > 256:
            _mixture_cache.clear()
        _mixture_cache[key] = hit
    return hit


def update_node_group(scene) -> bool:
    """Write T's attenuation (and the airlight) into the group node; False if not set up."""
    global _relinking
    gn = find_group_node(scene)
    if gn is None:
        return False
    st = scene.kasumi
    T = float(st.turbidity)
    w, r = mixture_for(T, observer_height(scene), camera_source(st))
    inputs = gn.inputs
    inputs["Turbidity"].default_value = T
    for c in range(3):
        for k in range(N_TERMS):
            ww = w[c][k] if k < len(w[c]) else 0.0
            rr = r[c][k] if k < len(r[c]) else 0.0
            inputs[_weight_name(c, k)].default_value = ww
            inputs[_rate_name(c, k)].default_value = rr
    if bool(inputs["Airlight"].links) != (st.airlight_from != "color") and not _relinking:
        # the airlight source changed since the set-up: relink (a colour, or the
        # per-pixel map) from the cached passes; this calls back here once linked
        from . import pipeline  # noqa: PLC0415

        paths = pipeline.cache_paths(scene)
        if not (os.path.isfile(paths["render"]) and os.path.isfile(paths["distance"])):
            st.status = "Airlight source changed: run Set Up Aerial Perspective again"
            return False
        _relinking = True
        try:
            pipeline.setup(scene, render=False)
        finally:
            _relinking = False
        return True
    if st.airlight_from == "color":
        col = tuple(float(v) for v in st.airlight_color)
        inputs["Airlight"].default_value = (*col, 1.0)
    else:
        from . import pipeline  # noqa: PLC0415  (per-pixel airlight depends on T: Eq. 4)

        pipeline.refresh_airlight(scene)
    return True
