"""Render Blender's physical sky over a grid of sun elevations and densities: core/data/sky_density_table.json.

    .venv-bpy53/bin/python tools/sky_density_table.py     # Blender 5.x: MULTIPLE_SCATTERING
    .venv/bin/python tools/sky_density_table.py           # Blender 4.x: NISHITA

Run with a Python that has bpy; each run replaces its own sky type's section of the table and keeps the other's
(:func:`core.sky.blender_sky.write_table`). Per grid point (sun elevation x aerosol/dust density x air density)
the table stores, over the fixed directions of :data:`core.sky.blender_sky.DIRECTIONS` (zenith angle x azimuth
from the sun), the sky's ln luminance ratio to the zenith, over its subset ``CHROMA_DIRECTIONS`` the CIE xy
chromaticity, and the ln of the zenith luminance and of the horizontal illuminance (a quadrature,
:data:`QUADRATURE`); per density, the aerosol's optical depth at the zenith (:func:`zenith_optical_depths`).

How the sky is evaluated (:class:`SkyProbe`): not a camera looking at the world, whose pixels average the sky
over their footprint, but the Sky Texture node itself evaluated at exact directions. A plane seen by an
orthographic camera, one pixel per direction, carries an emission material whose Sky Texture reads its Vector
from a float image (Closest interpolation) holding the directions; one Cycles sample per pixel, box filter of one
pixel, so each pixel is the texture at its direction. Checked against Blender's PREETHAM texture and
:func:`core.sky.preetham.sky_xyY`: the luminance ratios agree to 3e-5 (tests/blender/test_lighting.py).
The sun disc is off (the photo's samples keep away from the sun); colours are the render's linear Rec.709
(factory settings' working space), converted to XYZ with the Rec.709 matrix.

``--mapping``: no bpy needed; print the Markdown table of docs/sky_models.md (T -> density,
:func:`core.sky.blender_sky.densities_for_turbidity`, and how far that sky is from the Preetham sky of T).
``--check``: no table; print the evaluation of a few directions (a smoke test). The Blender-side test imports
:class:`SkyProbe` from here to render its own off-grid skies.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

GRIDS = {
    # sky type: (sun elevations in degrees, aerosol (5.x) / dust (4.x) densities, air densities)
    "MULTIPLE_SCATTERING": (
        (1.0, 3.0, 6.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 75.0, 90.0),
        (0.0, 1.0, 2.5, 5.0, 8.0, 12.0, 18.0, 26.0, 37.0, 52.0, 72.0),
        (0.7, 1.0, 1.4),
    ),
    "NISHITA": (
        (1.0, 3.0, 6.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 75.0, 90.0),
        (0.0, 0.5, 1.0, 1.5, 2.5, 4.0, 5.5, 7.5, 10.0),
        (0.7, 1.0, 1.4),
    ),
}
"""The grid each sky type is rendered over: Blender 4.x's dust_density stops at 10; 5.x's aerosol_density 72 is an
aerosol optical depth of about 1 (Preetham's T = 11 by the sun's transmittance, core.sky.blender_sky)."""

QUADRATURE = (24, 40)
"""Gauss-Legendre nodes in cos(zenith) over [0, 1] x midpoint azimuths over [0, 180] deg from the sun (the sky
is symmetric about the sun's vertical): the horizontal illuminance of each grid point's sky."""

REC709_TO_XYZ = (
    (0.4124564, 0.3575761, 0.1804375),
    (0.2126729, 0.7151522, 0.0721750),
    (0.0193339, 0.1191920, 0.9503041),
)


def sky_type_of_this_blender() -> str:
    """The physical sky of this Blender: MULTIPLE_SCATTERING on 5.x, NISHITA on 4.x."""
    import bpy

    return "MULTIPLE_SCATTERING" if bpy.app.version >= (5, 0, 0) else "NISHITA"


class SkyProbe:
    """Blender's Sky Texture evaluated at exact directions by a tiny Cycles render (see the module's text)."""

    def __init__(self, capacity: int = 64, workdir: str | None = None):
        import bpy

        self.size = max(2, math.ceil(math.sqrt(capacity)))
        self.dir = workdir or tempfile.mkdtemp(prefix="kasumi_sky_")
        bpy.ops.wm.read_factory_settings(use_empty=True)
        self.scene = sc = bpy.context.scene
        sc.render.engine = "CYCLES"
        sc.cycles.device = "CPU"
        sc.cycles.samples = 1
        sc.cycles.use_denoising = False
        sc.cycles.use_adaptive_sampling = False
        sc.cycles.pixel_filter_type = "BOX"
        sc.cycles.filter_width = 1.0
        sc.render.resolution_x = sc.render.resolution_y = self.size
        sc.render.resolution_percentage = 100
        ims = sc.render.image_settings
        if hasattr(ims, "media_type"):
            ims.media_type = "IMAGE"
        ims.file_format, ims.color_depth = "OPEN_EXR", "32"
        self.image = bpy.data.images.new("kasumi_directions", self.size, self.size, float_buffer=True, alpha=True)
        self.image.colorspace_settings.is_data = True
        self.sky = self._plane(sc)
        cam = bpy.data.objects.new("probe", bpy.data.cameras.new("probe"))
        cam.data.type, cam.data.ortho_scale = "ORTHO", 2.0
        cam.location = (0.0, 0.0, 1.0)
        sc.collection.objects.link(cam)
        sc.camera = cam

    def _plane(self, sc):
        """A 2 x 2 plane at z = 0, UV (0, 0)..(1, 1), emitting the Sky Texture at the image's directions."""
        import bpy

        mesh = bpy.data.meshes.new("probe")
        mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
        uv = mesh.uv_layers.new()
        for i, loop in enumerate(mesh.loops):
            co = mesh.vertices[loop.vertex_index].co
            uv.data[i].uv = ((co.x + 1) / 2, (co.y + 1) / 2)
        sc.collection.objects.link(bpy.data.objects.new("probe", mesh))
        mat = bpy.data.materials.new("probe")
        if bpy.app.version < (5, 0, 0):
            mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.clear()
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image, tex.interpolation, tex.extension = self.image, "Closest", "EXTEND"
        sky = nt.nodes.new("ShaderNodeTexSky")
        emit = nt.nodes.new("ShaderNodeEmission")
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(tex.outputs["Color"], sky.inputs[0])
        nt.links.new(sky.outputs["Color"], emit.inputs["Color"])
        nt.links.new(emit.outputs[0], out.inputs["Surface"])
        mesh.materials.append(mat)
        return sky

    def rgb(self, settings: dict, directions):
        """(N, 3) linear RGB of the Sky Texture with ``settings`` (node properties) at unit ``directions``
        (N, 3), Blender's world axes (+X east, +Y north, +Z up)."""
        import bpy
        import numpy as np

        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        n, cap = len(d), self.size * self.size
        if n > cap:
            raise ValueError(f"{n} directions, the probe holds {cap}")
        px = np.zeros((cap, 4), np.float32)
        px[:, 2] = px[:, 3] = 1.0
        px[:n, :3] = d
        self.image.pixels.foreach_set(px.ravel())
        self.image.update()
        self.sky.sun_disc = False
        for key, value in settings.items():
            setattr(self.sky, key, value)
        path = os.path.join(self.dir, "probe.exr")
        self.scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(path)
        buf = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(buf)
        bpy.data.images.remove(img)
        return buf.reshape(-1, 4)[:n, :3].astype(np.float64)


def zenith_optical_depths(sky_type: str, aerosols) -> list:
    """The aerosol's optical depth for luminance at the zenith, per density: ln of the sun disc's luminance at
    density 0 over that at the density (air 1, sun at the zenith), the disc read by a 0.05 deg camera aimed at
    it (a world render: the material probe has no sun disc)."""
    import bpy
    import numpy as np

    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine, sc.cycles.samples, sc.cycles.use_denoising = "CYCLES", 1, False
    sc.render.resolution_x = sc.render.resolution_y = 4
    sc.render.resolution_percentage = 100
    ims = sc.render.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "IMAGE"
    ims.file_format, ims.color_depth = "OPEN_EXR", "32"
    world = bpy.data.worlds.new("disc")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    sc.world = world
    bg = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(sky.outputs["Color"], bg.inputs["Color"])
    cam = bpy.data.objects.new("disc", bpy.data.cameras.new("disc"))
    cam.data.angle, cam.rotation_euler = math.radians(0.05), (math.pi, 0.0, 0.0)  # looking up
    sc.collection.objects.link(cam)
    sc.camera = cam
    path = os.path.join(tempfile.mkdtemp(prefix="kasumi_disc_"), "disc.exr")
    lum = []
    for a in aerosols:
        for key, value in settings_for(sky_type, 90.0, a, 1.0).items():
            setattr(sky, key, value)
        sky.sun_disc = True
        sc.render.filepath = path
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(path)
        buf = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(buf)
        bpy.data.images.remove(img)
        lum.append(float(np.exp(measure(buf.reshape(-1, 4)[:, :3].astype(np.float64))[0]).mean()))
    return [math.log(lum[0] / v) for v in lum]


def settings_for(sky_type: str, elevation_deg: float, aerosol: float, air: float, rotation_deg: float = 0.0) -> dict:
    """The Sky Texture properties of one grid point (ozone 1, Blender's default altitude of the sky type)."""
    from core.sky.blender_sky import SKY_ALTITUDE_M

    out = {
        "sky_type": sky_type,
        "sun_elevation": math.radians(elevation_deg),
        "sun_rotation": math.radians(rotation_deg),
        "air_density": float(air),
        "ozone_density": 1.0,
        "altitude": SKY_ALTITUDE_M[sky_type],
    }
    out["aerosol_density" if sky_type == "MULTIPLE_SCATTERING" else "dust_density"] = float(aerosol)
    return out


def measure(rgb):
    """(ln luminance, x, y) of (N, 3) linear Rec.709 colours."""
    import numpy as np

    xyz = np.asarray(rgb, dtype=np.float64) @ np.array(REC709_TO_XYZ).T
    s = xyz.sum(axis=1)
    return np.log(xyz[:, 1]), xyz[:, 0] / s, xyz[:, 1] / s


def quadrature():
    """((N, 2) directions (zenith, azimuth from the sun) in degrees, (N,) weights of L cos(zenith) d omega)."""
    import numpy as np

    n_mu, n_az = QUADRATURE
    mu, w = np.polynomial.legendre.leggauss(n_mu)
    mu, w = (mu + 1) / 2, w / 2
    az = (np.arange(n_az) + 0.5) * 180.0 / n_az
    zz, aa = np.meshgrid(np.degrees(np.arccos(mu)), az, indexing="ij")
    weights = (w * mu)[:, None] * np.full(n_az, 2 * math.pi / n_az)[None, :]  # both halves of the sky
    return np.stack([zz.ravel(), aa.ravel()], axis=1), weights.ravel()


def build(sky_type: str, probe: SkyProbe, depths: list, log=print) -> dict:
    """The table's section of ``sky_type``: every grid point rendered over the table's directions and the
    quadrature of its horizontal illuminance."""
    import bpy
    import numpy as np

    from core.sky.blender_sky import CHROMA_DIRECTIONS, DIRECTIONS, direction_vectors

    elevations, aerosols, airs = GRIDS[sky_type]
    quad, qw = quadrature()
    vec = direction_vectors(np.concatenate([np.asarray(DIRECTIONS), quad]), 0.0)
    shape = (len(elevations), len(aerosols), len(airs))
    out = {"ln_luminance_ratio": np.zeros((*shape, len(DIRECTIONS)))}
    out.update({k: np.zeros((*shape, len(CHROMA_DIRECTIONS))) for k in ("x", "y")})
    out.update({k: np.zeros(shape) for k in ("ln_zenith_luminance", "ln_horizontal_illuminance")})
    n = len(DIRECTIONS)
    for idx in np.ndindex(*shape):
        e, a, r = elevations[idx[0]], aerosols[idx[1]], airs[idx[2]]
        rgb = probe.rgb(settings_for(sky_type, e, a, r), vec)
        ln_y, x, y = measure(rgb[:n])
        out["ln_luminance_ratio"][idx] = ln_y - ln_y[0]  # direction 0 is the zenith
        out["x"][idx], out["y"][idx] = x[list(CHROMA_DIRECTIONS)], y[list(CHROMA_DIRECTIONS)]
        out["ln_zenith_luminance"][idx] = ln_y[0]
        out["ln_horizontal_illuminance"][idx] = math.log(float(np.exp(measure(rgb[n:])[0]) @ qw))
        if idx[1:] == (0, 0):
            log(f"{sky_type}: sun {e:g} deg")
    return {
        "sky_type": sky_type,
        "bpy_version": ".".join(map(str, bpy.app.version)),
        "date": datetime.date.today().isoformat(),
        "command": f"{Path(sys.executable).parent.parent.name}/bin/python tools/sky_density_table.py",
        "working_space": "linear Rec.709 (factory settings), XYZ by the Rec.709 matrix",
        "sun_elevation_deg": list(elevations),
        "aerosol_density": list(aerosols),
        "air_density": list(airs),
        "quadrature": list(QUADRATURE),
        "aerosol_optical_depth": [round(v, 5) for v in depths],
        **out,
    }


def mapping_table() -> str:
    """Markdown: per sky type and T, the density of the T mapping and how far its sky is from Preetham's."""
    from core.sky.blender_sky import SKY_TYPES, aerosol_optical_depth, densities_for_turbidity, load_table

    suns = (10.0, 30.0, 60.0)
    head = " | ".join(f"vs Preetham, sun {e:g}°: lum. RMS, xy RMS" for e in suns)
    rows = [f"| sky (bpy) | T | aerosol optical depth | density | {head} |", "|---" * (4 + len(suns)) + "|"]
    for sky_type in SKY_TYPES:
        version = load_table(sky_type).bpy_version
        for T in (2.0, 3.0, 4.0, 6.0, 8.0, 10.0):
            fits = [densities_for_turbidity(sky_type, T, math.radians(90.0 - e)) for e in suns]
            cells = " | ".join(f"{100 * f.luminance_rms:.0f} %, {f.xy_rms:.3f}" for f in fits)
            bound = " (the table's last: Blender stops short)" if fits[0].at_bound else ""
            rows.append(
                f"| {sky_type} ({version}) | {T:g} | {aerosol_optical_depth(T):.3f} | "
                f"{fits[0].aerosol_density:.2f}{bound} | {cells} |"
            )
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--out", default=str(ROOT / "core" / "data" / "sky_density_table.json"))
    p.add_argument("--check", action="store_true", help="print a few evaluated directions, write nothing")
    p.add_argument("--mapping", action="store_true", help="print the T -> densities table (Markdown), no bpy")
    a = p.parse_args(argv)
    if a.mapping:
        print(mapping_table())
        return 0
    from core.sky.blender_sky import DIRECTIONS, direction_vectors, write_table

    sky_type = sky_type_of_this_blender()
    depths = [] if a.check else zenith_optical_depths(sky_type, GRIDS[sky_type][1])
    probe = SkyProbe(len(DIRECTIONS) + len(quadrature()[1]))
    if a.check:
        rgb = probe.rgb(settings_for(sky_type, 30.0, 1.0, 1.0), direction_vectors(DIRECTIONS[:5], 0.0))
        print(sky_type, rgb.tolist())
        return 0
    write_table(a.out, build(sky_type, probe, depths, log=lambda s: print(s, file=sys.stderr)))
    print(f"wrote the {sky_type} section of {a.out}")
    return 0


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)  # a pip-bpy process once hung at interpreter exit
