"""
The "Kasumi Aerial Perspective" compositor node group (builds nodes only)
=========================================================================

Eqs. 2-6 of the paper in native nodes, driven by the group's sockets, with
premultiplied alpha a::

    s      = edge-filled Depth * Ray Factor * Metres per Unit          (ray length, m)
    Gamma  = sum_k exp(-s r_ck + ln w_ck),                             (Eqs. 3, 5, 6)
             r_ck = p_ck R eR(h0) + q_ck M (T - 1) eM(h0)
    F(th)  = 1 + A_Y(T) exp(B_Y(T) / cos th)                          (Eq. 4)
    Iinf   = Airlight * (1 + g (F(View Zenith) / F(Reference Zenith) - 1))
    Layer  = a Iinf + Gamma (I0 - a Iinf),  alpha a
    Image  = Layer over Background (premultiplied)

with eR = exp(-h0 / H_R), eM = exp(-h0 / H_M) and g = Airlight Gradient
while T >= 1.7 (the Perez gradation is invalid below) and 0 otherwise. The
constants w, p, q come from :func:`core.scattering.node_rule.node_rule` for
the camera's sensitivity and the working space (within 3e-5 of the spectral
integral).

What it costs per frame (issue 22, ``python -m benchmarks group``): what
depends only on T, h0, g and the unit scale (the rates r_ck, A_Y, B_Y) is
computed once per frame (a Translate node makes it a single value: Blender
5.x otherwise evaluates such nodes per pixel); per pixel there are the two
Dilate/Erode steps of the core's edge fill, exact float32 selections
(minimum/maximum against a large offset, no blends), nine Math exponentials
(the cheapest transcendental node; the weights folded into their exponents)
and Eq. 2 in Math nodes per channel (4.x, which fuses them into one pixel
operation; its Mix RGB, Set Alpha and Alpha Over nodes cost more) or Vector
Math, Set Alpha and Alpha Over nodes (5.x).

Stable sockets: keyframes and drivers address group-node inputs by index, so
:data:`INPUTS` and :data:`OUTPUTS` only ever grow at the end (a test freezes
the present order). :func:`ensure_group` rebuilds a group in place when its
layout version or constants differ, or when its nodes, links or interface
were edited or deleted (:func:`structure_key`, a hash of the whole built
structure, is stored on the group and compared); :mod:`addon.compositor.upgrade`
moves the animation of groups made by Kasumi 0.1.0 and rebuilds groups of an
older layout with today's sockets when a file is opened.

This module builds nodes and nothing else: no scene settings, no files.

Public: :data:`INPUTS`, :data:`OUTPUTS`, :data:`GROUP_VERSION`, :data:`SOCKETS_VERSION`,
:func:`ensure_group`, :func:`group_key`, :func:`input_index`, :func:`structure_key`.
"""

from __future__ import annotations

import math

import bpy

from .. import compat

__all__ = [
    "GROUP_VERSION",
    "INPUTS",
    "OUTPUTS",
    "SOCKETS_VERSION",
    "Socket",
    "ensure_group",
    "group_key",
    "input_index",
    "structure_key",
]

GROUP_VERSION = 4
"""Layout version (0.1.0 built version 2: cached-pass images and raw weights; 3: one Math node per
channel and term; 4: colour/vector nodes, per-term bases from T as single values)."""

SOCKETS_VERSION = 3
"""The first layout version with today's sockets: older groups are upgraded by :mod:`.upgrade`, later ones
are rebuilt in place by :func:`ensure_group` (same sockets, so keys and drivers stay)."""


class Socket:
    """One group socket: name, type, default, limits, tooltip, panel."""

    __slots__ = ("default", "help", "hi", "kind", "lo", "name", "panel")

    def __init__(self, name, kind, default, help, panel, lo=None, hi=None):
        self.name, self.kind, self.default, self.help, self.panel = name, kind, default, help, panel
        self.lo, self.hi = lo, hi


_COLOR, _FLOAT = "NodeSocketColor", "NodeSocketFloat"

INPUTS = (
    Socket("Image", _COLOR, (0.0, 0.0, 0.0, 0.0), "The render, premultiplied (Render Layers Image)", "Layer"),
    Socket("Depth", _FLOAT, 1e10, "Planar depth in scene units (Render Layers Depth)", "Layer", 0.0),
    Socket(
        "Airlight",
        _COLOR,
        (0.7, 0.75, 0.85, 1.0),
        "Horizon airlight: the sky reference of the plate, or a constant color",
        "Atmosphere",
    ),
    Socket(
        "Turbidity",
        _FLOAT,
        3.0,
        "Atmospheric turbidity T (1 pure air, 2 clear, 7 light haze, 20 haze)",
        "Atmosphere",
        1.0,
        20.0,
    ),
    Socket("Observer Height", _FLOAT, 0.0, "Camera height above sea level h0, meters", "Atmosphere", -500.0, 9000.0),
    Socket(
        "Airlight Gradient",
        _FLOAT,
        1.0,
        "1: Eq. 4's Perez gradation from the reference to each pixel; 0: the airlight as given",
        "Atmosphere",
        0.0,
        1.0,
    ),
    Socket("Background", _COLOR, (0.0, 0.0, 0.0, 0.0), "The plate the layer is composited over", "Plate"),
    Socket("Ray Factor", _FLOAT, 1.0, "Ray length per unit of planar depth (camera intrinsics)", "View", 0.0),
    Socket(
        "View Zenith",
        _FLOAT,
        math.pi / 2 - 0.001,
        "Zenith angle of the pixel's view ray, radians",
        "View",
        0.0,
        math.pi,
    ),
    Socket(
        "Reference Zenith",
        _FLOAT,
        math.pi / 2 - 0.001,
        "Zenith angle of the airlight reference, radians",
        "View",
        0.0,
        math.pi,
    ),
    Socket("Metres per Unit", _FLOAT, 1.0, "Scene unit scale (meters per Blender unit)", "View", 0.0),
)
"""Group inputs in their fixed order: add new ones only at the end."""

OUTPUTS = (
    Socket("Image", _COLOR, None, "The hazed layer over the background", None),
    Socket("Layer", _COLOR, None, "The hazed layer alone, premultiplied", None),
    Socket("Distance", _FLOAT, None, "Ray distance in meters (edge-filled)", None),
)
"""Group outputs in their fixed order: add new ones only at the end."""

ALPHA_FULL = 1.0 - 1e-4
"""Coverage below this is an edge pixel whose depth comes from its covered neighbours (as in the core)."""

FAR_DEPTH = 1e9
"""Depth at or beyond this is "no hit" (Blender writes 1e10), as core.compositing.distance.BACKGROUND_DEPTH."""

EDGE_RADII = (1, 2)
"""Min-filter radii tried at edge pixels, smallest first (core.compositing.distance.EDGE_RADIUS = 2)."""

_BIG = 1e30
"""Larger than any depth (Blender's "no hit" is 1e10): added or subtracted to select exactly."""


def input_index(name: str) -> int:
    """Index of a group input by name (the index keyframes and drivers use)."""
    return next(i for i, s in enumerate(INPUTS) if s.name == name)


def group_key(rule, matrix) -> str:
    """A short stable key of the constants (camera rule and working space)."""
    import hashlib

    text = repr((rule.weights, rule.rayleigh, rule.mie, [[round(v, 9) for v in row] for row in matrix]))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def _value(v):
    """A property or socket value as plain data (arrays as tuples), for :func:`structure_key`."""
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    try:
        return tuple(v)
    except TypeError:
        return repr(v)


_BASE_PROPS: set = set()


def _node_signature(n) -> tuple:
    """What a node computes: its type, own settings (not layout), mute and unlinked input values."""
    if not _BASE_PROPS:
        _BASE_PROPS.update(p.identifier for p in bpy.types.Node.bl_rna.properties)
    own = tuple(
        (p.identifier, _value(getattr(n, p.identifier)))
        for p in n.bl_rna.properties
        if p.identifier not in _BASE_PROPS and p.type not in ("POINTER", "COLLECTION")
    )
    ins = tuple(
        (s.identifier, _value(s.default_value) if hasattr(s, "default_value") and not s.is_linked else None)
        for s in n.inputs
    )
    return n.name, n.bl_idname, n.mute, own, ins


def structure_key(g) -> str:
    """A hash of the group's whole structure: interface, every node's settings and every link.

    Stored on the group when it is built; a group whose key differs was
    edited (a node deleted, a value or an operation changed, a link moved)
    and :func:`ensure_group` rebuilds it.
    """
    import hashlib

    itf = tuple(
        (
            i.item_type,
            i.name,
            getattr(i, "in_out", None),
            getattr(i, "socket_type", None),
            _value(getattr(i, "default_value", None)),
            _value(getattr(i, "min_value", None)),
            _value(getattr(i, "max_value", None)),
        )
        for i in g.interface.items_tree
    )
    nodes = sorted(_node_signature(n) for n in g.nodes)
    links = sorted(
        (lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, lk.to_socket.identifier, lk.is_muted)
        for lk in g.links
    )
    return hashlib.sha1(repr((itf, nodes, links)).encode()).hexdigest()


def _names(itf, in_out: str) -> list:
    return [i.name for i in itf.items_tree if i.item_type == "SOCKET" and i.in_out == in_out]


def _interface(g) -> None:
    """The group's sockets: kept (new ones appended) when the existing ones are a prefix of the layout.

    Keeping them keeps their identifiers, and with them the keyframes and
    drivers on group nodes (Blender 5.x deletes those when a socket goes);
    only a foreign layout (0.1.0's) is cleared, and :mod:`addon.compositor.upgrade`
    carries its animation over.
    """
    itf = g.interface
    have_in, have_out = _names(itf, "INPUT"), _names(itf, "OUTPUT")
    if have_in != [s.name for s in INPUTS][: len(have_in)] or have_out != [s.name for s in OUTPUTS][: len(have_out)]:
        itf.clear()
        have_in, have_out = [], []
    for s in OUTPUTS[len(have_out) :]:
        item = itf.new_socket(s.name, in_out="OUTPUT", socket_type=s.kind)
        item.description = s.help
    panels = {i.name: i for i in itf.items_tree if i.item_type == "PANEL"}
    for s in INPUTS[len(have_in) :]:  # new sockets only at the end: the last panel or a new one after it
        if s.panel not in panels:
            panels[s.panel] = itf.new_panel(s.panel, default_closed=s.panel == "View")
        itf.new_socket(s.name, in_out="INPUT", socket_type=s.kind, parent=panels[s.panel])
    items = [i for i in itf.items_tree if i.item_type == "SOCKET" and i.in_out == "INPUT"]
    for s, item in zip(INPUTS, items, strict=False):  # kept sockets get their settings back (a repair)
        item.description = s.help
        item.default_value = s.default
        if s.lo is not None:
            item.min_value = s.lo
        if s.hi is not None:
            item.max_value = s.hi


class _Builder:
    """Adds nodes to a group, laying them out in columns; colour operations in the version's own nodes."""

    def __init__(self, g):
        self.g, self.nodes, self.links = g, g.nodes, g.links
        self.kind = compat.math_node()
        self.col = 0

    def _node(self, kind: str, y: float):
        n = self.nodes.new(kind)
        n.location = (200.0 * (self.col % 40) - 3000.0, y)
        self.col += 1
        return n

    def _feed(self, sock, v) -> None:
        if isinstance(v, (int, float, tuple)):
            sock.default_value = (*v, 1.0)[: len(sock.default_value)] if isinstance(v, tuple) else float(v)
        else:
            self.links.new(v, sock)

    def math(self, op, a, b=None, c=None, y=0.0):
        n = self._node(self.kind, y)
        n.operation = op
        for i, v in enumerate((a, b, c)):
            if v is not None:
                self._feed(n.inputs[i], v)
        return n.outputs[0]

    def vmath(self, op, a, b=None, c=None, y=-1600.0):
        """A Vector Math node (5.x compositor): vectors as sockets (a float becomes (v, v, v)) or 3-tuples."""
        n = self._node("ShaderNodeVectorMath", y)
        n.operation = op
        for i, v in enumerate((a, b, c)):
            if v is not None:
                self._feed(n.inputs[i], v)
        return n.outputs[0]

    def combine(self, channels, y=900.0):
        n = self._node("CompositorNodeCombineColor", y)
        for ch, v in zip(("Red", "Green", "Blue", "Alpha"), channels, strict=False):
            self._feed(n.inputs[ch], v)
        return n.outputs[0]

    def single(self, values, y=1100.0) -> list:
        """Up to four values that depend only on the group's scalar inputs, evaluated once per frame.

        Blender 5.x evaluates such Math nodes per pixel when they feed a
        per-pixel node directly (measured: 20 of them cost as much as 20 per-pixel
        nodes); a Translate node in between makes them a compile unit of their
        own, a single value. They travel as the channels of one colour.
        """
        move = self._node("CompositorNodeTranslate", y)
        self.links.new(self.combine(values, y), move.inputs[0])
        sep = self._node("CompositorNodeSeparateColor", y)
        self.links.new(move.outputs[0], sep.inputs[0])
        return [sep.outputs[ch] for ch in ("Red", "Green", "Blue", "Alpha")[: len(values)]]

    def erode(self, value, radius: int, y):
        n = self.nodes.new("CompositorNodeDilateErode")
        if hasattr(n, "mode"):  # 4.x properties (4.5 mirrors distance into a Size socket)
            n.mode = "STEP"
            n.distance = -int(radius)
        else:  # 5.x: menu and integer sockets
            n.inputs["Type"].default_value = "Steps"
            n.inputs["Size"].default_value = -int(radius)
        n.location = (-2600.0, y)
        self.links.new(value, n.inputs[0])
        return n.outputs[0]


def _below(v: float) -> float:
    """The largest float32 below ``v``: ``x > _below(v)`` is ``x >= v`` in the compositor's float32."""
    import numpy as np

    return float(np.nextafter(np.float32(v), np.float32(-np.inf)))


def _above(v: float) -> float:
    """The smallest float32 above ``v``: ``x < _above(v)`` is ``x <= v`` in float32."""
    import numpy as np

    return float(np.nextafter(np.float32(v), np.float32(np.inf)))


def _distance(b, gi, alpha, metres_per_unit):
    """The ray length s in metres, with the core's edge fill.

    A partly covered pixel, or a covered one without a surface, takes the
    smallest depth of its 3x3 window, or of its 5x5 window when the 3x3 has no
    surface. Selections are exact in float32 (a minimum against
    ``fill + keep * BIG`` and a maximum against ``f1 - far * BIG``, never a
    blend that would lose a 10 m depth next to Blender's 1e10 "no hit").
    """
    z = gi.outputs["Depth"]
    f1, f2 = (b.erode(z, r, -1400.0 - 150.0 * r) for r in EDGE_RADII)
    far1 = b.math("GREATER_THAN", f1, _below(FAR_DEPTH))  # the 3x3 window found no surface
    fill = b.math("MAXIMUM", f2, b.math("MULTIPLY_ADD", far1, -_BIG, f1))
    keep = b.math(
        "MINIMUM",
        b.math("GREATER_THAN", alpha, _below(ALPHA_FULL)),
        b.math("LESS_THAN", z, _above(FAR_DEPTH - 1.0)),
    )
    z_eff = b.math("MINIMUM", z, b.math("MULTIPLY_ADD", keep, _BIG, fill))
    return b.math("MULTIPLY", b.math("MULTIPLY", z_eff, gi.outputs["Ray Factor"]), metres_per_unit)


def _amplitudes(b, gi):
    """eR = exp(-h0/H_R) and (T - 1) exp(-h0/H_M): the only T and h0 dependence of Gamma (single values)."""
    from ...core.scattering import constants as C

    h = gi.outputs["Observer Height"]
    e_r = b.math("EXPONENT", b.math("MULTIPLY", h, -1.0 / C.RAYLEIGH_SCALE_HEIGHT_M, y=600.0), y=600.0)
    e_m = b.math("EXPONENT", b.math("MULTIPLY", h, -1.0 / C.MIE_SCALE_HEIGHT_M, y=600.0), y=600.0)
    return e_r, b.math("MULTIPLY", b.math("SUBTRACT", gi.outputs["Turbidity"], 1.0, y=600.0), e_m, y=600.0)


def _rates(b, rule, e_r, t_m) -> list:
    """-r_ck = -(e_r R p_ck + t_m M q_ck) per channel c and term k, as single values (they depend on T, h0)."""
    from ...core.scattering.coefficients import rayleigh_factor
    from ...core.scattering.node_rule import mie_per_turbidity

    R, M = rayleigh_factor(), mie_per_turbidity()
    rates = []
    for c in range(3):
        neg = [
            b.math("MULTIPLY_ADD", e_r, -R * rule.rayleigh[c][k], b.math("MULTIPLY", t_m, -M * rule.mie[c][k]))
            for k in range(rule.n_terms)
        ]
        rates.append(b.single(neg))
    return rates


def _gamma(b, rule, rates, s):
    """Gamma_c = sum_k exp(s (-r_ck) + ln w_ck): one Math exponential per channel and term (the cheapest
    per-pixel transcendental: measured, a Math power costs 2.6 of them, a Vector Math power per term
    about the same as three), the weights folded into the exponent, the channels combined into a colour."""
    chans = []
    for c in range(3):
        y = 1500.0 - 500.0 * c
        g = None
        for k, rate in enumerate(rates[c]):
            e = b.math("EXPONENT", b.math("MULTIPLY_ADD", s, rate, math.log(rule.weights[c][k]), y=y), y=y)
            g = e if g is None else b.math("ADD", g, e, y=y)
        chans.append(g)
    return b.combine(chans, y=1500.0) if compat.IS50 else chans


def _airlight_ratio(b, gi):
    """(1 + g (F(view) / F(reference) - 1), Metres per Unit): Eq. 4 with g = 0 below T = 1.7.

    A_Y(T), B_Y(T), g and the unit scale depend on the sockets only: one
    single value (:meth:`_Builder.single`).
    """
    from ...core.sky.preetham import PEREZ_COEFFICIENTS, SAFE_MIN_TURBIDITY

    (a1, a0), (b1, b0) = PEREZ_COEFFICIENTS["Y"][0], PEREZ_COEFFICIENTS["Y"][1]
    T = gi.outputs["Turbidity"]
    valid = b.math("SUBTRACT", 1.0, b.math("LESS_THAN", T, SAFE_MIN_TURBIDITY, y=-900.0), y=-900.0)
    A, B, g, mpu = b.single(
        [
            b.math("MULTIPLY_ADD", T, float(a1), float(a0), y=-900.0),
            b.math("MULTIPLY_ADD", T, float(b1), float(b0), y=-900.0),
            b.math("MULTIPLY", gi.outputs["Airlight Gradient"], valid, y=-900.0),
            gi.outputs["Metres per Unit"],
        ],
        y=-900.0,
    )

    def F(theta):
        return b.math(
            "MULTIPLY_ADD",
            b.math("EXPONENT", b.math("DIVIDE", B, b.math("COSINE", theta, y=-1000.0), y=-1000.0), y=-1000.0),
            A,
            1.0,
            y=-1000.0,
        )

    ratio = b.math("DIVIDE", F(gi.outputs["View Zenith"]), F(gi.outputs["Reference Zenith"]), y=-1000.0)
    return b.math("MULTIPLY_ADD", g, b.math("SUBTRACT", ratio, 1.0, y=-1000.0), 1.0, y=-1000.0), mpu


def _layer_rgb(b, gi, gamma, k):
    """5.x: a Iinf + Gamma (I0 - a Iinf) with a Iinf = Airlight * k (k = ratio * alpha), Vector Math."""
    image, air = gi.outputs["Image"], gi.outputs["Airlight"]
    a_inf = b.vmath("SCALE", air, None)
    b.links.new(k, a_inf.node.inputs["Scale"])
    return b.vmath("MULTIPLY_ADD", gamma, b.vmath("SUBTRACT", image, a_inf), a_inf)


def _compose_scalar(g, b, gi, go, sep, gamma, k) -> None:
    """4.x: Eq. 2 and the premultiplied over per channel in Math nodes, which 4.x fuses into one pixel
    operation (measured: 20 chained Math nodes cost as much as one; a Mix RGB, Set Alpha or Alpha Over
    node costs far more), the channels combined at the end."""
    chans = {}
    for name in ("Airlight", "Background"):
        n = g.nodes.new("CompositorNodeSeparateColor")
        n.location = (-3200.0, 100.0 if name == "Airlight" else -200.0)
        g.links.new(gi.outputs[name], n.inputs[0])
        chans[name] = n
    alpha = sep.outputs["Alpha"]
    one_minus_a = b.math("SUBTRACT", 1.0, alpha)
    layer, over = [], []
    for c, ch in enumerate(("Red", "Green", "Blue")):
        y = 1500.0 - 500.0 * c
        a_inf = b.math("MULTIPLY", chans["Airlight"].outputs[ch], k, y=y)
        out = b.math("MULTIPLY_ADD", gamma[c], b.math("SUBTRACT", sep.outputs[ch], a_inf, y=y), a_inf, y=y)
        layer.append(out)
        over.append(b.math("MULTIPLY_ADD", chans["Background"].outputs[ch], one_minus_a, out, y=y))
    over_a = b.math("MULTIPLY_ADD", chans["Background"].outputs["Alpha"], one_minus_a, alpha)
    g.links.new(b.combine([*layer, alpha], y=300.0), go.inputs["Layer"])
    g.links.new(b.combine([*over, over_a], y=-300.0), go.inputs["Image"])


def _build(g, rule) -> None:
    """(Re)build the group's interface and nodes in place."""
    _interface(g)
    g.nodes.clear()
    b = _Builder(g)
    gi = g.nodes.new("NodeGroupInput")
    gi.location = (-3400.0, 0.0)
    go = g.nodes.new("NodeGroupOutput")
    go.location = (5200.0, 0.0)
    sep = g.nodes.new("CompositorNodeSeparateColor")
    sep.location = (-3200.0, 400.0)
    g.links.new(gi.outputs["Image"], sep.inputs[0])
    alpha = sep.outputs["Alpha"]
    ratio, mpu = _airlight_ratio(b, gi)
    dist = _distance(b, gi, alpha, mpu)
    e_r, t_m = _amplitudes(b, gi)
    gamma = _gamma(b, rule, _rates(b, rule, e_r, t_m), dist)
    k = b.math("MULTIPLY", ratio, alpha)
    g.links.new(dist, go.inputs["Distance"])
    if not compat.IS50:
        _compose_scalar(g, b, gi, go, sep, gamma, k)
        return
    layer = g.nodes.new("CompositorNodeSetAlpha")
    layer.location = (4400.0, 300.0)
    layer.inputs["Type"].default_value = "Replace Alpha"
    g.links.new(_layer_rgb(b, gi, gamma, k), layer.inputs["Image"])
    g.links.new(alpha, layer.inputs["Alpha"])
    over = g.nodes.new("CompositorNodeAlphaOver")  # premultiplied: fg + (1 - a) bg, alpha likewise
    over.location = (4800.0, -300.0)
    over.inputs["Straight Alpha"].default_value = False
    g.links.new(gi.outputs["Background"], over.inputs["Background"])
    g.links.new(layer.outputs[0], over.inputs["Foreground"])
    g.links.new(over.outputs[0], go.inputs["Image"])
    g.links.new(layer.outputs[0], go.inputs["Layer"])


def ensure_group(rule, matrix, label: str = ""):
    """The group for these constants, built (or rebuilt in place) when missing, of another layout or edited.

    ``rule``: :class:`core.scattering.node_rule.NodeRule`; ``matrix``: the
    working-space matrix it was made with (only its key is stored); ``label``
    names the variant (camera, working space) for groups other than the default.
    """
    key = group_key(rule, matrix)
    local = [ng for ng in bpy.data.node_groups if ng.bl_idname == "CompositorNodeTree" and ng.library is None]
    g = next((ng for ng in local if ng.get("kasumi_key") == key), None)
    if g is None:
        name = compat.GROUP_NAME if not label else f"{compat.GROUP_NAME} ({label})"
        g = next((ng for ng in local if ng.name == name and ng.get("kasumi_key") in (None, key)), None)
        if g is None:
            g = bpy.data.node_groups.new(name, "CompositorNodeTree")
    if (
        g.get("kasumi_version") != GROUP_VERSION
        or g.get("kasumi_key") != key
        or g.get("kasumi_structure") != structure_key(g)
    ):
        _build(g, rule)
        g["kasumi_version"] = GROUP_VERSION
        g["kasumi_key"] = key
        g["kasumi_structure"] = structure_key(g)
    return g
