"""
Blender halves of tests/blender/test_lighting.py (imported by bpy_checks.py)
===========================================================================

Match the Lighting: the Sun lamp's aim, a Cycles render of a white plane lit
by the lamp alone and by the world alone (their ratio against the model's),
the sky texture of each preference, an HDRI world kept, the undo step, the
Sun Position add-on's place and time, and the refusals; Blender's physical
sky at off-grid densities against the densities Kasumi fits to it
(:func:`check_sky_density_fit`). Each ``check_*`` prints one ``RESULT`` line.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from importlib import import_module

import bpy
from check_io import load_kasumi
from check_io import result as _result

__all__ = [
    "check_match_lighting",
    "check_match_lighting_exposure",
    "check_match_lighting_hdri",
    "check_match_lighting_photo_sky",
    "check_match_lighting_refusals",
    "check_match_lighting_sun_position",
    "check_match_lighting_undo",
    "check_sky_density_fit",
]

LUMA = (0.2126, 0.7152, 0.0722)

HDRI_SIZE = (2100, 1050)
"""Wider than the add-on's 1024-column measuring grid: its 3 x 3 block averaging is exercised too."""


def _load():
    return load_kasumi()[0]


def _estimated(name, scene, T, zenith_deg, azimuth_deg):
    """Store an estimate's result as Estimate Turbidity does (sky.estimate.store_result)."""
    import_module(name + ".addon.sky.estimate").store_result(
        scene,
        {
            "turbidity": T,
            "turbidity_sigma": 0.05,
            "inlier_fraction": 0.9,
            "sun_source": "given",
            "sun_zenith_deg": zenith_deg,
            "sun_azimuth_deg": azimuth_deg,
        },
    )


def _white_plane_scene(scene, samples):
    """A 16 x 16 px Cycles render of a large white diffuse plane seen from above by an orthographic camera."""
    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.resolution_percentage = 100
    ims = scene.render.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "IMAGE"
    ims.file_format, ims.color_depth = "OPEN_EXR", "32"
    mesh = bpy.data.meshes.new("Ground")
    s = 1000.0
    mesh.from_pydata([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)], [], [(0, 1, 2, 3)])
    plane = bpy.data.objects.new("Ground", mesh)
    scene.collection.objects.link(plane)
    mat = bpy.data.materials.new("White")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(diffuse.outputs[0], out.inputs[0])
    mesh.materials.append(mat)
    cam = bpy.data.objects.new("Top", bpy.data.cameras.new("Top"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 1.0
    cam.location = (0.0, 0.0, 5.0)
    scene.collection.objects.link(cam)
    scene.camera = cam


def _mean_luminance(scene, path) -> float:
    """Render, read the EXR back (scene-linear) and return the mean Rec.709 luminance of the frame."""
    import numpy as np

    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path)
    px = np.empty(len(img.pixels), dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    rgb = px.reshape(-1, 4)[:, :3].astype(np.float64).mean(axis=0)
    return float(rgb @ np.array(LUMA))


def _background_node(world):
    return next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")


def _rendered_ratio(scene, lamp, world, directory) -> dict:
    """Sun/sky on the white plane: once with the lamp alone (world strength 0), once with the world alone."""
    bg = _background_node(world)
    strength = bg.inputs["Strength"].default_value
    bg.inputs["Strength"].default_value = 0.0
    sun = _mean_luminance(scene, os.path.join(directory, "lamp_only.exr"))
    bg.inputs["Strength"].default_value = strength
    lamp.hide_render = True
    sky = _mean_luminance(scene, os.path.join(directory, "world_only.exr"))
    lamp.hide_render = False
    return {"sun_pixel": sun, "sky_pixel": sky, "ratio": sun / sky}


def _lamp_aim(lamp, zenith_deg, azimuth_deg) -> float:
    """Degrees between the lamp's light (its local -Z in the world) and the direction away from the sun."""
    from mathutils import Vector

    z, a = math.radians(zenith_deg), math.radians(azimuth_deg)
    towards_sun = Vector((math.sin(z) * math.sin(a), math.sin(z) * math.cos(a), math.cos(z)))
    shine = lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))
    # in float64, atan2(|a x b|, a . b): accurate for tiny angles (mathutils' angle is float32 arccos)
    a64, b64 = [float(v) for v in shine], [-float(v) for v in towards_sun]
    cross = (a64[1] * b64[2] - a64[2] * b64[1], a64[2] * b64[0] - a64[0] * b64[2], a64[0] * b64[1] - a64[1] * b64[0])
    return math.degrees(
        math.atan2(math.sqrt(sum(c * c for c in cross)), sum(x * y for x, y in zip(a64, b64, strict=True)))
    )


class _Captured:
    """Capture what Blender prints (operator reports go to the process's stdout/stderr in background)."""

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        self.file = tempfile.TemporaryFile(mode="w+b")
        self.saved = [os.dup(1), os.dup(2)]
        os.dup2(self.file.fileno(), 1)
        os.dup2(self.file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self.saved[0], 1)
        os.dup2(self.saved[1], 2)
        self.file.seek(0)
        self.text = self.file.read().decode("utf-8", "replace")
        return False


def _run_operator(undo: bool = False):
    """bpy.ops.kasumi.match_lighting(): (return set or error text, printed reports).

    ``undo``: call it as a button does, with an undo push for operators that have UNDO in bl_options
    (bpy.ops' second positional argument; Python calls skip the push by default).
    """
    with _Captured() as cap:
        try:
            op = bpy.ops.kasumi.match_lighting
            ret = sorted(op("EXEC_DEFAULT", True) if undo else op())
        except RuntimeError as exc:  # an ERROR report raises in background
            ret = f"error: {exc}"
    return ret, cap.text


def check_match_lighting(args):
    """Estimate stored -> Match the Lighting -> lamp aim, world, a second run, the rendered sun/sky ratio."""
    name = _load()
    scene = bpy.context.scene
    user_world = bpy.data.worlds.new("Artist World")
    scene.world = user_world
    _white_plane_scene(scene, int(args.get("samples", 16)))
    _estimated(name, scene, args["turbidity"], args["sun_zenith_deg"], args["sun_azimuth_deg"])
    if args.get("sky_texture"):  # the add-on's preferences (Edit > Preferences > Add-ons > Kasumi)
        bpy.context.preferences.addons[name].preferences.sky_texture = args["sky_texture"]
    ret, printed = _run_operator()
    ret2, _ = _run_operator()  # again: the same lamp and world, updated
    lamp = bpy.data.objects["Kasumi Sun"]
    world = scene.world
    sky = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky")
    op = bpy.types.KASUMI_OT_match_lighting
    rendered = _rendered_ratio(scene, lamp, world, args["dir"])
    _result(
        ret=ret,
        ret2=ret2,
        printed=printed,
        status=scene.kasumi.lighting_status,
        angle_deg=_lamp_aim(lamp, args["sun_zenith_deg"], args["sun_azimuth_deg"]),
        lamps=sorted(o.name for o in bpy.data.objects if o.name.startswith("Kasumi Sun")),
        worlds=sorted(w.name for w in bpy.data.worlds),
        world=world.name,
        artist_world_kept=user_world.name in bpy.data.worlds and user_world.use_fake_user,
        sky=_sky_properties(sky),
        sky_strength=_background_node(world).inputs["Strength"].default_value,
        energy=lamp.data.energy,
        colour=list(lamp.data.color),
        lamp_angle=lamp.data.angle,
        bl_options=sorted(op.bl_options),
        description=bpy.ops.kasumi.match_lighting.get_rna_type().description,
        version=list(bpy.app.version),
        **rendered,
    )


def _sky_properties(sky) -> dict:
    """The Sky Texture's settings that Match the Lighting sets (those this Blender has)."""
    names = ("sky_type", "turbidity", "ground_albedo", "sun_disc", "sun_elevation", "sun_rotation", "altitude")
    names += ("air_density", "aerosol_density", "dust_density", "ozone_density")
    out = {k: getattr(sky, k) for k in names if hasattr(sky, k)}
    out["sun_direction"] = list(sky.sun_direction)
    return out


def _upper_hemisphere(n_zenith: int = 18, n_azimuth: int = 36):
    """(zenith, azimuth from the sun) in degrees: the upper hemisphere to 85 deg zenith, every 5 x 10 deg."""
    import numpy as np

    z = np.linspace(0.0, 85.0, n_zenith)
    a = np.arange(n_azimuth) * 360.0 / n_azimuth
    zz, aa = np.meshgrid(z, a, indexing="ij")
    return np.stack([zz.ravel(), aa.ravel()], axis=1)


def _reproduction(measure, probe, truth, fitted, directions, vec):
    """Largest luminance-ratio error (exposure eliminated, as a fraction) and xy distance between two skies."""
    import numpy as np

    ln_t, x_t, y_t = measure(probe.rgb(truth, vec))
    ln_f, x_f, y_f = measure(probe.rgb(fitted, vec))
    r = ln_f - ln_t
    r -= r.mean()
    return float(np.abs(np.expm1(r)).max()), float(np.hypot(x_f - x_t, y_f - y_t).max())


def check_sky_density_fit(args):
    """Blender's physical sky at off-grid densities and sun -> its samples -> the densities Kasumi fits ->
    that sky rendered over the upper hemisphere against the first (tools/sky_density_table.py's probe)."""
    import numpy as np

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sys.path[:0] = [os.path.join(root, "tools"), root]
    import sky_density_table as tool

    from core.sky import blender_sky

    sky_type = tool.sky_type_of_this_blender()
    hemi = _upper_hemisphere()
    probe = tool.SkyProbe(max(len(hemi), 150))
    out = []
    for elevation, aerosol, air, rotation in args["cases"][sky_type]:
        truth = tool.settings_for(sky_type, elevation, aerosol, air, rotation)
        # the "photo": Blender's sky read at the table's directions, as core.sky.blender_sky.resample reads one
        ln_y, x, y = tool.measure(probe.rgb(truth, blender_sky.direction_vectors(blender_sky.DIRECTIONS, rotation)))
        fit = blender_sky.fit_densities(sky_type, elevation, np.exp(ln_y), x, y)
        fitted = tool.settings_for(sky_type, elevation, fit.aerosol_density, fit.air_density, rotation)
        lum, xy = _reproduction(tool.measure, probe, truth, fitted, hemi, blender_sky.direction_vectors(hemi, rotation))
        out.append(
            {
                "case": [elevation, aerosol, air, rotation],
                "fitted": [fit.aerosol_density, fit.air_density],
                "residual": [fit.luminance_rms, fit.xy_rms],
                "luminance_max": lum,
                "xy_max": xy,
            }
        )
    _result(sky_type=sky_type, version=list(bpy.app.version), cases=out)


def _hdri_world(scene, radiance, sun=None, turn_deg=30.0):
    """A world: a uniform float equirect image (upper half ``radiance``) -> Mapping (Z turn) -> Background."""
    import numpy as np

    w, h = HDRI_SIZE
    img = bpy.data.images.new("Sky HDRI", w, h, float_buffer=True)
    px = np.zeros((h, w, 4), dtype=np.float32)
    px[..., 3] = 1.0
    px[h // 2 :, :, :3] = radiance  # Blender rows are bottom-up: the upper half of the image is the sky
    if sun is not None:
        (r0, r1), (c0, c1), value = sun
        px[h - r1 : h - r0, c0:c1, :3] = value
    img.pixels.foreach_set(px.ravel())
    world = bpy.data.worlds.new("HDRI World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    nt = world.node_tree
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = img
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(turn_deg))
    coords = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    bg = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground")
    bg.inputs["Strength"].default_value = 2.0
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    scene.world = world
    return world


def _sun_pixels(name, zenith_deg, world_azimuth_deg, turn_deg, w=HDRI_SIZE[0], h=HDRI_SIZE[1]):
    """Rows and columns (top-down) of the HDRI around the sun seen through a Mapping turn."""
    from importlib import import_module as im

    cam = im(name + ".core.fisheye.equirect").EquirectCamera(w, h, north_offset_deg=turn_deg)
    x, y = cam.direction_to_pixel(math.radians(zenith_deg), math.radians(world_azimuth_deg))
    x, y = int(round(float(x))), int(round(float(y)))
    return (y - 1, y + 2), (x - 1, x + 2)


def check_match_lighting_hdri(args):
    """An HDRI world is kept; the lamp is matched to its irradiance (render); its own bright sun turns the lamp off."""
    name = _load()
    scene = bpy.context.scene
    _white_plane_scene(scene, int(args.get("samples", 16)))
    world = _hdri_world(scene, args["radiance"])
    _estimated(name, scene, args["turbidity"], args["sun_zenith_deg"], args["sun_azimuth_deg"])
    ret, printed = _run_operator()
    lamp = bpy.data.objects["Kasumi Sun"]
    rendered = _rendered_ratio(scene, lamp, world, args["dir"])
    energy, colour = lamp.data.energy, list(lamp.data.color)
    # the same sky with a sun disc far brighter than the model's sun: the lamp goes to 0
    rows, cols = _sun_pixels(name, args["sun_zenith_deg"], args["sun_azimuth_deg"], 30.0)
    hot = _hdri_world(scene, args["radiance"], sun=(rows, cols, 1e6))
    ret_hot, printed_hot = _run_operator()
    _result(
        ret=ret,
        printed=printed,
        world=scene.world.name,
        hdri_world=world.name,
        hot_world=hot.name,
        worlds=sorted(w.name for w in bpy.data.worlds),
        energy=energy,
        colour=colour,
        energy_hot=lamp.data.energy,
        ret_hot=ret_hot,
        printed_hot=printed_hot,
        version=list(bpy.app.version),
        **rendered,
    )


def check_match_lighting_undo(args):
    """The operator leaves an undo step: ed.undo goes back to the state just before it, ed.redo forward."""
    name = _load()
    scene = bpy.context.scene
    world = bpy.data.worlds.new("Artist World")
    scene.world = world
    _estimated(name, scene, 3.0, 40.0, 120.0)
    bpy.ops.ed.undo_push(message="estimated")
    scene.collection.objects.link(bpy.data.objects.new("Marker", None))
    bpy.ops.ed.undo_push(message="marker")
    ret, _ = _run_operator(undo=True)
    after = {"lamp": "Kasumi Sun" in bpy.data.objects, "world": bpy.context.scene.world.name}
    bpy.ops.ed.undo()
    undone = {
        "lamp": "Kasumi Sun" in bpy.data.objects,
        "marker": "Marker" in bpy.data.objects,
        "world": bpy.context.scene.world.name,
        "status": bpy.context.scene.kasumi.lighting_status,
    }
    bpy.ops.ed.redo()
    redone = {"lamp": "Kasumi Sun" in bpy.data.objects, "world": bpy.context.scene.world.name}
    _result(ret=ret, after=after, undone=undone, redone=redone)


def _fake_sun_position():
    """The Sun Position add-on's scene settings, as its properties.py names them (it is not installed here)."""
    from bpy.props import BoolProperty, FloatProperty, IntProperty

    fields = {
        "north_offset": FloatProperty(name="North Offset", unit="ROTATION", default=0.0),
        "latitude": FloatProperty(name="Latitude", default=0.0),
        "longitude": FloatProperty(name="Longitude", default=0.0),
        "year": IntProperty(name="Year", default=2026),
        "month": IntProperty(name="Month", default=1),
        "day": IntProperty(name="Day", default=1),
        "time": FloatProperty(name="Time", default=12.0),
        "UTC_zone": FloatProperty(name="UTC zone", default=0.0),
        "use_daylight_savings": BoolProperty(name="Daylight savings", default=False),
    }
    # built with type(): this module's annotations are strings (from __future__ import annotations)
    SunPosProperties = type("SunPosProperties", (bpy.types.PropertyGroup,), {"__annotations__": fields})
    bpy.utils.register_class(SunPosProperties)
    bpy.types.Scene.sun_pos_properties = bpy.props.PointerProperty(type=SunPosProperties)
    return SunPosProperties


def _drop_fake_sun_position(cls) -> None:
    """Unregister :func:`_fake_sun_position`'s settings: a bpy server's next check must not find the add-on."""
    del bpy.types.Scene.sun_pos_properties
    bpy.utils.unregister_class(cls)


def check_match_lighting_sun_position(args):
    """No estimate: the sun comes from the Sun Position add-on's place and time, north from its North Offset."""
    _load()
    cls = _fake_sun_position()
    try:
        scene = bpy.context.scene
        sp = scene.sun_pos_properties
        for k, v in args["sun_position"].items():
            setattr(sp, k, v)
        scene.kasumi.turbidity = args["turbidity"]
        ret, printed = _run_operator()
        lamp = bpy.data.objects["Kasumi Sun"]
        from mathutils import Vector

        towards_sun = list(-(lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))).normalized())
        sky = next(n for n in scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky")
    finally:
        _drop_fake_sun_position(cls)
    _result(ret=ret, printed=printed, towards_sun=towards_sun, sky=_sky_properties(sky))


def check_match_lighting_refusals(args):
    """One-line errors before anything changes: no sun yet, the sun below the horizon, T below the model's range,
    an object in the lamp's name that is not a Sun lamp."""
    name = _load()
    scene = bpy.context.scene
    world = bpy.data.worlds.new("Artist World")
    scene.world = world
    out = {}
    out["no_sun"] = _run_operator()[0]
    _estimated(name, scene, 3.0, 95.0, 10.0)
    out["below_horizon"] = _run_operator()[0]
    _estimated(name, scene, 3.0, 40.0, 10.0)
    scene.kasumi.turbidity = 1.2
    out["low_T"] = _run_operator()[0]
    scene.kasumi.turbidity = 3.0
    scene.collection.objects.link(bpy.data.objects.new("Kasumi Sun", bpy.data.meshes.new("m")))
    out["name_taken"] = _run_operator()[0]
    _result(
        errors=out,
        world=scene.world.name,
        worlds=sorted(w.name for w in bpy.data.worlds),
        lamps=[o.name for o in bpy.data.objects if o.type == "LIGHT"],
        status=scene.kasumi.lighting_status,
    )


def check_match_lighting_exposure(args):
    """The background photo's EXIF exposure scales lamp and sky together; without it both keep the model's."""
    name = _load()
    scene = bpy.context.scene
    _estimated(name, scene, args["turbidity"], args["sun_zenith_deg"], args["sun_azimuth_deg"])
    out = {}
    for label, photo in (("exif", args["with_exif"]), ("plain", args["without_exif"])):
        scene.kasumi.background_path = photo
        ret, printed = _run_operator()
        lamp = bpy.data.objects["Kasumi Sun"]
        out[label] = {
            "ret": ret,
            "printed": printed,
            "energy": lamp.data.energy,
            "sky_strength": _background_node(scene.world).inputs["Strength"].default_value,
        }
    _result(**out)


def check_match_lighting_photo_sky(args):
    """Estimate from a sky photo in the sidebar, then Match the Lighting (Blender's sky fitted to the photo's
    sky); then T typed by hand and Match again (the photo's sky no longer belongs to that T: the T mapping)."""
    import json

    _load()
    scene = bpy.context.scene
    _white_plane_scene(scene, 4)
    st = scene.kasumi
    st.cache_dir = args["dir"]
    st.sky_path = args["sky"]
    st.decode = "LINEAR"
    st.sun_mode = "MANUAL"
    st.sun_zenith_deg, st.sun_azimuth_deg = args["sun_zenith_deg"], args["sun_azimuth_deg"]
    bpy.ops.kasumi.estimate_turbidity()
    profile = json.loads(st["sky_profile"])
    T = st.turbidity
    ret, printed = _run_operator()
    world = scene.world
    sky = _sky_properties(next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky"))
    status = st.lighting_status
    st.turbidity = T + 0.7
    ret2, printed2 = _run_operator()
    sky2 = _sky_properties(next(n for n in scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky"))
    _result(
        T=T,
        estimated_zenith=st.estimated_sun_zenith_deg,
        profile=profile,
        ret=ret,
        printed=printed,
        status=status,
        sky=sky,
        ret2=ret2,
        printed2=printed2,
        sky2=sky2,
        version=list(bpy.app.version),
    )
